//! Model-based control of the Acrobot (course Tasks 2–4).
//!
//! Each module is owned by one concern; all controllers implement
//! [`acrobot_sim::Controller`].

pub mod energy;
pub mod estimator;
pub mod fallback;
pub mod hybrid;
pub mod linearize;
pub mod lqr;
pub mod margins;
pub mod mpc;
pub mod nmpc;
pub mod ocp;
pub mod reference;
pub mod robust;
pub mod trajectory;
pub mod tvlqr;
