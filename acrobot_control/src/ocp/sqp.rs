//! The Sℓ1QP iteration on the multiple-shooting transcription (see the module docs of
//! [`crate::ocp`] for the formulation).
//!
//! Decision vector z = [x_0, u_0, x_1, u_1, …, x_{N−1}, u_{N−1}, x_N] (5N + 4 entries); the QP
//! adds elastic variables p, n ∈ ℝ^{4N+8} (one pair per equality row). Clarabel's standard form
//! is min ½ dᵀPd + qᵀd s.t. A d + s = b, s ∈ 𝒦 with 𝒦 = {0}^{4N+8} × ℝ₊^{2N + 2(4N+8) + 2(4N+4)}:
//!
//! ```text
//! rows 0..4            d_{x0} − p + n                            = x0 − x_0
//! rows 4+4k..8+4k      G_k [d_{xk}; d_{uk}] − d_{x,k+1} − p + n  = x_{k+1} − F(x_k, u_k)
//! rows 4+4N..8+4N      d_{xN} − p + n                            = x_goal − x_N
//! bounds               ±d_{uk} ≤ min(u_max ∓ u_k, Δ),   −p ≤ 0,  −n ≤ 0,   ±d_{x,i} ≤ Δ
//! ```
//!
//! With Clarabel's dual sign convention (P d + q + Aᵀy = 0) the equality duals are the
//! multipliers λ of L = J + λᵀc. The sparsity patterns of P and A never change, so the
//! solver object built on the first iteration is reused with `update_data` (no new
//! allocation by this module inside the loop after that).
//!
//! By default ([`crate::ocp::QpSolver::Riccati`]) the same QPs, plain and elastic, go to the
//! structured interior point of [`super::riccati_qp`] instead (the elastic ones to
//! `qp_tolerance` without its polish, as Clarabel solves them); the assembled Clarabel form is
//! kept for the fallback (an elastic
//! QP the Riccati solver does not solve) and for `QpSolver::Clarabel`. A plain QP it does not
//! solve (e.g. `Stalled`: infeasible) sends the iteration to the elastic QP as with Clarabel.
//!
//! The model decrease is
//! pred = μ(‖c‖₁ − ‖p − n‖₁) − ∇Jᵀd − ½dᵀHd and the step is accepted when
//! (max_{j<m} φ_μ(z_{i−j}) − φ_μ(z + d)) / pred ≥ 1e-4.

use std::time::Instant;

use acrobot_sim::model::State;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::SMatrix;

use super::convexify::{convexify, Mat5};
use super::curvature::IntervalCurvature;
use super::riccati_qp::{OcpQp, RiccatiQp, RiccatiQpSettings, RiccatiQpStatus};
use super::timing::{self, Phase, Stage};
use super::transcription::{interval_map, IntervalJacobian};
use super::validate::resimulate_zoh;
use super::{
    solver_json, zoh_trajectory, HessianApprox, InitialGuess, OcpError, OcpSolution, OcpStatus, QpSolver, SqpSettings,
    SwingUpProblem,
};
use crate::trajectory::Hold;

type Vec4 = nalgebra::Vector4<f64>;
type Vec5 = SMatrix<f64, 5, 1>;

/// Initial decision vector from a guess (sizes and values checked, inputs clipped to the bounds).
pub(crate) fn initial_point(problem: &SwingUpProblem, guess: &InitialGuess) -> Result<Vec<f64>, OcpError> {
    let n = problem.intervals;
    let mut z = vec![0.0; 5 * n + 4];
    let (x0, g) = (problem.x0, problem.goal);
    match guess {
        InitialGuess::LinearInterpolation => {
            for k in 0..=n {
                let s = k as f64 / n as f64;
                for i in 0..4 {
                    z[5 * k + i] = x0[i] + s * (g[i] - x0[i]);
                }
            }
        }
        InitialGuess::Explicit { x, u } => {
            if x.len() != n + 1 {
                return Err(OcpError::SizeMismatch { what: "initial-guess states", expected: n + 1, found: x.len() });
            }
            if u.len() != n {
                return Err(OcpError::SizeMismatch { what: "initial-guess inputs", expected: n, found: u.len() });
            }
            if x.iter().flatten().chain(u.iter()).any(|v| !v.is_finite()) {
                return Err(OcpError::InvalidGuess("non-finite value in the initial guess".into()));
            }
            for k in 0..=n {
                z[5 * k..5 * k + 4].copy_from_slice(&x[k]);
                if k < n {
                    z[5 * k + 4] = u[k];
                }
            }
        }
        InitialGuess::Trajectory(traj) => {
            traj.validate()?;
            let (t0, dur) = (traj.t[0], traj.duration());
            let h = problem.step();
            let sample_x = |s: f64| -> [f64; 4] {
                let j = traj.t.partition_point(|&tj| tj <= s).clamp(1, traj.t.len() - 1);
                let (ta, tb) = (traj.t[j - 1], traj.t[j]);
                let w = ((s - ta) / (tb - ta)).clamp(0.0, 1.0);
                std::array::from_fn(|i| traj.x[j - 1][i] + w * (traj.x[j][i] - traj.x[j - 1][i]))
            };
            let sample_u = |s: f64| -> f64 {
                let j = traj.t.partition_point(|&tj| tj <= s).clamp(1, traj.t.len() - 1);
                match traj.hold {
                    Hold::Zoh => traj.u[j - 1],
                    Hold::Foh => {
                        let (ta, tb) = (traj.t[j - 1], traj.t[j]);
                        let w = ((s - ta) / (tb - ta)).clamp(0.0, 1.0);
                        traj.u[j - 1] + w * (traj.u[j] - traj.u[j - 1])
                    }
                }
            };
            let scale = dur / problem.horizon;
            for k in 0..=n {
                let s = t0 + k as f64 * h * scale;
                z[5 * k..5 * k + 4].copy_from_slice(&sample_x(s));
                if k < n {
                    z[5 * k + 4] = sample_u(t0 + (k as f64 + 0.5) * h * scale);
                }
            }
        }
    }
    z[0..4].copy_from_slice(&x0);
    for k in 0..n {
        z[5 * k + 4] = z[5 * k + 4].clamp(-problem.u_max, problem.u_max);
    }
    Ok(z)
}

/// Sparsity patterns and preallocated buffers of the SQP.
struct Workspace {
    /// First trust-region row (±d_{x,i} ≤ Δ; on the inputs the bound rows carry Δ).
    m_tr: usize,
    m_eq: usize,
    nq: usize,
    a: CscMatrix<f64>,
    /// Index into a.nzval of G_k[i, j] (k·20 + i·5 + j).
    a_pos: Vec<usize>,
    p: CscMatrix<f64>,
    /// Index into p.nzval of H_k[r, c], r ≤ c (k·15 + running).
    p_pos: Vec<usize>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Workspace {
    /// `elastic`: with the p, n columns and their sign rows (the Sℓ1QP); without them the plain
    /// QP (same z columns with the same entry counts, so `a_pos`, `p_pos` and the first
    /// `colptr[nz]` entries of A and P coincide between the two).
    fn new(n: usize, elastic: bool) -> Self {
        let m_eq = 4 * n + 8;
        let nz = 5 * n + 4;
        let m_el = if elastic { 2 * m_eq } else { 0 };
        let m_tr = m_eq + 2 * n + m_el;
        // Trust-region rows for the 4N + 4 state entries only: on the inputs the bound rows
        // carry it (±d_u ≤ min(u_max ∓ u, Δ)), the same feasible set with 2N fewer rows.
        let m_in = 2 * n + m_el + 2 * (nz - n);
        let nq = nz + m_el;
        let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
        let mut a_pos = vec![0usize; 20 * n];
        let push = |rowval: &mut Vec<usize>, nzval: &mut Vec<f64>, r: usize, v: f64| {
            rowval.push(r);
            nzval.push(v);
            rowval.len() - 1
        };
        for k in 0..n {
            for j in 0..5 {
                if j < 4 {
                    if k == 0 {
                        push(&mut rowval, &mut nzval, j, 1.0);
                    } else {
                        push(&mut rowval, &mut nzval, 4 + 4 * (k - 1) + j, -1.0);
                    }
                }
                for i in 0..4 {
                    a_pos[20 * k + 5 * i + j] = push(&mut rowval, &mut nzval, 4 + 4 * k + i, 0.0);
                }
                if j == 4 {
                    push(&mut rowval, &mut nzval, m_eq + 2 * k, 1.0);
                    push(&mut rowval, &mut nzval, m_eq + 2 * k + 1, -1.0);
                }
                if j < 4 {
                    let s = 4 * k + j;
                    push(&mut rowval, &mut nzval, m_tr + 2 * s, 1.0);
                    push(&mut rowval, &mut nzval, m_tr + 2 * s + 1, -1.0);
                }
                colptr.push(rowval.len());
            }
        }
        for j in 0..4 {
            push(&mut rowval, &mut nzval, 4 + 4 * (n - 1) + j, -1.0);
            push(&mut rowval, &mut nzval, 4 + 4 * n + j, 1.0);
            let s = 4 * n + j;
            push(&mut rowval, &mut nzval, m_tr + 2 * s, 1.0);
            push(&mut rowval, &mut nzval, m_tr + 2 * s + 1, -1.0);
            colptr.push(rowval.len());
        }
        // Elastic variables: row i gets −p_i + n_i, with p, n ≥ 0.
        for (sign, off) in [(-1.0, 0usize), (1.0, m_eq)].into_iter().filter(|_| elastic) {
            for i in 0..m_eq {
                push(&mut rowval, &mut nzval, i, sign);
                push(&mut rowval, &mut nzval, m_eq + 2 * n + off + i, -1.0);
                colptr.push(rowval.len());
            }
        }
        let a = CscMatrix::new(m_eq + m_in, nq, colptr, rowval, nzval);

        let (mut pc, mut pr, mut pv) = (vec![0usize], Vec::new(), Vec::new());
        let mut p_pos = vec![0usize; 15 * n];
        for k in 0..n {
            let mut idx = 0;
            for c in 0..5 {
                for r in 0..=c {
                    pr.push(5 * k + r);
                    pv.push(0.0);
                    p_pos[15 * k + idx] = pr.len() - 1;
                    idx += 1;
                }
                pc.push(pr.len());
            }
        }
        for c in 5 * n..nq {
            pr.push(c);
            pv.push(0.0);
            pc.push(pr.len());
        }
        let p = CscMatrix::new(nq, nq, pc, pr, pv);
        let cones = vec![SupportedConeT::ZeroConeT(m_eq), SupportedConeT::NonnegativeConeT(m_in)];
        Self { m_eq, m_tr, nq, a, a_pos, p, p_pos, q: vec![0.0; nq], b: vec![0.0; m_eq + m_in], cones }
    }
}

#[inline]
fn xk(z: &[f64], k: usize) -> State {
    State::new(z[5 * k], z[5 * k + 1], z[5 * k + 2], z[5 * k + 3])
}

/// Evaluate F_k (and optionally G_k) at z into the buffers; returns (cost, ‖c‖₁, ‖c‖∞, ‖c_term‖∞).
struct Evaluator<'a> {
    problem: &'a SwingUpProblem,
    h: f64,
    m: usize,
}

impl Evaluator<'_> {
    fn cost(&self, z: &[f64]) -> f64 {
        let r = self.problem.input_weight * self.h;
        (0..self.problem.intervals).map(|k| r * z[5 * k + 4] * z[5 * k + 4]).sum()
    }

    /// Fills `f` (and `g` if given, recording the stages for the exact curvature); writes the
    /// constraint vector c into `c`.
    fn eval(
        &self,
        z: &[f64],
        f: &mut [State],
        g: Option<(&mut [IntervalJacobian], &mut IntervalCurvature)>,
        c: &mut [f64],
    ) {
        let pb = self.problem;
        let n = pb.intervals;
        match g {
            Some((g, curv)) => {
                for k in 0..n {
                    let (fk, gk) = curv.forward(k, &pb.params, &xk(z, k), z[5 * k + 4], self.h);
                    f[k] = fk;
                    g[k] = gk;
                }
            }
            None => {
                for k in 0..n {
                    f[k] = interval_map(&pb.params, &xk(z, k), z[5 * k + 4], self.h, self.m);
                }
            }
        }
        for i in 0..4 {
            c[i] = z[i] - pb.x0[i];
            c[4 + 4 * n + i] = z[5 * n + i] - pb.goal[i];
        }
        for k in 0..n {
            for i in 0..4 {
                c[4 + 4 * k + i] = f[k][i] - z[5 * (k + 1) + i];
            }
        }
    }
}

fn norms(c: &[f64], n: usize) -> (f64, f64, f64) {
    let l1 = c.iter().map(|v| v.abs()).sum::<f64>();
    let linf = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let term = c[4 + 4 * n..].iter().fold(0.0f64, |a, v| a.max(v.abs()));
    (l1, linf, term)
}

/// Powell-damped BFGS update of one block: B ← B − B s sᵀB / sᵀBs + r rᵀ / sᵀr.
fn damped_bfgs(b: &mut Mat5, s: &Vec5, y: &Vec5) {
    let bs = *b * s;
    let sbs = s.dot(&bs);
    if !(sbs.is_finite() && sbs > 1e-14 * s.norm_squared().max(1e-300)) || s.norm() < 1e-14 {
        return;
    }
    let sy = s.dot(y);
    let theta = if sy >= 0.2 * sbs { 1.0 } else { 0.8 * sbs / (sbs - sy) };
    let r = y * theta + bs * (1.0 - theta);
    let sr = s.dot(&r);
    if !(sr.is_finite() && sr > 0.0) {
        return;
    }
    let upd = *b - bs * bs.transpose() / sbs + r * r.transpose() / sr;
    if upd.iter().all(|v| v.is_finite()) {
        *b = upd;
    }
}

/// The constraint curvature ([`IntervalCurvature`]) made positive definite by replacing every eigenvalue σ with
/// max(|σ|, δ) (mirroring), or with max(σ, δ) (clipping) when `clip`.
fn convexified_block(sym: &Mat5, reg: f64, clip: bool) -> Mat5 {
    let eig = sym.symmetric_eigen();
    let floor = reg.max(1e-8);
    let vals = if clip { eig.eigenvalues.map(|v| v.max(floor)) } else { eig.eigenvalues.map(|v| v.abs().max(floor)) };
    let out = eig.eigenvectors * Mat5::from_diagonal(&vals) * eig.eigenvectors.transpose();
    if out.iter().all(|v| v.is_finite()) {
        out
    } else {
        Mat5::from_diagonal(&Vec5::new(reg, reg, reg, reg, 0.0))
    }
}

/// Solve the swing-up problem from `guess`.
///
/// From the default guess the problem is first solved on [`SqpSettings::coarse_intervals`]
/// intervals and the result refined to N (coarse inputs held, fine states simulated, costate
/// interpolated as the multipliers); when either stage does not end
/// Solved, the fine grid is solved directly from the guess (the refinement's iterations are
/// counted in the result).
///
/// With [`SqpSettings::cost_only_phase`] the iteration first globalizes with the cost-only
/// Hessian; if that run ends [`OcpStatus::Infeasible`] and
/// [`SqpSettings::restart_on_infeasible`] is set, it is repeated once from the same guess with
/// the exact (convexified) Hessian throughout, within the same time cap, so Infeasible is only
/// reported when both strategies end at a stationary point of the violation.
pub fn solve(problem: &SwingUpProblem, settings: &SqpSettings, guess: &InitialGuess) -> Result<OcpSolution, OcpError> {
    problem.validate()?;
    settings.validate()?;
    let start = Instant::now();
    let mut earlier: Option<(usize, usize, String)> = None;
    if let Some(nc) = coarse_grid(problem, settings, guess) {
        let coarse_problem = SwingUpProblem { intervals: nc, ..problem.clone() };
        let coarse_settings = SqpSettings { validate: false, restart_on_infeasible: false, ..settings.clone() };
        let zc = initial_point(&coarse_problem, guess)?;
        timing::set_stage(Stage::Coarse);
        let (coarse, coarse_warm) =
            solve_from(&coarse_problem, &coarse_settings, zc, settings.cost_only_phase, start, None)?;
        let coarse_stats = serde_json::json!({
            "intervals": nc,
            "status": coarse.status.as_str(),
            "iterations": coarse.iterations,
            "qp_iterations": coarse.qp_iterations,
            "qp_fallbacks": coarse.trajectory.solver["stats"]["qp_fallbacks"],
            "cost": coarse.cost,
        });
        if coarse.status != OcpStatus::Solved {
            earlier = Some((
                coarse.iterations,
                coarse.qp_iterations,
                format!("coarse N = {nc} solve ended {}", coarse.status.as_str()),
            ));
        } else {
            timing::set_stage(Stage::Fine);
            let (zf, lamf) = timing::time(Phase::Refine, || refine(problem, settings, &coarse, &coarse_warm.lam, nc));
            let warm = WarmStart { lam: lamf, mu: coarse_warm.mu, delta: settings.refine_trust_radius };
            let (mut fine, _) = solve_from(problem, settings, zf, false, start, Some(warm))?;
            if fine.status == OcpStatus::Solved {
                let fine_iterations = fine.iterations;
                absorb(&mut fine, coarse.iterations, coarse.qp_iterations, None, "coarse", coarse_stats);
                fine.trajectory.solver["stats"]["fine_iterations"] = serde_json::json!(fine_iterations);
                return Ok(fine);
            }
            let note = format!("refinement from N = {nc} ended {}", fine.status.as_str());
            earlier = Some((coarse.iterations + fine.iterations, coarse.qp_iterations + fine.qp_iterations, note));
        }
    }
    timing::set_stage(Stage::Direct);
    let mut sol = solve_direct(problem, settings, guess, start)?;
    if let Some((its, qp_its, note)) = earlier {
        // The failed refinement's work counts too.
        let message = format!("on the fine grid directly after {its} iterations of refinement: {note}");
        absorb(&mut sol, its, qp_its, Some(message), "coarse", serde_json::json!(note));
    }
    Ok(sol)
}

/// Add an earlier stage's iterations to `sol` (fields and the stats JSON), append `message`
/// in parentheses and record `value` under `key` in the stats.
fn absorb(
    sol: &mut OcpSolution,
    iterations: usize,
    qp_iterations: usize,
    message: Option<String>,
    key: &str,
    value: serde_json::Value,
) {
    sol.iterations += iterations;
    sol.qp_iterations += qp_iterations;
    if let Some(m) = message {
        sol.message = format!("{} ({m})", sol.message);
    }
    let stats = &mut sol.trajectory.solver["stats"];
    stats["iterations"] = serde_json::json!(sol.iterations);
    stats["qp_iterations"] = serde_json::json!(sol.qp_iterations);
    stats["message"] = serde_json::json!(sol.message);
    stats[key] = value;
}

/// The fine grid from `guess`, with the restart of [`solve`].
fn solve_direct(
    problem: &SwingUpProblem,
    settings: &SqpSettings,
    guess: &InitialGuess,
    start: Instant,
) -> Result<OcpSolution, OcpError> {
    let z0 = initial_point(problem, guess)?;
    let (first, _) = solve_from(problem, settings, z0.clone(), settings.cost_only_phase, start, None)?;
    let restart = first.status == OcpStatus::Infeasible
        && settings.cost_only_phase
        && settings.restart_on_infeasible
        && settings.hessian != HessianApprox::CostOnly
        && start.elapsed() < settings.max_duration;
    if !restart {
        return Ok(first);
    }
    let (mut second, _) = solve_from(problem, settings, z0, false, start, None)?;
    let message = format!(
        "after a restart: the cost-only globalization ended infeasible after {} iterations with violation {:.3e}",
        first.iterations, first.constraint_violation
    );
    let restart = serde_json::json!({
        "reason": "cost-only globalization ended infeasible",
        "first_pass_iterations": first.iterations,
        "first_pass_violation": first.constraint_violation,
    });
    absorb(&mut second, first.iterations, first.qp_iterations, Some(message), "restart", restart);
    Ok(second)
}

thread_local! {
    /// QPs recorded by [`capture_qps`] (off unless a capture is running on this thread).
    static CAPTURE: std::cell::RefCell<Option<Vec<OcpQp>>> = const { std::cell::RefCell::new(None) };
}

/// Run `f` (e.g. a [`solve`] with [`crate::ocp::QpSolver::Riccati`]) and return every
/// structured QP the SQP handed to the Riccati solver on this thread meanwhile, in order
/// (for tests comparing the QP solvers on the QPs of real iterations; allocates per QP).
pub fn capture_qps<T>(f: impl FnOnce() -> T) -> (T, Vec<OcpQp>) {
    CAPTURE.with_borrow_mut(|c| *c = Some(Vec::new()));
    let out = f();
    let qps = CAPTURE.with_borrow_mut(|c| c.take()).unwrap_or_default();
    (out, qps)
}

/// Multipliers, penalty and trust radius carried into a run (grid refinement).
struct WarmStart {
    lam: Vec<f64>,
    mu: f64,
    delta: f64,
}

/// Why an iteration stopped the run: the final status and its message.
type Stop = (OcpStatus, String);

/// What the iteration does after a phase: go on to the next phase, or start the next
/// iteration (penalty raised or step rejected).
#[derive(PartialEq)]
enum Flow {
    Next,
    Again,
}

/// The QP step of one iteration and the quantities the later phases test it with.
struct QpStep {
    /// The plain QP (no elastic variables) gave the step.
    solved_plain: bool,
    /// The tight-tolerance plain solver was chosen.
    use_tight: bool,
    /// max |λ| of the QP's own multipliers (bounded by μ in the elastic QP).
    lam_max: f64,
    /// ‖d_z‖∞.
    dmax: f64,
    /// ‖c + ∇cᵀd‖₁ = ‖p − n‖₁, the violation the QP model predicts after the step.
    r_lin: f64,
    /// The step reaches the trust radius.
    tr_active: bool,
}

/// The state of one SQP run, laid out as an interior-point / PANOC engine: the iterate, the
/// multipliers, penalty and trust radius, the QP workspaces and solvers, the buffers, and the
/// counters. One method per phase of an iteration ([`Sqp::assemble`], [`Sqp::solve_subproblem`],
/// [`Sqp::check_termination`], [`Sqp::check_optimality`], [`Sqp::trust_region_test`],
/// [`Sqp::update_radius`], [`Sqp::accept`]); [`solve_from`] is the loop over them.
struct Sqp<'a> {
    problem: &'a SwingUpProblem,
    settings: &'a SqpSettings,
    ev: Evaluator<'a>,
    cost_only_phase: bool,
    n: usize,
    nz: usize,
    h: f64,
    /// 2 R h, the exact cost Hessian on every input.
    two_rh: f64,
    reg: f64,
    rho_term: f64,
    /// The Sℓ1QP (elastic) and plain workspaces; the plain one shares the first entries of A, P.
    ws: Workspace,
    wp: Workspace,
    nnz_a: usize,
    nnz_p: usize,
    solver: Option<DefaultSolver<f64>>,
    plain_solver: Option<DefaultSolver<f64>>,
    plain_tight: Option<DefaultSolver<f64>>,
    qp_settings: DefaultSettings<f64>,
    tight_settings: DefaultSettings<f64>,
    /// Try the plain QP (no elastic variables) while the last QP step was linearly feasible.
    try_plain: bool,
    /// The structured QP of this iteration and the Riccati solver ([`QpSolver::Riccati`]).
    rqp: OcpQp,
    riccati: Option<RiccatiQp>,
    riccati_settings: RiccatiQpSettings,
    riccati_tight: RiccatiQpSettings,
    /// Elastic QPs the Riccati solver did not solve (handed to Clarabel).
    qp_fallbacks: usize,
    z: Vec<f64>,
    f: Vec<State>,
    g: Vec<IntervalJacobian>,
    g_new: Vec<IntervalJacobian>,
    f_trial: Vec<State>,
    c: Vec<f64>,
    c_trial: Vec<f64>,
    z_trial: Vec<f64>,
    z_soc: Vec<f64>,
    c_soc: Vec<f64>,
    d: Vec<f64>,
    lam: Vec<f64>,
    /// (J, ‖c‖₁) of the last accepted iterates (non-monotone reference).
    hist: Vec<(f64, f64)>,
    blocks: Vec<Mat5>,
    /// Buffers of the exact constraint curvature.
    curv: IntervalCurvature,
    hk_used: Vec<Mat5>,
    w_exact: Vec<Mat5>,
    m_blk: Vec<Mat5>,
    at_bound: Vec<bool>,
    /// Particular solution δx_p of the linearized dynamics (δu = 0), k = 0..N−1, and at N.
    dp: Vec<Vec4>,
    dp_n: Vec4,
    cost: f64,
    v1: f64,
    vinf: f64,
    vterm: f64,
    mu: f64,
    delta: f64,
    lam_valid: bool,
    iterations: usize,
    qp_iterations: usize,
    plain_solves: usize,
    soc_tries: usize,
    soc_accepted: usize,
    last_step: f64,
}

impl<'a> Sqp<'a> {
    /// Buffers and workspaces for N intervals, the iterate z evaluated (with Jacobians).
    fn new(
        problem: &'a SwingUpProblem,
        settings: &'a SqpSettings,
        z: Vec<f64>,
        cost_only_phase: bool,
        warm: Option<WarmStart>,
    ) -> Self {
        let n = problem.intervals;
        let h = problem.step();
        let ws = Workspace::new(n, true);
        let wp = Workspace::new(n, false);
        let (nnz_a, nnz_p) = (wp.a.nzval.len(), wp.p.nzval.len());
        let nz = 5 * n + 4;
        let reg = settings.regularization;
        let qp_settings = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: settings.qp_max_iterations,
            time_limit: settings.max_duration.as_secs_f64(),
            iterative_refinement_enable: settings.qp_iterative_refinement,
            tol_gap_abs: settings.qp_tolerance,
            tol_gap_rel: settings.qp_tolerance,
            tol_feas: settings.qp_tolerance,
            ..DefaultSettings::default()
        };
        let tight_settings = DefaultSettings::<f64> {
            tol_gap_abs: settings.qp_tolerance_tight,
            tol_gap_rel: settings.qp_tolerance_tight,
            tol_feas: settings.qp_tolerance_tight,
            ..qp_settings.clone()
        };
        let m_eq = ws.m_eq;
        let nq = ws.nq;
        // The elastic QPs are solved to `qp_tolerance` without the polish, as Clarabel solves them
        // on the Clarabel path ([`RiccatiQpSettings::polish`]); the tight QPs are plain.
        let riccati_settings = RiccatiQpSettings {
            max_iterations: settings.qp_max_iterations,
            tolerance: settings.qp_tolerance,
            polish: false,
            ..RiccatiQpSettings::default()
        };
        let riccati_tight = RiccatiQpSettings { tolerance: settings.qp_tolerance_tight, ..riccati_settings };
        let use_riccati = settings.qp_solver != QpSolver::Clarabel;
        let mut s = Self {
            problem,
            settings,
            ev: Evaluator { problem, h, m: settings.substeps },
            cost_only_phase,
            n,
            nz,
            h,
            two_rh: 2.0 * problem.input_weight * h,
            reg,
            rho_term: settings.terminal_weight,
            ws,
            wp,
            nnz_a,
            nnz_p,
            solver: None,
            plain_solver: None,
            plain_tight: None,
            qp_settings,
            tight_settings,
            try_plain: false,
            rqp: OcpQp::zeros(if use_riccati { n } else { 1 }),
            riccati: use_riccati.then(|| spare::riccati(n)),
            riccati_settings,
            riccati_tight,
            qp_fallbacks: 0,
            z,
            f: vec![State::zeros(); n],
            g: vec![IntervalJacobian::zeros(); n],
            g_new: vec![IntervalJacobian::zeros(); n],
            f_trial: vec![State::zeros(); n],
            c: vec![0.0; m_eq],
            c_trial: vec![0.0; m_eq],
            z_trial: vec![0.0; nz],
            z_soc: vec![0.0; nz],
            c_soc: vec![0.0; m_eq],
            d: vec![0.0; nq],
            lam: vec![0.0; m_eq],
            hist: Vec::with_capacity(settings.nonmonotone_memory),
            blocks: vec![Mat5::from_diagonal(&Vec5::new(reg, reg, reg, reg, 0.0)); n],
            curv: spare::curvature(n, settings.substeps),
            hk_used: vec![Mat5::zeros(); n],
            w_exact: vec![Mat5::zeros(); n],
            m_blk: vec![Mat5::zeros(); n],
            at_bound: vec![false; n],
            dp: vec![Vec4::zeros(); n],
            dp_n: Vec4::zeros(),
            cost: 0.0,
            v1: 0.0,
            vinf: 0.0,
            vterm: 0.0,
            mu: settings.penalty_init,
            delta: settings.initial_trust_radius,
            lam_valid: false,
            iterations: 0,
            qp_iterations: 0,
            plain_solves: 0,
            soc_tries: 0,
            soc_accepted: 0,
            last_step: f64::NAN,
        };
        s.ev.eval(&s.z, &mut s.f, Some((&mut s.g, &mut s.curv)), &mut s.c);
        s.cost = s.ev.cost(&s.z);
        (s.v1, s.vinf, s.vterm) = norms(&s.c, n);
        if let Some(w) = &warm {
            s.lam.copy_from_slice(&w.lam);
            s.mu = w.mu;
            s.delta = w.delta;
            s.lam_valid = true;
            s.try_plain = settings.plain_qp_first;
        }
        s
    }

    /// One iteration: assemble, solve the QP, the termination and penalty tests, the
    /// trust-region test on the merit, then accept or reject the step.
    fn iterate(&mut self) -> Result<(), Stop> {
        let reduced = self.assemble();
        let step = self.solve_subproblem(reduced)?;
        if self.check_termination(&step)? == Flow::Again {
            return Ok(());
        }
        let pred = self.check_optimality(&step)?;
        let (rho, dmax) = self.trust_region_test(&step, pred);
        if self.update_radius(&step, rho, dmax, pred)? == Flow::Again {
            return Ok(());
        }
        self.accept(dmax);
        Ok(())
    }

    /// Assemble the QP (values only; patterns fixed): A's Jacobian blocks, the Hessian
    /// blocks (convexified per the settings), q and b. Returns whether the reduced-Hessian
    /// model is used this iteration.
    fn assemble(&mut self) -> bool {
        let (n, nz) = (self.n, self.nz);
        let reduced = timing::time(Phase::Hessian, || self.hessian_blocks());
        if reduced {
            self.reduced_gradient();
        }
        let ws = &mut self.ws;
        for (k, hk) in self.hk_used.iter().enumerate() {
            let mut idx = 0;
            for cc in 0..5 {
                for r in 0..=cc {
                    ws.p.nzval[ws.p_pos[15 * k + idx]] = hk[(r, cc)];
                    idx += 1;
                }
            }
        }
        ws.q[5 * n..5 * n + 4].fill(0.0);
        if reduced {
            // ½ρ‖δx_N − t‖² (t = x_goal − x_N = −c_T) with the correction ρ δx_{p,N}.
            for i in 0..4 {
                ws.q[5 * n + i] = self.rho_term * (self.dp_n[i] + self.c[4 + 4 * n + i]);
            }
        }
        ws.b[ws.m_tr..].fill(self.delta);
        ws.q[nz..].fill(self.mu);
        for (bi, ci) in ws.b[..ws.m_eq].iter_mut().zip(self.c.iter()) {
            *bi = -ci;
        }
        if self.riccati.is_some() {
            self.fill_structured();
        }
        reduced
    }

    /// The structured form of the assembled QP for the Riccati solver: the same blocks,
    /// gradient and rows; the input bounds and the trust region as the box.
    fn fill_structured(&mut self) {
        let (n, nz, delta, ws, qp) = (self.n, self.nz, self.delta, &self.ws, &mut self.rqp);
        qp.hess.copy_from_slice(&self.hk_used);
        qp.jac.copy_from_slice(&self.g);
        qp.grad.copy_from_slice(&ws.q[..nz]);
        qp.rhs.copy_from_slice(&ws.b[..ws.m_eq]);
        qp.lower.fill(-delta);
        qp.upper.fill(delta);
        for k in 0..n {
            qp.upper[5 * k + 4] = ws.b[ws.m_eq + 2 * k];
            qp.lower[5 * k + 4] = -ws.b[ws.m_eq + 2 * k + 1];
        }
    }

    /// A's G_k entries, the Hessian blocks `hk_used`, the input gradient and input bounds;
    /// with the reduced model the convexification of [`convexify`] (falling back to per-block
    /// mirroring when it fails). Returns whether the reduced model is used.
    fn hessian_blocks(&mut self) -> bool {
        let (problem, settings, reg, two_rh) = (self.problem, self.settings, self.reg, self.two_rh);
        let (vinf, z) = (self.vinf, &self.z);
        // Far from feasibility (and before the penalty had to be raised) the constraint
        // curvature is weighted by multipliers that mean little yet: cost-only model.
        let cheap =
            self.cost_only_phase && vinf >= settings.cost_only_above_violation && self.mu <= settings.penalty_init;
        let mut reduced = settings.hessian == HessianApprox::ExactReduced
            && self.lam_valid
            && !cheap
            && vinf < settings.reduced_below_violation;
        let ws = &mut self.ws;
        for k in 0..self.n {
            let gk = &self.g[k];
            for i in 0..4 {
                for j in 0..5 {
                    ws.a.nzval[ws.a_pos[20 * k + 5 * i + j]] = gk[(i, j)];
                }
            }
            let reg_diag = || Mat5::from_diagonal(&Vec5::new(reg, reg, reg, reg, 0.0));
            let lam_k = &self.lam[4 + 4 * k..8 + 4 * k];
            let mut hk = match settings.hessian {
                _ if !self.lam_valid => reg_diag(),
                _ if cheap => Mat5::from_diagonal(&Vec5::new(reg, reg, reg, reg, reg)),
                HessianApprox::BlockBfgs => self.blocks[k],
                HessianApprox::CostOnly => reg_diag(),
                HessianApprox::ExactConvexified | HessianApprox::ExactReduced => {
                    let lam = nalgebra::Vector4::new(lam_k[0], lam_k[1], lam_k[2], lam_k[3]);
                    self.curv.hessian(k, self.h, &lam)
                }
            };
            if settings.hessian != HessianApprox::BlockBfgs
                && settings.hessian != HessianApprox::CostOnly
                && self.lam_valid
                && !cheap
                && !reduced
            {
                hk = convexified_block(&hk, reg, vinf < settings.clip_below_violation);
            }
            hk[(4, 4)] += two_rh;
            self.hk_used[k] = hk;
            ws.q[5 * k..5 * k + 4].fill(0.0);
            ws.q[5 * k + 4] = two_rh * z[5 * k + 4];
            ws.b[ws.m_eq + 2 * k] = (problem.u_max - z[5 * k + 4]).min(self.delta);
            ws.b[ws.m_eq + 2 * k + 1] = (problem.u_max + z[5 * k + 4]).min(self.delta);
        }
        if reduced {
            self.w_exact.copy_from_slice(&self.hk_used);
            for (k, ab) in self.at_bound.iter_mut().enumerate() {
                *ab = z[5 * k + 4].abs() >= problem.u_max * (1.0 - 1e-9);
            }
            let rep =
                convexify(&mut self.w_exact, &self.g, &self.at_bound, reg.max(1e-8), self.rho_term, &mut self.m_blk);
            let mmax = rep.max_entry;
            if rep.indefinite > 0 || !(mmax.is_finite() && mmax < 1e12) {
                // Reduced Hessian not positive definite on the free inputs (still far from a
                // local minimizer) or badly scaled: per-block eigenvalue mirroring this time.
                reduced = false;
                for hk in self.hk_used.iter_mut() {
                    hk[(4, 4)] -= two_rh;
                    *hk = convexified_block(hk, reg, vinf < settings.clip_below_violation);
                    hk[(4, 4)] += two_rh;
                }
            } else {
                self.hk_used.copy_from_slice(&self.m_blk);
            }
        }
        reduced
    }

    /// Particular solution of the linearized dynamics (δu = 0) and the gradient
    /// correction q += (W' − M) δw_p.
    fn reduced_gradient(&mut self) {
        let c = &self.c;
        let mut dx = Vec4::new(-c[0], -c[1], -c[2], -c[3]);
        for k in 0..self.n {
            self.dp[k] = dx;
            let wp = Vec5::new(dx[0], dx[1], dx[2], dx[3], 0.0);
            let corr = (self.w_exact[k] - self.hk_used[k]) * wp;
            for i in 0..5 {
                self.ws.q[5 * k + i] += corr[i];
            }
            let ck = Vec4::new(c[4 + 4 * k], c[5 + 4 * k], c[6 + 4 * k], c[7 + 4 * k]);
            dx = self.g[k].fixed_view::<4, 4>(0, 0) * dx + ck;
        }
        self.dp_n = dx;
    }

    /// Solve the QP subproblem into d and λ.
    ///
    /// The plain QP first (when the last step was linearly consistent): if it is feasible
    /// with multipliers |λ| < 0.95 μ, its solution with p = n = 0 is also the solution of
    /// the elastic QP (exact ℓ1 penalty), so the iterates are the Sℓ1QP's at about half the
    /// QP size. Otherwise (infeasible, failed, or multipliers at the penalty) the elastic QP.
    fn solve_subproblem(&mut self, reduced: bool) -> Result<QpStep, Stop> {
        let use_tight = self.vinf < self.settings.tight_qp_below;
        let solved_plain = self.solve_plain(use_tight);
        if !solved_plain {
            self.solve_elastic()?;
        }
        // The QP's own multipliers are bounded by the penalty (|y| ≤ μ): the penalty test uses them.
        let lam_max = self.lam.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if reduced {
            self.map_multipliers();
        }
        let (nz, m_eq, d) = (self.nz, self.ws.m_eq, &self.d);
        let dmax = d[..nz].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        // ‖c + ∇cᵀd‖₁ = ‖p − n‖₁: the violation the QP model predicts after the step.
        let r_lin: f64 = (0..m_eq).map(|i| (d[nz + i] - d[nz + m_eq + i]).abs()).sum();
        self.try_plain = self.settings.plain_qp_first && r_lin <= 1e-9 * (1.0 + self.v1);
        self.last_step = dmax;
        let tr_active = dmax >= 0.99 * self.delta;
        Ok(QpStep { solved_plain, use_tight, lam_max, dmax, r_lin, tr_active })
    }

    /// The plain QP (both plain solvers set up on the first iteration); true when it gave the
    /// step. A consistent linearization with multipliers at the penalty raises μ (steering).
    fn solve_plain(&mut self, use_tight: bool) -> bool {
        let (nz, delta, settings) = (self.nz, self.delta, self.settings);
        if self.riccati.is_some() {
            return self.try_plain && self.solve_plain_riccati(use_tight);
        }
        if !(self.try_plain || self.plain_solver.is_none()) {
            return false;
        }
        let (ws, wp) = (&self.ws, &mut self.wp);
        wp.a.nzval.copy_from_slice(&ws.a.nzval[..self.nnz_a]);
        wp.p.nzval.copy_from_slice(&ws.p.nzval[..self.nnz_p]);
        wp.q.copy_from_slice(&ws.q[..nz]);
        wp.b[..wp.m_tr].copy_from_slice(&ws.b[..wp.m_tr]);
        wp.b[wp.m_tr..].fill(delta);
        if self.plain_solver.is_none() {
            // Both plain solvers are set up on the first iteration (no allocation later).
            let qs = self.qp_settings.clone();
            self.plain_solver = DefaultSolver::new(&wp.p, &wp.q, &wp.a, &wp.b, &wp.cones, qs).ok();
            let ts = self.tight_settings.clone();
            self.plain_tight = DefaultSolver::new(&wp.p, &wp.q, &wp.a, &wp.b, &wp.cones, ts).ok();
        }
        // Near the solution the QP must be accurate to well below constraint_tol.
        let chosen = if use_tight { self.plain_tight.as_mut() } else { self.plain_solver.as_mut() };
        let pq = chosen.and_then(|s| s.update_data(&wp.p.nzval, &wp.q, &wp.a.nzval, &wp.b).ok().map(|_| s));
        let (Some(pq), true) = (pq, self.try_plain) else {
            return false;
        };
        timing::time(Phase::Qp, || pq.solve());
        self.qp_iterations += pq.solution.iterations as usize;
        if !matches!(pq.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return false;
        }
        let m_eq = self.ws.m_eq;
        let lmax = pq.solution.z[..m_eq].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if lmax >= 0.95 * self.mu && 2.0 * lmax <= settings.penalty_max && lmax.is_finite() {
            // Steering: the linearization is consistent and its multipliers are known,
            // so raise μ above them (exact-penalty threshold) instead of going elastic.
            self.mu = 2.0 * lmax;
            self.hist.clear();
        }
        if lmax < 0.95 * self.mu && pq.solution.x.iter().chain(pq.solution.z.iter()).all(|v| v.is_finite()) {
            self.d[..nz].copy_from_slice(&pq.solution.x);
            self.d[nz..].fill(0.0);
            self.lam.copy_from_slice(&pq.solution.z[..m_eq]);
            self.plain_solves += 1;
            return true;
        }
        false
    }

    /// Solve the structured QP with the Riccati solver (plain for `None`, elastic with the
    /// penalty otherwise); `None` when the Clarabel path is selected. Captured QPs are recorded.
    fn run_riccati(&mut self, penalty: Option<f64>, tight: bool) -> Option<RiccatiQpStatus> {
        let rs = self.riccati.as_mut()?;
        self.rqp.penalty = penalty;
        CAPTURE.with_borrow_mut(|c| {
            if let Some(v) = c.as_mut() {
                v.push(self.rqp.clone());
            }
        });
        let rset = if tight { &self.riccati_tight } else { &self.riccati_settings };
        let status = timing::time(Phase::Qp, || rs.solve(&self.rqp, rset));
        self.qp_iterations += rs.iterations as usize;
        Some(status)
    }

    /// The plain QP with the Riccati solver; the same acceptance and steering as the Clarabel path.
    fn solve_plain_riccati(&mut self, use_tight: bool) -> bool {
        let (nz, settings) = (self.nz, self.settings);
        if self.run_riccati(None, use_tight) != Some(RiccatiQpStatus::Solved) {
            return false;
        }
        let Some(rs) = self.riccati.as_ref() else {
            return false;
        };
        let lmax = rs.y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if lmax >= 0.95 * self.mu && 2.0 * lmax <= settings.penalty_max && lmax.is_finite() {
            self.mu = 2.0 * lmax;
            self.hist.clear();
        }
        if lmax < 0.95 * self.mu {
            self.d[..nz].copy_from_slice(&rs.d);
            self.d[nz..].fill(0.0);
            self.lam.copy_from_slice(&rs.y);
            self.plain_solves += 1;
            return true;
        }
        false
    }

    /// The elastic Sℓ1QP: with the Riccati solver under [`QpSolver::Riccati`], falling back to
    /// Clarabel when it does not end Solved (counted in `qp_fallbacks`); else with Clarabel.
    fn solve_elastic(&mut self) -> Result<(), Stop> {
        let (nz, m_eq) = (self.nz, self.ws.m_eq);
        let riccati_elastic = self.settings.qp_solver == QpSolver::Riccati;
        if let Some(status) = riccati_elastic.then(|| self.run_riccati(Some(self.mu), false)).flatten() {
            let rs = self.riccati.as_ref().expect("run_riccati ran it");
            if status == RiccatiQpStatus::Solved {
                self.d[..nz].copy_from_slice(&rs.d);
                self.d[nz..nz + m_eq].copy_from_slice(&rs.p);
                self.d[nz + m_eq..].copy_from_slice(&rs.nn);
                self.lam.copy_from_slice(&rs.y);
                return Ok(());
            }
            self.qp_fallbacks += 1;
        }
        self.solve_elastic_clarabel()
    }

    /// The elastic Sℓ1QP with Clarabel (solver set up on first use, then `update_data`).
    fn solve_elastic_clarabel(&mut self) -> Result<(), Stop> {
        let ws = &self.ws;
        let qp = match self.solver.as_mut() {
            Some(s) => {
                if let Err(e) = s.update_data(&ws.p.nzval, &ws.q, &ws.a.nzval, &ws.b) {
                    return Err((OcpStatus::NumericalError, format!("Clarabel rejected the data update: {e}")));
                }
                s
            }
            None => match DefaultSolver::new(&ws.p, &ws.q, &ws.a, &ws.b, &ws.cones, self.qp_settings.clone()) {
                Ok(s) => self.solver.insert(s),
                Err(e) => return Err((OcpStatus::NumericalError, format!("Clarabel setup failed: {e}"))),
            },
        };
        timing::time(Phase::Qp, || qp.solve());
        self.qp_iterations += qp.solution.iterations as usize;
        let iterations = self.iterations;
        match qp.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            other => {
                let message = format!("QP subproblem {iterations} ended with Clarabel status {other:?}");
                return Err((OcpStatus::NumericalError, message));
            }
        }
        self.d.copy_from_slice(&qp.solution.x);
        self.lam.copy_from_slice(&qp.solution.z[..ws.m_eq]);
        if self.d.iter().chain(self.lam.iter()).any(|v| !v.is_finite()) {
            let message = format!("QP subproblem {iterations} returned non-finite values");
            return Err((OcpStatus::NumericalError, message));
        }
        Ok(())
    }

    /// Map the convexified QP's dynamics multipliers to the exact model's:
    /// Aᵀ(λ − y) = −(W' − M)(d − d_p), swept backward over the −I blocks on x_{k+1}.
    fn map_multipliers(&mut self) {
        let (n, d, dp, lam) = (self.n, &self.d, &self.dp, &mut self.lam);
        let mut delta_next = Vec4::from_fn(|i, _| self.rho_term * (d[5 * n + i] - self.dp_n[i]));
        for k in (0..n).rev() {
            let rk = (self.w_exact[k] - self.hk_used[k])
                * Vec5::new(
                    d[5 * k] - dp[k][0],
                    d[5 * k + 1] - dp[k][1],
                    d[5 * k + 2] - dp[k][2],
                    d[5 * k + 3] - dp[k][3],
                    d[5 * k + 4],
                );
            let a_k = self.g[k].fixed_view::<4, 4>(0, 0);
            let rx = Vec4::new(rk[0], rk[1], rk[2], rk[3]);
            // δ_k is the correction of row block k (delta_next); δ_{k-1} = r_{x,k} + A_kᵀ δ_k.
            let prev = rx + a_k.transpose() * delta_next;
            for i in 0..4 {
                lam[4 + 4 * k + i] += delta_next[i];
            }
            if k == 0 {
                for i in 0..4 {
                    lam[i] -= prev[i];
                }
            }
            delta_next = prev;
        }
    }

    /// Termination tests on the step (converged, infeasible) and the penalty updates
    /// (`Flow::Again` when μ was raised).
    fn check_termination(&mut self, step: &QpStep) -> Result<Flow, Stop> {
        let (settings, vinf, dmax, iterations) = (self.settings, self.vinf, step.dmax, self.iterations);
        if dmax <= settings.step_tol && vinf <= settings.constraint_tol {
            let message =
                format!("converged: constraint violation {vinf:.2e}, step {dmax:.2e} after {iterations} iterations");
            return Err((OcpStatus::Solved, message));
        }
        let no_progress = self.v1 - step.r_lin <= 1e-9 * (1.0 + self.v1);
        if vinf > settings.constraint_tol && !step.tr_active && no_progress {
            if self.mu >= settings.penalty_max {
                let message = format!(
                    "infeasible: no input with |u| <= {} found that reaches the goal in T = {} s from x0; \
                     the SQP is stationary for the l1 penalty at its cap mu = {:.1e} with constraint violation {:.3e} \
                     (terminal ||x_N - goal||_inf = {:.3e}), \
                     a local minimizer of the violation (a local method cannot rule out a distant feasible solution)",
                    self.problem.u_max, self.problem.horizon, self.mu, vinf, self.vterm
                );
                return Err((OcpStatus::Infeasible, message));
            }
            self.mu = (self.mu * 10.0).min(settings.penalty_max);
            self.hist.clear();
            return Ok(Flow::Again);
        }

        // Multipliers pinned at the elastic bound |λ| = μ near a stationary point of the
        // penalty mean μ is below the true multipliers: raise it.
        if vinf > settings.constraint_tol
            && step.lam_max >= 0.95 * self.mu
            && dmax < settings.penalty_raise_step
            && self.mu < settings.penalty_max
        {
            self.mu = (self.mu * 10.0).min(settings.penalty_max);
            self.hist.clear();
            return Ok(Flow::Again);
        }
        Ok(Flow::Next)
    }

    /// The model decrease of the l1 merit φ = J + μ‖c‖₁ and the optimality test on it.
    ///
    /// model m(d) = ∇Jᵀd + ½dᵀHd + μ‖c + ∇cᵀd‖₁; predicted reduction m(0) − m(d).
    fn check_optimality(&self, step: &QpStep) -> Result<f64, Stop> {
        let (d, settings, vinf) = (&self.d, self.settings, self.vinf);
        let mut gd = 0.0;
        let mut dhd = 0.0;
        for k in 0..self.n {
            gd += (0..5).map(|i| self.ws.q[5 * k + i] * d[5 * k + i]).sum::<f64>();
            let dk = Vec5::from_fn(|i, _| d[5 * k + i]);
            dhd += dk.dot(&(self.hk_used[k] * dk));
        }
        let pred = self.mu * (self.v1 - step.r_lin) - gd - 0.5 * dhd;
        // Optimality part of the model decrease: |∇Jᵀd| + dᵀHd → 0 at a KKT point.
        let opt = gd.abs() + dhd;
        if vinf <= settings.constraint_tol && opt <= settings.optimality_tol * (1.0 + self.cost.abs()) {
            let (dmax, iterations) = (step.dmax, self.iterations);
            let message = format!(
                "converged: constraint violation {vinf:.2e}, |grad J.d| + d.H.d = {opt:.2e} (step {dmax:.2e}) \
                 after {iterations} iterations"
            );
            return Err((OcpStatus::Solved, message));
        }
        Ok(pred)
    }

    /// Trust-region test on the non-monotone merit: the trial point z + d (inputs clipped),
    /// with the second-order correction when the plain step is rejected. Returns ρ =
    /// ared / pred and the step's ‖d_z‖∞ (of the corrected step when that was accepted).
    fn trust_region_test(&mut self, step: &QpStep, pred: f64) -> (f64, f64) {
        let (n, nz, mu, u_max) = (self.n, self.nz, self.mu, self.problem.u_max);
        let phi = self.cost + mu * self.v1;
        if self.hist.len() == self.settings.nonmonotone_memory {
            self.hist.remove(0);
        }
        self.hist.push((self.cost, self.v1));
        let phi_ref = self.hist.iter().map(|(cj, vj)| cj + mu * vj).fold(phi, f64::max);
        for i in 0..nz {
            self.z_trial[i] = self.z[i] + self.d[i];
        }
        for k in 0..n {
            self.z_trial[5 * k + 4] = self.z_trial[5 * k + 4].clamp(-u_max, u_max);
        }
        timing::time(Phase::Trial, || self.ev.eval(&self.z_trial, &mut self.f_trial, None, &mut self.c_trial));
        let cost_t = self.ev.cost(&self.z_trial);
        let (v1_t, _, _) = norms(&self.c_trial, n);
        let phi_t = cost_t + mu * v1_t;
        let ared = phi_ref - phi_t;
        let rho = if pred > 0.0 { ared / pred } else { -1.0 };
        if !(phi_t.is_finite() && pred > 0.0 && rho >= 1e-4)
            && step.solved_plain
            && self.settings.second_order_correction
        {
            if let Some(soc) = self.second_order_correction(step.use_tight, phi_ref, pred) {
                return soc;
            }
        }
        (rho, step.dmax)
    }

    /// Second-order correction (against the Maratos effect): the same QP with the
    /// constraint constant c(z + d) − ∇c d, i.e. the step also removes the curvature
    /// part of the violation; accepted on the original model decrease. Returns (ρ, ‖d_z‖∞)
    /// of the corrected step when it passes (d and z_trial then hold it).
    fn second_order_correction(&mut self, use_tight: bool, phi_ref: f64, pred: f64) -> Option<(f64, f64)> {
        let (n, nz, mu, u_max) = (self.n, self.nz, self.mu, self.problem.u_max);
        let (d, c_trial, wp) = (&self.d, &self.c_trial, &mut self.wp);
        for i in 0..4 {
            wp.b[i] = -(c_trial[i] - d[i]);
            wp.b[4 + 4 * n + i] = -(c_trial[4 + 4 * n + i] - d[5 * n + i]);
        }
        for k in 0..n {
            let dk = Vec5::from_fn(|i, _| d[5 * k + i]);
            let jd = self.g[k] * dk;
            for i in 0..4 {
                wp.b[4 + 4 * k + i] = -(c_trial[4 + 4 * k + i] - (jd[i] - d[5 * (k + 1) + i]));
            }
        }
        let x: &[f64] = if self.riccati.is_some() {
            self.rqp.rhs.copy_from_slice(&wp.b[..wp.m_eq]);
            self.soc_tries += 1;
            if self.run_riccati(None, use_tight) != Some(RiccatiQpStatus::Solved) {
                return None;
            }
            &self.riccati.as_ref()?.d
        } else {
            let chosen = if use_tight { self.plain_tight.as_mut() } else { self.plain_solver.as_mut() };
            let pq = chosen.and_then(|s| s.update_b(&wp.b).ok().map(|_| s))?;
            timing::time(Phase::Qp, || pq.solve());
            self.qp_iterations += pq.solution.iterations as usize;
            self.soc_tries += 1;
            if !(matches!(pq.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
                && pq.solution.x.iter().all(|v| v.is_finite()))
            {
                return None;
            }
            &pq.solution.x
        };
        for ((zs, z), xi) in self.z_soc.iter_mut().zip(&self.z).zip(x) {
            *zs = z + xi;
        }
        for k in 0..n {
            self.z_soc[5 * k + 4] = self.z_soc[5 * k + 4].clamp(-u_max, u_max);
        }
        timing::time(Phase::Trial, || self.ev.eval(&self.z_soc, &mut self.f_trial, None, &mut self.c_soc));
        let (v1_s, _, _) = norms(&self.c_soc, n);
        let phi_s = self.ev.cost(&self.z_soc) + mu * v1_s;
        let rho_s = (phi_ref - phi_s) / pred;
        if !(phi_s.is_finite() && rho_s >= 1e-4) {
            return None;
        }
        self.soc_accepted += 1;
        let dmax = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        self.d[..nz].copy_from_slice(x);
        self.z_trial.copy_from_slice(&self.z_soc);
        Some((rho_s, dmax))
    }

    /// Reject (ρ < 1e-4 or NaN: shrink Δ, `Flow::Again`; a collapsed radius stops the run) or
    /// keep the step and update Δ (shrink for ρ < 0.25, grow for ρ > 0.75 on the boundary).
    fn update_radius(&mut self, step: &QpStep, rho: f64, dmax: f64, pred: f64) -> Result<Flow, Stop> {
        let settings = self.settings;
        // (NaN-safe: a non-finite trial merit makes ρ NaN, which is rejected too.)
        if rho.is_nan() || rho < 1e-4 {
            self.hist.pop();
            self.delta = 0.25 * dmax.min(self.delta);
            if self.delta < settings.min_step {
                let (iterations, vinf) = (self.iterations, self.vinf);
                let message = format!(
                    "trust region collapsed below {:.1e} at iteration {iterations} \
                     (violation {vinf:.3e}, predicted reduction {pred:.3e})",
                    settings.min_step
                );
                return Err((OcpStatus::NumericalError, message));
            }
            return Ok(Flow::Again);
        }
        if rho < 0.25 {
            self.delta = 0.25 * dmax.min(self.delta);
        } else if rho > 0.75 && step.tr_active {
            self.delta = (2.0 * self.delta).min(settings.max_trust_radius);
        }
        Ok(Flow::Next)
    }

    /// Accept the trial point: re-linearize, update the BFGS blocks, the norms.
    fn accept(&mut self, dmax: f64) {
        let (n, z_trial) = (self.n, &self.z_trial);
        let alpha = 1.0;
        let g_new = Some((&mut self.g_new[..], &mut self.curv));
        timing::time(Phase::Jacobian, || self.ev.eval(z_trial, &mut self.f, g_new, &mut self.c));
        if self.settings.hessian == HessianApprox::BlockBfgs {
            for k in 0..n {
                let s = Vec5::from_fn(|i, _| z_trial[5 * k + i] - self.z[5 * k + i]);
                let lam = &self.lam;
                let lk = nalgebra::Vector4::new(lam[4 + 4 * k], lam[5 + 4 * k], lam[6 + 4 * k], lam[7 + 4 * k]);
                let y = (self.g_new[k] - self.g[k]).transpose() * lk;
                damped_bfgs(&mut self.blocks[k], &s, &y);
            }
        }
        std::mem::swap(&mut self.g, &mut self.g_new);
        self.z.copy_from_slice(z_trial);
        self.cost = self.ev.cost(&self.z);
        (self.v1, self.vinf, self.vterm) = norms(&self.c, n);
        self.last_step = alpha * dmax;
        self.lam_valid = true;
    }

    /// The solution (trajectory, validation, stats) and the warm start of a later run.
    fn finish(
        self,
        status: OcpStatus,
        mut message: String,
        start: Instant,
    ) -> Result<(OcpSolution, WarmStart), OcpError> {
        let (problem, settings, n, z) = (self.problem, self.settings, self.n, &self.z);
        let (vinf, vterm) = (self.vinf, self.vterm);
        if status == OcpStatus::MaxIterations && message.is_empty() {
            message = format!(
                "iteration cap of {} reached with constraint violation {:.3e} (terminal {:.3e}){}",
                settings.max_iterations,
                vinf,
                vterm,
                if vterm > 1e-3 { " — large terminal violation: the horizon is probably too short" } else { "" }
            );
        }
        let solve_time_s = start.elapsed().as_secs_f64();

        let t = problem.knot_times();
        let xs: Vec<[f64; 4]> = (0..=n).map(|k| [z[5 * k], z[5 * k + 1], z[5 * k + 2], z[5 * k + 3]]).collect();
        let us: Vec<f64> = (0..n).map(|k| z[5 * k + 4]).collect();
        let max_abs_u = us.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let validation = if settings.validate {
            Some(resimulate_zoh(&problem.params, &t, &us, &problem.x0, &xs, &problem.goal, settings.validate_rtol)?)
        } else {
            None
        };
        let stats = serde_json::json!({
            "status": status.as_str(),
            "message": message,
            "iterations": self.iterations,
            "qp_iterations": self.qp_iterations,
            "plain_qp_solves": self.plain_solves,
            "qp_solver": settings.qp_solver,
            "qp_fallbacks": self.qp_fallbacks,
            "second_order_corrections": {"tried": self.soc_tries, "accepted": self.soc_accepted},
            "cost": self.cost,
            "constraint_violation": vinf,
            "terminal_violation": vterm,
            "last_step": self.last_step,
            "penalty": self.mu,
            "solve_time_s": solve_time_s,
            "terminal_error": validation.as_ref().map(|v| v.terminal_error),
        });
        let trajectory = zoh_trajectory(problem.params, t, xs, us, solver_json(problem, settings, stats));
        let sol = OcpSolution {
            status,
            message,
            iterations: self.iterations,
            qp_iterations: self.qp_iterations,
            constraint_violation: vinf,
            terminal_violation: vterm,
            cost: self.cost,
            max_abs_u,
            solve_time_s,
            penalty: self.mu,
            trajectory,
            validation,
        };
        Ok((sol, WarmStart { lam: self.lam, mu: self.mu, delta: self.delta }))
    }
}

/// A per-thread memory pool for the two largest workspaces of an [`Sqp`]: the curvature
/// records (4 · substeps · N stage records, ≈ 0.6 MB at N = 100) and the Riccati solver's
/// buffers. Freed at the end of each stage, ≈ 1.5 MB went back to the OS (glibc trims the heap
/// top) and the next solve paid a page fault on every page again — ≈ 1 ms per cold T = 5 solve
/// (measured in `Sqp::new`, 0.5–0.7 ms for the records and 0.2–0.6 ms for the Riccati buffers
/// at N = 100). Only memory is reused, never data: every record is written by the Jacobian sweep
/// before a Hessian reads it, every solver buffer is set by `RiccatiQp::solve` before it is read,
/// so a solve on recycled buffers is bit-identical to one on fresh buffers
/// (`tests/tests/ocp_reference.rs`, `repeated_cold_solves_are_bit_identical`). At most
/// [`spare::KEEP`] of each are kept (the most recent), so solves of many sizes do not hoard memory.
mod spare {
    use std::cell::RefCell;

    use super::{IntervalCurvature, RiccatiQp};

    /// Buffers kept per kind.
    pub(super) const KEEP: usize = 3;

    struct Spare {
        curv: Vec<IntervalCurvature>,
        riccati: Vec<RiccatiQp>,
    }

    thread_local! {
        static SPARE: RefCell<Spare> = const { RefCell::new(Spare { curv: Vec::new(), riccati: Vec::new() }) };
    }

    /// Records for `n` intervals: a kept one of that size, else new.
    pub(super) fn curvature(n: usize, substeps: usize) -> IntervalCurvature {
        let kept = SPARE.with_borrow_mut(|s| {
            let i = s.curv.iter().position(|c| c.fits(n, substeps))?;
            Some(s.curv.remove(i))
        });
        kept.unwrap_or_else(|| IntervalCurvature::new(n, substeps))
    }

    /// A Riccati workspace for `n` intervals: a kept one of that size, else new.
    pub(super) fn riccati(n: usize) -> RiccatiQp {
        let kept = SPARE.with_borrow_mut(|s| {
            let i = s.riccati.iter().position(|r| r.intervals() == n)?;
            Some(s.riccati.remove(i))
        });
        kept.unwrap_or_else(|| RiccatiQp::new(n))
    }

    /// Keep the buffers of a finished stage (dropping the oldest beyond [`KEEP`]).
    pub(super) fn give_back(curv: IntervalCurvature, riccati: Option<RiccatiQp>) {
        SPARE.with_borrow_mut(|s| {
            if !curv.is_empty() {
                if s.curv.len() >= KEEP {
                    s.curv.remove(0);
                }
                s.curv.push(curv);
            }
            if let Some(r) = riccati {
                if s.riccati.len() >= KEEP {
                    s.riccati.remove(0);
                }
                s.riccati.push(r);
            }
        });
    }
}

/// One SQP run from z; `cost_only_phase` as [`SqpSettings::cost_only_phase`]; the time cap
/// counts from `start`. Returns the solution and the final multipliers and penalty.
fn solve_from(
    problem: &SwingUpProblem,
    settings: &SqpSettings,
    z: Vec<f64>,
    cost_only_phase: bool,
    start: Instant,
    warm: Option<WarmStart>,
) -> Result<(OcpSolution, WarmStart), OcpError> {
    let mut sqp = timing::time(Phase::Setup, || Sqp::new(problem, settings, z, cost_only_phase, warm));
    let (status, message) = loop {
        if sqp.iterations >= settings.max_iterations {
            break (OcpStatus::MaxIterations, String::new());
        }
        if start.elapsed() > settings.max_duration {
            let message = format!(
                "time cap of {:.3} s reached after {} iterations with constraint violation {:.3e}",
                settings.max_duration.as_secs_f64(),
                sqp.iterations,
                sqp.vinf
            );
            break (OcpStatus::MaxTime, message);
        }
        sqp.iterations += 1;
        if let Err(stop) = sqp.iterate() {
            break stop;
        }
    };
    spare::give_back(std::mem::replace(&mut sqp.curv, IntervalCurvature::empty()), sqp.riccati.take());
    sqp.finish(status, message, start)
}
/// at least 2 fine intervals per coarse one, for the default guess only.
fn coarse_grid(problem: &SwingUpProblem, settings: &SqpSettings, guess: &InitialGuess) -> Option<usize> {
    let nc = settings.coarse_intervals;
    let n = problem.intervals;
    (matches!(guess, InitialGuess::LinearInterpolation) && nc >= 2 && n >= 2 * nc && n.is_multiple_of(nc)).then_some(nc)
}

/// Fine-grid start from a coarse solution: every coarse input is held over its r = N/N_c fine
/// intervals and the fine knot states are simulated from the coarse knot states with the fine
/// interval map (so the only defects are at the coarse knots, the difference of the two RK4
/// discretizations). The dynamics multipliers are the coarse ones read as the costate
/// p(t) ≈ λ_k at t_{k+1}, interpolated linearly in time; the initial- and terminal-row
/// multipliers are carried over.
fn refine(
    problem: &SwingUpProblem,
    settings: &SqpSettings,
    coarse: &OcpSolution,
    coarse_lam: &[f64],
    nc: usize,
) -> (Vec<f64>, Vec<f64>) {
    let n = problem.intervals;
    let r = n / nc;
    let h = problem.step();
    let tr = &coarse.trajectory;
    let mut z = vec![0.0; 5 * n + 4];
    for i in 0..nc {
        let mut x = State::from_column_slice(&tr.x[i]);
        for m in 0..r {
            let j = i * r + m;
            z[5 * j..5 * j + 4].copy_from_slice(x.as_slice());
            z[5 * j + 4] = tr.u[i];
            x = interval_map(&problem.params, &x, tr.u[i], h, settings.substeps);
        }
    }
    z[5 * n..5 * n + 4].copy_from_slice(&tr.x[nc]);
    let mut lam = vec![0.0; 4 * n + 8];
    lam[..4].copy_from_slice(&coarse_lam[..4]);
    lam[4 + 4 * n..].copy_from_slice(&coarse_lam[4 + 4 * nc..4 + 4 * nc + 4]);
    // Costate samples p(t_c,i+1) = λ_c,i (i = 0..nc−1) and p(0) = −λ_c,x0.
    let p_at = |i: usize, comp: usize| -> f64 {
        if i == 0 {
            -coarse_lam[comp]
        } else {
            coarse_lam[4 + 4 * (i - 1) + comp]
        }
    };
    for j in 0..n {
        // fine row j ↔ time t_{j+1} = (j + 1) h = ((j + 1) / r) coarse steps
        let s = (j + 1) as f64 / r as f64;
        let i0 = (s.floor() as usize).min(nc - 1);
        let w = s - i0 as f64;
        for comp in 0..4 {
            lam[4 + 4 * j + comp] = (1.0 - w) * p_at(i0, comp) + w * p_at((i0 + 1).min(nc), comp);
        }
    }
    (z, lam)
}
