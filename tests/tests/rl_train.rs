//! Learning works and is reproducible: a seeded CI-sized PPO run (rl-zoo3's Acrobot-v1
//! hyperparameters, 120k steps) must reach a mean deterministic evaluation reward ≥ −150 over
//! 100 episodes of the (Gymnasium-exact) Acrobot-v1; the same seed gives the same weights.

use acrobot_rl::{evaluate, Ppo, PpoConfig, TaskConfig};

#[test]
fn ci_training_run_reaches_minus_150() {
    let cfg = PpoConfig { seed: 7, ..PpoConfig::rl_zoo_acrobot() };
    let mut ppo = Ppo::new(cfg, TaskConfig::preset("acrobot-v1").unwrap()).unwrap();
    let t0 = std::time::Instant::now();
    ppo.learn(120_000, |_, _| true).unwrap();
    let e = evaluate(&ppo.to_policy(), 100, 5000, true).unwrap();
    eprintln!(
        "120k steps in {:.1} s: eval mean {:.1} ± {:.1}, success {:.2}",
        t0.elapsed().as_secs_f64(),
        e.mean_reward,
        e.std_reward,
        e.success_rate
    );
    assert!(e.mean_reward >= -150.0, "mean evaluation reward {} < -150", e.mean_reward);
    let last = ppo.log.last().unwrap();
    assert!(
        last.explained_variance > 0.3,
        "value function did not learn: explained variance {}",
        last.explained_variance
    );
}

#[test]
fn same_seed_same_weights_continuous_and_discrete() {
    for task in ["acrobot-v1", "ocp"] {
        let run = |seed| {
            let cfg = PpoConfig { seed, n_envs: 8, n_steps: 128, n_epochs: 2, normalize: true, ..PpoConfig::default() };
            let mut ppo = Ppo::new(cfg, TaskConfig::preset(task).unwrap()).unwrap();
            ppo.learn(2048, |_, _| true).unwrap();
            ppo.policy.params.clone()
        };
        let (a, b, c) = (run(1), run(1), run(2));
        assert_eq!(a, b, "{task}: same seed must give identical weights");
        assert_ne!(a, c, "{task}: different seeds should differ");
    }
}

#[test]
fn bad_configs_are_errors() {
    let t = TaskConfig::preset("acrobot-v1").unwrap();
    assert!(Ppo::new(PpoConfig { n_envs: 0, ..Default::default() }, t.clone()).is_err());
    assert!(Ppo::new(PpoConfig { learning_rate: f64::NAN, ..Default::default() }, t.clone()).is_err());
    assert!(Ppo::new(PpoConfig { gamma: 1.5, ..Default::default() }, t).is_err());
    assert!(TaskConfig::preset("nope").is_err());
}
