//! The energy-shaping + PFL swing-up (`acrobot_control::energy`) against an independent
//! re-implementation (`peers/energy_spong.py`): Drake's `AcrobotSpongController` law
//! written in numpy from the course notebook's manipulator form, and the sampled
//! closed loop integrated by scipy `solve_ivp` (DOP853, rtol = atol = 1e-12).

use acrobot_control::energy::{EnergySettings, EnergySwingUp};
use acrobot_sim::integrate::Rk45Options;
use acrobot_sim::model::{hanging_down, upright, State};
use acrobot_sim::simulate::{simulate_sampled, Integrator, Plant, SampledOptions};
use acrobot_sim::AcrobotParams;
use serde_json::{json, Value};
use tests::peer::run_peer;

fn params_json(p: &AcrobotParams) -> Value {
    json!({"m1": p.m1, "m2": p.m2, "l1": p.l1, "l2": p.l2, "lc1": p.lc1, "lc2": p.lc2,
           "I1": p.i1, "I2": p.i2, "g": p.g})
}

fn settings_json(s: &EnergySettings) -> Value {
    json!({"k_e": s.k_e, "k_p": s.k_p, "k_d": s.k_d, "u_max": s.u_max,
           "kick_torque": s.kick_torque, "kick_energy": s.kick_energy})
}

/// A small deterministic generator (SplitMix64) so the cases are fixed and reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn floats(v: &Value) -> Vec<f64> {
    serde_json::from_value(v.clone()).expect("a list of numbers")
}

#[test]
fn energy_law_and_closed_loop_match_the_numpy_scipy_reference() {
    let p = AcrobotParams::default();
    // The defaults (with the kick), Drake's gains at |u| <= 20, and a heavier second link,
    // each with the horizon [s] over which the closed loops must agree to 1e-6. Drake's
    // gains in a 0.02 s sampled loop chatter between ±20 N·m (u_e ≈ 2 k_e E* ω2 near rest
    // is a high gain), which amplifies the integrators' 1e-12 differences to 1e-8 by
    // t = 0.92 s and 5.6e-3 later: a property of that loop, so its check stops at 0.5 s.
    let other = EnergySettings { k_e: 1.0, k_p: 20.0, k_d: 2.0, ..EnergySettings::default() };
    let cases = [
        (p, EnergySettings::default(), 5.0),
        (p, EnergySettings::drake(20.0), 0.5),
        (p.with_m2_scaled(1.3), other, 5.0),
    ];
    let mut rng = Rng(2024);
    let mut states: Vec<State> = (0..200)
        .map(|_| State::new(rng.range(-7.0, 7.0), rng.range(-4.0, 4.0), rng.range(-3.0, 3.0), rng.range(-3.0, 3.0)))
        .collect();
    states.extend([hanging_down(), upright(), State::new(0.0, 0.0, 0.0, 1e-9), State::new(3.0, -0.2, 0.5, -0.4)]);
    let x0 = State::new(0.05, 0.0, 0.0, 0.0);
    let (period, duration) = (0.02, 30.0);
    for (params, settings, horizon) in cases {
        let c = EnergySwingUp::new(params, settings).unwrap();
        let req = json!({
            "params": params_json(&params),
            "settings": settings_json(&settings),
            "states": states.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
            "closed_loop": {"x0": x0.as_slice(), "period": period, "duration": duration},
        });
        let peer = run_peer("energy_spong.py", &[], Some(&req.to_string()));
        let (u_ref, uu_ref, e_ref) = (floats(&peer["u"]), floats(&peer["u_unsat"]), floats(&peer["E"]));
        let (mut worst_u, mut worst_e) = (0.0_f64, 0.0_f64);
        let mut saturated = 0;
        for (i, x) in states.iter().enumerate() {
            let uu = c.unsaturated(x).expect("finite state");
            let du = (uu - uu_ref[i]).abs() / uu_ref[i].abs().max(1.0);
            assert!(du < 1e-10, "unsaturated u at {x:?}: {uu} vs {}", uu_ref[i]);
            assert!((c.law(x) - u_ref[i]).abs() <= 1e-10 * u_ref[i].abs().max(1.0), "u at {x:?}");
            let de = (c.energy_error(x) + c.desired_energy() - e_ref[i]).abs() / e_ref[i].abs().max(1.0);
            assert!(de < 1e-12, "E at {x:?}");
            worst_u = worst_u.max(du);
            worst_e = worst_e.max(de);
            saturated += usize::from(uu.abs() > settings.u_max);
        }

        // Sampled closed loop: our adaptive RK45 at tight tolerances vs scipy DOP853.
        let rk45 = Rk45Options { rtol: 1e-12, atol: 1e-12, ..Rk45Options::default() };
        let integrator = Integrator::Rk45 { rtol: rk45.rtol, atol: rk45.atol, max_step: rk45.max_step };
        let plant = Plant::new(params, integrator).unwrap();
        let mut ctrl = c;
        let opts = SampledOptions::new(period, duration).with_u_max(settings.u_max);
        let run = simulate_sampled(&plant, &mut ctrl, &x0, &opts).unwrap();
        let xs: Vec<Vec<f64>> = serde_json::from_value(peer["closed_loop"]["x"].clone()).unwrap();
        assert_eq!(xs.len(), run.x.len());
        let dev = |k: usize| (0..4).map(|i| (run.x[k][i] - xs[k][i]).abs()).fold(0.0, f64::max);
        let upto = |t_end: f64| (0..run.x.len()).filter(|&k| run.t[k] <= t_end + 1e-9).map(dev).fold(0.0, f64::max);
        let (dh, d5, d10, d30) = (upto(horizon), upto(5.0), upto(10.0), upto(30.0));
        eprintln!(
            "m2 = {}, k_e {} k_p {} k_d {} |u| <= {}: law worst rel {worst_u:.1e} ({saturated}/{} saturated), \
             E worst rel {worst_e:.1e}; closed loop max |x - x_scipy| up to 0.5 s {:.1e}, 5 s {d5:.1e}, \
             10 s {d10:.1e}, 30 s {d30:.1e}",
            params.m2,
            settings.k_e,
            settings.k_p,
            settings.k_d,
            settings.u_max,
            states.len(),
            upto(0.5)
        );
        assert!(dh < 1e-6, "closed loop deviates from scipy by {dh:e} within {horizon} s");
    }
}
