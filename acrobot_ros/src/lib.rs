//! DDS glue for the Acrobot nodes: ros2-client 0.12 on rustdds 0.15, no ROS install.
//!
//! * [`env`]: the `DomainParticipant` from `ROS_DOMAIN_ID` / `ROS_AUTOMATIC_DISCOVERY_RANGE`
//!   (LOCALHOST default) / `ROS_STATIC_PEERS` (not supported by rustdds: warned), and the guard
//!   that refuses to open a participant unless `ACROBOT_NETNS=1` (`scripts/netns-run`) or
//!   `ACROBOT_ALLOW_HOST_NETWORK=1`.
//! * [`qos`]: the explicit profiles (Reliable, KeepLast 10; state topics TransientLocal for late
//!   joiners, command/status topics Volatile) used on both ends.
//! * [`node`]: a ros2-client `Node` with its settings declared as ROS parameters, typed
//!   publishers/subscriptions, SIGINT/SIGTERM → clean stop.
//! * [`params`]: the nodes' ROS 2 parameters — rules (live / read-only with a reason), the six
//!   `rcl_interfaces` services with the rmw_cyclonedds request header, live sets applied between
//!   periods through [`params::LiveParameters`], `/parameter_events`.
//! * [`raw`]: **for the recorder** — [`raw::RawSubscription`] hands over each sample's serialized
//!   bytes (CDR encapsulation header + payload, exactly as on the wire, no re-serialization) with
//!   the writer's sequence number and timestamps.
//! * [`tf`]: `/tf` and `/tf_static` from the joint positions (robot_state_publisher's split).
//! * [`simulator`], [`controller_node`], [`switcher_node`]: the node loops.
//! * [`nodes`]: the node kinds ([`nodes::NodeKind`]) and each kind's typed parameters with the
//!   controller they build (LQR, MPC, `hybrid::Switcher`, policies); `acrobot node <kind>` and
//!   tests that build scenarios as values ([`launch::NodeSpec::with`]) use them.
//! * [`security`]: DDS Security with the SROS2 conventions (`ROS_SECURITY_*`, enclaves), the
//!   pre-flight checks of an enclave; [`keystore`] (feature `security`) makes SROS2 keystores,
//!   governance and per-node permissions derived from the scenario graph.
//! * [`launch`]: scenario TOML → one process per node, discovery, run, SIGINT/SIGKILL, per-node
//!   exit report; the recorder hook is documented there.
//!
//! # The node graph (defaults)
//! | node | subscribes | publishes |
//! |---|---|---|
//! | simulator | `/acrobot/effort` (real time), `/acrobot/status` (lockstep) | `/joint_states`, `/tf`, `/clock`; `/robot_description`, `/tf_static` (once) |
//! | controller `<c>` (lqr, mpc, tvlqr, rl/…) | `/joint_states` | `/<c>/effort` (Float64), `/<c>/status` (ControllerStatus) |
//! | hybrid switcher | `/joint_states`, `/<c>/status` of each candidate | `/acrobot/effort`, `/acrobot/status`, `/hybrid/status` |
//! | estimator | `/joint_states` | `/estimated/joint_states` (JointState, same stamp, the estimate x̃) |
//! | composed (switcher + its two candidates in one process) | `/joint_states` | `/acrobot/effort`, `/acrobot/status` |
//!
//! A controller that drives the plant alone publishes on `/acrobot/effort` and `/acrobot/status`.
//! The `composed` kind ([`nodes::ComposedNodeParams`], scenario `hybrid_mpc_lqr_composed`) is ROS 2
//! composition for the hybrid: the switcher calls its candidates in process, so a state reaches its
//! command in one DDS hop each way instead of two; in lockstep it equals the three-node graph.
//!
//! **The robust hybrid** (scenario `hybrid_tvlqr_lqr`, the study's `tvlqr-lqr`): the
//! [`estimator_node`] reads `/joint_states` and publishes `/estimated/joint_states`; the `tvlqr`
//! candidate (TVLQR + energy fallback, [`nodes::TvlqrNodeParams`]), the `lqr` candidate and the
//! switcher read the estimate (`state_topic`); the launcher's simulator waits only for the readers of
//! `/joint_states` (the estimator, the recorder). While the energy fallback answers, `/tvlqr/status`
//! and the applied `/acrobot/status` say `fallback` (counted per topic in the bag's metrics,
//! `fallback_steps`).
//!
//! ```text
//! simulator ─/joint_states─▶ estimator ─/estimated/joint_states─┬─▶ tvlqr ─/tvlqr/status─┐
//!     ▲                                                          ├─▶ lqr ───/lqr/status───┤
//!     └──────────── /acrobot/status, /acrobot/effort ◀── hybrid_switcher ◀───────────────┘
//! ```
//!
//! # The lockstep protocol (DDS run == in-process `simulate_sampled`, bit for bit)
//! 1. The simulator waits until it has discovered its readers and the writer of its status topic.
//! 2. Step k: it publishes `JointState` stamped t_k = k·h (computed, not accumulated) with x_k.
//! 3. Every controller node answers each *new* stamp once: it recovers t = round(stamp/h)·h — the
//!    in-process t_k exactly — calls `Controller::control(t, x_k)`, publishes the Float64 and a
//!    `ControllerStatus` with `state_stamp` = the stamp answered and `effort` = the Float64 value.
//!    A repeated stamp is answered from a cache (no second `control` call).
//! 4. The switcher waits for every candidate's status for that stamp, decides with the same
//!    `Switcher` as the in-process `HybridController`, clamps to ±u_max, and publishes its own
//!    Float64 + `ControllerStatus` (+ `HybridStatus`) for the stamp.
//! 5. The simulator takes the status whose `state_stamp` is t_k's stamp (others are ignored),
//!    rejects non-finite (zero torque, counted) and clamps (counted) exactly like
//!    `simulate_sampled`, and steps `Plant::step(t_k, x_k, u_k, h)`. No answer within
//!    `resend_interval` → the same state is published again; within `answer_timeout` → the run fails.
//!
//! f64 values travel unchanged through CDR, so every x_k, u_k equals the in-process value
//! (`tests/tests/dds_lockstep.rs` checks ≤ 1e-9; the difference measured is 0;
//! `tests/tests/dds_robust_lockstep.rs` checks the robust hybrid bit for bit: states, torques,
//! modes and statuses). With an estimator in front, step 3 happens twice: the estimator answers
//! the state with the estimate (same stamp, cached for re-sends), the controllers answer the
//! estimate.
//!
//! # Real time
//! The simulator integrates in wall-clock time with a fine step (1 ms), publishes the state at a
//! rate, holds the latest valid command (the switcher's `/acrobot/status`, which names the state it
//! answers), and applies zero torque while that command is stale (older than `stale_periods`
//! periods; counted, logged, on `/simulator/status`); states keep flowing. Latency, missed
//! deadlines and stale periods are recorded per state (see [`simulator`]).

pub mod controller_node;
pub mod env;
pub mod error;
pub mod estimator_node;
#[cfg(feature = "security")]
pub mod keystore;
pub mod launch;
pub mod names;
pub mod node;
pub mod nodes;
pub mod params;
pub mod qos;
pub mod raw;
pub mod security;
pub mod settings;
pub mod simulator;
pub mod stamp;
pub mod switcher_node;
pub mod tf;
pub mod trace;

pub use error::{Result, RosError};
