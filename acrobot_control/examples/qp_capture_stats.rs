//! Per-QP interior-point iteration counts of the Riccati solver on the T = 5 swing-up's QPs
//! (captured from the SQP), and the time of re-solving them with each solver:
//! `cargo run --release -p acrobot_control --example qp_capture_stats`.
use std::time::Instant;

use acrobot_control::ocp::riccati_qp::{RiccatiQp, RiccatiQpSettings};
use acrobot_control::ocp::sqp::capture_qps;
use acrobot_control::ocp::{solve, InitialGuess, SqpSettings, SwingUpProblem};

fn main() {
    let problem = SwingUpProblem::default();
    let settings = SqpSettings { validate: false, ..SqpSettings::default() };
    let (sol, qps) = capture_qps(|| solve(&problem, &settings, &InitialGuess::LinearInterpolation));
    let sol = sol.expect("valid");
    println!(
        "{:?} cost {:.9} iterations {} qp_iterations {}, {} QPs",
        sol.status,
        sol.cost,
        sol.iterations,
        sol.qp_iterations,
        qps.len()
    );
    let tol = std::env::var("TOL").ok().and_then(|v| v.parse().ok()).unwrap_or(settings.qp_tolerance);
    let only: Option<usize> = std::env::args().nth(1).and_then(|a| a.parse().ok());
    for (i, qp) in qps.iter().enumerate().filter(|(i, _)| only.is_none_or(|o| o == *i)) {
        let mut rs = RiccatiQp::new(qp.intervals);
        let t0 = Instant::now();
        let st =
            rs.solve(qp, &RiccatiQpSettings { tolerance: tol, max_iterations: 200, ..RiccatiQpSettings::default() });
        let dt = t0.elapsed().as_secs_f64() * 1e6;
        println!(
            "qp {i:3} N {:3} elastic {:5} {:?} its {:3} {:.0} us ({:.1} us/it) delta {:.2e}",
            qp.intervals,
            qp.penalty.is_some(),
            st,
            rs.iterations,
            dt,
            dt / rs.iterations.max(1) as f64,
            qp.upper[0]
        );
    }
}
