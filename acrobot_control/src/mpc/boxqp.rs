//! The project's own dense box-constrained QP solver: a warm-startable primal active-set method.
//!
//! Problem (H dense symmetric positive definite, n ≤ 500, bounds may be ±∞):
//!
//! ```text
//! minimize  J(z) = ½ zᵀ H z + gᵀ z     subject to   lb ≤ z ≤ ub
//! ```
//!
//! **Optimality (KKT).** z* is optimal iff it is feasible and the gradient ∇J = H z* + g satisfies,
//! per coordinate: ∇J_i = 0 where lb_i < z_i < ub_i (free), ∇J_i ≥ 0 at z_i = lb_i, ∇J_i ≤ 0 at
//! z_i = ub_i (the bound multipliers are ±∇J_i and must be non-negative). H ≻ 0 makes z* unique.
//!
//! **Working set.** Every method here keeps a *working set* W of coordinates fixed at one of their
//! bounds; the others form the free set F. Its **subproblem** is the minimizer of J with z_W held,
//! H_FF y_F = −(g_F + H_FW z_W), solved by a dense Cholesky factorization H_FF = L Lᵀ of the free
//! block (a pivot below `pivot_tol`·max diag H ends the solve with [`BoxQpStatus::NumericalError`]).
//! One iteration = one subproblem. Two phases use it:
//!
//! 1. **Newton** ([`Phase::Newton`], at most `newton_iter` iterations): the primal-dual active-set
//!    method (Bergounioux, Ito & Kunisch 1999; equivalently a semismooth Newton method on
//!    z = P_[lb,ub](z − ∇J(z)), Hintermüller, Ito & Kunisch 2002). After the subproblem, z_F = y_F;
//!    a free coordinate past a bound joins W at that bound, a fixed one whose multiplier
//!    (∇J_i at a lower bound, −∇J_i at an upper one) is negative leaves W — all at once. When W does
//!    not change, z is feasible and every multiplier has the right sign: the KKT point. It usually
//!    needs a handful of iterations even from a poor start, but can cycle when H is not an M-matrix.
//! 2. **Primal active set** (Nocedal & Wright, *Numerical Optimization*, Alg. 16.3, for bounds), from
//!    the feasible Newton iterate when the Newton phase did not finish: [`Phase::Subproblem`], then
//!    [`Phase::Step`] — the longest feasible step α = min(1, distance to the bound p_i points at /
//!    |p_i|) along p_F = y_F − z_F; α < 1 adds the blocking coordinate to W — and after a full step
//!    [`Phase::Multipliers`]: release the most negative multiplier's coordinate (moving it inwards
//!    strictly decreases J because H ≻ 0), or stop with [`BoxQpStatus::Solved`]. J never increases
//!    and each iteration changes W by one coordinate, so this phase terminates (degenerate ties
//!    aside, which the iteration cap bounds).
//!
//! Sign tests use the tolerance dual_tol·(1 + ‖g‖∞ + ‖H‖∞‖z‖∞). At the solution the active set
//! is exact and z solves its free block's linear system to rounding, so the answer is as accurate
//! as the Cholesky solve (no interior-point tolerance).
//!
//! **Warm start** — what an interior-point solver like Clarabel cannot use: [`BoxQp::warm_start`]
//! gives a guess (in MPC: the previous step's solution shifted by one period); it is clamped into the
//! bounds and every coordinate the clamp puts on a bound starts in W. When the guess has the right
//! active set, the first subproblem is already the solution (one iteration). Without a guess the
//! *cold start* frees every coordinate, so the first subproblem is the unconstrained minimizer −H⁻¹g.
//!
//! Coordinates with lb_i = ub_i are fixed for good (never released). Caps: `max_iter`
//! subproblem solves ([`BoxQpStatus::MaxIterations`]) and `time_limit` seconds
//! ([`BoxQpStatus::TimeLimit`]); after any failed solve [`BoxQp::solution`] holds the last feasible
//! iterate, but callers should treat it as unusable. All buffers are allocated in [`BoxQp::new`];
//! [`BoxQp::solve`] allocates nothing.

use std::time::Instant;

use thiserror::Error;

/// Bad solver settings or dimensions (the message names the field).
#[derive(Debug, Error, PartialEq)]
pub enum BoxQpError {
    #[error("invalid box-QP setting `{field}`: {reason}")]
    InvalidSettings { field: &'static str, reason: String },
}

/// Settings of [`BoxQp`]; [`Default`] gives the values below.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxQpSettings {
    /// Cap on subproblem solves (iterations), ≥ 1. Default 200.
    pub max_iter: u32,
    /// Wall-time cap of one solve [s], finite and > 0. Default 0.01.
    pub time_limit: f64,
    /// Relative tolerance of the multiplier sign test, in [0, 1e-3]. Default 1e-12: a fixed coordinate
    /// is released only when its multiplier is below −dual_tol·(1 + ‖g‖∞ + ‖H‖∞·‖z‖∞).
    pub dual_tol: f64,
    /// Newton (primal-dual active-set) iterations before the monotone primal phase, ≥ 1. Default 10.
    pub newton_iter: u32,
    /// Relative bound violation a free coordinate may have before the Newton phase fixes it,
    /// in [0, 1e-3]. Default 1e-12.
    pub primal_tol: f64,
    /// Smallest accepted Cholesky pivot, relative to the largest diagonal entry of H, in (0, 1e-3].
    /// Default 1e-14.
    pub pivot_tol: f64,
}

impl Default for BoxQpSettings {
    fn default() -> Self {
        Self { max_iter: 200, time_limit: 0.01, dual_tol: 1e-12, newton_iter: 10, primal_tol: 1e-12, pivot_tol: 1e-14 }
    }
}

impl BoxQpSettings {
    /// Check every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), BoxQpError> {
        let bad = |field, reason: String| Err(BoxQpError::InvalidSettings { field, reason });
        if self.max_iter == 0 {
            return bad("max_iter", "must be >= 1".into());
        }
        if !(self.time_limit.is_finite() && self.time_limit > 0.0) {
            return bad("time_limit", format!("{} must be finite and > 0", self.time_limit));
        }
        if !(self.dual_tol.is_finite() && (0.0..=1e-3).contains(&self.dual_tol)) {
            return bad("dual_tol", format!("{} must be in [0, 1e-3]", self.dual_tol));
        }
        if self.newton_iter == 0 {
            return bad("newton_iter", "must be >= 1".into());
        }
        if !(self.primal_tol.is_finite() && (0.0..=1e-3).contains(&self.primal_tol)) {
            return bad("primal_tol", format!("{} must be in [0, 1e-3]", self.primal_tol));
        }
        if !(self.pivot_tol.is_finite() && self.pivot_tol > 0.0 && self.pivot_tol <= 1e-3) {
            return bad("pivot_tol", format!("{} must be in (0, 1e-3]", self.pivot_tol));
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxQpStatus {
    /// KKT conditions hold: the solution is optimal.
    Solved,
    MaxIterations,
    TimeLimit,
    /// H_FF was not numerically positive definite.
    NumericalError,
    /// A non-finite entry in H, g or the bounds, lb_i > ub_i, or an asymmetric H.
    InvalidInput,
}

/// The phases of one active-set iteration (named in the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Newton,
    Subproblem,
    Step,
    Multipliers,
}

/// Outcome of one solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxQpOutcome {
    pub status: BoxQpStatus,
    /// Subproblem solves.
    pub iterations: u32,
    /// J(z) = ½ zᵀHz + gᵀz at the returned z (NaN on invalid input).
    pub objective: f64,
    /// Coordinates at a bound in the returned z.
    pub active: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Bound {
    Free,
    Lower,
    Upper,
    /// lb = ub: fixed for good.
    Equal,
}

/// The solver: problem data (written in place through the `*_mut` accessors), iterate and work buffers.
pub struct BoxQp {
    n: usize,
    settings: BoxQpSettings,
    /// H, column-major n × n (full, symmetric).
    h: Vec<f64>,
    g: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    z: Vec<f64>,
    bound: Vec<Bound>,
    warm: bool,
    /// Free indices of the current subproblem.
    free: Vec<usize>,
    /// Cholesky factor of H_FF (column-major, nf × nf, lower triangle).
    chol: Vec<f64>,
    /// Right-hand side, then subproblem solution y_F.
    y: Vec<f64>,
    /// Signed multipliers of the fixed coordinates (Newton phase).
    grad: Vec<f64>,
}

impl BoxQp {
    /// A solver for n variables (1 ≤ n ≤ 500); the problem starts as H = I, g = 0, unbounded.
    pub fn new(n: usize, settings: BoxQpSettings) -> Result<Self, BoxQpError> {
        settings.validate()?;
        if n == 0 || n > 500 {
            return Err(BoxQpError::InvalidSettings { field: "n", reason: format!("{n} must be in 1..=500") });
        }
        let mut h = vec![0.0; n * n];
        (0..n).for_each(|i| h[i * n + i] = 1.0);
        Ok(Self {
            n,
            settings,
            h,
            g: vec![0.0; n],
            lb: vec![f64::NEG_INFINITY; n],
            ub: vec![f64::INFINITY; n],
            z: vec![0.0; n],
            bound: vec![Bound::Free; n],
            warm: false,
            free: Vec::with_capacity(n),
            chol: vec![0.0; n * n],
            y: vec![0.0; n],
            grad: vec![0.0; n],
        })
    }

    pub fn n(&self) -> usize {
        self.n
    }
    pub fn settings(&self) -> &BoxQpSettings {
        &self.settings
    }
    /// Replace the settings (validated).
    pub fn set_settings(&mut self, s: BoxQpSettings) -> Result<(), BoxQpError> {
        s.validate()?;
        self.settings = s;
        Ok(())
    }
    /// H, column-major n × n; the caller writes both triangles.
    pub fn h_mut(&mut self) -> &mut [f64] {
        &mut self.h
    }
    pub fn g_mut(&mut self) -> &mut [f64] {
        &mut self.g
    }
    pub fn lb_mut(&mut self) -> &mut [f64] {
        &mut self.lb
    }
    pub fn ub_mut(&mut self) -> &mut [f64] {
        &mut self.ub
    }
    /// The last solve's z.
    pub fn solution(&self) -> &[f64] {
        &self.z
    }

    /// Use `guess` (length n; shorter guesses are padded with their last entry) as the next solve's start.
    pub fn warm_start(&mut self, guess: &[f64]) {
        if guess.is_empty() {
            self.warm = false;
            return;
        }
        for i in 0..self.n {
            self.z[i] = guess[i.min(guess.len() - 1)];
        }
        self.warm = self.z.iter().all(|v| v.is_finite());
    }

    /// The next solve starts cold (clamped unconstrained minimizer).
    pub fn cold_start(&mut self) {
        self.warm = false;
    }

    /// J(z) = ½ zᵀHz + gᵀz for the current problem.
    pub fn objective(&self, z: &[f64]) -> f64 {
        let n = self.n;
        let mut j = 0.0;
        for c in 0..n {
            let col = &self.h[c * n..(c + 1) * n];
            let hz: f64 = col.iter().zip(z).map(|(a, b)| a * b).sum();
            j += z[c] * (0.5 * hz + self.g[c]);
        }
        j
    }

    fn input_ok(&self) -> bool {
        let n = self.n;
        let finite = self.h.iter().chain(&self.g).all(|v| v.is_finite());
        let bounds = self
            .lb
            .iter()
            .zip(&self.ub)
            .all(|(l, u)| !l.is_nan() && !u.is_nan() && l <= u && *l < f64::INFINITY && *u > f64::NEG_INFINITY);
        if !(finite && bounds) {
            return false;
        }
        let scale = self.h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        (0..n).all(|c| (c + 1..n).all(|r| (self.h[c * n + r] - self.h[r * n + c]).abs() <= 1e-12 * scale))
    }

    /// Solve the current problem from the warm start (if one was given since the last solve) or cold.
    pub fn solve(&mut self) -> BoxQpOutcome {
        let start = Instant::now();
        let warm = std::mem::replace(&mut self.warm, false);
        if !self.input_ok() {
            return BoxQpOutcome { status: BoxQpStatus::InvalidInput, iterations: 0, objective: f64::NAN, active: 0 };
        }
        if warm {
            self.clamp_start();
        } else {
            // Cold: every coordinate free; the first subproblem is the unconstrained minimizer.
            for i in 0..self.n {
                let fixed = self.lb[i] == self.ub[i];
                self.bound[i] = if fixed { Bound::Equal } else { Bound::Free };
                self.z[i] = if fixed { self.lb[i] } else { 0.0 };
            }
        }
        let (mut iterations, mut newton) = (0, 0);
        let mut phase = Phase::Newton;
        loop {
            phase = match phase {
                Phase::Newton | Phase::Subproblem => {
                    if iterations >= self.settings.max_iter {
                        return self.finish(BoxQpStatus::MaxIterations, iterations);
                    }
                    if start.elapsed().as_secs_f64() > self.settings.time_limit {
                        return self.finish(BoxQpStatus::TimeLimit, iterations);
                    }
                    iterations += 1;
                    if !self.subproblem() {
                        return self.finish(BoxQpStatus::NumericalError, iterations);
                    }
                    if phase == Phase::Subproblem {
                        Phase::Step
                    } else if !self.newton_update() {
                        return self.finish(BoxQpStatus::Solved, iterations);
                    } else {
                        newton += 1;
                        if newton >= self.settings.newton_iter {
                            Phase::Subproblem
                        } else {
                            Phase::Newton
                        }
                    }
                }
                Phase::Step => {
                    if self.step() {
                        Phase::Multipliers
                    } else {
                        Phase::Subproblem
                    }
                }
                Phase::Multipliers => {
                    if self.release() {
                        Phase::Subproblem
                    } else {
                        return self.finish(BoxQpStatus::Solved, iterations);
                    }
                }
            };
        }
    }

    fn finish(&self, status: BoxQpStatus, iterations: u32) -> BoxQpOutcome {
        let active = (0..self.n).filter(|&i| self.z[i] <= self.lb[i] || self.z[i] >= self.ub[i]).count();
        BoxQpOutcome { status, iterations, objective: self.objective(&self.z), active }
    }

    /// Clamp z into the bounds; coordinates the clamp puts on a bound (or with lb = ub) enter W.
    fn clamp_start(&mut self) {
        for i in 0..self.n {
            let (l, u) = (self.lb[i], self.ub[i]);
            self.bound[i] = if l == u {
                Bound::Equal
            } else if self.z[i] <= l {
                Bound::Lower
            } else if self.z[i] >= u {
                Bound::Upper
            } else {
                Bound::Free
            };
            self.z[i] = match self.bound[i] {
                Bound::Lower | Bound::Equal => l,
                Bound::Upper => u,
                Bound::Free => self.z[i],
            };
        }
    }

    /// y_F = argmin J over the free coordinates with z_W held: H_FF y_F = −(g_F + H_FW z_W).
    /// False when the Cholesky factorization meets a pivot below `pivot_tol`·max diag(H).
    fn subproblem(&mut self) -> bool {
        let n = self.n;
        self.free.clear();
        self.free.extend((0..n).filter(|&i| self.bound[i] == Bound::Free));
        let nf = self.free.len();
        // rhs and H_FF (lower triangle, column-major nf × nf).
        for (a, &i) in self.free.iter().enumerate() {
            let mut r = -self.g[i];
            for k in 0..n {
                if self.bound[k] != Bound::Free {
                    r -= self.h[k * n + i] * self.z[k];
                }
            }
            self.y[a] = r;
            for (b, &j) in self.free.iter().enumerate().skip(a) {
                self.chol[a * nf + b] = self.h[i * n + j];
            }
        }
        let dmax = (0..n).fold(0.0f64, |m, i| m.max(self.h[i * n + i].abs()));
        let tiny = self.settings.pivot_tol * dmax.max(f64::MIN_POSITIVE);
        if !cholesky_in_place(&mut self.chol, nf, tiny) {
            return false;
        }
        cholesky_solve(&self.chol, nf, &mut self.y[..nf]);
        true
    }

    /// Take the longest feasible step towards y_F; true on a full step (z_F = y_F).
    fn step(&mut self) -> bool {
        let mut alpha = 1.0;
        let mut block: Option<(usize, Bound)> = None;
        for (a, &i) in self.free.iter().enumerate() {
            let p = self.y[a] - self.z[i];
            let (dist, side) = if p < 0.0 {
                (self.lb[i] - self.z[i], Bound::Lower)
            } else if p > 0.0 {
                (self.ub[i] - self.z[i], Bound::Upper)
            } else {
                continue;
            };
            let t = (dist / p).max(0.0);
            if t < alpha {
                alpha = t;
                block = Some((i, side));
            }
        }
        for (a, &i) in self.free.iter().enumerate() {
            let zi = if block.is_none() { self.y[a] } else { self.z[i] + alpha * (self.y[a] - self.z[i]) };
            self.z[i] = zi.clamp(self.lb[i], self.ub[i]);
        }
        match block {
            None => true,
            Some((i, side)) => {
                self.bound[i] = side;
                self.z[i] = if side == Bound::Lower { self.lb[i] } else { self.ub[i] };
                false
            }
        }
    }

    /// dual_tol · (1 + ‖g‖∞ + ‖H‖∞ ‖z‖∞): the scale of the multiplier sign tests.
    fn dual_tolerance(&self) -> f64 {
        let n = self.n;
        let (mut gmax, mut hmax, mut zmax) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            gmax = gmax.max(self.g[i].abs());
            zmax = zmax.max(self.z[i].abs());
            hmax = hmax.max(self.h[i * n..(i + 1) * n].iter().map(|v| v.abs()).sum());
        }
        self.settings.dual_tol * (1.0 + gmax + hmax * zmax)
    }

    /// ∇J_i = (H z + g)_i.
    fn gradient(&self, i: usize) -> f64 {
        let n = self.n;
        self.g[i] + self.h[i * n..(i + 1) * n].iter().zip(&self.z).map(|(a, b)| a * b).sum::<f64>()
    }

    /// The primal-dual active-set update after a subproblem: z_F = y_F; a free coordinate past a
    /// bound (by more than primal_tol·(1 + |bound|)) joins W at that bound, a fixed coordinate with a
    /// negative multiplier leaves W. False when nothing changed (then z satisfies the KKT conditions).
    fn newton_update(&mut self) -> bool {
        for (a, &i) in self.free.iter().enumerate() {
            self.z[i] = self.y[a];
        }
        let tol = self.dual_tolerance();
        let ptol = self.settings.primal_tol;
        let mut changed = false;
        // Multipliers first (they use the unclamped z), into y (free now only indexes y_F, already used).
        for i in 0..self.n {
            self.grad[i] = match self.bound[i] {
                Bound::Lower => self.gradient(i),
                Bound::Upper => -self.gradient(i),
                Bound::Free | Bound::Equal => 0.0,
            };
        }
        for i in 0..self.n {
            let (l, u) = (self.lb[i], self.ub[i]);
            match self.bound[i] {
                Bound::Free if self.z[i] < l - ptol * (1.0 + l.abs()) => self.bound[i] = Bound::Lower,
                Bound::Free if self.z[i] > u + ptol * (1.0 + u.abs()) => self.bound[i] = Bound::Upper,
                Bound::Lower | Bound::Upper if self.grad[i] < -tol => self.bound[i] = Bound::Free,
                _ => continue,
            }
            changed = true;
        }
        for i in 0..self.n {
            self.z[i] = match self.bound[i] {
                Bound::Lower | Bound::Equal => self.lb[i],
                Bound::Upper => self.ub[i],
                Bound::Free => self.z[i].clamp(self.lb[i], self.ub[i]),
            };
        }
        changed
    }

    /// Release the fixed coordinate with the most negative multiplier; false when none is negative.
    fn release(&mut self) -> bool {
        let tol = self.dual_tolerance();
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..self.n {
            let sign = match self.bound[i] {
                Bound::Lower => 1.0,
                Bound::Upper => -1.0,
                Bound::Free | Bound::Equal => continue,
            };
            let mult = sign * self.gradient(i);
            if mult < -tol && worst.is_none_or(|(_, m)| mult < m) {
                worst = Some((i, mult));
            }
        }
        match worst {
            Some((i, _)) => {
                self.bound[i] = Bound::Free;
                true
            }
            None => false,
        }
    }
}

/// In-place Cholesky A = L Lᵀ of the lower triangle of the column-major m × m matrix `a` (column c
/// at a[c·m..]); false on a pivot ≤ `tiny` (not numerically positive definite).
fn cholesky_in_place(a: &mut [f64], m: usize, tiny: f64) -> bool {
    for j in 0..m {
        // a_jj −= Σ_{k<j} L_jk²; column j below the diagonal −= Σ_k L_ik L_jk.
        for k in 0..j {
            let ljk = a[k * m + j];
            for i in j..m {
                a[j * m + i] -= a[k * m + i] * ljk;
            }
        }
        let d = a[j * m + j];
        // Also false for a NaN pivot.
        if d.is_nan() || d <= tiny {
            return false;
        }
        let s = d.sqrt();
        for i in j..m {
            a[j * m + i] /= s;
        }
    }
    true
}

/// Solve L Lᵀ x = b in place (b ← x) with the factor of [`cholesky_in_place`].
fn cholesky_solve(l: &[f64], m: usize, b: &mut [f64]) {
    for j in 0..m {
        b[j] /= l[j * m + j];
        let bj = b[j];
        for i in j + 1..m {
            b[i] -= l[j * m + i] * bj;
        }
    }
    for j in (0..m).rev() {
        let mut s = b[j];
        for i in j + 1..m {
            s -= l[j * m + i] * b[i];
        }
        b[j] = s / l[j * m + j];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
    use rand::{Rng, SeedableRng};

    /// A random SPD H = MᵀM + δI (condition up to ~1e4), g and bounds around the unconstrained
    /// minimizer so that roughly half the bounds are active.
    fn random_qp(rng: &mut impl Rng, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let m = nalgebra::DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let h = m.transpose() * &m + nalgebra::DMatrix::identity(n, n) * rng.gen_range(1e-3..1.0);
        let g: Vec<f64> = (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect();
        let zu = h.clone().cholesky().unwrap().solve(&-nalgebra::DVector::from_column_slice(&g));
        let (mut lb, mut ub) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let w = rng.gen_range(0.1..2.0) * (1.0 + zu[i].abs());
            let c = zu[i] + rng.gen_range(-1.0..1.0) * w;
            (lb[i], ub[i]) = (c - 0.5 * w, c + 0.5 * w);
            if rng.gen_bool(0.1) {
                lb[i] = f64::NEG_INFINITY;
            }
        }
        (h.as_slice().to_vec(), g, lb, ub)
    }

    /// Clarabel with tight tolerances on the same QP.
    fn clarabel(h: &[f64], g: &[f64], lb: &[f64], ub: &[f64]) -> (Vec<f64>, f64) {
        let n = g.len();
        let (mut colptr, mut rowval, mut vals) = (vec![0], vec![], vec![]);
        for j in 0..n {
            for i in 0..=j {
                rowval.push(i);
                vals.push(h[j * n + i]);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, vals);
        // Rows for finite bounds only: z ≤ ub and −z ≤ −lb.
        let (mut acol, mut arow, mut aval, mut b) = (vec![0], vec![], vec![], vec![]);
        let mut rows = 0;
        let mut entries: Vec<Vec<(usize, f64)>> = vec![vec![]; n];
        for i in 0..n {
            entries[i].push((rows, 1.0));
            b.push(ub[i]);
            rows += 1;
            if lb[i].is_finite() {
                entries[i].push((rows, -1.0));
                b.push(-lb[i]);
                rows += 1;
            }
        }
        for col in &entries {
            for &(r, v) in col {
                arow.push(r);
                aval.push(v);
            }
            acol.push(arow.len());
        }
        let a = CscMatrix::new(rows, n, acol, arow, aval);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(500)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .build()
            .unwrap();
        let mut s = DefaultSolver::new(&p, g, &a, &b, &[SupportedConeT::NonnegativeConeT(rows)], settings).unwrap();
        s.solve();
        (s.solution.x.clone(), s.solution.obj_val)
    }

    fn load(qp: &mut BoxQp, h: &[f64], g: &[f64], lb: &[f64], ub: &[f64]) {
        qp.h_mut().copy_from_slice(h);
        qp.g_mut().copy_from_slice(g);
        qp.lb_mut().copy_from_slice(lb);
        qp.ub_mut().copy_from_slice(ub);
    }

    /// KKT residual: max over i of |z_i − clamp(z_i − ∇J_i)| (0 exactly at the optimum).
    fn kkt_residual(h: &[f64], g: &[f64], lb: &[f64], ub: &[f64], z: &[f64]) -> f64 {
        let n = g.len();
        (0..n)
            .map(|i| {
                let grad: f64 = g[i] + (0..n).map(|k| h[i * n + k] * z[k]).sum::<f64>();
                (z[i] - (z[i] - grad).clamp(lb[i], ub[i])).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn random_spd_box_qps_match_clarabel_cold_and_warm() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let (mut worst_kkt, mut worst_obj, mut worst_raw, mut active, mut total) = (0.0f64, 0.0f64, 0.0f64, 0, 0);
        for trial in 0..200 {
            let n = [1, 2, 3, 5, 10, 20, 40][trial % 7];
            let (h, g, lb, ub) = random_qp(&mut rng, n);
            let mut qp = BoxQp::new(n, BoxQpSettings { time_limit: 10.0, ..Default::default() }).unwrap();
            load(&mut qp, &h, &g, &lb, &ub);
            let cold = qp.solve();
            assert_eq!(cold.status, BoxQpStatus::Solved, "trial {trial}");
            let z_cold = qp.solution().to_vec();
            // Warm from a random guess: the same optimum (unique, H ≻ 0).
            let guess: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
            qp.warm_start(&guess);
            let warm = qp.solve();
            assert_eq!(warm.status, BoxQpStatus::Solved, "trial {trial} warm");
            let dz = qp.solution().iter().zip(&z_cold).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(dz <= 1e-10, "trial {trial}: warm and cold differ by {dz}");
            let (x, obj) = clarabel(&h, &g, &lb, &ub);
            worst_raw = worst_raw.max(z_cold.iter().zip(&x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
            worst_obj = worst_obj.max((cold.objective - obj).abs() / (1.0 + obj.abs()));
            worst_kkt = worst_kkt.max(kkt_residual(&h, &g, &lb, &ub, &z_cold));
            // Ours is never worse than Clarabel's optimum (to rounding).
            assert!(cold.objective <= obj + 1e-9 * (1.0 + obj.abs()), "trial {trial}: {} > {obj}", cold.objective);
            active += cold.active;
            total += n;
        }
        eprintln!(
            "200 random box QPs: max rel |J − J_clarabel| {worst_obj:.1e}, max |z − z_clarabel| {worst_raw:.1e}, \
             max KKT residual {worst_kkt:.1e}, {active}/{total} bounds active"
        );
        assert!(worst_obj <= 1e-8 && worst_raw <= 1e-8 && worst_kkt <= 1e-9);
        assert!(active * 5 > total && active * 5 < 4 * total, "{active}/{total} active: not a mixed test set");
    }

    #[test]
    fn bad_input_is_invalid_input_and_bad_settings_name_the_field() {
        let mut qp = BoxQp::new(3, BoxQpSettings::default()).unwrap();
        let cases: [fn(&mut BoxQp); 6] = [
            |q| q.lb_mut()[1] = 2.0, // lb > ub
            |q| q.g_mut()[0] = f64::NAN,
            |q| q.h_mut()[4] = f64::INFINITY,
            |q| q.ub_mut()[2] = f64::NAN,
            |q| q.h_mut()[1] = 0.5, // asymmetric
            |q| q.lb_mut()[0] = f64::INFINITY,
        ];
        for (k, f) in cases.iter().enumerate() {
            let mut fresh = BoxQp::new(3, BoxQpSettings::default()).unwrap();
            load(&mut fresh, &[2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0], &[1.0, -1.0, 0.5], &[-1.0; 3], &[1.0; 3]);
            assert_eq!(fresh.solve().status, BoxQpStatus::Solved);
            f(&mut fresh);
            let o = fresh.solve();
            assert_eq!(o.status, BoxQpStatus::InvalidInput, "case {k}");
            assert!(o.objective.is_nan());
        }
        // Not positive definite: a numerical error, not a panic.
        load(&mut qp, &[1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0], &[1.0, 1.0, 1.0], &[-1.0; 3], &[1.0; 3]);
        assert_eq!(qp.solve().status, BoxQpStatus::NumericalError);
        let field = |s: BoxQpSettings| match BoxQp::new(2, s) {
            Err(BoxQpError::InvalidSettings { field, .. }) => field,
            Ok(_) => "accepted",
        };
        let d = BoxQpSettings::default();
        assert_eq!(field(BoxQpSettings { max_iter: 0, ..d }), "max_iter");
        assert_eq!(field(BoxQpSettings { time_limit: f64::NAN, ..d }), "time_limit");
        assert_eq!(field(BoxQpSettings { dual_tol: -1.0, ..d }), "dual_tol");
        assert_eq!(field(BoxQpSettings { newton_iter: 0, ..d }), "newton_iter");
        assert_eq!(field(BoxQpSettings { primal_tol: 1.0, ..d }), "primal_tol");
        assert_eq!(field(BoxQpSettings { pivot_tol: 0.0, ..d }), "pivot_tol");
        assert!(matches!(BoxQp::new(0, d), Err(BoxQpError::InvalidSettings { field: "n", .. })));
        assert!(matches!(BoxQp::new(501, d), Err(BoxQpError::InvalidSettings { field: "n", .. })));
    }

    #[test]
    fn caps_end_the_solve_with_their_status() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let n = 40;
        let (h, g, lb, ub) = random_qp(&mut rng, n);
        let mut qp = BoxQp::new(n, BoxQpSettings { time_limit: 10.0, ..Default::default() }).unwrap();
        load(&mut qp, &h, &g, &lb, &ub);
        let full = qp.solve();
        assert_eq!(full.status, BoxQpStatus::Solved);
        assert!(full.iterations >= 2, "this QP needs {} iterations", full.iterations);
        qp.set_settings(BoxQpSettings { max_iter: full.iterations - 1, time_limit: 10.0, ..Default::default() })
            .unwrap();
        let capped = qp.solve();
        assert_eq!(capped.status, BoxQpStatus::MaxIterations);
        assert_eq!(capped.iterations, full.iterations - 1);
        // The Newton phase capped at one iteration: the primal phase still reaches the same optimum.
        qp.set_settings(BoxQpSettings { newton_iter: 1, time_limit: 10.0, ..Default::default() }).unwrap();
        let primal = qp.solve();
        assert_eq!(primal.status, BoxQpStatus::Solved);
        assert!((primal.objective - full.objective).abs() <= 1e-10 * (1.0 + full.objective.abs()));
        // A time cap far below one Cholesky of a 40 × 40 block: TimeLimit after the first check.
        qp.set_settings(BoxQpSettings { time_limit: 1e-12, ..Default::default() }).unwrap();
        let timed = qp.solve();
        assert_eq!(timed.status, BoxQpStatus::TimeLimit);
    }
}
