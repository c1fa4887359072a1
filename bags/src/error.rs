//! Typed errors of the bag layer.
//!
//! I/O failures are classified so callers can say what happened: a full disk
//! ([`BagError::DiskFull`]) and a refused path ([`BagError::PermissionDenied`])
//! are distinct from other I/O errors. A damaged file names the file, the byte
//! offset where reading stopped and suggests `acrobot bag recover`.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while writing, recovering or reading a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file system has no space left (ENOSPC / EDQUOT).
    #[error("disk full while writing {path}: {source}")]
    DiskFull { path: PathBuf, source: std::io::Error },
    /// The path cannot be created or written (EACCES / EPERM / read-only FS).
    #[error("permission denied for {path}: {source}")]
    PermissionDenied { path: PathBuf, source: std::io::Error },
    /// Any other I/O error.
    #[error("I/O error on {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// The MCAP library refused an operation (not an I/O error).
    #[error("MCAP error on {path}: {message}")]
    Mcap { path: PathBuf, message: String },
    /// The file is not a readable MCAP from `offset` on.
    #[error("{path}: corrupt or truncated MCAP at byte offset {offset}: {reason} (hint: run `acrobot bag recover {path}` to salvage every complete chunk)")]
    Corrupt { path: PathBuf, offset: u64, reason: String },
    /// A message payload does not decode as its declared type.
    #[error("{path}: message {index} on {topic} (log time {log_time_ns} ns) does not decode as {ros_type}: {reason}")]
    Decode { path: PathBuf, topic: String, ros_type: String, index: usize, log_time_ns: u64, reason: String },
    /// A topic was used that was never added, or added twice with a different type.
    #[error("topic error: {0}")]
    Topic(String),
    /// Settings or arguments out of range.
    #[error("invalid settings: {0}")]
    InvalidSettings(String),
    /// The writer already failed or was finished; no more writes are accepted.
    #[error("bag writer for {path} is closed: {reason}")]
    Closed { path: PathBuf, reason: String },
    /// A figure could not be drawn.
    #[error("figure: {0}")]
    Figure(String),
    /// The bag holds no data the analysis needs (e.g. no `/joint_states`).
    #[error("{path}: {reason}")]
    MissingData { path: PathBuf, reason: String },
}

impl BagError {
    /// Classify an I/O error on `path` (disk full, permission, other).
    pub fn from_io(path: &Path, source: std::io::Error) -> Self {
        use std::io::ErrorKind;
        let raw = source.raw_os_error();
        // ENOSPC = 28, EDQUOT = 122, EACCES = 13, EPERM = 1, EROFS = 30 on Linux.
        match (source.kind(), raw) {
            (ErrorKind::StorageFull, _) | (_, Some(28)) | (_, Some(122)) => {
                BagError::DiskFull { path: path.to_path_buf(), source }
            }
            (ErrorKind::PermissionDenied, _)
            | (ErrorKind::ReadOnlyFilesystem, _)
            | (_, Some(13))
            | (_, Some(1))
            | (_, Some(30)) => BagError::PermissionDenied { path: path.to_path_buf(), source },
            _ => BagError::Io { path: path.to_path_buf(), source },
        }
    }

    /// Classify an MCAP library error on `path`.
    pub fn from_mcap(path: &Path, e: mcap::McapError) -> Self {
        match e {
            mcap::McapError::Io(io) => Self::from_io(path, io),
            other => BagError::Mcap { path: path.to_path_buf(), message: other.to_string() },
        }
    }

    /// Short machine-readable kind, for JSON outputs.
    pub fn kind(&self) -> &'static str {
        match self {
            BagError::DiskFull { .. } => "disk_full",
            BagError::PermissionDenied { .. } => "permission_denied",
            BagError::Io { .. } => "io",
            BagError::Mcap { .. } => "mcap",
            BagError::Corrupt { .. } => "corrupt",
            BagError::Decode { .. } => "decode",
            BagError::Topic(_) => "topic",
            BagError::InvalidSettings(_) => "invalid_settings",
            BagError::Closed { .. } => "closed",
            BagError::MissingData { .. } => "missing_data",
            BagError::Figure(_) => "figure",
        }
    }
}

/// Result alias of the bag layer.
pub type BagResult<T> = Result<T, BagError>;
