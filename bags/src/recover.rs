//! `acrobot bag recover`: salvage a recording that was killed mid-run.
//!
//! A killed recorder leaves a file without summary and footer, possibly ending
//! in a half-written chunk. [`recover`] walks the file ([`crate::scan`]), keeps
//! the header, every schema, channel and metadata record and every message of
//! every *complete* chunk (CRC checked), stops at the first damaged record, and
//! writes all of it into a new, finished MCAP file. Because the writer closes a
//! chunk at least every [`crate::WriterSettings::flush_interval_s`] ≤ 1 s, at
//! most the last second of the run is lost.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::{BagError, BagResult};
use crate::scan::scan_file;

/// What a recovery kept and where the input stopped being readable.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RecoverReport {
    pub input: PathBuf,
    pub output: PathBuf,
    /// Messages written to the output.
    pub messages: u64,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Complete chunks read from the input.
    pub chunks: usize,
    /// Whether the input was already a complete file.
    pub input_complete: bool,
    /// Offset where reading stopped, and why (None when complete).
    pub stop_offset: Option<u64>,
    pub stop_reason: Option<String>,
    /// Bytes of the input after the stop offset (not recovered).
    pub dropped_bytes: u64,
    /// Latest log time recovered (ns).
    pub last_log_time_ns: Option<u64>,
}

/// The default output next to the input: `<stem>.recovered.mcap`.
pub fn default_output(input: &Path) -> PathBuf {
    let stem = input.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "bag".into());
    input.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Rewrite everything readable of `input` into a complete MCAP at `output`.
/// `output` must differ from `input`.
pub fn recover(input: &Path, output: &Path) -> BagResult<RecoverReport> {
    if input == output {
        return Err(BagError::InvalidSettings("recover output must differ from the input".into()));
    }
    let scan = scan_file(input)?;
    if scan.stop.as_ref().is_some_and(|s| s.offset == 0) {
        let s = scan.stop.clone().unwrap_or(crate::scan::ScanStop { offset: 0, reason: String::new() });
        return Err(BagError::Corrupt { path: input.to_path_buf(), offset: 0, reason: s.reason });
    }
    if let Some(parent) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| BagError::from_io(parent, e))?;
    }
    let file = File::create(output).map_err(|e| BagError::from_io(output, e))?;
    let profile = if scan.profile.is_empty() { "ros2".to_string() } else { scan.profile.clone() };
    let mut w = mcap::WriteOptions::new()
        .profile(profile)
        .library(format!("acrobot-bags {} (recovered)", env!("CARGO_PKG_VERSION")))
        .compression(None)
        .create(BufWriter::new(file))
        .map_err(|e| BagError::from_mcap(output, e))?;
    let mut schema_map: HashMap<u16, u16> = HashMap::new();
    let mut ids: Vec<&u16> = scan.schemas.keys().collect();
    ids.sort();
    for id in ids {
        let s = &scan.schemas[id];
        let new = w.add_schema(&s.name, &s.encoding, &s.data).map_err(|e| BagError::from_mcap(output, e))?;
        schema_map.insert(*id, new);
    }
    let mut chan_map: HashMap<u16, u16> = HashMap::new();
    let mut cids: Vec<&u16> = scan.channels.keys().collect();
    cids.sort();
    for id in cids {
        let c = &scan.channels[id];
        let sid = if c.schema_id == 0 { 0 } else { schema_map.get(&c.schema_id).copied().unwrap_or(0) };
        let new = w
            .add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
            .map_err(|e| BagError::from_mcap(output, e))?;
        chan_map.insert(*id, new);
    }
    for (name, md) in &scan.metadata {
        w.write_metadata(&mcap::records::Metadata { name: name.clone(), metadata: md.clone() })
            .map_err(|e| BagError::from_mcap(output, e))?;
    }
    let mut last = None;
    for m in &scan.messages {
        let Some(&cid) = chan_map.get(&m.channel_id) else { continue };
        let h = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&h, &m.data).map_err(|e| BagError::from_mcap(output, e))?;
        last = Some(last.map_or(m.log_time, |l: u64| l.max(m.log_time)));
    }
    w.finish().map_err(|e| BagError::from_mcap(output, e))?;
    let buf = w.into_inner();
    let f = buf.into_inner().map_err(|e| BagError::from_io(output, e.into_error()))?;
    f.sync_all().map_err(|e| BagError::from_io(output, e))?;
    Ok(RecoverReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        messages: scan.messages.len() as u64,
        counts: scan.counts(),
        chunks: scan.chunks,
        input_complete: scan.complete,
        stop_offset: scan.stop.as_ref().map(|s| s.offset),
        stop_reason: scan.stop.as_ref().map(|s| s.reason.clone()),
        dropped_bytes: scan.stop.as_ref().map_or(0, |s| scan.file_len.saturating_sub(s.offset)),
        last_log_time_ns: last,
    })
}
