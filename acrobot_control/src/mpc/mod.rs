//! Linear time-varying MPC on the tracking-error system (course Task 3.2).
//!
//! With the reference interpolants x_ref(t), u_ref(t) of [`crate::reference`],
//! the tracker works on the error system
//!
//! ```text
//! e = x − x_ref(t),  du = u − u_ref(t),  ė = f(x_ref + e, u_ref + du) − f(x_ref, u_ref),  u = u_ref + du
//! ```
//!
//! (angle components of e wrapped to [−π, π)). At each control step t (period h,
//! horizon N, τ_k = t + k h):
//!
//! 1. **Feedforward.** ū_k = mean of u_ref over [τ_k, τ_k + h] (the constant torque
//!    that represents the reference on that period; u_k itself for an aligned `zoh` file).
//! 2. **Linearize** along the reference with the analytic Jacobians at the period's
//!    midpoint, (A_k, B_k) = ∂f/∂(x, u) at (x_ref(τ_k + h/2), ū_k), so ė ≈ A_k e + B_k du.
//! 3. **Discretize exactly** (zero-order hold): [`discretize::zoh`] via the matrix
//!    exponential of [[A_k, B_k], [0, 0]] h.
//! 4. **Reference defect.** The reference is not exactly reproduced by a constant
//!    torque over a period that straddles one of its `zoh` switches (or under `foh`):
//!    d_k = Φ_h(x_ref(τ_k), ū_k) − x_ref(τ_k + h), the model's one-period flow with the
//!    held input (RK4, 4 steps) minus the reference's next point, enters the prediction
//!    as the affine term e_{k+1} = A_k e_k + B_k du_k + d_k. Without it the tracker
//!    only reacts to this known drift (measured: final error 1.0e-3 instead of the
//!    CasADi NMPC's 4e-4 on the T = 5 s, N = 100 swing-up at h = 0.02 s).
//! 5. **QP** ([`qp`]): minimize Σ_{k<N} h (e_kᵀ Q e_k + R du_k²) + e_Nᵀ P e_N subject to
//!    the prediction and the time-varying bounds −u_max − ū_k ≤ du_k ≤ u_max − ū_k
//!    (so |ū_k + du_k| ≤ u_max), solved by the project's warm-started active-set solver
//!    ([`boxqp`], default) or Clarabel ([`QpBackend`], setting `qp`). The stage weights are multiplied
//!    by h so the sum approximates the continuous cost ∫ eᵀQe + R du² dt and a
//!    continuous-time Riccati matrix (the LQR's S) is a consistent terminal weight.
//! 6. **Apply** u = sat(ū_0 + du_0, u_max).
//!
//! **Terminal weight P** ([`Terminal`]): either a fixed matrix (e.g. the LQR's S at
//! upright) or, by default, a backward discrete Riccati sweep along the reference
//! computed once at construction on the grid t_start + j h:
//! P_j = hQ + A_jᵀ P_{j+1} A_j − A_jᵀ P_{j+1} B_j (hR + B_jᵀ P_{j+1} B_j)⁻¹ B_jᵀ P_{j+1} A_j,
//! continued past the end of the reference (goal held) long enough to converge to
//! the goal's stationary (discrete algebraic Riccati) solution; the QP at time t
//! uses P at τ_N. This makes the finite-horizon MPC approximate the infinite-horizon
//! time-varying LQR cost-to-go.
//!
//! **Stage grid cache.** Steps 1–4 depend only on τ_k, not on the measured state. When the step
//! time is on the grid t_start + j h (to 1e-9 periods; the study's sampled loops call at t = i h),
//! the stage data (ū, A_d, B_d, d, x_ref) of τ_k = t + k h come from a table built once in
//! [`MpcTracker::new`] for j = 0 … j_end + 1 (j_end: the reference's end; from j_end + 1 on, every
//! τ ≥ t_end sees the held goal, so that entry stands for all later j). The table is computed by
//! the same functions as the on-the-fly path and keeps both one-sided values wherever an
//! evaluation point sits on a knot of the reference (see [`grid`]), so a cached step equals the
//! on-the-fly step to rounding (3.3e-13 in u measured along the swing-up). Times off the grid or
//! before t_start are computed on the fly; the Riccati sweep reads its (A_d, B_d) from the table.
//! The cache replaces, per step, 20 matrix exponentials, 20 RK4 defect flows and 40 reference
//! evaluations (each up to 16 RK4 steps under the default `Flow` interpolation) by table reads.
//!
//! **Real-time discipline.** All buffers and the QP solver are created in
//! [`MpcTracker::new`]; a step overwrites the QP data in place (no allocation; a
//! counting-allocator test checks it). The previous solution is kept shifted by one period: it
//! is the own solver's *warm start* on the next consecutive step and the *fallback plan* of a
//! failed solve (Clarabel, an interior-point solver, has no warm-start interface). The
//! `max_time_s` / `max_iter` settings cap each solve (interior-point iterations for Clarabel,
//! active-set subproblem solves for the own solver). On a failed solve (time cap, iteration
//! cap, numerical error) the step returns that status with the fallback input
//! sat(ū_0 + du_prev[1]) when the previous step was exactly one period earlier, else
//! sat(ū_0); a non-finite state or time returns [`SolverStatus::InvalidInput`] with
//! sat(u_ref(t)) (0 if t is not finite). It never panics.

pub mod boxqp;
pub mod discretize;
mod grid;
pub mod qp;

use std::time::Instant;

use acrobot_sim::controller::{Control, Controller, Mode, SolverStatus};
use acrobot_sim::metrics::state_error;
use acrobot_sim::model::State;
use acrobot_sim::AcrobotParams;
use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::reference::Reference;
use grid::{stage_flow, stage_model, StageData, StageGrid};
use qp::CondensedQp;
pub use qp::QpBackend;

/// Errors constructing an MPC tracker.
#[derive(Debug, Error)]
pub enum MpcError {
    #[error("invalid MPC settings: {0}")]
    InvalidSettings(String),
    #[error("the Riccati sweep along the reference diverged at grid index {0}")]
    SweepDiverged(usize),
    #[error("QP solver setup failed: {0}")]
    Solver(String),
}

/// The terminal weight of the MPC cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Terminal {
    /// A fixed symmetric positive semidefinite P (e.g. the continuous LQR's S at upright).
    Fixed { p: Matrix4<f64> },
    /// Backward discrete Riccati sweep along the reference, continued `extension_s`
    /// seconds past its end with the goal held.
    RiccatiSweep { extension_s: f64 },
}

/// MPC settings. Weights: stage cost h(eᵀQe + R du²), terminal eᵀPe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MpcSettings {
    /// Prediction horizon N (periods).
    pub horizon: usize,
    /// Control period h [s].
    pub period: f64,
    /// State error weight Q (symmetric PSD).
    pub q: Matrix4<f64>,
    /// Input error weight R > 0.
    pub r: f64,
    pub terminal: Terminal,
    /// Torque limit |u| ≤ u_max [N·m].
    pub u_max: f64,
    /// Time cap of one QP solve [s].
    pub max_time_s: f64,
    /// Iteration cap of one QP solve (interior-point iterations for Clarabel, subproblem
    /// solves for the own solver).
    pub max_iter: u32,
    /// QP solver: `own` (warm-started active set, default) or `clarabel`.
    #[serde(default)]
    pub qp: QpBackend,
}

impl Default for MpcSettings {
    /// N = 20, h = 0.02 s (0.4 s preview), Q = diag(10, 10, 1, 1), R = 0.1,
    /// terminal by Riccati sweep (10 s extension), u_max = 5, 10 ms / 50 iterations cap, own QP solver.
    fn default() -> Self {
        Self {
            horizon: 20,
            period: 0.02,
            q: Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 1.0, 1.0)),
            r: 0.1,
            terminal: Terminal::RiccatiSweep { extension_s: 10.0 },
            u_max: 5.0,
            max_time_s: 0.01,
            max_iter: 50,
            qp: QpBackend::Own,
        }
    }
}

fn check_psd(name: &str, m: &Matrix4<f64>) -> Result<(), MpcError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(MpcError::InvalidSettings(format!("{name} has non-finite entries")));
    }
    if (m - m.transpose()).abs().max() > 1e-9 * (1.0 + m.abs().max()) {
        return Err(MpcError::InvalidSettings(format!("{name} is not symmetric")));
    }
    let min_ev = m.symmetric_eigenvalues().min();
    if min_ev < -1e-9 * (1.0 + m.abs().max()) {
        return Err(MpcError::InvalidSettings(format!("{name} is not positive semidefinite (eigenvalue {min_ev})")));
    }
    Ok(())
}

impl MpcSettings {
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.horizon == 0 || self.horizon > 500 {
            return Err(MpcError::InvalidSettings(format!("horizon = {} must be in 1..=500", self.horizon)));
        }
        if !(self.period.is_finite() && self.period > 0.0 && self.period <= 1.0) {
            return Err(MpcError::InvalidSettings(format!("period = {} must be in (0, 1] s", self.period)));
        }
        check_psd("Q", &self.q)?;
        if !(self.r.is_finite() && self.r > 0.0) {
            return Err(MpcError::InvalidSettings(format!("R = {} must be finite and > 0", self.r)));
        }
        match &self.terminal {
            Terminal::Fixed { p } => check_psd("P", p)?,
            Terminal::RiccatiSweep { extension_s } => {
                if !(extension_s.is_finite() && *extension_s >= 0.0 && *extension_s <= 100.0) {
                    return Err(MpcError::InvalidSettings(format!(
                        "sweep extension = {extension_s} s must be in [0, 100]"
                    )));
                }
            }
        }
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return Err(MpcError::InvalidSettings(format!("u_max = {} must be finite and > 0", self.u_max)));
        }
        if !(self.max_time_s.is_finite() && self.max_time_s > 0.0) {
            return Err(MpcError::InvalidSettings(format!("max_time_s = {} must be finite and > 0", self.max_time_s)));
        }
        if self.max_iter == 0 {
            return Err(MpcError::InvalidSettings("max_iter must be >= 1".into()));
        }
        Ok(())
    }
}

/// Where the applied torque of the last step came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputSource {
    /// ū_0 + du_0 of this step's QP.
    Qp,
    /// The previous plan shifted by one period.
    ShiftedPlan,
    /// The reference (feedforward) input alone.
    Reference,
}

/// Diagnostics of the last step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MpcStepInfo {
    pub t: f64,
    pub status: SolverStatus,
    pub source: InputSource,
    pub iterations: u32,
    /// Whole step (linearization + QP) wall time [s].
    pub solve_time_s: f64,
    pub u: f64,
    pub u_ref: f64,
    pub objective: f64,
    /// ‖e_0‖₂ (wrapped angles).
    pub error_norm: f64,
}

/// The LTV-MPC tracker; implements [`Controller`] (mode `"swingup"`).
pub struct MpcTracker {
    reference: Reference,
    settings: MpcSettings,
    model: AcrobotParams,
    /// Terminal weights on the grid t_start + j h (sweep) or one fixed matrix.
    p_grid: Vec<Matrix4<f64>>,
    /// Index of the grid point at the reference's end (clamp for later times).
    j_end: usize,
    stage_q: Matrix4<f64>,
    stage_r: f64,
    /// Stage data on the grid t_start + j h, j = 0 ..= j_end + 1 ([`grid`]).
    grid: StageGrid,
    use_grid: bool,
    ad: Vec<Matrix4<f64>>,
    bd: Vec<Vector4<f64>>,
    defect: Vec<Vector4<f64>>,
    uff: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    plan: Vec<f64>,
    plan_t: Option<f64>,
    /// The shifted plan handed to the own solver as its start.
    warm: Vec<f64>,
    qp: CondensedQp,
    last: Option<MpcStepInfo>,
}

impl MpcTracker {
    /// Build the tracker for `reference`, using the reference's parameters as the model.
    pub fn new(reference: Reference, settings: MpcSettings) -> Result<Self, MpcError> {
        let model = *reference.params();
        Self::with_model(reference, settings, model)
    }

    /// Build the tracker with an explicit controller model.
    pub fn with_model(reference: Reference, settings: MpcSettings, model: AcrobotParams) -> Result<Self, MpcError> {
        settings.validate()?;
        model.validate().map_err(|e| MpcError::InvalidSettings(e.to_string()))?;
        let h = settings.period;
        let n = settings.horizon;
        let stage_q = settings.q * h;
        let stage_r = settings.r * h;
        let span = reference.t_end() - reference.t_start();
        let j_end = (span / h).round() as usize;
        let stages = StageGrid::new(&reference, &model, h, j_end);
        let p_grid = match &settings.terminal {
            Terminal::Fixed { p } => vec![*p],
            Terminal::RiccatiSweep { extension_s } => {
                let m = j_end + (extension_s / h).ceil() as usize;
                let mut grid = vec![Matrix4::zeros(); m + 1];
                let mut p = stage_q;
                grid[m] = p;
                for j in (0..m).rev() {
                    // The table's (A_d, B_d) at t_start + j h (bit-identical to computing them here).
                    let (a, b) = stages.sweep_model(j);
                    let pb = p * b;
                    let denom = stage_r + b.dot(&pb);
                    let pa = p * a;
                    let k_row = pb.transpose() * a / denom; // (Bᵀ P A) / (hR + Bᵀ P B)
                    p = stage_q + a.transpose() * pa - (a.transpose() * pb) * k_row;
                    p = 0.5 * (p + p.transpose());
                    if p.iter().any(|v| !v.is_finite()) {
                        return Err(MpcError::SweepDiverged(j));
                    }
                    grid[j] = p;
                }
                grid
            }
        };
        let mut qp = CondensedQp::new(n, settings.qp, settings.max_iter, settings.max_time_s)?;
        // One throw-away solve of the placeholder problem: Clarabel's first solve pays
        // one-off costs (lazily built timer tables, first-touch pages) that would
        // otherwise land on the first control step (measured: ~25 ms, hitting the cap).
        qp.solve(None)?;
        Ok(Self {
            reference,
            model,
            p_grid,
            j_end,
            stage_q,
            stage_r,
            grid: stages,
            use_grid: true,
            ad: vec![Matrix4::zeros(); n],
            bd: vec![Vector4::zeros(); n],
            defect: vec![Vector4::zeros(); n],
            uff: vec![0.0; n],
            lb: vec![0.0; n],
            ub: vec![0.0; n],
            plan: vec![0.0; n],
            plan_t: None,
            warm: vec![0.0; n],
            qp,
            last: None,
            settings,
        })
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }
    pub fn reference(&self) -> &Reference {
        &self.reference
    }
    /// Diagnostics of the last step.
    pub fn last_step(&self) -> Option<&MpcStepInfo> {
        self.last.as_ref()
    }
    /// The current plan du_0 … du_{N−1} (the last successful solve, shifted on failures).
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// Terminal weight for a horizon ending at τ_N.
    fn terminal_at(&self, tau_n: f64) -> &Matrix4<f64> {
        if self.p_grid.len() == 1 {
            return &self.p_grid[0];
        }
        let j = ((tau_n - self.reference.t_start()) / self.settings.period).round();
        let j = if j.is_finite() { j.max(0.0) as usize } else { self.j_end };
        &self.p_grid[j.min(self.j_end).min(self.p_grid.len() - 1)]
    }

    /// Read the stage data from the grid table when the step time is on the grid (default), or
    /// compute every stage on the fly (tests of the cache; benchmarks of what it saves).
    pub fn set_grid_cache(&mut self, on: bool) {
        self.use_grid = on;
    }

    /// The condensed QP of the last step: 2H (column-major N × N), 2g, lb, ub (tests compare solvers on it).
    pub fn last_qp(&self) -> (&[f64], &[f64], &[f64], &[f64]) {
        self.qp.problem()
    }

    /// Force the QP caps (tests of the failure path; benchmarks of tighter caps).
    pub fn set_solver_limits(&mut self, max_iter: u32, max_time_s: f64) -> Result<(), MpcError> {
        if max_iter == 0 || !(max_time_s.is_finite() && max_time_s > 0.0) {
            return Err(MpcError::InvalidSettings(format!("max_iter = {max_iter}, max_time_s = {max_time_s}")));
        }
        self.settings.max_iter = max_iter;
        self.settings.max_time_s = max_time_s;
        self.qp.set_limits(max_iter, max_time_s)
    }

    /// Fill ū_k, A_k, B_k, d_k of the horizon starting at t; returns x_ref(t) (τ_0's reference).
    /// On the grid the table is read; otherwise every stage is computed at τ_k = t + k h.
    fn fill_stages(&mut self, t: f64) -> State {
        let (n, h) = (self.settings.horizon, self.settings.period);
        if let Some(j0) = self.grid.index(t).filter(|_| self.use_grid) {
            let out = StageData { uff: &mut self.uff, ad: &mut self.ad, bd: &mut self.bd, defect: &mut self.defect };
            return self.grid.fill(j0, t, out);
        }
        let model = self.model;
        let x_start = self.reference.x(t);
        let mut x0r = x_start;
        for k in 0..n {
            let tau = t + k as f64 * h;
            let u_bar = self.reference.u_mean(tau, tau + h);
            let (ad, bd) = stage_model(&self.reference, &model, tau + 0.5 * h, u_bar, h);
            let x1r = self.reference.x(tau + h);
            let flow = stage_flow(&model, tau, &x0r, u_bar, h);
            self.defect[k] = flow - x1r;
            x0r = x1r;
            self.ad[k] = ad;
            self.bd[k] = bd;
            self.uff[k] = u_bar;
        }
        x_start
    }

    /// Change the torque limit between two steps (a live `u_max` parameter): the next step's
    /// bounds are −u_max − ū_k ≤ du_k ≤ u_max − ū_k and its output is clamped to ±u_max; the
    /// plan of the last solve is kept as it is (the next solve starts from the new bounds).
    pub fn set_u_max(&mut self, u_max: f64) -> Result<(), MpcError> {
        if !(u_max.is_finite() && u_max > 0.0) {
            return Err(MpcError::InvalidSettings(format!("u_max = {u_max} must be finite and > 0")));
        }
        self.settings.u_max = u_max;
        Ok(())
    }

    /// One MPC step at time t from the measured state x.
    pub fn step(&mut self, t: f64, x: &State) -> Control {
        let start = Instant::now();
        let u_max = self.settings.u_max;
        let h = self.settings.period;
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            let u = if t.is_finite() { self.reference.u(t).clamp(-u_max, u_max) } else { 0.0 };
            let dt = start.elapsed().as_secs_f64();
            self.last = Some(MpcStepInfo {
                t,
                status: SolverStatus::InvalidInput,
                source: InputSource::Reference,
                iterations: 0,
                solve_time_s: dt,
                u,
                u_ref: u,
                objective: f64::NAN,
                error_norm: f64::NAN,
            });
            self.plan_t = None;
            return Control::new(u, Mode::Swingup).with_status(SolverStatus::InvalidInput, dt);
        }
        let n = self.settings.horizon;
        let x_start = self.fill_stages(t);
        for k in 0..n {
            self.lb[k] = -u_max - self.uff[k];
            self.ub[k] = u_max - self.uff[k];
        }
        let e0 = state_error(x, &x_start);
        let terminal = *self.terminal_at(t + n as f64 * h);
        self.qp.build(
            &self.ad,
            &self.bd,
            &self.defect,
            &e0,
            &self.stage_q,
            self.stage_r,
            &terminal,
            &self.lb,
            &self.ub,
        );
        let consecutive = self.plan_t.is_some_and(|pt| ((t - pt) - h).abs() < 1e-6 * h.max(1.0));
        let warm = if consecutive {
            // The previous plan shifted by one period (last entry repeated).
            self.warm[..n - 1].copy_from_slice(&self.plan[1..]);
            self.warm[n - 1] = self.plan[n - 1];
            Some(self.warm.as_slice())
        } else {
            None
        };
        let outcome = self.qp.solve(warm);
        let (status, iterations, objective) = match outcome {
            Ok(o) => (o.status, o.iterations, o.objective),
            Err(_) => (SolverStatus::NumericalError, 0, f64::NAN),
        };
        let solution_ok = status.is_ok() && self.qp.solution().iter().all(|v| v.is_finite());
        let (u, source, status) = if solution_ok {
            self.plan.copy_from_slice(self.qp.solution());
            self.plan_t = Some(t);
            ((self.uff[0] + self.plan[0]).clamp(-u_max, u_max), InputSource::Qp, status)
        } else {
            let status = if status.is_ok() { SolverStatus::NumericalError } else { status };
            if consecutive && n > 1 {
                // Shift the previous plan by one period (last entry repeated).
                self.plan.copy_within(1.., 0);
                self.plan_t = Some(t);
                ((self.uff[0] + self.plan[0]).clamp(-u_max, u_max), InputSource::ShiftedPlan, status)
            } else {
                self.plan.iter_mut().for_each(|v| *v = 0.0);
                self.plan_t = None;
                (self.uff[0].clamp(-u_max, u_max), InputSource::Reference, status)
            }
        };
        let dt = start.elapsed().as_secs_f64();
        self.last = Some(MpcStepInfo {
            t,
            status,
            source,
            iterations,
            solve_time_s: dt,
            u,
            u_ref: self.uff[0],
            objective,
            error_norm: e0.norm(),
        });
        Control::new(u, Mode::Swingup).with_status(status, dt)
    }
}

impl Controller for MpcTracker {
    fn control(&mut self, t: f64, x: &State) -> Control {
        self.step(t, x)
    }
    fn reset(&mut self) {
        self.plan.iter_mut().for_each(|v| *v = 0.0);
        self.plan_t = None;
        self.last = None;
    }
    fn name(&self) -> &str {
        "mpc"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{Hold, ReferenceTrajectory};

    fn rest_reference() -> Reference {
        // Holding upright for 1 s: the simplest valid reference.
        let t: Vec<f64> = (0..=10).map(|k| k as f64 * 0.1).collect();
        let x = vec![[std::f64::consts::PI, 0.0, 0.0, 0.0]; 11];
        let traj = ReferenceTrajectory {
            t,
            x,
            u: vec![0.0; 10],
            hold: Hold::Zoh,
            params: AcrobotParams::default(),
            solver: serde_json::Value::Null,
        };
        Reference::new(&traj).unwrap()
    }

    #[test]
    fn bad_settings_are_typed_errors() {
        let bad = [
            MpcSettings { horizon: 0, ..Default::default() },
            MpcSettings { period: f64::NAN, ..Default::default() },
            MpcSettings { r: 0.0, ..Default::default() },
            MpcSettings { u_max: -1.0, ..Default::default() },
            MpcSettings { q: Matrix4::from_diagonal(&Vector4::new(1.0, -1.0, 1.0, 1.0)), ..Default::default() },
            MpcSettings {
                terminal: Terminal::Fixed {
                    p: Matrix4::new(1.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
                },
                ..Default::default()
            },
            MpcSettings { max_time_s: 0.0, ..Default::default() },
        ];
        for s in bad {
            assert!(
                matches!(MpcTracker::new(rest_reference(), s.clone()), Err(MpcError::InvalidSettings(_))),
                "{s:?} accepted"
            );
        }
        assert!(MpcSettings::default().validate().is_ok());
    }

    #[test]
    fn regulates_a_small_error_at_upright_and_respects_bounds() {
        let mut mpc = MpcTracker::new(rest_reference(), MpcSettings::default()).unwrap();
        let x = State::new(std::f64::consts::PI + 0.05, -0.05, 0.0, 0.0);
        let c = mpc.control(0.0, &x);
        assert_eq!(c.status, SolverStatus::Solved);
        assert!(c.u.abs() <= 5.0);
        assert!(c.u.abs() > 1e-3, "a non-zero error must produce a correction");
        // Large errors saturate at the bound, never beyond.
        let c = mpc.control(0.02, &State::new(std::f64::consts::PI + 0.6, -0.5, 2.0, -2.0));
        assert!(c.u.abs() <= 5.0 + 1e-12);
    }

    #[test]
    fn non_finite_input_gets_a_status_not_a_panic() {
        let mut mpc = MpcTracker::new(rest_reference(), MpcSettings::default()).unwrap();
        let c = mpc.control(0.0, &State::new(f64::NAN, 0.0, 0.0, 0.0));
        assert_eq!(c.status, SolverStatus::InvalidInput);
        assert!(c.u.is_finite());
        let c = mpc.control(f64::INFINITY, &acrobot_sim::model::upright());
        assert_eq!(c.status, SolverStatus::InvalidInput);
        assert_eq!(c.u, 0.0);
    }
}
