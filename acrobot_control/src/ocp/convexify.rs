//! Sparsity-preserving convexification of the multiple-shooting Lagrangian Hessian
//! (Verschueren, Zanon, Quirynen, Diehl, "A sparsity preserving convexification procedure for
//! indefinite quadratic programs arising in direct optimal control", SIAM J. Optim. 2017).
//!
//! The exact Lagrangian Hessian of the transcription is block diagonal, W = diag(W_0, …,
//! W_{N−1}, 0) with W_k ∈ ℝ^{5×5} over (x_k, u_k), but the blocks are indefinite away from
//! (and often at) the solution. What decides whether the QP step is a minimizer is not W but
//! the *reduced* Hessian on the null space of the linearized dynamics
//! (δx_0 = 0, δx_{k+1} = A_k δx_k + B_k δu_k). A backward Riccati sweep
//!
//! ```text
//! P_N = 0
//! Q_xx = W_xx + AᵀPA,   Q_ux = W_ux + BᵀPA,   Q_uu = W_uu + BᵀPB,   Q'_uu = max(Q_uu, δ)
//! P_k  = Q_xx − Q_uxᵀ Q_ux / Q'_uu
//! ```
//!
//! gives, for every δw on that null space, the telescoping identity
//!
//! ```text
//! Σ_k ½ δw_kᵀ W'_k δw_k = Σ_k ½ Q'_uu (δu_k + K_k δx_k)²,   K_k = Q_ux / Q'_uu,
//! ```
//!
//! where W'_k is W_k with (Q'_uu − Q_uu) added on its input diagonal (zero when the reduced
//! Hessian is already positive definite). The right-hand side is a sum of positive
//! semidefinite rank-one blocks
//!
//! ```text
//! M_k = [ Q_uxᵀQ_ux / Q'_uu   Q_uxᵀ ]
//!       [ Q_ux                Q'_uu ]
//! ```
//!
//! with W's sparsity: a convex QP with Hessian M has the same reduced Hessian as the exact one
//! (so the SQP keeps its fast local convergence). Because the QP's feasible set is affine
//! (δw = δw_p + null-space part), the gradient is corrected to q + (W' − M) δw_p for a
//! particular solution δw_p of the linearized dynamics (δu = 0, defects propagated), and
//! the QP's dynamics multipliers y are mapped back to those of the exact model by
//! Aᵀ(λ − y) = −(W' − M)(δw − δw_p), solved by a backward sweep over the identity blocks.

use nalgebra::{Matrix4, RowVector4, SMatrix, Vector4};

use super::transcription::IntervalJacobian;

pub(crate) type Mat5 = SMatrix<f64, 5, 5>;

/// What [`convexify`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ConvexifyReport {
    /// Stages whose input was decoupled (K_k = 0): at a bound, or Q_uu < floor.
    pub decoupled: usize,
    /// Of those, the stages with Q_uu < floor off the bounds: there the model was changed
    /// (the reduced Hessian is not positive definite on the free inputs).
    pub indefinite: usize,
    /// Largest |entry| of the M blocks.
    pub max_entry: f64,
}

/// Overwrite `m[k]` with the convexified block M_k and `w[k]` with W'_k.
///
/// `terminal_weight` ρ is the Riccati start P_N = ρI: the terminal constraint
/// δx_N = x_goal − x_N enters as the augmented-Lagrangian term ½ρ‖δx_N − t‖², constant on
/// the QP's (terminal-consistent) feasible set, so with it the identity holds on the null
/// space of all equality rows. On a stage with Q_uu < `floor` the input is decoupled instead
/// of minimized over (K_k = 0, P_k = Q_xx, M_k = diag(0, β) with β = max(|Q_uu|, floor)); W'_k
/// then differs from W_k only in terms that carry δu_k, so the model is unchanged for steps
/// that keep such an input fixed and convexified otherwise. Inputs `at_bound` are decoupled
/// the same way: the reduced Hessian that matters is the one on the null space of the active
/// constraints, where those inputs do not move.
pub(crate) fn convexify(
    w: &mut [Mat5],
    g: &[IntervalJacobian],
    at_bound: &[bool],
    floor: f64,
    terminal_weight: f64,
    m: &mut [Mat5],
) -> ConvexifyReport {
    let mut p = Matrix4::<f64>::identity() * terminal_weight;
    let mut report = ConvexifyReport::default();
    for k in (0..w.len()).rev() {
        let a: Matrix4<f64> = g[k].fixed_view::<4, 4>(0, 0).into_owned();
        let b: Vector4<f64> = g[k].fixed_view::<4, 1>(0, 4).into_owned();
        let wk = &mut w[k];
        let pa = p * a;
        let pb = p * b;
        let qxx = wk.fixed_view::<4, 4>(0, 0) + a.transpose() * pa;
        let qux: RowVector4<f64> = wk.fixed_view::<1, 4>(4, 0) + b.transpose() * pa;
        let quu = wk[(4, 4)] + b.dot(&pb);
        let mk = &mut m[k];
        let pk = if quu.is_finite() && quu >= floor && !at_bound[k] {
            let outer = qux.transpose() * qux / quu;
            mk.fixed_view_mut::<4, 4>(0, 0).copy_from(&outer);
            mk.fixed_view_mut::<1, 4>(4, 0).copy_from(&qux);
            mk.fixed_view_mut::<4, 1>(0, 4).copy_from(&qux.transpose());
            mk[(4, 4)] = quu;
            qxx - outer
        } else {
            report.decoupled += 1;
            if !at_bound[k] {
                report.indefinite += 1;
            }
            let beta = if quu.is_finite() { quu.abs().max(floor) } else { floor };
            mk.fill(0.0);
            mk[(4, 4)] = beta;
            // W' = W − [0 Q_uxᵀ; Q_ux (Q_uu − β)]: the identity then holds with K = 0.
            for j in 0..4 {
                wk[(4, j)] -= qux[j];
                wk[(j, 4)] -= qux[j];
            }
            wk[(4, 4)] += beta - quu;
            qxx.into_owned()
        };
        report.max_entry = report.max_entry.max(mk.abs().max());
        p = (pk + pk.transpose()) * 0.5;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SVector;

    fn pseudo_random(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Quadratic form of a block-diagonal matrix over a trajectory of (δx_k, δu_k).
    fn form(blocks: &[Mat5], dx: &[Vector4<f64>], du: &[f64]) -> f64 {
        blocks
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let v = SVector::<f64, 5>::new(dx[k][0], dx[k][1], dx[k][2], dx[k][3], du[k]);
                0.5 * v.dot(&(b * v))
            })
            .sum()
    }

    /// Random blocks and Jacobians; the input curvature is large enough that Q_uu stays > 0.
    fn random_problem(n: usize, seed: &mut u64) -> (Vec<Mat5>, Vec<IntervalJacobian>) {
        let mut w = vec![Mat5::zeros(); n];
        let mut g = vec![IntervalJacobian::zeros(); n];
        for k in 0..n {
            let r = Mat5::from_fn(|_, _| pseudo_random(seed));
            w[k] = (r + r.transpose()) * 0.5;
            w[k][(4, 4)] = 50.0;
            g[k] = IntervalJacobian::from_fn(|i, j| if i == j { 1.0 } else { 0.0 } + 0.1 * pseudo_random(seed));
        }
        (w, g)
    }

    /// A trajectory of the homogeneous linearized dynamics (δx_0 = 0); inputs in `fixed` are 0.
    fn null_space_direction(g: &[IntervalJacobian], fixed: &[bool], seed: &mut u64) -> (Vec<Vector4<f64>>, Vec<f64>) {
        let n = g.len();
        let du: Vec<f64> = (0..n).map(|k| if fixed[k] { 0.0 } else { pseudo_random(seed) }).collect();
        let mut dx = vec![Vector4::zeros(); n + 1];
        for k in 0..n {
            dx[k + 1] = g[k].fixed_view::<4, 4>(0, 0) * dx[k] + g[k].fixed_view::<4, 1>(0, 4) * du[k];
        }
        (dx, du)
    }

    fn assert_psd(m: &[Mat5]) {
        for mk in m {
            let e = mk.symmetric_eigen().eigenvalues;
            assert!(e.iter().all(|v| *v > -1e-9 * mk.norm()), "block not PSD: {e}");
        }
    }

    #[test]
    fn convexified_blocks_are_psd_and_keep_the_reduced_hessian() {
        let n = 12;
        let mut seed = 7u64;
        let (mut w, g) = random_problem(n, &mut seed);
        let w0 = w.clone();
        let mut m = vec![Mat5::zeros(); n];
        let rho = 3.0;
        assert_eq!(convexify(&mut w, &g, &[false; 12], 1e-8, rho, &mut m).decoupled, 0);
        assert_eq!(w, w0, "no modification needed, W' = W");
        assert_psd(&m);
        for _ in 0..20 {
            let (dx, du) = null_space_direction(&g, &[false; 12], &mut seed);
            // Σ ½ wᵀW w + ½ρ‖δx_N‖² = Σ ½ wᵀM w on the null space.
            let fw = form(&w, &dx, &du) + 0.5 * rho * dx[n].norm_squared();
            let fm = form(&m, &dx, &du);
            assert!((fw - fm).abs() <= 1e-9 * fw.abs().max(1.0), "reduced forms differ: {fw} vs {fm}");
        }
    }

    #[test]
    fn inputs_at_bounds_are_decoupled_without_changing_the_active_set_model() {
        let n = 10;
        let mut seed = 11u64;
        let (mut w, g) = random_problem(n, &mut seed);
        let w0 = w.clone();
        let fixed: Vec<bool> = (0..n).map(|k| k % 3 == 1).collect();
        let mut m = vec![Mat5::zeros(); n];
        assert_eq!(convexify(&mut w, &g, &fixed, 1e-8, 0.0, &mut m).decoupled, fixed.iter().filter(|f| **f).count());
        assert_psd(&m);
        for _ in 0..20 {
            // With the fixed inputs held (δu_k = 0), W' and W agree, and so do W and M.
            let (dx, du) = null_space_direction(&g, &fixed, &mut seed);
            let (f0, fw, fm) = (form(&w0, &dx, &du), form(&w, &dx, &du), form(&m, &dx, &du));
            assert!((f0 - fw).abs() <= 1e-9 * f0.abs().max(1.0), "W' changed the model on du = 0: {f0} vs {fw}");
            assert!((fw - fm).abs() <= 1e-9 * fw.abs().max(1.0), "reduced forms differ: {fw} vs {fm}");
        }
    }

    #[test]
    fn negative_reduced_curvature_is_decoupled_and_mirrored() {
        let mut w = vec![Mat5::zeros(); 3];
        for wk in w.iter_mut() {
            wk[(4, 4)] = -1.0;
        }
        let g = vec![IntervalJacobian::from_fn(|i, j| if i == j { 1.0 } else { 0.0 }); 3];
        let mut m = vec![Mat5::zeros(); 3];
        assert_eq!(convexify(&mut w, &g, &[false; 3], 0.5, 0.0, &mut m).decoupled, 3);
        // β = max(|Q_uu|, floor) = 1 on every stage (P stays 0: B = 0).
        assert!(w.iter().all(|wk| (wk[(4, 4)] - 1.0).abs() < 1e-15));
        assert!(m.iter().all(|mk| (mk[(4, 4)] - 1.0).abs() < 1e-15));
    }
}
