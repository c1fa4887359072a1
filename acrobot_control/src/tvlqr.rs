//! Time-varying LQR stabilization of a swing-up reference (TVLQR).
//!
//! Along a reference (x_ref(t), u_ref(t)) of [`crate::reference::Reference`] on
//! [t_0, T], the error e = x − x_ref(t), δu = u − u_ref(t) obeys, to first order,
//! ė = A(t) e + B(t) δu with the model's analytic Jacobians
//! (A, B) = ∂f/∂(x, u) at (x_ref(t), u_ref(t)) ([`acrobot_sim::model::jacobians`]).
//! The finite-horizon cost
//!
//! ```text
//! J = eᵀ(T) S_f e(T) + ∫_t^T (eᵀ Q e + R δu²) dτ
//! ```
//!
//! is minimized by δu = −K(t) e, K(t) = R⁻¹ B(t)ᵀ S(t), where S solves the Riccati
//! differential equation backward from S(T) = S_f:
//!
//! ```text
//! −Ṡ = Aᵀ S + S A − S B R⁻¹ Bᵀ S + Q,     S(T) = S_f.
//! ```
//!
//! S_f is by default the stabilizing CARE solution of the upright LQR with the same
//! (Q, R) ([`crate::lqr`]), so that K is continuous at T where the controller hands
//! over to that LQR ([`TvlqrTerminal`]).
//!
//! # Discretization
//!
//! Every knot interval [t_k, t_{k+1}] of the reference is split into M =
//! [`TvlqrSettings::steps_per_interval`] equal steps of length η = (t_{k+1} − t_k)/M,
//! and the ODE is integrated backward by classical RK4 on that grid, g(τ, S) =
//! −(Aᵀ S + S A − S B R⁻¹ Bᵀ S + Q):
//!
//! ```text
//! k1 = g(τ, S),  k2 = g(τ − η/2, S − η/2 k1),  k3 = g(τ − η/2, S − η/2 k2),  k4 = g(τ − η, S − η k3)
//! S(τ − η) = S(τ) − η/6 (k1 + 2 k2 + 2 k3 + k4)
//! ```
//!
//! The steps never straddle a knot, where u_ref (zoh) jumps and with it A(t): inside
//! interval k, x_ref and u_ref are evaluated one-sidedly on that interval
//! ([`Reference::x_on_interval`], [`Reference::u_on_interval`]; x_ref is the model's
//! flow from the left knot, so its value at t_{k+1} is the flow's left limit). S is
//! symmetrized after every step. K_j = R⁻¹ B(x_ref(τ_j))ᵀ S_j is stored at the grid
//! points τ_j (at a knot t_k with the knot state x_k; at T with the last interval's
//! left limit) and interpolated linearly between them.
//!
//! Measured on the shipped T = 5 s, N = 100 swing-up against scipy's DOP853
//! integration of the same ODE (`tests/tests/tvlqr_reference.rs`): with the default
//! M = 20 the grid gains agree to 1.5e-7 relative (R = 1; 2.0e-8 with R = 0.1), with
//! M = 80 to 6.3e-10 (the 4th-order RK4 rate); linear interpolation at mid-step
//! times adds up to 1e-4.
//!
//! # Controller
//!
//! [`TvlqrController`] applies, with angles of the error wrapped to [−π, π)
//! ([`acrobot_sim::metrics::state_error`]) and the result clamped to ±u_max,
//!
//! ```text
//! t < T:  u = u_ref(t) − K(t) wrap(x − x_ref(t))          mode `Swingup`
//! t ≥ T:  u = u* − K_lqr wrap(x − x*),  x* = [π, 0, 0, 0]   mode `Stabilize`
//! ```
//!
//! (before t_0 the first grid gain and x_ref(t_0), u_ref(t_0) are used). A non-finite
//! state or time returns the finite fallback sat(u_ref(t)) (sat(u*) after T, 0 for a
//! non-finite t) with [`SolverStatus::InvalidInput`]; it never panics.
//!
//! **Robustness.** The shipped reference uses the full ±5 N·m for most of the swing,
//! so the feedback has no torque margin there: in the sampled loop (period 0.02 s,
//! RK4 plant) the nominal plant ends at upright to ~1e-12, but with m2 scaled by 0.9,
//! 1.05 or 1.1 the swing-up fails (final state far from upright) for each of
//! (Q, R) = (diag(10, 10, 1, 1), 0.1 | 1 | 10) and (diag(100, 100, 10, 10), 0.1);
//! `tests/tvlqr_closed_loop.rs` records the m2 ×1.1 case.

use acrobot_sim::metrics::state_error;
use acrobot_sim::model::{jacobians, upright, State};
use acrobot_sim::{Control, Controller, Mode, SolverStatus};
use nalgebra::{Matrix4, RowVector4, Vector4};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::lqr::{LqrController, LqrError, LqrSolution};
use crate::reference::Reference;

/// Why no TVLQR could be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TvlqrError {
    #[error("invalid TVLQR settings: {0}")]
    InvalidSettings(String),
    #[error("upright LQR (terminal cost / final stabilizer) failed: {0}")]
    Lqr(#[from] LqrError),
    #[error("the Riccati integration became non-finite at t = {t}")]
    Diverged { t: f64 },
}

/// Source of the terminal cost S(T) = S_f.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TvlqrTerminal {
    /// The CARE solution S of the upright LQR with the settings' (Q, R).
    UprightLqr,
    /// A fixed symmetric positive semidefinite S_f.
    Fixed { s: Matrix4<f64> },
}

/// TVLQR settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TvlqrSettings {
    /// State error weight Q (symmetric positive semidefinite); also the upright LQR's.
    pub q: Matrix4<f64>,
    /// Input weight R > 0; also the upright LQR's.
    pub r: f64,
    pub terminal: TvlqrTerminal,
    /// RK4 steps per knot interval of the reference (≥ 1).
    pub steps_per_interval: usize,
    /// Torque limit |u| ≤ u_max [N·m].
    pub u_max: f64,
}

impl Default for TvlqrSettings {
    /// Q = diag(10, 10, 1, 1), R = 1 (the project's LQR weights), S_f from the
    /// upright LQR, 20 RK4 steps per knot interval (2.5 ms on the T = 5 s, N = 100
    /// swing-up), u_max = 5 N·m.
    fn default() -> Self {
        Self {
            q: crate::lqr::diag_q(&[10.0, 10.0, 1.0, 1.0]).expect("positive weights"),
            r: 1.0,
            terminal: TvlqrTerminal::UprightLqr,
            steps_per_interval: 20,
            u_max: 5.0,
        }
    }
}

fn check_psd(name: &str, m: &Matrix4<f64>) -> Result<(), TvlqrError> {
    let bad = |msg: String| Err(TvlqrError::InvalidSettings(msg));
    if m.iter().any(|v| !v.is_finite()) {
        return bad(format!("{name} has non-finite entries"));
    }
    let scale = 1.0 + m.abs().max();
    if (m - m.transpose()).abs().max() > 1e-9 * scale {
        return bad(format!("{name} is not symmetric"));
    }
    let min_ev = m.symmetric_eigenvalues().min();
    if min_ev < -1e-9 * scale {
        return bad(format!("{name} is not positive semidefinite (eigenvalue {min_ev:e})"));
    }
    Ok(())
}

impl TvlqrSettings {
    /// Every field checked; the error names the bad one.
    pub fn validate(&self) -> Result<(), TvlqrError> {
        check_psd("q", &self.q)?;
        if !(self.r.is_finite() && self.r > 0.0) {
            return Err(TvlqrError::InvalidSettings(format!("r = {} must be finite and > 0", self.r)));
        }
        if let TvlqrTerminal::Fixed { s } = &self.terminal {
            check_psd("terminal.s", s)?;
        }
        if self.steps_per_interval == 0 || self.steps_per_interval > 100_000 {
            return Err(TvlqrError::InvalidSettings(format!(
                "steps_per_interval = {} must be in 1..=100000",
                self.steps_per_interval
            )));
        }
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return Err(TvlqrError::InvalidSettings(format!("u_max = {} must be finite and > 0", self.u_max)));
        }
        Ok(())
    }
}

/// The Riccati solution on the grid: times τ_j, S(τ_j) and K(τ_j).
#[derive(Clone, Debug, PartialEq)]
pub struct TvlqrGains {
    /// Grid times, strictly increasing: t_0 … T, M points per knot interval plus T.
    pub t: Vec<f64>,
    /// S(τ_j), symmetric.
    pub s: Vec<Matrix4<f64>>,
    /// K(τ_j) = R⁻¹ B(τ_j)ᵀ S(τ_j).
    pub k: Vec<RowVector4<f64>>,
}

impl TvlqrGains {
    /// K(t) by linear interpolation on the grid (the end values held outside it).
    pub fn gain(&self, t: f64) -> RowVector4<f64> {
        let n = self.t.len();
        if !t.is_finite() || t <= self.t[0] {
            return self.k[0];
        }
        if t >= self.t[n - 1] {
            return self.k[n - 1];
        }
        let j = self.t.partition_point(|&tj| tj <= t).saturating_sub(1).min(n - 2);
        let s = (t - self.t[j]) / (self.t[j + 1] - self.t[j]);
        self.k[j] * (1.0 - s) + self.k[j + 1] * s
    }
}

/// −Ṡ = AᵀS + SA − SBR⁻¹BᵀS + Q, returned as Ṡ.
fn riccati_rhs(a: &Matrix4<f64>, b: &Vector4<f64>, q: &Matrix4<f64>, r: f64, s: &Matrix4<f64>) -> Matrix4<f64> {
    let ats = a.transpose() * s;
    let sb = s * b;
    -(ats + ats.transpose() - sb * sb.transpose() / r + q)
}

/// Integrate the Riccati ODE backward along `reference` (see the module docs).
pub fn solve_tvlqr(reference: &Reference, settings: &TvlqrSettings) -> Result<(TvlqrGains, LqrSolution), TvlqrError> {
    settings.validate()?;
    let params = *reference.params();
    let (_, lqr) = LqrController::upright_with_solution(&params, &settings.q, settings.r, Some(settings.u_max))?;
    let s_final = match &settings.terminal {
        TvlqrTerminal::UprightLqr => lqr.s,
        TvlqrTerminal::Fixed { s } => 0.5 * (s + s.transpose()),
    };
    let (q, r, m) = (settings.q, settings.r, settings.steps_per_interval);
    let knots = reference.knots();
    let n = reference.intervals();
    let len = n * m + 1;
    let mut t = vec![0.0; len];
    let mut s_grid = vec![Matrix4::zeros(); len];
    let mut k_grid = vec![RowVector4::zeros(); len];
    let jac =
        |k: usize, tau: f64| jacobians(&params, &reference.x_on_interval(k, tau), reference.u_on_interval(k, tau));
    let mut s = s_final;
    t[len - 1] = knots[n];
    s_grid[len - 1] = s;
    k_grid[len - 1] = (jac(n - 1, knots[n]).1.transpose() * s) / r;
    for k in (0..n).rev() {
        let (t0, t1) = (knots[k], knots[k + 1]);
        let eta = (t1 - t0) / m as f64;
        // Jacobians at the right end of the current step, reused as the next step's left end.
        let mut ab_hi = jac(k, t1);
        for j in (0..m).rev() {
            let tau_hi = t0 + (j + 1) as f64 * eta;
            let tau_lo = if j == 0 { t0 } else { t0 + j as f64 * eta };
            let tau_hi = if j + 1 == m { t1 } else { tau_hi };
            let ab_mid = jac(k, 0.5 * (tau_lo + tau_hi));
            let ab_lo = jac(k, tau_lo);
            let h = tau_hi - tau_lo;
            let k1 = riccati_rhs(&ab_hi.0, &ab_hi.1, &q, r, &s);
            let k2 = riccati_rhs(&ab_mid.0, &ab_mid.1, &q, r, &(s - k1 * (0.5 * h)));
            let k3 = riccati_rhs(&ab_mid.0, &ab_mid.1, &q, r, &(s - k2 * (0.5 * h)));
            let k4 = riccati_rhs(&ab_lo.0, &ab_lo.1, &q, r, &(s - k3 * h));
            let next = s - (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            s = 0.5 * (next + next.transpose());
            if s.iter().any(|v| !v.is_finite()) {
                return Err(TvlqrError::Diverged { t: tau_lo });
            }
            let idx = k * m + j;
            t[idx] = tau_lo;
            s_grid[idx] = s;
            k_grid[idx] = (ab_lo.1.transpose() * s) / r;
            ab_hi = ab_lo;
        }
    }
    Ok((TvlqrGains { t, s: s_grid, k: k_grid }, lqr))
}

/// The TVLQR tracker of a reference, handing over to the upright LQR at its end.
#[derive(Clone, Debug)]
pub struct TvlqrController {
    reference: Reference,
    gains: TvlqrGains,
    lqr: LqrSolution,
    settings: TvlqrSettings,
    x_eq: State,
    u_eq: f64,
}

impl TvlqrController {
    /// Solve the Riccati ODE along `reference` and build the controller.
    pub fn new(reference: Reference, settings: TvlqrSettings) -> Result<Self, TvlqrError> {
        let (gains, lqr) = solve_tvlqr(&reference, &settings)?;
        let u_eq = crate::linearize::upright_equilibrium(reference.params()).u;
        Ok(Self { reference, gains, lqr, settings, x_eq: upright(), u_eq })
    }

    pub fn settings(&self) -> &TvlqrSettings {
        &self.settings
    }
    pub fn u_max(&self) -> f64 {
        self.settings.u_max
    }
    pub fn reference(&self) -> &Reference {
        &self.reference
    }
    /// The Riccati solution and gains on the grid.
    pub fn gains(&self) -> &TvlqrGains {
        &self.gains
    }
    /// K(t) (interpolated) before T, the upright LQR gain from T on.
    pub fn gain(&self, t: f64) -> RowVector4<f64> {
        if t.is_finite() && t >= self.reference.t_end() {
            self.lqr.k
        } else {
            self.gains.gain(t)
        }
    }
    /// The upright LQR used after T (and as S_f by default).
    pub fn upright_lqr(&self) -> &LqrSolution {
        &self.lqr
    }

    /// The unsaturated law and its mode at (t, x); `None` for non-finite input or output.
    fn law(&self, t: f64, x: &State) -> Option<(f64, Mode)> {
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let (u, mode) = if t >= self.reference.t_end() {
            (self.u_eq - (self.lqr.k * state_error(x, &self.x_eq))[0], Mode::Stabilize)
        } else {
            let e = state_error(x, &self.reference.x(t));
            (self.reference.u(t) - (self.gains.gain(t) * e)[0], Mode::Swingup)
        };
        u.is_finite().then_some((u, mode))
    }

    fn fallback(&self, t: f64) -> Control {
        let (u, mode) = if !t.is_finite() {
            (0.0, Mode::Swingup)
        } else if t >= self.reference.t_end() {
            (self.u_eq, Mode::Stabilize)
        } else {
            (self.reference.u(t), Mode::Swingup)
        };
        Control::new(u, mode).saturated(self.settings.u_max).with_status(SolverStatus::InvalidInput, 0.0)
    }
}

impl Controller for TvlqrController {
    fn control(&mut self, t: f64, x: &State) -> Control {
        match self.law(t, x) {
            Some((u, mode)) => Control::new(u, mode).saturated(self.settings.u_max),
            None => self.fallback(t),
        }
    }

    fn name(&self) -> &str {
        "tvlqr"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{Hold, ReferenceTrajectory};
    use acrobot_sim::AcrobotParams;

    /// A short reference that sits at upright with u = 0: A, B are constant, so the
    /// Riccati solution started at the CARE solution must stay there.
    fn resting_reference() -> Reference {
        let n = 10;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * 0.1).collect();
        let x = vec![[std::f64::consts::PI, 0.0, 0.0, 0.0]; n + 1];
        let (hold, params, solver) = (Hold::Zoh, AcrobotParams::default(), serde_json::Value::Null);
        let traj = ReferenceTrajectory { t, x, u: vec![0.0; n], hold, params, solver };
        Reference::new(&traj).unwrap()
    }

    #[test]
    fn care_solution_is_a_fixed_point_of_the_riccati_ode() {
        let r = resting_reference();
        let (gains, lqr) = solve_tvlqr(&r, &TvlqrSettings::default()).unwrap();
        assert_eq!(gains.t.len(), 10 * 20 + 1);
        for (s, k) in gains.s.iter().zip(&gains.k) {
            assert!((s - lqr.s).norm() <= 1e-9 * lqr.s.norm(), "S drifted: {}", (s - lqr.s).norm());
            assert!((k - lqr.k).norm() <= 1e-9 * lqr.k.norm());
        }
    }

    #[test]
    fn zero_terminal_cost_grows_toward_the_care_solution() {
        // From S(T) = 0 the backward solution increases monotonically toward the CARE S.
        let r = resting_reference();
        let settings = TvlqrSettings { terminal: TvlqrTerminal::Fixed { s: Matrix4::zeros() }, ..Default::default() };
        let (gains, lqr) = solve_tvlqr(&r, &settings).unwrap();
        let last = gains.s.len() - 1;
        assert_eq!(gains.s[last], Matrix4::zeros());
        let gap = |s: &Matrix4<f64>| (lqr.s - s).symmetric_eigenvalues().min();
        // CARE S − S(t) stays positive semidefinite and shrinks going backward.
        for j in 0..last {
            assert!(gap(&gains.s[j]) >= -1e-9 * lqr.s.norm(), "S(t) above the CARE solution at j = {j}");
        }
        assert!((lqr.s - gains.s[0]).norm() < (lqr.s - gains.s[last / 2]).norm());
    }

    #[test]
    fn gains_interpolate_linearly_and_hold_outside() {
        let gains = TvlqrGains {
            t: vec![0.0, 1.0, 3.0],
            s: vec![Matrix4::zeros(); 3],
            k: vec![RowVector4::zeros(), RowVector4::new(1.0, 2.0, 3.0, 4.0), RowVector4::new(3.0, 2.0, 1.0, 0.0)],
        };
        assert_eq!(gains.gain(-1.0), gains.k[0]);
        assert_eq!(gains.gain(0.5), RowVector4::new(0.5, 1.0, 1.5, 2.0));
        assert_eq!(gains.gain(2.0), RowVector4::new(2.0, 2.0, 2.0, 2.0));
        assert_eq!(gains.gain(7.0), gains.k[2]);
        assert_eq!(gains.gain(f64::NAN), gains.k[0]);
    }

    #[test]
    fn settings_errors_name_the_field() {
        let bad = |s: TvlqrSettings, field: &str| {
            let msg = s.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{msg} does not name {field}");
        };
        let d = TvlqrSettings::default();
        bad(TvlqrSettings { r: 0.0, ..d.clone() }, "r =");
        bad(TvlqrSettings { r: f64::NAN, ..d.clone() }, "r =");
        bad(TvlqrSettings { u_max: -1.0, ..d.clone() }, "u_max");
        bad(TvlqrSettings { steps_per_interval: 0, ..d.clone() }, "steps_per_interval");
        bad(TvlqrSettings { q: -Matrix4::identity(), ..d.clone() }, "q is not positive");
        let mut asym = Matrix4::identity();
        asym[(0, 1)] = 1.0;
        bad(TvlqrSettings { q: asym, ..d.clone() }, "q is not symmetric");
        let terminal = TvlqrTerminal::Fixed { s: Matrix4::from_element(f64::NAN) };
        bad(TvlqrSettings { terminal, ..d.clone() }, "terminal.s");
        assert!(d.validate().is_ok());
    }

    #[test]
    fn bad_state_gets_a_finite_fallback_and_never_nan() {
        let mut c = TvlqrController::new(resting_reference(), TvlqrSettings::default()).unwrap();
        let nan = State::new(f64::NAN, 0.0, 0.0, 0.0);
        for t in [0.0, 0.5, 2.0, f64::NAN, f64::INFINITY] {
            let out = c.control(t, &nan);
            assert!(out.u.is_finite() && out.u.abs() <= c.u_max());
            assert_eq!(out.status, SolverStatus::InvalidInput);
        }
        let out = c.control(f64::NAN, &upright());
        assert_eq!(out.status, SolverStatus::InvalidInput);
        // Huge but finite states saturate.
        let out = c.control(0.3, &State::new(1e300, -1e300, 1e300, 1e300));
        assert!(out.u.is_finite() && out.u.abs() <= 5.0);
        // Modes and the hand-over to the upright LQR at T.
        assert_eq!(c.control(0.5, &upright()).mode, Mode::Swingup);
        let after = c.control(1.5, &State::new(std::f64::consts::PI + 0.01, 0.0, 0.0, 0.0));
        assert_eq!(after.mode, Mode::Stabilize);
        let expect = -(c.upright_lqr().k * State::new(0.01, 0.0, 0.0, 0.0))[0];
        assert!((after.u - expect.clamp(-5.0, 5.0)).abs() < 1e-9);
        assert_eq!(c.gain(1.5), c.upright_lqr().k);
    }
}
