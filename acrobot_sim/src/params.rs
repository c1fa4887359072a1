//! Physical parameters of the Acrobot.
//!
//! The course model (`AcrobotParams::default()`) is m1 = m2 = 1 kg, l1 = l2 = 1 m,
//! lc1 = lc2 = 0.5 m, I1 = I2 = 1 kg·m², g = 9.81 m/s². Gymnasium's `Acrobot-v1`
//! uses the same numbers with g = 9.8 ([`AcrobotParams::gymnasium`]).

use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Link masses, lengths, centre-of-mass distances, inertias about the centre of
/// mass and gravity. `l2` only enters the tip position, not the dynamics.
///
/// Joint friction (default 0, the course model has none): viscous damping `b1`, `b2`
/// [N·m·s] and Coulomb friction `cf1`, `cf2` [N·m], entering as the generalized force
/// −(bᵢ ωᵢ + cfᵢ · atan(100 ωᵢ)) on joint i (the RealAIGym `double_pendulum` plant's
/// smooth Coulomb model). Zero values are not serialized, so files written before the
/// fields existed and files written now with a frictionless plant are the same.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcrobotParams {
    pub m1: f64,
    pub m2: f64,
    pub l1: f64,
    pub l2: f64,
    pub lc1: f64,
    pub lc2: f64,
    #[serde(rename = "I1")]
    pub i1: f64,
    #[serde(rename = "I2")]
    pub i2: f64,
    pub g: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub b1: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub b2: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub cf1: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub cf2: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for AcrobotParams {
    /// The course notebook's `default_params`.
    fn default() -> Self {
        Self {
            m1: 1.0,
            m2: 1.0,
            l1: 1.0,
            l2: 1.0,
            lc1: 0.5,
            lc2: 0.5,
            i1: 1.0,
            i2: 1.0,
            g: 9.81,
            b1: 0.0,
            b2: 0.0,
            cf1: 0.0,
            cf2: 0.0,
        }
    }
}

impl AcrobotParams {
    /// The course model.
    pub fn course() -> Self {
        Self::default()
    }

    /// Gymnasium `Acrobot-v1` (`LINK_MASS_* = 1`, `LINK_LENGTH_* = 1`,
    /// `LINK_COM_POS_* = 0.5`, `LINK_MOI = 1`, g = 9.8).
    pub fn gymnasium() -> Self {
        Self { g: 9.8, ..Self::default() }
    }

    /// Parameters named by a preset: `course` or `gymnasium`.
    pub fn preset(name: &str) -> Result<Self, SimError> {
        match name {
            "course" | "default" => Ok(Self::course()),
            "gymnasium" | "gym" => Ok(Self::gymnasium()),
            other => Err(SimError::InvalidParams(format!(
                "unknown parameter preset `{other}` (expected `course` or `gymnasium`)"
            ))),
        }
    }

    /// Every value finite; masses, lengths and inertias strictly positive;
    /// centre-of-mass distances non-negative; gravity non-negative.
    pub fn validate(&self) -> Result<(), SimError> {
        let named = [
            ("m1", self.m1),
            ("m2", self.m2),
            ("l1", self.l1),
            ("l2", self.l2),
            ("lc1", self.lc1),
            ("lc2", self.lc2),
            ("I1", self.i1),
            ("I2", self.i2),
            ("g", self.g),
            ("b1", self.b1),
            ("b2", self.b2),
            ("cf1", self.cf1),
            ("cf2", self.cf2),
        ];
        for (name, v) in named {
            if !v.is_finite() {
                return Err(SimError::InvalidParams(format!("{name} = {v} is not finite")));
            }
        }
        for (name, v) in
            [("m1", self.m1), ("m2", self.m2), ("l1", self.l1), ("l2", self.l2), ("I1", self.i1), ("I2", self.i2)]
        {
            if v <= 0.0 {
                return Err(SimError::InvalidParams(format!("{name} = {v} must be > 0")));
            }
        }
        for (name, v) in [("lc1", self.lc1), ("lc2", self.lc2), ("g", self.g)] {
            if v < 0.0 {
                return Err(SimError::InvalidParams(format!("{name} = {v} must be >= 0")));
            }
        }
        Ok(())
    }

    /// A copy with `m2` scaled by `factor` (robustness studies: "m2 off by +10 %").
    pub fn with_m2_scaled(&self, factor: f64) -> Self {
        Self { m2: self.m2 * factor, ..*self }
    }

    /// True when any friction coefficient is non-zero.
    pub fn has_friction(&self) -> bool {
        self.b1 != 0.0 || self.b2 != 0.0 || self.cf1 != 0.0 || self.cf2 != 0.0
    }

    /// The friction generalized forces F(ω) = [b1 ω1 + cf1 atan(100 ω1), b2 ω2 + cf2 atan(100 ω2)]
    /// (they enter as M q̈ + h + F = [0, u]).
    pub fn friction(&self, w1: f64, w2: f64) -> (f64, f64) {
        (self.b1 * w1 + self.cf1 * (100.0 * w1).atan(), self.b2 * w2 + self.cf2 * (100.0 * w2).atan())
    }

    /// ∂F/∂ω (diagonal): bᵢ + 100 cfᵢ / (1 + (100 ωᵢ)²).
    pub fn friction_slope(&self, w1: f64, w2: f64) -> (f64, f64) {
        let s = |b: f64, cf: f64, w: f64| b + 100.0 * cf / (1.0 + (100.0 * w) * (100.0 * w));
        (s(self.b1, self.cf1, w1), s(self.b2, self.cf2, w2))
    }

    /// ∂²F/∂ω² (diagonal): −2·10⁶ cfᵢ ωᵢ / (1 + (100 ωᵢ)²)² (the viscous part is linear).
    pub fn friction_curvature(&self, w1: f64, w2: f64) -> (f64, f64) {
        let c = |cf: f64, w: f64| {
            let a = 1.0 + (100.0 * w) * (100.0 * w);
            -2.0e6 * cf * w / (a * a)
        };
        (c(self.cf1, w1), c(self.cf2, w2))
    }
}
