//! Domain-randomized training (issue 14): bad randomization settings are errors naming the
//! field before any training starts; a seeded short run on a randomized task with an
//! observation history gives bit-identical weights (and a different seed different ones);
//! a history policy written by us loads in numpy (`peers/policy_actions.py`, the sidecar's
//! recipe) and acts exactly like `PolicyController`, and so does the shipped `rl-dr` swing-up;
//! a capture-judged task cannot be built without a judge, and builds with the one
//! `hybrid_rl::judge_factory` makes; a task that judges on the episode hands the judge the
//! episode's drawn plant and disturbances.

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

/// The shipped swing-up trained on the randomized plant (`rl-dr`) loads in numpy as the sidecar
/// says and acts like `PolicyController`; its sidecar records the randomization, the
/// episode-judged captures and the command (a repository task file, a seed).
#[test]
fn shipped_randomized_swingup_runs_in_numpy() {
    let dir = workspace_root().join("policies/swingup_dr");
    compare_with_numpy(&dir, 6);
    let side: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).expect("sidecar")).expect("json");
    assert!(side["task"]["randomization"].is_object());
    assert_eq!(side["task"]["course"]["objective"]["judge_on_episode"], true);
    let cmd = side["training"]["command"].as_str().expect("command");
    assert!(cmd.contains("--task acrobot_rl/tasks/swingup_dr_episode.json") && cmd.contains("--seed 13"), "{cmd}");
}

/// A judge that records what it was handed.
struct Recorder(std::sync::Arc<std::sync::Mutex<Vec<Option<acrobot_rl::env::EpisodeDraw>>>>);
impl acrobot_rl::course_task::CaptureJudge for Recorder {
    fn holds(&mut self, _: &State, episode: Option<&acrobot_rl::env::EpisodeDraw>) -> bool {
        self.0.lock().expect("lock").push(episode.copied());
        true
    }
}

/// With `judge_on_episode` the judge is handed the episode's drawn plant and disturbances (the
/// base env's draw), without it nothing; the flag needs a capture policy; the policy judge
/// holds a near-upright state on a calm episode and drops it when the episode's torque noise
/// is far beyond the actuator.
#[test]
fn episode_judging_hands_the_judge_the_episodes_plant() {
    use acrobot_rl::course_task::{CaptureJudge, Objective};
    let capture_at = |on_episode: bool| {
        let mut t = TaskConfig::preset("swingup-dr").expect("preset");
        if let Some(Objective::SwingUp(s)) = t.course.as_mut().map(|c| &mut c.objective) {
            s.judge_on_episode = on_episode;
        }
        let r = t.randomization.as_mut().expect("randomized");
        (r.p_active, r.curriculum) = (1.0, None);
        let seen = std::sync::Arc::new(std::sync::Mutex::new(vec![]));
        let mut env = t.build_judged(Box::new(Recorder(seen.clone()))).expect("env");
        env.reset(Some(3), &ResetOptions::at([std::f64::consts::PI, 0.0, 0.0, 0.0])).expect("reset");
        let (_, _, term, _, _) = env.step(acrobot_rl::Action::Continuous(0.0)).expect("step");
        assert!(term, "a start in the capture box is captured at the first step");
        let drawn = env.episode().expect("a randomized base env reports its draw");
        let got = seen.lock().expect("lock").clone();
        (got, drawn)
    };
    let (got, drawn) = capture_at(true);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0], Some(drawn));
    assert_ne!(drawn.params, acrobot_sim::AcrobotParams::course(), "every dimension was drawn");
    let (got, _) = capture_at(false);
    assert_eq!(got, vec![None]);

    let mut t = TaskConfig::preset("swingup-dr").expect("preset");
    if let Some(Objective::SwingUp(s)) = t.course.as_mut().map(|c| &mut c.objective) {
        (s.judge_on_episode, s.capture_policy) = (true, None);
    }
    let e = t.validate().expect_err("no judge to judge with").to_string();
    assert!(e.contains("course.objective.judge_on_episode"), "{e}");

    let (balancer, _) = Policy::load(&workspace_root().join("policies/balance")).expect("shipped balancer");
    let mut judge = acrobot_rl::hybrid_rl::PolicyJudge::new(balancer, acrobot_sim::AcrobotParams::course()).expect("j");
    let calm = acrobot_rl::env::EpisodeDraw {
        params: acrobot_sim::AcrobotParams::course(),
        velocity_noise: 0.0,
        torque_noise: 0.0,
        torque_response: 1.0,
        delay_s: 0.0,
    };
    let x = State::new(std::f64::consts::PI + 0.02, -0.02, 0.0, 0.0);
    assert!(judge.holds(&x, Some(&calm)), "a calm episode near upright");
    assert!(judge.holds(&x, None), "the nominal judgement");
    let wild = acrobot_rl::env::EpisodeDraw { torque_noise: 20.0, ..calm };
    assert!(!judge.holds(&x, Some(&wild)), "σ = 20 N·m of torque noise on a 5 N·m actuator");
}

/// The `rl-dr` swing-up (`acrobot_study::design::DR_SWINGUP_POLICY`) is the last of a chain of
/// fine-tunes: it runs in numpy as the sidecar says, and its sidecar's lineage can be re-run from
/// the repository alone — every stage's command writes the folder it is in, warm-starts from the
/// stage before (a shipped folder whose own sidecar is that stage's), uses a repository task and
/// config file, and the chain goes back to the nominal `policies/swingup_course`.
#[test]
fn shipped_dr_swingup_lineage_is_rerunnable_from_the_repository() {
    let root = workspace_root();
    let last = acrobot_study::design::DR_SWINGUP_POLICY;
    let (shipped, _) = Policy::load(&root.join(last)).expect("shipped swing-up");
    let k = shipped.task.observation_history.unwrap_or(0);
    compare_with_numpy(&root.join(last), if k > 0 { 7 * k } else { 6 });
    let read = |dir: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(root.join(dir).join("policy.json")).expect("sidecar"))
            .expect("json")
    };
    let (mut dir, mut training) = (last.to_string(), read(last)["training"].clone());
    let mut stages = 0;
    while dir != "policies/swingup_course" {
        let init = training.get("init_policy").filter(|v| !v.is_null()).unwrap_or_else(|| panic!("{dir}: no init"));
        let cmd = training["command"].as_str().expect("command").to_string();
        let parent = init["dir"].as_str().expect("init dir").to_string();
        assert!(cmd.contains(&format!("--out {dir} ")), "stage {dir}: {cmd}");
        assert!(cmd.contains(&format!("--init-policy {parent} ")), "stage {dir}: {cmd}");
        for flag in ["--task ", "--config "] {
            let file = cmd.split(flag).nth(1).and_then(|s| s.split(' ').next()).expect(flag);
            assert!(root.join(file).is_file(), "stage {dir}: {file} is not in the repository");
        }
        // The recorded parent is the shipped folder's own training.
        assert_eq!(read(&parent)["training"], init["training"], "stage {dir}: {parent} was retrained since");
        (dir, training, stages) = (parent, init["training"].clone(), stages + 1);
        assert!(stages <= 10, "a bounded chain");
    }
    assert!(stages >= 2, "{last} is a fine-tune of a fine-tune");
}

/// A task with `estimator` shows the policy what `rl-dr` deploys in front of it: the shipped
/// balancer stepping the env (every range collapsed onto one perturbed plant with delay and a slow
/// actuator, no noise) takes the same torques and visits the same states as the study's sampled
/// loop with `Estimated<PolicyController>` on that plant. Without the estimator the torques differ
/// (the raw delayed measurement), so the comparison can see a mismatch; an estimator without
/// randomization, or with a bad gain, is an error naming the field.
#[test]
fn estimator_observation_is_the_deployed_estimate() {
    use acrobot_control::estimator::{Estimated, EstimatorSettings};
    use acrobot_sim::{simulate_sampled, SampledOptions};
    let (policy, _) = Policy::load(&workspace_root().join("policies/balance")).expect("shipped balancer");
    let fixed = |v: f64| vec![v, v];
    let mut task = TaskConfig::preset("balance-dr").expect("preset");
    let r = task.randomization.as_mut().expect("randomized");
    (r.p_active, r.curriculum) = (1.0, None);
    (r.m1_lc1, r.i1, r.m2_lc2, r.m2, r.i2) = (fixed(1.0), fixed(0.9), fixed(1.0), fixed(1.15), fixed(1.0));
    (r.b1, r.b2, r.cf1, r.cf2) = (fixed(0.02), fixed(0.0), fixed(0.0), fixed(0.05));
    (r.velocity_noise, r.torque_noise, r.torque_response, r.delay_s) =
        (fixed(0.0), fixed(0.0), fixed(0.6), fixed(0.03));
    let x0 = [std::f64::consts::PI + 0.1, -0.15, 0.3, -0.2];
    let n = 120;
    let run_env = |estimator: Option<EstimatorSettings>| {
        let mut env =
            TaskConfig { estimator, max_episode_steps: None, course: None, ..task.clone() }.build().expect("env");
        let (mut obs, _) = env.reset(Some(5), &ResetOptions::at(x0)).expect("reset");
        let drawn = env.episode().expect("draw");
        let (mut us, mut xs) = (vec![], vec![]);
        for _ in 0..n {
            let u = policy.torque(policy.act(&obs, true, &mut rand::SeedableRng::seed_from_u64(0)).expect("act"));
            let (o, _, _, _, info) = env.step(acrobot_rl::Action::Continuous(u)).expect("step");
            (obs, _) = (o, us.push(u));
            xs.push(info.state);
        }
        (us, xs, drawn)
    };
    let (us, xs, drawn) = run_env(Some(EstimatorSettings::default()));
    let h = task.acrobot.dt;
    let est = acrobot_control::robust::estimator(&task.acrobot.params, &EstimatorSettings::default(), h, 5.0).unwrap();
    let mut deployed = Estimated::new(est, PolicyController::new(policy.clone(), acrobot_sim::Mode::Stabilize));
    let plant = Plant::new(drawn.params, Integrator::Rk4 { substeps: 10 }).expect("plant");
    let mut o = SampledOptions::new(h, n as f64 * h).with_u_max(5.0);
    (o.torque_response, o.delay_s) = (Some(drawn.torque_response), drawn.delay_s);
    let tr = simulate_sampled(&plant, &mut deployed, &State::from(x0), &o).expect("sampled loop");
    // The env integrates 10 RK4 steps of h/10, the plant one step of h in 10 substeps: the same
    // arithmetic up to rounding, which the closed loop carries along (1e-12 per step).
    let (mut max_du, mut max_dx): (f64, f64) = (0.0, 0.0);
    for k in 0..n {
        max_du = max_du.max((tr.controls[k].u - us[k]).abs());
        max_dx = max_dx.max((tr.x[k + 1] - State::from(xs[k])).norm());
    }
    eprintln!("env with estimator vs Estimated<PolicyController>: max |du| = {max_du:e}, max |dx| = {max_dx:e}");
    assert!(max_dx < 1e-6 && max_du < 1e-5, "max |dx| = {max_dx}, max |du| = {max_du}");
    let (raw, _, _) = run_env(None);
    let differ = raw.iter().zip(&us).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(differ > 1e-3, "the raw delayed measurement gives other torques: {differ}");

    let e = TaskConfig { estimator: Some(EstimatorSettings::default()), ..TaskConfig::preset("balance").unwrap() }
        .validate()
        .expect_err("no randomization")
        .to_string();
    assert!(e.contains("estimator"), "{e}");
    // A policy of an estimator task says so in its sidecar, so an outside user runs it behind one.
    let with = TaskConfig { estimator: Some(EstimatorSettings::default()), ..task.clone() };
    let dir = std::env::temp_dir().join(format!("rl_randomized_est_{}", std::process::id()));
    Ppo::new(small(4), with).expect("learner").to_policy().save(&dir, &TrainingInfo::default()).expect("save");
    let side: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).expect("sidecar")).expect("json");
    assert!(side["disturbances"]["estimator"].as_str().is_some_and(|t| t.contains("behind that estimator")), "{side}");
    assert!(side["task"]["estimator"].is_object());
    let _ = std::fs::remove_dir_all(&dir);
    let bad = EstimatorSettings { position_gain: 2.0, ..Default::default() };
    let e = TaskConfig { estimator: Some(bad), ..task.clone() }.build().err().expect("bad gain").to_string();
    assert!(e.contains("position_gain"), "{e}");
}

/// `acrobot hybrid --write-balance-task F --task-base B` writes B with its recorded states replaced by
/// where the `rl-dr` hybrid hands over on plants drawn from B's randomization (all inside the
/// course region), the same file for the same seed; `--write-retry-task` adds the states where a
/// failed catch falls back to the swing-up (outside the region) to a swing-up task, as many
/// episodes as its other starts.
#[test]
fn switch_tasks_are_written_from_the_hybrid_on_randomized_plants() {
    use acrobot_rl::course_task::StartComponent;
    let root = workspace_root();
    let exe = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| root.join("target"))
        .join("release/acrobot");
    let dir = std::env::temp_dir().join(format!("acrobot_switch_tasks_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let write = |flag: &str, base: &str, file: &str, seed: &str| {
        let out = std::process::Command::new(&exe)
            .current_dir(&root)
            .args(["--json", "hybrid", "--controller", "rl-dr", "--starts", "60", "--perturbation", "0.2"])
            .args(["--seed", seed, flag, dir.join(file).to_str().expect("utf-8"), "--task-base", base])
            .output()
            .expect("run acrobot");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let task = acrobot_rl::task::load_task_file(&dir.join(file)).expect("the written task loads");
        let c = task.course.clone().expect("course");
        let states: Vec<(f64, Vec<[f64; 4]>)> = c
            .starts
            .iter()
            .filter_map(|s| match s {
                StartComponent::States { weight, states, .. } => Some((*weight, states.clone())),
                _ => None,
            })
            .collect();
        assert_eq!(states.len(), 1, "the base's recorded states are replaced by one component");
        (task, states[0].clone(), std::fs::read(dir.join(file)).expect("read"))
    };
    let base = "acrobot_rl/tasks/balance_handover_base.json";
    let (task, (w, catches), bytes) = write("--write-balance-task", base, "catch.json", "4");
    let b = acrobot_rl::task::load_task_file(&root.join(base)).expect("base");
    assert_eq!((task.randomization, task.observation_history), (b.randomization, b.observation_history));
    let region = acrobot_sim::metrics::UprightRegion::default();
    assert!(w == 1.0 && catches.len() >= 60, "{} catches", catches.len());
    assert!(catches.iter().all(|x| region.contains(&State::from(*x))));
    assert_eq!(write("--write-balance-task", base, "catch2.json", "4").2, bytes, "same seed, same file");
    assert_ne!(write("--write-balance-task", base, "catch3.json", "5").2, bytes, "another seed, other plants");
    let sw = "acrobot_rl/tasks/swingup_dr_handover.json";
    let (task, (w, retries), _) = write("--write-retry-task", sw, "retry.json", "4");
    let others: f64 = task.course.expect("course").starts.iter().map(|s| s.weight()).sum::<f64>() - w;
    assert!(!retries.is_empty() && retries.len() < catches.len(), "{} retries", retries.len());
    assert!(retries.iter().all(|x| !region.contains(&State::from(*x))));
    assert_eq!(w, others.max(1.0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `rl-dr` balancer (`acrobot_study::design::DR_BALANCE_POLICY`) runs in numpy as its sidecar
/// says; its sidecar's command re-runs from the repository (a repository task and config, the
/// shipped `policies/balance` as the warm start, a seed); and its task file is exactly what the
/// command in `acrobot_rl/tasks/README.md` writes: the handover states of `swingup_dr_s6` →
/// `balance` on plants drawn from the base task's randomization.
#[test]
fn shipped_dr_balancer_is_rerunnable_from_the_repository() {
    let root = workspace_root();
    let dir = acrobot_study::design::DR_BALANCE_POLICY;
    compare_with_numpy(&root.join(dir), 6);
    let side: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join(dir).join("policy.json")).expect("sidecar"))
            .expect("json");
    let training = &side["training"];
    let cmd = training["command"].as_str().expect("command");
    let task = "acrobot_rl/tasks/balance_handover.json";
    for part in [
        format!("--out {dir} "),
        "--init-policy policies/balance ".into(),
        format!("--task {task} "),
        "--config acrobot_rl/tasks/balance_handover.toml ".into(),
        "--seed ".into(),
    ] {
        assert!(cmd.contains(&part), "{cmd} has no `{part}`");
    }
    assert!(side["task"]["randomization"].is_object());
    let parent: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("policies/balance/policy.json")).expect("sidecar"))
            .expect("json");
    assert_eq!(training["init_policy"]["training"], parent["training"], "policies/balance was retrained since");

    let exe = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| root.join("target"))
        .join("release/acrobot");
    let out_file = std::env::temp_dir().join(format!("balance_handover_{}.json", std::process::id()));
    let documented = "--json hybrid --controller rl-dr --swingup-policy policies/swingup_dr_s6 --balance-policy \
                      policies/balance --task-base acrobot_rl/tasks/balance_handover_base.json --starts 1000 --seed 41 \
                      --perturbation 0.2 --write-balance-task";
    let readme = std::fs::read_to_string(root.join("acrobot_rl/tasks/README.md")).expect("tasks README");
    let one_line: String = readme.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(one_line.contains(&format!("acrobot {documented} {task}")), "the README documents the command");
    let run = std::process::Command::new(exe)
        .current_dir(&root)
        .args(documented.split_whitespace())
        .arg(&out_file)
        .output()
        .expect("run acrobot");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let (written, shipped) =
        (std::fs::read(&out_file).expect("written"), std::fs::read(root.join(task)).expect("task"));
    assert!(written == shipped, "{task} is not what the documented command writes");
    let _ = std::fs::remove_file(&out_file);
}
