//! Where a PPO iteration's wall time goes (SB3 defaults on Acrobot-v1: n_steps 2048, 10 epochs, batch 64):
//! `cargo run --release -p acrobot_rl --example ppo_phases -- N_ENVS ITERS MODE` with MODE `main` (called from
//! the main thread, rayon's global pool), `pool1` or `pool2` (inside a 1- or 2-thread rayon pool).
//! One warm-up iteration, then ITERS timed; prints the phases of [`acrobot_rl::ppo::PhaseTimes`].
use std::time::Instant;

use acrobot_rl::{Ppo, PpoConfig, TaskConfig};

fn run(n_envs: usize, iters: u64) -> Result<(f64, acrobot_rl::ppo::PhaseTimes), acrobot_rl::RlError> {
    let cfg = PpoConfig { n_envs, ..PpoConfig::default() };
    let per_iter = (cfg.n_envs * cfg.n_steps) as u64;
    let mut ppo = Ppo::new(cfg, TaskConfig::preset("acrobot-v1")?)?;
    ppo.learn(per_iter, |_, _| true)?;
    ppo.phases = Default::default();
    let t0 = Instant::now();
    ppo.learn(per_iter * (1 + iters), |_, _| true)?;
    Ok(((iters * per_iter) as f64 / t0.elapsed().as_secs_f64(), ppo.phases))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let n_envs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let iters: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let mode = args.get(3).map(String::as_str).unwrap_or("main");
    let (rate, p) = match mode {
        "pool1" | "pool2" => {
            let n = if mode == "pool1" { 1 } else { 2 };
            rayon::ThreadPoolBuilder::new().num_threads(n).build()?.install(|| run(n_envs, iters))?
        }
        _ => run(n_envs, iters)?,
    };
    let total = p.rollout_s() + p.gae_s + p.update_s();
    let row = |name: &str, v: f64| {
        println!("  {name:<28} {:>8.1} ms/iter {:>5.1} %", 1e3 * v / iters as f64, 100.0 * v / total)
    };
    println!("{n_envs} envs, {mode}: {rate:.0} env steps/s over {iters} iterations");
    row("rollout: policy fwd+sample", p.rollout_policy_s);
    row("rollout: VecEnv::step", p.rollout_env_s);
    row("rollout: other", p.rollout_other_s);
    row("GAE", p.gae_s);
    row("update: gather+stats", p.update_gather_s);
    row("update: fwd+loss+bwd", p.update_grad_s);
    row("update: sum+clip+Adam", p.update_step_s);
    Ok(())
}
