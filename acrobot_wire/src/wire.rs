//! The emulated wire: whole Ethernet frames moved between two TAP devices with a one-way delay,
//! jitter and loss, independently in each direction.
//!
//! Per direction a reader thread takes each frame the kernel sends out of TAP A at time `a_k`
//! (the moment `read(2)` returns it) and a writer thread hands it to TAP B at
//!
//! ```text
//!   d_k = max( a_k + max(0, D + j_k),  d_{k-1} )      j_k ~ Uniform[-J, +J],  J = D · jitter_pct / 100
//! ```
//!
//! unless it is dropped: frame k is lost with probability p = `loss_pct / 100`, independently
//! (Bernoulli), drawn from a PCG-64 generator seeded with `seed` and the direction (a second
//! generator, seeded the same way, draws the jitter, so a loss pattern does not depend on the
//! jitter setting). The `max` with `d_{k-1}` keeps FIFO order: the wire never reorders (one
//! cable, unlike netem's default which reorders under jitter); a frame that follows a late one
//! closely is delayed to just after it. With D = 0 frames are forwarded as soon as read.
//! The writer sleeps until `d_k` (Linux hrtimer sleep, ~0.1 ms late at most on an idle core)
//! and records the achieved delay `write time − a_k`, reported as [`DirStats`] (median, p99).
//!
//! Bounded: the threads poll with a 20 ms timeout and stop when the [`Wire`] is stopped or
//! dropped; they are threads of the process that made the wire, so they end with it.

use std::collections::VecDeque;
use std::os::fd::RawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::Serialize;

use crate::tap::{poll_readable, read_frame, write_frame, Tap};
use crate::{Result, WireError};

/// At most this many delay samples are kept per direction (the rest are counted only).
const MAX_SAMPLES: usize = 2_000_000;

/// The impairments of the wire (the same in both directions).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WireConfig {
    /// One-way delay D [ms], ≥ 0.
    pub delay_ms: f64,
    /// Jitter half-width as a percentage of D (uniform on D ± J), 0..=100.
    pub jitter_pct: f64,
    /// Frame loss probability [%], 0..=100.
    pub loss_pct: f64,
    /// Seed of the loss and jitter generators.
    pub seed: u64,
    /// `SCHED_FIFO` priority 1..=99 of the forwarding threads (needs CAP_SYS_NICE); `None`: the
    /// normal scheduler. Real-time nodes need it: the wire is on their path, and at normal priority
    /// their own real-time threads would starve it.
    pub rt_priority: Option<i32>,
}

impl Default for WireConfig {
    fn default() -> Self {
        Self { delay_ms: 0.0, jitter_pct: 10.0, loss_pct: 0.0, seed: 0, rt_priority: None }
    }
}

impl WireConfig {
    /// Every field in range, else [`WireError::BadField`] naming it.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, v: f64, range: &str| WireError::BadField {
            field: field.into(),
            reason: format!("{v} must be finite and {range}"),
        };
        if !(self.delay_ms.is_finite() && self.delay_ms >= 0.0) {
            return Err(bad("delay_ms", self.delay_ms, ">= 0"));
        }
        if self.delay_ms > 10_000.0 {
            return Err(bad("delay_ms", self.delay_ms, "<= 10000 (10 s)"));
        }
        if !(self.jitter_pct.is_finite() && (0.0..=100.0).contains(&self.jitter_pct)) {
            return Err(bad("jitter_pct", self.jitter_pct, "in 0..=100"));
        }
        if !(self.loss_pct.is_finite() && (0.0..=100.0).contains(&self.loss_pct)) {
            return Err(bad("loss_pct", self.loss_pct, "in 0..=100"));
        }
        if let Some(p) = self.rt_priority.filter(|p| !(1..=99).contains(p)) {
            return Err(WireError::BadField { field: "rt_priority".into(), reason: format!("{p} must be in 1..=99") });
        }
        Ok(())
    }
}

/// What one direction of the wire did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct DirStats {
    /// Frames read from the sending TAP.
    pub frames_in: u64,
    /// Frames written to the receiving TAP.
    pub forwarded: u64,
    /// Frames dropped by the loss model.
    pub dropped: u64,
    /// Frames the receiving TAP refused (interface down).
    pub write_errors: u64,
    /// Achieved one-way delay (read → write) [ms]: median, 99th percentile, mean, max.
    pub delay_median_ms: Option<f64>,
    pub delay_p99_ms: Option<f64>,
    pub delay_mean_ms: Option<f64>,
    pub delay_max_ms: Option<f64>,
    #[serde(skip)]
    samples_us: Vec<u32>,
}

impl DirStats {
    fn finish(&mut self) {
        let mut s = std::mem::take(&mut self.samples_us);
        if s.is_empty() {
            return;
        }
        s.sort_unstable();
        let q = |p: f64| f64::from(s[((s.len() - 1) as f64 * p).round() as usize]) / 1000.0;
        self.delay_median_ms = Some(q(0.5));
        self.delay_p99_ms = Some(q(0.99));
        self.delay_max_ms = Some(q(1.0));
        self.delay_mean_ms = Some(s.iter().map(|&v| f64::from(v)).sum::<f64>() / s.len() as f64 / 1000.0);
    }
}

/// Both directions, named by the namespaces the TAPs are in.
#[derive(Clone, Debug, Serialize)]
pub struct WireStats {
    pub config: WireConfig,
    /// "a → b" (e.g. plant → brain).
    pub a_to_b: DirStats,
    pub b_to_a: DirStats,
    /// Whether the kernel has netem (reported; the emulated wire is used either way).
    pub netem_available: Option<bool>,
}

/// A running wire between two TAP devices.
pub struct Wire {
    config: WireConfig,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    stats: [Arc<Mutex<DirStats>>; 2],
    _taps: [Arc<Tap>; 2],
}

impl Wire {
    /// Start forwarding between `a` and `b` with `config` (validated first).
    pub fn start(a: Tap, b: Tap, config: WireConfig) -> Result<Self> {
        config.validate()?;
        let a = Arc::new(a);
        let b = Arc::new(b);
        let stop = Arc::new(AtomicBool::new(false));
        let stats = [Arc::new(Mutex::new(DirStats::default())), Arc::new(Mutex::new(DirStats::default()))];
        let mut threads = Vec::new();
        for (dir, (from, to)) in [(a.clone(), b.clone()), (b.clone(), a.clone())].into_iter().enumerate() {
            let (tx, rx) = mpsc::channel::<Frame>();
            let st = stats[dir].clone();
            let stop_r = stop.clone();
            let seed = config.seed ^ (dir as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let from_c = from.clone();
            threads.push(
                std::thread::Builder::new()
                    .name(format!("wire-read-{dir}"))
                    .spawn(move || {
                        fifo(config.rt_priority);
                        reader(from_c.raw(), config, seed, tx, stop_r, st)
                    })
                    .map_err(|source| WireError::Os { what: "spawn wire thread".into(), source })?,
            );
            let st = stats[dir].clone();
            let to_c = to.clone();
            threads.push(
                std::thread::Builder::new()
                    .name(format!("wire-write-{dir}"))
                    .spawn(move || {
                        fifo(config.rt_priority);
                        writer(to_c.raw(), rx, st)
                    })
                    .map_err(|source| WireError::Os { what: "spawn wire thread".into(), source })?,
            );
        }
        Ok(Wire { config, stop, threads, stats, _taps: [a, b] })
    }

    /// Counts so far (delay statistics only after [`Wire::stop`]).
    pub fn counts(&self) -> [DirStats; 2] {
        self.stats.clone().map(|s| {
            let mut d = s.lock().map(|g| g.clone()).unwrap_or_default();
            d.samples_us.clear();
            d
        })
    }

    /// Stop the threads and return the statistics.
    pub fn stop(mut self) -> WireStats {
        self.halt();
        let [mut a, mut b] =
            self.stats.clone().map(|s| s.lock().map(|mut g| std::mem::take(&mut *g)).unwrap_or_default());
        a.finish();
        b.finish();
        WireStats { config: self.config, a_to_b: a, b_to_a: b, netem_available: None }
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Wire {
    fn drop(&mut self) {
        self.halt();
    }
}

struct Frame {
    bytes: Vec<u8>,
    read_at: Instant,
    deliver_at: Instant,
}

/// `SCHED_FIFO` priority `p` for the calling thread, if asked (a failure, e.g. no CAP_SYS_NICE, leaves
/// the thread at normal priority: the wire still works, only with more scheduling delay).
fn fifo(p: Option<i32>) {
    if let Some(p) = p {
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: sched_setscheduler(2) on the calling thread (0) with a valid sched_param.
        unsafe {
            libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
        }
    }
}

fn reader(
    fd: RawFd,
    cfg: WireConfig,
    seed: u64,
    tx: mpsc::Sender<Frame>,
    stop: Arc<AtomicBool>,
    st: Arc<Mutex<DirStats>>,
) {
    let mut loss_rng = Pcg64::seed_from_u64(seed);
    let mut jitter_rng = Pcg64::seed_from_u64(seed ^ 0x5DEE_CE66_D1CE_4E5B);
    let p = cfg.loss_pct / 100.0;
    let d = cfg.delay_ms / 1000.0;
    let j = d * cfg.jitter_pct / 100.0;
    let mut last = Instant::now();
    let mut buf = vec![0u8; 65_600];
    while !stop.load(Ordering::Relaxed) {
        if !poll_readable(fd, 20) {
            continue;
        }
        while let Some(n) = read_frame(fd, &mut buf) {
            let read_at = Instant::now();
            let lost = p > 0.0 && loss_rng.gen::<f64>() < p;
            if let Ok(mut s) = st.lock() {
                s.frames_in += 1;
                if lost {
                    s.dropped += 1;
                }
            }
            if lost {
                continue;
            }
            let jit = if j > 0.0 { jitter_rng.gen_range(-j..=j) } else { 0.0 };
            let deliver_at = (read_at + Duration::from_secs_f64((d + jit).max(0.0))).max(last);
            last = deliver_at;
            if tx.send(Frame { bytes: buf[..n].to_vec(), read_at, deliver_at }).is_err() {
                return;
            }
        }
    }
}

fn writer(fd: RawFd, rx: mpsc::Receiver<Frame>, st: Arc<Mutex<DirStats>>) {
    let mut pending: VecDeque<Frame> = VecDeque::new();
    loop {
        let next = match pending.pop_front() {
            Some(f) => f,
            None => match rx.recv() {
                Ok(f) => f,
                Err(_) => return, // the reader stopped
            },
        };
        let now = Instant::now();
        if next.deliver_at > now {
            std::thread::sleep(next.deliver_at - now);
        }
        let ok = write_frame(fd, &next.bytes);
        let us = next.read_at.elapsed().as_micros().min(u128::from(u32::MAX)) as u32;
        if let Ok(mut s) = st.lock() {
            if ok {
                s.forwarded += 1;
                if s.samples_us.len() < MAX_SAMPLES {
                    s.samples_us.push(us);
                }
            } else {
                s.write_errors += 1;
            }
        }
        pending.extend(rx.try_iter());
    }
}
