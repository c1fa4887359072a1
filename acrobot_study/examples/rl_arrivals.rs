//! Where the RL hybrid's swing-up first hands over under each model error of the protocol (issue 14).
//!
//! `cargo run --release -p acrobot_study --example rl_arrivals -- SWINGUP_DIR BALANCE_DIR`
//!
//! For every model level of [`Protocol::default`] (9 parameters × 21 levels) one 30 s run of the
//! `rl-dr` design with the two policy folders, from hanging down. Prints one line per run: the
//! parameter and level, the study's verdict, the time of the first switch into stabilize, the
//! energy error there on the run's **true** plant, E(x) − E(x*) [J], and the state error
//! (θ1 − π wrapped, θ2, ω1, ω2). A swing-up that plays a memorized pumping sequence arrives at the
//! same time on every plant, with an energy error that grows with the model error.

use std::f64::consts::PI;
use std::path::PathBuf;

use acrobot_sim::model::{energy, wrap_angle};
use acrobot_sim::{Mode, State};
use acrobot_study::design::{Design, RlDesign, RlOptions};
use acrobot_study::robustness::{ModelParam, Protocol};
use acrobot_study::runner::run_one;
use acrobot_study::{ControllerKind, Scenario};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, swingup, balance] = &args[..] else {
        eprintln!("usage: rl_arrivals SWINGUP_DIR BALANCE_DIR");
        std::process::exit(2);
    };
    let options = RlOptions {
        swingup_policy: PathBuf::from(swingup),
        balance_policy: PathBuf::from(balance),
        ..RlOptions::domain_randomized()
    };
    let design = RlDesign::of_kind(ControllerKind::RlDr, options).map(|d| Design::Rl(Box::new(d)));
    let d = design.unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let (p, pr) = (d.model(), Protocol::default());
    for mp in ModelParam::ALL {
        for level in pr.model_range(mp).levels(pr.levels) {
            let plant = mp.apply(&p, level);
            let s = Scenario { plant: Some(plant), ..Scenario::default() };
            let r = run_one(&d, &s, &d.nominal_start(), 0, 0).expect("run");
            let verdict = if r.metrics.success { "success" } else { "failure" };
            let tr = &r.traj;
            let Some(k) = tr.controls.iter().position(|c| c.mode == Mode::Stabilize) else {
                println!("{:7} {level:7.3} {verdict} never handed over", mp.as_str());
                continue;
            };
            let x = tr.x[k];
            let de = energy(&plant, &x) - energy(&plant, &State::new(PI, 0.0, 0.0, 0.0));
            println!(
                "{:7} {level:7.3} {verdict} t = {:5.2} s  dE = {de:+6.3} J  e = [{:+.3}, {:+.3}, {:+.3}, {:+.3}]",
                mp.as_str(),
                tr.t[k],
                wrap_angle(x[0] - PI),
                wrap_angle(x[1]),
                x[2],
                x[3]
            );
        }
    }
}
