//! ODE integrators: fixed-step classical RK4 and adaptive Dormand–Prince RK45
//! with scipy `solve_ivp(method="RK45")` semantics (step-size control, initial
//! step selection, dense output).

pub mod rk4;
pub mod rk45;

pub use rk4::{rk4_integrate, rk4_step};
pub use rk45::{DenseSegment, Rk45, Rk45Options, Rk45Solution};
