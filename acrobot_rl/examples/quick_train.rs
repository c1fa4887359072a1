//! Quick PPO run on a task preset: `cargo run --release -p acrobot_rl --example quick_train -- acrobot-v1 100000 0`.
use acrobot_rl::{evaluate, Ppo, PpoConfig, TaskConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let task = TaskConfig::preset(args.get(1).map(String::as_str).unwrap_or("acrobot-v1"))?;
    let steps: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let cfg = PpoConfig { seed, ..PpoConfig::rl_zoo_acrobot() };
    let t0 = std::time::Instant::now();
    let mut ppo = Ppo::new(cfg, task)?;
    ppo.learn(steps, |_, r| {
        eprintln!(
            "{:>8} rew {:>8.2} len {:>6.1} kl {:.4} cf {:.3} ev {:.3} fps {:.0} t {:.1}",
            r.timesteps,
            r.ep_rew_mean,
            r.ep_len_mean,
            r.approx_kl,
            r.clip_fraction,
            r.explained_variance,
            r.fps,
            r.wall_s
        );
        true
    })?;
    let e = evaluate(&ppo.to_policy(), 100, 1000, true)?;
    println!(
        "wall {:.1}s eval mean {:.2} std {:.2} success {:.2}",
        t0.elapsed().as_secs_f64(),
        e.mean_reward,
        e.std_reward,
        e.success_rate
    );
    Ok(())
}
