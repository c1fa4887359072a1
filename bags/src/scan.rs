//! A linear walk over an MCAP file that knows byte offsets.
//!
//! An MCAP file is `MAGIC`, then records `opcode: u8, length: u64 LE, body`,
//! then `MAGIC` after the footer. This walker checks every record's framing
//! against the file size before parsing it with the `mcap` crate, opens every
//! chunk (checking its CRC), and on the first problem stops with the offset of
//! the record that failed. [`scan`] keeps everything before that point, which
//! is what the strict reader reports as an error and what [`crate::recover`]
//! salvages.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use mcap::records::Record;

use crate::error::{BagError, BagResult};

/// The MCAP magic bytes.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A schema record.
#[derive(Clone, Debug, PartialEq)]
pub struct SchemaRec {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel record.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelRec {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// One message.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Where and why reading stopped early.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanStop {
    pub offset: u64,
    pub reason: String,
}

/// Everything readable from a file, in file order.
#[derive(Clone, Debug, Default)]
pub struct Scan {
    pub profile: String,
    pub library: String,
    pub schemas: HashMap<u16, SchemaRec>,
    pub channels: HashMap<u16, ChannelRec>,
    pub messages: Vec<RawMessage>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Complete chunks read.
    pub chunks: usize,
    /// True when the footer and the closing magic were found.
    pub complete: bool,
    /// Set when reading stopped before the footer.
    pub stop: Option<ScanStop>,
    /// Total file size.
    pub file_len: u64,
}

impl Scan {
    /// The channel a message belongs to.
    pub fn channel(&self, id: u16) -> Option<&ChannelRec> {
        self.channels.get(&id)
    }

    /// Messages per topic.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::new();
        for m in &self.messages {
            if let Some(c) = self.channels.get(&m.channel_id) {
                *out.entry(c.topic.clone()).or_insert(0) += 1;
            }
        }
        out
    }

    /// A metadata record by name.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

/// Largest chunk we are willing to decompress (guards against a flipped size field).
const MAX_CHUNK: u64 = 1 << 30;

#[derive(Default)]
struct Pending {
    schemas: Vec<SchemaRec>,
    channels: Vec<ChannelRec>,
    messages: Vec<RawMessage>,
}

fn take_record(rec: Record<'_>, p: &mut Pending, scan: &mut Scan) -> Result<(), String> {
    match rec {
        Record::Header(h) => {
            scan.profile = h.profile;
            scan.library = h.library;
        }
        Record::Schema { header, data } => {
            if header.id == 0 {
                return Err("schema id 0 is reserved".into());
            }
            p.schemas.push(SchemaRec {
                id: header.id,
                name: header.name,
                encoding: header.encoding,
                data: data.into_owned(),
            })
        }
        Record::Channel(c) => p.channels.push(ChannelRec {
            id: c.id,
            schema_id: c.schema_id,
            topic: c.topic,
            message_encoding: c.message_encoding,
            metadata: c.metadata,
        }),
        Record::Message { header, data } => p.messages.push(RawMessage {
            channel_id: header.channel_id,
            sequence: header.sequence,
            log_time: header.log_time,
            publish_time: header.publish_time,
            data: data.into_owned(),
        }),
        Record::Metadata(m) => scan.metadata.push((m.name, m.metadata)),
        Record::Chunk { .. } => return Err("chunk nested in a chunk".into()),
        _ => {}
    }
    Ok(())
}

fn commit(p: Pending, scan: &mut Scan) -> Result<(), String> {
    for s in p.schemas {
        scan.schemas.insert(s.id, s);
    }
    for c in p.channels {
        if c.schema_id != 0 && !scan.schemas.contains_key(&c.schema_id) {
            return Err(format!("channel {} ({}) refers to unknown schema {}", c.id, c.topic, c.schema_id));
        }
        scan.channels.insert(c.id, c);
    }
    for m in &p.messages {
        if !scan.channels.contains_key(&m.channel_id) {
            return Err(format!("message refers to unknown channel {}", m.channel_id));
        }
    }
    scan.messages.extend(p.messages);
    Ok(())
}

fn read_chunk(header: mcap::records::ChunkHeader, data: &[u8], scan: &mut Scan) -> Result<Pending, String> {
    if header.uncompressed_size > MAX_CHUNK {
        return Err(format!("chunk claims {} uncompressed bytes", header.uncompressed_size));
    }
    if header.compression.is_empty() && header.uncompressed_size != data.len() as u64 {
        return Err(format!("uncompressed chunk of {} bytes claims {} bytes", data.len(), header.uncompressed_size));
    }
    if header.compressed_size != data.len() as u64 {
        return Err(format!("chunk data is {} bytes, header says {}", data.len(), header.compressed_size));
    }
    let reader = mcap::read::ChunkReader::new(header, data).map_err(|e| format!("chunk: {e}"))?;
    let mut p = Pending::default();
    for rec in reader {
        let rec = rec.map_err(|e| format!("inside chunk: {e}"))?;
        take_record(rec, &mut p, scan)?;
    }
    Ok(p)
}

/// Walk `buf` (the bytes of an MCAP file). Never fails: problems end the walk
/// and are reported in [`Scan::stop`].
pub fn scan_bytes(buf: &[u8]) -> Scan {
    let mut scan = Scan { file_len: buf.len() as u64, ..Default::default() };
    if buf.len() < MAGIC.len() || &buf[..8] != MAGIC {
        scan.stop = Some(ScanStop { offset: 0, reason: "missing MCAP magic at the start (not an MCAP file)".into() });
        return scan;
    }
    let mut pos: usize = 8;
    loop {
        if pos == buf.len() {
            scan.stop = Some(ScanStop {
                offset: pos as u64,
                reason: "file ends without a footer (truncated: the recording did not finish)".into(),
            });
            return scan;
        }
        if buf.len() - pos < 9 {
            scan.stop = Some(ScanStop {
                offset: pos as u64,
                reason: format!("truncated record header ({} bytes left)", buf.len() - pos),
            });
            return scan;
        }
        let op = buf[pos];
        let mut lenb = [0u8; 8];
        lenb.copy_from_slice(&buf[pos + 1..pos + 9]);
        let len = u64::from_le_bytes(lenb);
        let avail = (buf.len() - pos - 9) as u64;
        if len > avail {
            scan.stop = Some(ScanStop {
                offset: pos as u64,
                reason: format!(
                    "record 0x{op:02x} claims {len} bytes but only {avail} remain (truncated or incomplete chunk)"
                ),
            });
            return scan;
        }
        let body = &buf[pos + 9..pos + 9 + len as usize];
        let next = pos + 9 + len as usize;
        if op == mcap::records::op::FOOTER {
            if buf.len() - next == 8 && &buf[next..] == MAGIC {
                scan.complete = true;
            } else {
                scan.stop =
                    Some(ScanStop { offset: next as u64, reason: "footer not followed by the closing magic".into() });
            }
            return scan;
        }
        let result = match mcap::parse_record(op, body) {
            Err(e) => Err(format!("record 0x{op:02x}: {e}")),
            Ok(Record::Chunk { header, data }) => read_chunk(header, &data, &mut scan).and_then(|p| {
                scan.chunks += 1;
                commit(p, &mut scan)
            }),
            Ok(rec) => {
                let mut p = Pending::default();
                take_record(rec, &mut p, &mut scan).and_then(|_| commit(p, &mut scan))
            }
        };
        if let Err(reason) = result {
            scan.stop = Some(ScanStop { offset: pos as u64, reason });
            return scan;
        }
        pos = next;
    }
}

/// Read and walk a file; I/O errors are typed, damage is in [`Scan::stop`].
pub fn scan_file(path: &Path) -> BagResult<Scan> {
    let buf = std::fs::read(path).map_err(|e| BagError::from_io(path, e))?;
    Ok(scan_bytes(&buf))
}

/// Read a file that must be complete and undamaged.
pub fn read_strict(path: &Path) -> BagResult<Scan> {
    let scan = scan_file(path)?;
    if let Some(stop) = &scan.stop {
        return Err(BagError::Corrupt { path: path.to_path_buf(), offset: stop.offset, reason: stop.reason.clone() });
    }
    Ok(scan)
}
