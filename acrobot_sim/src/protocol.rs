//! The ranges of the RealAIGym-style robustness protocol (`acrobot_study::robustness`), kept
//! here so that the study's evaluation and the RL training env's domain randomization
//! (`acrobot_rl::randomize`) use the same numbers. Each is `(lo, hi)`.

/// Factor of the nominal m1·lc1, I1, m2·lc2, m2, I2.
pub const MODEL_FACTOR: (f64, f64) = (0.75, 1.25);
/// Viscous damping b1, b2 [N·m·s].
pub const DAMPING: (f64, f64) = (-0.1, 0.1);
/// Coulomb friction cf1, cf2 [N·m].
pub const FRICTION: (f64, f64) = (-0.2, 0.2);
/// σ of the velocity measurement noise [rad/s].
pub const VELOCITY_NOISE: (f64, f64) = (0.0, 0.5);
/// σ of the torque noise [N·m].
pub const TORQUE_NOISE: (f64, f64) = (0.0, 1.1);
/// Actuator response factor k.
pub const TORQUE_RESPONSE: (f64, f64) = (0.1, 2.0);
/// Measurement delay [s].
pub const DELAY: (f64, f64) = (0.0, 0.04);
