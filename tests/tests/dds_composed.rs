//! The `composed` node (the hybrid switcher and its two candidates in one process) against the
//! graph of three nodes it replaces, over DDS in lockstep, inside `scripts/netns-run`.
//!
//! The shipped `hybrid_mpc_lqr` (mpc, lqr, hybrid_switcher) and `hybrid_mpc_lqr_composed` (one
//! `composed` node with the same parameters), and `hybrid_rl` / `hybrid_rl_composed` (two policies),
//! run 30 s from hanging down: the simulator's states and torques must be equal bit for bit, and the
//! composed run must reach and hold the upright region. A composed
//! node built with a different switching level, swing-up or stabilizer would switch at another
//! time and the states would part (the check compares every sample, not only the verdicts).

mod dds_common;

use std::time::Duration;

use dds_common::*;

fn shipped(name: &str, domain: u16) -> (SimRun, serde_json::Value) {
    let dir = scratch(&format!("composed_{name}"));
    let (status, report, log) = run_shipped(&dir, domain, name, 30.0, Duration::from_secs(180));
    assert!(status.success(), "{name} failed ({status}):\n{log}\n{report}");
    let run_dir = std::path::PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    (load_run(&run_dir.join("simulator_run.json")), report)
}

/// `graph` and its composed twin, 30 s each: equal states and torques, balanced at the end, one
/// switch, every state answered.
fn composed_equals_graph(graph: &str, composed: &str, domains: (u16, u16), states: usize) {
    let (g, _) = shipped(graph, domains.0);
    let (c, report) = shipped(composed, domains.1);
    assert_eq!(g.x.len(), states, "{graph}: 30 s of states");
    assert_eq!(c.x, g.x, "states of {composed} differ from {graph}'s");
    assert_eq!(c.u, g.u, "torques of {composed} differ from {graph}'s");
    let xf = c.x.last().unwrap();
    let tau = 2.0 * std::f64::consts::PI;
    let up = (xf[0].rem_euclid(tau) - std::f64::consts::PI).abs();
    assert!(up < 2e-2 && xf[1].abs() < 2e-2, "balanced at the end: {xf:?}");
    let node = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "hybrid").expect("hybrid node");
    assert_eq!(node["summary"]["switches"], 1, "one switch to stabilize: {node}");
    assert_eq!(node["summary"]["stats"]["answered"], states, "every state, the final one too: {node}");
}

#[test]
fn composed_mpc_lqr_equals_the_three_node_graph() {
    require_netns();
    composed_equals_graph("hybrid_mpc_lqr", "hybrid_mpc_lqr_composed", (96, 97), 1501);
}

#[test]
fn composed_rl_equals_the_three_node_graph() {
    require_netns();
    composed_equals_graph("hybrid_rl", "hybrid_rl_composed", (98, 99), 601);
}

#[test]
fn composed_node_names_a_bad_candidate() {
    let dir = scratch("composed_bad");
    for (candidates, needle) in [
        ("[[nodes.params.candidates]]\nkind = \"lqr\"\n", "candidates: 1 given"),
        (
            "[[nodes.params.candidates]]\nkind = \"simulator\"\n[[nodes.params.candidates]]\nkind = \"lqr\"\n",
            "not a candidate",
        ),
        (
            "[[nodes.params.candidates]]\nkind = \"lqr\"\nq = [1.0]\n[[nodes.params.candidates]]\nkind = \"lqr\"\n",
            "candidates[0]",
        ),
    ] {
        let file = dir.join("params.toml");
        // The node's own parameter file: the table of `[nodes.params]` (here: only the candidates).
        std::fs::write(&file, candidates.replace("nodes.params.", "")).unwrap();
        let out = std::process::Command::new(acrobot_exe())
            .args(["node", "composed", "--params"])
            .arg(&file)
            .output()
            .expect("acrobot node composed");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(needle), "expected `{needle}` in:\n{err}");
    }
}
