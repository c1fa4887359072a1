//! Speed of the RL stack, side by side with Gymnasium timed in the same run.
//!
//! * `acrobot_v1_step`: one Acrobot-v1 step (TimeLimit included), auto-reset on episode end.
//! * `ppo_iteration_rl_zoo`: one PPO iteration with rl-zoo3's Acrobot-v1 settings
//!   (16 envs × 256 steps, 4 epochs of batch 64, VecNormalize) → env steps/s.
//! * `ppo_iteration_sb3_defaults`: SB3 defaults with 8 envs (n_steps 2048, 10 epochs).
//!
//! After criterion, `peers/gym_bench.py` (Gymnasium) is run and the ratio printed.

use std::time::Instant;

use acrobot_rl::{Action, Env, PpoConfig, ResetOptions, TaskConfig};
use criterion::{criterion_group, Criterion, Throughput};

fn env_steps(env: &mut dyn Env, obs: &mut [f32], n: usize) {
    for i in 0..n {
        let t = env.step_into(Action::Discrete((i / 3) % 3), obs).expect("step");
        if t.terminated || t.truncated {
            env.reset_into(None, &ResetOptions::default(), obs).expect("reset");
        }
    }
}

fn bench_env(c: &mut Criterion) {
    let mut env = TaskConfig::preset("acrobot-v1").unwrap().build().unwrap();
    let mut obs = vec![0f32; 6];
    env.reset_into(Some(0), &ResetOptions::default(), &mut obs).unwrap();
    let mut g = c.benchmark_group("env");
    g.throughput(Throughput::Elements(1000));
    g.bench_function("acrobot_v1_step_x1000", |b| b.iter(|| env_steps(env.as_mut(), &mut obs, 1000)));
    g.finish();
}

fn ppo_iter(cfg: PpoConfig) -> impl FnMut() {
    let per_iter = (cfg.n_envs * cfg.n_steps) as u64;
    let mut ppo = acrobot_rl::Ppo::new(cfg, TaskConfig::preset("acrobot-v1").unwrap()).unwrap();
    move || {
        let target = ppo.num_timesteps + per_iter;
        ppo.learn(target, |_, _| true).unwrap();
    }
}

fn bench_ppo(c: &mut Criterion) {
    let mut g = c.benchmark_group("ppo");
    g.sample_size(10);
    let zoo = PpoConfig::rl_zoo_acrobot();
    g.throughput(Throughput::Elements((zoo.n_envs * zoo.n_steps) as u64));
    let mut f = ppo_iter(zoo);
    g.bench_function("iteration_rl_zoo_16x256_4ep", |b| b.iter(&mut f));
    let sb3 = PpoConfig { n_envs: 8, ..PpoConfig::default() };
    g.throughput(Throughput::Elements((sb3.n_envs * sb3.n_steps) as u64));
    let mut f = ppo_iter(sb3);
    g.bench_function("iteration_sb3_defaults_8x2048_10ep", |b| b.iter(&mut f));
    g.finish();
}

/// One PPO minibatch update (batch 64, two 6-64-64 tanh nets, 3-way categorical head):
/// forward + backward + grad clip + Adam — the unit the candle comparison measures.
fn bench_minibatch(c: &mut Criterion) {
    use acrobot_rl::policy::{ActionDist, ActorCritic, LossCoefs, Minibatch};
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    let mut ac =
        ActorCritic::<f32>::new(6, &[64, 64], &[64, 64], ActionDist::Categorical { n: 3 }, 0.0, &mut rng).unwrap();
    let b = 64;
    let obs: Vec<f32> = (0..b * 6).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let actions: Vec<f32> = (0..b).map(|i| (i % 3) as f32).collect();
    let old: Vec<f32> = vec![-1.1; b];
    let adv: Vec<f32> = (0..b).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let ret: Vec<f32> = (0..b).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let coefs = LossCoefs { clip_range: 0.2, ent_coef: 0.0, vf_coef: 0.5, normalize_advantage: true };
    let mut ws = ac.workspace();
    let mut g = vec![0f32; ac.n_params()];
    let mut adam = acrobot_rl::nn::Adam::new(ac.n_params(), 3e-4, 1e-5);
    c.bench_function("ppo/minibatch_update_b64_1thread", |bch| {
        bch.iter(|| {
            g.iter_mut().for_each(|v| *v = 0.0);
            let mb = Minibatch { obs: &obs, actions: &actions, old_log_prob: &old, advantages: &adv, returns: &ret };
            ac.loss_grad(&mb, 0..b, b, 0.0, 1.0, &coefs, &mut ws, &mut g);
            acrobot_rl::nn::clip_grad_norm(&mut g, 0.5);
            adam.step(&mut ac.params, &g);
        })
    });
}

criterion_group!(benches, bench_env, bench_minibatch, bench_ppo);

fn ratio_summary() {
    let mut env = TaskConfig::preset("acrobot-v1").unwrap().build().unwrap();
    let mut obs = vec![0f32; 6];
    env.reset_into(Some(0), &ResetOptions::default(), &mut obs).unwrap();
    let n = 2_000_000;
    let t0 = Instant::now();
    env_steps(env.as_mut(), &mut obs, n);
    let ours = n as f64 / t0.elapsed().as_secs_f64();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let out = std::process::Command::new(root.join(".venv-peers/bin/python"))
        .arg(root.join("peers/gym_bench.py"))
        .arg("50000")
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
            let g = v["gym_make_steps_per_s"].as_f64().unwrap_or(f64::NAN);
            let raw = v["raw_env_steps_per_s"].as_f64().unwrap_or(f64::NAN);
            println!("ratio: ours {ours:.0} steps/s (1 core); gymnasium gym.make {g:.0}/s → {:.0}×; raw AcrobotEnv {raw:.0}/s → {:.0}×", ours / g, ours / raw);
            let dir = root.join("target/bench-results");
            let _ = std::fs::create_dir_all(&dir);
            let j = serde_json::json!({"ours_env_steps_per_s": ours, "gym_make_steps_per_s": g, "raw_env_steps_per_s": raw, "ratio_env_vs_gym_make": ours / g, "ratio_env_vs_raw_env": ours / raw});
            let _ = std::fs::write(dir.join("acrobot_rl.json"), j.to_string());
        }
        _ => println!("ratio: ours {ours:.0} steps/s; gymnasium peer could not run (scripts/setup-peers)"),
    }
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    ratio_summary();
}
