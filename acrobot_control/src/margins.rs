//! Stability margins of a state-feedback loop broken at the plant input, and the delay margin
//! of the upright LQR (issue 16: where the two-host sweep should break).
//!
//! # The loop
//! With ẋ = A x + B u and u = −K x, cut the loop at the input: the signal that goes round is
//!
//! ```text
//! L(s) = K (sI − A)⁻¹ B          (SISO: B is 4×1, K is 1×4),
//! ```
//!
//! and the closed loop is the negative-feedback loop 1 + L(s) = 0, i.e. det(sI − A + BK) = 0.
//! A **gain crossover** ω_c is a frequency with |L(jω_c)| = 1; its **phase margin** is
//! PM = (∠L(jω_c) mod 360°) − 180° (python-control's convention, so PM ∈ [−180°, 180°)).
//! A pure delay e^{−sτ} in the loop keeps the gain and turns the phase by −ωτ, so the loop
//! reaches −1 at that crossover once ω_c τ = PM: the **delay margin** is
//!
//! ```text
//! τ = min over the crossovers of PM / ω_c     (PM in rad; a negative PM adds 2π / ω_c).
//! ```
//!
//! # Sampled with a zero-order hold
//! The controller on the DDS graph samples x every T and holds u for a period: the loop is
//! L_d(z) = K (zI − A_d)⁻¹ B_d with (A_d, B_d) the exact ZOH discretization
//! ([`crate::mpc::discretize::zoh`]), evaluated on z = e^{jωT}, 0 < ω < π/T. Its margins are
//! found the same way; the delay margin τ_d = PM_d / ω_cd is then the **extra** delay, on top
//! of the sampling, that the sampled loop still tolerates (a delay of an integer number of
//! periods n T multiplies L_d by z⁻ⁿ). The difference τ − τ_d is what the one-period sampling
//! already uses of the continuous loop's margin (the ZOH acts roughly as a delay of T/2).
//!
//! # Method
//! Crossovers are bracketed on a logarithmic frequency grid (|L| − 1 changes sign between two
//! points) and refined by bisection in log ω to a relative 1e−12; L(jω) is one complex 4×4
//! LU solve per frequency. The grid is [`MarginSettings::points`] points between
//! [`MarginSettings::omega_min`] and `omega_max` (continuous) or π/T (sampled); a crossover
//! narrower than the grid spacing would be missed (the LQR loops here have one, near 10 rad/s).
//! Checked against python-control's `stability_margins` in `tests/tests/margins_reference.rs`.

use nalgebra::{Complex, Matrix4, RowVector4, Vector4};
use serde::Serialize;

use crate::linearize::{linearize, upright_equilibrium};
use crate::lqr::{diag_q, lqr, LqrError};

/// Why the margins could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum MarginError {
    #[error("{field}: {reason}")]
    BadField { field: String, reason: String },
    #[error("LQR: {0}")]
    Lqr(#[from] LqrError),
}

/// The frequency grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarginSettings {
    /// Lowest frequency searched [rad/s].
    pub omega_min: f64,
    /// Highest frequency searched in continuous time [rad/s] (sampled: π/T).
    pub omega_max: f64,
    /// Grid points (log-spaced).
    pub points: usize,
}

impl Default for MarginSettings {
    fn default() -> Self {
        Self { omega_min: 1e-3, omega_max: 1e4, points: 4000 }
    }
}

/// One gain crossover.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Crossover {
    /// ω_c [rad/s].
    pub omega_rad_s: f64,
    /// PM [deg], python-control's convention.
    pub phase_margin_deg: f64,
    /// PM / ω_c [s] (+ 2π / ω_c when PM < 0).
    pub delay_margin_s: f64,
}

/// The margins of one loop: every crossover, and the binding one (smallest delay margin).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoopMargins {
    pub crossovers: Vec<Crossover>,
    /// The crossover with the smallest delay margin (None: |L| never crosses 1 on the grid).
    pub binding: Option<Crossover>,
}

impl LoopMargins {
    /// The delay margin [s] (∞ without a crossover: the delay never brings |L| = 1 to −1).
    pub fn delay_margin_s(&self) -> f64 {
        self.binding.map_or(f64::INFINITY, |c| c.delay_margin_s)
    }
}

/// The upright LQR's margins, continuous and sampled.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LqrMargins {
    /// u = −K x.
    pub k: [f64; 4],
    pub continuous: LoopMargins,
    /// The ZOH period T [s].
    pub period_s: f64,
    pub sampled: LoopMargins,
    /// τ − τ_d: the part of the continuous delay margin the sampling uses [s].
    pub sampling_uses_s: f64,
}

/// L(jω) = K (jωI − A)⁻¹ B.
pub fn loop_response(a: &Matrix4<f64>, b: &Vector4<f64>, k: &RowVector4<f64>, s: Complex<f64>) -> Complex<f64> {
    let m: Matrix4<Complex<f64>> = Matrix4::identity() * s - a.map(|v| Complex::new(v, 0.0));
    let bc = b.map(|v| Complex::new(v, 0.0));
    match m.lu().solve(&bc) {
        Some(x) => (0..4).map(|i| Complex::new(k[i], 0.0) * x[i]).sum(),
        // s is an eigenvalue of A: the response is unbounded there.
        None => Complex::new(f64::INFINITY, 0.0),
    }
}

fn check(a: &Matrix4<f64>, b: &Vector4<f64>, k: &RowVector4<f64>, s: &MarginSettings) -> Result<(), MarginError> {
    let bad = |field: &str, reason: &str| Err(MarginError::BadField { field: field.into(), reason: reason.into() });
    if a.iter().any(|v| !v.is_finite()) {
        return bad("a", "must be finite");
    }
    if b.iter().any(|v| !v.is_finite()) {
        return bad("b", "must be finite");
    }
    if k.iter().any(|v| !v.is_finite()) {
        return bad("k", "must be finite");
    }
    if !(s.omega_min.is_finite() && s.omega_min > 0.0) {
        return bad("omega_min", "must be finite and > 0");
    }
    if !(s.omega_max.is_finite() && s.omega_max > s.omega_min) {
        return bad("omega_max", "must be finite and > omega_min");
    }
    if s.points < 2 {
        return bad("points", "must be >= 2");
    }
    Ok(())
}

/// Crossovers of |resp(ω)| = 1 on [lo, hi], bracketed on a log grid then bisected.
fn crossovers(resp: impl Fn(f64) -> Complex<f64>, lo: f64, hi: f64, points: usize) -> LoopMargins {
    let f = |w: f64| resp(w).norm().ln();
    let (llo, lhi) = (lo.ln(), hi.ln());
    let grid: Vec<f64> = (0..points).map(|i| llo + (lhi - llo) * i as f64 / (points - 1) as f64).collect();
    let mut out = Vec::new();
    for w in grid.windows(2) {
        let (mut a, mut b) = (w[0], w[1]);
        let (fa, fb) = (f(a.exp()), f(b.exp()));
        if !(fa.is_finite() && fb.is_finite()) || (fa > 0.0) == (fb > 0.0) {
            continue;
        }
        let up = fa < 0.0;
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if (f(m.exp()) < 0.0) == up {
                a = m;
            } else {
                b = m;
            }
            if b - a < 1e-12 {
                break;
            }
        }
        let omega = (0.5 * (a + b)).exp();
        let l = resp(omega);
        let pm_deg = l.arg().to_degrees().rem_euclid(360.0) - 180.0;
        let mut dm = pm_deg.to_radians() / omega;
        if dm < 0.0 {
            dm += 2.0 * std::f64::consts::PI / omega;
        }
        out.push(Crossover { omega_rad_s: omega, phase_margin_deg: pm_deg, delay_margin_s: dm });
    }
    let binding = out.iter().copied().min_by(|x, y| x.delay_margin_s.total_cmp(&y.delay_margin_s));
    LoopMargins { crossovers: out, binding }
}

/// Margins of the continuous loop L(s) = K (sI − A)⁻¹ B.
pub fn loop_margins(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    k: &RowVector4<f64>,
    s: &MarginSettings,
) -> Result<LoopMargins, MarginError> {
    check(a, b, k, s)?;
    Ok(crossovers(|w| loop_response(a, b, k, Complex::new(0.0, w)), s.omega_min, s.omega_max, s.points))
}

/// Margins of the loop sampled every `period` with a zero-order hold, L_d(e^{jωT}).
pub fn sampled_loop_margins(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    k: &RowVector4<f64>,
    period: f64,
    s: &MarginSettings,
) -> Result<LoopMargins, MarginError> {
    check(a, b, k, s)?;
    if !(period.is_finite() && period > 0.0) {
        return Err(MarginError::BadField { field: "period".into(), reason: "must be finite and > 0".into() });
    }
    let (ad, bd) = crate::mpc::discretize::zoh(a, b, period);
    let nyquist = std::f64::consts::PI / period;
    let hi = nyquist * (1.0 - 1e-9);
    if s.omega_min >= hi {
        return Err(MarginError::BadField { field: "omega_min".into(), reason: "must be below π / period".into() });
    }
    let resp = |w: f64| loop_response(&ad, &bd, k, Complex::from_polar(1.0, w * period));
    Ok(crossovers(resp, s.omega_min, hi, s.points))
}

/// The upright LQR of the study (diagonal `q`, `r`) on `params`: K and its margins, continuous
/// and sampled every `period` (ZOH).
pub fn upright_lqr_margins(
    params: &acrobot_sim::AcrobotParams,
    q: [f64; 4],
    r: f64,
    period: f64,
) -> Result<LqrMargins, MarginError> {
    let eq = upright_equilibrium(params);
    let lin = linearize(params, &acrobot_sim::State::from(eq.x), eq.u);
    let sol = lqr(&lin.a, &lin.b, &diag_q(&q)?, r)?;
    let s = MarginSettings::default();
    let continuous = loop_margins(&lin.a, &lin.b, &sol.k, &s)?;
    let sampled = sampled_loop_margins(&lin.a, &lin.b, &sol.k, period, &s)?;
    let sampling_uses_s = continuous.delay_margin_s() - sampled.delay_margin_s();
    Ok(LqrMargins {
        k: [sol.k[0], sol.k[1], sol.k[2], sol.k[3]],
        continuous,
        period_s: period,
        sampled,
        sampling_uses_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order loop L(s) = k / (s + a): |L| = 1 at ω = √(k² − a²), ∠L = −atan(ω / a).
    #[test]
    fn first_order_loop_has_the_closed_form_margins() {
        // Embed ẋ1 = −a x1 + u, K = [k, 0, 0, 0] with three decoupled stable states.
        let (a1, k1) = (2.0, 5.0);
        let a = Matrix4::from_diagonal(&Vector4::new(-a1, -1.0, -1.0, -1.0));
        let b = Vector4::new(1.0, 0.0, 0.0, 0.0);
        let k = RowVector4::new(k1, 0.0, 0.0, 0.0);
        let m = loop_margins(&a, &b, &k, &MarginSettings::default()).unwrap();
        let wc = (k1 * k1 - a1 * a1).sqrt();
        let pm = 180.0 - (wc / a1).atan().to_degrees();
        let c = m.binding.unwrap();
        assert!((c.omega_rad_s - wc).abs() < 1e-9 * wc, "{c:?} vs {wc}");
        assert!((c.phase_margin_deg - pm).abs() < 1e-8, "{c:?} vs {pm}");
        assert!((c.delay_margin_s - pm.to_radians() / wc).abs() < 1e-9);
    }

    #[test]
    fn sampling_uses_part_of_the_upright_lqr_margin() {
        let p = acrobot_sim::AcrobotParams::default();
        let m = upright_lqr_margins(&p, [10.0, 10.0, 1.0, 1.0], 1.0, 0.02).unwrap();
        let (tc, td) = (m.continuous.delay_margin_s(), m.sampled.delay_margin_s());
        assert!(tc.is_finite() && td.is_finite() && td > 0.0 && td < tc, "{m:?}");
        // The ZOH is close to half a period of delay.
        assert!((m.sampling_uses_s - 0.01).abs() < 0.005, "{m:?}");
    }

    #[test]
    fn bad_input_names_the_field() {
        let a = Matrix4::identity();
        let b = Vector4::new(1.0, 0.0, 0.0, 0.0);
        let k = RowVector4::new(f64::NAN, 0.0, 0.0, 0.0);
        let e = loop_margins(&a, &b, &k, &MarginSettings::default()).unwrap_err();
        assert!(e.to_string().starts_with("k:"), "{e}");
        let k = RowVector4::new(1.0, 0.0, 0.0, 0.0);
        let e = sampled_loop_margins(&a, &b, &k, 0.0, &MarginSettings::default()).unwrap_err();
        assert!(e.to_string().starts_with("period:"), "{e}");
    }
}
