//! The reference-trajectory file format shared by the swing-up optimizer, the
//! MPC tracker, the ROS nodes and the report.
//!
//! JSON object:
//! ```text
//! { "t": [N+1 knot times],
//!   "x": [[θ1, θ2, ω1, ω2] × (N+1)],
//!   "u": [N values for "zoh" (u[k] held on [t_k, t_k+1)) | N+1 knot values for "foh" (linear between knots)],
//!   "hold": "zoh" | "foh",
//!   "params": { m1, m2, l1, l2, lc1, lc2, I1, I2, g },
//!   "solver": { free-form: settings and statistics of whatever produced it } }
//! ```

use std::path::Path;

use acrobot_sim::AcrobotParams;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How the input is interpolated between knots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hold {
    /// Zero-order hold: u[k] on [t_k, t_{k+1}); `u` has N entries.
    Zoh,
    /// First-order hold: linear between knot values; `u` has N+1 entries.
    Foh,
}

impl Hold {
    pub fn as_str(&self) -> &'static str {
        match self {
            Hold::Zoh => "zoh",
            Hold::Foh => "foh",
        }
    }
}

/// A state/input trajectory on a time grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceTrajectory {
    pub t: Vec<f64>,
    pub x: Vec<[f64; 4]>,
    pub u: Vec<f64>,
    pub hold: Hold,
    pub params: AcrobotParams,
    #[serde(default)]
    pub solver: serde_json::Value,
}

#[derive(Debug, Error)]
pub enum TrajectoryError {
    #[error("cannot read trajectory file {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("trajectory file {path} is not valid JSON of the trajectory format: {source}")]
    Parse { path: String, source: serde_json::Error },
    #[error("invalid trajectory: {0}")]
    Invalid(String),
}

impl ReferenceTrajectory {
    /// Sizes consistent with the hold kind, times strictly increasing, all values finite.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let n = self.t.len();
        if n < 2 {
            return Err(TrajectoryError::Invalid(format!("needs at least 2 knots, has {n}")));
        }
        if self.x.len() != n {
            return Err(TrajectoryError::Invalid(format!("{} states for {} knot times", self.x.len(), n)));
        }
        let want_u = match self.hold {
            Hold::Zoh => n - 1,
            Hold::Foh => n,
        };
        if self.u.len() != want_u {
            return Err(TrajectoryError::Invalid(format!(
                "hold `{}` needs {} inputs for {} knots, found {}",
                self.hold.as_str(),
                want_u,
                n,
                self.u.len()
            )));
        }
        if self.t.iter().any(|v| !v.is_finite())
            || self.u.iter().any(|v| !v.is_finite())
            || self.x.iter().flatten().any(|v| !v.is_finite())
        {
            return Err(TrajectoryError::Invalid("non-finite value in t, x or u".into()));
        }
        if let Some(k) = (1..n).find(|&k| self.t[k] <= self.t[k - 1]) {
            return Err(TrajectoryError::Invalid(format!("times not strictly increasing at index {k}")));
        }
        self.params.validate().map_err(|e| TrajectoryError::Invalid(e.to_string()))?;
        Ok(())
    }

    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0) - self.t.first().copied().unwrap_or(0.0)
    }

    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(self).expect("trajectory serializes")
    }

    pub fn from_json_str(s: &str, origin: &str) -> Result<Self, TrajectoryError> {
        let traj: Self =
            serde_json::from_str(s).map_err(|source| TrajectoryError::Parse { path: origin.to_string(), source })?;
        traj.validate()?;
        Ok(traj)
    }

    pub fn load(path: &Path) -> Result<Self, TrajectoryError> {
        let s = std::fs::read_to_string(path)
            .map_err(|source| TrajectoryError::Io { path: path.display().to_string(), source })?;
        Self::from_json_str(&s, &path.display().to_string())
    }

    pub fn save(&self, path: &Path) -> Result<(), TrajectoryError> {
        std::fs::write(path, self.to_json_string())
            .map_err(|source| TrajectoryError::Io { path: path.display().to_string(), source })
    }
}
