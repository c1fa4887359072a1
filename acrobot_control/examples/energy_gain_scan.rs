//! The gain scan behind `EnergySettings::default()`: for each (k_e, k_p, k_d) on a
//! grid, five 30 s sampled runs (period 0.02 s, Plant RK4 10 substeps, |u| ≤ 5, course
//! model) from near hanging down; prints the gains that reach the course capture
//! region from at least `min_hits` of the starts (first entry times and the closest
//! ‖wrap(x − x*)‖). `cargo run --release -p acrobot_control --example energy_gain_scan [min_hits]`

use acrobot_control::energy::{EnergySettings, EnergySwingUp};
use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::model::{upright, State};
use acrobot_sim::simulate::{simulate_sampled, Integrator, Plant, SampledOptions};
use acrobot_sim::AcrobotParams;

fn main() {
    let min_hits: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5);
    let p = AcrobotParams::default();
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).expect("valid plant");
    let opts = SampledOptions::new(0.02, 30.0).with_u_max(5.0);
    let region = UprightRegion::default();
    let starts = [
        State::zeros(),
        State::new(0.05, 0.0, 0.0, 0.0),
        State::new(-0.1, 0.0, 0.0, 0.0),
        State::new(0.0, 0.1, 0.0, 0.0),
        State::new(0.0, 0.0, 0.2, 0.0),
    ];
    for k_e in [0.2, 0.3, 0.5, 0.7, 1.0, 2.0, 5.0] {
        for k_p in [5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 50.0] {
            for k_d in [0.5, 1.0, 1.5, 2.0, 3.0, 5.0] {
                let s = EnergySettings { k_e, k_p, k_d, ..EnergySettings::default() };
                let mut c = EnergySwingUp::new(p, s).expect("valid settings");
                let mut hits = Vec::new();
                let mut closest = Vec::new();
                for x0 in &starts {
                    let run = simulate_sampled(&plant, &mut c, x0, &opts).expect("closed loop runs");
                    hits.push(run.x.iter().position(|x| region.contains(x)).map(|k| run.t[k]));
                    let d = run.x.iter().map(|x| state_error(x, &upright()).norm()).fold(f64::INFINITY, f64::min);
                    closest.push(d);
                }
                let n = hits.iter().filter(|h| h.is_some()).count();
                if n >= min_hits {
                    let times: Vec<String> =
                        hits.iter().map(|h| h.map_or("-".to_string(), |t| format!("{t:.2}"))).collect();
                    println!(
                        "k_e {k_e:4} k_p {k_p:4} k_d {k_d:4}: {n}/5 in region at {times:?} s, \
                              closest {closest:.3?}"
                    );
                }
            }
        }
    }
}
