//! The Acrobot-v1 port and the course wrappers against the real Gymnasium
//! (`peers/gym_replay.py`): same initial states, same discrete actions / torques, whole
//! episodes; observations to 1e-6, rewards and flags exactly; seeded resets equal.

use acrobot_rl::{Action, Env, ResetOptions, TaskConfig};
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use tests::peer::run_peer;

struct Case {
    task: TaskConfig,
    x0: [f64; 4],
    actions: Vec<Action>,
}

/// One step as compared: (observation, reward, terminated, truncated, state).
type Step = (Vec<f32>, f64, bool, bool, [f64; 4]);

fn ours(c: &Case) -> Vec<Step> {
    let mut env = c.task.build().unwrap();
    env.reset(Some(0), &ResetOptions::at(c.x0)).unwrap();
    let mut out = vec![];
    for a in &c.actions {
        let (obs, r, te, tr, info) = env.step(*a).unwrap();
        out.push((obs, r, te, tr, info.state));
        if te || tr {
            break;
        }
    }
    out
}

fn cases() -> Vec<Case> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(42);
    let mut v = vec![];
    for k in 0..40 {
        let scale = [0.1, 1.0, 3.0][k % 3];
        let x0 = [
            rng.gen_range(-scale..scale),
            rng.gen_range(-scale..scale),
            rng.gen_range(-scale..scale) * 2.0,
            rng.gen_range(-scale..scale) * 2.0,
        ];
        let (task, actions): (&str, Vec<Action>) = match k % 4 {
            0 => ("acrobot-v1", (0..520).map(|_| Action::Discrete(rng.gen_range(0..3))).collect()),
            // a bang-bang energy pump so episodes also terminate
            1 => ("acrobot-v1", (0..520).map(|i| Action::Discrete(if (i / 3) % 2 == 0 { 0 } else { 2 })).collect()),
            2 => ("continuous", (0..520).map(|_| Action::Continuous(rng.gen_range(-7.0..7.0))).collect()),
            _ => (
                ["ocp-1.5", "ocp-1.85", "swingup", "swingup-notebook"][k / 4 % 4],
                (0..520).map(|_| Action::Continuous(rng.gen_range(-6.0..6.0))).collect(),
            ),
        };
        v.push(Case { task: TaskConfig::preset(task).unwrap(), x0, actions });
    }
    v
}

#[test]
fn step_by_step_equal_to_gymnasium() {
    let cases = cases();
    let req = json!({
        "cases": cases.iter().map(|c| json!({
            "task": c.task,
            "initial_state": c.x0,
            "actions": if c.task.is_continuous() { Value::Null } else { json!(c.actions.iter().map(|a| match a { Action::Discrete(i) => *i, _ => unreachable!() }).collect::<Vec<_>>()) },
            "torques": if c.task.is_continuous() { json!(c.actions.iter().map(|a| match a { Action::Continuous(u) => *u, _ => unreachable!() }).collect::<Vec<_>>()) } else { Value::Null },
        })).collect::<Vec<_>>(),
    });
    let peer = run_peer("gym_replay.py", &[], Some(&req.to_string()));
    let (mut worst_obs, mut worst_state, mut steps, mut terminated, mut truncated) = (0f64, 0f64, 0usize, 0, 0);
    for (ci, (c, theirs)) in cases.iter().zip(peer["cases"].as_array().unwrap()).enumerate() {
        let mine = ours(c);
        let theirs = theirs.as_array().unwrap();
        assert_eq!(mine.len(), theirs.len(), "case {ci} ({}): episode lengths differ", c.task.name);
        for (k, (m, t)) in mine.iter().zip(theirs).enumerate() {
            let tobs: Vec<f64> = serde_json::from_value(t["obs"].clone()).unwrap();
            for (a, b) in m.0.iter().zip(&tobs) {
                worst_obs = worst_obs.max((*a as f64 - b).abs());
            }
            assert!(
                tobs.iter().zip(&m.0).all(|(b, a)| (*a as f64 - b).abs() <= 1e-6),
                "case {ci} step {k}: obs {:?} vs gymnasium {:?}",
                m.0,
                tobs
            );
            let tstate: Vec<f64> = serde_json::from_value(t["state"].clone()).unwrap();
            for (a, b) in m.4.iter().zip(&tstate) {
                worst_state = worst_state.max((a - b).abs());
            }
            assert_eq!(
                m.1,
                t["reward"].as_f64().unwrap(),
                "case {ci} ({}) step {k}: reward; obs {:?} vs {:?}; state {:?} vs {:?}",
                c.task.name,
                m.0,
                tobs,
                m.4,
                tstate
            );
            assert_eq!(m.2, t["terminated"].as_bool().unwrap(), "case {ci} step {k}: terminated");
            assert_eq!(m.3, t["truncated"].as_bool().unwrap(), "case {ci} step {k}: truncated");
            steps += 1;
        }
        terminated += mine.last().is_some_and(|m| m.2) as usize;
        truncated += mine.last().is_some_and(|m| m.3) as usize;
    }
    eprintln!("{steps} steps over {} episodes ({terminated} terminated, {truncated} truncated); max |Δobs| {worst_obs:.2e}, max |Δstate| {worst_state:.2e}", cases.len());
    assert!(terminated >= 5 && truncated >= 5, "the cases must cover both episode ends");
    assert!(worst_state < 1e-9, "state differs by {worst_state}");
}

#[test]
fn seeded_reset_equal_to_gymnasium() {
    let seeds: Vec<u64> =
        vec![0, 1, 2, 3, 7, 42, 123, 1000, 65_535, 4_294_967_295, 4_294_967_296, 1 << 40, 18_446_744_073_709_551_615];
    let peer = run_peer("gym_replay.py", &[], Some(&json!({"seeds": seeds}).to_string()));
    for (s, r) in seeds.iter().zip(peer["resets"].as_array().unwrap()) {
        let mut env = TaskConfig::preset("acrobot-v1").unwrap().build().unwrap();
        let (obs, info) = env.reset(Some(*s), &ResetOptions::default()).unwrap();
        let tstate: Vec<f64> = serde_json::from_value(r["state"].clone()).unwrap();
        assert_eq!(info.state.to_vec(), tstate, "seed {s}: reset state");
        let tobs: Vec<f64> = serde_json::from_value(r["obs"].clone()).unwrap();
        for (a, b) in obs.iter().zip(&tobs) {
            assert!((*a as f64 - b).abs() <= 1e-6, "seed {s}: obs {obs:?} vs {tobs:?}");
        }
    }
}
