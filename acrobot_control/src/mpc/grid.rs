//! The stage table of the MPC: steps 1–4 of the tracker (feedforward ū, exact ZOH model
//! (A_d, B_d), reference defect d) precomputed on the grid τ_j = t_start + j h.
//!
//! A stage on [τ, τ + h] reads the reference at three points: p0 (its start, x_ref(p0) and the
//! defect flow Φ_h(x_ref(p0), ū)), pm = τ + h/2 (the linearization point) and p1 = τ + h (the
//! defect's end x_ref(p1)); ū = mean of u_ref over [τ, τ + h] is continuous in τ. The step's
//! on-the-fly computation forms these points as floats t + k h, which can differ from the grid's
//! t_start + (j + k) h by a rounding; where x_ref is smooth that changes the result by ~1e-16
//! relative, but x_ref jumps at the knots under the default `Flow` interpolation (by the
//! reference's knot defect, ~1e-7 on the shipped swing-up) and at t_end (to the held goal), so
//! the *side* of a knot a point falls on matters. Every point within 1e-9 h of a knot t_k is
//! therefore stored with both one-sided values ([`Sided`]): the value at the grid's own point and
//! the other side's (at t_k, or at the float just below it), and a lookup picks the side the
//! step's own float lies on (p < t_k: left). The table thus reproduces the on-the-fly stage to
//! rounding (a test checks 1e-12 along the swing-up).
//!
//! From j_end + 1 on every point is past t_end (the held goal), so the last entry stands for
//! all later j.

use acrobot_sim::integrate::rk4_integrate;
use acrobot_sim::model::{dynamics, jacobians, State};
use acrobot_sim::AcrobotParams;
use nalgebra::{Matrix4, Vector4};

use super::discretize::zoh;
use crate::reference::Reference;

/// A value of a function of time near a possible jump at `knot` (−∞: no knot near, `right` holds).
#[derive(Clone, Copy, Debug)]
struct Sided<T> {
    knot: f64,
    left: T,
    right: T,
}

impl<T: Copy> Sided<T> {
    /// Evaluate `f` at p and, if a knot lies within `tol` of p, on its other side too.
    fn new(knots: &[f64], p: f64, tol: f64, f: impl Fn(f64) -> T) -> Self {
        let v = f(p);
        let i = knots.partition_point(|&k| k < p - tol);
        match knots.get(i).filter(|&&k| (k - p).abs() <= tol) {
            None => Self { knot: f64::NEG_INFINITY, left: v, right: v },
            Some(&k) if p < k => Self { knot: k, left: v, right: f(k) },
            Some(&k) => Self { knot: k, left: f(k.next_down()), right: v },
        }
    }
    fn at(&self, p: f64) -> T {
        if p < self.knot {
            self.left
        } else {
            self.right
        }
    }
}

/// One stage of the table.
#[derive(Clone, Copy, Debug)]
struct GridStage {
    uff: f64,
    /// (A_d, B_d) by the linearization point pm.
    model: Sided<(Matrix4<f64>, Vector4<f64>)>,
    /// (x_ref(p0), Φ_h(x_ref(p0), ū)) by the start p0.
    start: Sided<(State, State)>,
    /// x_ref(p1) by the end p1.
    end: Sided<State>,
}

/// The horizon's stage data as the tracker uses them.
pub(super) struct StageData<'a> {
    pub uff: &'a mut [f64],
    pub ad: &'a mut [Matrix4<f64>],
    pub bd: &'a mut [Vector4<f64>],
    pub defect: &'a mut [Vector4<f64>],
}

/// The table for j = 0 ..= j_end + 1.
pub(super) struct StageGrid {
    t_start: f64,
    h: f64,
    stages: Vec<GridStage>,
}

/// (A_d, B_d) on [τ, τ + h] with the reference linearized at x_ref(pm) and input ū.
pub(super) fn stage_model(
    reference: &Reference,
    model: &AcrobotParams,
    pm: f64,
    uff: f64,
    h: f64,
) -> (Matrix4<f64>, Vector4<f64>) {
    let (a, b) = jacobians(model, &reference.x(pm), uff);
    zoh(&a, &b, h)
}

/// The defect flow: RK4 (4 steps) of the model from x0 over one period with the held ū.
pub(super) fn stage_flow(model: &AcrobotParams, tau: f64, x0: &State, uff: f64, h: f64) -> State {
    rk4_integrate(&mut |_s, y: &State| dynamics(model, y, uff), tau, x0, 0.25 * h, 4)
}

impl StageGrid {
    pub fn new(reference: &Reference, model: &AcrobotParams, h: f64, j_end: usize) -> Self {
        let t_start = reference.t_start();
        let knots = reference.knots();
        let tol = 1e-9 * h;
        let stages = (0..=j_end + 1)
            .map(|j| {
                let tau = t_start + j as f64 * h;
                let uff = reference.u_mean(tau, tau + h);
                let model_at = |p| stage_model(reference, model, p, uff, h);
                let start_at = |p| {
                    let x0 = reference.x(p);
                    (x0, stage_flow(model, tau, &x0, uff, h))
                };
                GridStage {
                    uff,
                    model: Sided::new(knots, tau + 0.5 * h, tol, model_at),
                    start: Sided::new(knots, tau, tol, start_at),
                    end: Sided::new(knots, tau + h, tol, |p| reference.x(p)),
                }
            })
            .collect();
        Self { t_start, h, stages }
    }

    fn get(&self, j: usize) -> &GridStage {
        &self.stages[j.min(self.stages.len() - 1)]
    }

    /// (A_d, B_d) of grid stage j as the Riccati sweep computes it (τ_j = t_start + j h).
    pub fn sweep_model(&self, j: usize) -> (Matrix4<f64>, Vector4<f64>) {
        let tau = self.t_start + j as f64 * self.h;
        self.get(j).model.at(tau + 0.5 * self.h)
    }

    /// The grid index of t when t is on the grid (to 1e-9 periods) and not before t_start.
    pub fn index(&self, t: f64) -> Option<usize> {
        let jf = (t - self.t_start) / self.h;
        let j0 = jf.round();
        (j0 >= 0.0 && (jf - j0).abs() <= 1e-9).then_some(j0 as usize)
    }

    /// Fill the horizon starting at t = τ_{j0} from the table, with the step's own points
    /// τ_k = t + k h, p0 = t (k = 0) or τ_{k−1} + h, pm = τ_k + h/2, p1 = τ_k + h choosing the sides.
    /// Returns x_ref(t).
    pub fn fill(&self, j0: usize, t: f64, out: StageData<'_>) -> State {
        let h = self.h;
        let x_start = self.get(j0).start.at(t).0;
        let mut p0 = t;
        for k in 0..out.uff.len() {
            let s = self.get(j0 + k);
            let tau = t + k as f64 * h;
            let p1 = tau + h;
            let (ad, bd) = s.model.at(tau + 0.5 * h);
            let (_, flow) = s.start.at(p0);
            out.uff[k] = s.uff;
            out.ad[k] = ad;
            out.bd[k] = bd;
            out.defect[k] = flow - s.end.at(p1);
            p0 = p1;
        }
        x_start
    }
}
