//! Swing-up trajectory optimization (course Task 3.1): direct multiple shooting + SQP whose QP
//! subproblems are solved by the project's Riccati interior point ([`riccati_qp`]; by default
//! every QP, plain and elastic) and/or by Clarabel ([`SqpSettings::qp_solver`]).
//!
//! The continuous problem is
//!
//! ```text
//! minimize   ∫₀ᵀ R u(t)² dt
//! subject to ẋ = f(x, u)           (acrobot_sim::model::dynamics)
//!            x(0) = x0,  x(T) = x_goal,  |u(t)| ≤ u_max.
//! ```
//!
//! **Transcription** ([`transcription`]): N intervals of length h = T/N, zero-order hold on
//! the input (u_k on [t_k, t_{k+1})), M RK4 substeps per interval, decision vector
//! z = [x_0, u_0, x_1, u_1, …, u_{N−1}, x_N]. The discrete cost R h Σ u_k² equals the
//! continuous cost exactly under the hold.
//!
//! **SQP** ([`sqp`]): Fletcher's Sℓ1QP with an ℓ∞ trust region. Each iteration solves the QP
//!
//! ```text
//! min_{d,p,n}  ½ dᵀ H d + ∇Jᵀ d + μ Σ (p_i + n_i)
//! s.t.         c(z) + ∇c(z)ᵀ d = p − n,   p, n ≥ 0,   |u_k + d_{u,k}| ≤ u_max,   ‖d‖∞ ≤ Δ
//! ```
//!
//! with the Riccati interior point of [`riccati_qp`] (the QP's stage structure — 5×5 Hessian
//! blocks, 4×5 dynamics Jacobians, box bounds, elastic pairs as a diagonal on the equality
//! rows — makes each interior-point iteration O(N); by default ([`QpSolver::Riccati`]) it
//! solves every QP — the elastic ones to the SQP's `qp_tolerance` without the active-set
//! polish, as Clarabel solves them — an elastic QP it does not solve being handed to
//! Clarabel and counted in the stats as `qp_fallbacks`) or with
//! Clarabel (sparse upper-triangular P in CSC, one solver object reused through
//! `update_data`); tests compare the two on the SQP's own QPs (steps and multipliers to 1e-8).
//! c stacks the initial condition, the N shooting defects and the terminal condition; its Jacobian is exact (analytic RK4 sensitivities). The elastic variables p, n
//! keep every QP feasible, so the iteration minimizes the exact penalty φ(z) = J(z) + μ‖c(z)‖₁:
//! a step is accepted when ρ = (φ_ref − φ(z + d)) / (m(0) − m(d)) ≥ 1e-4, with m the QP model
//! and φ_ref the largest of the last few merit values (non-monotone, against the Maratos
//! effect); Δ shrinks (ρ < ¼) or grows (ρ > ¾ on the boundary) as usual.
//! While the previous QP step was linearly consistent (p = n = 0), the same QP without the
//! elastic variables (5N + 4 instead of 13N + 20 variables) is solved first and kept when it is
//! feasible with ‖λ‖∞ < 0.95 μ: then (λ, d) with p = n = 0 satisfies the elastic QP's KKT
//! conditions too (exact-penalty property), so the iterates are the same up to the QP
//! tolerance (the T = 5 cost moves by 2e-9 relative); otherwise the
//! elastic QP is solved ([`SqpSettings::plain_qp_first`]).
//!
//! **Hessian** (default [`HessianApprox::ExactReduced`]): the exact Lagrangian Hessian is block
//! diagonal over the shooting intervals, W_k = ∇²(R h u_k²) + ∇²_{(x_k,u_k)} λ_kᵀF(x_k, u_k). The
//! cost part is exact; so is the constraint curvature, the Hessian of λ_kᵀF of the RK4 map by
//! forward-over-reverse differentiation with the analytic second derivatives of the model
//! ([`curvature`]; the Jacobian sweep at an accepted point records the stages, the Hessian is
//! then one backward sweep). The QP needs to be convex, and W_k is indefinite. The iteration goes through three models:
//! 1. **Cost-only** while ‖c‖∞ ≥ `cost_only_above_violation` (1e-4) and μ is still
//!    `penalty_init`: ∇²J plus `regularization`·I, no constraint curvature. So far from
//!    feasibility the multipliers mean little, and their convexified curvature mostly
//!    stiffens the model. Solved directly on N = 100, T = 5 takes 26 iterations with this phase and
//!    51 without it.
//! 2. **Per-block convexification:** each block is made positive definite on its own, by
//!    mirroring negative eigenvalues (σ → max(|σ|, δ)) or, once ‖c‖∞ < `clip_below_violation`,
//!    by clipping them (σ → max(σ, δ)). It is robust but changes the reduced Hessian, so it
//!    converges only linearly.
//! 3. **Reduced-Hessian convexification** (Verschueren et al. 2017; `convexify`), once
//!    ‖c‖∞ < `reduced_below_violation` (1e-2) after the cost-only phase.
//!    - A backward Riccati sweep over the linearized dynamics builds positive semidefinite
//!      blocks M_k with the *same reduced Hessian* on the null space of the active
//!      constraints. The terminal rows enter through an augmented-Lagrangian start P_N = ρI,
//!      and inputs at their bounds are held fixed.
//!    - The gradient and the multipliers are corrected to match.
//!    - On iterations where the reduced Hessian has negative curvature on a free input,
//!      model 2 is used instead.
//!    - Near the solution the QP model is then the exact second-order model, and the SQP
//!      converges superlinearly.
//!
//! If the run with the cost-only phase ends Infeasible, it is repeated once from the same guess
//! with models 2 and 3 only (`restart_on_infeasible`), so Infeasible means that both strategies
//! stopped at a stationary point of the violation.
//!
//! A Powell-damped block BFGS, the block-convexified exact Hessian alone
//! ([`HessianApprox::ExactConvexified`]) and a cost-only variant are selectable.
//!
//! **Grid refinement** (default guess only, `coarse_intervals` = 20 when it divides N at least
//! twice): the same problem is first solved on the coarse grid, which is 5× cheaper per
//! iteration and takes most of the globalization. Each coarse input is then held over its fine
//! intervals, the fine states are simulated from the coarse knots, and the coarse multipliers,
//! read as the costate, are interpolated onto the fine rows. The fine grid then starts with the
//! exact Hessian and converges in a few iterations: T = 5 takes 20 coarse + 5 fine iterations,
//! ≈ 32 ms, against 26 iterations and ≈ 85 ms directly. If either stage does not end Solved
//! (e.g. T = 4.8, where 0.24 s holds are too coarse to swing up), N is solved directly.
//!
//! **Second-order correction**: a rejected plain-QP step is retried once with the QP's
//! constraint constant replaced by c(z + d) − ∇c(z)ᵀd (Nocedal & Wright §18.3), which removes
//! the curvature part of the violation that otherwise makes the ℓ1 merit reject good steps near
//! the solution (Maratos effect). Once ‖c‖∞ < `tight_qp_below` the plain QP is solved with
//! the tighter `qp_tolerance_tight`, so the last steps are accurate well below `constraint_tol`.
//!
//! **Penalty**: μ grows ×10 when the iteration is stationary (or the multipliers sit at the
//! elastic bound |λ| = μ) with the constraints still violated; at `penalty_max` that is reported
//! as [`OcpStatus::Infeasible`] (a local certificate: the iterate minimizes the violation).
//! When the plain QP is consistent but its multipliers reach 0.95 μ, μ is steered to 2‖λ‖∞
//! (the exact-penalty threshold is known there) instead of falling back to the elastic QP
//! (T = 5: 58 → 56 iterations, 592 → 546 QP iterations).
//!
//! **Validation** ([`validate`]): the returned input is replayed open-loop with its zero-order
//! hold on the nonlinear model using acrobot_sim's adaptive RK45 (rtol 1e-10, restarted at
//! every knot), and the terminal error ‖x(T) − x_goal‖₂ is reported.
//!
//! **Shortest horizon** ([`horizon`]): bisection over T with N fixed.
//!
//! The optimizer is a library: results are [`ReferenceTrajectory`] values; no files, no CLI.

mod convexify;
pub mod curvature;
pub mod horizon;
pub mod riccati_qp;
pub mod sqp;
pub mod timing;
pub mod transcription;
pub mod validate;

use std::time::Duration;

use acrobot_sim::AcrobotParams;
use serde::Serialize;
use thiserror::Error;

use crate::trajectory::{Hold, ReferenceTrajectory, TrajectoryError};

pub use horizon::{min_horizon, HorizonProbe, MinHorizonResult, MinHorizonSettings};
pub use sqp::solve;
pub use validate::{resimulate_zoh, Validation};

/// What is wrong with a problem, settings or initial guess.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum OcpError {
    #[error("non-finite {what}: {value:?}")]
    NonFinite { what: &'static str, value: Vec<f64> },
    #[error("{what} has {found} entries, expected {expected}")]
    SizeMismatch { what: &'static str, expected: usize, found: usize },
    #[error("invalid problem: {0}")]
    InvalidProblem(String),
    #[error("invalid settings: {0}")]
    InvalidSettings(String),
    #[error("invalid initial guess: {0}")]
    InvalidGuess(String),
    #[error("validation re-simulation failed: {0}")]
    Validation(String),
}

impl From<TrajectoryError> for OcpError {
    fn from(e: TrajectoryError) -> Self {
        OcpError::InvalidGuess(e.to_string())
    }
}

/// A state from a slice of exactly 4 finite numbers.
pub fn state_from_slice(what: &'static str, v: &[f64]) -> Result<[f64; 4], OcpError> {
    if v.len() != 4 {
        return Err(OcpError::SizeMismatch { what, expected: 4, found: v.len() });
    }
    if v.iter().any(|a| !a.is_finite()) {
        return Err(OcpError::NonFinite { what, value: v.to_vec() });
    }
    Ok([v[0], v[1], v[2], v[3]])
}

/// The swing-up problem: horizon, grid, bounds, weight and boundary states.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwingUpProblem {
    pub params: AcrobotParams,
    /// Horizon T [s].
    pub horizon: f64,
    /// Number of shooting intervals N.
    pub intervals: usize,
    /// Input bound |u| ≤ u_max [N·m].
    pub u_max: f64,
    /// R in ∫ R u² dt.
    pub input_weight: f64,
    /// x(0).
    pub x0: [f64; 4],
    /// x(T).
    pub goal: [f64; 4],
}

impl Default for SwingUpProblem {
    /// The course's Task 3.1: T = 5 s, N = 100, |u| ≤ 5, R = 1, hanging down → upright.
    fn default() -> Self {
        Self {
            params: AcrobotParams::default(),
            horizon: 5.0,
            intervals: 100,
            u_max: 5.0,
            input_weight: 1.0,
            x0: [0.0; 4],
            goal: [std::f64::consts::PI, 0.0, 0.0, 0.0],
        }
    }
}

impl SwingUpProblem {
    /// Finite positive horizon, 2 ≤ N ≤ 100 000, finite u_max > 0, finite R > 0, finite states, valid parameters.
    pub fn validate(&self) -> Result<(), OcpError> {
        self.params.validate().map_err(|e| OcpError::InvalidProblem(e.to_string()))?;
        if !(self.horizon.is_finite() && self.horizon > 0.0) {
            return Err(OcpError::InvalidProblem(format!("horizon T = {} must be finite and > 0", self.horizon)));
        }
        if !(2..=100_000).contains(&self.intervals) {
            return Err(OcpError::InvalidProblem(format!("intervals N = {} must be in 2..=100000", self.intervals)));
        }
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return Err(OcpError::InvalidProblem(format!("u_max = {} must be finite and > 0", self.u_max)));
        }
        if !(self.input_weight.is_finite() && self.input_weight > 0.0) {
            return Err(OcpError::InvalidProblem(format!(
                "input weight R = {} must be finite and > 0",
                self.input_weight
            )));
        }
        state_from_slice("x0", &self.x0)?;
        state_from_slice("goal", &self.goal)?;
        Ok(())
    }

    /// Interval length h = T/N.
    pub fn step(&self) -> f64 {
        self.horizon / self.intervals as f64
    }

    /// Knot times t_k = k h, k = 0..=N.
    pub fn knot_times(&self) -> Vec<f64> {
        let h = self.step();
        (0..=self.intervals).map(|k| k as f64 * h).collect()
    }
}

/// How the SQP Hessian is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HessianApprox {
    /// Exact cost Hessian + per-interval Powell-damped BFGS for the constraint curvature.
    BlockBfgs,
    /// Exact cost Hessian + per-interval exact Hessian of λ_kᵀF_k ([`curvature`]), convexified
    /// block by block by eigenvalue mirroring (|σ|, floored at `regularization`; clipped below
    /// `clip_below_violation`).
    ExactConvexified,
    /// As `ExactConvexified` while ‖c‖∞ ≥ `reduced_below_violation`; below it the exact blocks
    /// convexified without changing the reduced Hessian (Verschueren et al. 2017). The module
    /// docs describe all three phases, including the cost-only one.
    ExactReduced,
    /// Exact cost Hessian only (Gauss–Newton-like; constraint curvature dropped) plus `regularization` on x.
    CostOnly,
}

/// Which solver solves the SQP's QP subproblems.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QpSolver {
    /// Clarabel (sparse LDLᵀ interior point on the assembled CSC QP, `update_data` reuse).
    Clarabel,
    /// The project's Riccati interior point ([`riccati_qp`]) for every QP (the default): the
    /// same QPs, O(N) per iteration; an elastic QP it does not solve is handed to Clarabel
    /// (counted as a fallback). The interior point alone stalls near tolerance 1e-8 on elastic
    /// QPs with many active elastic pairs; its polish (exact solve of the identified active
    /// set, accepted only if it passes a KKT test to 1e-10) brings the multipliers and steps to
    /// Clarabel's to 1e-8 (tests/tests/ocp_riccati_qp.rs, which also documents the one
    /// near-flat captured QP where only the unique quantities are held to 1e-8). Inside the
    /// SQP the elastic QPs are solved to `qp_tolerance` (1e-6) without the polish, like the
    /// Clarabel path's; there our point is as close to the exact solution as Clarabel's at
    /// 1e-6 (`captured_elastic_qps_at_the_sqp_tolerance_match_clarabel_at_it`).
    Riccati,
    /// The Riccati interior point for the plain QPs and their second-order corrections (tested
    /// against Clarabel to 1e-8 on the SQP's own QPs), Clarabel for the elastic Sℓ1QPs.
    RiccatiPlain,
}

/// SQP settings (defaults via `Default`, checked by [`SqpSettings::validate`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SqpSettings {
    /// RK4 substeps M per shooting interval.
    pub substeps: usize,
    pub max_iterations: usize,
    /// Wall-clock cap for one solve (checked once per iteration and inside Clarabel).
    pub max_duration: Duration,
    /// ‖c(z)‖∞ at which the constraints count as met.
    pub constraint_tol: f64,
    /// ‖d‖∞ (full QP step) at which the iteration counts as stationary.
    pub step_tol: f64,
    /// Also solved when the constraints are met and |∇Jᵀd| + dᵀHd < `optimality_tol`·(1 + |J|)
    /// (the QP step no longer changes the cost to first or second order).
    pub optimality_tol: f64,
    pub hessian: HessianApprox,
    /// ExactConvexified: negative eigenvalues are mirrored (σ → |σ|) while ‖c‖∞ is above this
    /// and clipped (σ → δ) below it (fewer iterations near the solution). Default 1.0: on
    /// T = 5 (measured with the session-1 solver, per-block Hessian throughout) clipping from
    /// ‖c‖∞ < 1 took 82 SQP iterations instead of 107 with 1e-2 (same
    /// solution, same T = 3 / T = 4.5 infeasible verdicts).
    pub clip_below_violation: f64,
    /// ExactReduced: below this ‖c‖∞ (and after the cost-only phase) the reduced-Hessian
    /// convexification replaces the per-block one, on iterations where the reduced Hessian is
    /// positive definite on the free inputs (otherwise the per-block one is kept for that
    /// iteration). Default 1e-2: T = 5 takes 26 iterations (1e-4: 31); 1e-1 starts to hurt
    /// (N = 50: 902 iterations instead of 187).
    pub reduced_below_violation: f64,
    /// While ‖c‖∞ ≥ `cost_only_above_violation` and μ is still `penalty_init`, use the cost-only
    /// Hessian (exact ∇²J plus `regularization` on the diagonal; no constraint curvature). The
    /// multipliers are not meaningful that far from feasibility and their curvature, convexified,
    /// mostly stiffens the model: directly on N = 100, T = 5 takes 26 SQP iterations with it and 51
    /// without.
    pub cost_only_phase: bool,
    /// Where the cost-only phase ends (default 1e-4; see `cost_only_phase`).
    pub cost_only_above_violation: f64,
    /// With `cost_only_phase`: when the run ends Infeasible, repeat it once from the same guess
    /// with the exact Hessian throughout (same time cap).
    pub restart_on_infeasible: bool,
    /// Grid refinement for the default guess: solve first on this many intervals (when it
    /// divides N at least twice; 0 = off), then on N from the refined coarse solution and its
    /// multipliers; if either stage does not end Solved, N is solved directly from the guess.
    pub coarse_intervals: usize,
    /// Initial trust radius of the fine stage of the refinement.
    pub refine_trust_radius: f64,
    /// ExactReduced: the augmented-Lagrangian weight ρ on the terminal rows (Riccati start P_N = ρI).
    pub terminal_weight: f64,
    /// Initial diagonal of the BFGS blocks on the state part (and the CostOnly regularization).
    pub regularization: f64,
    /// Initial ℓ1 penalty μ (merit function and elastic terminal rows).
    pub penalty_init: f64,
    /// Largest μ; stationary with violated terminal constraint there ⇒ Infeasible.
    pub penalty_max: f64,
    /// μ ← 10 μ when the constraints are violated, some |λ| ≥ 0.95 μ (multipliers pinned at the
    /// elastic bound) and the step ‖d‖∞ is below this value.
    pub penalty_raise_step: f64,
    /// Smallest trust radius before giving up.
    pub min_step: f64,
    /// Initial ℓ∞ trust radius Δ on the step (‖d‖∞ ≤ Δ).
    pub initial_trust_radius: f64,
    pub max_trust_radius: f64,
    /// Number of past merit values in the non-monotone reference (1 = monotone).
    pub nonmonotone_memory: usize,
    /// QP subproblem solver. Default [`QpSolver::Riccati`]: the fastest choice, its QP
    /// solutions tested against Clarabel's to 1e-8 (BENCHMARKS.md has all three timed).
    pub qp_solver: QpSolver,
    /// Interior-point iteration cap per QP (either solver).
    pub qp_max_iterations: u32,
    /// Clarabel's iterative refinement of each KKT solve. Off by default: on this problem it
    /// changes neither the iterates' count nor the answer (to 1e-13) and costs ~35 % of the time.
    pub qp_iterative_refinement: bool,
    /// Clarabel's gap (absolute and relative) and feasibility tolerances per QP. 1e-6 (Clarabel's
    /// default is 1e-8) saves ~8 % of the interior-point iterations on T = 5; the SQP's own
    /// tests (constraint_tol 1e-9 on the nonlinear constraints) decide convergence, and the
    /// cost moves by ~1e-11 relative.
    pub qp_tolerance: f64,
    /// Tolerance of the plain QP once ‖c‖∞ < `tight_qp_below` (the last steps must be accurate
    /// well below `constraint_tol`).
    pub qp_tolerance_tight: f64,
    pub tight_qp_below: f64,
    /// While the last QP step was linearly consistent (p = n = 0), first solve the QP without
    /// the elastic variables (504 instead of 1320 variables for N = 100); it is kept only when
    /// feasible with |λ| < 0.95 μ, where it equals the elastic QP's solution.
    pub plain_qp_first: bool,
    /// On a rejected plain-QP step, retry once with a second-order correction (the same QP with
    /// the constraint constant c(z + d) − ∇c(z)ᵀd), against the Maratos effect.
    pub second_order_correction: bool,
    /// Re-simulate the result with RK45 and report the terminal error.
    pub validate: bool,
    /// RK45 rtol of that re-simulation (atol = rtol/100).
    pub validate_rtol: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            substeps: 4,
            max_iterations: 1000,
            max_duration: Duration::from_secs(20),
            constraint_tol: 1e-9,
            step_tol: 1e-7,
            optimality_tol: 1e-10,
            hessian: HessianApprox::ExactReduced,
            clip_below_violation: 1.0,
            regularization: 1e-2,
            reduced_below_violation: 1e-2,
            cost_only_phase: true,
            cost_only_above_violation: 1e-4,
            coarse_intervals: 20,
            refine_trust_radius: 1.0,
            restart_on_infeasible: true,
            terminal_weight: 1e3,
            penalty_init: 300.0,
            penalty_max: 1e6,
            penalty_raise_step: 0.05,
            min_step: 1e-10,
            initial_trust_radius: 0.25,
            max_trust_radius: 100.0,
            nonmonotone_memory: 4,
            qp_solver: QpSolver::Riccati,
            qp_max_iterations: 200,
            qp_iterative_refinement: false,
            qp_tolerance: 1e-6,
            plain_qp_first: true,
            qp_tolerance_tight: 1e-10,
            second_order_correction: true,
            tight_qp_below: 1e-5,
            validate: true,
            validate_rtol: 1e-10,
        }
    }
}

impl SqpSettings {
    /// Positive, finite, mutually consistent values.
    pub fn validate(&self) -> Result<(), OcpError> {
        let bad = |m: String| Err(OcpError::InvalidSettings(m));
        if !(1..=1000).contains(&self.substeps) {
            return bad(format!("substeps = {} must be in 1..=1000", self.substeps));
        }
        if self.max_iterations == 0 {
            return bad("max_iterations must be >= 1".into());
        }
        if self.max_duration.is_zero() {
            return bad("max_duration must be > 0".into());
        }
        for (name, v) in [
            ("constraint_tol", self.constraint_tol),
            ("step_tol", self.step_tol),
            ("optimality_tol", self.optimality_tol),
            ("penalty_init", self.penalty_init),
            ("penalty_max", self.penalty_max),
            ("penalty_raise_step", self.penalty_raise_step),
            ("min_step", self.min_step),
            ("initial_trust_radius", self.initial_trust_radius),
            ("max_trust_radius", self.max_trust_radius),
            ("validate_rtol", self.validate_rtol),
            ("qp_tolerance", self.qp_tolerance),
            ("qp_tolerance_tight", self.qp_tolerance_tight),
            ("cost_only_above_violation", self.cost_only_above_violation),
            ("refine_trust_radius", self.refine_trust_radius),
            ("tight_qp_below", self.tight_qp_below),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be finite and > 0"));
            }
        }
        if !(self.clip_below_violation.is_finite() && self.clip_below_violation >= 0.0) {
            return bad(format!("clip_below_violation = {} must be finite and >= 0", self.clip_below_violation));
        }
        if !(self.reduced_below_violation.is_finite() && self.reduced_below_violation >= 0.0) {
            return bad(format!("reduced_below_violation = {} must be finite and >= 0", self.reduced_below_violation));
        }
        if !(self.terminal_weight.is_finite() && self.terminal_weight >= 0.0) {
            return bad(format!("terminal_weight = {} must be finite and >= 0", self.terminal_weight));
        }
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return bad(format!("regularization = {} must be finite and >= 0", self.regularization));
        }
        if self.penalty_max < self.penalty_init {
            return bad(format!("penalty_max = {} is below penalty_init = {}", self.penalty_max, self.penalty_init));
        }
        if self.min_step >= self.initial_trust_radius {
            return bad(format!(
                "min_step = {} must be below initial_trust_radius = {}",
                self.min_step, self.initial_trust_radius
            ));
        }
        if self.max_trust_radius < self.initial_trust_radius {
            return bad(format!(
                "max_trust_radius = {} is below initial_trust_radius = {}",
                self.max_trust_radius, self.initial_trust_radius
            ));
        }
        if self.qp_solver != QpSolver::Clarabel {
            for (name, v) in [("qp_tolerance", self.qp_tolerance), ("qp_tolerance_tight", self.qp_tolerance_tight)] {
                if !(1e-14..=1e-2).contains(&v) {
                    return bad(format!("{name} = {v} must be in [1e-14, 1e-2] with qp_solver = riccati"));
                }
            }
        }
        if self.nonmonotone_memory == 0 {
            return bad("nonmonotone_memory must be >= 1".into());
        }
        if self.qp_max_iterations == 0 {
            return bad("qp_max_iterations must be >= 1".into());
        }
        if self.validate_rtol < 100.0 * f64::EPSILON {
            return bad(format!("validate_rtol = {} must be >= 100 eps", self.validate_rtol));
        }
        Ok(())
    }
}

/// Where the SQP starts.
#[derive(Clone, Debug, Default)]
pub enum InitialGuess<'a> {
    /// x_k linear from x0 to the goal, u_k = 0.
    #[default]
    LinearInterpolation,
    /// States and inputs sampled from a saved trajectory (its time axis scaled to [0, T]).
    Trajectory(&'a ReferenceTrajectory),
    /// Explicit knot values: N+1 states and N inputs.
    Explicit { x: &'a [[f64; 4]], u: &'a [f64] },
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OcpStatus {
    /// Constraints met to `constraint_tol` and the step below `step_tol` (or the predicted decrease below `optimality_tol`).
    Solved,
    /// Stationary for the ℓ1 penalty at `penalty_max` with the terminal constraint still violated.
    Infeasible,
    MaxIterations,
    MaxTime,
    /// Clarabel failed or the trust region collapsed.
    NumericalError,
}

impl OcpStatus {
    pub fn as_str(&self) -> &'static str {
        match self {
            OcpStatus::Solved => "solved",
            OcpStatus::Infeasible => "infeasible",
            OcpStatus::MaxIterations => "max_iterations",
            OcpStatus::MaxTime => "max_time",
            OcpStatus::NumericalError => "numerical_error",
        }
    }
}

/// The result of one solve.
#[derive(Clone, Debug)]
pub struct OcpSolution {
    pub status: OcpStatus,
    /// Human-readable reason for the status.
    pub message: String,
    pub iterations: usize,
    /// Clarabel interior-point iterations summed over all QPs.
    pub qp_iterations: usize,
    /// ‖c(z)‖∞ over initial, dynamics (defect) and terminal constraints at the returned point.
    pub constraint_violation: f64,
    /// ‖x_N − x_goal‖∞ of the transcription (part of `constraint_violation`).
    pub terminal_violation: f64,
    /// R h Σ u_k² (= ∫ R u² dt under the hold).
    pub cost: f64,
    pub max_abs_u: f64,
    pub solve_time_s: f64,
    /// Final ℓ1 penalty μ.
    pub penalty: f64,
    /// Knot states and zero-order-hold inputs (the `solver` field holds settings and statistics).
    pub trajectory: ReferenceTrajectory,
    /// RK45 replay of the input (when `settings.validate`).
    pub validation: Option<Validation>,
}

impl OcpSolution {
    /// Re-simulated terminal error if validated, else NaN.
    pub fn terminal_error(&self) -> f64 {
        self.validation.as_ref().map_or(f64::NAN, |v| v.terminal_error)
    }
}

/// The `solver` JSON stored in the trajectory file.
pub(crate) fn solver_json(
    problem: &SwingUpProblem,
    settings: &SqpSettings,
    stats: serde_json::Value,
) -> serde_json::Value {
    let method = match settings.qp_solver {
        QpSolver::Clarabel => {
            "direct multiple shooting (RK4 substeps, zero-order hold) + trust-region Sl1QP with Clarabel QPs"
        }
        QpSolver::Riccati => {
            "direct multiple shooting (RK4 substeps, zero-order hold) + trust-region Sl1QP with Riccati \
             interior-point QPs"
        }
        QpSolver::RiccatiPlain => {
            "direct multiple shooting (RK4 substeps, zero-order hold) + trust-region Sl1QP with Riccati \
             interior-point plain QPs and Clarabel elastic QPs"
        }
    };
    serde_json::json!({
        "method": method,
        "problem": {
            "horizon": problem.horizon,
            "intervals": problem.intervals,
            "u_max": problem.u_max,
            "input_weight": problem.input_weight,
            "x0": problem.x0,
            "goal": problem.goal,
        },
        "settings": {
            "substeps": settings.substeps,
            "max_iterations": settings.max_iterations,
            "max_duration_s": settings.max_duration.as_secs_f64(),
            "constraint_tol": settings.constraint_tol,
            "step_tol": settings.step_tol,
            "hessian": settings.hessian,
            "penalty_raise_step": settings.penalty_raise_step,
            "initial_trust_radius": settings.initial_trust_radius,
            "penalty_init": settings.penalty_init,
            "penalty_max": settings.penalty_max,
            "clip_below_violation": settings.clip_below_violation,
            "qp_tolerance": settings.qp_tolerance,
        },
        "stats": stats,
    })
}

/// Build a zero-order-hold [`ReferenceTrajectory`] from knot values.
pub fn zoh_trajectory(
    params: AcrobotParams,
    t: Vec<f64>,
    x: Vec<[f64; 4]>,
    u: Vec<f64>,
    solver: serde_json::Value,
) -> ReferenceTrajectory {
    ReferenceTrajectory { t, x, u, hold: Hold::Zoh, params, solver }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_start_from_own_solution_converges_immediately() {
        let pb = SwingUpProblem { intervals: 40, ..SwingUpProblem::default() };
        let st = SqpSettings::default();
        let cold = solve(&pb, &st, &InitialGuess::LinearInterpolation).unwrap();
        assert_eq!(cold.status, OcpStatus::Solved, "{}", cold.message);
        let warm = solve(&pb, &st, &InitialGuess::Trajectory(&cold.trajectory)).unwrap();
        assert_eq!(warm.status, OcpStatus::Solved, "{}", warm.message);
        assert!(warm.iterations < cold.iterations / 2, "warm {} vs cold {}", warm.iterations, cold.iterations);
        assert!((warm.cost - cold.cost).abs() < 1e-6 * cold.cost);
        // The knots returned are the RK4 states; the replay agrees with them.
        let v = warm.validation.as_ref().unwrap();
        assert!(v.max_knot_deviation < 1e-2, "{v:?}");
    }

    #[test]
    fn resimulation_checks_sizes() {
        let p = AcrobotParams::default();
        let e = resimulate_zoh(&p, &[0.0, 1.0], &[0.0, 0.0], &[0.0; 4], &[[0.0; 4]; 2], &[0.0; 4], 1e-8).unwrap_err();
        assert!(matches!(e, OcpError::SizeMismatch { .. }));
        // Hanging at rest with u = 0 stays at rest: zero terminal error to the start.
        let v = resimulate_zoh(&p, &[0.0, 0.5, 1.0], &[0.0, 0.0], &[0.0; 4], &[[0.0; 4]; 3], &[0.0; 4], 1e-10).unwrap();
        assert!(v.terminal_error < 1e-12);
    }

    #[test]
    fn settings_validation_catches_inconsistency() {
        assert!(SqpSettings::default().validate().is_ok());
        let s = SqpSettings { initial_trust_radius: 10.0, max_trust_radius: 1.0, ..SqpSettings::default() };
        assert!(matches!(s.validate(), Err(OcpError::InvalidSettings(_))));
        let s = SqpSettings { min_step: 1.0, ..SqpSettings::default() };
        assert!(s.validate().is_err());
        let m = MinHorizonSettings { t_lo: 5.0, t_hi: 4.0, ..MinHorizonSettings::default() };
        assert!(m.validate().is_err());
        let p = SwingUpProblem { input_weight: 0.0, ..SwingUpProblem::default() };
        assert!(matches!(p.validate(), Err(OcpError::InvalidProblem(_))));
    }
}
