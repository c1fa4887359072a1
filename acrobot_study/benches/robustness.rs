//! Wall time of the whole robustness protocol (21 levels × 5 criteria, 651 runs of 30 s) for
//! each controller, one timed pass each (goal: under 60 s on 2 cores). A criterion loop would
//! take ten passes of up to a minute, so this bench times a single pass and prints it.
//!
//! `cargo bench -p acrobot_study --bench robustness` (`ACROBOT_BENCH_CONTROLLERS=rl,lqr` selects).

use std::time::Instant;

use acrobot_study::robustness::{evaluate, Protocol};
use acrobot_study::{ControllerKind, Design};

fn main() {
    let kinds = std::env::var("ACROBOT_BENCH_CONTROLLERS").unwrap_or_else(|_| "mpc-lqr,rl,lqr".into());
    let threads = rayon::current_num_threads();
    for k in kinds.split(',') {
        let kind: ControllerKind = k.trim().parse().expect("controller");
        let design = Design::default_for(kind).expect("design");
        let p = Protocol::default();
        let t0 = Instant::now();
        let r = evaluate(&design, &p, &|_, _| {}).expect("protocol");
        let wall = t0.elapsed().as_secs_f64();
        println!(
            "robustness protocol {:<8} {} runs in {wall:.1} s on {threads} threads ({} 60 s goal); overall {:.3}",
            kind.as_str(),
            r.runs,
            if wall <= 60.0 { "meets the" } else { "misses the" },
            r.overall
        );
    }
}
