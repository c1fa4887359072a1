//! Our acrobot URDF (`acrobot_sim::urdf`) read by an independent URDF library, yourdfpy
//! (`peers/urdf_yourdfpy.py`): it must parse and validate, carry the plant's masses, centre-of-mass
//! offsets and inertias, and its forward kinematics at a set of joint positions must equal ours
//! (every `/tf` edge and every link pose, 1e-9) and the planar model's tip position
//! (`model::tip_height`, `model::link_positions`). Both the default (`continuous` joints) and the
//! `revolute` variant with limits are checked.

use acrobot_sim::model::{link_positions, tip_height};
use acrobot_sim::urdf::{forward_kinematics, link_poses, urdf, JointLimits, UrdfOptions, JOINTS};
use acrobot_sim::{AcrobotParams, State};
use serde_json::{json, Value};
use tests::peer::run_peer;

fn matrix(v: &Value) -> nalgebra::Matrix4<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).expect("4x4 matrix");
    nalgebra::Matrix4::from_fn(|r, c| rows[r][c])
}

fn configs() -> Vec<[f64; 2]> {
    let mut out = vec![[0.0, 0.0], [std::f64::consts::PI, 0.0], [0.3, 0.4], [-1.2, 2.9], [6.0, -5.5]];
    for k in 0..12 {
        let a = k as f64 * 0.61 - 3.0;
        out.push([a, 1.7 - 0.37 * k as f64]);
    }
    out
}

fn check(p: &AcrobotParams, opts: &UrdfOptions, failures: &mut Vec<String>) {
    let text = urdf(p, opts).expect("urdf");
    let cfgs = configs();
    let out = run_peer("urdf_yourdfpy.py", &[], Some(&json!({ "urdf": text, "configs": cfgs }).to_string()));
    let tag = if opts.limits.is_some() { "revolute" } else { "continuous" };
    let mut fail = |s: String| failures.push(format!("[{tag}] {s}"));
    if out["valid"] != json!(true) {
        fail("yourdfpy says the URDF is not valid".into());
    }
    if out["actuated"] != json!(JOINTS) {
        fail(format!("actuated joints {}", out["actuated"]));
    }
    for j in JOINTS {
        let jj = &out["joints"][j];
        if jj["type"] != tag || jj["axis"] != json!([0.0, -1.0, 0.0]) {
            fail(format!("joint {j}: {jj}"));
        }
    }
    let r = |l: f64| opts.radius_fraction * l;
    for (link, m, lc, i, rad) in [("link1", p.m1, p.lc1, p.i1, r(p.l1)), ("link2", p.m2, p.lc2, p.i2, r(p.l2))] {
        let li = &out["links"][link];
        let com = matrix(&li["com_origin"]);
        let inertia: Vec<Vec<f64>> = serde_json::from_value(li["inertia"].clone()).unwrap();
        let expected = [[i, 0.0, 0.0], [0.0, i, 0.0], [0.0, 0.0, m * rad * rad / 2.0]];
        let com_ok = (com.fixed_view::<3, 1>(0, 3).into_owned() - nalgebra::Vector3::new(0.0, 0.0, -lc)).norm() == 0.0;
        if li["mass"].as_f64() != Some(m) || !com_ok || inertia != expected {
            fail(format!("{link} inertial {li} vs m = {m}, lc = {lc}, I = {i}"));
        }
    }
    let mut worst = 0.0f64;
    for (c, got) in cfgs.iter().zip(out["configs"].as_array().unwrap()) {
        let x = State::new(c[0], c[1], 0.0, 0.0);
        for (frame, pose) in link_poses(p, &x).unwrap().iter().skip(1) {
            let theirs = matrix(&got["poses"][*frame]);
            let err = (theirs - pose.to_homogeneous()).abs().max();
            worst = worst.max(err);
            if err > 1e-9 {
                fail(format!("cfg {c:?}: {frame} pose differs by {err:e}"));
            }
        }
        for e in forward_kinematics(p, &x).unwrap() {
            let theirs = matrix(&got["edges"][format!("{}->{}", e.parent, e.child)]);
            let err = (theirs - e.transform.to_homogeneous()).abs().max();
            if err > 1e-9 {
                fail(format!("cfg {c:?}: edge {}->{} differs by {err:e}", e.parent, e.child));
            }
        }
        let tip = matrix(&got["poses"]["tip"]);
        let [_, (tx, _)] = link_positions(p, &x);
        let (dz, dx) = ((tip[(2, 3)] - tip_height(p, &x)).abs(), (tip[(0, 3)] - tx).abs());
        worst = worst.max(dz).max(dx);
        if dz > 1e-9 || dx > 1e-9 || tip[(1, 3)].abs() > 1e-12 {
            fail(format!("cfg {c:?}: yourdfpy tip {:?} vs model x {tx}, height {}", tip.column(3), tip_height(p, &x)));
        }
    }
    let n = cfgs.len();
    eprintln!("[{tag}] {n} configurations, worst |yourdfpy - ours| = {worst:e} (yourdfpy {})", out["version"]);
}

#[test]
fn yourdfpy_parses_our_urdf_and_agrees_on_kinematics() {
    let p = AcrobotParams {
        m1: 1.3,
        m2: 0.8,
        l1: 1.1,
        l2: 0.9,
        lc1: 0.45,
        lc2: 0.6,
        i1: 0.2,
        i2: 0.15,
        g: 9.81,
        ..AcrobotParams::default()
    };
    let mut failures = Vec::new();
    check(&p, &UrdfOptions::default(), &mut failures);
    let limited = UrdfOptions { limits: Some(JointLimits { lower: -7.0, upper: 7.0 }), ..Default::default() };
    check(&AcrobotParams::default(), &limited, &mut failures);
    assert!(failures.is_empty(), "{} mismatches:\n{}", failures.len(), failures.join("\n"));
}
