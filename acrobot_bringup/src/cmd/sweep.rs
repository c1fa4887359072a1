//! `acrobot sweep [--scenarios A,B] [--delays 0,2,5,10,20] [--losses 0,1,5,10] [--grid axes|cross]
//! [--runs N] [--jobs J] [--duration S] [--jitter-pct J] [--rt-priority P] [--json] --out DIR`: the two-host sweep of
//! issue 16 in real time (see `acrobot_study::sweep` for the grid, the schedule and the outputs).
//!
//! Every input is checked before any process starts (the lists, runs, jobs, duration, every
//! scenario file and its placement, every wire configuration; exit 2 naming the field). Then,
//! inside a private network namespace (the command re-runs itself in one unless `ACROBOT_NETNS=1`),
//! `jobs` runs at a time, each one `acrobot --json run SCENARIO --two-hosts --realtime --delay-ms D
//! --jitter-pct J --loss-pct P --wire-seed k --duration S` in its own pair of host namespaces and
//! wire (`acrobot_wire`), with `ROS_DOMAIN_ID` = 1 + the worker's index (the graphs are apart
//! anyway). Its verdict is the one `acrobot run` reports from the recorder's bag (the study's
//! success definition); the latencies are read back from the same bag. A run that overruns its
//! duration by [`OVERRUN_S`] is killed and counted as a failure. Writes `DIR/sweep.json`,
//! `DIR/sweep.md`, `DIR/sweep.svg` and the runs under `DIR/runs/`; prints the table (or, with
//! `--json`, the whole result).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use acrobot_ros::launch::Scenario;
use acrobot_study::sweep::{self, Grid, RunOutcome, RunSpec, SweepSpec};
use anyhow::Context;
use bags::reader::ReadRun;
use indicatif::{ProgressBar, ProgressStyle};

use crate::common::{parse_list, Common};

/// A run still going this long after its simulated duration is killed [s].
pub const OVERRUN_S: f64 = 90.0;

/// Parallel runs by default: four graphs at a time on this 2-core machine held the one-host result in the
/// (0 ms, 0 %) cell and fit the 15-minute budget (BENCHMARKS.md "Two hosts").
pub const DEFAULT_JOBS: usize = 4;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenarios (names from acrobot_bringup/scenarios/ or TOML files), comma-separated.
    #[arg(long, default_value = "hybrid_mpc_lqr_composed,hybrid_rl_composed")]
    pub scenarios: String,
    /// One-way delays of the wire [ms], comma-separated.
    #[arg(long, default_value = "0,2,5,10,20", allow_hyphen_values = true)]
    pub delays: String,
    /// Frame loss probabilities [%], comma-separated.
    #[arg(long, default_value = "0,1,5,10", allow_hyphen_values = true)]
    pub losses: String,
    /// `axes`: the delays at the first loss and the losses at the first delay; `cross`: every pair.
    #[arg(long, default_value = "axes")]
    pub grid: String,
    /// Jitter: uniform on D ± J, J = this percentage of D.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub jitter_pct: f64,
    /// Runs per cell (wire seeds 0..N).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Runs at a time (each with its own two hosts and wire).
    #[arg(long, default_value_t = DEFAULT_JOBS)]
    pub jobs: usize,
    /// Simulated duration of each run [s].
    #[arg(long, default_value_t = sweep::DEFAULT_DURATION_S, allow_hyphen_values = true)]
    pub duration: f64,
    /// Every node of every run at SCHED_FIFO priority P (1..=99; needs CAP_SYS_NICE), as `acrobot run
    /// --rt-priority`.
    #[arg(long, allow_hyphen_values = true)]
    pub rt_priority: Option<i64>,
}

fn bad(field: &str, reason: impl Into<String>) -> anyhow::Error {
    acrobot_study::StudyError::bad(field, reason).into()
}

/// The spec from the arguments, every field checked (scenario files and wire values too).
pub fn spec(args: &Args) -> anyhow::Result<SweepSpec> {
    let list = |s: &str, f: &str| {
        parse_list(s, f).map_err(|e| bad(f, e.to_string().trim_start_matches(&format!("{f}: ")).to_string()))
    };
    let s = SweepSpec {
        scenarios: args.scenarios.split(',').map(|s| s.trim().to_string()).collect(),
        delays_ms: if args.delays.trim().is_empty() { vec![] } else { list(&args.delays, "delays")? },
        losses_pct: if args.losses.trim().is_empty() { vec![] } else { list(&args.losses, "losses")? },
        jitter_pct: args.jitter_pct,
        grid: Grid::parse(&args.grid)?,
        runs: args.runs,
        duration_s: args.duration,
        rt_priority: args.rt_priority,
    };
    s.validate()?;
    if args.jobs == 0 {
        return Err(bad("jobs", "must be >= 1"));
    }
    for (i, name) in s.scenarios.iter().enumerate() {
        let file = super::run::scenario_path(name);
        let sc = Scenario::load(&file).with_context(|| format!("scenarios[{i}]: {}", file.display()))?;
        crate::two_hosts::placement(&sc).with_context(|| format!("scenarios[{i}]: {}", file.display()))?;
    }
    for (_, d, p) in s.cells() {
        crate::two_hosts::wire_config(d, s.jitter_pct, p, 0)?;
    }
    Ok(s)
}

fn run_dir_of(out: &Path, r: &RunSpec) -> PathBuf {
    out.join("runs").join(&r.scenario).join(format!("d{}_p{}_s{}", r.delay_ms, r.loss_pct, r.seed))
}

/// Wait for `child` until `deadline`; kill it past that.
fn wait_or_kill(child: &mut std::process::Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(s)) => return Some(s),
            Ok(None) if start.elapsed() < limit => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
        }
    }
}

/// One run of the sweep: `acrobot run … --two-hosts --realtime` as a child process.
pub fn one_run(exe: &Path, out: &Path, r: &RunSpec, rt_priority: Option<i64>) -> RunOutcome {
    let dir = run_dir_of(out, r);
    let fail = |why: String, wall_s: f64| RunOutcome { failure: Some(why), wall_s, ..Default::default() };
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return fail(format!("cannot create {}: {e}", dir.display()), 0.0);
    }
    let (stdout, stderr) = (dir.join("run.json"), dir.join("run.log"));
    let files = std::fs::File::create(&stdout).and_then(|o| Ok((o, std::fs::File::create(&stderr)?)));
    let Ok((o, e)) = files else { return fail("cannot create the run's output files".into(), 0.0) };
    let mut cmd = Command::new(exe);
    cmd.arg("--json").arg("--out").arg(&dir).arg("run").arg(&r.scenario).arg("--two-hosts").arg("--realtime");
    cmd.args(["--delay-ms", &r.delay_ms.to_string(), "--jitter-pct", &r.jitter_pct.to_string()]);
    cmd.args(["--loss-pct", &r.loss_pct.to_string(), "--wire-seed", &r.seed.to_string()]);
    cmd.args(["--duration", &r.duration_s.to_string()]);
    if let Some(p) = rt_priority {
        cmd.args(["--rt-priority", &p.to_string()]);
    }
    cmd.env("ROS_DOMAIN_ID", (1 + r.worker % 200).to_string());
    cmd.stdin(Stdio::null()).stdout(o).stderr(e);
    let started = Instant::now();
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return fail(format!("cannot start {}: {e}", exe.display()), 0.0),
    };
    let status = wait_or_kill(&mut child, Duration::from_secs_f64(r.duration_s + OVERRUN_S));
    let wall_s = started.elapsed().as_secs_f64();
    let text = std::fs::read_to_string(&stdout).unwrap_or_default();
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text.lines().last().unwrap_or("")) else {
        let log = std::fs::read_to_string(&stderr).unwrap_or_default();
        let last = log.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string();
        let why = match status {
            None => format!("killed after {wall_s:.0} s (over duration + {OVERRUN_S} s)"),
            Some(_) => format!("no JSON report: {last}"),
        };
        return fail(why, wall_s);
    };
    outcome(&v, wall_s)
}

/// A run's outcome from `acrobot run --two-hosts --json` (and its bag, for the latencies).
fn outcome(v: &serde_json::Value, wall_s: f64) -> RunOutcome {
    let m = &v["metrics"];
    let t = &m["timing"];
    let ms = |x: &serde_json::Value| x.as_f64().map(|s| s * 1e3);
    let sum = |k: &str| Some(v["wire"]["a_to_b"][k].as_u64()? + v["wire"]["b_to_a"][k].as_u64()?);
    let run_dir = v["run"]["run_dir"].as_str().map(String::from);
    let scenario = v["run"]["scenario"].as_str().unwrap_or("");
    let latencies_ms = run_dir
        .as_ref()
        .and_then(|d| bags::reader::RunSeries::read(&Path::new(d).join(scenario)).ok())
        .map(|s| s.sim_status.iter().flat_map(|x| x.latency.iter().map(|l| l * 1e3)).collect())
        .unwrap_or_default();
    let failure = if v["success"].as_bool() == Some(true) {
        None
    } else if !m.is_null() && m["failure"].is_null() {
        // The bag succeeded but a node did not stop cleanly.
        Some(format!("launch: {}", v["run"]["nodes"]))
    } else if !m.is_null() {
        Some(m["failure"].to_string().trim_matches('"').to_string())
    } else {
        Some(v["problem"].as_str().unwrap_or("no metrics").to_string())
    };
    RunOutcome {
        seed: 0,
        success: v["success"].as_bool().unwrap_or(false),
        failure,
        time_to_reach_s: m["time_to_reach_s"].as_f64(),
        stayed_from_s: m["stayed_from_s"].as_f64(),
        int_u2: m["int_u2"].as_f64(),
        latency_median_ms: ms(&t["latency_median_s"]),
        latency_p99_ms: ms(&t["latency_p99_s"]),
        missed_deadlines: t["missed_deadlines"].as_u64().map(|x| x as usize),
        stale_periods: t["stale_periods"].as_u64().map(|x| x as usize),
        frames_forwarded: sum("forwarded"),
        frames_dropped: sum("dropped"),
        wall_s,
        run_dir,
        latencies_ms,
    }
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let spec = spec(args)?;
    let exe = std::env::current_exe().context("cannot locate the acrobot executable")?;
    crate::netns::ensure_private_netns_always()?;
    let out = common.out_dir()?.to_path_buf();
    let total = spec.cells().len() * spec.runs;
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("sweep [{bar:40}] {pos}/{len} runs {elapsed} (eta {eta}) {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    if common.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let runner = |r: &RunSpec| one_run(&exe, &out, r, spec.rt_priority);
    let progress = |_done: usize, _total: usize, r: &RunSpec, o: &RunOutcome| {
        bar.inc(1);
        bar.set_message(format!(
            "{} {} ms {} % #{}: {}",
            r.scenario,
            r.delay_ms,
            r.loss_pct,
            r.seed,
            if o.success { "ok" } else { o.failure.as_deref().unwrap_or("failed") }
        ));
    };
    let result = sweep::run_sweep(&spec, args.jobs, &runner, &progress)?;
    bar.finish();
    let [json, md, svg] = sweep::write_outputs(&result, &out)?;
    common.note(format!("wrote {}, {}, {}", json.display(), md.display(), svg.display()));
    common.emit(&serde_json::to_value(&result)?, || {
        format!(
            "{}two-host sweep: {} cells × {} runs, {} at a time{}, {:.1} s wall (load {} → {})",
            sweep::table_markdown(&result),
            result.cells.len(),
            spec.runs,
            result.jobs,
            spec.rt_priority.map_or(String::new(), |p| format!(" at SCHED_FIFO {p}")),
            result.wall_s,
            result.load_before.map_or("?".into(), |l| format!("{l:.2}")),
            result.load_after.map_or("?".into(), |l| format!("{l:.2}"))
        )
    });
    Ok(())
}
