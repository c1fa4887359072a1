//! Continuous-time interpolants x_ref(t), u_ref(t) of a saved
//! [`ReferenceTrajectory`] (course Task 3.2, step 1).
//!
//! **Input.** Honours the file's hold kind:
//! * `zoh`: u_ref(t) = u_k on [t_k, t_{k+1});
//! * `foh`: u_ref(t) = u_k + (u_{k+1} − u_k)(t − t_k)/(t_{k+1} − t_k).
//!
//! **State.** Two interpolants ([`StateInterp`]):
//! * `Flow` (default): the model's own flow from the left knot with the file's input,
//!   x_ref(t) = Φ(t; t_k, x_k, u_ref), integrated by RK4 with steps of at most
//!   (t_{k+1} − t_k)/16. It is exact up to the integration error (≈1e-10 here), so
//!   the tracker's error e = x − x_ref(t) has no interpolation bias between knots.
//!   Cost: ≤ 16 RK4 steps per evaluation, no allocation.
//! * `Hermite`: cubic Hermite on every knot interval with the knot slopes from the
//!   model, ẋ = f(x, u) with the input that acts on that interval. With
//!   s = (t − t_k)/h, h = t_{k+1} − t_k:
//!
//! ```text
//! x(t) = h00(s) x_k + h10(s) h f_k + h01(s) x_{k+1} + h11(s) h f_{k+1}
//! h00 = 2s³ − 3s² + 1, h10 = s³ − 2s² + s, h01 = −2s³ + 3s², h11 = s³ − s²
//! ```
//!
//!   O(h⁴) accurate and cheaper, but on the T = 5 s, N = 100 swing-up its error
//!   between knots reaches 2e-4 (median 1.5e-6) against a scipy integration — a bias
//!   of the same order as the tracking errors we care about, hence not the default.
//!
//! **Outside the grid.** Before t_0 the first knot is held; after t_N the goal
//! x_N is held with the input that keeps it at rest, the equilibrium input
//! u* = m2 lc2 g sin(θ1 + θ2) of [`crate::linearize::equilibrium`] (0 at upright).
//!
//! All slopes are precomputed at construction; evaluation does not allocate.

use acrobot_sim::integrate::rk4_integrate;
use acrobot_sim::model::{dynamics, State};
use acrobot_sim::AcrobotParams;

use crate::linearize::equilibrium;
use crate::trajectory::{Hold, ReferenceTrajectory, TrajectoryError};

/// How x_ref(t) is evaluated between knots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateInterp {
    /// The model's flow from the left knot (RK4, ≤ h/16 steps).
    #[default]
    Flow,
    /// Cubic Hermite with model slopes.
    Hermite,
}

/// Interpolants of a reference trajectory.
#[derive(Clone, Debug)]
pub struct Reference {
    interp: StateInterp,
    t: Vec<f64>,
    x: Vec<State>,
    u: Vec<f64>,
    hold: Hold,
    /// Slopes at the left / right end of every interval (model f with that interval's input).
    slope_left: Vec<State>,
    slope_right: Vec<State>,
    goal: State,
    u_goal: f64,
    params: AcrobotParams,
}

impl Reference {
    /// Build the interpolants; the trajectory is validated first.
    pub fn new(traj: &ReferenceTrajectory) -> Result<Self, TrajectoryError> {
        traj.validate()?;
        let p = traj.params;
        let t = traj.t.clone();
        let x: Vec<State> = traj.x.iter().map(|v| State::new(v[0], v[1], v[2], v[3])).collect();
        let n = t.len() - 1;
        let mut slope_left = Vec::with_capacity(n);
        let mut slope_right = Vec::with_capacity(n);
        for k in 0..n {
            let (ul, ur) = match traj.hold {
                Hold::Zoh => (traj.u[k], traj.u[k]),
                Hold::Foh => (traj.u[k], traj.u[k + 1]),
            };
            slope_left.push(dynamics(&p, &x[k], ul));
            slope_right.push(dynamics(&p, &x[k + 1], ur));
        }
        if slope_left.iter().chain(&slope_right).any(|s| s.iter().any(|v| !v.is_finite())) {
            return Err(TrajectoryError::Invalid("model slopes along the reference are not finite".into()));
        }
        let goal = x[n];
        let u_goal = equilibrium(&p, goal[0], goal[1]).u;
        Ok(Self {
            interp: StateInterp::Flow,
            t,
            x,
            u: traj.u.clone(),
            hold: traj.hold,
            slope_left,
            slope_right,
            goal,
            u_goal,
            params: p,
        })
    }

    /// The same reference with another state interpolant.
    pub fn with_interp(mut self, interp: StateInterp) -> Self {
        self.interp = interp;
        self
    }
    pub fn interp(&self) -> StateInterp {
        self.interp
    }

    /// The model parameters the reference was computed for.
    pub fn params(&self) -> &AcrobotParams {
        &self.params
    }
    pub fn t_start(&self) -> f64 {
        self.t[0]
    }
    pub fn t_end(&self) -> f64 {
        self.t[self.t.len() - 1]
    }
    /// The held goal state x_N.
    pub fn goal(&self) -> State {
        self.goal
    }
    /// The input that holds the goal at rest.
    pub fn goal_input(&self) -> f64 {
        self.u_goal
    }
    pub fn hold(&self) -> Hold {
        self.hold
    }
    /// Knot times.
    pub fn knots(&self) -> &[f64] {
        &self.t
    }

    /// Index k of the interval [t_k, t_{k+1}) containing t (t inside the grid).
    #[inline]
    fn interval(&self, t: f64) -> usize {
        let n = self.t.len() - 1;
        // partition_point: number of knots <= t.
        let idx = self.t.partition_point(|&tk| tk <= t);
        idx.saturating_sub(1).min(n - 1)
    }

    /// x_ref(t). Non-finite t gives the goal.
    pub fn x(&self, t: f64) -> State {
        if !t.is_finite() || t >= self.t_end() {
            return self.goal;
        }
        if t <= self.t_start() {
            return self.x[0];
        }
        self.x_on_interval(self.interval(t), t)
    }

    /// Number of knot intervals N.
    pub fn intervals(&self) -> usize {
        self.t.len() - 1
    }

    /// x_ref(t) on knot interval k (clamped to 0..N−1), t clamped to [t_k, t_{k+1}]:
    /// the one-sided values at the ends, so x_on_interval(k, t_{k+1}) is the flow's left
    /// limit at the next knot (not the knot x_{k+1}, which may differ by the reference's
    /// defect). Inside the interval it equals [`Reference::x`].
    pub fn x_on_interval(&self, k: usize, t: f64) -> State {
        let k = k.min(self.t.len() - 2);
        let (tk, h) = (self.t[k], self.t[k + 1] - self.t[k]);
        let t = if t.is_finite() { t.clamp(tk, self.t[k + 1]) } else { tk };
        if self.interp == StateInterp::Flow {
            let span = t - tk;
            if span <= 0.0 {
                return self.x[k];
            }
            let steps = ((span / (h / 16.0)).ceil() as usize).max(1);
            let dt = span / steps as f64;
            let p = self.params;
            let mut f = |tau, y: &State| dynamics(&p, y, self.u_on_interval(k, tau));
            return rk4_integrate(&mut f, tk, &self.x[k], dt, steps);
        }
        let s = (t - tk) / h;
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        self.x[k] * h00 + self.slope_left[k] * (h10 * h) + self.x[k + 1] * h01 + self.slope_right[k] * (h11 * h)
    }

    /// u_ref(t) on knot interval k (clamped to 0..N−1), t clamped to [t_k, t_{k+1}]:
    /// u_k under `zoh` (also at t_{k+1}), the linear segment under `foh`.
    pub fn u_on_interval(&self, k: usize, t: f64) -> f64 {
        let k = k.min(self.t.len() - 2);
        match self.hold {
            Hold::Zoh => self.u[k],
            Hold::Foh => {
                let s = (t - self.t[k]) / (self.t[k + 1] - self.t[k]);
                let s = if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 };
                self.u[k] + s * (self.u[k + 1] - self.u[k])
            }
        }
    }

    /// u_ref(t). Non-finite t gives the goal input.
    pub fn u(&self, t: f64) -> f64 {
        if !t.is_finite() || t >= self.t_end() {
            return self.u_goal;
        }
        if t <= self.t_start() {
            return self.u[0];
        }
        self.u_on_interval(self.interval(t), t)
    }

    /// ∫ u_ref(τ) dτ from t_start to t (exact for both holds; the goal input after the end).
    fn u_integral_to(&self, t: f64) -> f64 {
        if t <= self.t_start() {
            return self.u[0] * (t - self.t_start());
        }
        let n = self.t.len() - 1;
        let end = t.min(self.t_end());
        let kmax = self.interval(end);
        let mut acc = 0.0;
        for k in 0..=kmax.min(n - 1) {
            let a = self.t[k];
            let b = self.t[k + 1].min(end);
            if b <= a {
                break;
            }
            acc += match self.hold {
                Hold::Zoh => self.u[k] * (b - a),
                Hold::Foh => {
                    let h = self.t[k + 1] - self.t[k];
                    let ub = self.u[k] + (b - a) / h * (self.u[k + 1] - self.u[k]);
                    0.5 * (self.u[k] + ub) * (b - a)
                }
            };
        }
        if t > self.t_end() {
            acc += self.u_goal * (t - self.t_end());
        }
        acc
    }

    /// The mean of u_ref over [t0, t1]: the constant torque that best represents
    /// the reference input on one control period (equal to u_k when the period
    /// coincides with a `zoh` interval).
    pub fn u_mean(&self, t0: f64, t1: f64) -> f64 {
        if !(t0.is_finite() && t1.is_finite()) || t1 <= t0 {
            return self.u(t0);
        }
        if t0 >= self.t_end() {
            return self.u_goal;
        }
        (self.u_integral_to(t1) - self.u_integral_to(t0)) / (t1 - t0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reference produced by integrating the model with a known zoh input.
    fn simulated(hold: Hold) -> ReferenceTrajectory {
        let p = AcrobotParams::default();
        let n = 40;
        let h = 0.05;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * h).collect();
        let u_knots: Vec<f64> = (0..=n).map(|k| 2.0 * (k as f64 * 0.3).sin()).collect();
        let mut x = vec![State::new(0.1, -0.2, 0.0, 0.3)];
        for k in 0..n {
            let (u0, u1) = (u_knots[k], u_knots[k + 1]);
            let xk = x[k];
            let next = rk4_integrate(
                &mut |tau, y: &State| {
                    let u = match hold {
                        Hold::Zoh => u0,
                        Hold::Foh => u0 + (tau - t[k]) / h * (u1 - u0),
                    };
                    dynamics(&p, y, u)
                },
                t[k],
                &xk,
                h / 50.0,
                50,
            );
            x.push(next);
        }
        let u = match hold {
            Hold::Zoh => u_knots[..n].to_vec(),
            Hold::Foh => u_knots,
        };
        ReferenceTrajectory {
            t,
            x: x.iter().map(|v| [v[0], v[1], v[2], v[3]]).collect(),
            u,
            hold,
            params: p,
            solver: serde_json::Value::Null,
        }
    }

    #[test]
    fn interpolants_match_the_integrated_trajectory_between_knots() {
        for hold in [Hold::Zoh, Hold::Foh] {
            let traj = simulated(hold);
            for interp in [StateInterp::Flow, StateInterp::Hermite] {
                let r = Reference::new(&traj).unwrap().with_interp(interp);
                // Knots are reproduced exactly.
                for (k, tk) in traj.t.iter().enumerate() {
                    let xk = State::from_row_slice(&traj.x[k]);
                    assert!((r.x(*tk) - xk).norm() < 1e-12);
                }
                // Mid-interval: compare with a fine integration from the left knot.
                let p = traj.params;
                let k = 17;
                let (tk, h) = (traj.t[k], traj.t[k + 1] - traj.t[k]);
                let x_mid = rk4_integrate(
                    &mut |tau, y: &State| dynamics(&p, y, r.u(tau)),
                    tk,
                    &State::from_row_slice(&traj.x[k]),
                    h / 100.0,
                    50,
                );
                let err = (r.x(tk + 0.5 * h) - x_mid).norm();
                let tol = if interp == StateInterp::Flow { 1e-8 } else { 1e-4 };
                assert!(err < tol, "{hold:?} {interp:?}: mid-interval error {err}");
            }
        }
    }

    #[test]
    fn holds_goal_after_the_end_and_means_are_exact() {
        let traj = simulated(Hold::Zoh);
        let r = Reference::new(&traj).unwrap();
        let end = r.t_end();
        assert_eq!(r.x(end + 3.0), r.goal());
        assert_eq!(r.u(end + 3.0), r.goal_input());
        assert_eq!(r.x(f64::NAN), r.goal());
        // A window equal to one zoh interval returns that interval's input.
        assert!((r.u_mean(traj.t[5], traj.t[6]) - traj.u[5]).abs() < 1e-12);
        // Straddling two intervals: the weighted mean.
        let m = r.u_mean(traj.t[5] + 0.025, traj.t[6] + 0.025);
        assert!((m - 0.5 * (traj.u[5] + traj.u[6])).abs() < 1e-12);
        let rf = Reference::new(&simulated(Hold::Foh)).unwrap();
        let tf = simulated(Hold::Foh);
        assert!((rf.u_mean(tf.t[3], tf.t[4]) - 0.5 * (tf.u[3] + tf.u[4])).abs() < 1e-12);
    }

    #[test]
    fn invalid_trajectories_are_typed_errors() {
        let mut traj = simulated(Hold::Zoh);
        traj.u.push(0.0);
        assert!(Reference::new(&traj).is_err());
        let mut traj = simulated(Hold::Zoh);
        traj.x[3][1] = f64::NAN;
        assert!(Reference::new(&traj).is_err());
    }
}
