//! Domain-randomized training (issue 14): bad randomization settings are errors naming the
//! field before any training starts; a seeded short run on a randomized task with an
//! observation history gives bit-identical weights (and a different seed different ones);
//! a history policy written by us loads in numpy (`peers/policy_actions.py`, the sidecar's
//! recipe) and acts exactly like `PolicyController`; a capture-judged task cannot be built
//! without a judge, and builds with the one `hybrid_rl::judge_factory` makes.

use acrobot_rl::hybrid_rl::{build_env, judge_factory};
use acrobot_rl::policy_file::TrainingInfo;
use acrobot_rl::{Policy, PolicyController, Ppo, PpoConfig, ResetOptions, TaskConfig};
use acrobot_sim::{Controller, Integrator, Plant, State};
use serde_json::{json, Value};
use tests::peer::{run_peer, workspace_root};

fn small(seed: u64) -> PpoConfig {
    PpoConfig { n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 2, normalize: true, seed, ..PpoConfig::default() }
}

fn history_task(k: usize) -> TaskConfig {
    let mut t = TaskConfig::preset("balance-dr").expect("preset");
    t.observation_history = Some(k);
    t
}

fn err_of(task: TaskConfig) -> String {
    match Ppo::new(small(1), task) {
        Ok(_) => panic!("a bad task trained"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_randomization_and_history_are_errors_naming_the_field() {
    let with = |f: &dyn Fn(&mut acrobot_rl::randomize::Randomization)| {
        let mut t = TaskConfig::preset("balance-dr").expect("preset");
        f(t.randomization.as_mut().expect("randomized"));
        t
    };
    let e = err_of(with(&|r| r.m2 = vec![]));
    assert!(e.contains("randomization.m2") && e.contains("empty"), "{e}");
    let e = err_of(with(&|r| r.delay_s = vec![0.04, 0.01]));
    assert!(e.contains("randomization.delay_s") && e.contains("inverted"), "{e}");
    let e = err_of(with(&|r| r.velocity_noise = vec![0.0, f64::INFINITY]));
    assert!(e.contains("randomization.velocity_noise") && e.contains("not finite"), "{e}");
    let e = err_of(with(&|r| r.torque_response = vec![f64::NAN, 1.0]));
    assert!(e.contains("randomization.torque_response"), "{e}");
    let e = err_of(history_task(0));
    assert!(e.contains("observation_history"), "{e}");
    // The same errors come from a task file, before training (the CLI path).
    let dir = std::env::temp_dir().join(format!("rl_randomized_bad_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut v = serde_json::to_value(with(&|r| r.cf1 = vec![0.2, -0.2])).expect("json");
    v["name"] = json!("bad");
    let f = dir.join("bad_task.json");
    std::fs::write(&f, v.to_string()).expect("write");
    let e = TaskConfig::preset(f.to_str().expect("utf-8")).expect_err("inverted cf1").to_string();
    assert!(e.contains("randomization.cf1") && e.contains("inverted"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
    // The presets themselves are valid and use the protocol's ranges.
    let r = TaskConfig::preset("swingup-dr").expect("preset").randomization.expect("randomized");
    assert_eq!(r.m2, vec![acrobot_sim::protocol::MODEL_FACTOR.0, acrobot_sim::protocol::MODEL_FACTOR.1]);
    assert_eq!(r.delay_s, vec![0.0, acrobot_sim::protocol::DELAY.1]);
}

#[test]
fn capture_judged_task_needs_the_judge_its_caller_makes() {
    let t = TaskConfig::preset("swingup-dr").expect("preset");
    let e = t.build().err().expect("no judge").to_string();
    assert!(e.contains("course.objective.capture_policy"), "{e}");
    let judges = judge_factory(&t, Some(&workspace_root())).expect("shipped balancer loads").expect("a judge");
    let mut env = build_env(&t, Some(&judges)).expect("judged env");
    let (o, _) = env.reset(Some(1), &ResetOptions::default()).expect("reset");
    assert_eq!(o.len(), 6);
    // A task without capture policy needs no judge.
    assert!(judge_factory(&history_task(2), None).expect("fine").is_none());
}

fn weights_after(seed: u64) -> (Vec<u32>, Vec<u64>) {
    let mut p = Ppo::new(small(seed), history_task(2)).expect("learner");
    p.learn(256, |_, _| true).expect("learn");
    let n = p.obs_norm().expect("normalized");
    (p.policy.params.iter().map(|v| v.to_bits()).collect(), n.mean.iter().map(|v| v.to_bits()).collect())
}

#[test]
fn same_seed_gives_bit_identical_weights_on_a_randomized_task() {
    let (a, na) = weights_after(11);
    let (b, nb) = weights_after(11);
    assert_eq!(a, b, "same seed, different weights");
    assert_eq!(na, nb, "same seed, different observation statistics");
    let (c, _) = weights_after(12);
    assert_ne!(a, c, "a different seed gave the same weights");
}

/// States of a closed-loop run of `c` on the plant (the controller's own actions, periods of
/// the policy), from near upright.
fn rollout(c: &mut PolicyController, n: usize) -> (Vec<[f64; 4]>, Vec<f64>) {
    let plant = Plant::new(acrobot_sim::AcrobotParams::course(), Integrator::Rk4 { substeps: 10 }).expect("plant");
    let mut x = State::new(std::f64::consts::PI + 0.1, -0.15, 0.2, -0.3);
    c.reset();
    let (mut xs, mut us) = (vec![], vec![]);
    for k in 0..n {
        let t = k as f64 * 0.05;
        let u = c.control(t, &x).u;
        xs.push([x[0], x[1], x[2], x[3]]);
        us.push(u);
        x = plant.step(t, &x, u.clamp(-5.0, 5.0), 0.05).expect("step");
    }
    (xs, us)
}

fn compare_with_numpy(dir: &std::path::Path, want_dim: usize) {
    let (p, _) = Policy::load(dir).expect("load");
    assert_eq!(p.net.obs_dim, want_dim);
    let mut c = PolicyController::new(p, acrobot_sim::Mode::Stabilize);
    let (xs, us) = rollout(&mut c, 40);
    let out: Value =
        run_peer("policy_actions.py", &[dir.display().to_string()], Some(&json!({"states": xs}).to_string()));
    assert_eq!(out["obs_dim"].as_u64(), Some(want_dim as u64));
    let np: Vec<f64> = serde_json::from_value(out["actions"].clone()).expect("actions");
    assert_eq!(np.len(), us.len());
    for (k, (a, b)) in us.iter().zip(&np).enumerate() {
        assert!((a - b).abs() < 1e-4, "step {k}: ours {a}, numpy {b}");
    }
}

#[test]
fn history_policy_runs_in_numpy_as_the_sidecar_says() {
    let mut p = Ppo::new(small(3), history_task(3)).expect("learner");
    p.learn(512, |_, _| true).expect("learn");
    let dir = std::env::temp_dir().join(format!("rl_randomized_hist_{}", std::process::id()));
    p.to_policy().save(&dir, &TrainingInfo { seed: 3, timesteps: 512, ..Default::default() }).expect("save");
    let side: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).expect("sidecar")).expect("json");
    assert_eq!(side["observation_history"]["k"], 3);
    assert!(side["task"]["randomization"].is_object());
    compare_with_numpy(&dir, 21);
    let _ = std::fs::remove_dir_all(&dir);
    // A plain-observation policy (the shipped balancer) through the same peer.
    compare_with_numpy(&workspace_root().join("policies/balance"), 6);
}
