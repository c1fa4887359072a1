//! The condensed box-constrained QP of one MPC step, built once and updated in place.
//!
//! Prediction over the horizon (e_0 measured, du_k held on period k):
//!
//! ```text
//! e_{k+1} = A_k e_k + B_k du_k + d_k     ⇒   e_k = c_k + G_k z,   z = [du_0 … du_{N−1}]
//! c_0 = e_0,  c_{k+1} = A_k c_k + d_k;   G_{k+1} = A_k G_k + B_k ⊗ (column k)
//!
//! d_k is the reference's one-period defect under the held input (see the module above).
//! ```
//!
//! Cost (the k = 0 state term is constant and dropped):
//!
//! ```text
//! J(z) = Σ_{k=1}^{N−1} e_kᵀ (h Q) e_k + e_Nᵀ P e_N + Σ_k du_k (h R) du_k
//!      = zᵀ H z + 2 gᵀ z + const,   H = Σ_k G_kᵀ W_k G_k + h R I,   g = Σ_k G_kᵀ W_k c_k
//! ```
//!
//! with W_k = hQ (k < N), W_N = P. Two backends ([`QpBackend`]) solve the same problem
//! min ½ zᵀ(2H)z + (2g)ᵀz, lb ≤ z ≤ ub:
//!
//! * **Own** ([`super::boxqp`]): the dense 2H and 2g are written into the warm-startable active-set
//!   solver; the tracker passes the previous step's solution shifted by one period as the start.
//! * **Clarabel**: solves min ½ zᵀ(2H)z + (2g)ᵀz subject to
//!   `b − A z ∈ ℝ₊^{2N}` with the fixed A = [I; −I] and b = [ub; −lb], i.e.
//!   lb_k ≤ du_k ≤ ub_k. P is stored as the dense upper triangle in CSC (column j
//!   holds rows 0..=j), so its sparsity pattern never changes and
//!   `update_P`/`update_q`/`update_b` overwrite values without allocating. The
//!   presolver and zero-dropping are disabled so updates are always accepted. Clarabel has no
//!   warm start (every solve begins at its own central point).
//!
//! Both report through [`QpOutcome`] with the tracker's [`SolverStatus`].

use acrobot_sim::controller::SolverStatus;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus as ClStatus, SupportedConeT,
};
use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use super::boxqp::{BoxQp, BoxQpSettings, BoxQpStatus};
use super::MpcError;

/// Which solver the MPC's QP goes to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QpBackend {
    /// The project's warm-started active-set solver ([`super::boxqp`]).
    #[default]
    Own,
    /// Clarabel's interior-point solver (no warm start).
    Clarabel,
}

impl QpBackend {
    pub fn as_str(&self) -> &'static str {
        match self {
            QpBackend::Own => "own",
            QpBackend::Clarabel => "clarabel",
        }
    }
}

impl std::str::FromStr for QpBackend {
    type Err = MpcError;
    fn from_str(s: &str) -> Result<Self, MpcError> {
        match s {
            "own" => Ok(QpBackend::Own),
            "clarabel" => Ok(QpBackend::Clarabel),
            other => Err(MpcError::InvalidSettings(format!("qp = `{other}`: expected own or clarabel"))),
        }
    }
}

enum Solver {
    Own(Box<BoxQp>),
    /// Upper-triangular values of 2H (column j: rows 0..=j), b = [ub; −lb], and the solver.
    Clarabel {
        p_vals: Vec<f64>,
        b: Vec<f64>,
        solver: Box<DefaultSolver<f64>>,
    },
}

/// Preallocated buffers and the solver of the condensed QP.
pub struct CondensedQp {
    n: usize,
    /// 2H, column-major n × n (both triangles).
    hd: Vec<f64>,
    /// 2g.
    q: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    /// Columns of G_k (4-vectors).
    g_cols: Vec<Vector4<f64>>,
    /// W G_k columns.
    wg_cols: Vec<Vector4<f64>>,
    solver: Solver,
}

/// Outcome of one QP solve (the solution is read with [`CondensedQp::solution`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpOutcome {
    pub status: SolverStatus,
    pub iterations: u32,
    /// ½ zᵀ(2H)z + (2g)ᵀz.
    pub objective: f64,
}

#[inline]
fn col_start(j: usize) -> usize {
    j * (j + 1) / 2
}

fn map_clarabel(s: ClStatus) -> SolverStatus {
    match s {
        ClStatus::Solved => SolverStatus::Solved,
        ClStatus::AlmostSolved => SolverStatus::AlmostSolved,
        ClStatus::MaxIterations => SolverStatus::MaxIterations,
        ClStatus::MaxTime => SolverStatus::MaxTime,
        ClStatus::PrimalInfeasible
        | ClStatus::DualInfeasible
        | ClStatus::AlmostPrimalInfeasible
        | ClStatus::AlmostDualInfeasible => SolverStatus::Infeasible,
        ClStatus::NumericalError | ClStatus::InsufficientProgress => SolverStatus::NumericalError,
        ClStatus::Unsolved | ClStatus::CallbackTerminated => SolverStatus::Fallback,
    }
}

fn map_own(s: BoxQpStatus) -> SolverStatus {
    match s {
        BoxQpStatus::Solved => SolverStatus::Solved,
        BoxQpStatus::MaxIterations => SolverStatus::MaxIterations,
        BoxQpStatus::TimeLimit => SolverStatus::MaxTime,
        BoxQpStatus::NumericalError => SolverStatus::NumericalError,
        BoxQpStatus::InvalidInput => SolverStatus::InvalidInput,
    }
}

fn clarabel_solver(n: usize, max_iter: u32, time_limit: f64) -> Result<Solver, MpcError> {
    let nnz = col_start(n);
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(nnz);
    for j in 0..n {
        colptr.push(col_start(j));
        rowval.extend(0..=j);
    }
    colptr.push(nnz);
    // A nonsingular placeholder (identity on the diagonal, zeros elsewhere but kept as structure).
    let mut p_vals = vec![0.0; nnz];
    for j in 0..n {
        p_vals[col_start(j) + j] = 1.0;
    }
    let p = CscMatrix::new(n, n, colptr, rowval, p_vals.clone());
    // A = [I; −I] (2n × n): column j has rows j and n + j.
    let a_colptr: Vec<usize> = (0..=n).map(|j| 2 * j).collect();
    let a_rowval: Vec<usize> = (0..n).flat_map(|j| [j, n + j]).collect();
    let a_vals: Vec<f64> = (0..n).flat_map(|_| [1.0, -1.0]).collect();
    let a = CscMatrix::new(2 * n, n, a_colptr, a_rowval, a_vals);
    let q = vec![0.0; n];
    let b = vec![1.0; 2 * n];
    let settings: DefaultSettings<f64> = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(max_iter)
        .time_limit(time_limit)
        .build()
        .map_err(|e| MpcError::Solver(format!("settings: {e}")))?;
    let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
    let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| MpcError::Solver(e.to_string()))?;
    Ok(Solver::Clarabel { p_vals, b, solver: Box::new(solver) })
}

fn own_settings(max_iter: u32, time_limit: f64) -> BoxQpSettings {
    BoxQpSettings { max_iter, time_limit, ..Default::default() }
}

impl CondensedQp {
    pub fn new(n: usize, backend: QpBackend, max_iter: u32, time_limit: f64) -> Result<Self, MpcError> {
        let solver = match backend {
            QpBackend::Own => Solver::Own(Box::new(
                BoxQp::new(n, own_settings(max_iter, time_limit)).map_err(|e| MpcError::Solver(e.to_string()))?,
            )),
            QpBackend::Clarabel => clarabel_solver(n, max_iter, time_limit)?,
        };
        let mut hd = vec![0.0; n * n];
        (0..n).for_each(|i| hd[i * n + i] = 1.0);
        Ok(Self {
            n,
            hd,
            q: vec![0.0; n],
            lb: vec![-1.0; n],
            ub: vec![1.0; n],
            g_cols: vec![Vector4::zeros(); n],
            wg_cols: vec![Vector4::zeros(); n],
            solver,
        })
    }

    pub fn backend(&self) -> QpBackend {
        match self.solver {
            Solver::Own(_) => QpBackend::Own,
            Solver::Clarabel { .. } => QpBackend::Clarabel,
        }
    }

    /// Fill 2H, 2g and the bounds from the horizon's (A_k, B_k), weights and e_0, in place.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        ad: &[Matrix4<f64>],
        bd: &[Vector4<f64>],
        defect: &[Vector4<f64>],
        e0: &Vector4<f64>,
        stage_q: &Matrix4<f64>,
        stage_r: f64,
        terminal: &Matrix4<f64>,
        lb: &[f64],
        ub: &[f64],
    ) {
        let n = self.n;
        self.hd.iter_mut().for_each(|v| *v = 0.0);
        self.q.iter_mut().for_each(|v| *v = 0.0);
        self.g_cols.iter_mut().for_each(|c| *c = Vector4::zeros());
        let mut c = *e0;
        for k in 1..=n {
            // Propagate: G_k = A_{k−1} G_{k−1} + B_{k−1} in column k−1; c_k = A_{k−1} c_{k−1} + d_{k−1}.
            let a = &ad[k - 1];
            for j in 0..k - 1 {
                self.g_cols[j] = a * self.g_cols[j];
            }
            self.g_cols[k - 1] = bd[k - 1];
            c = a * c + defect[k - 1];
            let w = if k == n { terminal } else { stage_q };
            for j in 0..k {
                self.wg_cols[j] = w * self.g_cols[j];
            }
            let wc = w * c;
            for j in 0..k {
                // Column j of 2H, rows 0..=j (upper triangle).
                for i in 0..=j {
                    self.hd[j * n + i] += 2.0 * self.g_cols[i].dot(&self.wg_cols[j]);
                }
                self.q[j] += 2.0 * self.g_cols[j].dot(&wc);
            }
        }
        for j in 0..n {
            self.hd[j * n + j] += 2.0 * stage_r;
            for i in 0..j {
                self.hd[i * n + j] = self.hd[j * n + i];
            }
        }
        self.lb.copy_from_slice(lb);
        self.ub.copy_from_slice(ub);
    }

    /// 2H (column-major n × n), 2g and the bounds of the last build.
    pub fn problem(&self) -> (&[f64], &[f64], &[f64], &[f64]) {
        (&self.hd, &self.q, &self.lb, &self.ub)
    }

    /// Solve the built problem. `warm`: a start for the own backend (ignored by Clarabel).
    pub fn solve(&mut self, warm: Option<&[f64]>) -> Result<QpOutcome, MpcError> {
        let n = self.n;
        match &mut self.solver {
            Solver::Own(qp) => {
                qp.h_mut().copy_from_slice(&self.hd);
                qp.g_mut().copy_from_slice(&self.q);
                qp.lb_mut().copy_from_slice(&self.lb);
                qp.ub_mut().copy_from_slice(&self.ub);
                match warm {
                    Some(z) => qp.warm_start(z),
                    None => qp.cold_start(),
                }
                let o = qp.solve();
                Ok(QpOutcome { status: map_own(o.status), iterations: o.iterations, objective: o.objective })
            }
            Solver::Clarabel { p_vals, b, solver } => {
                for j in 0..n {
                    p_vals[col_start(j)..col_start(j) + j + 1].copy_from_slice(&self.hd[j * n..j * n + j + 1]);
                    b[j] = self.ub[j];
                    b[n + j] = -self.lb[j];
                }
                let err = |e: &dyn std::fmt::Display| MpcError::Solver(e.to_string());
                solver.update_P(&*p_vals).map_err(|e| err(&e))?;
                solver.update_q(&self.q).map_err(|e| err(&e))?;
                solver.update_b(&*b).map_err(|e| err(&e))?;
                solver.solve();
                let s = &solver.solution;
                Ok(QpOutcome { status: map_clarabel(s.status), iterations: s.iterations, objective: s.obj_val })
            }
        }
    }

    /// The primal solution z = [du_0 … du_{N−1}] of the last solve.
    pub fn solution(&self) -> &[f64] {
        match &self.solver {
            Solver::Own(qp) => qp.solution(),
            Solver::Clarabel { solver, .. } => &solver.solution.x,
        }
    }

    /// Change the iteration and time caps (used by tests to force failures).
    pub fn set_limits(&mut self, max_iter: u32, time_limit: f64) -> Result<(), MpcError> {
        match &mut self.solver {
            Solver::Own(qp) => {
                qp.set_settings(own_settings(max_iter, time_limit)).map_err(|e| MpcError::Solver(e.to_string()))
            }
            Solver::Clarabel { solver, .. } => {
                let mut s = solver.settings().clone();
                s.max_iter = max_iter;
                s.time_limit = time_limit;
                solver.update_settings(s).map_err(|e| MpcError::Solver(e.to_string()))
            }
        }
    }
}
