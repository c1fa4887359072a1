//! The shipped Foxglove layout (`acrobot_bringup/foxglove/acrobot.json`), checked as far as it can
//! be without the Foxglove app:
//!
//! * the layout document has Foxglove's top-level keys; the panel tree (`layout`: `direction`
//!   row/column, `first`, `second`, `splitPercentage` in [0, 100]) names exactly the panels of
//!   `configById`, each `Type!id` of a Foxglove panel type (3D, Plot, RawMessages);
//! * every message path (plots, raw messages) starts with a topic the graph publishes (or the user
//!   script's output) and its fields resolve in the message definition (`position[0]` of
//!   `sensor_msgs/JointState`, `data` of `std_msgs/Float64`, ...); the 3D panel's URDF layer reads
//!   `/robot_description` and its frames are URDF links; the plots cover u, θ1, θ2 and the tip;
//! * the user script computing the tip height from `/tf` + `/tf_static` (its source in the layout
//!   is `acrobot_bringup/foxglove/tip_height.ts`) type-checks with `tsc --strict` against the
//!   `./types` interface Foxglove gives scripts (`tests/foxglove/types.ts`), and, run by node on
//!   `/tf` messages of `acrobot_ros::tf` for 200 seeded states, puts the tip at
//!   `acrobot_sim::model::tip_height` (and x at the model's tip x) to 1e-9; before `/tf_static`
//!   has arrived it outputs nothing.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::Command;

use acrobot_msgs::type_hash::parse_fields;
use acrobot_msgs::{msgdef::split_type_name, type_info};
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use tests::peer::workspace_root;

const PANEL_TYPES: [&str; 3] = ["3D", "Plot", "RawMessages"];

fn layout() -> Value {
    let path = workspace_root().join("acrobot_bringup/foxglove/acrobot.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn leaves(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(s) => out.push(s.clone()),
        Value::Object(m) => {
            assert!(matches!(m["direction"].as_str(), Some("row" | "column")), "{node}");
            let split = m.get("splitPercentage").and_then(Value::as_f64).unwrap_or(50.0);
            assert!((0.0..=100.0).contains(&split), "{node}");
            leaves(&m["first"], out);
            leaves(&m["second"], out);
        }
        other => panic!("not a layout node: {other}"),
    }
}

/// Every topic (and its type) the shipped scenarios publish.
fn graph() -> Vec<(String, String)> {
    let dir = workspace_root().join("acrobot_bringup/scenarios");
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let sc = acrobot_ros::launch::Scenario::load(&e.path()).unwrap();
        for t in acrobot_ros::launch::graph_topics(&sc) {
            out.push((t.name, t.ros_type));
        }
    }
    out
}

/// Resolve `.a.b[0].c` in type `ty` (ROS name): Ok(final field's base type).
fn resolve(ty: &str, fields: &str) -> Result<String, String> {
    let mut ty = ty.to_string();
    for part in fields.split('.').filter(|p| !p.is_empty()) {
        let name = part.split('[').next().unwrap();
        let info = type_info(&ty).ok_or(format!("{ty} is not an embedded type"))?;
        let (pkg, _) = split_type_name(info.ros_type).map_err(|e| e.to_string())?;
        let msg = info.definition.split("\n====").next().unwrap();
        let fs = parse_fields(info.ros_type, msg, pkg).map_err(|e| e.to_string())?;
        let f = fs.iter().find(|f| f.name == name).ok_or(format!("{ty} has no field {name}"))?;
        if part.contains('[') && f.field_type.type_id < acrobot_msgs::type_hash::field_type::ARRAY_OFFSET {
            return Err(format!("{ty}.{name} is not an array"));
        }
        ty = if f.field_type.nested_type_name.is_empty() {
            format!("primitive {}", f.field_type.type_id % 48)
        } else {
            f.field_type.nested_type_name.clone()
        };
    }
    Ok(ty)
}

#[test]
fn layout_is_a_foxglove_layout_of_our_topics() {
    let l = layout();
    for key in ["configById", "globalVariables", "userNodes", "playbackConfig", "layout"] {
        assert!(l.get(key).is_some(), "layout lacks `{key}`");
    }
    let configs = l["configById"].as_object().unwrap();
    let mut tree = Vec::new();
    leaves(&l["layout"], &mut tree);
    let in_tree: BTreeSet<&str> = tree.iter().map(String::as_str).collect();
    assert_eq!(in_tree.len(), tree.len(), "a panel appears twice: {tree:?}");
    assert_eq!(in_tree, configs.keys().map(String::as_str).collect(), "layout tree vs configById");
    for id in configs.keys() {
        assert!(PANEL_TYPES.contains(&id.split('!').next().unwrap()), "unknown panel type: {id}");
    }

    let scripts = l["userNodes"].as_object().unwrap();
    assert_eq!(scripts.len(), 1);
    let script = scripts.values().next().unwrap();
    let file = std::fs::read_to_string(workspace_root().join("acrobot_bringup/foxglove/tip_height.ts")).unwrap();
    assert_eq!(script["sourceCode"].as_str(), Some(file.as_str()), "layout's script differs from tip_height.ts");
    assert!(file.contains("export const output = \"/studio_script/tip_height\";"));
    assert!(file.contains("export const inputs = [\"/tf\", \"/tf_static\"];"));

    let graph = graph();
    let type_of = |topic: &str| graph.iter().find(|(n, _)| n == topic).map(|(_, t)| t.clone());
    let mut plotted = Vec::new();
    for (id, c) in configs {
        let mut paths: Vec<String> = Vec::new();
        if id.starts_with("Plot!") {
            paths.extend(c["paths"].as_array().unwrap().iter().map(|p| p["value"].as_str().unwrap().to_string()));
        }
        if let Some(t) = c.get("topicPath").and_then(Value::as_str) {
            paths.push(t.to_string());
        }
        for path in paths {
            let (topic, fields) = match path.find('.') {
                Some(i) => (&path[..i], &path[i..]),
                None => (path.as_str(), ""),
            };
            if topic == "/studio_script/tip_height" {
                assert_eq!(fields, ".data", "the script outputs {{data, tip_x}}");
            } else {
                let ty = type_of(topic).unwrap_or_else(|| panic!("{id}: {topic} is not a graph topic"));
                let last = resolve(&ty, fields).unwrap_or_else(|e| panic!("{id}: {path}: {e}"));
                if id.starts_with("Plot!") {
                    assert!(last.starts_with("primitive"), "{id}: {path} is not a number ({last})");
                }
            }
            plotted.push(path);
        }
    }
    for want in [
        "/acrobot/effort.data",
        "/joint_states.position[0]",
        "/joint_states.position[1]",
        "/studio_script/tip_height.data",
    ] {
        assert!(plotted.iter().any(|p| p == want), "no plot of {want}: {plotted:?}");
    }
    let three_d = &configs["3D!acrobot"];
    let urdf = &three_d["layers"]["urdf"];
    assert_eq!((urdf["layerId"].as_str(), urdf["sourceType"].as_str()), (Some("foxglove.Urdf"), Some("topic")));
    assert_eq!(urdf["topic"].as_str(), Some(acrobot_ros::names::ROBOT_DESCRIPTION));
    let links = acrobot_sim::urdf::LINKS;
    assert!(links.contains(&three_d["followTf"].as_str().unwrap()));
    assert!(links.contains(&three_d["layers"]["grid"]["frameId"].as_str().unwrap()));
    for t in ["/tf", "/tf_static", "/robot_description"] {
        assert!(type_of(t).is_some(), "{t} is not published by the shipped scenarios");
    }
}

fn tool(name: &str) -> PathBuf {
    let found = std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join(name)).find(|f| f.is_file()))
        .unwrap_or_else(|| {
            panic!("`{name}` not found: install the Debian packages nodejs node-typescript (scripts/test)")
        });
    found
}

fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{what} failed:\n{text}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn tip_height_script_type_checks_and_computes_the_models_tip() {
    let dir = std::env::temp_dir().join(format!("acrobot_foxglove_layout_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let l = layout();
    let src = l["userNodes"].as_object().unwrap().values().next().unwrap()["sourceCode"].as_str().unwrap().to_string();
    std::fs::write(dir.join("tip_height.ts"), src).unwrap();
    std::fs::copy(workspace_root().join("tests/foxglove/types.ts"), dir.join("types.ts")).unwrap();
    run(
        Command::new(tool("tsc"))
            .args(["--strict", "--noEmitOnError", "--target", "es2020", "--module", "commonjs", "--outDir", "out"])
            .arg("tip_height.ts")
            .current_dir(&dir),
        "tsc --strict tip_height.ts",
    );

    let p = acrobot_sim::AcrobotParams { l1: 1.3, l2: 0.9, ..Default::default() };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(15);
    let stamp = acrobot_msgs::Time { sec: 1, nanosec: 0 };
    let states: Vec<acrobot_sim::State> = (0..200)
        .map(|_| acrobot_sim::State::new(rng.gen_range(-7.0..7.0), rng.gen_range(-7.0..7.0), 0.0, 0.0))
        .collect();
    let tf: Vec<Value> =
        states.iter().map(|x| json!(acrobot_ros::tf::dynamic_transforms(&p, x, stamp).unwrap())).collect();
    let events = json!({
        "early": tf[0],
        "static": acrobot_ros::tf::static_transforms(&p).unwrap(),
        "tf": tf,
    });
    std::fs::write(dir.join("events.json"), events.to_string()).unwrap();
    let runner = r#"
const s = require("./out/tip_height.js");
const ev = require("./events.json");
const t = { sec: 0, nsec: 0 };
const early = s.default({ topic: "/tf", receiveTime: t, message: ev.early });
s.default({ topic: "/tf_static", receiveTime: t, message: ev.static });
const out = ev.tf.map((m) => s.default({ topic: "/tf", receiveTime: t, message: m }));
console.log(JSON.stringify({ early: early === undefined ? null : early, out }));
"#;
    std::fs::write(dir.join("run.js"), runner).unwrap();
    let got: Value = serde_json::from_str(&run(Command::new(tool("node")).arg("run.js").current_dir(&dir), "node"))
        .expect("runner JSON");
    assert_eq!(got["early"], Value::Null, "a tip before /tf_static arrived");
    let (mut worst_z, mut worst_x) = (0.0f64, 0.0f64);
    for (x, o) in states.iter().zip(got["out"].as_array().unwrap()) {
        let z = o["data"].as_f64().unwrap_or_else(|| panic!("no tip height: {o}"));
        worst_z = worst_z.max((z - acrobot_sim::model::tip_height(&p, x)).abs());
        let [_, (tx, _)] = acrobot_sim::model::link_positions(&p, x);
        worst_x = worst_x.max((o["tip_x"].as_f64().unwrap() - tx).abs());
    }
    eprintln!("tip_height.ts on 200 states: max |z - tip_height| = {worst_z:.3e}, max |x - tip x| = {worst_x:.3e}");
    assert!(worst_z <= 1e-9 && worst_x <= 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}
