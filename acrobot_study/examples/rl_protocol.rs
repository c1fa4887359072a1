//! The robustness protocol on a candidate RL pair, without copying it into `policies/` (issue 14).
//!
//! `cargo run --release -p acrobot_study --example rl_protocol -- SWINGUP_DIR BALANCE_DIR [D_C [C_IN]]`
//!
//! Builds the `rl-dr` design ([`RlOptions::domain_randomized`]: the study's state estimator in front
//! of the swing-up → balance switcher) with the two policy folders given, optionally with the
//! estimator compensating a delay of `D_C` seconds (default 0) and a switch set V ≤ `C_IN`
//! instead of the course region alone (default [`RL_GATE_ONLY_LEVEL`]), and runs
//! [`Protocol::default`] with `LEVELS` levels per criterion (environment variable, default 21: a
//! policy picked on the protocol's own grid should be checked on 17 and 25 too); `EXIT_SCALE=s`
//! lets the balancer keep control until the state leaves s × the course region (default 1.5, the
//! switcher's own `exit_region_scale`). Prints the scores
//! and, per criterion, one character per level (`#` success, `.` failure; the model criterion's
//! nine parameters one after another in [`acrobot_study::robustness::ModelParam::ALL`]'s order).

use std::path::PathBuf;
use std::process::exit;

use acrobot_control::estimator::EstimatorSettings;
use acrobot_study::design::{Design, RlDesign, RlOptions, RL_GATE_ONLY_LEVEL};
use acrobot_study::robustness::{evaluate, Protocol};
use acrobot_study::ControllerKind;

fn arg<T: std::str::FromStr>(args: &[String], k: usize, name: &str, default: T) -> T {
    match args.get(k) {
        None => default,
        Some(s) => s.parse().unwrap_or_else(|_| {
            eprintln!("{name}: `{s}` is not a number");
            exit(2)
        }),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if !(3..=5).contains(&args.len()) {
        eprintln!("usage: rl_protocol SWINGUP_DIR BALANCE_DIR [D_C [C_IN]]   (LEVELS=N for another level grid)");
        exit(2);
    }
    let levels = std::env::var("LEVELS").map_or(21, |v| {
        v.parse().unwrap_or_else(|_| {
            eprintln!("LEVELS: `{v}` is not a level count");
            exit(2)
        })
    });
    let d_c: f64 = arg(&args, 3, "D_C", 0.0);
    let c_in: f64 = arg(&args, 4, "C_IN", RL_GATE_ONLY_LEVEL);
    let options = RlOptions {
        swingup_policy: PathBuf::from(&args[1]),
        balance_policy: PathBuf::from(&args[2]),
        estimator: Some(EstimatorSettings { delay_s: d_c, ..Default::default() }),
        enter_level: c_in,
        ..RlOptions::domain_randomized()
    };
    let exit_scale = std::env::var("EXIT_SCALE").ok().map(|v| {
        v.parse::<f64>().unwrap_or_else(|_| {
            eprintln!("EXIT_SCALE: `{v}` is not a number");
            exit(2)
        })
    });
    let result = RlDesign::of_kind(ControllerKind::RlDr, options)
        .map(|mut d| {
            if let Some(s) = exit_scale {
                d.settings.exit_region_scale = s;
            }
            Design::Rl(Box::new(d))
        })
        .and_then(|d| evaluate(&d, &Protocol { levels, ..Protocol::default() }, &|_, _| {}));
    let r = result.unwrap_or_else(|e| {
        eprintln!("{e}");
        exit(2)
    });
    let c = &r.criteria;
    let pct = |v: Option<f64>| v.map_or("—".into(), |v| format!("{:.1} %", 100.0 * v));
    println!(
        "overall {:.3}: model {}, velocity noise {}, torque noise {}, torque response {}, delay {} ({} runs)",
        r.overall,
        pct(c.model),
        pct(c.velocity_noise),
        pct(c.torque_noise),
        pct(c.torque_response),
        pct(c.delay),
        r.runs
    );
    for (criterion, ls) in &r.levels {
        let marks: String = ls.iter().map(|l| if l.success { '#' } else { '.' }).collect();
        println!("  {criterion:16} {marks}");
    }
}
