//! Run metrics shared by the CLI, the report and the bag analysis.

use crate::model::{wrap_angle, State};

/// The course's capture region around upright: |wrap(θ1 − π)| < th1, |wrap(θ2)| < th2,
/// |ω1| < w1, |ω2| < w2 (defaults 0.25, 0.5, 1, 1).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UprightRegion {
    pub th1: f64,
    pub th2: f64,
    pub w1: f64,
    pub w2: f64,
}

impl Default for UprightRegion {
    fn default() -> Self {
        Self { th1: 0.25, th2: 0.5, w1: 1.0, w2: 1.0 }
    }
}

impl UprightRegion {
    /// The course's `in_upright_region(x)`.
    pub fn contains(&self, x: &State) -> bool {
        let e1 = wrap_angle(x[0] - std::f64::consts::PI);
        let e2 = wrap_angle(x[1]);
        e1.abs() < self.th1 && e2.abs() < self.th2 && x[2].abs() < self.w1 && x[3].abs() < self.w2
    }

    /// The region scaled by `s` in every direction.
    pub fn scaled(&self, s: f64) -> Self {
        Self { th1: self.th1 * s, th2: self.th2 * s, w1: self.w1 * s, w2: self.w2 * s }
    }
}

/// Deviation of x from a target, with angles wrapped (θ1, θ2 components).
pub fn state_error(x: &State, target: &State) -> State {
    State::new(wrap_angle(x[0] - target[0]), wrap_angle(x[1] - target[1]), x[2] - target[2], x[3] - target[3])
}

/// 2 % settling time of one signal toward `target`: the first time after which
/// |y − target| stays within 2 % of the signal's peak deviation max|y − target|
/// (the peak, not the initial value, so velocities that start at zero get a
/// meaningful band). Returns 0 if the signal never deviates, `None` when it is
/// outside the band at the end of the record (not settled).
pub fn settling_time(t: &[f64], y: &[f64], target: f64) -> Option<f64> {
    let n = t.len().min(y.len());
    if n == 0 {
        return None;
    }
    let peak = y[..n].iter().fold(0.0_f64, |m, v| m.max((v - target).abs()));
    let band = 0.02 * peak;
    if peak == 0.0 {
        return Some(0.0);
    }
    if (y[n - 1] - target).abs() > band {
        return None;
    }
    let last_out = (0..n).rev().find(|&k| (y[k] - target).abs() > band);
    Some(match last_out {
        None => 0.0,
        Some(k) if k + 1 < n => t[k + 1],
        Some(k) => t[k],
    })
}

/// 2 % settling time of every state component toward `target` (angles wrapped).
pub fn settling_times(t: &[f64], x: &[State], target: &State) -> [Option<f64>; 4] {
    let mut out = [None; 4];
    for (i, o) in out.iter_mut().enumerate() {
        let y: Vec<f64> = x.iter().map(|xk| state_error(xk, target)[i]).collect();
        *o = settling_time(t, &y, 0.0);
    }
    out
}
