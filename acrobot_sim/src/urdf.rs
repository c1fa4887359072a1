//! The acrobot as a URDF robot, and the `/tf` transforms `robot_state_publisher` would publish.
//!
//! Frames (URDF: x forward, y left, z up): the planar model's x (right) is the URDF x axis and its
//! y (up) is z, so the motion is in the x–z plane and θ1 = 0 hangs along −z.
//!
//! ```text
//! base_link ──shoulder(θ1)──▶ link1 ──elbow(θ2)──▶ link2 ──tip (fixed)──▶ tip
//!   origin 0                   origin (0, 0, −l1)      origin (0, 0, −l2)
//! ```
//!
//! Both joints turn about the axis (0, −1, 0): a rotation by θ about −y maps the hanging link
//! (0, 0, −l) to (l sin θ, 0, −l cos θ), which is [`crate::model::link_positions`] with the
//! model's y as z. Hence
//!
//! ```text
//! T(base_link → link1) = Rot_{−y}(θ1)
//! T(link1 → link2)     = Trans(0, 0, −l1) · Rot_{−y}(θ2)
//! T(link2 → tip)       = Trans(0, 0, −l2)
//! tip in base_link     = (l1 sin θ1 + l2 sin(θ1 + θ2), 0, −l1 cos θ1 − l2 cos(θ1 + θ2))
//! ```
//!
//! whose z is [`crate::model::tip_height`]. Inertial tags: mass m_i, centre of mass at
//! (0, 0, −lc_i) in the link frame, inertia about the COM with `iyy = I_i` (the axis the planar
//! dynamics uses), `ixx = I_i` (a rod symmetric about its own axis) and `izz = m_i r_i² / 2` (the
//! visual cylinder of radius r_i about its long axis), so the tensor is positive definite and
//! meets the triangle inequalities simulators check. Visuals are cylinders of length l_i along
//! the link. The joints are `continuous` (URDF's revolute joint without position limits: the
//! acrobot's joints turn freely, and θ1 is not wrapped) unless [`UrdfOptions::limits`] asks for
//! `revolute` joints with limits; the elbow carries the torque limit, the shoulder is passive
//! (effort limit 0).

use std::fmt::Write as _;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::SimError;
use crate::model::State;
use crate::params::AcrobotParams;

/// The joint names (`sensor_msgs/JointState.name` on `/joint_states`).
pub const JOINTS: [&str; 2] = ["shoulder", "elbow"];
/// The link names, root first.
pub const LINKS: [&str; 4] = ["base_link", "link1", "link2", "tip"];

/// Why no URDF or transform could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UrdfError {
    #[error(transparent)]
    Params(#[from] SimError),
    #[error("robot name {0:?} must be non-empty ASCII letters, digits, `_` or `-`")]
    BadName(String),
    #[error("invalid URDF option: {0}")]
    BadOption(String),
    #[error("joint positions ({0}, {1}) are not finite")]
    NonFinite(f64, f64),
}

/// Position limits for `revolute` joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
}

/// What [`urdf`] writes besides the physical parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfOptions {
    /// `<robot name=…>`.
    pub name: String,
    /// Visual cylinder radius as a fraction of the link length.
    pub radius_fraction: f64,
    /// `None`: `continuous` joints; `Some`: `revolute` joints with these position limits.
    pub limits: Option<JointLimits>,
    /// Elbow torque limit [N m] (`<limit effort>`).
    pub effort_limit: f64,
    /// Joint speed limit [rad/s] (`<limit velocity>`).
    pub velocity_limit: f64,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        Self { name: "acrobot".into(), radius_fraction: 0.05, limits: None, effort_limit: 20.0, velocity_limit: 50.0 }
    }
}

impl UrdfOptions {
    fn validate(&self) -> Result<(), UrdfError> {
        let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
        if self.name.is_empty() || !self.name.chars().all(ok) {
            return Err(UrdfError::BadName(self.name.clone()));
        }
        let positive = [("radius_fraction", self.radius_fraction), ("velocity_limit", self.velocity_limit)];
        for (n, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(UrdfError::BadOption(format!("{n} = {v} must be finite and > 0")));
            }
        }
        if !(self.effort_limit.is_finite() && self.effort_limit >= 0.0) {
            return Err(UrdfError::BadOption(format!("effort_limit = {} must be finite and >= 0", self.effort_limit)));
        }
        if let Some(l) = self.limits {
            if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
                let msg = format!("limits [{}, {}] must be finite, lower < upper", l.lower, l.upper);
                return Err(UrdfError::BadOption(msg));
            }
        }
        Ok(())
    }
}

fn link(out: &mut String, name: &str, m: f64, l: f64, lc: f64, inertia: f64, r: f64) {
    let izz = m * r * r / 2.0;
    let _ = write!(
        out,
        r#"  <link name="{name}">
    <inertial>
      <origin xyz="0 0 {com}" rpy="0 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{izz}"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {mid}" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="{r}" length="{l}"/>
      </geometry>
    </visual>
  </link>
"#,
        com = -lc,
        mid = -l / 2.0,
    );
}

fn joint(out: &mut String, name: &str, parent: &str, child: &str, z: f64, opts: &UrdfOptions, effort: f64) {
    let ty = if opts.limits.is_some() { "revolute" } else { "continuous" };
    let _ = writeln!(out, r#"  <joint name="{name}" type="{ty}">"#);
    let _ = writeln!(out, r#"    <parent link="{parent}"/>"#);
    let _ = writeln!(out, r#"    <child link="{child}"/>"#);
    let _ = writeln!(out, r#"    <origin xyz="0 0 {z}" rpy="0 0 0"/>"#);
    let _ = writeln!(out, r#"    <axis xyz="0 -1 0"/>"#);
    let v = opts.velocity_limit;
    match opts.limits {
        Some(l) => {
            let (lo, hi) = (l.lower, l.upper);
            let _ = writeln!(out, r#"    <limit lower="{lo}" upper="{hi}" effort="{effort}" velocity="{v}"/>"#);
        }
        None => {
            let _ = writeln!(out, r#"    <limit effort="{effort}" velocity="{v}"/>"#);
        }
    }
    let _ = writeln!(out, "  </joint>");
}

/// The URDF text of the acrobot with parameters `p` (numbers written in Rust's shortest
/// round-trip form, so a parser reads back exactly `p`).
pub fn urdf(p: &AcrobotParams, opts: &UrdfOptions) -> Result<String, UrdfError> {
    p.validate()?;
    opts.validate()?;
    let (r1, r2) = (opts.radius_fraction * p.l1, opts.radius_fraction * p.l2);
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(s, "<!-- Generated by acrobot_sim::urdf from AcrobotParams {p:?} -->");
    let _ = writeln!(s, r#"<robot name="{}">"#, opts.name);
    let _ = writeln!(s, "  <link name=\"base_link\">\n    <visual>\n      <geometry>");
    let _ = writeln!(s, "        <sphere radius=\"{}\"/>\n      </geometry>\n    </visual>\n  </link>", 1.5 * r1);
    link(&mut s, "link1", p.m1, p.l1, p.lc1, p.i1, r1);
    link(&mut s, "link2", p.m2, p.l2, p.lc2, p.i2, r2);
    let _ = writeln!(s, "  <link name=\"tip\"/>");
    joint(&mut s, "shoulder", "base_link", "link1", 0.0, opts, 0.0);
    joint(&mut s, "elbow", "link1", "link2", -p.l1, opts, opts.effort_limit);
    let _ = writeln!(s, "  <joint name=\"tip\" type=\"fixed\">");
    let _ = writeln!(s, "    <parent link=\"link2\"/>\n    <child link=\"tip\"/>");
    let _ = writeln!(s, "    <origin xyz=\"0 0 {}\" rpy=\"0 0 0\"/>\n  </joint>", -p.l2);
    let _ = writeln!(s, "</robot>");
    Ok(s)
}

/// One `/tf` edge: `child`'s pose in `parent` (a `geometry_msgs/TransformStamped` without stamp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTransform {
    pub parent: &'static str,
    pub child: &'static str,
    pub transform: Isometry3<f64>,
}

impl FrameTransform {
    /// Translation `[x, y, z]` and rotation quaternion `[x, y, z, w]` (the ROS field order).
    pub fn translation_rotation(&self) -> ([f64; 3], [f64; 4]) {
        let t = self.transform.translation.vector;
        let q = self.transform.rotation.quaternion();
        ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
    }
}

fn about_minus_y(theta: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&-Vector3::y_axis(), theta)
}

/// The three `/tf` edges at joint positions (θ1, θ2) = (x[0], x[1]): base_link → link1 and
/// link1 → link2 (what `robot_state_publisher` sends on `/tf` from `/joint_states`), and the fixed
/// link2 → tip (sent once on `/tf_static`).
pub fn forward_kinematics(p: &AcrobotParams, x: &State) -> Result<[FrameTransform; 3], UrdfError> {
    p.validate()?;
    let (th1, th2) = (x[0], x[1]);
    if !(th1.is_finite() && th2.is_finite()) {
        return Err(UrdfError::NonFinite(th1, th2));
    }
    let down = |l: f64| Translation3::new(0.0, 0.0, -l);
    let edge = |parent, child, transform| FrameTransform { parent, child, transform };
    Ok([
        edge("base_link", "link1", Isometry3::from_parts(down(0.0), about_minus_y(th1))),
        edge("link1", "link2", Isometry3::from_parts(down(p.l1), about_minus_y(th2))),
        edge("link2", "tip", Isometry3::from_parts(down(p.l2), UnitQuaternion::identity())),
    ])
}

/// Every link's pose in `base_link` (the chained [`forward_kinematics`]), in [`LINKS`] order.
pub fn link_poses(p: &AcrobotParams, x: &State) -> Result<[(&'static str, Isometry3<f64>); 4], UrdfError> {
    let [a, b, c] = forward_kinematics(p, x)?;
    let l1 = a.transform;
    let l2 = l1 * b.transform;
    let tip = l2 * c.transform;
    Ok([("base_link", Isometry3::identity()), ("link1", l1), ("link2", l2), ("tip", tip)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{link_positions, tip_height};

    #[test]
    fn fk_matches_the_planar_model() {
        let p = AcrobotParams { l1: 1.3, l2: 0.7, ..Default::default() };
        for x in [State::new(0.0, 0.0, 0.0, 0.0), State::new(0.3, -1.1, 0.0, 0.0), State::new(7.0, 2.5, 1.0, 2.0)] {
            let poses = link_poses(&p, &x).unwrap();
            let [(ex, ey), (tx, ty)] = link_positions(&p, &x);
            let elbow = poses[2].1.translation.vector;
            let tip = poses[3].1.translation.vector;
            assert!((elbow - Vector3::new(ex, 0.0, ey)).norm() < 1e-12);
            assert!((tip - Vector3::new(tx, 0.0, ty)).norm() < 1e-12);
            assert!((tip.z - tip_height(&p, &x)).abs() < 1e-12);
        }
        let up = link_poses(&p, &crate::model::upright()).unwrap();
        assert!((up[3].1.translation.vector - Vector3::new(0.0, 0.0, 2.0)).norm() < 1e-12);
    }

    #[test]
    fn urdf_has_the_parts_and_bad_input_is_typed() {
        let s = urdf(&AcrobotParams::default(), &UrdfOptions::default()).unwrap();
        let parts = [r#"<joint name="shoulder" type="continuous">"#, r#"<axis xyz="0 -1 0"/>"#, r#"<mass value="1"/>"#];
        for part in parts {
            assert!(s.contains(part), "{part} missing");
        }
        let limited = UrdfOptions { limits: Some(JointLimits { lower: -7.0, upper: 7.0 }), ..Default::default() };
        assert!(urdf(&AcrobotParams::default(), &limited).unwrap().contains(r#"type="revolute""#));
        let bad = AcrobotParams { m1: -1.0, ..Default::default() };
        assert!(matches!(urdf(&bad, &UrdfOptions::default()), Err(UrdfError::Params(_))));
        let name = UrdfOptions { name: "a\"b".into(), ..Default::default() };
        assert!(matches!(urdf(&AcrobotParams::default(), &name), Err(UrdfError::BadName(_))));
        let lim = UrdfOptions { limits: Some(JointLimits { lower: 1.0, upper: 0.0 }), ..Default::default() };
        assert!(matches!(urdf(&AcrobotParams::default(), &lim), Err(UrdfError::BadOption(_))));
        let x = State::new(f64::NAN, 0.0, 0.0, 0.0);
        assert!(matches!(forward_kinematics(&AcrobotParams::default(), &x), Err(UrdfError::NonFinite(..))));
    }
}
