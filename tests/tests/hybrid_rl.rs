//! The RL hybrid (issue 8): the shipped balance and course swing-up policies load; our RL
//! hybrid agrees run by run with an independent Python re-implementation (numpy policy from
//! the safetensors file, the course notebook's dynamics under scipy's solve_ivp, S from
//! python-control), the policy actions agree with numpy's; broken or mismatched policy
//! files are clear errors. The course's ≥ 90 % criterion is a test too (100 seeded starts,
//! the shipped settings). Runs are made and judged by `acrobot_study`.

use std::path::{Path, PathBuf};

use acrobot_rl::hybrid_rl::{self, RlHybridError, RlHybridSettings, RlPolicies};
use acrobot_rl::{Policy, PolicyController, RlError};
use acrobot_sim::State;
use acrobot_study::{run_batch, ControllerKind, Design, RunMetrics, Scenario};
use serde_json::{json, Value};

fn root() -> PathBuf {
    tests::peer::workspace_root()
}
fn swingup_dir() -> PathBuf {
    root().join("policies/swingup_course")
}
fn balance_dir() -> PathBuf {
    root().join("policies/balance")
}

/// The shipped RL hybrid, as `acrobot hybrid --controller rl` runs it.
fn shipped() -> Design {
    Design::default_for(ControllerKind::Rl).expect("the shipped RL hybrid")
}

#[test]
fn shipped_policies_load_and_fit_together() {
    let p = RlPolicies::load(&swingup_dir(), &balance_dir()).expect("shipped RL hybrid policies load");
    assert!(p.swingup.task.name.starts_with("swingup-"), "{}", p.swingup.task.name);
    assert_eq!(p.balance.task.name, "balance");
    assert!((p.period() - 0.05).abs() < 1e-12);
    assert_eq!(p.params(), acrobot_sim::AcrobotParams::course());
    for pol in [&p.swingup, &p.balance] {
        assert_eq!(pol.net.obs_dim, 6);
        assert!(pol.task.is_continuous());
    }
    // The torque is within ±5 N·m everywhere we look, and a NaN state is a status, not a panic.
    let mut c = p.balancer();
    for k in 0..50 {
        let f = k as f64;
        let x = State::new(3.0 + (f * 0.3).sin(), (f * 0.7).cos(), 3.0 * (f * 1.1).sin(), 5.0 * (f * 0.5).cos());
        let u = c.torque(&x).unwrap();
        assert!(u.is_finite() && u.abs() <= 5.0 + 1e-12, "u = {u}");
    }
    assert!(c.torque(&State::new(f64::NAN, 0.0, 0.0, 0.0)).is_err());
}

/// The course's criterion with the shipped settings, on what the CLI runs: ≥ 90 % of 100
/// seeded perturbed starts succeed by the one success definition
/// (`acrobot hybrid --controller rl --starts 100 --seed 1`).
#[test]
fn seeded_batch_meets_the_success_criterion() {
    let batch = run_batch(&shipped(), &Scenario::default(), 100, 1).unwrap();
    eprintln!("RL hybrid, 100 starts of seed 1: {:?}", batch.summary);
    assert!(
        batch.summary.success_rate >= 0.9,
        "RL hybrid success rate {} < 0.9 on 100 seeded starts",
        batch.summary.success_rate
    );
}

#[test]
fn rl_hybrid_agrees_with_the_python_reimplementation() {
    let design = shipped();
    let Design::Rl(d) = &design else { unreachable!() };
    let (p, st) = (&d.policies, &d.settings);
    let sc = Scenario::default();
    // Same draw as `acrobot hybrid --controller rl --starts 6 --seed 11`; 30 s runs, long
    // enough to succeed, so a wrong verdict or a shifted switch on either side shows.
    let starts = sc.start_states(&design.nominal_start(), 6, 11);
    let batch = run_batch(&design, &sc, 6, 11).unwrap();
    let rows: Vec<&RunMetrics> = batch.runs.iter().map(|r| &r.metrics).collect();
    let probes: Vec<[f64; 4]> = (0..40)
        .map(|k| {
            let f = k as f64;
            [3.1 + 0.3 * (f * 0.37).sin(), 0.5 * (f * 0.91).cos(), 1.5 * (f * 1.3).sin(), 2.0 * (f * 0.7).cos()]
        })
        .chain((0..20).map(|k| {
            let f = k as f64;
            [2.0 * (f * 0.5).sin(), 2.5 * (f * 0.8).cos(), 4.0 * (f * 0.2).sin(), 6.0 * (f * 0.9).cos()]
        }))
        .collect();
    let req = json!({
        "swingup": swingup_dir(), "balance": balance_dir(), "level": st.enter_level,
        "lqr_q": st.lqr_q, "lqr_r": st.lqr_r, "duration": sc.duration, "hold": sc.criterion.hold_s,
        "starts": starts.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
        "probe_states": probes,
    });
    let peer = tests::peer::run_peer("hybrid_rl_sim.py", &[], Some(&req.to_string()));

    // S: ours vs python-control on a finite-difference linearization (relative 1e-5).
    let s_ours = hybrid_rl::lqr_s(&p.params(), &st.lqr_q, st.lqr_r).unwrap();
    let s_peer = &peer["s_matrix"];
    for i in 0..4 {
        for j in 0..4 {
            let v = s_peer[i][j].as_f64().unwrap();
            assert!(
                (s_ours[(i, j)] - v).abs() <= 1e-5 * v.abs().max(1.0),
                "S[{i}][{j}] ours {} peer {v}",
                s_ours[(i, j)]
            );
        }
    }
    // Actions: numpy from the files vs PolicyController (float32 rounding only).
    let mut sw = PolicyController::new(p.swingup.clone(), acrobot_sim::Mode::Swingup);
    let mut ba = PolicyController::new(p.balance.clone(), acrobot_sim::Mode::Stabilize);
    for (k, x) in probes.iter().enumerate() {
        let xs = State::from(*x);
        let (us, ub) = (sw.torque(&xs).unwrap(), ba.torque(&xs).unwrap());
        let (ps, pb) = (
            peer["probe_torques"]["swingup"][k].as_f64().unwrap(),
            peer["probe_torques"]["balance"][k].as_f64().unwrap(),
        );
        assert!((us - ps).abs() < 1e-4 && (ub - pb).abs() < 1e-4, "state {x:?}: ours ({us}, {ub}) numpy ({ps}, {pb})");
    }
    // Closed loop, run by run: the verdict, the first entry into the course region (the
    // swing-up policy's arrival), the first switch and the start of the final stay agree to
    // one control period.
    let period = p.period();
    let near = |a: Option<f64>, b: &Value| match (a, b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= period + 1e-9,
        (None, None) => true,
        _ => false,
    };
    let runs = peer["runs"].as_array().unwrap();
    assert_eq!(runs.len(), rows.len());
    for (i, (a, b)) in rows.iter().zip(runs).enumerate() {
        eprintln!(
            "  run {i}: ours success {} reached {:?} switch {:?} stayed {:?} | peer success {} reached {} switch {} stayed {}",
            a.success, a.verdict.reached_s, a.switch_time_s, a.verdict.stayed_from_s, b["success"], b["region_reached_s"], b["switch_time_s"], b["stayed_from_s"]
        );
        assert_eq!(b["success"].as_bool(), Some(a.success), "run {i}: success flags differ");
        assert!(near(a.verdict.reached_s, &b["region_reached_s"]), "run {i}: arrival times differ");
        assert!(near(a.switch_time_s, &b["switch_time_s"]), "run {i}: switch times differ");
        assert!(near(a.verdict.stayed_from_s, &b["stayed_from_s"]), "run {i}: stay starts differ");
        assert_eq!(b["events"].as_array().map(Vec::len), Some(a.events.len()), "run {i}: number of mode changes");
    }
    assert!(rows.iter().all(|r| r.success), "the shipped RL hybrid succeeds from these six starts in 30 s");
}

/// A scratch copy of a shipped policy directory.
fn scratch_copy(src: &Path, tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hybrid_rl_test_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["policy.safetensors", "policy.json"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    dir
}

fn edit_sidecar(dir: &Path, f: impl FnOnce(&mut Value)) {
    let p = dir.join("policy.json");
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
}

fn load_err(dir: &Path) -> String {
    match Policy::load(dir) {
        Ok(_) => panic!("{} loaded but should not", dir.display()),
        Err(e) => {
            assert!(matches!(e, RlError::PolicyFile { .. }), "not a policy-file error: {e:?}");
            e.to_string()
        }
    }
}

#[test]
fn broken_or_mismatched_policy_files_are_clear_errors() {
    // Missing directory.
    let missing = std::env::temp_dir().join("hybrid_rl_test_no_such_policy");
    assert!(load_err(&missing).contains("cannot read sidecar"));
    // Truncated weights.
    let d = scratch_copy(&balance_dir(), "trunc");
    let w = std::fs::read(d.join("policy.safetensors")).unwrap();
    std::fs::write(d.join("policy.safetensors"), &w[..w.len() / 2]).unwrap();
    assert!(load_err(&d).contains("corrupt safetensors"));
    // Garbage sidecar.
    let d = scratch_copy(&balance_dir(), "garbage");
    std::fs::write(d.join("policy.json"), "{not json").unwrap();
    assert!(load_err(&d).contains("not valid JSON"));
    // Wrong observation size.
    let d = scratch_copy(&balance_dir(), "obs");
    edit_sidecar(&d, |v| v["obs_dim"] = json!(7));
    let e = load_err(&d);
    assert!(e.contains("observation size 7") || e.contains("obs_normalization must have 7"), "{e}");
    // Unknown activation.
    let d = scratch_copy(&balance_dir(), "act");
    edit_sidecar(&d, |v| v["activation"] = json!("relu"));
    assert!(load_err(&d).contains("unknown activation `relu`"));
    // Architecture that does not match the tensors.
    let d = scratch_copy(&swingup_dir(), "arch");
    edit_sidecar(&d, |v| v["architecture"]["pi"] = json!([32, 32]));
    assert!(load_err(&d).contains("shape"));
    // A NaN weight.
    let d = scratch_copy(&swingup_dir(), "nan");
    let mut w = std::fs::read(d.join("policy.safetensors")).unwrap();
    let n = w.len();
    w[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(d.join("policy.safetensors"), &w).unwrap();
    assert!(load_err(&d).contains("non-finite"));
    // Two valid policies that do not fit together: a different control period.
    let d = scratch_copy(&balance_dir(), "dt");
    edit_sidecar(&d, |v| v["task"]["acrobot"]["dt"] = json!(0.02));
    match RlPolicies::load(&swingup_dir(), &d) {
        Err(RlHybridError::Mismatch(m)) => assert!(m.contains("control periods differ"), "{m}"),
        Err(e) => panic!("expected a mismatch error, got {e}"),
        Ok(_) => panic!("policies with different periods were accepted"),
    }
    // … or a different plant.
    let d = scratch_copy(&balance_dir(), "plant");
    edit_sidecar(&d, |v| v["task"]["acrobot"]["params"]["m2"] = json!(1.1));
    assert!(matches!(RlPolicies::load(&swingup_dir(), &d), Err(RlHybridError::Mismatch(_))));
    // Bad hybrid settings are typed errors.
    let p = RlPolicies::load(&swingup_dir(), &balance_dir()).unwrap();
    let bad = RlHybridSettings { enter_level: f64::NAN, ..Default::default() };
    assert!(matches!(p.hybrid(&bad), Err(RlHybridError::InvalidSettings(_))));
}
