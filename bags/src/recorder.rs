//! The recorder core: a queue in front of a [`BagWriter`] on its own thread.
//!
//! Subscriptions (DDS callbacks, test generators) push [`RawSample`]s into an
//! unbounded queue through a cloneable [`RecorderHandle`] — pushing never
//! blocks and never drops, so with Reliable QoS every delivered sample reaches
//! the file. The writer thread writes samples in arrival order and, when idle,
//! closes the open chunk every flush interval (so a kill loses ≤ 1 s).
//! [`Recorder::finish`] (or every handle dropped) drains the queue and finishes
//! the file. [`stop_on_signals`] turns SIGINT/SIGTERM into a flag a recorder
//! process polls to finish cleanly.

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::error::{BagError, BagResult};
use crate::writer::{BagSummary, BagWriter, TopicId, TopicSpec};

/// One received message: which topic (index into the recorder's topic list),
/// reception and source times (ns since the epoch) and the raw CDR bytes.
#[derive(Clone, Debug)]
pub struct RawSample {
    pub topic: usize,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

enum Cmd {
    Sample(RawSample),
    Metadata(String, std::collections::BTreeMap<String, String>),
    Finish,
}

/// Cheap, cloneable sender side of a recorder.
#[derive(Clone, Debug)]
pub struct RecorderHandle {
    tx: Sender<Cmd>,
}

impl std::fmt::Debug for Cmd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cmd::Sample(s) => write!(f, "Sample(topic {}, {} bytes)", s.topic, s.data.len()),
            Cmd::Metadata(n, _) => write!(f, "Metadata({n})"),
            Cmd::Finish => write!(f, "Finish"),
        }
    }
}

impl RecorderHandle {
    /// Queue one sample. Fails only when the writer thread has stopped
    /// (after an I/O error or `finish`).
    pub fn push(&self, sample: RawSample) -> BagResult<()> {
        self.tx
            .send(Cmd::Sample(sample))
            .map_err(|_| BagError::Closed { path: Default::default(), reason: "recorder thread stopped".into() })
    }

    /// Queue a metadata record.
    pub fn metadata(&self, name: &str, entries: std::collections::BTreeMap<String, String>) -> BagResult<()> {
        self.tx
            .send(Cmd::Metadata(name.to_string(), entries))
            .map_err(|_| BagError::Closed { path: Default::default(), reason: "recorder thread stopped".into() })
    }
}

/// A running recorder.
#[derive(Debug)]
pub struct Recorder {
    handle: RecorderHandle,
    thread: Option<JoinHandle<BagResult<BagSummary>>>,
    topics: Vec<TopicSpec>,
}

fn writer_loop(mut w: BagWriter, ids: Vec<TopicId>, rx: Receiver<Cmd>, idle: Duration) -> BagResult<BagSummary> {
    loop {
        match rx.recv_timeout(idle) {
            Ok(Cmd::Sample(s)) => {
                let Some(&id) = ids.get(s.topic) else {
                    return Err(BagError::Topic(format!("sample for unknown topic index {}", s.topic)));
                };
                w.write(id, s.log_time_ns, s.publish_time_ns, &s.data)?;
            }
            Ok(Cmd::Metadata(n, m)) => w.write_metadata(&n, m)?,
            Ok(Cmd::Finish) | Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) => {
                w.maybe_flush()?;
            }
        }
    }
    // Drain whatever is still queued (samples pushed before Finish).
    while let Ok(cmd) = rx.try_recv() {
        match cmd {
            Cmd::Sample(s) => {
                if let Some(&id) = ids.get(s.topic) {
                    w.write(id, s.log_time_ns, s.publish_time_ns, &s.data)?;
                }
            }
            Cmd::Metadata(n, m) => w.write_metadata(&n, m)?,
            Cmd::Finish => {}
        }
    }
    w.finish()
}

impl Recorder {
    /// Add `topics` to `writer` and start the writer thread.
    pub fn start(mut writer: BagWriter, topics: &[TopicSpec], idle_flush: Duration) -> BagResult<Self> {
        let ids = topics.iter().map(|t| writer.add_topic(t)).collect::<BagResult<Vec<_>>>()?;
        let (tx, rx) = channel();
        let idle = idle_flush.max(Duration::from_millis(10));
        let thread = std::thread::Builder::new()
            .name("bag-writer".into())
            .spawn(move || writer_loop(writer, ids, rx, idle))
            .map_err(|e| BagError::Io { path: Default::default(), source: e })?;
        Ok(Self { handle: RecorderHandle { tx }, thread: Some(thread), topics: topics.to_vec() })
    }

    /// A sender for subscription callbacks.
    pub fn handle(&self) -> RecorderHandle {
        self.handle.clone()
    }

    /// The topics in index order (the `topic` field of [`RawSample`]).
    pub fn topics(&self) -> &[TopicSpec] {
        &self.topics
    }

    /// Index of a topic by name.
    pub fn topic_index(&self, name: &str) -> Option<usize> {
        self.topics.iter().position(|t| t.topic == name)
    }

    /// Drain the queue, finish the file, and report.
    pub fn finish(mut self) -> BagResult<BagSummary> {
        let _ = self.handle.tx.send(Cmd::Finish);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| BagError::Closed { path: Default::default(), reason: "writer thread panicked".into() })?,
            None => Err(BagError::Closed { path: Default::default(), reason: "already finished".into() }),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = self.handle.tx.send(Cmd::Finish);
            let _ = t.join();
        }
    }
}

/// A flag set by SIGINT or SIGTERM (the recorder process polls it and finishes its file).
pub fn stop_on_signals() -> BagResult<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .map_err(|e| BagError::Io { path: Default::default(), source: e })?;
    }
    Ok(flag)
}
