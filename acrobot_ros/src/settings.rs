//! Timing modes and shared settings helpers of the nodes.

use serde::{Deserialize, Serialize};

/// How the simulator advances time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Timing {
    /// Each control step waits for the command answering the latest state
    /// (deterministic, as fast as the nodes answer).
    #[default]
    Lockstep,
    /// Wall-clock paced at one step per period; a missing command times out to zero torque.
    Realtime,
}

impl std::str::FromStr for Timing {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Timing::Lockstep),
            "realtime" | "real_time" => Ok(Timing::Realtime),
            _ => Err(format!("timing `{s}`: expected lockstep or realtime")),
        }
    }
}

pub(crate) fn finite_pos(node: &str, name: &str, v: f64) -> Result<(), crate::RosError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(crate::RosError::Settings { node: node.into(), reason: format!("{name} = {v} must be finite and > 0") })
    }
}

pub(crate) fn finite_nonneg(node: &str, name: &str, v: f64) -> Result<(), crate::RosError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(crate::RosError::Settings { node: node.into(), reason: format!("{name} = {v} must be finite and >= 0") })
    }
}
