//! Typed errors for bad input to the plant and the integrators.

use thiserror::Error;

/// What went wrong in the plant model, an integrator or the simulation loop.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    #[error("invalid parameters: {0}")]
    InvalidParams(String),
    #[error("non-finite {what}: {value:?}")]
    NonFinite { what: &'static str, value: Vec<f64> },
    #[error("invalid integrator settings: {0}")]
    InvalidSettings(String),
    #[error("integration failed at t = {t}: {reason}")]
    IntegrationFailed { t: f64, reason: String },
}
