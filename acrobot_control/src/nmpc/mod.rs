//! Tracking NMPC on the full nonlinear model by SQP real-time iterations (Diehl's RTI).
//!
//! **Problem** (horizon N intervals of the control period h, τ_k = t + k h, measured state x̂):
//!
//! ```text
//! min  Σ_{k<N} h [ e_kᵀ Q e_k + R (u_k − ū_k)² ] + e_Nᵀ P(τ_N) e_N,     e_k = x_k − x_ref(τ_k)
//! s.t. x_0 = x̂,   x_{k+1} = F(x_k, u_k),   |u_k| ≤ u_max
//! ```
//!
//! with F the RK4 flow of the model over one period with the input held (zero-order hold,
//! `substeps` RK4 steps, [`shooting`]), ū_k the mean of u_ref over the interval and P(τ_N) the
//! TVLQR S of the reference at τ_N (the upright LQR's S past the reference's end; [`horizon`]).
//! The h-weighted stage cost approximates ∫ eᵀQe + R du² dt, so the continuous S is the
//! consistent terminal cost. Angle errors are wrapped ([`state_error`]) where x̂ enters.
//!
//! **One RTI per control period.** The primal (x̄_0 … x̄_N, ū_0 … ū_{N−1}) is kept between steps.
//!
//! 1. *Preparation* ([`NmpcController::prepare`], needs t only): shift the previous primal by one
//!    period (x̄_k ← x̄_{k+1}, ū_k ← ū_{k+1}, ū_{N−1} kept, x̄_N ← F(x̄_N, ū_{N−1})): the warm start;
//!    linearize the multiple-shooting constraints at it with the exact RK4 sensitivities,
//!    x_{k+1} ≈ F̄_k + A_k δx_k + B_k δu_k, defect d_k = F̄_k − x̄_{k+1}.
//! 2. *Feedback* ([`NmpcController::feedback`], needs x̂): condense with δx_0 = x̂ − x̄_0 and
//!    solve the Gauss–Newton QP (the cost is quadratic, so its Hessian is exact), apply u_0.
//!
//! In error coordinates z_k = x̄_k + δx_k − x_ref(τ_k), v_k = ū_k + δu_k − u_ref,k the linearized
//! problem is exactly the LTV-MPC's condensed box QP ([`crate::mpc::qp::CondensedQp`]):
//!
//! ```text
//! z_0 = wrap(x̂ − x_ref(τ_0)),   z_{k+1} = A_k z_k + B_k v_k + c_k,
//! c_k = d_k + e_{k+1} − A_k e_k − B_k w_k,   e_k = x̄_k − x_ref(τ_k),  w_k = ū_k − u_ref,k
//! −u_max − u_ref,k ≤ v_k ≤ u_max − u_ref,k
//! ```
//!
//! solved by the project's active-set solver [`crate::mpc::boxqp`], warm-started from w (the
//! shifted plan: at a converged, unperturbed RTI it is the solution, one subproblem solve), or by
//! Clarabel (setting `qp`). The full step gives the new primal: u_k = u_ref,k + v_k and x̄_k =
//! x_ref(τ_k) + z_k along the linear prediction (the shooting gaps close over the next iterations,
//! as in every SQP-RTI). Both phase times are reported ([`NmpcStepInfo`]); measured on the
//! swing-up (`benches/nmpc.rs`, N = 50, M = 2): preparation median 0.058 ms (4·M·N = 400 model
//! evaluations with Jacobians), feedback 0.081 ms, so a real-time loop that runs `prepare` right
//! after sending u_0 answers a new measurement in the feedback time alone.
//!
//! **Converged solution.** [`NmpcController::solve_to_convergence`] repeats the iteration at a
//! fixed (t, x̂) without shifting: a plain Gauss–Newton SQP on the same problem, used by the tests
//! against CasADi + IPOPT.
//!
//! **Honest failure.** A QP that fails (status not solved: iteration cap `max_qp_iter`, optional
//! wall-time budget `max_time_s`, numerical error, non-finite solution) leaves the shifted primal
//! in place and applies its first input — the previous plan's next input — with the QP's status;
//! [`NmpcStats::fallbacks`] counts them. Without a previous plan (first step, time jump) the
//! fallback is sat(ū_0) of the reference. A non-finite t or x̂ returns
//! [`SolverStatus::InvalidInput`] with sat(u_ref(t)) (0 for a non-finite t) and drops the plan.
//! Never NaN, never a panic.
//!
//! **Real-time discipline.** Every buffer and the QP solver are created in
//! [`NmpcController::new`]; a step writes in place.

mod horizon;
pub mod shooting;

use std::time::Instant;

use acrobot_sim::controller::{Control, Controller, Mode, SolverStatus};
use acrobot_sim::metrics::state_error;
use acrobot_sim::model::State;
use acrobot_sim::AcrobotParams;
use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::mpc::qp::{CondensedQp, QpBackend};
use crate::reference::Reference;
use crate::tvlqr::{solve_tvlqr, TvlqrSettings};
use horizon::{HorizonTable, TerminalSource, Window};

/// QP wall-time cap used when the settings give none (large: the iteration cap decides).
const NO_TIME_CAP_S: f64 = 1e6;

/// Errors constructing an NMPC controller (messages name the field).
#[derive(Debug, Error)]
pub enum NmpcError {
    #[error("invalid NMPC settings: {field}: {reason}")]
    InvalidSettings { field: &'static str, reason: String },
    #[error("terminal weight: {0}")]
    Terminal(String),
    #[error("QP solver setup failed: {0}")]
    Solver(String),
}

fn bad(field: &'static str, reason: impl Into<String>) -> NmpcError {
    NmpcError::InvalidSettings { field, reason: reason.into() }
}

/// The terminal weight P(τ_N).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NmpcTerminal {
    /// TVLQR S(τ_N) along the reference with the NMPC's (Q, R); the upright LQR's S past its end.
    Tvlqr,
    /// One symmetric positive semidefinite matrix.
    Fixed { p: Matrix4<f64> },
}

/// NMPC settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NmpcSettings {
    /// Horizon N (intervals of `period`).
    pub horizon: usize,
    /// Control period = shooting interval h [s].
    pub period: f64,
    /// RK4 substeps per interval.
    pub substeps: usize,
    /// State weight Q (symmetric PSD); stage cost h(eᵀQe + R du²).
    pub q: Matrix4<f64>,
    pub r: f64,
    pub terminal: NmpcTerminal,
    /// |u| ≤ u_max [N·m].
    pub u_max: f64,
    /// Cap on the QP's iterations (active-set subproblems, or Clarabel's interior-point iterations).
    pub max_qp_iter: u32,
    /// Optional wall-time budget of one QP [s] (None: the iteration cap alone).
    pub max_time_s: Option<f64>,
    #[serde(default)]
    pub qp: QpBackend,
}

impl Default for NmpcSettings {
    /// N = 50, h = 0.02 s (1 s horizon), 2 RK4 substeps, Q = diag(10, 10, 1, 1), R = 0.1, TVLQR
    /// terminal weight, u_max = 5, 50 QP iterations, no time budget, own QP solver.
    fn default() -> Self {
        Self {
            horizon: 50,
            period: 0.02,
            substeps: 2,
            q: Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 1.0, 1.0)),
            r: 0.1,
            terminal: NmpcTerminal::Tvlqr,
            u_max: 5.0,
            max_qp_iter: 50,
            max_time_s: None,
            qp: QpBackend::Own,
        }
    }
}

fn check_psd(field: &'static str, m: &Matrix4<f64>) -> Result<(), NmpcError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(bad(field, "has non-finite entries"));
    }
    let scale = 1.0 + m.abs().max();
    if (m - m.transpose()).abs().max() > 1e-9 * scale {
        return Err(bad(field, "is not symmetric"));
    }
    let min_ev = m.symmetric_eigenvalues().min();
    if min_ev < -1e-9 * scale {
        return Err(bad(field, format!("is not positive semidefinite (eigenvalue {min_ev:e})")));
    }
    Ok(())
}

impl NmpcSettings {
    /// Every field checked; the error names the first bad one.
    pub fn validate(&self) -> Result<(), NmpcError> {
        if !(1..=500).contains(&self.horizon) {
            return Err(bad("horizon", format!("{} must be in 1..=500", self.horizon)));
        }
        if !(self.period.is_finite() && self.period > 0.0 && self.period <= 1.0) {
            return Err(bad("period", format!("{} must be in (0, 1] s", self.period)));
        }
        if !(1..=1000).contains(&self.substeps) {
            return Err(bad("substeps", format!("{} must be in 1..=1000", self.substeps)));
        }
        check_psd("q", &self.q)?;
        if !(self.r.is_finite() && self.r > 0.0) {
            return Err(bad("r", format!("{} must be finite and > 0", self.r)));
        }
        if let NmpcTerminal::Fixed { p } = &self.terminal {
            check_psd("terminal.p", p)?;
        }
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return Err(bad("u_max", format!("{} must be finite and > 0", self.u_max)));
        }
        if self.max_qp_iter == 0 {
            return Err(bad("max_qp_iter", "must be >= 1"));
        }
        if let Some(s) = self.max_time_s {
            if !(s.is_finite() && s > 0.0) {
                return Err(bad("max_time_s", format!("{s} must be finite and > 0")));
            }
        }
        Ok(())
    }
}

/// Where the applied torque came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NmpcSource {
    /// u_0 of this step's QP.
    Qp,
    /// The previous plan's next input (this step's QP failed).
    ShiftedPlan,
    /// The reference input (no plan to fall back on, or invalid input).
    Reference,
}

/// Diagnostics of one step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NmpcStepInfo {
    pub t: f64,
    pub status: SolverStatus,
    pub source: NmpcSource,
    pub qp_iterations: u32,
    /// Preparation (shift + sensitivities) and feedback (condensing + QP) wall times [s].
    pub prepare_s: f64,
    pub feedback_s: f64,
    pub u: f64,
    /// Gauss–Newton step size max_k |δu_k| of the QP (NaN when it failed).
    pub step_inf: f64,
}

/// Counts over the controller's life (since construction or [`Controller::reset`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct NmpcStats {
    pub steps: u64,
    /// Steps whose QP failed (the shifted plan or the reference input was applied).
    pub fallbacks: u64,
    /// Steps rejected for a non-finite time or state.
    pub invalid_inputs: u64,
    /// Steps that started from the reference instead of a shifted plan.
    pub cold_starts: u64,
    pub qp_iterations: u64,
}

/// How the primal is carried into a new step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Carry {
    /// Same time as the last iterate: iterate again (no shift).
    Keep,
    /// One period later: shift.
    Shift,
    /// No usable plan: start from the reference.
    Cold,
}

/// Result of [`NmpcController::solve_to_convergence`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Convergence {
    pub iterations: usize,
    pub converged: bool,
    /// max_k |δu_k| of the last iteration.
    pub last_step: f64,
    pub status: SolverStatus,
}

/// The RTI NMPC tracker; implements [`Controller`] (mode `"swingup"`).
pub struct NmpcController {
    settings: NmpcSettings,
    model: AcrobotParams,
    table: HorizonTable,
    window: Window,
    /// Primal: shooting states x̄_0 … x̄_N and inputs ū_0 … ū_{N−1}.
    xs: Vec<State>,
    us: Vec<f64>,
    /// Time of the primal's stage 0 (None: no plan).
    plan_t: Option<f64>,
    /// Linearization: A_k, B_k and the error-coordinate affine terms c_k.
    ad: Vec<Matrix4<f64>>,
    bd: Vec<Vector4<f64>>,
    affine: Vec<Vector4<f64>>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    /// w_k = ū_k − u_ref,k: the shifted plan in QP coordinates (its warm start).
    warm: Vec<f64>,
    qp: CondensedQp,
    stats: NmpcStats,
    last: Option<NmpcStepInfo>,
}

impl NmpcController {
    /// Build the controller for `reference` with the reference's parameters as the model.
    pub fn new(reference: Reference, settings: NmpcSettings) -> Result<Self, NmpcError> {
        let model = *reference.params();
        Self::with_model(reference, settings, model)
    }

    /// Build the controller with an explicit model.
    pub fn with_model(reference: Reference, settings: NmpcSettings, model: AcrobotParams) -> Result<Self, NmpcError> {
        settings.validate()?;
        model.validate().map_err(|e| bad("model", e.to_string()))?;
        let terminal = match &settings.terminal {
            NmpcTerminal::Fixed { p } => TerminalSource::Fixed(0.5 * (p + p.transpose())),
            NmpcTerminal::Tvlqr => {
                let s = TvlqrSettings { q: settings.q, r: settings.r, u_max: settings.u_max, ..Default::default() };
                let (gains, lqr) = solve_tvlqr(&reference, &s).map_err(|e| NmpcError::Terminal(e.to_string()))?;
                TerminalSource::Tvlqr { gains, after: lqr.s }
            }
        };
        let n = settings.horizon;
        let time_cap = settings.max_time_s.unwrap_or(NO_TIME_CAP_S);
        let mut qp = CondensedQp::new(n, settings.qp, settings.max_qp_iter, time_cap)
            .map_err(|e| NmpcError::Solver(e.to_string()))?;
        // One throw-away solve: first-solve one-off costs (Clarabel's lazy tables, first-touch pages).
        qp.solve(None).map_err(|e| NmpcError::Solver(e.to_string()))?;
        let table = HorizonTable::new(reference, terminal, settings.period);
        Ok(Self {
            window: Window { xr: vec![State::zeros(); n + 1], ubar: vec![0.0; n], terminal: Matrix4::zeros() },
            xs: vec![State::zeros(); n + 1],
            us: vec![0.0; n],
            plan_t: None,
            ad: vec![Matrix4::zeros(); n],
            bd: vec![Vector4::zeros(); n],
            affine: vec![Vector4::zeros(); n],
            lb: vec![0.0; n],
            ub: vec![0.0; n],
            warm: vec![0.0; n],
            qp,
            stats: NmpcStats::default(),
            last: None,
            settings,
            model,
            table,
        })
    }

    pub fn settings(&self) -> &NmpcSettings {
        &self.settings
    }
    pub fn reference(&self) -> &Reference {
        self.table.reference()
    }
    /// Counts since construction or reset (fallbacks, invalid inputs, cold starts, QP iterations).
    pub fn stats(&self) -> &NmpcStats {
        &self.stats
    }
    /// Diagnostics of the last step.
    pub fn last_step(&self) -> Option<&NmpcStepInfo> {
        self.last.as_ref()
    }
    /// The current plan's inputs ū_0 … ū_{N−1} [N·m] and shooting states x̄_0 … x̄_N.
    pub fn plan(&self) -> (&[f64], &[State]) {
        (&self.us, &self.xs)
    }

    /// The terminal weight P(τ_N) of the last prepared horizon.
    pub fn terminal_weight(&self) -> &Matrix4<f64> {
        &self.window.terminal
    }

    /// Force the QP caps (tests of the failure path).
    pub fn set_qp_limits(&mut self, max_qp_iter: u32, max_time_s: Option<f64>) -> Result<(), NmpcError> {
        let s = NmpcSettings { max_qp_iter, max_time_s, ..self.settings.clone() };
        s.validate()?;
        self.qp
            .set_limits(max_qp_iter, max_time_s.unwrap_or(NO_TIME_CAP_S))
            .map_err(|e| NmpcError::Solver(e.to_string()))?;
        self.settings = s;
        Ok(())
    }

    fn carry(&self, t: f64) -> Carry {
        let h = self.settings.period;
        match self.plan_t {
            Some(pt) if (t - pt).abs() < 1e-9 * h.max(1.0) => Carry::Keep,
            Some(pt) if ((t - pt) - h).abs() < 1e-6 * h.max(1.0) => Carry::Shift,
            _ => Carry::Cold,
        }
    }

    /// Shift the primal by one period (warm start of the next RTI).
    fn shift_primal(&mut self) {
        let (n, h, m) = (self.settings.horizon, self.settings.period, self.settings.substeps);
        let x_end = shooting::flow(&self.model, &self.xs[n], self.us[n - 1], h, m);
        self.xs.copy_within(1.., 0);
        self.xs[n] = x_end;
        self.us.copy_within(1.., 0);
    }

    /// The primal from the reference window (no plan).
    fn cold_primal(&mut self) {
        self.xs.copy_from_slice(&self.window.xr);
        self.us.copy_from_slice(&self.window.ubar);
    }

    /// Preparation phase at time t (no measurement needed): reference window, shift or cold
    /// start, multiple-shooting linearization. Returns whether a previous plan was carried over.
    pub fn prepare(&mut self, t: f64) -> bool {
        let carry = self.carry(t);
        self.table.fill(t, &mut self.window);
        match carry {
            Carry::Keep => {}
            Carry::Shift => self.shift_primal(),
            Carry::Cold => {
                self.cold_primal();
                self.stats.cold_starts += 1;
            }
        }
        if self.primal_is_bad() {
            self.cold_primal();
        }
        self.linearize();
        carry != Carry::Cold
    }

    fn primal_is_bad(&self) -> bool {
        self.xs.iter().any(|x| x.iter().any(|v| !v.is_finite())) || self.us.iter().any(|u| !u.is_finite())
    }

    /// A_k, B_k, the affine terms c_k = d_k + e_{k+1} − A_k e_k − B_k w_k, the bounds and w.
    fn linearize(&mut self) {
        let (n, h, m, u_max) =
            (self.settings.horizon, self.settings.period, self.settings.substeps, self.settings.u_max);
        let w = &self.window;
        for k in 0..n {
            let (f, a, b) = shooting::flow_and_sensitivities(&self.model, &self.xs[k], self.us[k], h, m);
            let e_k = self.xs[k] - w.xr[k];
            let e_next = self.xs[k + 1] - w.xr[k + 1];
            let w_k = self.us[k] - w.ubar[k];
            self.affine[k] = (f - self.xs[k + 1]) + e_next - a * e_k - b * w_k;
            self.ad[k] = a;
            self.bd[k] = b;
            self.warm[k] = w_k;
            self.lb[k] = -u_max - w.ubar[k];
            self.ub[k] = u_max - w.ubar[k];
        }
    }

    /// Feedback phase: condense with the measured state, solve the QP, take the full step.
    /// Returns (status, source, QP iterations, max |δu|).
    pub fn feedback(&mut self, t: f64, x: &State, warm: bool) -> (SolverStatus, NmpcSource, u32, f64) {
        let s = &self.settings;
        let z0 = state_error(x, &self.window.xr[0]);
        let (stage_q, stage_r) = (s.q * s.period, s.r * s.period);
        let terminal = self.window.terminal;
        self.qp.build(&self.ad, &self.bd, &self.affine, &z0, &stage_q, stage_r, &terminal, &self.lb, &self.ub);
        let outcome = self.qp.solve(warm.then_some(self.warm.as_slice()));
        let (status, iterations) = match outcome {
            Ok(o) => (o.status, o.iterations),
            Err(_) => (SolverStatus::NumericalError, 0),
        };
        self.stats.qp_iterations += u64::from(iterations);
        let solved = status.is_ok() && self.qp.solution().iter().all(|v| v.is_finite());
        if solved {
            let step = self.take_full_step(&z0);
            self.plan_t = Some(t);
            return (status, NmpcSource::Qp, iterations, step);
        }
        self.stats.fallbacks += 1;
        let status = if status.is_ok() { SolverStatus::NumericalError } else { status };
        // The shifted primal stays (warm) — its u_0 is the previous plan's next input.
        self.plan_t = warm.then_some(t);
        let source = if warm { NmpcSource::ShiftedPlan } else { NmpcSource::Reference };
        (status, source, iterations, f64::NAN)
    }

    /// u_k = u_ref,k + v_k; x̄_k = x_ref(τ_k) + z_k along the linear prediction. Returns max |δu_k|.
    fn take_full_step(&mut self, z0: &State) -> f64 {
        let v = self.qp.solution();
        let w = &self.window;
        let mut z = *z0;
        let mut step: f64 = 0.0;
        for (k, &v_k) in v.iter().enumerate() {
            self.xs[k] = w.xr[k] + z;
            let u_new = w.ubar[k] + v_k;
            step = step.max((u_new - self.us[k]).abs());
            self.us[k] = u_new;
            z = self.ad[k] * z + self.bd[k] * v_k + self.affine[k];
        }
        self.xs[self.settings.horizon] = w.xr[self.settings.horizon] + z;
        step
    }

    fn invalid(&mut self, t: f64, start: Instant) -> Control {
        let u_max = self.settings.u_max;
        let u = if t.is_finite() { self.reference().u(t).clamp(-u_max, u_max) } else { 0.0 };
        self.plan_t = None;
        self.stats.invalid_inputs += 1;
        let dt = start.elapsed().as_secs_f64();
        self.last = Some(NmpcStepInfo {
            t,
            status: SolverStatus::InvalidInput,
            source: NmpcSource::Reference,
            qp_iterations: 0,
            prepare_s: 0.0,
            feedback_s: dt,
            u,
            step_inf: f64::NAN,
        });
        Control::new(u, Mode::Swingup).with_status(SolverStatus::InvalidInput, dt)
    }

    /// One RTI step at time t from the measured state x: prepare, then feedback.
    pub fn step(&mut self, t: f64, x: &State) -> Control {
        let start = Instant::now();
        self.stats.steps += 1;
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return self.invalid(t, start);
        }
        let warm = self.prepare(t);
        let prepare_s = start.elapsed().as_secs_f64();
        let (status, source, qp_iterations, step_inf) = self.feedback(t, x, warm);
        let u_max = self.settings.u_max;
        let u = if self.us[0].is_finite() { self.us[0].clamp(-u_max, u_max) } else { 0.0 };
        let total = start.elapsed().as_secs_f64();
        let feedback_s = total - prepare_s;
        self.last = Some(NmpcStepInfo { t, status, source, qp_iterations, prepare_s, feedback_s, u, step_inf });
        Control::new(u, Mode::Swingup).with_status(status, total)
    }

    /// Iterate the SQP at a fixed (t, x) (no shift) from the current plan (a cold start when there is
    /// none for t) until max_k |δu_k| ≤ tol or `max_iter` iterations; a failed QP stops it.
    pub fn solve_to_convergence(&mut self, t: f64, x: &State, max_iter: usize, tol: f64) -> Convergence {
        let mut out =
            Convergence { iterations: 0, converged: false, last_step: f64::NAN, status: SolverStatus::Fallback };
        for _ in 0..max_iter {
            let c = self.step(t, x);
            out.iterations += 1;
            out.status = c.status;
            out.last_step = self.last.map_or(f64::NAN, |l| l.step_inf);
            if !c.status.is_ok() {
                return out;
            }
            if out.last_step <= tol {
                out.converged = true;
                return out;
            }
        }
        out
    }
}

impl Controller for NmpcController {
    fn control(&mut self, t: f64, x: &State) -> Control {
        self.step(t, x)
    }
    fn reset(&mut self) {
        self.plan_t = None;
        self.last = None;
        self.stats = NmpcStats::default();
    }
    fn name(&self) -> &str {
        "nmpc"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{Hold, ReferenceTrajectory};
    use std::f64::consts::PI;

    fn rest_reference() -> Reference {
        let t: Vec<f64> = (0..=10).map(|k| k as f64 * 0.1).collect();
        let x = vec![[PI, 0.0, 0.0, 0.0]; 11];
        let (params, solver) = (AcrobotParams::default(), serde_json::Value::Null);
        let traj = ReferenceTrajectory { t, x, u: vec![0.0; 10], hold: Hold::Zoh, params, solver };
        Reference::new(&traj).unwrap()
    }

    #[test]
    fn settings_errors_name_the_field() {
        let d = NmpcSettings::default();
        let cases = [
            (NmpcSettings { horizon: 0, ..d.clone() }, "horizon"),
            (NmpcSettings { period: f64::NAN, ..d.clone() }, "period"),
            (NmpcSettings { substeps: 0, ..d.clone() }, "substeps"),
            (NmpcSettings { q: -Matrix4::identity(), ..d.clone() }, "q"),
            (NmpcSettings { r: 0.0, ..d.clone() }, "r"),
            (
                NmpcSettings { terminal: NmpcTerminal::Fixed { p: Matrix4::from_element(f64::NAN) }, ..d.clone() },
                "terminal.p",
            ),
            (NmpcSettings { u_max: -1.0, ..d.clone() }, "u_max"),
            (NmpcSettings { max_qp_iter: 0, ..d.clone() }, "max_qp_iter"),
            (NmpcSettings { max_time_s: Some(0.0), ..d.clone() }, "max_time_s"),
        ];
        for (s, field) in cases {
            match NmpcController::new(rest_reference(), s) {
                Err(NmpcError::InvalidSettings { field: f, .. }) => assert_eq!(f, field),
                Err(e) => panic!("{field}: wrong error {e}"),
                Ok(_) => panic!("{field}: accepted"),
            }
        }
        assert!(d.validate().is_ok());
    }

    #[test]
    fn regulates_at_upright_within_bounds_and_warm_starts() {
        let mut c = NmpcController::new(rest_reference(), NmpcSettings::default()).unwrap();
        let mut x = State::new(PI + 0.05, -0.05, 0.0, 0.0);
        let p = AcrobotParams::default();
        for i in 0..250 {
            let out = c.control(i as f64 * 0.02, &x);
            assert!(out.status.is_ok(), "step {i}: {:?}", out.status);
            assert!(out.u.abs() <= 5.0);
            x = shooting::flow(&p, &x, out.u, 0.02, 10);
        }
        assert!(state_error(&x, &acrobot_sim::model::upright()).norm() < 1e-2, "not regulated in 5 s: {x}");
        assert_eq!(c.stats().cold_starts, 1);
        assert_eq!(c.stats().fallbacks, 0);
    }

    #[test]
    fn failed_qp_falls_back_to_the_shifted_plan_and_bad_input_to_a_status() {
        let mut c = NmpcController::new(rest_reference(), NmpcSettings::default()).unwrap();
        let x = State::new(PI + 0.5, -0.6, 1.0, -1.0);
        assert!(c.control(0.0, &x).status.is_ok());
        let next_planned = c.plan().0[1];
        c.set_qp_limits(1, None).unwrap();
        let out = c.control(0.02, &State::new(PI - 0.6, 0.6, -2.0, 2.0));
        assert_eq!(out.status, SolverStatus::MaxIterations);
        assert_eq!(c.last_step().unwrap().source, NmpcSource::ShiftedPlan);
        assert_eq!(out.u, next_planned.clamp(-5.0, 5.0));
        assert_eq!(c.stats().fallbacks, 1);
        let out = c.control(0.04, &State::new(f64::NAN, 0.0, 0.0, 0.0));
        assert_eq!(out.status, SolverStatus::InvalidInput);
        assert!(out.u.is_finite());
        assert_eq!(c.control(f64::INFINITY, &x).u, 0.0);
        assert_eq!(c.stats().invalid_inputs, 2);
    }
}
