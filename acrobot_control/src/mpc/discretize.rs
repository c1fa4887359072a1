//! Exact zero-order-hold discretization of ė = A e + B du over one period h.
//!
//! With du held constant on [0, h], the exact solution is e(h) = A_d e(0) + B_d du where
//!
//! ```text
//! exp( [A  B] h ) = [A_d  B_d]        A_d = e^{A h},  B_d = ∫₀ʰ e^{A s} ds B
//!      [0  0]       [ 0    1 ]
//! ```
//!
//! (the augmented-matrix identity). nalgebra's `exp` (scaling and squaring with
//! a Padé approximant) works on the stack for this fixed 5×5 size.

use nalgebra::{Matrix4, Matrix5, Vector4};

/// (A_d, B_d) of the zero-order-hold discretization of (A, B) over `h`.
pub fn zoh(a: &Matrix4<f64>, b: &Vector4<f64>, h: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let mut m = Matrix5::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a * h));
    m.fixed_view_mut::<4, 1>(0, 4).copy_from(&(b * h));
    let e = m.exp();
    (e.fixed_view::<4, 4>(0, 0).into_owned(), e.fixed_view::<4, 1>(0, 4).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_sim::integrate::rk4_integrate;
    use nalgebra::Vector5;

    #[test]
    fn zoh_matches_a_fine_integration_of_the_linear_system() {
        let p = acrobot_sim::AcrobotParams::default();
        let (a, b) = acrobot_sim::model::jacobians(&p, &acrobot_sim::State::new(2.0, 0.4, 1.0, -2.0), 1.5);
        let h = 0.05;
        let (ad, bd) = zoh(&a, &b, h);
        let e0 = Vector4::new(0.1, -0.2, 0.3, 0.05);
        let du = 0.7;
        let y0 = Vector5::new(e0[0], e0[1], e0[2], e0[3], du);
        let y = rk4_integrate(
            &mut |_t, y: &Vector5<f64>| {
                let e = Vector4::new(y[0], y[1], y[2], y[3]);
                let d = a * e + b * y[4];
                Vector5::new(d[0], d[1], d[2], d[3], 0.0)
            },
            0.0,
            &y0,
            h / 200.0,
            200,
        );
        let exact = ad * e0 + bd * du;
        for i in 0..4 {
            assert!((exact[i] - y[i]).abs() < 1e-10, "component {i}: {} vs {}", exact[i], y[i]);
        }
    }
}
