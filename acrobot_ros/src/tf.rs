//! `/tf` and `/tf_static` of the simulated acrobot, as `robot_state_publisher` would send them for
//! the URDF on `/robot_description` (`acrobot_sim::urdf`).
//!
//! The simulator publishes, with every `/joint_states` sample stamped t (same stamp):
//!
//! ```text
//! /tf        = [ base_link → link1 : Rot_{−y}(θ1),
//!                link1 → link2     : Trans(0, 0, −l1) · Rot_{−y}(θ2) ]
//! /tf_static = [ link2 → tip       : Trans(0, 0, −l2) ]            (once, stamp 0)
//! ```
//!
//! i.e. the moving joints on `/tf` and the fixed joint on `/tf_static`, exactly as
//! `robot_state_publisher` splits them; the frame names are the URDF's links
//! ([`acrobot_sim::urdf::LINKS`]). Each `geometry_msgs/Transform` is the child frame's pose in the
//! parent, `p_parent = R(q) p_child + t`, with `q = (x, y, z, w)` the unit quaternion of the
//! rotation, so the tip in `base_link` is the composition `T(base→l1) · T(l1→l2) · T(l2→tip)`,
//! whose z is `acrobot_sim::model::tip_height`.
//!
//! QoS: `/tf_static` as tf2's `StaticTransformBroadcaster` (reliable, transient local, keep last 1:
//! [`crate::qos::description`]); `/tf` with the `/joint_states` profile ([`crate::qos::state`]:
//! reliable, transient local, keep last 10) — tf2's dynamic broadcaster is volatile, keep last 100;
//! a volatile `tf2_ros::TransformListener` matches either, and transient local lets a recorder
//! that joins late still get the first samples, as it does for `/joint_states`.

use acrobot_msgs::{Header, Quaternion, TFMessage, Time, Transform, TransformStamped, Vector3};
use acrobot_sim::urdf::{forward_kinematics, FrameTransform, UrdfError};
use acrobot_sim::{AcrobotParams, State};

fn stamped(edge: &FrameTransform, stamp: Time) -> TransformStamped {
    let ([x, y, z], [qx, qy, qz, qw]) = edge.translation_rotation();
    TransformStamped {
        header: Header::new(stamp, edge.parent),
        child_frame_id: edge.child.to_string(),
        transform: Transform { translation: Vector3 { x, y, z }, rotation: Quaternion { x: qx, y: qy, z: qz, w: qw } },
    }
}

/// The `/tf` message at state `x` (joint positions `x[0]`, `x[1]`), stamped `stamp`:
/// base_link → link1 and link1 → link2.
pub fn dynamic_transforms(p: &AcrobotParams, x: &State, stamp: Time) -> Result<TFMessage, UrdfError> {
    let [a, b, _] = forward_kinematics(p, x)?;
    Ok(TFMessage { transforms: vec![stamped(&a, stamp), stamped(&b, stamp)] })
}

/// The `/tf_static` message: link2 → tip (stamp 0, as `robot_state_publisher` stamps fixed joints
/// at start-up; a static transform holds for every time).
pub fn static_transforms(p: &AcrobotParams) -> Result<TFMessage, UrdfError> {
    let [_, _, c] = forward_kinematics(p, &State::zeros())?;
    Ok(TFMessage { transforms: vec![stamped(&c, Time::ZERO)] })
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_sim::model::tip_height;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn iso(t: &TransformStamped) -> Isometry3<f64> {
        let (v, q) = (t.transform.translation, t.transform.rotation);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
        Isometry3::from_parts(Translation3::new(v.x, v.y, v.z), q)
    }

    #[test]
    fn composed_tf_is_the_models_tip_and_frames_are_the_urdf_links() {
        let p = AcrobotParams { l1: 1.2, l2: 0.8, ..Default::default() };
        let x = State::new(2.0, -0.7, 0.3, 0.1);
        let d = dynamic_transforms(&p, &x, Time { sec: 3, nanosec: 5 }).unwrap();
        let s = static_transforms(&p).unwrap();
        let frames: Vec<(&str, &str)> = d
            .transforms
            .iter()
            .chain(&s.transforms)
            .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
            .collect();
        let links = acrobot_sim::urdf::LINKS;
        assert_eq!(frames, [(links[0], links[1]), (links[1], links[2]), (links[2], links[3])]);
        assert!(d.transforms.iter().all(|t| t.header.stamp == Time { sec: 3, nanosec: 5 }));
        let tip = iso(&d.transforms[0]) * iso(&d.transforms[1]) * iso(&s.transforms[0]);
        let v = tip.translation.vector;
        assert!((v.z - tip_height(&p, &x)).abs() < 1e-12, "{} vs {}", v.z, tip_height(&p, &x));
        assert!(v.y.abs() < 1e-15);
        let bad = State::new(f64::NAN, 0.0, 0.0, 0.0);
        assert!(dynamic_transforms(&p, &bad, Time::ZERO).is_err());
    }
}
