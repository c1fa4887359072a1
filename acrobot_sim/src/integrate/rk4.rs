//! Classical fourth-order Runge–Kutta with a fixed step.
//!
//! ```text
//! k1 = f(t, y)
//! k2 = f(t + h/2, y + h/2 k1)
//! k3 = f(t + h/2, y + h/2 k2)
//! k4 = f(t + h, y + h k3)
//! y⁺ = y + h/6 (k1 + 2 k2 + 2 k3 + k4)
//! ```

use nalgebra::SVector;

/// One RK4 step of size `h` from (t, y).
#[inline]
pub fn rk4_step<const N: usize, F>(f: &mut F, t: f64, y: &SVector<f64, N>, h: f64) -> SVector<f64, N>
where
    F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
{
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, &(y + k1 * (0.5 * h)));
    let k3 = f(t + 0.5 * h, &(y + k2 * (0.5 * h)));
    let k4 = f(t + h, &(y + k3 * h));
    y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// `steps` RK4 steps of size `h` from (t0, y0); returns the final state.
pub fn rk4_integrate<const N: usize, F>(
    f: &mut F,
    t0: f64,
    y0: &SVector<f64, N>,
    h: f64,
    steps: usize,
) -> SVector<f64, N>
where
    F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
{
    let mut y = *y0;
    for i in 0..steps {
        y = rk4_step(f, t0 + i as f64 * h, &y, h);
    }
    y
}
