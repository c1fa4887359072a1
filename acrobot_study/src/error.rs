//! Typed errors of the study layer: bad input names the field it is about.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum StudyError {
    /// A setting, scenario field or command-line value is out of range.
    #[error("{field}: {reason}")]
    BadField { field: String, reason: String },
    /// A controller design could not be built (LQR, MPC, switcher, policies).
    #[error("design of `{controller}`: {reason}")]
    Design { controller: String, reason: String },
    #[error("simulation: {0}")]
    Sim(#[from] acrobot_sim::SimError),
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("figure: {0}")]
    Figure(String),
}

impl StudyError {
    pub fn bad(field: impl Into<String>, reason: impl Into<String>) -> Self {
        StudyError::BadField { field: field.into(), reason: reason.into() }
    }
    pub fn design(controller: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        StudyError::Design { controller: controller.into(), reason: reason.to_string() }
    }
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        StudyError::Io { path: path.display().to_string(), reason: e.to_string() }
    }
}

impl From<acrobot_viz::VizError> for StudyError {
    fn from(e: acrobot_viz::VizError) -> Self {
        StudyError::Figure(e.to_string())
    }
}

impl From<std::fmt::Error> for StudyError {
    fn from(e: std::fmt::Error) -> Self {
        StudyError::Figure(format!("formatting the report: {e}"))
    }
}

pub type Result<T> = std::result::Result<T, StudyError>;

/// `v` finite and > 0, else a [`StudyError::BadField`] naming `field`.
pub fn positive(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(StudyError::bad(field, format!("{v} must be finite and > 0")))
    }
}

/// `v` finite and ≥ 0, else a [`StudyError::BadField`] naming `field`.
pub fn non_negative(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(StudyError::bad(field, format!("{v} must be finite and >= 0")))
    }
}
