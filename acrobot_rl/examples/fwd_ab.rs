//! A/B of the two forward kernels (batched Wᵀ-axpy vs per-row dot), same process, interleaved.
use acrobot_rl::nn::{forward, layout};
fn main() {
    let mut off = 0;
    let layers = layout(&[6, 64, 64, 3], &mut off);
    let p: Vec<f32> = (0..off).map(|i| ((i * 7919) % 1000) as f32 * 1e-4 - 0.05).collect();
    let x: Vec<f32> = (0..64 * 6).map(|i| ((i * 31) % 100) as f32 * 0.01 - 0.5).collect();
    let mut acts = vec![x.clone(), vec![], vec![], vec![]];
    let mut one = vec![vec![0f32; 6], vec![], vec![], vec![]];
    let (mut ta, mut tb) = (0.0, 0.0);
    for _ in 0..20 {
        let t = std::time::Instant::now();
        for _ in 0..200 {
            forward(&p, &layers, 64, &mut acts);
        }
        ta += t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        for _ in 0..200 {
            for r in 0..64 {
                one[0].copy_from_slice(&x[r * 6..(r + 1) * 6]);
                forward(&p, &layers, 1, &mut one);
            }
        }
        tb += t.elapsed().as_secs_f64();
    }
    println!("batched axpy {:.1} us / 64 rows, per-row dot {:.1} us / 64 rows", ta / 4000.0 * 1e6, tb / 4000.0 * 1e6);
}
