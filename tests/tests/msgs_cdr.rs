//! CDR bytes of every acrobot_msgs type against Cyclone DDS's own serializer (Python `cyclonedds`,
//! IDL types named `pkg::msg::dds_::Type_`, XCDR1 little-endian): byte-for-byte equality of
//! `to_cdr`, `from_cdr` of Cyclone's bytes, and Cyclone's decoding of ours. The cases cover empty
//! and non-empty sequences and strings of lengths 0..=9 so every alignment/padding case occurs
//! (a string of n bytes occupies 4 + n + 1 bytes, shifting the next 8-byte field by 0..7).

use acrobot_msgs::*;
use serde_json::{json, Value};
use tests::peer::run_peer;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex")).collect()
}

type Check = Box<dyn Fn(&[u8]) -> Result<(), String>>;

struct Case {
    ty: &'static str,
    label: String,
    value: Value,
    ours: Vec<u8>,
    decode_check: Check,
}

fn case<T: RosMessage + PartialEq + std::fmt::Debug + Clone + 'static>(label: &str, msg: T) -> Case {
    let ours = to_cdr(&msg).expect("encodes");
    let value = serde_json::to_value(&msg).expect("json");
    let expected = msg.clone();
    Case {
        ty: T::ROS_TYPE,
        label: label.to_string(),
        value,
        ours,
        decode_check: Box::new(move |bytes| match from_cdr::<T>(bytes) {
            Ok(v) if v == expected => Ok(()),
            Ok(v) => Err(format!("decoded {v:?}, expected {expected:?}")),
            Err(e) => Err(e.to_string()),
        }),
    }
}

fn stamp(sec: i32, nanosec: u32) -> Time {
    Time { sec, nanosec }
}

fn cases() -> Vec<Case> {
    let mut v = vec![
        case("time zero", Time::ZERO),
        case("time negative", Time::from_secs_f64(-1.7).unwrap()),
        case("time max", stamp(i32::MAX, 999_999_999)),
        case("float64", Float64 { data: -0.125 }),
        case("float64 tiny", Float64 { data: f64::MIN_POSITIVE }),
        case("clock", Clock { clock: stamp(12, 345_678_901) }),
        case("joint_state empty", JointState::default()),
        case(
            "joint_state acrobot",
            JointState {
                header: Header::new(stamp(3, 20_000_000), ""),
                name: vec!["shoulder".into(), "elbow".into()],
                position: vec![std::f64::consts::PI, -0.1],
                velocity: vec![1e-300, 2.5],
                effort: vec![0.75, 0.0],
            },
        ),
        case(
            "joint_state ragged",
            JointState {
                header: Header::new(stamp(0, 1), "base_link"),
                name: vec!["a".into(), "".into(), "abc".into()],
                position: vec![],
                velocity: vec![1.0, 2.0, 3.0],
                effort: vec![],
            },
        ),
        case(
            "controller_status",
            ControllerStatus {
                header: Header::new(stamp(1, 500_000_000), "acrobot"),
                controller: "mpc".into(),
                mode: "track".into(),
                effort: -3.25,
                state_stamp: stamp(1, 480_000_000),
                seq: u64::MAX - 7,
                solve_time: 1.5e-3,
                solver_status: ControllerStatus::SOLVER_ALMOST_SOLVED,
                solver_status_name: "almost_solved".into(),
            },
        ),
        case("controller_status empty", ControllerStatus::default()),
        case("hybrid_status empty", HybridStatus::default()),
        case(
            "hybrid_status fallback",
            HybridStatus {
                header: Header::new(stamp(7, 3), "x"),
                mode: "balance".into(),
                active_candidate: "".into(),
                effort: 0.0,
                state_stamp: stamp(7, 1),
                switch_count: 3,
                last_switch_stamp: stamp(6, 999_999_999),
                candidates: vec!["lqr".into(), "mpc".into(), "rl/ppo_swingup".into()],
                candidate_age: vec![0.02, -1.0, 0.5],
                candidate_stale: vec![false, true, true],
                fallback: true,
                fallback_reason: HybridStatus::REASON_STALE,
                fallback_detail: "mpc answer 0.5 s old (limit 0.1 s)".into(),
            },
        ),
        case("simulator_status empty", SimulatorStatus::default()),
        case(
            "simulator_status answers",
            SimulatorStatus {
                header: Header::new(stamp(3, 40_000_000), ""),
                stale: true,
                stale_time: 0.013,
                effort: -0.0,
                answered_stamps: vec![stamp(3, 0), stamp(3, 20_000_000)],
                latency: vec![0.031, 1.25e-4],
                missed_deadline: true,
                missed_deadlines: 17,
                stale_periods: u64::MAX - 1,
            },
        ),
    ];
    let tf = |parent: &str, child: &str, x: f64| TransformStamped {
        header: Header::new(stamp(4, 20_000_000), parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 { x, y: 0.0, z: -1.0 },
            rotation: Quaternion { x: 0.0, y: -0.3, z: 0.0, w: (1.0f64 - 0.09).sqrt() },
        },
    };
    v.push(case("vector3", Vector3 { x: 1.0, y: -2.5, z: 1e-300 }));
    v.push(case("quaternion default", Quaternion::default()));
    v.push(case("transform", tf("a", "b", 0.5).transform));
    v.push(case("transform_stamped", tf("base_link", "link1", 0.0)));
    v.push(case("tf_message empty", TFMessage::default()));
    v.push(case(
        "tf_message acrobot",
        TFMessage { transforms: vec![tf("base_link", "link1", 0.0), tf("link1", "link2", 0.1)] },
    ));
    // Header frame_id of every length 0..=9: the string end moves across all alignments.
    for n in 0..=9 {
        let s: String = "abcdefghij"[..n].to_string();
        v.push(case(&format!("header frame_id len {n}"), Header::new(stamp(n as i32, 7), s.clone())));
        v.push(case(
            &format!("joint_state name len {n}"),
            JointState {
                header: Header::new(stamp(1, 2), s.clone()),
                name: vec![s.clone()],
                position: vec![n as f64 + 0.5],
                velocity: vec![],
                effort: vec![-(n as f64)],
            },
        ));
        v.push(case(&format!("tf_message frame len {n}"), TFMessage { transforms: vec![tf(&s, &s, n as f64)] }));
        v.push(case(
            &format!("controller_status strings len {n}"),
            ControllerStatus {
                controller: s.clone(),
                mode: s.clone(),
                effort: 1.0,
                solve_time: 2.0,
                ..Default::default()
            },
        ));
    }
    v
}

#[test]
fn cdr_matches_cyclone_byte_for_byte_both_ways() {
    let cases = cases();
    let req = json!({
        "cases": cases.iter().map(|c| json!({"type": c.ty, "value": c.value, "rust_hex": hex(&c.ours)})).collect::<Vec<_>>()
    });
    let out = run_peer("cdr_cyclone.py", &[], Some(&req.to_string()));
    let got = out["cases"].as_array().expect("cases array");
    assert_eq!(got.len(), cases.len());
    let mut failures = Vec::new();
    for (c, g) in cases.iter().zip(got) {
        let theirs = unhex(g["hex"].as_str().expect("hex"));
        if theirs != c.ours {
            failures.push(format!("{}: ours {} != cyclone {}", c.label, hex(&c.ours), hex(&theirs)));
        }
        if let Err(e) = (c.decode_check)(&theirs) {
            failures.push(format!("{}: from_cdr(cyclone bytes): {e}", c.label));
        }
        if g["decoded"] != c.value {
            failures.push(format!("{}: cyclone decoded ours as {} (expected {})", c.label, g["decoded"], c.value));
        }
    }
    assert!(failures.is_empty(), "{} of {} cases differ:\n{}", failures.len(), cases.len(), failures.join("\n"));
}

#[test]
fn header_layout_is_the_documented_one() {
    // Worked example of the layout rules in acrobot_msgs::cdr, independent of any serializer.
    let b = to_cdr(&Header::new(stamp(1, 2), "ab")).unwrap();
    assert_eq!(b, [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
}
