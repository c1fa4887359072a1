//! Typed metrics of one run, computed the same way for an in-process simulation and for a
//! recorded bag: both are first turned into a [`RunRecord`] (samples of the true state, the
//! applied torque, the modes the controller decided and its solve times), then
//! [`RunMetrics::of`] applies the one success definition ([`crate::success::judge`]) and
//! the measures of the study:
//!
//! * **∫u² dt** = Σ u_k² (t_{k+1} − t_k) (the torque is held over each period) and peak |u|;
//! * **time to upright**: the first switch into `stabilize` (for a hybrid);
//! * **settling time**: the largest 2 % settling time of the four state components toward
//!   upright ([`acrobot_sim::metrics::settling_times`]);
//! * **|Δu| at the switch**: the torque jump at the first switch into `stabilize`;
//! * **tip height** y = −l1 cos θ1 − l2 cos(θ1 + θ2): min, max, mean, final;
//! * **solve time** statistics over the answers of solvers.

use acrobot_control::hybrid::SwitchEvent;
use acrobot_sim::metrics::settling_times;
use acrobot_sim::model::{tip_height, upright, State};
use acrobot_sim::{AcrobotParams, Control, Mode, Phase, SolverStatus, Trajectory};
use serde::Serialize;

use crate::success::{judge, SuccessCriterion, Verdict};

/// One run as the metrics see it.
#[derive(Clone, Debug, Default)]
pub struct RunRecord {
    pub label: String,
    /// The plant (for the tip height).
    pub params: AcrobotParams,
    /// Sample times [s] and true states.
    pub t: Vec<f64>,
    pub x: Vec<State>,
    /// Applied torque held from t[k] to t[k+1] (len = t.len() − 1 for a simulation; a bag
    /// gives one per sample and the last one is not integrated).
    pub u: Vec<f64>,
    /// The controller's decisions: (time, mode).
    pub modes: Vec<(f64, Mode)>,
    /// Whether `modes` are a hybrid's (the success definition then requires `stabilize`).
    pub hybrid: bool,
    /// Solve times of the solver answers [s].
    pub solve_times: Vec<f64>,
    /// Answers that were not what the controller meant (fallbacks, invalid input).
    pub non_ok_steps: usize,
    /// Answers per swing-up phase and the reference's clock restarts (in process; zero for a bag).
    pub phase_steps: PhaseSteps,
}

/// How many answers came from each swing-up phase ([`Phase`]; the answers of a controller with
/// a recovery path, `acrobot_control::fallback::TrackOrEnergy`), and how many times the
/// reference clock was restarted (changes into `retimed` from another phase).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PhaseSteps {
    pub tracking: usize,
    pub braking: usize,
    pub retimed: usize,
    pub energy: usize,
    pub retimes: usize,
}

impl PhaseSteps {
    /// Count the phases of a run's answers.
    pub fn of(controls: &[Control]) -> Self {
        let mut s = Self::default();
        let mut last = None;
        for p in controls.iter().filter_map(|c| c.phase) {
            match p {
                Phase::Tracking => s.tracking += 1,
                Phase::Braking => s.braking += 1,
                Phase::Retimed => s.retimed += 1,
                Phase::Energy => s.energy += 1,
            }
            if p == Phase::Retimed && last.is_some_and(|l| l != Phase::Retimed) {
                s.retimes += 1;
            }
            last = Some(p);
        }
        s
    }
}

impl RunRecord {
    /// The record of an in-process run (`traj.controls[k]` answered x[k] at t[k]).
    pub fn from_trajectory(label: impl Into<String>, params: AcrobotParams, traj: &Trajectory, hybrid: bool) -> Self {
        let modes = traj.t.iter().zip(&traj.controls).map(|(t, c)| (*t, c.mode)).collect();
        let solver = |s: SolverStatus| s != SolverStatus::NotApplicable;
        let solve_times = traj
            .controls
            .iter()
            .filter(|c| solver(c.status) && c.mode == Mode::Swingup)
            .map(|c| c.solve_time_s)
            .collect();
        Self {
            label: label.into(),
            params,
            t: traj.t.clone(),
            x: traj.x.clone(),
            u: traj.u.clone(),
            modes,
            hybrid,
            solve_times,
            non_ok_steps: traj.controls.iter().filter(|c| !c.status.is_ok()).count(),
            phase_steps: PhaseSteps::of(&traj.controls),
        }
    }

    /// Mode changes (the initial mode is not an event).
    pub fn events(&self) -> Vec<SwitchEvent> {
        self.modes.windows(2).filter(|w| w[0].1 != w[1].1).map(|w| SwitchEvent { t: w[1].0, mode: w[1].1 }).collect()
    }
}

/// median, p99 and max of a sample (nearest-rank percentiles); zeros when empty.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TimeStats {
    pub count: usize,
    pub median: f64,
    pub p99: f64,
    pub max: f64,
}

impl TimeStats {
    pub fn of(v: &[f64]) -> Self {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return Self::default();
        }
        s.sort_by(f64::total_cmp);
        let rank = |p: f64| s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
        Self { count: s.len(), median: rank(0.5), p99: rank(0.99), max: s[s.len() - 1] }
    }
}

/// Tip height statistics [m] (in-process runs and recorded bags).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TipStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub final_value: f64,
}

/// The metrics of one run (the JSON fields of `acrobot hybrid` and the bag metrics).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunMetrics {
    pub label: String,
    pub success: bool,
    /// Reached / stayed-from times, hold and the failure reason.
    pub verdict: Verdict,
    /// First switch into `stabilize` (a hybrid's time to upright) [s].
    pub switch_time_s: Option<f64>,
    pub settle_time_s: Option<f64>,
    /// |u(after) − u(before)| at the first switch into `stabilize` [N·m].
    pub switch_du: Option<f64>,
    /// ∫u² dt [N²·m²·s].
    pub energy: f64,
    pub max_abs_u: f64,
    pub mode_switches: usize,
    pub events: Vec<SwitchEvent>,
    pub solve_time_s: TimeStats,
    pub non_ok_steps: usize,
    /// Answers per swing-up phase (tracking / braking / retimed / energy) and clock restarts.
    pub phase_steps: PhaseSteps,
    pub tip_height: TipStats,
    pub duration_s: f64,
    pub final_state: Option<[f64; 4]>,
}

impl RunMetrics {
    /// The metrics of a record under the one success definition.
    pub fn of(rec: &RunRecord, c: &SuccessCriterion) -> Self {
        let modes = rec.hybrid.then_some(rec.modes.as_slice());
        let verdict = judge(&rec.t, &rec.x, modes, c);
        let events = rec.events();
        let switch_time_s = events.iter().find(|e| e.mode == Mode::Stabilize).map(|e| e.t);
        let st = settling_times(&rec.t, &rec.x, &upright());
        let settle_time_s = st.iter().all(Option::is_some).then(|| st.iter().flatten().fold(0.0_f64, |a, b| a.max(*b)));
        let switch_du = switch_time_s.and_then(|ts| {
            let k = rec.t.iter().position(|t| (t - ts).abs() < 1e-9)?;
            (k >= 1 && k < rec.u.len()).then(|| (rec.u[k] - rec.u[k - 1]).abs())
        });
        let n = rec.t.len();
        let energy = (0..n.saturating_sub(1).min(rec.u.len()))
            .filter(|&k| rec.u[k].is_finite())
            .map(|k| rec.u[k] * rec.u[k] * (rec.t[k + 1] - rec.t[k]))
            .sum();
        let max_abs_u = rec.u.iter().filter(|u| u.is_finite()).fold(0.0_f64, |m, u| m.max(u.abs()));
        let tips: Vec<f64> = rec.x.iter().map(|x| tip_height(&rec.params, x)).collect();
        let tip_height = if tips.is_empty() {
            TipStats::default()
        } else {
            TipStats {
                min: tips.iter().copied().fold(f64::INFINITY, f64::min),
                max: tips.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                mean: tips.iter().sum::<f64>() / tips.len() as f64,
                final_value: tips[tips.len() - 1],
            }
        };
        Self {
            label: rec.label.clone(),
            success: verdict.success,
            verdict,
            switch_time_s,
            settle_time_s,
            switch_du,
            energy,
            max_abs_u,
            mode_switches: events.len(),
            events,
            solve_time_s: TimeStats::of(&rec.solve_times),
            non_ok_steps: rec.non_ok_steps,
            phase_steps: rec.phase_steps,
            tip_height,
            duration_s: if n > 0 { rec.t[n - 1] - rec.t[0] } else { 0.0 },
            final_state: rec.x.last().map(|x| [x[0], x[1], x[2], x[3]]),
        }
    }
}

/// Aggregate of a batch: success rate and, over the successful runs, the medians.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BatchSummary {
    pub runs: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Medians over the successful runs: time to upright (first switch, else first reach), ∫u² dt.
    pub median_time_to_upright_s: Option<f64>,
    pub median_stayed_from_s: Option<f64>,
    pub median_energy: Option<f64>,
    /// Peak |u| over the successful runs.
    pub max_abs_u: Option<f64>,
    /// Median first entry into the region over all runs.
    pub median_reached_s: Option<f64>,
}

/// The middle element of the sorted finite values (the upper one for an even count).
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

impl BatchSummary {
    pub fn of(runs: &[RunMetrics]) -> Self {
        let ok: Vec<&RunMetrics> = runs.iter().filter(|r| r.success).collect();
        Self {
            runs: runs.len(),
            successes: ok.len(),
            success_rate: if runs.is_empty() { 0.0 } else { ok.len() as f64 / runs.len() as f64 },
            median_time_to_upright_s: median(
                ok.iter().filter_map(|r| r.switch_time_s.or(r.verdict.reached_s)).collect(),
            ),
            median_stayed_from_s: median(ok.iter().filter_map(|r| r.verdict.stayed_from_s).collect()),
            median_energy: median(ok.iter().map(|r| r.energy).collect()),
            max_abs_u: ok.iter().map(|r| r.max_abs_u).reduce(f64::max),
            median_reached_s: median(runs.iter().filter_map(|r| r.verdict.reached_s).collect()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_stats_and_median() {
        let s = TimeStats::of(&[3.0, 1.0, 2.0, f64::NAN, 4.0]);
        assert_eq!((s.count, s.median, s.p99, s.max), (4, 2.0, 4.0, 4.0));
        assert_eq!(TimeStats::of(&[]).count, 0);
        assert_eq!(median(vec![3.0, 1.0, 2.0, 5.0]), Some(3.0));
        assert_eq!(median(vec![]), None);
    }

    #[test]
    fn energy_events_and_switch_jump() {
        let rec = RunRecord {
            t: vec![0.0, 0.5, 1.0, 1.5],
            x: vec![State::zeros(); 4],
            u: vec![1.0, 2.0, -1.0],
            modes: vec![(0.0, Mode::Swingup), (0.5, Mode::Swingup), (1.0, Mode::Stabilize)],
            hybrid: true,
            ..Default::default()
        };
        let m = RunMetrics::of(&rec, &SuccessCriterion::default());
        assert!(!m.success);
        assert!((m.energy - 0.5 * (1.0 + 4.0 + 1.0)).abs() < 1e-12);
        assert_eq!(m.switch_time_s, Some(1.0));
        assert_eq!(m.switch_du, Some(3.0));
        assert_eq!(m.mode_switches, 1);
        assert_eq!(m.max_abs_u, 2.0);
    }
}
