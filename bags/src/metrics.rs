//! Bag-side metrics: a recorded run ([`crate::reader::RunSeries`]) measured by the study
//! (`acrobot_study::recorded`) under its one success definition. This module only adds
//! the bag's own error for a bag without joint states.

pub use acrobot_study::recorded::{MetricsSettings, RunMetrics, Stats, TipStats};

use crate::error::BagResult;
use crate::reader::{require_states, RunSeries};

/// The metrics of a recorded run.
pub fn compute(run: &RunSeries, settings: &MetricsSettings) -> BagResult<RunMetrics> {
    require_states(run)?;
    acrobot_study::recorded::compute(run, settings).map_err(|e| crate::error::BagError::InvalidSettings(e.to_string()))
}
