//! The two-host sweep (issue 16): success rate, ∫u² dt and latency of the hybrids against the
//! wire's one-way delay and frame loss, `runs` real-time runs per cell.
//!
//! # Design
//! This module owns everything of the sweep that is not a process: the grid ([`SweepSpec`],
//! checked field by field before anything starts), the parallel schedule ([`run_sweep`]: `jobs`
//! worker threads take the next run of the grid in order, each run given by the caller's
//! `runner`), the per-cell aggregation ([`Cell`]), the result file (`sweep.json`,
//! [`SweepResult`], read back by the report), the table ([`table_markdown`]) and the plot
//! ([`plot`]). The CLI (`acrobot sweep`) supplies the runner: one `acrobot run SCENARIO
//! --two-hosts --realtime …` process per run, in its own pair of host namespaces and wire, so
//! runs never share a DDS graph. Success is always the evaluation core's verdict on the run's
//! bag ([`crate::success::judge`] via [`crate::recorded`]); a run that does not finish is a
//! failure whose problem is kept.
//!
//! # The grid
//! [`Grid::Axes`] (the default): two one-dimensional sweeps through the (0 ms, 0 %) cell, the
//! delays at zero loss and the losses at zero delay, |D| + |P| − 1 cells per scenario; it
//! answers "where does each impairment alone break the controller" at a third of the cost of
//! [`Grid::Cross`] (|D| · |P| cells, every combination).
//!
//! # Latency
//! Per cell the state → effort latencies of every run (the simulator's measurement: the stamp of
//! a state to the arrival of the switcher's answer, so over two hosts the wire twice) are pooled;
//! median and p99 are nearest-rank (rank ⌈p n⌉ of the sorted values).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use acrobot_viz::{palette, save_panels, Panel, Series};
use serde::{Deserialize, Serialize};

use crate::error::{Result, StudyError};

/// Which cells of delays × losses are run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Grid {
    /// The delays at the first loss value and the losses at the first delay value.
    #[default]
    Axes,
    /// Every (delay, loss) pair.
    Cross,
}

impl Grid {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "axes" => Ok(Grid::Axes),
            "cross" => Ok(Grid::Cross),
            other => Err(StudyError::bad("grid", format!("`{other}`: must be `axes` or `cross`"))),
        }
    }
}

/// What to sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    pub scenarios: Vec<String>,
    /// One-way delays of the wire [ms].
    pub delays_ms: Vec<f64>,
    /// Frame loss probabilities [%].
    pub losses_pct: Vec<f64>,
    /// Jitter as a percentage of the delay.
    pub jitter_pct: f64,
    pub grid: Grid,
    /// Runs per cell (wire seeds 0..runs).
    pub runs: usize,
    /// Simulated duration of each run [s].
    pub duration_s: f64,
    /// `SCHED_FIFO` priority of every node (`acrobot run --rt-priority`), if any.
    #[serde(default)]
    pub rt_priority: Option<i64>,
}

/// The sweep's defaults: both hybrids in their real-time layout (the switcher and its candidates
/// composed in one node, `hybrid_*_composed`), the delays and losses, 20 s runs.
pub const DEFAULT_SCENARIOS: [&str; 2] = ["hybrid_mpc_lqr_composed", "hybrid_rl_composed"];
pub const DEFAULT_DELAYS_MS: [f64; 5] = [0.0, 2.0, 5.0, 10.0, 20.0];
pub const DEFAULT_LOSSES_PCT: [f64; 4] = [0.0, 1.0, 5.0, 10.0];
/// Run length [s]: the 10 s hold after the latest final-stay start a successful sweep run has shown,
/// with room for a later arrival (each cell reports its latest stay start; BENCHMARKS.md "Two hosts").
pub const DEFAULT_DURATION_S: f64 = 20.0;

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            scenarios: DEFAULT_SCENARIOS.iter().map(|s| s.to_string()).collect(),
            delays_ms: DEFAULT_DELAYS_MS.to_vec(),
            losses_pct: DEFAULT_LOSSES_PCT.to_vec(),
            jitter_pct: 10.0,
            grid: Grid::Axes,
            runs: 10,
            duration_s: DEFAULT_DURATION_S,
            rt_priority: None,
        }
    }
}

fn finite_list(field: &str, v: &[f64], max: f64) -> Result<()> {
    if v.is_empty() {
        return Err(StudyError::bad(field, "the list is empty"));
    }
    for (i, x) in v.iter().enumerate() {
        if !(x.is_finite() && *x >= 0.0 && *x <= max) {
            return Err(StudyError::bad(format!("{field}[{i}]"), format!("{x} must be finite, >= 0 and <= {max}")));
        }
    }
    Ok(())
}

impl SweepSpec {
    /// Every field checked; the error names the first bad one (`delays[2]`, `runs`, …).
    pub fn validate(&self) -> Result<()> {
        if self.scenarios.is_empty() {
            return Err(StudyError::bad("scenarios", "the list is empty"));
        }
        if let Some(i) = self.scenarios.iter().position(|s| s.trim().is_empty()) {
            return Err(StudyError::bad(format!("scenarios[{i}]"), "empty name"));
        }
        finite_list("delays", &self.delays_ms, 10_000.0)?;
        finite_list("losses", &self.losses_pct, 100.0)?;
        if !(self.jitter_pct.is_finite() && (0.0..=100.0).contains(&self.jitter_pct)) {
            return Err(StudyError::bad("jitter_pct", format!("{} must be finite and in [0, 100]", self.jitter_pct)));
        }
        if self.runs == 0 {
            return Err(StudyError::bad("runs", "must be >= 1"));
        }
        crate::error::positive("duration", self.duration_s)?;
        if let Some(p) = self.rt_priority.filter(|p| !(1..=99).contains(p)) {
            return Err(StudyError::bad("rt_priority", format!("{p} must be in 1..=99")));
        }
        Ok(())
    }

    /// The (scenario, delay, loss) cells in run order (scenario-major, then delay, then loss).
    pub fn cells(&self) -> Vec<(String, f64, f64)> {
        let mut out = Vec::new();
        for sc in &self.scenarios {
            for (i, &d) in self.delays_ms.iter().enumerate() {
                for (j, &p) in self.losses_pct.iter().enumerate() {
                    if self.grid == Grid::Cross || i == 0 || j == 0 {
                        out.push((sc.clone(), d, p));
                    }
                }
            }
        }
        out
    }
}

/// One run to do.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunSpec {
    pub scenario: String,
    pub delay_ms: f64,
    pub jitter_pct: f64,
    pub loss_pct: f64,
    /// The wire seed (0..runs).
    pub seed: u64,
    pub duration_s: f64,
    /// The worker that runs it (0..jobs): the caller gives each worker its own DDS domain.
    pub worker: usize,
}

/// What one run gave.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    pub seed: u64,
    /// Every node stopped cleanly and the bag succeeded by the study's definition.
    pub success: bool,
    /// The first unmet condition of the definition, or why there is no verdict.
    pub failure: Option<String>,
    pub time_to_reach_s: Option<f64>,
    pub stayed_from_s: Option<f64>,
    pub int_u2: Option<f64>,
    pub latency_median_ms: Option<f64>,
    pub latency_p99_ms: Option<f64>,
    pub missed_deadlines: Option<usize>,
    pub stale_periods: Option<usize>,
    pub frames_forwarded: Option<u64>,
    pub frames_dropped: Option<u64>,
    pub wall_s: f64,
    /// The run folder (its bag is `<run_dir>/<scenario>/`).
    pub run_dir: Option<String>,
    /// Every latency of the run [ms] (pooled per cell; not written to the file).
    #[serde(skip)]
    pub latencies_ms: Vec<f64>,
}

/// One cell of the grid, aggregated over its runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub scenario: String,
    pub delay_ms: f64,
    pub jitter_pct: f64,
    pub loss_pct: f64,
    pub runs: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Mean ∫u² dt over the successful runs [N²m²s].
    pub int_u2_mean: Option<f64>,
    /// Pooled latency of every run of the cell [ms].
    pub latency_median_ms: Option<f64>,
    pub latency_p99_ms: Option<f64>,
    /// The latest start of the final stay among the successful runs [s].
    pub stayed_from_max_s: Option<f64>,
    pub results: Vec<RunOutcome>,
}

/// The whole sweep (`sweep.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepResult {
    pub spec: SweepSpec,
    pub jobs: usize,
    /// Wall time of the whole sweep [s].
    pub wall_s: f64,
    /// `/proc/loadavg` (1-minute) before and after.
    pub load_before: Option<f64>,
    pub load_after: Option<f64>,
    pub cells: Vec<Cell>,
}

/// The 1-minute load average (`/proc/loadavg`), when readable.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

/// Nearest-rank percentile `p` ∈ (0, 1] of sorted values.
pub fn nearest_rank(sorted: &[f64], p: f64) -> Option<f64> {
    let n = sorted.len();
    (n > 0).then(|| sorted[((p * n as f64).ceil() as usize).clamp(1, n) - 1])
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = v.collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn aggregate(spec: &SweepSpec, (scenario, d, p): &(String, f64, f64), results: Vec<RunOutcome>) -> Cell {
    let successes = results.iter().filter(|r| r.success).count();
    let mut lat: Vec<f64> =
        results.iter().flat_map(|r| r.latencies_ms.iter().copied()).filter(|l| l.is_finite()).collect();
    lat.sort_by(f64::total_cmp);
    let ok = || results.iter().filter(|r| r.success);
    Cell {
        scenario: scenario.clone(),
        delay_ms: *d,
        jitter_pct: spec.jitter_pct,
        loss_pct: *p,
        runs: results.len(),
        successes,
        success_rate: successes as f64 / results.len().max(1) as f64,
        int_u2_mean: mean(ok().filter_map(|r| r.int_u2)),
        latency_median_ms: nearest_rank(&lat, 0.5),
        latency_p99_ms: nearest_rank(&lat, 0.99),
        stayed_from_max_s: ok().filter_map(|r| r.stayed_from_s).max_by(f64::total_cmp),
        results,
    }
}

/// Run the sweep, `jobs` runs at a time. `runner` does one run (it must not panic: a run that
/// cannot be done is an outcome with `success: false` and its `failure`); `progress` is called
/// after each run with the number done and the total.
pub fn run_sweep(
    spec: &SweepSpec,
    jobs: usize,
    runner: &(dyn Fn(&RunSpec) -> RunOutcome + Sync),
    progress: &(dyn Fn(usize, usize, &RunSpec, &RunOutcome) + Sync),
) -> Result<SweepResult> {
    spec.validate()?;
    if jobs == 0 {
        return Err(StudyError::bad("jobs", "must be >= 1"));
    }
    let cells = spec.cells();
    let todo: Vec<RunSpec> = cells
        .iter()
        .flat_map(|(sc, d, p)| {
            (0..spec.runs as u64).map(move |seed| RunSpec {
                scenario: sc.clone(),
                delay_ms: *d,
                jitter_pct: spec.jitter_pct,
                loss_pct: *p,
                seed,
                duration_s: spec.duration_s,
                worker: 0,
            })
        })
        .collect();
    let load_before = load_average();
    let started = std::time::Instant::now();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<RunOutcome>>> = todo.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for worker in 0..jobs.min(todo.len()) {
            let (todo, slots, next, done) = (&todo, &slots, &next, &done);
            s.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(run) = todo.get(i) else { break };
                let run = RunSpec { worker, ..run.clone() };
                let mut out = runner(&run);
                out.seed = run.seed;
                let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                progress(n, todo.len(), &run, &out);
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
            });
        }
    });
    let mut outcomes = slots.into_iter().map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()));
    let cells = cells
        .iter()
        .map(|c| {
            let rs = (0..spec.runs)
                .map(|_| {
                    outcomes.next().flatten().unwrap_or_else(|| RunOutcome {
                        failure: Some("the run never reported".into()),
                        ..Default::default()
                    })
                })
                .collect();
            aggregate(spec, c, rs)
        })
        .collect();
    Ok(SweepResult {
        spec: spec.clone(),
        jobs,
        wall_s: started.elapsed().as_secs_f64(),
        load_before,
        load_after: load_average(),
        cells,
    })
}

fn opt(v: Option<f64>, p: usize) -> String {
    v.map_or("—".into(), |v| format!("{v:.p$}"))
}

/// The table: one row per cell.
pub fn table_markdown(r: &SweepResult) -> String {
    let mut md = String::from(
        "| scenario | delay [ms] | loss [%] | success | mean ∫u² dt [N²m²s] | latency median [ms] | p99 [ms] | \
         latest stay start [s] |\n|---|---|---|---|---|---|---|---|\n",
    );
    for c in &r.cells {
        md.push_str(&format!(
            "| {} | {} | {} | {}/{} | {} | {} | {} | {} |\n",
            c.scenario,
            c.delay_ms,
            c.loss_pct,
            c.successes,
            c.runs,
            opt(c.int_u2_mean, 2),
            opt(c.latency_median_ms, 2),
            opt(c.latency_p99_ms, 2),
            opt(c.stayed_from_max_s, 2)
        ));
    }
    md
}

/// Lines of one panel: for each value of the fixed axis that has ≥ 2 cells along the other.
fn lines(cells: &[&Cell], by_delay: bool, y: fn(&Cell) -> Option<f64>) -> Vec<Series> {
    let key = |c: &Cell| if by_delay { c.loss_pct } else { c.delay_ms };
    let xk = |c: &Cell| if by_delay { c.delay_ms } else { c.loss_pct };
    let mut fixed: Vec<f64> = cells.iter().map(|c| key(c)).collect();
    fixed.sort_by(f64::total_cmp);
    fixed.dedup();
    let mut out = Vec::new();
    for (i, f) in fixed.iter().enumerate() {
        let mut pts: Vec<(f64, f64)> =
            cells.iter().filter(|c| key(c) == *f).filter_map(|c| Some((xk(c), y(c)?))).collect();
        if pts.len() < 2 {
            continue;
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let name = if by_delay { format!("loss {f} %") } else { format!("delay {f} ms") };
        out.push(
            Series::line(name, pts.iter().map(|p| p.0).collect(), pts.iter().map(|p| p.1).collect())
                .with_color(palette(i)),
        );
    }
    out
}

/// The plot (SVG or PNG by `path`'s extension): per scenario, success rate and mean ∫u² dt
/// against the delay (one line per loss) and against the loss (one line per delay).
pub fn plot(r: &SweepResult, path: &Path) -> Result<PathBuf> {
    let mut panels = Vec::new();
    for sc in &r.spec.scenarios {
        let cells: Vec<&Cell> = r.cells.iter().filter(|c| &c.scenario == sc).collect();
        for by_delay in [true, false] {
            let x = if by_delay { "one-way delay [ms]" } else { "frame loss [%]" };
            let mut rate = Panel::new(format!("{sc}: success rate"), x, "success rate").y_range(0.0, 1.05);
            for s in lines(&cells, by_delay, |c| Some(c.success_rate)) {
                rate = rate.with(s);
            }
            let mut energy = Panel::new(format!("{sc}: mean ∫u² dt (successes)"), x, "∫u² dt [N²m²s]");
            for s in lines(&cells, by_delay, |c| c.int_u2_mean) {
                energy = energy.with(s);
            }
            panels.push(rate);
            panels.push(energy);
        }
    }
    let title = format!(
        "two hosts, real time: {} run(s) per cell, {} s each, jitter {} % of the delay",
        r.spec.runs, r.spec.duration_s, r.spec.jitter_pct
    );
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
    }
    save_panels(path, &title, &panels, 2)?;
    Ok(path.to_path_buf())
}

/// Write `sweep.json`, `sweep.md` and `sweep.svg` into `dir`; returns their paths.
pub fn write_outputs(r: &SweepResult, dir: &Path) -> Result<[PathBuf; 3]> {
    std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
    let json = dir.join("sweep.json");
    let text = serde_json::to_string_pretty(r).map_err(|e| StudyError::io(&json, e))?;
    std::fs::write(&json, text).map_err(|e| StudyError::io(&json, e))?;
    let md = dir.join("sweep.md");
    std::fs::write(&md, table_markdown(r)).map_err(|e| StudyError::io(&md, e))?;
    let svg = plot(r, &dir.join("sweep.svg"))?;
    Ok([json, md, svg])
}

/// Read a sweep result: `path` is `sweep.json` or the folder holding it.
pub fn read(path: &Path) -> Result<SweepResult> {
    let file = if path.is_dir() { path.join("sweep.json") } else { path.to_path_buf() };
    let text = std::fs::read_to_string(&file).map_err(|e| StudyError::io(&file, e))?;
    serde_json::from_str(&text).map_err(|e| StudyError::io(&file, format!("not a sweep result: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_grid_goes_through_the_zero_cell_and_cross_covers_every_pair() {
        let s = SweepSpec { scenarios: vec!["a".into()], ..Default::default() };
        let axes = s.cells();
        assert_eq!(axes.len(), 5 + 4 - 1);
        assert!(axes.iter().all(|(_, d, p)| *d == 0.0 || *p == 0.0));
        let cross = SweepSpec { grid: Grid::Cross, ..s }.cells();
        assert_eq!(cross.len(), 20);
    }

    #[test]
    fn bad_fields_are_named() {
        let bad = |f: &dyn Fn(&mut SweepSpec), field: &str| {
            let mut s = SweepSpec::default();
            f(&mut s);
            let e = s.validate().unwrap_err().to_string();
            assert!(e.starts_with(field), "{e} should name {field}");
        };
        bad(&|s| s.delays_ms = vec![0.0, -1.0], "delays[1]");
        bad(&|s| s.delays_ms = vec![f64::NAN], "delays[0]");
        bad(&|s| s.losses_pct = vec![], "losses");
        bad(&|s| s.losses_pct = vec![f64::INFINITY], "losses[0]");
        bad(&|s| s.runs = 0, "runs");
        bad(&|s| s.scenarios = vec![], "scenarios");
        bad(&|s| s.duration_s = 0.0, "duration");
        let e = run_sweep(&SweepSpec::default(), 0, &|_| RunOutcome::default(), &|_, _, _, _| {}).unwrap_err();
        assert!(e.to_string().starts_with("jobs"), "{e}");
    }

    #[test]
    fn every_run_is_done_once_and_aggregated_in_its_cell() {
        let s = SweepSpec { scenarios: vec!["a".into(), "b".into()], runs: 3, ..Default::default() };
        let runner = |r: &RunSpec| RunOutcome {
            success: r.delay_ms < 10.0 && r.seed != 2,
            int_u2: Some(r.delay_ms + r.loss_pct),
            latencies_ms: vec![r.delay_ms * 2.0 + r.seed as f64],
            ..Default::default()
        };
        let calls = AtomicUsize::new(0);
        let r = run_sweep(&s, 3, &runner, &|_, _, _, _| {
            calls.fetch_add(1, Ordering::SeqCst);
        })
        .unwrap();
        assert_eq!(calls.load(Ordering::SeqCst), 2 * 8 * 3);
        for c in &r.cells {
            assert_eq!(c.results.iter().map(|o| o.seed).collect::<Vec<_>>(), vec![0, 1, 2]);
            assert_eq!(c.successes, if c.delay_ms < 10.0 { 2 } else { 0 });
            // Latencies 2D + {0, 1, 2}: nearest-rank median 2D + 1, p99 2D + 2.
            assert_eq!(c.latency_median_ms, Some(2.0 * c.delay_ms + 1.0));
            assert_eq!(c.latency_p99_ms, Some(2.0 * c.delay_ms + 2.0));
            assert_eq!(c.int_u2_mean.is_some(), c.successes > 0);
        }
        let md = table_markdown(&r);
        assert_eq!(md.lines().count(), 2 + r.cells.len());
    }
}
