//! Exact second derivatives of the RK4 interval map: the constraint curvature
//! W_k = ∇²_{(x_k,u_k)} λ_kᵀF(x_k, u_k) of the SQP's Lagrangian Hessian, by forward-over-reverse
//! differentiation (one forward sweep, one backward sweep) instead of forward differences of the
//! Jacobian (five more Jacobian sweeps).
//!
//! F = RK4^M is a composition of linear maps and the stage evaluations k_i = f(Y_i, u). For any
//! composition whose nonlinear nodes are φ_i, the Hessian of a linear functional λᵀ(output) is
//!
//! ```text
//! ∇²_w λᵀF = Σ_i S̃_iᵀ ∇²_{(y,u)}(ν_iᵀ f)(Y_i, u) S̃_i,     S̃_i = ∂(Y_i, u)/∂w = [S_i; e_5ᵀ]
//! ```
//!
//! (the linear nodes have no curvature), with ν_i = ∂(λᵀF)/∂k_i the adjoint of stage i's output
//! and S_i the forward sensitivity of its input (the same S_i as [`super::transcription`]'s
//! Jacobian sweep). For one substep y⁺ = y + h_s/6 (k_1 + 2k_2 + 2k_3 + k_4), Y_1 = y,
//! Y_2 = y + h_s/2 k_1, Y_3 = y + h_s/2 k_2, Y_4 = y + h_s k_3, the backward sweep from the
//! output adjoint ȳ⁺ is
//!
//! ```text
//! ν_4 = h_s/6 ȳ⁺,   ν_3 = h_s/3 ȳ⁺ + h_s A_4ᵀν_4,   ν_2 = h_s/3 ȳ⁺ + h_s/2 A_3ᵀν_3,
//! ν_1 = h_s/6 ȳ⁺ + h_s/2 A_2ᵀν_2,   ȳ = ȳ⁺ + Σ_i A_iᵀν_i,
//! ```
//!
//! starting from ȳ = λ at the interval's end, with A_i = ∂f/∂x(Y_i, u). The stage Hessians
//! ∇²(νᵀf) are [`acrobot_sim::model::Curvature::weighted_hessian`] (analytic, from the same
//! trigonometry as f, A, B). Cost: one Jacobian sweep plus per stage a 5×5 Hessian and two 5×5
//! products; the forward differences cost five Jacobian sweeps.

use acrobot_sim::model::{dynamics_derivatives_fast, Curvature, State};
use acrobot_sim::AcrobotParams;
use nalgebra::{SMatrix, Vector4};

use super::transcription::IntervalJacobian;

type Mat5 = SMatrix<f64, 5, 5>;

/// What the backward sweep needs of one stage: its input sensitivity and the curvature data
/// (which holds A's informative rows, [`Curvature::acceleration_rows`]).
#[derive(Clone, Copy, Default)]
struct StageRecord {
    s: IntervalJacobian,
    curv: Curvature,
}

/// [A B] S̃ for S̃ = [S; e₅ᵀ] with A = [[0 0 1 0], [0 0 0 1], r₀[..4], r₁[..4]], B = [0, 0, r₀[4],
/// r₁[4]] (r the acceleration rows): rows 0, 1 are S's rows 2, 3; rows 2, 3 are r S̃.
#[inline(always)]
fn apply_ab(rows: &[[f64; 5]; 2], s: &IntervalJacobian) -> IntervalJacobian {
    let mut dk = IntervalJacobian::zeros();
    for c in 0..5 {
        dk[(0, c)] = s[(2, c)];
        dk[(1, c)] = s[(3, c)];
        for (i, r) in rows.iter().enumerate() {
            dk[(2 + i, c)] = r[0] * s[(0, c)] + r[1] * s[(1, c)] + r[2] * s[(2, c)] + r[3] * s[(3, c)];
        }
    }
    dk[(2, 4)] += rows[0][4];
    dk[(3, 4)] += rows[1][4];
    dk
}

/// Aᵀν for the A of [`apply_ab`]: ν₂ r₀ + ν₃ r₁ (first four entries) + [0, 0, ν₀, ν₁].
#[inline(always)]
fn a_transpose(rows: &[[f64; 5]; 2], nu: &Vector4<f64>) -> Vector4<f64> {
    let (r0, r1) = (&rows[0], &rows[1]);
    Vector4::new(
        nu[2] * r0[0] + nu[3] * r1[0],
        nu[2] * r0[1] + nu[3] * r1[1],
        nu[2] * r0[2] + nu[3] * r1[2] + nu[0],
        nu[2] * r0[3] + nu[3] * r1[3] + nu[1],
    )
}

/// hess += S̃ᵀ Q S̃ for S̃ = [S; e₅ᵀ] and symmetric Q, upper triangle only: with T = Q S̃
/// (T[:, j] = Q[:, ..4] S[:, j] + Q[:, 4] [j = 4]), (S̃ᵀT)[i, j] = Σ_r S[r, i] T[r, j] + [i = 4] T[4, j].
#[inline(always)]
fn add_congruence_upper(hess: &mut Mat5, q: &Mat5, s: &IntervalJacobian) {
    let mut t = Mat5::zeros();
    for j in 0..5 {
        for r in 0..5 {
            let mut v = q[(r, 0)] * s[(0, j)] + q[(r, 1)] * s[(1, j)] + q[(r, 2)] * s[(2, j)] + q[(r, 3)] * s[(3, j)];
            if j == 4 {
                v += q[(r, 4)];
            }
            t[(r, j)] = v;
        }
    }
    for j in 0..5 {
        for i in 0..=j {
            let mut v = s[(0, i)] * t[(0, j)] + s[(1, i)] * t[(1, j)] + s[(2, i)] * t[(2, j)] + s[(3, i)] * t[(3, j)];
            if i == 4 {
                v += t[(4, j)];
            }
            hess[(i, j)] += v;
        }
    }
}

/// The stage records of every interval of one linearization point (no allocation per call):
/// [`IntervalCurvature::forward`] is the Jacobian sweep of interval k that also records its
/// stages, [`IntervalCurvature::hessian`] the backward sweep for any multiplier afterwards, so
/// the SQP's Jacobian evaluation at an accepted point already does the forward half of every
/// later Hessian at that point.
pub struct IntervalCurvature {
    substeps: usize,
    stages: Vec<StageRecord>,
}

impl IntervalCurvature {
    /// Records for `intervals` intervals of `substeps` RK4 substeps.
    pub fn new(intervals: usize, substeps: usize) -> Self {
        Self { substeps, stages: vec![StageRecord::default(); 4 * substeps * intervals.max(1)] }
    }

    /// Whether these records are the size [`IntervalCurvature::new`] gives for the arguments.
    pub fn fits(&self, intervals: usize, substeps: usize) -> bool {
        self.substeps == substeps && self.stages.len() == 4 * substeps * intervals.max(1)
    }

    /// No records (a placeholder that allocates nothing).
    pub fn empty() -> Self {
        Self { substeps: 0, stages: Vec::new() }
    }

    /// Whether this is [`IntervalCurvature::empty`].
    pub fn is_empty(&self) -> bool {
        self.stages.is_empty()
    }

    /// F(x, u) and its Jacobian G = [∂F/∂x, ∂F/∂u] (equal to
    /// [`super::transcription::interval_map_jac`] to rounding: the same products without A's
    /// zero entries) of interval `k`, recording its stages.
    pub fn forward(&mut self, k: usize, p: &AcrobotParams, x: &State, u: f64, h: f64) -> (State, IntervalJacobian) {
        let substeps = self.substeps;
        let hs = h / substeps as f64;
        let mut y = *x;
        let mut s = IntervalJacobian::zeros();
        for i in 0..4 {
            s[(i, i)] = 1.0;
        }
        let stages = &mut self.stages[4 * substeps * k..4 * substeps * (k + 1)];
        let mut stage = |idx: usize, y: &State, s: &IntervalJacobian| -> (State, IntervalJacobian) {
            let rec = &mut stages[idx];
            let kv;
            (kv, _, _, rec.curv) = dynamics_derivatives_fast(p, y, u);
            rec.s = *s;
            (kv, apply_ab(rec.curv.acceleration_rows(), s))
        };
        for m in 0..substeps {
            let base = 4 * m;
            let (k1, d1) = stage(base, &y, &s);
            let (k2, d2) = stage(base + 1, &(y + k1 * (0.5 * hs)), &(s + d1 * (0.5 * hs)));
            let (k3, d3) = stage(base + 2, &(y + k2 * (0.5 * hs)), &(s + d2 * (0.5 * hs)));
            let (k4, d4) = stage(base + 3, &(y + k3 * hs), &(s + d3 * hs));
            y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
            s += (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (hs / 6.0);
        }
        (y, s)
    }

    /// ∇²_{(x,u)} λᵀF of interval `k` (symmetric 5×5) at the point of its last
    /// [`IntervalCurvature::forward`]: the backward sweep of the module docs.
    pub fn hessian(&self, k: usize, h: f64, lam: &Vector4<f64>) -> Mat5 {
        let substeps = self.substeps;
        let hs = h / substeps as f64;
        let stages = &self.stages[4 * substeps * k..4 * substeps * (k + 1)];
        let mut hess = Mat5::zeros();
        let mut ybar = *lam;
        let add = |hess: &mut Mat5, rec: &StageRecord, nu: &Vector4<f64>| {
            add_congruence_upper(hess, &rec.curv.weighted_hessian(nu), &rec.s);
        };
        for m in (0..substeps).rev() {
            let r = &stages[4 * m..4 * m + 4];
            let out = ybar;
            let nu4 = out * (hs / 6.0);
            let t4 = a_transpose(r[3].curv.acceleration_rows(), &nu4);
            let nu3 = out * (hs / 3.0) + t4 * hs;
            let t3 = a_transpose(r[2].curv.acceleration_rows(), &nu3);
            let nu2 = out * (hs / 3.0) + t3 * (0.5 * hs);
            let t2 = a_transpose(r[1].curv.acceleration_rows(), &nu2);
            let nu1 = out * (hs / 6.0) + t2 * (0.5 * hs);
            let t1 = a_transpose(r[0].curv.acceleration_rows(), &nu1);
            ybar = out + t1 + t2 + t3 + t4;
            for (rec, nu) in r.iter().zip([nu1, nu2, nu3, nu4]) {
                add(&mut hess, rec, &nu);
            }
        }
        // The upper triangle was accumulated: mirror it (exactly symmetric).
        for j in 0..5 {
            for i in 0..j {
                hess[(j, i)] = hess[(i, j)];
            }
        }
        hess
    }
}

#[cfg(test)]
mod tests {
    use super::super::transcription::interval_map_jac;
    use super::*;

    /// The exact curvature against central differences of the analytic Jacobian (step 1e-6
    /// relative), at random states, inputs and multipliers, with and without friction.
    #[test]
    fn curvature_matches_differences_of_the_jacobian() {
        let mut seed = 0x1234_5678_u64;
        let mut rnd = |lo: f64, hi: f64| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
        };
        let mut ws = IntervalCurvature::new(1, 4);
        let mut worst = 0.0_f64;
        for case in 0..300 {
            let mut p = AcrobotParams::default();
            if case % 3 == 1 {
                (p.b1, p.b2, p.cf1, p.cf2) = (0.1, 0.05, 0.2, 0.1);
            }
            let x = State::new(rnd(-4.0, 4.0), rnd(-4.0, 4.0), rnd(-8.0, 8.0), rnd(-8.0, 8.0));
            let u = rnd(-5.0, 5.0);
            let lam = Vector4::new(rnd(-20.0, 20.0), rnd(-20.0, 20.0), rnd(-5.0, 5.0), rnd(-5.0, 5.0));
            let h = if case % 2 == 0 { 0.05 } else { 0.25 };
            let m = 4;
            let (f, g) = ws.forward(0, &p, &x, u, h);
            let hess = ws.hessian(0, h, &lam);
            let (fr, gr) = interval_map_jac(&p, &x, u, h, m);
            assert_eq!(f, fr, "F differs from interval_map_jac");
            // G: the same sums without A's structural zeros (and in another order): rounding.
            let eg = (g - gr).amax() / gr.amax();
            assert!(eg <= 1e-14, "G differs from interval_map_jac by {eg:e}");
            let mut fd = Mat5::zeros();
            for j in 0..5 {
                let w = if j < 4 { x[j] } else { u };
                let eps = 1e-6 * (1.0 + w.abs());
                let ((xp, up), (xm, um)) = acrobot_sim::model::central_pair(&x, u, j, eps);
                let col = (interval_map_jac(&p, &xp, up, h, m).1.transpose() * lam
                    - interval_map_jac(&p, &xm, um, h, m).1.transpose() * lam)
                    / (2.0 * eps);
                fd.set_column(j, &col);
            }
            let rel = (hess - fd).amax() / fd.amax().max(1e-3);
            assert!(rel <= 1e-5, "case {case}: x = {x:?}, u = {u}: rel {rel:e}\n{hess}\nvs\n{fd}");
            assert_eq!(hess, hess.transpose());
            worst = worst.max(rel);
        }
        eprintln!("worst normwise relative difference of the interval curvature: {worst:e}");
    }
}
