//! Recorded runs (from bags) as the study measures them: the series type [`RunSeries`]
//! (filled by `bags::reader`), and its metrics under the one success definition.
//!
//! With joint-state samples (t_k, x_k, u_k), k = 0…N−1:
//!
//! * **success**: [`crate::success::judge`] — the run ends within ε of upright, stays in the
//!   course's capture region for the last 10 s, and a hybrid (a bag with `HybridStatus`
//!   samples) is in `stabilize` meanwhile;
//! * **time to reach**: t of the first sample in the region; **stayed from**: the start of
//!   the final stay; the longest uninterrupted stay is reported too;
//! * **time to settle**: the 2 % settling time toward upright, the largest of the four
//!   components' ([`acrobot_sim::metrics::settling_times`], angles wrapped);
//! * **∫u² dt** = Σ u_k² (t_{k+1} − t_k) (the torque is held over each step) and
//!   **peak |u|** = max |u_k|, from the applied torque the simulator reports;
//! * **tip height** y_tip = −l1 cos θ1 − l2 cos(θ1 + θ2): min, max, mean, final;
//! * **mode switches**: changes of the hybrid mode between consecutive `HybridStatus`
//!   samples (else of the controller mode in `ControllerStatus`);
//! * **solve time**: count, mean, median, p95 and max of `ControllerStatus.solve_time`
//!   over the answers of solvers (status other than `not_applicable`), or over all answers
//!   when no controller reports a solver status;
//! * **fallbacks**: per status topic, the periods answered with status `fallback` (e.g. the
//!   robust hybrid's energy swing-up), and the periods the switcher fell back to zero torque.
//! * **timing** (real-time runs, `acrobot_msgs/SimulatorStatus` samples, see the simulator node):
//!   the latency state stamp → arrival of its answer at the simulator, over every answered state
//!   (median v[⌊n/2⌋] of the sorted v, p99 by nearest rank ⌈0.99·n⌉, max), the missed deadlines (states not answered
//!   within one publish interval) and the stale periods (intervals in which the simulator applied
//!   zero torque because the command was stale), counted over the samples. A lockstep bag has
//!   none (`timing` is None).

use std::collections::BTreeMap;
use std::path::PathBuf;

use acrobot_sim::metrics::settling_times;
use acrobot_sim::model::{tip_height, upright};
use acrobot_sim::{AcrobotParams, Mode, State};

use crate::error::{Result, StudyError};
pub use crate::metrics::TipStats;
use crate::success::{judge, Failure, SuccessCriterion};

/// One controller status sample.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StatusSample {
    /// Seconds from the first joint state (header stamp).
    pub t: f64,
    pub topic: String,
    pub controller: String,
    pub mode: String,
    pub solve_time_s: f64,
    pub solver_status: String,
}

/// One hybrid switcher status sample.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HybridSample {
    pub t: f64,
    pub mode: String,
    pub active_candidate: String,
    pub switch_count: u32,
    pub fallback: bool,
}

/// One simulator status sample (real time): what happened in the interval that ended at `t`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SimStatusSample {
    pub t: f64,
    /// Zero torque applied at `t` because the command is stale.
    pub stale: bool,
    /// Stale seconds in the interval.
    pub stale_time: f64,
    /// Latencies of the answers that arrived in the interval [s].
    pub latency: Vec<f64>,
    /// The previous state was not answered within one interval.
    pub missed_deadline: bool,
}

/// The typed content of one recorded run.
#[derive(Clone, Debug, Default)]
pub struct RunSeries {
    pub path: PathBuf,
    /// Human label (scenario name from metadata, else the file stem).
    pub label: String,
    /// Joint-state times (s, relative to the first stamp) and states.
    pub t: Vec<f64>,
    pub x: Vec<State>,
    /// Applied torque reported with each joint state (NaN when absent).
    pub u_applied: Vec<f64>,
    /// Absolute stamp of the first joint state (s), the time origin.
    pub t0: f64,
    /// `/acrobot/effort` commands: (seconds from the first log time, torque).
    pub effort_cmd: Vec<(f64, f64)>,
    pub status: Vec<StatusSample>,
    pub hybrid: Vec<HybridSample>,
    /// The real-time simulator's status samples (empty for lockstep runs).
    pub sim_status: Vec<SimStatusSample>,
    pub params: AcrobotParams,
    /// MCAP metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Message counts per topic.
    pub counts: BTreeMap<String, u64>,
}

impl RunSeries {
    /// The run has joint states.
    pub fn require_states(&self) -> Result<()> {
        if self.t.is_empty() {
            return Err(StudyError::Io {
                path: self.path.display().to_string(),
                reason: "no sensor_msgs/msg/JointState messages on /joint_states".into(),
            });
        }
        Ok(())
    }

    /// The hybrid's decisions, when the bag has `HybridStatus` samples.
    pub fn hybrid_modes(&self) -> Option<Vec<(f64, Mode)>> {
        (!self.hybrid.is_empty())
            .then(|| self.hybrid.iter().map(|h| (h.t, Mode::parse(&h.mode).unwrap_or(Mode::Other))).collect())
    }
}

/// Metric settings: the study's success criterion.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricsSettings {
    pub criterion: SuccessCriterion,
}

impl MetricsSettings {
    /// Region bounds and hold time finite and positive.
    pub fn validate(&self) -> Result<()> {
        self.criterion.validate()
    }
}

/// Summary statistics of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    pub count: usize,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub median: f64,
    pub p95: f64,
}

impl Stats {
    /// Statistics of the finite values (all zero when there are none).
    pub fn of(values: impl Iterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let q = |p: f64| {
            let pos = p * (n - 1) as f64;
            let lo = pos.floor() as usize;
            let hi = pos.ceil() as usize;
            v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
        };
        Self {
            count: n,
            min: v[0],
            max: v[n - 1],
            mean: v.iter().sum::<f64>() / n as f64,
            median: q(0.5),
            p95: q(0.95),
        }
    }
}

/// The metrics of one run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunMetrics {
    pub label: String,
    pub file: String,
    pub samples: usize,
    pub duration_s: f64,
    pub success: bool,
    /// Why the run failed (the first unmet condition of the success definition).
    pub failure: Option<Failure>,
    pub time_to_reach_s: Option<f64>,
    /// Start of the final uninterrupted stay in the region.
    pub stayed_from_s: Option<f64>,
    pub time_to_settle_s: Option<f64>,
    /// Longest uninterrupted stay in the upright region (s).
    pub longest_upright_s: f64,
    pub int_u2: f64,
    pub peak_abs_u: f64,
    pub tip_height: TipStats,
    pub mode_switches: usize,
    /// Solve-time statistics in seconds.
    pub solve_time: Stats,
    /// Periods answered by a fallback, per status topic: the distinct stamps whose `solver_status`
    /// is `fallback` (a controller's safe input instead of its own answer, e.g. the robust
    /// hybrid's energy swing-up once the TVLQR has lost the reference; on `/acrobot/status` the
    /// applied ones). Topics without any are absent. Over DDS every candidate answers every
    /// period, applied or not, so a candidate's topic also counts the fallbacks nobody applied
    /// (the `tvlqr` candidate while the LQR balances, once its reference time is over).
    pub fallback_steps: BTreeMap<String, usize>,
    /// Periods the hybrid switcher applied its own zero-torque fallback (distinct `HybridStatus`
    /// stamps with `fallback` set: the chosen candidate was stale, missing or non-finite).
    pub switcher_fallbacks: usize,
    /// Real-time runs: latency, missed deadlines, stale periods (None without simulator status samples).
    pub timing: Option<TimingMetrics>,
}

/// [`RunMetrics::fallback_steps`] and [`RunMetrics::switcher_fallbacks`] of a run: one count per
/// stamp (a lockstep re-send repeats the answer).
fn fallback_counts(run: &RunSeries) -> (BTreeMap<String, usize>, usize) {
    let mut seen = std::collections::BTreeSet::new();
    let mut per_topic = BTreeMap::new();
    for s in run.status.iter().filter(|s| s.solver_status == "fallback") {
        if seen.insert((s.topic.clone(), s.t.to_bits())) {
            *per_topic.entry(s.topic.clone()).or_insert(0) += 1;
        }
    }
    let mut stamps = std::collections::BTreeSet::new();
    let switcher = run.hybrid.iter().filter(|h| h.fallback && stamps.insert(h.t.to_bits())).count();
    (per_topic, switcher)
}

/// The timing of a real-time run (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct TimingMetrics {
    /// Answered states.
    pub answered: usize,
    /// Latency state stamp → answer at the simulator [s].
    pub latency_median_s: f64,
    pub latency_p99_s: f64,
    pub latency_max_s: f64,
    pub missed_deadlines: usize,
    pub stale_periods: usize,
    /// Total time at zero torque for a stale command [s].
    pub stale_time_s: f64,
}

impl TimingMetrics {
    /// The timing of a run's simulator status samples (None when there are none).
    pub fn of(samples: &[SimStatusSample]) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        let mut v: Vec<f64> =
            samples.iter().flat_map(|s| s.latency.iter().copied()).filter(|l| l.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let at = |rank: usize| if n == 0 { f64::NAN } else { v[rank.clamp(1, n) - 1] };
        Some(Self {
            answered: n,
            // v[⌊n/2⌋], as the simulator's own summary (`RoundTrip`).
            latency_median_s: at(n / 2 + 1),
            latency_p99_s: at((0.99 * n as f64).ceil() as usize),
            latency_max_s: at(n),
            missed_deadlines: samples.iter().filter(|s| s.missed_deadline).count(),
            stale_periods: samples.iter().filter(|s| s.stale_time > 0.0).count(),
            stale_time_s: samples.iter().map(|s| s.stale_time).sum(),
        })
    }
}

fn count_changes<'a>(modes: impl Iterator<Item = &'a str>) -> usize {
    let mut prev: Option<&str> = None;
    let mut n = 0;
    for m in modes {
        if prev.is_some_and(|p| p != m) {
            n += 1;
        }
        prev = Some(m);
    }
    n
}

/// Compute the metrics of a run.
pub fn compute(run: &RunSeries, settings: &MetricsSettings) -> Result<RunMetrics> {
    settings.validate()?;
    run.require_states()?;
    let n = run.t.len();
    let t = &run.t;
    let c = &settings.criterion;
    let inside: Vec<bool> = run.x.iter().map(|x| c.region.contains(x)).collect();
    // A hybrid's decisions (else none: the success definition then has no mode condition).
    let modes = run.hybrid_modes();
    let verdict = judge(t, &run.x, modes.as_deref(), c);
    let time_to_reach_s = inside.iter().position(|&b| b).map(|k| t[k]);
    let mut longest = 0.0_f64;
    let mut k = 0;
    while k < n {
        if inside[k] {
            let start = k;
            while k < n && inside[k] {
                k += 1;
            }
            let end_t = if k < n { t[k] } else { t[n - 1] };
            longest = longest.max(end_t - t[start]);
        } else {
            k += 1;
        }
    }
    let st = settling_times(t, &run.x, &upright());
    let time_to_settle_s =
        if st.iter().all(|s| s.is_some()) { st.iter().flatten().copied().reduce(f64::max) } else { None };
    let mut int_u2 = 0.0;
    for k in 0..n.saturating_sub(1) {
        let u = run.u_applied[k];
        if u.is_finite() {
            int_u2 += u * u * (t[k + 1] - t[k]);
        }
    }
    let peak_abs_u = run.u_applied.iter().filter(|u| u.is_finite()).fold(0.0_f64, |m, u| m.max(u.abs()));
    let tips: Vec<f64> = run.x.iter().map(|x| tip_height(&run.params, x)).collect();
    let ts = Stats::of(tips.iter().copied());
    let mode_switches = if !run.hybrid.is_empty() {
        count_changes(run.hybrid.iter().map(|h| h.mode.as_str()))
    } else {
        count_changes(run.status.iter().map(|s| s.mode.as_str()))
    };
    let (fallback_steps, switcher_fallbacks) = fallback_counts(run);
    Ok(RunMetrics {
        label: run.label.clone(),
        file: run.path.display().to_string(),
        samples: n,
        duration_s: t[n - 1] - t[0],
        success: verdict.success,
        failure: verdict.failure,
        time_to_reach_s,
        stayed_from_s: verdict.stayed_from_s,
        time_to_settle_s,
        longest_upright_s: longest,
        int_u2,
        peak_abs_u,
        tip_height: TipStats {
            min: ts.min,
            max: ts.max,
            mean: ts.mean,
            final_value: *tips.last().unwrap_or(&f64::NAN),
        },
        mode_switches,
        solve_time: {
            // Solver answers only (MPC, OCP-based), when there are any: static laws report
            // `not_applicable` with zero time and would drown the statistics.
            let solver = run.status.iter().filter(|s| s.solver_status != "not_applicable");
            if solver.clone().next().is_some() {
                Stats::of(solver.map(|s| s.solve_time_s))
            } else {
                Stats::of(run.status.iter().map(|s| s.solve_time_s))
            }
        },
        fallback_steps,
        switcher_fallbacks,
        timing: TimingMetrics::of(&run.sim_status),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_quantiles() {
        let s = Stats::of([3.0, 1.0, 2.0, f64::NAN, 4.0].into_iter());
        assert_eq!(s.count, 4);
        assert_eq!(s.median, 2.5);
        assert_eq!(s.min, 1.0);
        assert!((s.p95 - 3.85).abs() < 1e-12);
        assert_eq!(Stats::of(std::iter::empty()).count, 0);
    }

    #[test]
    fn fallbacks_are_counted_once_per_stamp_and_topic() {
        let st = |t: f64, topic: &str, status: &str| StatusSample {
            t,
            topic: topic.into(),
            controller: String::new(),
            mode: "swingup".into(),
            solve_time_s: 0.0,
            solver_status: status.into(),
        };
        let hy = |t: f64, fallback: bool| HybridSample {
            t,
            mode: "swingup".into(),
            active_candidate: String::new(),
            switch_count: 0,
            fallback,
        };
        let run = RunSeries {
            status: vec![
                st(0.0, "/tvlqr/status", "not_applicable"),
                st(0.02, "/tvlqr/status", "fallback"),
                st(0.02, "/tvlqr/status", "fallback"),
                st(0.02, "/acrobot/status", "fallback"),
                st(0.04, "/acrobot/status", "fallback"),
            ],
            hybrid: vec![hy(0.0, true), hy(0.0, true), hy(0.02, false), hy(0.04, true)],
            ..Default::default()
        };
        let (per_topic, switcher) = fallback_counts(&run);
        assert_eq!(per_topic.get("/tvlqr/status"), Some(&1));
        assert_eq!(per_topic.get("/acrobot/status"), Some(&2));
        assert_eq!(per_topic.len(), 2);
        assert_eq!(switcher, 2);
    }

    #[test]
    fn timing_by_hand() {
        let s = |lat: &[f64], missed: bool, stale_time: f64| SimStatusSample {
            t: 0.0,
            stale: stale_time > 0.0,
            stale_time,
            latency: lat.to_vec(),
            missed_deadline: missed,
        };
        let samples = [s(&[0.003, 0.001], false, 0.0), s(&[], true, 0.01), s(&[0.002], false, 0.02)];
        let m = TimingMetrics::of(&samples).unwrap();
        assert_eq!((m.answered, m.missed_deadlines, m.stale_periods), (3, 1, 2));
        assert_eq!((m.latency_median_s, m.latency_p99_s, m.latency_max_s), (0.002, 0.003, 0.003));
        assert!((m.stale_time_s - 0.03).abs() < 1e-15);
        assert!(TimingMetrics::of(&[]).is_none());
        assert!(TimingMetrics::of(&[s(&[], true, 0.0)]).unwrap().latency_median_s.is_nan());
    }

    #[test]
    fn mode_changes() {
        assert_eq!(count_changes(["a", "a", "b", "b", "a"].into_iter()), 2);
        assert_eq!(count_changes(std::iter::empty()), 0);
    }
}
