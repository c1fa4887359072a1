//! The whole robustness protocol for one controller (goal: under 60 s on 2 cores).
//! `cargo bench -p acrobot_study --bench robustness`; `ACROBOT_BENCH_CONTROLLERS=rl,lqr` selects.

use acrobot_study::robustness::{evaluate, Protocol};
use acrobot_study::{ControllerKind, Design};
use criterion::{criterion_group, criterion_main, Criterion};

fn protocol(c: &mut Criterion) {
    let kinds = std::env::var("ACROBOT_BENCH_CONTROLLERS").unwrap_or_else(|_| "mpc-lqr,rl,lqr".into());
    let mut g = c.benchmark_group("robustness_protocol");
    g.sample_size(10).measurement_time(std::time::Duration::from_secs(1));
    for k in kinds.split(',') {
        let kind: ControllerKind = k.parse().expect("controller");
        let design = Design::default_for(kind).expect("design");
        let p = Protocol::default();
        g.bench_function(kind.as_str(), |b| b.iter(|| evaluate(&design, &p, &|_, _| {}).expect("protocol")));
    }
    g.finish();
}

criterion_group!(benches, protocol);
criterion_main!(benches);
