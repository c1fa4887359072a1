//! Which half of an RL hybrid breaks under the robustness protocol's perturbations (issue 14)?
//!
//! `cargo run --release -p acrobot_study --example rl_halves -- SWINGUP_DIR BALANCE_DIR`
//!
//! Every model level (9 parameters × 21), delay, torque-noise, torque-response and
//! velocity-noise level (21 each) of [`Protocol::default`], one 30 s run per level (noise
//! streams of seed 0, so a noise level is one run here, not the protocol's majority of 10),
//! each judged by the study's one success definition, for three controllers, all behind the
//! `rl-dr` state estimator and at the policies' period:
//!
//! 1. `balance` — the balance policy alone from the near-upright start of the `lqr` design,
//!    x0 = [π − 0.05, 0.05, 0, 0];
//! 2. `lqr` — the saturated upright LQR of the RL hybrid's switcher (Q = diag(10, 10, 1, 1),
//!    R = 1) alone from the same start;
//! 3. `swingup+lqr` — the swing-up policy with that LQR as its balancer, switched as the RL
//!    hybrid switches (on entering the course region), from hanging down.
//!
//! It prints one line per controller: the success rate per criterion and, for the hybrid, how
//! many runs reached the region at all. This is a diagnosis, not a score: `acrobot robustness`
//! is the protocol.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::Path;

use acrobot_control::estimator::{Estimated, EstimatorSettings};
use acrobot_rl::hybrid_rl::{lqr_balancer, RlHybridSettings, RlPolicies};
use acrobot_sim::{simulate_sampled, AcrobotParams, Controller, State};
use acrobot_study::design::RL_GATE_ONLY_LEVEL;
use acrobot_study::robustness::{ModelParam, Protocol};
use acrobot_study::{judge, Scenario};
use rayon::prelude::*;

const Q: [f64; 4] = [10.0, 10.0, 1.0, 1.0];
const R: f64 = 1.0;
const U_MAX: f64 = 5.0;

/// (criterion, scenario) of every level.
fn cases(p: &AcrobotParams) -> Vec<(&'static str, Scenario)> {
    let pr = Protocol::default();
    let mut out = vec![];
    for mp in ModelParam::ALL {
        for l in pr.model_range(mp).levels(pr.levels) {
            out.push(("model", Scenario { plant: Some(mp.apply(p, l)), ..Scenario::default() }));
        }
    }
    let mut disturbed = |name, levels: Vec<f64>, set: fn(&mut Scenario, f64)| {
        for l in levels {
            let mut s = Scenario::default();
            set(&mut s, l);
            out.push((name, s));
        }
    };
    disturbed("delay", pr.delay.levels(pr.levels), |s, l| s.disturbances.delay_s = l);
    disturbed("torque_noise", pr.torque_noise.levels(pr.levels), |s, l| s.disturbances.torque_noise = l);
    disturbed("torque_response", pr.torque_response.levels(pr.levels), |s, l| s.disturbances.torque_response = l);
    disturbed("velocity_noise", pr.velocity_noise.levels(pr.levels), |s, l| s.disturbances.velocity_noise = l);
    out
}

/// One run of `c` behind the estimator: (success, reached the region).
fn run(pol: &RlPolicies, c: impl Controller, s: &Scenario, x0: &State, i: usize) -> (bool, bool) {
    let (p, h) = (pol.params(), pol.period());
    let est = acrobot_control::robust::estimator(&p, &EstimatorSettings::default(), h, U_MAX).expect("estimator");
    let mut c = Estimated::new(est, c);
    let plant = s.plant(&p).expect("plant");
    let tr = simulate_sampled(&plant, &mut c, x0, &s.sampled_options(h, U_MAX, 0, i)).expect("run");
    let modes: Vec<_> = tr.t.iter().zip(&tr.controls).map(|(t, c)| (*t, c.mode)).collect();
    let v = judge(&tr.t, &tr.x, Some(&modes), &s.criterion);
    (v.success, v.reached_s.is_some())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, swingup, balance] = &args[..] else {
        eprintln!("usage: rl_halves SWINGUP_DIR BALANCE_DIR");
        std::process::exit(2);
    };
    let pol = RlPolicies::load(Path::new(swingup), Path::new(balance)).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let p = pol.params();
    let near_upright = State::new(PI - 0.05, 0.05, 0.0, 0.0);
    let lqr = || lqr_balancer(&p, &Q, R, U_MAX).expect("LQR");
    let settings = RlHybridSettings { lqr_q: Q, lqr_r: R, enter_level: RL_GATE_ONLY_LEVEL, ..Default::default() };
    let cases = cases(&p);
    for name in ["balance", "lqr", "swingup+lqr"] {
        let runs: Vec<(&str, bool, bool)> = cases
            .par_iter()
            .enumerate()
            .map(|(i, (c, s))| {
                let (ok, reached) = match name {
                    "balance" => run(&pol, pol.balancer(), s, &near_upright, i),
                    "lqr" => run(&pol, lqr(), s, &near_upright, i),
                    _ => {
                        let h = pol.hybrid_with(&settings, lqr()).expect("hybrid");
                        run(&pol, h, s, &State::zeros(), i)
                    }
                };
                (*c, ok, reached)
            })
            .collect();
        let mut by: BTreeMap<&str, [usize; 3]> = BTreeMap::new();
        for (c, ok, reached) in runs {
            let e = by.entry(c).or_default();
            (e[0], e[1], e[2]) = (e[0] + ok as usize, e[1] + reached as usize, e[2] + 1);
        }
        let cols: Vec<String> = by
            .iter()
            .map(|(c, [ok, reached, n])| match name {
                "swingup+lqr" => format!("{c} {ok}/{n} (reached {reached})"),
                _ => format!("{c} {ok}/{n}"),
            })
            .collect();
        println!("{name:12} {}", cols.join(", "));
    }
}
