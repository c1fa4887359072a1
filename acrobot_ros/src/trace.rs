//! Per-hop timestamps of the real-time graph (`acrobot run S --realtime --hop-trace`).
//!
//! With `ACROBOT_HOP_TRACE=DIR` in its environment, a node records named events, each with the
//! stamp of the state it concerns and the host's `CLOCK_MONOTONIC` time (every process of a
//! one-host run reads the same clock, so times of different processes compare), in memory, and
//! writes them at exit to `DIR/<node>.csv` (`event,stamp_ns,mono_ns`). Without the variable
//! [`HopTrace::mark`] is a no-op (one branch).
//!
//! The events (stamp s = the state's stamp):
//!
//! | node | event | when |
//! |---|---|---|
//! | simulator | `due` | the wall time the state is stamped with (loop start + t_k) |
//! | simulator | `pub` / `pubbed` | before its `/joint_states` write / after it and the `/tf`, `/clock` writes |
//! | simulator | `cmd` | the first command answering s arrives |
//! | estimator, controller | `recv` / `sent` | the state taken / the answer written (both writes) |
//! | switcher | `recv` | the state taken |
//! | switcher | `cand<i>` | candidate i's answer to s taken (in real time a candidate the rule does not need is taken only at the next state: its segment then spans a period) |
//! | switcher | `decided` / `sent` | the decision made / the command written |
//!
//! [`breakdown`] joins the files by stamp and gives, for every consecutive pair of events
//! along the chain, the distribution (median, p99 over the states that have both) of the time
//! between them [µs]: e.g. `simulator.pub → lqr.recv` is the DDS hop (write path, the event loops
//! of both participants, the reader's wake-up), `lqr.recv → lqr.sent` the controller's compute and
//! writes, `hybrid_switcher.recv → hybrid_switcher.decided` the wait for the candidates.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use acrobot_msgs::Time;
use serde::Serialize;

use crate::simulator::RoundTrip;

/// The environment variable naming the trace directory.
pub const ENV: &str = "ACROBOT_HOP_TRACE";

/// `CLOCK_MONOTONIC` now [ns].
pub fn mono_ns() -> i64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

/// A stamp in ns.
pub fn stamp_ns(s: &Time) -> i64 {
    i64::from(s.sec) * 1_000_000_000 + i64::from(s.nanosec)
}

/// One node's event buffer (see the module docs).
pub struct HopTrace {
    file: Option<PathBuf>,
    events: Vec<(&'static str, i64, i64)>,
}

impl HopTrace {
    /// Trace node `node` when [`ENV`] is set (and non-empty), else a no-op.
    pub fn from_env(node: &str) -> Self {
        let file =
            std::env::var_os(ENV).filter(|d| !d.is_empty()).map(|d| PathBuf::from(d).join(format!("{node}.csv")));
        Self { file, events: Vec::new() }
    }

    pub fn enabled(&self) -> bool {
        self.file.is_some()
    }

    /// Record `event` for the state stamped `s`, now.
    pub fn mark(&mut self, event: &'static str, s: &Time) {
        if self.file.is_some() {
            self.events.push((event, stamp_ns(s), mono_ns()));
        }
    }

    /// Record `event` for the state stamped `s` at monotonic time `at_ns`.
    pub fn mark_at(&mut self, event: &'static str, s: &Time, at_ns: i64) {
        if self.file.is_some() {
            self.events.push((event, stamp_ns(s), at_ns));
        }
    }

    /// Write the file (called on drop too; a failure is reported on stderr: the trace is a
    /// measurement aid, never a reason for a node to fail).
    pub fn flush(&mut self) {
        let Some(path) = &self.file else { return };
        let mut text = String::from("event,stamp_ns,mono_ns\n");
        for (e, s, m) in self.events.drain(..) {
            text.push_str(&format!("{e},{s},{m}\n"));
        }
        if let Some(d) = path.parent() {
            let _ = std::fs::create_dir_all(d);
        }
        if let Err(e) = std::fs::write(path, text) {
            eprintln!("hop trace {}: {e}", path.display());
        }
    }
}

impl Drop for HopTrace {
    fn drop(&mut self) {
        if !self.events.is_empty() {
            self.flush();
        }
    }
}

/// One segment of the chain: the time from `from` to `to` for the states that have both [µs].
#[derive(Clone, Debug, Serialize)]
pub struct Segment {
    pub from: String,
    pub to: String,
    pub us: RoundTrip,
}

/// Events by (node.event) → stamp → time [ns].
pub type Events = HashMap<String, HashMap<i64, i64>>;

/// Read every `*.csv` of a trace directory (the first time of an event per stamp).
pub fn read_dir(dir: &Path) -> std::io::Result<Events> {
    let mut out: Events = HashMap::new();
    for entry in std::fs::read_dir(dir)? {
        let p = entry?.path();
        if p.extension().is_none_or(|e| e != "csv") {
            continue;
        }
        let node = p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        for line in std::fs::read_to_string(&p)?.lines().skip(1) {
            let mut f = line.split(',');
            let (Some(e), Some(s), Some(m)) = (f.next(), f.next(), f.next()) else { continue };
            let (Ok(s), Ok(m)) = (s.parse::<i64>(), m.parse::<i64>()) else { continue };
            out.entry(format!("{node}.{e}")).or_default().entry(s).or_insert(m);
        }
    }
    Ok(out)
}

/// The segments `chain[i] → chain[i+1]` (names `node.event`), over the stamps that have both.
pub fn breakdown(events: &Events, chain: &[String]) -> Vec<Segment> {
    chain
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (events.get(&w[0])?, events.get(&w[1])?);
            let d: Vec<f64> = a.iter().filter_map(|(s, ta)| b.get(s).map(|tb| (tb - ta) as f64 * 1e-3)).collect();
            Some(Segment { from: w[0].clone(), to: w[1].clone(), us: RoundTrip::of(d)? })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_round_trip_and_breakdown() {
        let dir = std::env::temp_dir().join(format!("acrobot_trace_test_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut a = HopTrace { file: Some(dir.join("a.csv")), events: Vec::new() };
        let mut b = HopTrace { file: Some(dir.join("b.csv")), events: Vec::new() };
        for k in 0..100i64 {
            let s = crate::stamp::stamp(k as f64 * 0.02);
            a.mark_at("pub", &s, 1_000_000 * k);
            // b receives 10 + k µs later; state 7 never arrives at b.
            if k != 7 {
                b.mark_at("recv", &s, 1_000_000 * k + 10_000 + 1000 * k);
            }
        }
        a.flush();
        b.flush();
        let ev = read_dir(&dir).unwrap();
        let seg = breakdown(&ev, &["a.pub".to_string(), "b.recv".to_string(), "c.none".to_string()]);
        assert_eq!(seg.len(), 1, "a missing node gives no segment");
        assert_eq!(seg[0].us.n, 99);
        assert_eq!(seg[0].us.max, 10.0 + 99.0);
        let none = HopTrace { file: None, events: Vec::new() };
        assert!(!none.enabled());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
