//! Shipped policy files: a numpy-only loader running them in the real Gymnasium
//! (`peers/gym_policy_eval.py`) plays the same episodes as our evaluation (return and length
//! of every episode); broken,
//! missing or mismatched files are clear errors; the policy works as a Controller.

use std::path::{Path, PathBuf};

use acrobot_rl::{evaluate, Policy, PolicyController, RlError};
use acrobot_sim::{Controller, SolverStatus, State};
use tests::peer::{run_peer, workspace_root};

fn shipped(task: &str) -> PathBuf {
    workspace_root().join("policies").join(task)
}

fn compare(task: &str, episodes: usize) {
    let dir = shipped(task);
    let (policy, _) = Policy::load(&dir).unwrap_or_else(|e| panic!("shipped policy {task}: {e}"));
    let ours = evaluate(&policy, episodes, 2000, true).unwrap();
    let py = run_peer("gym_policy_eval.py", &[dir.display().to_string(), episodes.to_string(), "2000".into()], None);
    let pm = py["mean_reward"].as_f64().unwrap();
    let se = ours.std_reward.max(1.0) / (episodes as f64).sqrt();
    let py_rewards: Vec<f64> = serde_json::from_value(py["rewards"].clone()).unwrap();
    let same = ours.rewards.iter().zip(&py_rewards).filter(|(a, b)| (*a - *b).abs() <= 1e-3 * (1.0 + a.abs())).count();
    eprintln!("{task}: ours {:.3} ± {:.3} (success {:.2}), gymnasium+numpy {pm:.3} (success {}); identical episodes {same}/{episodes}", ours.mean_reward, ours.std_reward, ours.success_rate, py["success_rate"]);
    assert!(
        (ours.mean_reward - pm).abs() <= 3.0 * se,
        "{task}: mean reward {} vs Gymnasium {pm} (3 se = {})",
        ours.mean_reward,
        3.0 * se
    );
    assert!((ours.success_rate - py["success_rate"].as_f64().unwrap()).abs() <= 0.05);
    // Episode by episode: the same return and the same length (the same episode).
    let py_lengths: Vec<usize> = serde_json::from_value(py["lengths"].clone()).unwrap();
    assert_eq!(ours.lengths, py_lengths, "{task}: episode lengths differ");
    assert_eq!(same, episodes, "{task}: only {same} of {episodes} episodes have the same return");
}

#[test]
fn shipped_acrobot_v1_policy_in_gymnasium() {
    compare("acrobot-v1", 100);
}

#[test]
fn shipped_continuous_policies_in_gymnasium() {
    compare("ocp-1.7", 30);
    compare("swingup", 30);
}

fn scratch_copy(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl_policy_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    for f in ["policy.json", "policy.safetensors"] {
        std::fs::copy(shipped("acrobot-v1").join(f), d.join(f)).unwrap();
    }
    d
}

fn edit_sidecar(d: &Path, f: impl Fn(&mut serde_json::Value)) {
    let p = d.join("policy.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, v.to_string()).unwrap();
}

fn err_of(d: &Path) -> String {
    match Policy::load(d) {
        Err(e @ RlError::PolicyFile { .. }) => e.to_string(),
        Err(e) => panic!("expected a PolicyFile error, got {e}"),
        Ok(_) => panic!("loading {} should fail", d.display()),
    }
}

#[test]
fn broken_policy_files_are_clear_errors() {
    let missing = std::env::temp_dir().join("rl_policy_does_not_exist");
    assert!(err_of(&missing).contains("cannot read sidecar"));

    let d = scratch_copy("corrupt");
    let w = d.join("policy.safetensors");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    assert!(err_of(&d).contains("corrupt safetensors"), "{}", err_of(&d));

    let d = scratch_copy("obs");
    edit_sidecar(&d, |v| v["obs_dim"] = 7.into());
    assert!(err_of(&d).contains("observation size"), "{}", err_of(&d));

    let d = scratch_copy("act");
    edit_sidecar(&d, |v| v["activation"] = "relu".into());
    assert!(err_of(&d).contains("unknown activation"), "{}", err_of(&d));

    let d = scratch_copy("arch");
    edit_sidecar(&d, |v| v["architecture"]["pi"] = serde_json::json!([64, 64, 64]));
    assert!(err_of(&d).contains("missing tensor"), "{}", err_of(&d));

    let d = scratch_copy("shape");
    edit_sidecar(&d, |v| v["architecture"]["pi"] = serde_json::json!([32, 64]));
    assert!(err_of(&d).contains("shape"), "{}", err_of(&d));

    let d = scratch_copy("json");
    std::fs::write(d.join("policy.json"), "{not json").unwrap();
    assert!(err_of(&d).contains("not valid JSON"));
}

#[test]
fn policy_controller_gives_torques_and_rejects_nan() {
    let mut c = PolicyController::load(&shipped("acrobot-v1"), acrobot_sim::Mode::Swingup).unwrap();
    for x in [State::new(0.05, -0.02, 0.0, 0.1), State::new(2.0, 1.0, -3.0, 4.0)] {
        let out = c.control(0.0, &x);
        assert!([-1.0, 0.0, 1.0].contains(&out.u), "torque {}", out.u);
        assert_eq!(out.mode, acrobot_sim::Mode::Swingup);
        assert_eq!(out.status, SolverStatus::NotApplicable);
    }
    let out = c.control(0.0, &State::new(f64::NAN, 0.0, 0.0, 0.0));
    assert_eq!(out.status, SolverStatus::InvalidInput);
    assert_eq!(out.u, 0.0);
}
