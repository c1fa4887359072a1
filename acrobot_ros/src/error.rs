//! Typed errors of the DDS layer: environment, participant creation, node
//! settings, scenario files and the launcher.

use thiserror::Error;

/// Everything that can go wrong in `acrobot_ros` without a panic.
#[derive(Debug, Error)]
pub enum RosError {
    /// The netns guard refused to open a participant (a discovery range wider than LOCALHOST
    /// outside the private network namespace).
    #[error(
        "refusing to open a DDS participant with ROS_AUTOMATIC_DISCOVERY_RANGE={range} outside the private \
         network namespace: unset it (LOCALHOST, the default, stays on 127.0.0.1), run through \
         scripts/netns-run (sets ACROBOT_NETNS=1), or set ACROBOT_ALLOW_HOST_NETWORK=1 if you really mean \
         to use the host network"
    )]
    NotInNetns { range: crate::env::DiscoveryRange },
    /// A ROS environment variable has a value we cannot use.
    #[error("environment variable {var} = {value:?}: {reason}")]
    BadEnv { var: &'static str, value: String, reason: String },
    /// rustdds / ros2-client refused to create an entity.
    #[error("DDS create failed ({what}): {reason}")]
    Create { what: String, reason: String },
    /// A write failed (send window full for too long, participant gone).
    #[error("DDS write on {topic} failed: {reason}")]
    Write { topic: String, reason: String },
    /// A read failed (undecodable sample etc.).
    #[error("DDS read on {topic} failed: {reason}")]
    Read { topic: String, reason: String },
    /// Invalid node settings.
    #[error("invalid settings for node {node}: {reason}")]
    Settings { node: String, reason: String },
    /// A policy file that cannot drive the node (missing, corrupt, mismatched, wrong period).
    #[error("policy {path}: {reason}")]
    Policy { path: String, reason: String },
    /// A scenario or parameter file could not be read or parsed.
    #[error("cannot read {path}: {reason}")]
    File { path: String, reason: String },
    /// Discovery did not complete in time.
    #[error("discovery timed out after {seconds} s: {what}")]
    DiscoveryTimeout { seconds: f64, what: String },
    /// Lockstep: no answer to a state in time.
    #[error("lockstep: no command answering the state stamped t = {t} within {seconds} s")]
    LockstepTimeout { t: f64, seconds: f64 },
    /// The plant refused to step (non-finite state etc.).
    #[error("plant: {0}")]
    Sim(#[from] acrobot_sim::SimError),
    /// A launched node failed.
    #[error("launcher: {0}")]
    Launch(String),
    /// DDS Security: a keystore, enclave, certificate or signed document we cannot use
    /// (missing file, expired certificate, signature that does not verify, ...).
    #[error("DDS security ({what}): {reason}")]
    Security { what: String, reason: String },
    /// I/O.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}

impl RosError {
    pub(crate) fn create(what: impl Into<String>, e: impl std::fmt::Display) -> Self {
        RosError::Create { what: what.into(), reason: e.to_string() }
    }
    pub(crate) fn security(what: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        RosError::Security { what: what.into(), reason: reason.to_string() }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, RosError>;
