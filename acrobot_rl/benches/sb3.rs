//! PPO training throughput side by side with stable-baselines3, timed in the same run.
//!
//! Both sides run SB3's defaults (MlpPolicy 64-64 tanh for π and V, `n_steps` 2048, batch 64,
//! 10 epochs, lr 3e-4, γ 0.99, λ 0.95, clip 0.2, max-grad-norm 0.5) on Acrobot-v1 with the same number
//! of environments (1 and 8; SB3 with `DummyVecEnv`, torch on 1 thread). Throughput is
//!
//! ```text
//! steps/s = (iters · n_envs · n_steps) / wall time of `iters` PPO iterations (rollout + update)
//! ```
//!
//! after one warm-up iteration, on both sides (`iters` = 2). Ours is timed with the global rayon pool
//! (2 threads on this machine: each minibatch's two halves run on both cores) and, for a like-for-like
//! single-thread figure, inside a 1-thread rayon pool; ours is timed before and after SB3 and the mean
//! is used, so slow drifts of the shared machine's load hit both sides alike.
//!
//! * criterion: `ppo_sb3/iteration_1x2048_10ep`, `ppo_sb3/iteration_8x2048_10ep` (ours only).
//! * then `peers/sb3_bench.py` runs in `.venv-bench` (`scripts/setup-bench-venv`; torch is several GB,
//!   so not the test venv) and the ratios go to `target/bench-results/acrobot_rl_sb3.json`.

use std::time::Instant;

use acrobot_rl::{Ppo, PpoConfig, TaskConfig};
use criterion::{criterion_group, Criterion, Throughput};

const ITERS: u64 = 2;

fn sb3_cfg(n_envs: usize) -> PpoConfig {
    PpoConfig { n_envs, ..PpoConfig::default() }
}

fn new_ppo(n_envs: usize) -> Ppo {
    Ppo::new(sb3_cfg(n_envs), TaskConfig::preset("acrobot-v1").expect("preset")).expect("ppo")
}

fn iterate(ppo: &mut Ppo, iters: u64) {
    let per_iter = (ppo.cfg.n_envs * ppo.cfg.n_steps) as u64;
    let target = ppo.num_timesteps + iters * per_iter;
    ppo.learn(target, |_, _| true).expect("learn");
}

fn bench_ppo(c: &mut Criterion) {
    let mut g = c.benchmark_group("ppo_sb3");
    g.sample_size(10);
    for n in [1usize, 8] {
        let mut ppo = new_ppo(n);
        g.throughput(Throughput::Elements((n * ppo.cfg.n_steps) as u64));
        g.bench_function(format!("iteration_{n}x2048_10ep"), |b| b.iter(|| iterate(&mut ppo, 1)));
    }
    g.finish();
}

criterion_group!(benches, bench_ppo);

/// Same protocol as `peers/sb3_bench.py`: a fresh learner, one warm-up iteration, then `ITERS` timed.
fn ours_steps_per_s(n_envs: usize) -> f64 {
    let mut ppo = new_ppo(n_envs);
    iterate(&mut ppo, 1);
    let t0 = Instant::now();
    iterate(&mut ppo, ITERS);
    (ITERS * (n_envs * ppo.cfg.n_steps) as u64) as f64 / t0.elapsed().as_secs_f64()
}

/// Ours for 1 and 8 envs: (global pool, 1-thread pool).
fn ours_all() -> Vec<(usize, f64, f64)> {
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("1-thread pool");
    [1usize, 8].iter().map(|&n| (n, ours_steps_per_s(n), one.install(|| ours_steps_per_s(n)))).collect()
}

fn ratio_summary() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf();
    let py = root.join(".venv-bench/bin/python");
    let threads = rayon::current_num_threads();
    let before = ours_all();
    if !py.exists() {
        for (n, o, o1) in &before {
            println!("sb3 ratio: ours {n} env {o:.0} steps/s ({threads} threads), {o1:.0} (1 thread); SB3 not run: .venv-bench missing (scripts/setup-bench-venv)");
        }
        return;
    }
    eprintln!("running peers/sb3_bench.py (stable-baselines3, torch 1 thread) ...");
    let out = std::process::Command::new(&py)
        .arg(root.join("peers/sb3_bench.py"))
        .args(["--envs", "1,8", "--iters", &ITERS.to_string(), "--warmup", "1"])
        .env("OMP_NUM_THREADS", "1")
        .env("MKL_NUM_THREADS", "1")
        .output();
    let after = ours_all();
    let v: serde_json::Value = match out {
        Ok(o) if o.status.success() => serde_json::from_slice(&o.stdout).unwrap_or_default(),
        Ok(o) => {
            println!("sb3 ratio: peers/sb3_bench.py failed: {}", String::from_utf8_lossy(&o.stderr));
            return;
        }
        Err(e) => {
            println!("sb3 ratio: peers/sb3_bench.py could not start: {e}");
            return;
        }
    };
    let mut j = serde_json::json!({
        "sb3_version": v["sb3_version"], "torch_version": v["torch_version"], "torch_threads": v["torch_threads"],
        "ours_rayon_threads": threads, "iters_timed": ITERS,
    });
    for ((n, o_b, o1_b), (_, o_a, o1_a)) in before.iter().zip(&after) {
        let (o, o1) = ((o_b + o_a) / 2.0, (o1_b + o1_a) / 2.0);
        let s = v[format!("sb3_ppo_steps_per_s_{n}env")].as_f64().unwrap_or(f64::NAN);
        println!(
            "sb3 ratio: {n} env(s): ours {o:.0} steps/s ({threads} threads; {o_b:.0} before / {o_a:.0} after SB3) → {:.1}×, ours 1 thread {o1:.0}/s → {:.1}×; SB3 (torch 1 thread) {s:.0}/s",
            o / s,
            o1 / s
        );
        j[format!("ours_ppo_steps_per_s_{n}env")] = o.into();
        j[format!("ours_1thread_ppo_steps_per_s_{n}env")] = o1.into();
        j[format!("sb3_ppo_steps_per_s_{n}env")] = s.into();
        j[format!("ratio_ppo_vs_sb3_{n}env")] = (o / s).into();
        j[format!("ratio_ppo_1thread_vs_sb3_{n}env")] = (o1 / s).into();
    }
    let dir = root.join("target/bench-results");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join("acrobot_rl_sb3.json"), j.to_string());
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    ratio_summary();
}
