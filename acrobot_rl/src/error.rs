//! The one error type of the RL crate: bad configuration, bad actions, bad policy files.

use thiserror::Error;

/// Everything that can go wrong in `acrobot_rl` without being a bug.
#[derive(Debug, Error)]
pub enum RlError {
    /// A settings struct failed `validate()`.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// The action does not belong to the env's action space (wrong kind, index, NaN).
    #[error("invalid action: {0}")]
    InvalidAction(String),
    /// A state or observation with the wrong size or a non-finite value.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// `step` before `reset`.
    #[error("step called before reset")]
    NotReset,
    /// Unknown task / preset name.
    #[error("unknown task `{0}` (known: {1})")]
    UnknownTask(String, String),
    /// A policy file could not be read or does not match its sidecar / the env.
    #[error("policy file {path}: {msg}")]
    PolicyFile { path: String, msg: String },
    #[error("I/O error on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("simulation error: {0}")]
    Sim(#[from] acrobot_sim::SimError),
}

impl RlError {
    pub(crate) fn policy(path: &std::path::Path, msg: impl Into<String>) -> Self {
        Self::PolicyFile { path: path.display().to_string(), msg: msg.into() }
    }
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io { path: path.display().to_string(), source }
    }
}
