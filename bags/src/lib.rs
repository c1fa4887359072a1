//! Every run recorded to MCAP, read back, measured and compared (course Task 6).
//!
//! * [`writer`]: [`BagWriter`], the ROS 2-profile MCAP writer (raw CDR in, no DDS
//!   dependency), flushing a chunk at least once a second; [`bagdir`]: the
//!   rosbag2 `metadata.yaml`; [`qos`]: rosbag2's QoS YAML.
//! * [`scan`]: offset-aware walk over a file; [`recover`]: salvage after a kill.
//! * [`recorder`]: the threaded recorder core (queue → writer, SIGINT/SIGTERM).
//! * [`reader`]: bag → the study's time series (`acrobot_study::recorded::RunSeries`);
//!   [`metrics`]: their metrics under the study's one success definition;
//!   [`animate`]: a GIF of a recorded run.
//!
//! The comparison figures, the report and its discussion are the study's
//! (`acrobot_study::report`); callers read the bags here and hand the series over.

pub mod animate;
pub mod bagdir;
pub mod error;
pub mod metrics;
pub mod qos;
pub mod reader;
pub mod recorder;
pub mod recorder_node;
pub mod recover;
pub mod scan;
pub mod synth;
pub mod writer;

pub use error::{BagError, BagResult};
pub use qos::QosProfile;
pub use writer::{BagSummary, BagWriter, TopicId, TopicSpec, WriterSettings};
