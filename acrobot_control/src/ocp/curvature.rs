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
use nalgebra::{Matrix4, SMatrix, Vector4};

use super::transcription::IntervalJacobian;

type Mat5 = SMatrix<f64, 5, 5>;

/// What the backward sweep needs of one stage: its input sensitivity, A and the curvature data.
#[derive(Clone, Copy, Default)]
struct StageRecord {
    s: IntervalJacobian,
    a: Matrix4<f64>,
    curv: Curvature,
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

    /// F(x, u) and its Jacobian G = [∂F/∂x, ∂F/∂u] (bit-identical to
    /// [`super::transcription::interval_map_jac`]) of interval `k`, recording its stages.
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
            let (kv, a, b, curv) = dynamics_derivatives_fast(p, y, u);
            let mut dk = a * s;
            for i in 0..4 {
                dk[(i, 4)] += b[i];
            }
            stages[idx] = StageRecord { s: *s, a, curv };
            (kv, dk)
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
            let q = rec.curv.weighted_hessian(nu);
            let mut st = Mat5::zeros();
            st.fixed_view_mut::<4, 5>(0, 0).copy_from(&rec.s);
            st[(4, 4)] = 1.0;
            *hess += st.transpose() * (q * st);
        };
        for m in (0..substeps).rev() {
            let r = &stages[4 * m..4 * m + 4];
            let out = ybar;
            let nu4 = out * (hs / 6.0);
            let t4 = r[3].a.transpose() * nu4;
            let nu3 = out * (hs / 3.0) + t4 * hs;
            let t3 = r[2].a.transpose() * nu3;
            let nu2 = out * (hs / 3.0) + t3 * (0.5 * hs);
            let t2 = r[1].a.transpose() * nu2;
            let nu1 = out * (hs / 6.0) + t2 * (0.5 * hs);
            let t1 = r[0].a.transpose() * nu1;
            ybar = out + t1 + t2 + t3 + t4;
            for (rec, nu) in r.iter().zip([nu1, nu2, nu3, nu4]) {
                add(&mut hess, rec, &nu);
            }
        }
        // Exactly symmetric (the sum of symmetric products is, up to rounding).
        (hess + hess.transpose()) * 0.5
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
            assert_eq!(g, gr, "G differs from interval_map_jac");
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
