//! Expands the complete `ros2msg` definition (rosbag2's form, see `src/msgdef.rs`) of every
//! embedded message type at build time, from the `.msg` files in `msg/` (this package,
//! `acrobot_msgs`) and `upstream/<pkg>/msg/` (the ROS 2 Jazzy standard messages), into
//! `$OUT_DIR/defs/<pkg>__<Type>.txt`, which `src/lib.rs` embeds with `include_str!`.
//! A missing dependency fails the build.

#[path = "src/msgdef.rs"]
#[allow(dead_code)]
mod msgdef;

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, pkg: &str, out: &mut BTreeMap<(String, String), String>) {
    println!("cargo:rerun-if-changed={}", dir.display());
    let Ok(entries) = fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some("msg") {
            continue;
        }
        println!("cargo:rerun-if-changed={}", path.display());
        let ty = path.file_stem().and_then(|s| s.to_str()).expect("utf-8 file name").to_string();
        let text = fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
        out.insert((pkg.to_string(), ty), text);
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let mut texts = BTreeMap::new();
    collect(&root.join("msg"), "acrobot_msgs", &mut texts);
    let upstream = root.join("upstream");
    println!("cargo:rerun-if-changed={}", upstream.display());
    for entry in fs::read_dir(&upstream).expect("upstream/ exists").flatten() {
        let pkg = entry.file_name().to_string_lossy().to_string();
        collect(&entry.path().join("msg"), &pkg, &mut texts);
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("defs");
    fs::create_dir_all(&out).expect("create OUT_DIR/defs");
    for (pkg, ty) in texts.keys() {
        let full = msgdef::full_text(&format!("{pkg}/{ty}"), |p, t| {
            texts.get(&(p.to_string(), t.to_string())).map(String::as_str)
        })
        .unwrap_or_else(|e| panic!("definition of {pkg}/{ty}: {e}"));
        fs::write(out.join(format!("{pkg}__{ty}.txt")), full).expect("write definition");
    }
}
