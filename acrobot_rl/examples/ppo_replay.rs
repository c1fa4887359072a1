//! Retrain the policies in the given directories (written by `acrobot rl train`, the PPO settings
//! and seed from their sidecars) and compare the weights bit for bit: the check that a change to
//! the PPO kernels did not change any result (train the reference directories with the old binary).
//! `cargo run --release -p acrobot_rl --example ppo_replay -- DIR...`; exits 1 if any weight differs.
use std::path::Path;
use std::time::Instant;

use acrobot_rl::{Policy, Ppo};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut differ = 0;
    for dir in std::env::args().skip(1) {
        let (saved, info) = Policy::load(Path::new(&dir))?;
        let cfg: acrobot_rl::ppo::PpoConfig = serde_json::from_value(info.ppo.ok_or("sidecar has no training.ppo")?)?;
        let t0 = Instant::now();
        let mut ppo = Ppo::new(cfg.clone(), saved.task.clone())?;
        ppo.learn(cfg.total_timesteps, |_, _| true)?;
        let wall = t0.elapsed().as_secs_f64();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (a, b) = (bits(&ppo.policy.params), bits(&saved.net.params));
        let n_diff = a.iter().zip(&b).filter(|(x, y)| x != y).count() + a.len().abs_diff(b.len());
        let norm_same = ppo.obs_norm().map(|n| (n.mean, n.var)) == saved.obs_norm.map(|n| (n.mean, n.var));
        if n_diff == 0 && norm_same {
            println!("{dir}: identical ({} params, {} steps, {wall:.2} s)", a.len(), ppo.num_timesteps);
        } else {
            differ += 1;
            println!("{dir}: DIFFERS: {n_diff} of {} params, obs statistics same: {norm_same}", a.len());
        }
    }
    if differ > 0 {
        std::process::exit(1);
    }
    Ok(())
}
