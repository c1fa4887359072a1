//! The project's own structure-exploiting QP solver for the SQP subproblems: a primal-dual
//! interior-point method (Mehrotra predictor-corrector) whose Newton system is solved by a
//! backward Riccati recursion in O(N) per iteration (after HPIPM / acados; nx = 4, nu = 1).
//!
//! **Problem** (the multiple-shooting QP of [`crate::ocp::sqp`], with w_k = (x_k, u_k)):
//!
//! ```text
//! min   Σ_k ½ w_kᵀ H_k w_k + q_kᵀ w_k + ½ x_Nᵀ H_N x_N + q_Nᵀ x_N  [+ μ Σ_i (p_i + n_i)]
//! s.t.  x_0                         [− p + n] = b_I          (initial rows, dual y_I)
//!       A_k x_k + B_k u_k − x_{k+1} [− p + n] = b_k          (dynamics rows, dual y_k)
//!       x_N                         [− p + n] = b_T          (terminal rows, dual y_T)
//!       l ≤ (w, x_N) ≤ h,   [p, n ≥ 0]
//! ```
//!
//! The bracketed elastic variables (one pair per equality row) are present when
//! [`OcpQp::penalty`] is `Some(μ)` (the Sℓ1QP), absent otherwise (the plain QP). The sign
//! convention is Clarabel's: H d + q + Cᵀy + z_h − z_l = 0, so y are the SQP's λ.
//!
//! **Newton system.** With box slacks s_h = h − d, s_l = d − l and their duals, eliminating
//! the slack and dual steps leaves the diagonal Φ = z_h/s_h + z_l/s_l on the Hessian; for the
//! elastic pair, the dual equations give z_p = μ − y, z_n = μ + y and eliminating Δp, Δn
//! leaves a *negative* diagonal −D, D = p/z_p + n/z_n, on every equality row (D = 0 in the
//! plain QP):
//!
//! ```text
//! [ H + Φ   Cᵀ ] [Δd]   [g]
//! [ C      −D  ] [Δy] = [ρ]
//! ```
//!
//! **Riccati recursion.** Backward, with the ansatz y_{k−1} = P_k Δx_k − s_k + M_k Δy_T
//! (P_N = H_N + Φ_N, s_N = g_N, M_N = I from the x_N rows): the dynamics row gives
//! y_k = P̃ G w − s̃ + M̃ y_T with P̃ = (I + P D_k)⁻¹ P, s̃ = (I + P D_k)⁻¹(s + P ρ_k),
//! M̃ = (I + P D_k)⁻¹ M (the soft dynamics of the elastic rows; exactly P, s + Pρ, M when D = 0),
//! and the stage rows become
//!
//! ```text
//! Ĥ w_k = ĝ + m̂ Δy_T + [I; 0] y_{k−1},   Ĥ = H_k + Φ_k + Gᵀ P̃ G,   ĝ = g_k + Gᵀ s̃,   m̂ = −Gᵀ M̃
//! u_k = (ĝ_u + m̂_u Δy_T − Ĥ_ux x_k) / Ĥ_uu
//! P_k = Ĥ_xx − Ĥ_xu Ĥ_ux / Ĥ_uu,   s_k = ĝ_x − Ĥ_xu ĝ_u / Ĥ_uu,   M_k = Ĥ_xu m̂_u / Ĥ_uu − m̂_x.
//! ```
//!
//! The terminal rows are **hard** in the plain QP (D_T = 0), where a Riccati start P_N = ∞
//! would be needed; instead Δy_T is kept as a 4-parameter unknown: the forward pass is affine
//! in it, x_N = a_N + F_N Δy_T (F_N from a forward sweep of the sensitivities, part of the
//! factorization), and the terminal row (F_N − D_T) Δy_T = ρ_T − a_N is a 4×4 solve. The
//! initial row gives (I + D_I P_0) Δx_0 = ρ_I + D_I s_0 − D_I M_0 Δy_T. One factorization
//! (≈ N small dense 4×4 / 5×5 products and a 4×4 inverse per stage when elastic) serves the
//! predictor and the corrector right-hand sides.
//!
//! **Iteration** (Mehrotra): residuals, termination test, factorization, affine direction
//! (σ = 0), centering σ = (τ_aff / τ)³, combined direction with the second-order term
//! Δs_aff Δz_aff, step 0.99 of the largest one keeping every slack and dual positive. It
//! stops [`RiccatiQpStatus::Solved`] when the relative primal and dual residuals and the total
//! complementarity (relative to 1 + |objective|) are below `tolerance`;
//! [`RiccatiQpStatus::MaxIterations`] at the cap; [`RiccatiQpStatus::Stalled`] when a plain
//! QP's primal residual has not halved over [`STALL_ITERATIONS`] iterations (an infeasible plain
//! QP, whose primal residual cannot vanish); [`RiccatiQpStatus::NumericalError`] when a pivot Ĥ_uu is not
//! positive, the 4×4 systems are singular, or a value is not finite. Every buffer is allocated
//! in [`RiccatiQp::new`]; [`RiccatiQp::solve`] allocates nothing.

use nalgebra::{Matrix4, SMatrix, Vector4};
use thiserror::Error;

use super::transcription::IntervalJacobian;

type Mat5 = SMatrix<f64, 5, 5>;
type Vec5 = SMatrix<f64, 5, 1>;
type Mat54 = SMatrix<f64, 5, 4>;

/// Bad QP data or solver settings (the message names the field).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RiccatiQpError {
    #[error("invalid Riccati-QP setting `{field}`: {reason}")]
    InvalidSettings { field: &'static str, reason: String },
    #[error("invalid Riccati-QP data `{field}`: {reason}")]
    InvalidData { field: &'static str, reason: String },
}

/// Settings of [`RiccatiQp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RiccatiQpSettings {
    /// Interior-point iteration cap, ≥ 1. Default 100.
    pub max_iterations: u32,
    /// Relative primal/dual residual and complementarity tolerance, in [1e-14, 1e-2]. Default 1e-8.
    pub tolerance: f64,
    /// Fraction of the step to the boundary, in [0.5, 1). Default 0.99.
    pub step_fraction: f64,
    /// Plain QPs get iterative refinement of the corrector's Newton solve only when
    /// `tolerance` is below this (elastic QPs always do: without it they stalled at 200
    /// iterations). Default 1e-7: the SQP's plain QPs at its default tolerance 1e-6 skip it (on
    /// the T = 5 swing-up the iterates and iteration counts are unchanged, ~6 % of the solve's
    /// CPU time saved), its tight ones (1e-10) keep it. Unrefined, a random N = 100 plain QP
    /// solved to 1e-9 was 1.7e-6 from Clarabel's solution (refined: within the 1e-8 of
    /// `tests/tests/ocp_riccati_qp.rs`), so the refinement is what makes tight solves accurate.
    pub refine_plain_below: f64,
    /// Polish elastic solutions to their exact active-set solution ([`RiccatiQp::polish`]).
    /// Default true: that is what holds our elastic solutions to Clarabel's 1e-12 ones within
    /// 1e-8 (`tests/tests/ocp_riccati_qp.rs`). The SQP turns it off for its elastic QPs, which
    /// it solves to 1e-6 like the Clarabel path: there the interior-point point is as close to
    /// the exact solution as Clarabel's at the same tolerance (same test), and the polish was
    /// ≈ 20 % of the elastic QP time (its refinement takes 6–25 passes).
    pub polish: bool,
}

impl Default for RiccatiQpSettings {
    fn default() -> Self {
        Self { max_iterations: 100, tolerance: 1e-8, step_fraction: 0.99, refine_plain_below: 1e-7, polish: true }
    }
}

impl RiccatiQpSettings {
    pub fn validate(&self) -> Result<(), RiccatiQpError> {
        let bad = |field, reason: String| Err(RiccatiQpError::InvalidSettings { field, reason });
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be >= 1".into());
        }
        if !(self.tolerance.is_finite() && (1e-14..=1e-2).contains(&self.tolerance)) {
            return bad("tolerance", format!("{} must be in [1e-14, 1e-2]", self.tolerance));
        }
        if !(self.step_fraction.is_finite() && (0.5..1.0).contains(&self.step_fraction)) {
            return bad("step_fraction", format!("{} must be in [0.5, 1)", self.step_fraction));
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RiccatiQpStatus {
    /// Residuals and complementarity below the tolerance.
    Solved,
    /// The cap was reached.
    MaxIterations,
    /// A non-positive Riccati pivot, a singular 4×4 system or a non-finite value.
    NumericalError,
    /// Plain QP only: the primal residual did not halve over [`STALL_ITERATIONS`] iterations
    /// (an infeasible plain QP, whose residual tends to a positive limit; a feasible one
    /// converges in ≈ 7..15 iterations here), so the caller can go elastic without running to
    /// the cap.
    Stalled,
}

/// Iterations without the primal residual halving after which a plain QP ends
/// [`RiccatiQpStatus::Stalled`].
pub const STALL_ITERATIONS: u32 = 25;

/// The QP data (see the module docs); sizes fixed by `intervals` = N.
#[derive(Clone, Debug, PartialEq)]
pub struct OcpQp {
    pub intervals: usize,
    /// H_k over (x_k, u_k), symmetric positive semidefinite, N blocks.
    pub hess: Vec<Mat5>,
    /// H_N over x_N, symmetric positive semidefinite.
    pub hess_terminal: Matrix4<f64>,
    /// [A_k B_k], N blocks.
    pub jac: Vec<IntervalJacobian>,
    /// q = [q_0, …, q_{N−1}, q_N] (5N + 4).
    pub grad: Vec<f64>,
    /// b = [b_I, b_0, …, b_{N−1}, b_T] (4N + 8).
    pub rhs: Vec<f64>,
    /// l and h on (w_0, …, w_{N−1}, x_N) (5N + 4 each), l < h.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// `Some(μ)`: the elastic variables with cost μ (Sℓ1QP); `None`: the plain QP.
    pub penalty: Option<f64>,
}

impl OcpQp {
    /// All-zero data for N intervals (bounds ±1, plain).
    pub fn zeros(intervals: usize) -> Self {
        let (nv, m) = (5 * intervals + 4, 4 * intervals + 8);
        Self {
            intervals,
            hess: vec![Mat5::zeros(); intervals],
            hess_terminal: Matrix4::zeros(),
            jac: vec![IntervalJacobian::zeros(); intervals],
            grad: vec![0.0; nv],
            rhs: vec![0.0; m],
            lower: vec![-1.0; nv],
            upper: vec![1.0; nv],
            penalty: None,
        }
    }

    /// Sizes, finiteness, l < h, μ > 0.
    pub fn validate(&self) -> Result<(), RiccatiQpError> {
        let n = self.intervals;
        let bad = |field, reason: String| Err(RiccatiQpError::InvalidData { field, reason });
        if n == 0 {
            return bad("intervals", "must be >= 1".into());
        }
        let (nv, m) = (5 * n + 4, 4 * n + 8);
        for (field, len, want) in [
            ("hess", self.hess.len(), n),
            ("jac", self.jac.len(), n),
            ("grad", self.grad.len(), nv),
            ("rhs", self.rhs.len(), m),
            ("lower", self.lower.len(), nv),
            ("upper", self.upper.len(), nv),
        ] {
            if len != want {
                return bad(field, format!("has {len} entries, expected {want}"));
            }
        }
        fn finite<'a>(mut v: impl Iterator<Item = &'a f64>) -> bool {
            v.all(|a| a.is_finite())
        }
        if !finite(self.hess.iter().flat_map(|h| h.iter())) || !finite(self.hess_terminal.iter()) {
            return bad("hess", "non-finite entry".into());
        }
        if !finite(self.jac.iter().flat_map(|g| g.iter())) {
            return bad("jac", "non-finite entry".into());
        }
        for (field, v) in [("grad", &self.grad), ("rhs", &self.rhs), ("lower", &self.lower), ("upper", &self.upper)] {
            if !finite(v.iter()) {
                return bad(field, "non-finite entry".into());
            }
        }
        if let Some(i) = (0..nv).find(|&i| self.lower[i] >= self.upper[i]) {
            return bad("lower", format!("lower[{i}] = {} is not below upper = {}", self.lower[i], self.upper[i]));
        }
        if let Some(mu) = self.penalty {
            if !(mu.is_finite() && mu > 0.0) {
                return bad("penalty", format!("{mu} must be finite and > 0"));
            }
        }
        Ok(())
    }

    /// ½ dᵀHd + qᵀd + μ Σ(p + n) at (d, p, n) (p, n ignored for the plain QP).
    pub fn objective(&self, d: &[f64], p: &[f64], nn: &[f64]) -> f64 {
        let n = self.intervals;
        let mut obj = 0.0;
        for k in 0..n {
            let w = Vec5::from_column_slice(&d[5 * k..5 * k + 5]);
            obj += 0.5 * w.dot(&(self.hess[k] * w));
        }
        let xn = Vector4::from_column_slice(&d[5 * n..5 * n + 4]);
        obj += 0.5 * xn.dot(&(self.hess_terminal * xn));
        obj += self.grad.iter().zip(d).map(|(a, b)| a * b).sum::<f64>();
        if let Some(mu) = self.penalty {
            obj += mu * (p.iter().sum::<f64>() + nn.iter().sum::<f64>());
        }
        obj
    }

    /// The same QP in Clarabel's standard form (for the comparison tests and the selectable
    /// Clarabel path): variables [d, p, n], rows [equalities; d ≤ h; −d ≤ −l; −p ≤ 0; −n ≤ 0].
    /// Returns (P upper triangular, q, A, b, equality count, inequality count).
    pub fn to_clarabel(&self) -> ClarabelForm {
        use clarabel::algebra::CscMatrix;
        let n = self.intervals;
        let (nv, m) = (5 * n + 4, 4 * n + 8);
        let ne = if self.penalty.is_some() { m } else { 0 };
        let ncol = nv + 2 * ne;
        let (mut pc, mut pr, mut pv) = (vec![0usize], Vec::new(), Vec::new());
        for c in 0..ncol {
            if c < 5 * n {
                let (k, j) = (c / 5, c % 5);
                for r in 0..=j {
                    pr.push(5 * k + r);
                    pv.push(self.hess[k][(r, j)]);
                }
            } else if c < nv {
                let j = c - 5 * n;
                for r in 0..=j {
                    pr.push(5 * n + r);
                    pv.push(self.hess_terminal[(r, j)]);
                }
            }
            pc.push(pr.len());
        }
        let p = CscMatrix::new(ncol, ncol, pc, pr, pv);
        let mut q = self.grad.clone();
        q.extend(std::iter::repeat_n(self.penalty.unwrap_or(0.0), 2 * ne));
        let m_in = 2 * nv + 2 * ne;
        let (mut ac, mut ar, mut av) = (vec![0usize], Vec::new(), Vec::new());
        for c in 0..nv {
            let (k, j) = (c / 5, c % 5);
            if c < 5 * n {
                if j < 4 {
                    // x_k: +1 in the initial row (k = 0) or −1 in dynamics row k − 1.
                    let (row, v) = if k == 0 { (j, 1.0) } else { (4 + 4 * (k - 1) + j, -1.0) };
                    ar.push(row);
                    av.push(v);
                }
                for i in 0..4 {
                    ar.push(4 + 4 * k + i);
                    av.push(self.jac[k][(i, j)]);
                }
            } else {
                let j = c - 5 * n;
                ar.extend([4 + 4 * (n - 1) + j, 4 + 4 * n + j]);
                av.extend([-1.0, 1.0]);
            }
            ar.extend([m + c, m + nv + c]);
            av.extend([1.0, -1.0]);
            ac.push(ar.len());
        }
        for (sign, off) in [(-1.0, 0usize), (1.0, ne)] {
            for i in 0..ne {
                ar.extend([i, m + 2 * nv + off + i]);
                av.extend([sign, -1.0]);
                ac.push(ar.len());
            }
        }
        let a = CscMatrix::new(m + m_in, ncol, ac, ar, av);
        let mut b = self.rhs.clone();
        b.extend_from_slice(&self.upper);
        b.extend(self.lower.iter().map(|v| -v));
        b.extend(std::iter::repeat_n(0.0, 2 * ne));
        ClarabelForm { p, q, a, b, equalities: m, inequalities: m_in }
    }
}

/// Clarabel's standard form of an [`OcpQp`] (see [`OcpQp::to_clarabel`]).
pub struct ClarabelForm {
    pub p: clarabel::algebra::CscMatrix<f64>,
    pub q: Vec<f64>,
    pub a: clarabel::algebra::CscMatrix<f64>,
    pub b: Vec<f64>,
    pub equalities: usize,
    pub inequalities: usize,
}

/// Per-stage factorization of the Newton system (see the module docs).
struct Factor {
    /// (I + P_{k+1} D_k)⁻¹.
    minv: Vec<Matrix4<f64>>,
    ptil: Vec<Matrix4<f64>>,
    mtil: Vec<Matrix4<f64>>,
    hhat: Vec<Mat5>,
    /// 1 / Ĥ_uu,k (the pivots' reciprocals: multiplies in the substitutions).
    ihuu: Vec<f64>,
    mhat: Vec<Mat54>,
    /// P_k, k = 0..=N.
    pmat: Vec<Matrix4<f64>>,
    m0: Matrix4<f64>,
    /// (I + D_I P_0)⁻¹.
    x0inv: Matrix4<f64>,
    /// (F_N − D_T)⁻¹.
    tinv: Matrix4<f64>,
    /// s̃_k and ĝ_k of the current right-hand side.
    stil: Vec<Vector4<f64>>,
    ghat: Vec<Vec5>,
}

/// The interior-point solver (workspace for N intervals) and its last solution.
pub struct RiccatiQp {
    n: usize,
    /// Primal step d (5N + 4).
    pub d: Vec<f64>,
    /// Equality duals y (4N + 8), Clarabel's sign convention.
    pub y: Vec<f64>,
    /// Elastic variables p, n (4N + 8 each; zero for the plain QP).
    pub p: Vec<f64>,
    pub nn: Vec<f64>,
    /// Interior-point iterations of the last solve.
    pub iterations: u32,
    pub status: RiccatiQpStatus,
    su: Vec<f64>,
    zu: Vec<f64>,
    sl: Vec<f64>,
    zl: Vec<f64>,
    zp: Vec<f64>,
    zn: Vec<f64>,
    // residuals
    rd: Vec<f64>,
    re: Vec<f64>,
    ru: Vec<f64>,
    rl: Vec<f64>,
    rp: Vec<f64>,
    rn: Vec<f64>,
    phi: Vec<f64>,
    dd: Vec<f64>,
    /// 1/s_h, 1/s_l, 1/z_p, 1/z_n of the current iterate.
    isu: Vec<f64>,
    isl: Vec<f64>,
    izp: Vec<f64>,
    izn: Vec<f64>,
    // Newton directions (affine ones kept for the corrector)
    dx: Dir,
    aff: Dir,
    g: Vec<f64>,
    rho: Vec<f64>,
    /// Refinement buffers: residuals and corrections.
    rg: Vec<f64>,
    rr: Vec<f64>,
    cd: Vec<f64>,
    cy: Vec<f64>,
    /// Polish: activity of each bound (−1 lower, +1 upper, 0 free) and elastic row (+1: p > 0,
    /// y = μ; −1: n > 0, y = −μ; 0 hard), and the interior-point d, y it starts from.
    act_v: Vec<i8>,
    act_r: Vec<i8>,
    keep_d: Vec<f64>,
    keep_y: Vec<f64>,
    /// Whether the last solve's solution is the polished one.
    pub polished: bool,
    /// Whether the running solve refines plain QPs ([`RiccatiQpSettings::refine_plain_below`]).
    refine_plain: bool,
    f: Factor,
}

/// Iterative-refinement passes per Newton solve (each stops early once the residual is at rounding).
const REFINE_STEPS: usize = 3;

/// One Newton direction.
#[derive(Clone)]
struct Dir {
    d: Vec<f64>,
    y: Vec<f64>,
    su: Vec<f64>,
    zu: Vec<f64>,
    sl: Vec<f64>,
    zl: Vec<f64>,
    p: Vec<f64>,
    zp: Vec<f64>,
    nn: Vec<f64>,
    zn: Vec<f64>,
}

impl Dir {
    fn new(nv: usize, m: usize) -> Self {
        Self {
            d: vec![0.0; nv],
            y: vec![0.0; m],
            su: vec![0.0; nv],
            zu: vec![0.0; nv],
            sl: vec![0.0; nv],
            zl: vec![0.0; nv],
            p: vec![0.0; m],
            zp: vec![0.0; m],
            nn: vec![0.0; m],
            zn: vec![0.0; m],
        }
    }
}

/// Largest α ≤ `alpha` with v + α dv ≥ 0 (v > 0): the min of −v_i/dv_i over dv_i < 0, capped.
/// Divisions only where an entry can lower the running step: a chunk of four is tested first
/// by v + a dv < 1e-9 v (multiplies only; vectorizes). If −v_i/dv_i < a then v_i + a dv_i < 0
/// exactly and its computed value is below 2ε max(v_i, |a dv_i|) ≤ 1e-9 v_i when a ≈ t, and
/// clearly negative when a ≫ t, so every entry that lowers the step is divided: the result is
/// the same min as dividing everywhere, bit for bit.
fn max_step(v: &[f64], dv: &[f64], alpha: f64) -> f64 {
    let n = v.len().min(dv.len());
    let (v, dv) = (&v[..n], &dv[..n]);
    let mut a = alpha;
    let (vc, dc) = (v.chunks_exact(4), dv.chunks_exact(4));
    let (vr, dr) = (vc.remainder(), dc.remainder());
    for (x, d) in vc.zip(dc) {
        let mut hit = false;
        for j in 0..4 {
            hit |= x[j] + a * d[j] < 1e-9 * x[j];
        }
        if hit {
            for j in 0..4 {
                if d[j] < 0.0 {
                    a = a.min(-x[j] / d[j]);
                }
            }
        }
    }
    for (x, d) in vr.iter().zip(dr) {
        if *d < 0.0 {
            a = a.min(-x / d);
        }
    }
    a
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

fn v4(v: &[f64], i: usize) -> Vector4<f64> {
    Vector4::new(v[i], v[i + 1], v[i + 2], v[i + 3])
}

/// G [X; uᵀ] for the 4×4 X and the row u (the stage map of a 4-column sensitivity).
#[inline(always)]
fn stage_map(g: &IntervalJacobian, x: &Matrix4<f64>, u: &nalgebra::RowVector4<f64>) -> Matrix4<f64> {
    let mut out = Matrix4::zeros();
    for c in 0..4 {
        for i in 0..4 {
            out[(i, c)] = g[(i, 0)] * x[(0, c)]
                + g[(i, 1)] * x[(1, c)]
                + g[(i, 2)] * x[(2, c)]
                + g[(i, 3)] * x[(3, c)]
                + g[(i, 4)] * u[c];
        }
    }
    out
}

impl RiccatiQp {
    /// Buffers for N intervals.
    pub fn new(intervals: usize) -> Self {
        let n = intervals;
        let (nv, m) = (5 * n + 4, 4 * n + 8);
        let z4 = Matrix4::zeros();
        Self {
            n,
            d: vec![0.0; nv],
            y: vec![0.0; m],
            p: vec![0.0; m],
            nn: vec![0.0; m],
            iterations: 0,
            status: RiccatiQpStatus::MaxIterations,
            su: vec![0.0; nv],
            zu: vec![0.0; nv],
            sl: vec![0.0; nv],
            zl: vec![0.0; nv],
            zp: vec![0.0; m],
            zn: vec![0.0; m],
            rd: vec![0.0; nv],
            re: vec![0.0; m],
            ru: vec![0.0; nv],
            rl: vec![0.0; nv],
            rp: vec![0.0; m],
            rn: vec![0.0; m],
            phi: vec![0.0; nv],
            dd: vec![0.0; m],
            isu: vec![0.0; nv],
            isl: vec![0.0; nv],
            izp: vec![0.0; m],
            izn: vec![0.0; m],
            dx: Dir::new(nv, m),
            aff: Dir::new(nv, m),
            g: vec![0.0; nv],
            rho: vec![0.0; m],
            rg: vec![0.0; nv],
            rr: vec![0.0; m],
            cd: vec![0.0; nv],
            cy: vec![0.0; m],
            act_v: vec![0; nv],
            act_r: vec![0; m],
            keep_d: vec![0.0; nv],
            keep_y: vec![0.0; m],
            polished: false,
            refine_plain: false,
            f: Factor {
                minv: vec![z4; n],
                ptil: vec![z4; n],
                mtil: vec![z4; n],
                hhat: vec![Mat5::zeros(); n],
                ihuu: vec![0.0; n],
                mhat: vec![Mat54::zeros(); n],
                pmat: vec![z4; n + 1],
                m0: z4,
                x0inv: z4,
                tinv: z4,
                stil: vec![Vector4::zeros(); n],
                ghat: vec![Vec5::zeros(); n],
            },
        }
    }

    /// Number of intervals this workspace was built for.
    pub fn intervals(&self) -> usize {
        self.n
    }

    /// Solve `qp` (which must match the workspace size; data are checked by [`OcpQp::validate`]
    /// in debug builds only — the SQP fills them from checked values). The solution is in
    /// `d`, `y`, `p`, `nn`; the status is returned and kept in `status`.
    pub fn solve(&mut self, qp: &OcpQp, settings: &RiccatiQpSettings) -> RiccatiQpStatus {
        debug_assert!(qp.validate().is_ok(), "{:?}", qp.validate());
        debug_assert_eq!(qp.intervals, self.n);
        self.status = self.run(qp, settings);
        self.polished = false;
        if self.status == RiccatiQpStatus::Solved && qp.penalty.is_some() && settings.polish {
            self.polished = self.polish(qp);
        }
        self.status
    }

    fn run(&mut self, qp: &OcpQp, settings: &RiccatiQpSettings) -> RiccatiQpStatus {
        self.refine_plain = settings.tolerance < settings.refine_plain_below;
        let (nv, m) = (5 * self.n + 4, 4 * self.n + 8);
        let elastic = qp.penalty.is_some();
        let mu = qp.penalty.unwrap_or(0.0);
        self.initial_point(qp);
        let n_ineq = (2 * nv + if elastic { 2 * m } else { 0 }) as f64;
        let scale_b = 1.0 + inf_norm(&qp.rhs);
        let scale_box = 1.0 + inf_norm(&qp.lower).max(inf_norm(&qp.upper));
        let scale_q = 1.0 + inf_norm(&qp.grad) + mu;
        self.iterations = 0;
        let (mut best_pres, mut best_it) = (f64::INFINITY, 0u32);
        loop {
            let obj = self.residuals(qp);
            let comp = self.complementarity(elastic);
            let pres = (inf_norm(&self.re) / scale_b).max(inf_norm(&self.ru).max(inf_norm(&self.rl)) / scale_box);
            let mut dres = inf_norm(&self.rd);
            if elastic {
                dres = dres.max(inf_norm(&self.rp)).max(inf_norm(&self.rn));
            }
            dres /= scale_q;
            if !(pres.is_finite() && dres.is_finite() && comp.is_finite() && obj.is_finite()) {
                return RiccatiQpStatus::NumericalError;
            }
            let tol = settings.tolerance;
            if pres <= tol && dres <= tol && comp <= tol * (1.0 + obj.abs()) {
                return RiccatiQpStatus::Solved;
            }
            if self.iterations >= settings.max_iterations {
                return RiccatiQpStatus::MaxIterations;
            }
            if pres < 0.5 * best_pres {
                (best_pres, best_it) = (pres, self.iterations);
            } else if !elastic && self.iterations - best_it >= STALL_ITERATIONS {
                return RiccatiQpStatus::Stalled;
            }
            self.iterations += 1;
            let tau = comp / n_ineq;
            if !self.factor(qp) {
                return RiccatiQpStatus::NumericalError;
            }
            // Predictor (affine scaling).
            if !self.direction(qp, 0.0, false) {
                return RiccatiQpStatus::NumericalError;
            }
            std::mem::swap(&mut self.aff, &mut self.dx);
            let a_aff = self.step_length(&self.aff, elastic, 1.0);
            let comp_aff = self.complementarity_after(&self.aff, a_aff, elastic);
            let sigma = (comp_aff / comp).clamp(0.0, 1.0).powi(3);
            // Corrector.
            if !self.direction(qp, sigma * tau, true) {
                return RiccatiQpStatus::NumericalError;
            }
            let alpha = self.step_length(&self.dx, elastic, 1.0 / settings.step_fraction) * settings.step_fraction;
            self.take_step(alpha.min(1.0), elastic);
        }
    }

    /// d in the middle of the box where 0 is not well inside it, slacks from the box, unit
    /// box duals; elastic p = n = 1 with z_p = z_n = μ (y = 0).
    fn initial_point(&mut self, qp: &OcpQp) {
        for i in 0..self.d.len() {
            let (l, h) = (qp.lower[i], qp.upper[i]);
            let margin = 0.1 * (h - l);
            self.d[i] = if l + margin < 0.0 && 0.0 < h - margin { 0.0 } else { 0.5 * (l + h) };
            self.su[i] = h - self.d[i];
            self.sl[i] = self.d[i] - l;
            self.zu[i] = 1.0;
            self.zl[i] = 1.0;
        }
        self.y.fill(0.0);
        let mu = qp.penalty.unwrap_or(0.0);
        let e = if qp.penalty.is_some() { 1.0 } else { 0.0 };
        self.p.fill(e);
        self.nn.fill(e);
        self.zp.fill(mu);
        self.zn.fill(mu);
    }

    /// Σ s z over all complementarity pairs.
    fn complementarity(&self, elastic: bool) -> f64 {
        let mut c: f64 = self.su.iter().zip(&self.zu).map(|(a, b)| a * b).sum();
        c += self.sl.iter().zip(&self.zl).map(|(a, b)| a * b).sum::<f64>();
        if elastic {
            c += self.p.iter().zip(&self.zp).map(|(a, b)| a * b).sum::<f64>();
            c += self.nn.iter().zip(&self.zn).map(|(a, b)| a * b).sum::<f64>();
        }
        c
    }

    fn complementarity_after(&self, dir: &Dir, a: f64, elastic: bool) -> f64 {
        let pair = |s: &[f64], ds: &[f64], z: &[f64], dz: &[f64]| -> f64 {
            (0..s.len()).map(|i| (s[i] + a * ds[i]) * (z[i] + a * dz[i])).sum()
        };
        let mut c = pair(&self.su, &dir.su, &self.zu, &dir.zu) + pair(&self.sl, &dir.sl, &self.zl, &dir.zl);
        if elastic {
            c += pair(&self.p, &dir.p, &self.zp, &dir.zp) + pair(&self.nn, &dir.nn, &self.zn, &dir.zn);
        }
        c
    }

    fn step_length(&self, dir: &Dir, elastic: bool, cap: f64) -> f64 {
        let mut a = cap;
        a = max_step(&self.su, &dir.su, a);
        a = max_step(&self.zu, &dir.zu, a);
        a = max_step(&self.sl, &dir.sl, a);
        a = max_step(&self.zl, &dir.zl, a);
        if elastic {
            a = max_step(&self.p, &dir.p, a);
            a = max_step(&self.zp, &dir.zp, a);
            a = max_step(&self.nn, &dir.nn, a);
            a = max_step(&self.zn, &dir.zn, a);
        }
        a
    }

    fn take_step(&mut self, a: f64, elastic: bool) {
        let dir = &self.dx;
        let axpy = |v: &mut [f64], dv: &[f64]| v.iter_mut().zip(dv).for_each(|(x, dx)| *x += a * dx);
        axpy(&mut self.d, &dir.d);
        axpy(&mut self.y, &dir.y);
        axpy(&mut self.su, &dir.su);
        axpy(&mut self.zu, &dir.zu);
        axpy(&mut self.sl, &dir.sl);
        axpy(&mut self.zl, &dir.zl);
        if elastic {
            axpy(&mut self.p, &dir.p);
            axpy(&mut self.zp, &dir.zp);
            axpy(&mut self.nn, &dir.nn);
            axpy(&mut self.zn, &dir.zn);
        }
    }

    #[allow(clippy::needless_range_loop)] // several arrays indexed alike
    /// r_d = Hd + q + Cᵀy + z_h − z_l, r_e = Cd [− p + n] − b, r_h = d + s_h − h,
    /// r_l = d − s_l − l, r_p = μ − y − z_p, r_n = μ + y − z_n.
    /// Returns the objective ½dᵀHd + qᵀd [+ μ Σ(p + n)] from the same products.
    fn residuals(&mut self, qp: &OcpQp) -> f64 {
        let n = self.n;
        let (d, y) = (&self.d, &self.y);
        let mut obj = 0.0;
        for k in 0..n {
            let w = Vec5::from_column_slice(&d[5 * k..5 * k + 5]);
            let yk = v4(y, 4 + 4 * k);
            let hwk = qp.hess[k] * w;
            obj += w.dot(&(hwk * 0.5 + Vec5::from_column_slice(&qp.grad[5 * k..5 * k + 5])));
            let hw = hwk + qp.jac[k].transpose() * yk;
            let yprev = if k == 0 { v4(y, 0) } else { -v4(y, 4 * k) };
            for i in 0..5 {
                let xi = if i < 4 { yprev[i] } else { 0.0 };
                self.rd[5 * k + i] = hw[i] + xi + qp.grad[5 * k + i];
            }
            let gw = qp.jac[k] * w;
            for i in 0..4 {
                self.re[4 + 4 * k + i] = gw[i] - d[5 * (k + 1) + i] - qp.rhs[4 + 4 * k + i];
            }
        }
        let xn = v4(d, 5 * n);
        let hx = qp.hess_terminal * xn;
        obj += xn.dot(&(hx * 0.5 + v4(&qp.grad, 5 * n)));
        for i in 0..4 {
            self.rd[5 * n + i] = hx[i] + qp.grad[5 * n + i] - y[4 * n + i] + y[4 * n + 4 + i];
            self.re[i] = d[i] - qp.rhs[i];
            self.re[4 + 4 * n + i] = d[5 * n + i] - qp.rhs[4 + 4 * n + i];
        }
        for i in 0..d.len() {
            self.rd[i] += self.zu[i] - self.zl[i];
            self.ru[i] = d[i] + self.su[i] - qp.upper[i];
            self.rl[i] = d[i] - self.sl[i] - qp.lower[i];
        }
        if let Some(mu) = qp.penalty {
            let mut elastic = 0.0;
            for i in 0..self.y.len() {
                self.re[i] += -self.p[i] + self.nn[i];
                self.rp[i] = mu - y[i] - self.zp[i];
                self.rn[i] = mu + y[i] - self.zn[i];
                elastic += self.p[i] + self.nn[i];
            }
            obj += mu * elastic;
        }
        obj
    }

    /// The Riccati factorization of the Newton matrix at the current iterate (Φ and D from
    /// the slacks and duals). False on a non-positive pivot or a singular 4×4 system.
    fn factor(&mut self, qp: &OcpQp) -> bool {
        let elastic = qp.penalty.is_some();
        let nv = self.phi.len();
        let (su, sl, zu, zl) = (&self.su[..nv], &self.sl[..nv], &self.zu[..nv], &self.zl[..nv]);
        let (isu, isl, phi) = (&mut self.isu[..nv], &mut self.isl[..nv], &mut self.phi[..nv]);
        for i in 0..nv {
            // One division for both reciprocals (s_h + s_l is the box width, so the product of
            // the two positive slacks cannot underflow).
            let inv = 1.0 / (su[i] * sl[i]);
            (isu[i], isl[i]) = (sl[i] * inv, su[i] * inv);
            phi[i] = zu[i] * isu[i] + zl[i] * isl[i];
        }
        if elastic {
            for i in 0..self.dd.len() {
                (self.izp[i], self.izn[i]) = (1.0 / self.zp[i], 1.0 / self.zn[i]);
                self.dd[i] = self.p[i] * self.izp[i] + self.nn[i] * self.izn[i];
            }
        } else {
            self.dd.fill(0.0);
        }
        self.factor_diagonals(qp)
    }

    /// The Riccati factorization with the diagonals Φ = `phi` and D = `dd` as they are.
    fn factor_diagonals(&mut self, qp: &OcpQp) -> bool {
        let n = self.n;
        let elastic = qp.penalty.is_some();
        let f = &mut self.f;
        let eye = Matrix4::<f64>::identity();
        let mut pm = qp.hess_terminal + Matrix4::from_diagonal(&v4(&self.phi, 5 * n));
        let mut mm = eye;
        f.pmat[n] = pm;
        for k in (0..n).rev() {
            let gk = &qp.jac[k];
            if elastic {
                let dk = v4(&self.dd, 4 + 4 * k);
                // I + P D: P's columns scaled by D.
                let Some(minv) =
                    Matrix4::from_fn(|i, j| f64::from(u8::from(i == j)) + pm[(i, j)] * dk[j]).try_inverse()
                else {
                    return false;
                };
                let pt = minv * pm;
                f.minv[k] = minv;
                f.ptil[k] = (pt + pt.transpose()) * 0.5;
                f.mtil[k] = minv * mm;
            } else {
                // (I + P D)⁻¹ = I: `minv` is not read by the plain substitution.
                f.ptil[k] = pm;
                f.mtil[k] = mm;
            }
            // (Gᵀ P̃) G as nalgebra forms it. An exactly symmetric congruence (upper triangle of
            // Gᵀ (P̃ G), mirrored) was ~2 % faster but its rounding cost the polish of one random
            // elastic QP of `tests/tests/ocp_riccati_qp.rs` (the polish is near its limits there).
            let mut hh = qp.hess[k] + gk.transpose() * f.ptil[k] * gk;
            for i in 0..5 {
                hh[(i, i)] += self.phi[5 * k + i];
            }
            let huu = hh[(4, 4)];
            if !(huu.is_finite() && huu > 0.0) {
                return false;
            }
            let mt = &f.mtil[k];
            let mh = Mat54::from_fn(|a, c| {
                -(gk[(0, a)] * mt[(0, c)] + gk[(1, a)] * mt[(1, c)] + gk[(2, a)] * mt[(2, c)] + gk[(3, a)] * mt[(3, c)])
            });
            let hxu = hh.fixed_view::<4, 1>(0, 4).into_owned();
            let ihuu = 1.0 / huu;
            f.ihuu[k] = ihuu;
            let kt = mh.fixed_view::<1, 4>(4, 0) * ihuu;
            let pk = hh.fixed_view::<4, 4>(0, 0) - hxu * hxu.transpose() * ihuu;
            pm = (pk + pk.transpose()) * 0.5;
            mm = hxu * kt - mh.fixed_view::<4, 4>(0, 0);
            f.hhat[k] = hh;
            f.mhat[k] = mh;
            f.pmat[k] = pm;
        }
        f.m0 = mm;
        let di = Matrix4::from_diagonal(&v4(&self.dd, 0));
        let Some(x0inv) = (eye + di * f.pmat[0]).try_inverse() else {
            return false;
        };
        f.x0inv = x0inv;
        // Forward sensitivities of the state to Δy_T.
        let mut fx = -(x0inv * di * f.m0);
        for k in 0..n {
            let hh = &f.hhat[k];
            let fu = (f.mhat[k].fixed_view::<1, 4>(4, 0) - hh.fixed_view::<1, 4>(4, 0) * fx) * f.ihuu[k];
            let gf = stage_map(&qp.jac[k], &fx, &fu);
            if elastic {
                let fy = f.ptil[k] * gf + f.mtil[k];
                let dk = Matrix4::from_diagonal(&v4(&self.dd, 4 + 4 * k));
                fx = gf - dk * fy;
            } else {
                fx = gf;
            }
        }
        let dt = Matrix4::from_diagonal(&v4(&self.dd, 4 + 4 * n));
        let Some(tinv) = (fx - dt).try_inverse() else {
            return false;
        };
        f.tinv = tinv;
        f.tinv.iter().all(|v| v.is_finite())
    }

    /// Solve the Newton system for right-hand sides built with the centering target
    /// `target` (σ τ) and, when `corrector`, the second-order term of the affine direction;
    /// the result is in `self.dx`. False when it is not finite.
    fn direction(&mut self, qp: &OcpQp, target: f64, corrector: bool) -> bool {
        let nv = self.d.len();
        let elastic = qp.penalty.is_some();
        let aff = &self.aff;
        // Box: r_c = s z − target (+ Δs_aff Δz_aff). Slices cut to nv so the loop has no bounds
        // checks (and vectorizes).
        {
            let (su, zu, sl, zl) = (&self.su[..nv], &self.zu[..nv], &self.sl[..nv], &self.zl[..nv]);
            let (rd, ru, rl, isu, isl) =
                (&self.rd[..nv], &self.ru[..nv], &self.rl[..nv], &self.isu[..nv], &self.isl[..nv]);
            let (asu, azu, asl, azl) = (&aff.su[..nv], &aff.zu[..nv], &aff.sl[..nv], &aff.zl[..nv]);
            let g = &mut self.g[..nv];
            let (dsu, dsl) = (&mut self.dx.su[..nv], &mut self.dx.sl[..nv]);
            for i in 0..nv {
                let (mut rcu, mut rcl) = (su[i] * zu[i] - target, sl[i] * zl[i] - target);
                if corrector {
                    rcu += asu[i] * azu[i];
                    rcl += asl[i] * azl[i];
                }
                g[i] = -rd[i] + (rcu - zu[i] * ru[i]) * isu[i] + (-rcl - zl[i] * rl[i]) * isl[i];
                dsu[i] = rcu; // stash the complementarity residuals
                dsl[i] = rcl;
            }
        }
        let m = self.y.len();
        let (rho, re) = (&mut self.rho[..m], &self.re[..m]);
        rho.iter_mut().zip(re).for_each(|(r, e)| *r = -e);
        if elastic {
            let (p, zp, nn, zn) = (&self.p[..m], &self.zp[..m], &self.nn[..m], &self.zn[..m]);
            let (rp, rn, izp, izn) = (&self.rp[..m], &self.rn[..m], &self.izp[..m], &self.izn[..m]);
            let (ap, azp, ann, azn) = (&aff.p[..m], &aff.zp[..m], &aff.nn[..m], &aff.zn[..m]);
            let (dp, dn) = (&mut self.dx.p[..m], &mut self.dx.nn[..m]);
            for i in 0..m {
                let (mut rcp, mut rcn) = (p[i] * zp[i] - target, nn[i] * zn[i] - target);
                if corrector {
                    rcp += ap[i] * azp[i];
                    rcn += ann[i] * azn[i];
                }
                rho[i] += (-rcp - p[i] * rp[i]) * izp[i] - (-rcn - nn[i] * rn[i]) * izn[i];
                dp[i] = rcp;
                dn[i] = rcn;
            }
        }
        // Iterative refinement of the corrector: always on elastic QPs (without it they stall),
        // on plain QPs only below `refine_plain_below`.
        self.riccati_solve(qp, corrector && (elastic || self.refine_plain));
        let dir = &mut self.dx;
        {
            let (zu, zl, ru, rl, isu, isl) =
                (&self.zu[..nv], &self.zl[..nv], &self.ru[..nv], &self.rl[..nv], &self.isu[..nv], &self.isl[..nv]);
            let (dd, dsu, dzu, dsl, dzl) =
                (&dir.d[..nv], &mut dir.su[..nv], &mut dir.zu[..nv], &mut dir.sl[..nv], &mut dir.zl[..nv]);
            for i in 0..nv {
                let (rcu, rcl) = (dsu[i], dsl[i]);
                dsu[i] = -ru[i] - dd[i];
                dzu[i] = (-rcu - zu[i] * dsu[i]) * isu[i];
                // r_l = d − s_l − l: Δs_l = Δd + r_l.
                dsl[i] = dd[i] + rl[i];
                dzl[i] = (-rcl - zl[i] * dsl[i]) * isl[i];
            }
        }
        if elastic {
            let m = self.y.len();
            let (p, nn, rp, rn, izp, izn) =
                (&self.p[..m], &self.nn[..m], &self.rp[..m], &self.rn[..m], &self.izp[..m], &self.izn[..m]);
            let (dy, dp, dzp, dn, dzn) =
                (&dir.y[..m], &mut dir.p[..m], &mut dir.zp[..m], &mut dir.nn[..m], &mut dir.zn[..m]);
            for i in 0..m {
                let (rcp, rcn) = (dp[i], dn[i]);
                dzp[i] = rp[i] - dy[i];
                dp[i] = (-rcp - p[i] * dzp[i]) * izp[i];
                dzn[i] = rn[i] + dy[i];
                dn[i] = (-rcn - nn[i] * dzn[i]) * izn[i];
            }
        }
        // All finite iff Σ 0·v is 0 (0·∞ and NaN give NaN): vectorizable passes.
        let zero = |v: &[f64]| v.iter().map(|a| a * 0.0).sum::<f64>() == 0.0;
        zero(&dir.d) && zero(&dir.y)
    }

    /// [H+Φ, Cᵀ; C, −D] [Δd; Δy] = [g; ρ] by the factorization (backward s̃, ĝ; two forward
    /// passes around the 4×4 terminal solve) into `dx.d`, `dx.y`.
    fn riccati_solve(&mut self, qp: &OcpQp, refine: bool) {
        let (f, dd) = (&mut self.f, &self.dd);
        Self::substitute(f, qp, dd, &self.g, &self.rho, &mut self.dx.d, &mut self.dx.y);
        if !refine {
            return;
        }
        // Iterative refinement on the unfactored system: the Riccati quantities lose accuracy
        // when Φ and D spread over many decades near the end of the iteration.
        let scale = 1.0 + inf_norm(&self.g).max(inf_norm(&self.rho));
        let mut res = Self::kkt_residual(qp, &self.phi, dd, &self.g, &self.rho, &self.dx, &mut self.rg, &mut self.rr);
        for _ in 0..REFINE_STEPS {
            if res <= 1e-14 * scale {
                break;
            }
            Self::substitute(f, qp, dd, &self.rg, &self.rr, &mut self.cd, &mut self.cy);
            for (a, b) in self.dx.d.iter_mut().zip(&self.cd) {
                *a += b;
            }
            for (a, b) in self.dx.y.iter_mut().zip(&self.cy) {
                *a += b;
            }
            let prev = res;
            res = Self::kkt_residual(qp, &self.phi, dd, &self.g, &self.rho, &self.dx, &mut self.rg, &mut self.rr);
            if res > 0.5 * prev {
                break;
            }
        }
    }

    /// r_g = g − (H + Φ)Δd − CᵀΔy and r_ρ = ρ − CΔd + DΔy into `rg`, `rr`; returns their ∞-norm.
    #[allow(clippy::too_many_arguments)]
    fn kkt_residual(
        qp: &OcpQp,
        phi: &[f64],
        dd: &[f64],
        g: &[f64],
        rho: &[f64],
        dir: &Dir,
        rg: &mut [f64],
        rr: &mut [f64],
    ) -> f64 {
        let n = qp.intervals;
        let (d, y) = (&dir.d, &dir.y);
        for k in 0..n {
            let w = Vec5::from_column_slice(&d[5 * k..5 * k + 5]);
            let yk = v4(y, 4 + 4 * k);
            let hw = qp.hess[k] * w + qp.jac[k].transpose() * yk;
            let yprev = if k == 0 { v4(y, 0) } else { -v4(y, 4 * k) };
            for i in 0..5 {
                let xi = if i < 4 { yprev[i] } else { 0.0 };
                rg[5 * k + i] = g[5 * k + i] - hw[i] - xi - phi[5 * k + i] * d[5 * k + i];
            }
            let gw = qp.jac[k] * w;
            for i in 0..4 {
                let r = 4 + 4 * k + i;
                rr[r] = rho[r] - (gw[i] - d[5 * (k + 1) + i] - dd[r] * y[r]);
            }
        }
        let xn = v4(d, 5 * n);
        let hx = qp.hess_terminal * xn;
        for i in 0..4 {
            let c = 5 * n + i;
            rg[c] = g[c] - hx[i] - phi[c] * d[c] + y[4 * n + i] - y[4 * n + 4 + i];
            rr[i] = rho[i] - (d[i] - dd[i] * y[i]);
            let t = 4 + 4 * n + i;
            rr[t] = rho[t] - (d[c] - dd[t] * y[t]);
        }
        inf_norm(rg).max(inf_norm(rr))
    }

    /// The substitution passes of one right-hand side (g, ρ) through the factorization.
    fn substitute(f: &mut Factor, qp: &OcpQp, dd: &[f64], g: &[f64], rho: &[f64], dvec: &mut [f64], yvec: &mut [f64]) {
        let n = qp.intervals;
        let elastic = qp.penalty.is_some();
        let mut s = v4(g, 5 * n);
        for k in (0..n).rev() {
            let gk = &qp.jac[k];
            let sp = s + f.pmat[k + 1] * v4(rho, 4 + 4 * k);
            let st = if elastic { f.minv[k] * sp } else { sp };
            let gh = Vec5::from_column_slice(&g[5 * k..5 * k + 5]) + gk.transpose() * st;
            let hh = &f.hhat[k];
            let hxu = hh.fixed_view::<4, 1>(0, 4);
            s = gh.fixed_rows::<4>(0) - hxu * (gh[4] * f.ihuu[k]);
            f.stil[k] = st;
            f.ghat[k] = gh;
        }
        let s0 = s;
        let di = Matrix4::from_diagonal(&v4(dd, 0));
        let x0_base = v4(rho, 0) + di * s0;
        let forward = |yt: &Vector4<f64>, d: &mut [f64], y: &mut [f64], write: bool| -> Vector4<f64> {
            let mut x = f.x0inv * (x0_base - di * (f.m0 * yt));
            for k in 0..n {
                let hh = &f.hhat[k];
                let mh = &f.mhat[k];
                let gh = &f.ghat[k];
                let mut num = gh[4];
                for j in 0..4 {
                    num += mh[(4, j)] * yt[j] - hh[(4, j)] * x[j];
                }
                let u = num * f.ihuu[k];
                let w = Vec5::new(x[0], x[1], x[2], x[3], u);
                let gw = qp.jac[k] * w;
                let yk = f.ptil[k] * gw - f.stil[k] + f.mtil[k] * yt;
                if write {
                    d[5 * k..5 * k + 5].copy_from_slice(w.as_slice());
                    y[4 + 4 * k..8 + 4 * k].copy_from_slice(yk.as_slice());
                }
                x = gw - v4(rho, 4 + 4 * k);
                if elastic {
                    x -= v4(dd, 4 + 4 * k).component_mul(&yk);
                }
            }
            x
        };
        // x_N at Δy_T = 0; the plain QP needs only the states for it (no duals).
        let a_n = if elastic {
            forward(&Vector4::zeros(), dvec, yvec, false)
        } else {
            let mut x = f.x0inv * x0_base;
            for k in 0..n {
                let (hh, gh, gk) = (&f.hhat[k], &f.ghat[k], &qp.jac[k]);
                let u = (gh[4] - (hh[(4, 0)] * x[0] + hh[(4, 1)] * x[1] + hh[(4, 2)] * x[2] + hh[(4, 3)] * x[3]))
                    * f.ihuu[k];
                x = Vector4::from_fn(|i, _| {
                    gk[(i, 0)] * x[0] + gk[(i, 1)] * x[1] + gk[(i, 2)] * x[2] + gk[(i, 3)] * x[3] + gk[(i, 4)] * u
                        - rho[4 + 4 * k + i]
                });
            }
            x
        };
        let yt = f.tinv * (v4(rho, 4 + 4 * n) - a_n);
        let xn = forward(&yt, dvec, yvec, true);
        dvec[5 * n..5 * n + 4].copy_from_slice(xn.as_slice());
        yvec[4 + 4 * n..8 + 4 * n].copy_from_slice(yt.as_slice());
        let x0 = v4(dvec, 0);
        let yi = -(f.pmat[0] * x0 - s0 + f.m0 * yt);
        yvec[..4].copy_from_slice(yi.as_slice());
    }
}

/// Polish (see [`RiccatiQp::polish`]): the weight standing in for an infinite diagonal
/// (times 1 + max |H|), the proximal weight on the free variables and hard rows, the
/// refinement passes, and the relative KKT tolerance the polished point must meet. β/δ sets
/// the condition of the factored system: measured on the 37 elastic QPs of
/// `tests/tests/ocp_riccati_qp.rs`, (β, δ) = (1e5, 1e-5) polished 37, (1e7, 1e-7) 20,
/// (1e6, 1e-6) 27, (1e8, 1e-9) 15, (1e4, 1e-4) 31.
const POLISH_BIG: f64 = 1e5;
const POLISH_PROX: f64 = 1e-5;
const POLISH_REFINE: usize = 25;
/// Active-set corrections tried when the polished point fails the KKT test.
const POLISH_ATTEMPTS: usize = 4;
const POLISH_TOL: f64 = 1e-10;

impl RiccatiQp {
    /// Crossover from the interior-point iterate of an elastic QP to the exact solution of its
    /// identified active set (as OSQP's polish). A bound is active when its dual exceeds its
    /// slack (z > s); an elastic row is *active* with y = +μ when p > z_p (−μ when n > z_n),
    /// else hard (p = n = 0). The active set's equality-constrained QP
    ///
    /// ```text
    /// (H + δI) d + Cᵀ y = −q + δ d_ip   on the free variables,   d_i = l_i or h_i on the active ones,
    /// C_i d − δ y_i = b_i − δ y_ip,i    on the hard rows,        y_i = ±μ on the active rows,
    /// ```
    ///
    /// (δ a tiny proximal weight about the interior-point d_ip, y_ip, which only pins the
    /// directions the QP leaves free, e.g. x_N between two active elastic rows) is solved by the
    /// same Riccati recursion with Φ_i = β on the active bounds and D_i = β on the active rows
    /// (β ≫ ‖H‖, right-hand sides β l_i, β h_i, b_i − β(±μ)), then iterative refinement against
    /// the exact (β = ∞) rows drives the O(‖H‖/β) regularization error to rounding. The point
    /// is accepted only if it satisfies the QP's KKT conditions to `POLISH_TOL`: the box, the hard
    /// rows (|y_i| ≤ μ), p = (C d − b)_i ≥ 0 on the +μ rows (n ≥ 0 on the −μ rows), stationarity
    /// on the free variables and dual signs z = −(Hd + q + Cᵀy)_i on the active bounds
    /// (complementarity holds by construction); otherwise the interior-point point is kept.
    /// Returns whether the polished point was accepted. Allocates nothing.
    #[allow(clippy::needless_range_loop)] // several arrays indexed alike
    fn polish(&mut self, qp: &OcpQp) -> bool {
        let Some(mu) = qp.penalty else {
            return false;
        };
        let (nv, m) = (self.d.len(), self.y.len());
        let hmax =
            qp.hess.iter().flat_map(|h| h.iter()).chain(qp.hess_terminal.iter()).fold(0.0f64, |a, v| a.max(v.abs()));
        let (big, prox) = (POLISH_BIG * (1.0 + hmax), POLISH_PROX * (1.0 + hmax));
        self.keep_d.copy_from_slice(&self.d);
        self.keep_y.copy_from_slice(&self.y);
        for i in 0..nv {
            self.act_v[i] = if self.zu[i] > self.su[i] {
                1
            } else if self.zl[i] > self.sl[i] {
                -1
            } else {
                0
            };
        }
        for i in 0..m {
            self.act_r[i] = if self.p[i] > self.zp[i] {
                1
            } else if self.nn[i] > self.zn[i] {
                -1
            } else {
                0
            };
        }
        for _ in 0..POLISH_ATTEMPTS {
            for i in 0..nv {
                (self.phi[i], self.g[i]) = match self.act_v[i] {
                    1 => (big, big * qp.upper[i]),
                    -1 => (big, big * qp.lower[i]),
                    _ => (prox, -qp.grad[i] + prox * self.keep_d[i]),
                };
            }
            for i in 0..m {
                let s = f64::from(self.act_r[i]);
                (self.dd[i], self.rho[i]) =
                    if s != 0.0 { (big, qp.rhs[i] - big * s * mu) } else { (prox, qp.rhs[i] - prox * self.keep_y[i]) };
            }
            if !self.factor_diagonals(qp) {
                return false;
            }
            self.polish_refine(qp);
            match self.polish_accept(qp, mu) {
                Some(true) => return true,
                Some(false) => {}
                None => return false,
            }
        }
        false
    }

    /// Solve the active-set system and refine against its exact rows (keeping the best iterate).
    fn polish_refine(&mut self, qp: &OcpQp) {
        Self::substitute(&mut self.f, qp, &self.dd, &self.g, &self.rho, &mut self.dx.d, &mut self.dx.y);
        let mut res = self.polish_residual(qp);
        for _ in 0..POLISH_REFINE {
            Self::substitute(&mut self.f, qp, &self.dd, &self.rg, &self.rr, &mut self.cd, &mut self.cy);
            self.dx.d.iter_mut().zip(&self.cd).for_each(|(a, b)| *a += b);
            self.dx.y.iter_mut().zip(&self.cy).for_each(|(a, b)| *a += b);
            let prev = res;
            res = self.polish_residual(qp);
            if res.partial_cmp(&prev) != Some(std::cmp::Ordering::Less) {
                // Worse (or not finite): undo the last correction and stop.
                self.dx.d.iter_mut().zip(&self.cd).for_each(|(a, b)| *a -= b);
                self.dx.y.iter_mut().zip(&self.cy).for_each(|(a, b)| *a -= b);
                break;
            }
            if res > 0.9 * prev {
                break;
            }
        }
    }

    /// Residual of the exact active-set system (β = ∞ rows, δ = 0) at `dx` into `rg`, `rr`; its
    /// ∞-norm. (The factorization keeps δ, so the refinement converges to the unregularized
    /// solution where it is unique and leaves the free directions at the interior-point values.)
    fn polish_residual(&mut self, qp: &OcpQp) -> f64 {
        Self::kkt_residual(qp, &self.phi, &self.dd, &self.g, &self.rho, &self.dx, &mut self.rg, &mut self.rr);
        for i in 0..self.d.len() {
            if self.act_v[i] != 0 {
                self.rg[i] = self.g[i] - self.phi[i] * self.dx.d[i];
            } else {
                self.rg[i] += self.phi[i] * (self.dx.d[i] - self.keep_d[i]);
            }
        }
        for i in 0..self.y.len() {
            if self.act_r[i] != 0 {
                self.rr[i] = self.rho[i] - qp.rhs[i] + self.dd[i] * self.dx.y[i];
            } else {
                self.rr[i] += self.dd[i] * (self.keep_y[i] - self.dx.y[i]);
            }
        }
        inf_norm(&self.rg).max(inf_norm(&self.rr))
    }

    /// The KKT test of the polished point (see [`RiccatiQp::polish`]); on success it replaces
    /// d, y, p, n.
    #[allow(clippy::needless_range_loop)] // several arrays indexed alike
    fn polish_accept(&mut self, qp: &OcpQp, mu: f64) -> Option<bool> {
        let (nv, m) = (self.d.len(), self.y.len());
        for i in 0..nv {
            match self.act_v[i] {
                1 => self.dx.d[i] = qp.upper[i],
                -1 => self.dx.d[i] = qp.lower[i],
                _ => {}
            }
        }
        for i in 0..m {
            if self.act_r[i] != 0 {
                self.dx.y[i] = f64::from(self.act_r[i]) * mu;
            }
        }
        // rg = −(Hd + q + Cᵀy) = z_h − z_l, rr = b − Cd.
        self.phi.fill(0.0);
        self.dd.fill(0.0);
        self.g.iter_mut().zip(&qp.grad).for_each(|(a, b)| *a = -b);
        self.rho.copy_from_slice(&qp.rhs);
        Self::kkt_residual(qp, &self.phi, &self.dd, &self.g, &self.rho, &self.dx, &mut self.rg, &mut self.rr);
        let tol_q = POLISH_TOL * (1.0 + inf_norm(&qp.grad) + mu);
        let tol_b = POLISH_TOL * (1.0 + inf_norm(&qp.rhs));
        let tol_box = POLISH_TOL * (1.0 + inf_norm(&qp.lower).max(inf_norm(&qp.upper)));
        let (mut failed, mut changed) = (false, false);
        // A violated condition fails the test; where it names a better active set (a bound or
        // an elastic sign with the wrong dual sign released, a violated bound or |y| > μ made
        // active), that set is tried next.
        for i in 0..nv {
            let (z, d) = (self.rg[i], self.dx.d[i]);
            if !(z.is_finite() && d.is_finite()) {
                return None;
            }
            let next = match self.act_v[i] {
                1 if z < -tol_q => 0,
                -1 if z > tol_q => 0,
                0 if d > qp.upper[i] + tol_box => 1,
                0 if d < qp.lower[i] - tol_box => -1,
                0 if z.abs() > tol_q => 0,
                _ => continue,
            };
            failed = true;
            changed |= next != self.act_v[i];
            self.act_v[i] = next;
        }
        for i in 0..m {
            let (r, y) = (self.rr[i], self.dx.y[i]);
            if !(r.is_finite() && y.is_finite()) {
                return None;
            }
            let next = match self.act_r[i] {
                1 if r > tol_b => 0,
                -1 if r < -tol_b => 0,
                0 if y > mu + tol_q => 1,
                0 if y < -mu - tol_q => -1,
                0 if r.abs() > tol_b => 0,
                _ => continue,
            };
            failed = true;
            changed |= next != self.act_r[i];
            self.act_r[i] = next;
        }
        if failed {
            return changed.then_some(false);
        }
        for i in 0..nv {
            self.d[i] = self.dx.d[i].clamp(qp.lower[i], qp.upper[i]);
        }
        self.y.copy_from_slice(&self.dx.y);
        for i in 0..m {
            let r = self.rr[i];
            (self.p[i], self.nn[i]) = match self.act_r[i] {
                1 => ((-r).max(0.0), 0.0),
                -1 => (0.0, r.max(0.0)),
                _ => (0.0, 0.0),
            };
        }
        Some(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn dense(c: &clarabel::algebra::CscMatrix<f64>) -> DMatrix<f64> {
        let mut d = DMatrix::zeros(c.m, c.n);
        for j in 0..c.n {
            for idx in c.colptr[j]..c.colptr[j + 1] {
                d[(c.rowval[idx], j)] += c.nzval[idx];
            }
        }
        d
    }

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// `max_step` equals the min over every dv < 0 of −v/dv (capped) bit for bit, on random
    /// data with ratios close to one another and to the cap.
    #[test]
    fn max_step_equals_the_plain_minimum() {
        let mut seed = 11u64;
        for case in 0..2000 {
            let n = 1 + case % 37;
            let v: Vec<f64> = (0..n).map(|_| 1e-3 + lcg(&mut seed).abs() * 10f64.powi((case % 7) as i32 - 3)).collect();
            let dv: Vec<f64> = (0..n)
                .map(|i| if case % 5 == 0 { -v[i] * (1.0 + 1e-15 * lcg(&mut seed)) } else { lcg(&mut seed) * 3.0 })
                .collect();
            let cap = if case % 3 == 0 { 1.0 } else { 0.5 + lcg(&mut seed).abs() };
            let want = v.iter().zip(&dv).filter(|(_, d)| **d < 0.0).fold(cap, |a, (x, d)| a.min(-x / d));
            assert_eq!(max_step(&v, &dv, cap).to_bits(), want.to_bits(), "case {case}");
        }
    }

    /// The Riccati solve of the Newton system equals a dense LU solve of the same KKT matrix.
    #[test]
    fn riccati_solve_matches_dense_kkt() {
        let mut seed = 7u64;
        for (n, elastic) in [(6, false), (3, true), (10, true), (10, false)] {
            let mut qp = OcpQp::zeros(n);
            for k in 0..n {
                let l = Mat5::from_fn(|_, _| lcg(&mut seed));
                qp.hess[k] = l * l.transpose();
                qp.jac[k] = IntervalJacobian::from_fn(|i, j| if i == j { 1.0 } else { 0.0 } + 0.2 * lcg(&mut seed));
            }
            if elastic {
                qp.penalty = Some(3.0);
            }
            let (nv, m) = (5 * n + 4, 4 * n + 8);
            let mut s = RiccatiQp::new(n);
            for i in 0..nv {
                s.su[i] = 1.0;
                s.zu[i] = 0.1 + lcg(&mut seed).abs();
                s.sl[i] = 1.0;
                s.zl[i] = 0.0;
                s.g[i] = lcg(&mut seed);
            }
            for i in 0..m {
                s.p[i] = if elastic { 0.1 + lcg(&mut seed).abs() } else { 0.0 };
                s.zp[i] = 1.0;
                s.nn[i] = 0.0;
                s.zn[i] = 1.0;
                s.rho[i] = lcg(&mut seed);
            }
            assert!(s.factor(&qp));
            s.riccati_solve(&qp, true);
            let f = qp.to_clarabel();
            let a = dense(&f.a);
            let mut kkt = DMatrix::<f64>::zeros(nv + m, nv + m);
            let pd = dense(&f.p);
            for i in 0..nv {
                for j in 0..nv {
                    kkt[(i, j)] = if i <= j { pd[(i, j)] } else { pd[(j, i)] };
                }
                kkt[(i, i)] += s.phi[i];
            }
            for r in 0..m {
                for c in 0..nv {
                    kkt[(nv + r, c)] = a[(r, c)];
                    kkt[(c, nv + r)] = a[(r, c)];
                }
                kkt[(nv + r, nv + r)] = -s.dd[r];
            }
            let rhs = DVector::from_iterator(nv + m, s.g.iter().chain(s.rho.iter()).copied());
            let sol = kkt.lu().solve(&rhs).expect("nonsingular");
            let err_d = (0..nv).map(|i| (sol[i] - s.dx.d[i]).abs()).fold(0.0, f64::max);
            let err_y = (0..m).map(|i| (sol[nv + i] - s.dx.y[i]).abs()).fold(0.0, f64::max);
            assert!(err_d < 1e-9 && err_y < 1e-9, "N = {n}, elastic {elastic}: d {err_d:.2e}, y {err_y:.2e}");
        }
    }
}
