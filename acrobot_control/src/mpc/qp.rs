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
//! with W_k = hQ (k < N), W_N = P. Clarabel solves min ½ zᵀ(2H)z + (2g)ᵀz subject to
//! `b − A z ∈ ℝ₊^{2N}` with the fixed A = [I; −I] and b = [ub; −lb], i.e.
//! lb_k ≤ du_k ≤ ub_k. P is stored as the dense upper triangle in CSC (column j
//! holds rows 0..=j), so its sparsity pattern never changes and
//! `update_P`/`update_q`/`update_b` overwrite values without allocating. The
//! presolver and zero-dropping are disabled so updates are always accepted.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus as ClStatus, SupportedConeT,
};
use nalgebra::{Matrix4, Vector4};

use super::MpcError;

/// Preallocated buffers and the Clarabel solver of the condensed QP.
pub struct CondensedQp {
    n: usize,
    /// Upper-triangular values of 2H, column-major (column j: rows 0..=j).
    p_vals: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// Columns of G_k (4-vectors).
    g_cols: Vec<Vector4<f64>>,
    /// W G_k columns.
    wg_cols: Vec<Vector4<f64>>,
    solver: DefaultSolver<f64>,
}

/// Outcome of one QP solve (the solution is read with [`CondensedQp::solution`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpOutcome {
    pub status: ClStatus,
    pub iterations: u32,
    pub objective: f64,
}

#[inline]
fn col_start(j: usize) -> usize {
    j * (j + 1) / 2
}

impl CondensedQp {
    pub fn new(n: usize, max_iter: u32, time_limit: f64) -> Result<Self, MpcError> {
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
        let solver =
            DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| MpcError::Solver(e.to_string()))?;
        Ok(Self { n, p_vals, q, b, g_cols: vec![Vector4::zeros(); n], wg_cols: vec![Vector4::zeros(); n], solver })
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
        self.p_vals.iter_mut().for_each(|v| *v = 0.0);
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
                let base = col_start(j);
                for i in 0..=j {
                    self.p_vals[base + i] += 2.0 * self.g_cols[i].dot(&self.wg_cols[j]);
                }
                self.q[j] += 2.0 * self.g_cols[j].dot(&wc);
            }
        }
        for j in 0..n {
            self.p_vals[col_start(j) + j] += 2.0 * stage_r;
            self.b[j] = ub[j];
            self.b[n + j] = -lb[j];
        }
    }

    /// Push the values into Clarabel and solve.
    pub fn solve(&mut self) -> Result<QpOutcome, MpcError> {
        self.solver.update_P(&self.p_vals).map_err(|e| MpcError::Solver(e.to_string()))?;
        self.solver.update_q(&self.q).map_err(|e| MpcError::Solver(e.to_string()))?;
        self.solver.update_b(&self.b).map_err(|e| MpcError::Solver(e.to_string()))?;
        self.solver.solve();
        let s = &self.solver.solution;
        Ok(QpOutcome { status: s.status, iterations: s.iterations, objective: s.obj_val })
    }

    /// The primal solution z = [du_0 … du_{N−1}] of the last solve.
    pub fn solution(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// Change the iteration and time caps (used by tests to force failures).
    pub fn set_limits(&mut self, max_iter: u32, time_limit: f64) -> Result<(), MpcError> {
        let mut s = self.solver.settings().clone();
        s.max_iter = max_iter;
        s.time_limit = time_limit;
        self.solver.update_settings(s).map_err(|e| MpcError::Solver(e.to_string()))
    }
}
