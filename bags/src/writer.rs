//! The MCAP writer in the ROS 2 profile, independent of DDS.
//!
//! The writer takes what a recorder receives — topic, ROS type name, the
//! `.msg` definition text with its dependencies, the offered QoS, the raw CDR
//! payload and the log / publish times — and writes it the way rosbag2's MCAP
//! storage plugin does:
//!
//! * header profile `ros2`;
//! * one schema per type, named `pkg/msg/Type`, encoding `ros2msg`, data = the
//!   full definition text (dependencies separated by `=====…` / `MSG: pkg/Type`);
//! * one channel per topic, message encoding `cdr`, metadata
//!   `offered_qos_profiles` (rosbag2 YAML) and `topic_type_hash` (the type's RIHS01 hash,
//!   `RIHS01_<sha256 hex>` of its REP-2011 type description, [`acrobot_msgs::type_hash`]; the
//!   keys rosbag2_storage_mcap's `write` puts on a channel and `read_metadata` reads back into
//!   `topic_metadata.type_description_hash`), the same hash in `metadata.yaml`;
//! * message records with `log_time` (reception) and `publish_time` (source
//!   stamp), a per-channel `sequence` counting from 0;
//! * MCAP metadata records for the run, and at the end rosbag2's own
//!   `rosbag2` / `serialized_metadata` record.
//!
//! Durability: the open chunk is closed and the file flushed whenever
//! [`WriterSettings::flush_interval_s`] (≤ 1 s) has passed since the last flush,
//! checked on every write and on [`BagWriter::maybe_flush`], which a recorder
//! calls from its idle loop. A SIGKILL therefore loses at most that interval;
//! [`crate::recover`] rebuilds a readable file from the complete chunks.
//! In a bag directory ([`BagWriter::create_bag_dir`]) `metadata.yaml` is written
//! by [`BagWriter::finish`] (see [`crate::bagdir`]).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::bagdir::{self, BagInfo, TopicInfo};
use crate::error::{BagError, BagResult};
use crate::qos::{offered_qos_yaml, QosProfile};

/// The writer's tunables.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WriterSettings {
    /// Close the open chunk and flush the file at least this often (seconds, in (0, 1]).
    pub flush_interval_s: f64,
    /// Target uncompressed chunk size in bytes (a chunk also closes at a flush).
    pub chunk_size: u64,
    /// `ros_distro` written into `metadata.yaml`.
    pub ros_distro: String,
    /// The MCAP header's `library` field.
    pub library: String,
}

impl Default for WriterSettings {
    fn default() -> Self {
        Self {
            flush_interval_s: 0.5,
            chunk_size: 512 * 1024,
            ros_distro: "jazzy".to_string(),
            library: format!("acrobot-bags {}", env!("CARGO_PKG_VERSION")),
        }
    }
}

impl WriterSettings {
    /// `flush_interval_s` finite in (0, 1]; `chunk_size` ≥ 1 KiB.
    pub fn validate(&self) -> BagResult<()> {
        if !(self.flush_interval_s.is_finite() && self.flush_interval_s > 0.0 && self.flush_interval_s <= 1.0) {
            return Err(BagError::InvalidSettings(format!(
                "flush_interval_s = {} must be in (0, 1]",
                self.flush_interval_s
            )));
        }
        if self.chunk_size < 1024 {
            return Err(BagError::InvalidSettings(format!(
                "chunk_size = {} must be at least 1024 bytes",
                self.chunk_size
            )));
        }
        Ok(())
    }
}

/// What the recorder knows about one topic.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicSpec {
    /// Topic name, e.g. `/joint_states`.
    pub topic: String,
    /// ROS type, e.g. `sensor_msgs/msg/JointState`.
    pub ros_type: String,
    /// Full `.msg` definition with dependencies, as rosbag2 stores it.
    pub definition: String,
    /// Offered QoS of the publisher(s).
    pub qos: Vec<QosProfile>,
    /// RIHS01 type hash (`RIHS01_<hex>`; empty when unknown, as rosbag2 writes for types without one).
    pub type_hash: String,
}

impl TopicSpec {
    /// A spec with the project's default QoS (Reliable, KeepLast 10) and the RIHS01 hash of
    /// `ros_type` when it is one of the embedded types ([`acrobot_msgs::type_hash`]), else none.
    pub fn new(topic: &str, ros_type: &str, definition: &str) -> Self {
        Self {
            topic: topic.to_string(),
            ros_type: ros_type.to_string(),
            definition: definition.to_string(),
            qos: vec![QosProfile::default()],
            type_hash: acrobot_msgs::type_hash(ros_type).unwrap_or_default(),
        }
    }

    /// Topic names start with `/`, types look like `pkg/msg/Type`.
    pub fn validate(&self) -> BagResult<()> {
        if !self.topic.starts_with('/') || self.topic.len() < 2 {
            return Err(BagError::Topic(format!("topic name `{}` must start with `/`", self.topic)));
        }
        let parts: Vec<&str> = self.ros_type.split('/').collect();
        if parts.len() != 3 || parts[1] != "msg" || parts.iter().any(|p| p.is_empty()) {
            return Err(BagError::Topic(format!("ROS type `{}` must look like pkg/msg/Type", self.ros_type)));
        }
        Ok(())
    }
}

/// Handle of a topic added to a [`BagWriter`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

#[derive(Debug)]
struct TopicState {
    spec: TopicSpec,
    channel_id: u16,
    count: u64,
}

/// What [`BagWriter::finish`] reports.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BagSummary {
    /// The `.mcap` file.
    pub mcap_path: PathBuf,
    /// The bag directory (with `metadata.yaml`), if one was written.
    pub bag_dir: Option<PathBuf>,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// All messages.
    pub message_count: u64,
    /// Earliest and latest log time (ns since the epoch), 0 when empty.
    pub start_ns: u64,
    pub end_ns: u64,
    /// Number of chunk flushes.
    pub flushes: u64,
}

/// MCAP writer in the ROS 2 profile. See the module docs.
pub struct BagWriter {
    path: PathBuf,
    dir: Option<PathBuf>,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicState>,
    by_name: HashMap<String, usize>,
    schemas: HashMap<String, u16>,
    settings: WriterSettings,
    last_flush: Instant,
    bounds: Option<(u64, u64)>,
    flushes: u64,
    closed: Option<String>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .field("topics", &self.topics.len())
            .field("closed", &self.closed)
            .finish()
    }
}

impl BagWriter {
    /// Write a bare `.mcap` file at `path` (parent folders are created).
    pub fn create(path: &Path, settings: WriterSettings) -> BagResult<Self> {
        settings.validate()?;
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| BagError::from_io(parent, e))?;
        }
        let file = File::create(path).map_err(|e| BagError::from_io(path, e))?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(settings.library.clone())
            .compression(None)
            .chunk_size(Some(settings.chunk_size))
            .use_chunks(true);
        let writer = opts.create(BufWriter::with_capacity(1 << 16, file)).map_err(|e| BagError::from_mcap(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            dir: None,
            writer: Some(writer),
            topics: Vec::new(),
            by_name: HashMap::new(),
            schemas: HashMap::new(),
            settings,
            last_flush: Instant::now(),
            bounds: None,
            flushes: 0,
            closed: None,
        })
    }

    /// Write a rosbag2 bag directory `dir/` holding `<dirname>_0.mcap`; `finish`
    /// adds `metadata.yaml`. The directory must not exist yet or be empty.
    pub fn create_bag_dir(dir: &Path, settings: WriterSettings) -> BagResult<Self> {
        if dir.exists() {
            let nonempty = std::fs::read_dir(dir).map_err(|e| BagError::from_io(dir, e))?.next().is_some();
            if nonempty {
                return Err(BagError::InvalidSettings(format!(
                    "bag directory {} exists and is not empty",
                    dir.display()
                )));
            }
        }
        std::fs::create_dir_all(dir).map_err(|e| BagError::from_io(dir, e))?;
        let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "bag".to_string());
        let mut w = Self::create(&dir.join(format!("{name}_0.mcap")), settings)?;
        w.dir = Some(dir.to_path_buf());
        Ok(w)
    }

    /// The `.mcap` path being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn live(&mut self) -> BagResult<&mut mcap::Writer<BufWriter<File>>> {
        if let Some(reason) = &self.closed {
            return Err(BagError::Closed { path: self.path.clone(), reason: reason.clone() });
        }
        match self.writer.as_mut() {
            Some(w) => Ok(w),
            None => Err(BagError::Closed { path: self.path.clone(), reason: "already finished".into() }),
        }
    }

    fn fail(&mut self, e: mcap::McapError) -> BagError {
        let err = BagError::from_mcap(&self.path, e);
        self.closed = Some(err.to_string());
        err
    }

    /// Register a topic (schema + channel). Adding the same topic again with the
    /// same type returns the same id; a different type is an error.
    pub fn add_topic(&mut self, spec: &TopicSpec) -> BagResult<TopicId> {
        spec.validate()?;
        if let Some(&i) = self.by_name.get(&spec.topic) {
            if self.topics[i].spec.ros_type != spec.ros_type {
                return Err(BagError::Topic(format!(
                    "topic {} already recorded as {}, not {}",
                    spec.topic, self.topics[i].spec.ros_type, spec.ros_type
                )));
            }
            return Ok(TopicId(i));
        }
        let schema_id = match self.schemas.get(&spec.ros_type) {
            Some(&id) => id,
            None => {
                let w = self.live()?;
                let r = w.add_schema(&spec.ros_type, "ros2msg", spec.definition.as_bytes());
                let id = r.map_err(|e| self.fail(e))?;
                self.schemas.insert(spec.ros_type.clone(), id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), offered_qos_yaml(&spec.qos));
        meta.insert("topic_type_hash".to_string(), spec.type_hash.clone());
        let w = self.live()?;
        let r = w.add_channel(schema_id, &spec.topic, "cdr", &meta);
        let channel_id = r.map_err(|e| self.fail(e))?;
        self.topics.push(TopicState { spec: spec.clone(), channel_id, count: 0 });
        self.by_name.insert(spec.topic.clone(), self.topics.len() - 1);
        Ok(TopicId(self.topics.len() - 1))
    }

    /// The id of an added topic by name.
    pub fn topic_id(&self, topic: &str) -> Option<TopicId> {
        self.by_name.get(topic).map(|&i| TopicId(i))
    }

    /// Write one message: raw CDR bytes as received, reception time `log_time_ns`
    /// and source time `publish_time_ns` (both ns since the epoch).
    pub fn write(&mut self, id: TopicId, log_time_ns: u64, publish_time_ns: u64, data: &[u8]) -> BagResult<()> {
        let Some(t) = self.topics.get(id.0) else {
            return Err(BagError::Topic(format!("unknown topic id {}", id.0)));
        };
        let header = mcap::records::MessageHeader {
            channel_id: t.channel_id,
            sequence: (t.count & 0xffff_ffff) as u32,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        let w = self.live()?;
        let r = w.write_to_known_channel(&header, data);
        r.map_err(|e| self.fail(e))?;
        self.topics[id.0].count += 1;
        self.bounds = Some(match self.bounds {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        self.maybe_flush()?;
        Ok(())
    }

    /// Write an MCAP metadata record (e.g. `run`, `scenario`, `plant_parameters`).
    pub fn write_metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> BagResult<()> {
        let md = mcap::records::Metadata { name: name.to_string(), metadata: entries };
        let w = self.live()?;
        let r = w.write_metadata(&md);
        r.map_err(|e| self.fail(e))
    }

    /// Close the open chunk and flush to the OS now.
    pub fn flush(&mut self) -> BagResult<()> {
        let w = self.live()?;
        let r = w.flush();
        r.map_err(|e| self.fail(e))?;
        self.last_flush = Instant::now();
        self.flushes += 1;
        Ok(())
    }

    /// Flush if the flush interval has passed; returns whether it flushed.
    pub fn maybe_flush(&mut self) -> BagResult<bool> {
        if self.last_flush.elapsed().as_secs_f64() >= self.settings.flush_interval_s {
            self.flush()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Messages written so far per topic.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        self.topics.iter().map(|t| (t.spec.topic.clone(), t.count)).collect()
    }

    fn bag_info(&self) -> BagInfo {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        BagInfo {
            file_name: self.path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default(),
            start_ns: start,
            duration_ns: end - start,
            topics: self
                .topics
                .iter()
                .map(|t| TopicInfo {
                    name: t.spec.topic.clone(),
                    ros_type: t.spec.ros_type.clone(),
                    qos: t.spec.qos.clone(),
                    type_hash: t.spec.type_hash.clone(),
                    count: t.count,
                })
                .collect(),
            ros_distro: self.settings.ros_distro.clone(),
        }
    }

    /// Write the summary, footer and (for a bag directory) `metadata.yaml`.
    pub fn finish(mut self) -> BagResult<BagSummary> {
        let info = self.bag_info();
        let mut md = BTreeMap::new();
        md.insert("serialized_metadata".to_string(), bagdir::bag_info_yaml(&info, ""));
        self.write_metadata("rosbag2", md)?;
        let mut w = match self.writer.take() {
            Some(w) if self.closed.is_none() => w,
            _ => {
                return Err(BagError::Closed {
                    path: self.path.clone(),
                    reason: self.closed.clone().unwrap_or_else(|| "already finished".into()),
                })
            }
        };
        w.finish().map_err(|e| BagError::from_mcap(&self.path, e))?;
        let buf = w.into_inner();
        let file = buf.into_inner().map_err(|e| BagError::from_io(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| BagError::from_io(&self.path, e))?;
        if let Some(dir) = &self.dir {
            let meta_path = dir.join("metadata.yaml");
            std::fs::write(&meta_path, bagdir::metadata_yaml(&info)).map_err(|e| BagError::from_io(&meta_path, e))?;
        }
        let counts = self.counts();
        Ok(BagSummary {
            mcap_path: self.path.clone(),
            bag_dir: self.dir.clone(),
            message_count: counts.values().sum(),
            counts,
            start_ns: info.start_ns,
            end_ns: info.start_ns + info.duration_ns,
            flushes: self.flushes,
        })
    }
}

impl Drop for BagWriter {
    /// A writer dropped without `finish` (an early return, a panic) still tries
    /// to leave a complete file; errors here cannot be reported and are ignored.
    fn drop(&mut self) {
        if let Some(mut w) = self.writer.take() {
            if self.closed.is_none() {
                let _ = w.finish();
            }
        }
    }
}

/// `YYYYmmddTHHMMSSZ` of a time in ns since the epoch (UTC, proleptic Gregorian).
pub fn utc_stamp(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", sod / 3600, (sod / 60) % 60, sod % 60)
}

/// Nanoseconds since the epoch now.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// The run directory `root/<scenario>_<UTC stamp>/` for a new recording
/// (a `_N` suffix is added if it exists already).
pub fn run_dir(root: &Path, scenario: &str, ns: u64) -> PathBuf {
    let clean: String =
        scenario.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).collect();
    let base = root.join(format!("{clean}_{}", utc_stamp(ns)));
    if !base.exists() {
        return base;
    }
    (1..).map(|k| PathBuf::from(format!("{}_{k}", base.display()))).find(|p| !p.exists()).unwrap_or(base)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_known_dates() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        // 2000-03-01T12:34:56Z = 951914096 s
        assert_eq!(utc_stamp(951_914_096_000_000_000), "20000301T123456Z");
    }

    #[test]
    fn settings_validate() {
        assert!(WriterSettings::default().validate().is_ok());
        let bad = WriterSettings { flush_interval_s: 2.0, ..Default::default() };
        assert!(bad.validate().is_err());
        let bad = WriterSettings { flush_interval_s: f64::NAN, ..Default::default() };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn disk_full_is_reported() {
        // /dev/full accepts open and seek but every write fails with ENOSPC.
        let dev = Path::new("/dev/full");
        if !dev.exists() {
            return;
        }
        let r = BagWriter::create(dev, WriterSettings::default()).and_then(|mut w| {
            let id = w.add_topic(&TopicSpec::new("/x", "std_msgs/msg/Float64", "float64 data\n"))?;
            for k in 0..100_000u64 {
                w.write(id, k, k, &[0u8; 12])?;
            }
            w.flush()?;
            w.finish().map(|_| ())
        });
        match r {
            Err(BagError::DiskFull { .. }) => {}
            other => panic!("expected DiskFull, got {other:?}"),
        }
    }

    #[test]
    fn io_errors_are_classified() {
        let p = Path::new("x");
        assert_eq!(BagError::from_io(p, std::io::Error::from_raw_os_error(13)).kind(), "permission_denied");
        assert_eq!(BagError::from_io(p, std::io::Error::from_raw_os_error(28)).kind(), "disk_full");
        assert_eq!(BagError::from_io(p, std::io::Error::other("x")).kind(), "io");
        // A path under a regular file cannot be created.
        let r = BagWriter::create(Path::new("/proc/version/cannot.mcap"), WriterSettings::default());
        assert!(r.is_err());
    }

    #[test]
    fn bad_topics_rejected() {
        let dir = std::env::temp_dir().join(format!("bags-unit-{}", std::process::id()));
        let mut w = BagWriter::create(&dir.join("t.mcap"), WriterSettings::default()).unwrap();
        assert!(w.add_topic(&TopicSpec::new("nope", "std_msgs/msg/Float64", "")).is_err());
        assert!(w.add_topic(&TopicSpec::new("/a", "Float64", "")).is_err());
        let spec = TopicSpec::new("/a", "std_msgs/msg/Float64", "float64 data\n");
        assert_eq!(spec.type_hash, acrobot_msgs::type_hash("std_msgs/msg/Float64").unwrap());
        assert_eq!(TopicSpec::new("/b", "std_msgs/msg/Int32", "int32 data\n").type_hash, "", "not embedded");
        let a = w.add_topic(&spec).unwrap();
        assert_eq!(w.add_topic(&TopicSpec::new("/a", "std_msgs/msg/Float64", "float64 data\n")).unwrap(), a);
        assert!(w.add_topic(&TopicSpec::new("/a", "std_msgs/msg/String", "string data\n")).is_err());
        assert!(w.write(TopicId(9), 0, 0, &[]).is_err());
        w.finish().unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
