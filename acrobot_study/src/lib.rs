//! The Acrobot study: one place that says what a run is, how it is judged and how the
//! controllers are compared.
//!
//! * [`success`] — **the one success definition** ([`success::judge`]) and the default run
//!   length (30 s); every caller (CLI, report, demo, bag metrics, tests) uses it.
//! * [`metrics`] — typed metrics of a run ([`metrics::RunRecord`] → [`metrics::RunMetrics`]),
//!   the same for in-process runs and recorded bags, and batch summaries.
//! * [`scenario`] — [`scenario::Scenario`]: the true plant, starts, duration, period and the
//!   disturbances (velocity noise, torque noise, torque response, delay).
//! * [`design`] — the study's controllers (MPC → LQR hybrid, RL hybrid, saturated LQR),
//!   designed once and built afresh per run.
//! * [`runner`] — one run or a seeded batch (in parallel) of a design on a scenario.
//! * [`robustness`] — the RealAIGym acrobot robustness protocol: 21 levels per criterion,
//!   scores per criterion and overall, success-against-level plots.
//! * [`recorded`] — recorded runs ([`recorded::RunSeries`], filled from bags by `bags`) and
//!   their metrics under the same success definition.
//! * [`report`] — the study report (the completed course notebook, Tasks 1–6 and the
//!   robustness section), generated in process; Task 6 compares recorded runs.
//!
//! No DDS here; the study reads only its shipped inputs (the swing-up trajectory and the
//! policies) and writes only the figures it is asked for.

pub mod design;
pub mod error;
pub mod handover;
pub mod metrics;
pub mod recorded;
pub mod report;
pub mod robustness;
pub mod runner;
pub mod scenario;
pub mod success;
pub mod sweep;

pub use design::{ControllerKind, Design};
pub use error::{Result, StudyError};
pub use metrics::{BatchSummary, RunMetrics, RunRecord};
pub use runner::{run_batch, run_nominal, run_one, Batch, RunResult};
pub use scenario::{Disturbances, Scenario, Starts};
pub use success::{judge, SuccessCriterion, Verdict, DEFAULT_DURATION_S};
