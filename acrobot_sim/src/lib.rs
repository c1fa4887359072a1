//! The Acrobot plant and how to simulate it.
//!
//! * [`params`]: [`AcrobotParams`] (course defaults, Gymnasium preset).
//! * [`model`]: f(x, u), mass matrix, bias, energy, tip height, analytic Jacobians.
//! * [`integrate`]: fixed-step RK4 and scipy-compatible adaptive RK45 with dense output.
//! * [`controller`]: the [`Controller`] trait every controller implements.
//! * [`simulate`]: the plant stepper and the closed-loop runners.
//! * [`metrics`]: settling times and other run metrics.
//! * [`urdf`]: the acrobot as a URDF robot and its forward kinematics (the `/tf` frames).
//!
//! ```
//! use acrobot_sim::{model, AcrobotParams};
//! let p = AcrobotParams::default();
//! let xdot = model::dynamics(&p, &model::upright(), 0.0);
//! assert!(xdot.norm() < 1e-12);
//! ```

pub mod controller;
pub mod error;
pub mod integrate;
pub mod metrics;
pub mod model;
pub mod params;
pub mod protocol;
pub mod simulate;
pub mod urdf;

pub use controller::{Control, Controller, FnController, Mode, Phase, SolverStatus, ZeroTorque};
pub use error::SimError;
pub use model::State;
pub use params::AcrobotParams;
pub use simulate::{
    simulate_continuous, simulate_sampled, simulate_sampled_until, Integrator, Plant, SampledOptions, Trajectory,
};
