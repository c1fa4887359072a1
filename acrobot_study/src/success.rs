//! **The one success definition** of the study. Every caller — `acrobot hybrid`,
//! `acrobot robustness`, the report, the demo's verdicts, the metrics of recorded bags and
//! the tests — judges a run with [`judge`] and nothing else.
//!
//! A run (samples t_0 < … < t_n of the true state, and, for a hybrid, the mode it was in)
//! **succeeds** when all of these hold:
//!
//! 1. it **ends near upright**: the last state is inside ε = (0.1, 0.1, 0.5, 0.5) of
//!    x* = [π, 0, 0, 0], |wrap(θ1 − π)| < 0.1, |wrap(θ2)| < 0.1, |ω1| < 0.5, |ω2| < 0.5
//!    (the RealAIGym leaderboard's ε);
//! 2. it **stays** inside the course's capture region ([`UprightRegion`]: 0.25, 0.5, 1, 1)
//!    for the last `hold_s` = 10 s: with t_stay the first sample of the final uninterrupted
//!    stay in the region, t_n − t_stay ≥ 10 s;
//! 3. a hybrid is in its **stabilizing mode** ([`Mode::Stabilize`]) at every decision of that
//!    final 10 s window.
//!
//! The verdict also reports the time the region was **first reached**, the time **after
//! which it stayed** (t_stay) and, for a failure, the first of the three conditions that did
//! not hold. Runs are [`DEFAULT_DURATION_S`] = 30 s long for every controller unless a caller
//! says otherwise, so that a swing-up that arrives within 20 s can succeed.

use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::model::{upright, State};
use acrobot_sim::Mode;
use serde::{Deserialize, Serialize};

use crate::error::{positive, Result, StudyError};

/// The default run length of every study run [s].
pub const DEFAULT_DURATION_S: f64 = 30.0;

/// The criterion's numbers (defaults: the definition above).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SuccessCriterion {
    /// ε of the final state around upright (θ1, θ2 wrapped; ω1, ω2).
    pub final_tolerance: [f64; 4],
    /// The capture region the run must stay in.
    pub region: UprightRegion,
    /// The required final stay in the region [s].
    pub hold_s: f64,
}

impl Default for SuccessCriterion {
    fn default() -> Self {
        Self { final_tolerance: [0.1, 0.1, 0.5, 0.5], region: UprightRegion::default(), hold_s: 10.0 }
    }
}

impl SuccessCriterion {
    pub fn validate(&self) -> Result<()> {
        for (i, v) in self.final_tolerance.iter().enumerate() {
            positive(&format!("final_tolerance[{i}]"), *v)?;
        }
        let r = &self.region;
        for (n, v) in [("region.th1", r.th1), ("region.th2", r.th2), ("region.w1", r.w1), ("region.w2", r.w2)] {
            positive(n, v)?;
        }
        positive("hold_s", self.hold_s)?;
        Ok(())
    }

    /// x inside ε of upright.
    pub fn near_upright(&self, x: &State) -> bool {
        let e = state_error(x, &upright());
        e.iter().zip(&self.final_tolerance).all(|(e, tol)| e.abs() < *tol)
    }
}

/// Why a run failed: the first condition of the definition that does not hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Failure {
    /// The state never entered the capture region.
    NeverReached,
    /// The final stay in the region is shorter than the hold (or the run is too short).
    HoldTooShort,
    /// The last state is outside ε of upright.
    EndsAwayFromUpright,
    /// A hybrid was not in its stabilizing mode during the final hold.
    NotStabilizing,
    /// The run has no samples.
    Empty,
}

impl Failure {
    pub fn as_str(&self) -> &'static str {
        match self {
            Failure::NeverReached => "never reached the region",
            Failure::HoldTooShort => "did not stay in the region for the final hold",
            Failure::EndsAwayFromUpright => "ends outside the final tolerance",
            Failure::NotStabilizing => "not in the stabilizing mode during the hold",
            Failure::Empty => "empty run",
        }
    }
}

/// The verdict on one run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub success: bool,
    /// First sample inside the capture region [s].
    pub reached_s: Option<f64>,
    /// First sample of the final uninterrupted stay in the region (when the run ends inside) [s].
    pub stayed_from_s: Option<f64>,
    /// Length of that final stay [s] (0 when the run ends outside the region).
    pub held_s: f64,
    /// The first unmet condition (None on success).
    pub failure: Option<Failure>,
}

/// Judge a run. `t` and `x` are the samples of the true state; `modes` are the hybrid's
/// decisions as (time, mode) pairs (None for a controller that has no modes).
pub fn judge(t: &[f64], x: &[State], modes: Option<&[(f64, Mode)]>, c: &SuccessCriterion) -> Verdict {
    let n = t.len().min(x.len());
    let fail = |f, reached_s, stayed_from_s, held_s| Verdict {
        success: false,
        reached_s,
        stayed_from_s,
        held_s,
        failure: Some(f),
    };
    if n == 0 {
        return fail(Failure::Empty, None, None, 0.0);
    }
    let inside = |k: usize| c.region.contains(&x[k]);
    let reached_s = (0..n).find(|&k| inside(k)).map(|k| t[k]);
    let Some(_) = reached_s else { return fail(Failure::NeverReached, None, None, 0.0) };
    let t_end = t[n - 1];
    let (stayed_from_s, held_s) = if inside(n - 1) {
        let k0 = (0..n).rev().find(|&k| !inside(k)).map_or(0, |k| k + 1);
        (Some(t[k0]), t_end - t[k0])
    } else {
        (None, 0.0)
    };
    if held_s < c.hold_s - 1e-9 {
        return fail(Failure::HoldTooShort, reached_s, stayed_from_s, held_s);
    }
    if !c.near_upright(&x[n - 1]) {
        return fail(Failure::EndsAwayFromUpright, reached_s, stayed_from_s, held_s);
    }
    if let Some(m) = modes {
        let window_start = t_end - c.hold_s - 1e-9;
        let mut in_window = m.iter().filter(|(tm, _)| *tm >= window_start && *tm <= t_end + 1e-9).peekable();
        let stabilizing = in_window.peek().is_some() && in_window.all(|(_, mode)| *mode == Mode::Stabilize);
        if !stabilizing {
            return fail(Failure::NotStabilizing, reached_s, stayed_from_s, held_s);
        }
    }
    Verdict { success: true, reached_s, stayed_from_s, held_s, failure: None }
}

/// Validate a run length against the criterion: a run shorter than the hold can never succeed.
pub fn check_duration(duration: f64, c: &SuccessCriterion) -> Result<()> {
    positive("duration", duration)?;
    if duration < c.hold_s {
        return Err(StudyError::bad(
            "duration",
            format!("{duration} s is shorter than the required {} s hold", c.hold_s),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn run(states: &[(f64, State)]) -> (Vec<f64>, Vec<State>) {
        (states.iter().map(|s| s.0).collect(), states.iter().map(|s| s.1).collect())
    }

    fn up(e: f64) -> State {
        State::new(PI + e, 0.0, 0.0, 0.0)
    }

    #[test]
    fn needs_the_final_hold_the_final_tolerance_and_the_stabilizing_mode() {
        let c = SuccessCriterion::default();
        // Reached at 1 s, left at 2 s, back from 3 s to 14 s: held 11 s.
        let mut s: Vec<(f64, State)> =
            (0..=14).map(|k| (k as f64, if k == 0 || k == 2 { State::zeros() } else { up(0.0) })).collect();
        let (t, x) = run(&s);
        let v = judge(&t, &x, None, &c);
        assert!(v.success, "{v:?}");
        assert_eq!((v.reached_s, v.stayed_from_s, v.held_s), (Some(1.0), Some(3.0), 11.0));
        // Modes: swing-up until 5 s, then stabilize → success; swing-up inside the window → failure.
        let modes: Vec<(f64, Mode)> =
            t.iter().map(|tk| (*tk, if *tk < 4.0 { Mode::Swingup } else { Mode::Stabilize })).collect();
        assert!(judge(&t, &x, Some(&modes), &c).success);
        let late: Vec<(f64, Mode)> =
            t.iter().map(|tk| (*tk, if *tk < 5.0 { Mode::Swingup } else { Mode::Stabilize })).collect();
        assert_eq!(judge(&t, &x, Some(&late), &c).failure, Some(Failure::NotStabilizing));
        // In the region but 0.2 rad off at the end: outside ε.
        s.last_mut().unwrap().1 = up(0.2);
        let (t, x) = run(&s);
        assert_eq!(judge(&t, &x, None, &c).failure, Some(Failure::EndsAwayFromUpright));
        // Held 9 s only.
        let (t, x) = run(&s[..13]);
        let v = judge(&t, &x, None, &c);
        assert_eq!((v.failure, v.held_s), (Some(Failure::HoldTooShort), 9.0));
        let (t, x) = run(&[(0.0, State::zeros()), (1.0, State::zeros())]);
        assert_eq!(judge(&t, &x, None, &c).failure, Some(Failure::NeverReached));
        assert_eq!(judge(&[], &[], None, &c).failure, Some(Failure::Empty));
    }

    #[test]
    fn wraps_angles_and_rejects_bad_settings() {
        let c = SuccessCriterion::default();
        let t: Vec<f64> = (0..=10).map(|k| k as f64).collect();
        let x: Vec<State> = t.iter().map(|_| State::new(-PI + 0.01, 2.0 * PI, 0.0, 0.0)).collect();
        assert!(judge(&t, &x, None, &c).success);
        assert!(SuccessCriterion { hold_s: 0.0, ..c }.validate().is_err());
        let e = SuccessCriterion { final_tolerance: [0.1, f64::NAN, 0.5, 0.5], ..c }.validate().unwrap_err();
        assert!(e.to_string().starts_with("final_tolerance[1]"), "{e}");
        assert!(check_duration(5.0, &c).is_err());
        assert!(check_duration(30.0, &c).is_ok());
    }
}
