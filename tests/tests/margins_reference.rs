//! The delay margin of the upright LQR loop (`acrobot_control::margins`) against python-control
//! (`peers/margins_control.py`: `control.stability_margins(returnall=True)` on the same A, B, K,
//! continuous and `control.c2d(…, "zoh")`-sampled at the hybrids' 20 ms and the RL hybrid's 50 ms
//! period). Every crossover must match: frequency, phase margin and delay margin.

use acrobot_control::linearize::{linearize, upright_equilibrium};
use acrobot_control::lqr::{diag_q, lqr};
use acrobot_control::margins::{loop_margins, sampled_loop_margins, upright_lqr_margins, LoopMargins, MarginSettings};
use acrobot_sim::{AcrobotParams, State};
use serde_json::{json, Value};
use tests::peer::run_peer;

fn compare(ours: &LoopMargins, theirs: &Value, what: &str) {
    let wc: Vec<f64> = serde_json::from_value(theirs["wc"].clone()).unwrap();
    let pm: Vec<f64> = serde_json::from_value(theirs["pm_deg"].clone()).unwrap();
    let dm: Vec<f64> = serde_json::from_value(theirs["dm_s"].clone()).unwrap();
    assert!(!wc.is_empty(), "{what}: python-control found no gain crossover");
    assert_eq!(ours.crossovers.len(), wc.len(), "{what}: crossovers {:?} vs python-control {wc:?}", ours.crossovers);
    for (i, c) in ours.crossovers.iter().enumerate() {
        assert!((c.omega_rad_s - wc[i]).abs() <= 1e-6 * wc[i], "{what}: ω_c {} vs {}", c.omega_rad_s, wc[i]);
        assert!((c.phase_margin_deg - pm[i]).abs() <= 1e-5, "{what}: PM {} vs {}", c.phase_margin_deg, pm[i]);
        assert!((c.delay_margin_s - dm[i]).abs() <= 1e-6 * dm[i], "{what}: τ {} vs {}", c.delay_margin_s, dm[i]);
    }
    println!("{what}: {:?} (python-control ω_c {wc:?}, PM {pm:?}, τ {dm:?})", ours.crossovers);
}

#[test]
fn upright_lqr_margins_match_python_control() {
    let p = AcrobotParams::default();
    let eq = upright_equilibrium(&p);
    let lin = linearize(&p, &State::from(eq.x), eq.u);
    // The study's Q, R (acrobot_study::design, the scenarios' lqr_q / lqr_r) and a heavier R.
    for (q, r) in [([10.0, 10.0, 1.0, 1.0], 1.0), ([1.0, 1.0, 1.0, 1.0], 10.0)] {
        let k = lqr(&lin.a, &lin.b, &diag_q(&q).unwrap(), r).unwrap().k;
        for period in [0.02, 0.05] {
            let req = json!({
                "a": (0..4).map(|i| (0..4).map(|j| lin.a[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
                "b": lin.b.iter().copied().collect::<Vec<_>>(),
                "k": k.iter().copied().collect::<Vec<_>>(),
                "period": period,
            });
            let peer = run_peer("margins_control.py", &[], Some(&req.to_string()));
            let s = MarginSettings::default();
            let what = format!("Q {q:?}, R {r}");
            compare(
                &loop_margins(&lin.a, &lin.b, &k, &s).unwrap(),
                &peer["continuous"],
                &format!("{what}, continuous"),
            );
            let sampled = sampled_loop_margins(&lin.a, &lin.b, &k, period, &s).unwrap();
            compare(&sampled, &peer["sampled"], &format!("{what}, ZOH {period} s"));
        }
    }
    let m = upright_lqr_margins(&p, [10.0, 10.0, 1.0, 1.0], 1.0, 0.02).unwrap();
    println!("{}", serde_json::to_string(&m).unwrap());
}
