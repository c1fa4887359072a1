//! `acrobot run --two-hosts`: the hybrid MPC → LQR graph on two hosts ("plant": simulator and
//! recorder; "brain": MPC, LQR, switcher) joined by the emulated wire (2 ms ± 10 %, 1 % loss
//! each way), in lockstep: it succeeds by the study's definition, the recorder's bag holds every
//! step, the wire really delayed and dropped frames, and the trajectory is bit-identical to the
//! same scenario on one host (lockstep is exact; the wire only makes it slower). Bad input (a
//! negative / non-finite delay or loss, loss > 100 %, a placement naming an unknown node or host)
//! exits 2 naming the field before any process starts. Inside `scripts/netns-run`; the command
//! makes its two host namespaces itself, unnamed, inside that private namespace.

mod dds_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use dds_common::{acrobot_exe, load_run, require_netns, scratch};

fn scenario_file(name: &str) -> PathBuf {
    tests::peer::workspace_root().join("acrobot_bringup/scenarios").join(format!("{name}.toml"))
}

fn acrobot_run(out: &Path, domain: u16, file: &Path, extra: &[&str]) -> Output {
    Command::new(acrobot_exe())
        .current_dir(tests::peer::workspace_root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["--json", "--out"])
        .arg(out)
        .arg("run")
        .arg(file)
        .args(extra)
        .output()
        .expect("acrobot run")
}

fn last_json(o: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&o.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("null"))
        .unwrap_or_else(|e| panic!("not JSON ({e}): {text}\n{}", String::from_utf8_lossy(&o.stderr)))
}

#[test]
fn hybrid_mpc_lqr_lockstep_across_the_wire_equals_one_host() {
    require_netns();
    let dir = scratch("two_hosts_hybrid");
    let file = scenario_file("hybrid_mpc_lqr");
    let o = acrobot_run(&dir.join("two"), 0, &file, &["--two-hosts", "--delay-ms", "2", "--loss-pct", "1"]);
    assert!(o.status.success(), "two-host run failed: {}", String::from_utf8_lossy(&o.stderr));
    let r = last_json(&o);
    let m = &r["metrics"];
    eprintln!(
        "two hosts: success {} ∫u² {} samples {} wall {} s; wire {}",
        r["success"], m["int_u2"], m["samples"], r["run"]["wall_s"], r["wire"]
    );
    assert_eq!(r["success"], true, "{r}");
    assert_eq!(r["placement"]["simulator"], "plant");
    assert_eq!(r["placement"]["recorder"], "plant");
    for n in ["mpc", "lqr", "hybrid_switcher"] {
        assert_eq!(r["placement"][n], "brain");
    }
    // Both directions carried the graph; 1 % loss dropped frames (and DDS repaired them).
    for dir_key in ["a_to_b", "b_to_a"] {
        let d = &r["wire"][dir_key];
        let (fin, drop) = (d["frames_in"].as_f64().unwrap(), d["dropped"].as_f64().unwrap());
        assert!(fin > 1000.0, "{dir_key}: {d}");
        let sigma = (fin * 0.01 * 0.99).sqrt();
        assert!((drop - 0.01 * fin).abs() <= 4.0 * sigma, "{dir_key}: {drop} dropped of {fin}");
        let med = d["delay_median_ms"].as_f64().unwrap();
        assert!((2.0 - 0.25..=3.0).contains(&med), "{dir_key}: median delay {med} ms");
    }
    // The recorder's bag holds every simulated step.
    let two = load_run(&PathBuf::from(r["run"]["run_dir"].as_str().unwrap()).join("simulator_run.json"));
    assert_eq!(m["samples"].as_u64().unwrap() as usize, two.t.len(), "bag samples vs simulated steps");
    assert!(two.t.len() >= 1501, "30 s at 0.02 s");
    // The same scenario on one host (loopback): lockstep is exact, so the runs are bit-identical.
    let o1 = acrobot_run(&dir.join("one"), 147, &file, &[]);
    assert!(o1.status.success(), "one-host run failed: {}", String::from_utf8_lossy(&o1.stderr));
    let r1 = last_json(&o1);
    let one = load_run(&PathBuf::from(r1["run_dir"].as_str().unwrap()).join("simulator_run.json"));
    assert_eq!(one.t.len(), two.t.len());
    let bits = |v: &[[f64; 4]]| v.iter().flat_map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
    assert!(bits(&one.x) == bits(&two.x), "two-host lockstep trajectory differs from one host");
    assert!(
        one.u.iter().map(|u| u.to_bits()).eq(two.u.iter().map(|u| u.to_bits())),
        "two-host lockstep efforts differ from one host"
    );
}

/// Exit code 2, the field named on stderr, and no run folder made (nothing started).
fn rejected(args: &[&str], file: &Path, field: &str) {
    let dir = scratch(&format!("two_hosts_bad_{}", field.replace(['.', '-'], "_")));
    let out = dir.join("runs");
    let o = acrobot_run(&out, 0, file, args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(field), "{args:?}: stderr should name {field}: {err}");
    assert!(!out.exists(), "{args:?}: a run folder was made before the input was checked");
}

#[test]
fn bad_two_host_input_is_rejected_before_anything_starts() {
    require_netns();
    let file = scenario_file("hybrid_mpc_lqr");
    for (args, field) in [
        (&["--two-hosts", "--delay-ms", "-1"][..], "--delay-ms"),
        (&["--two-hosts", "--delay-ms", "NaN"][..], "--delay-ms"),
        (&["--two-hosts", "--loss-pct", "-0.5"][..], "--loss-pct"),
        (&["--two-hosts", "--loss-pct", "inf"][..], "--loss-pct"),
        (&["--two-hosts", "--loss-pct", "101"][..], "--loss-pct"),
        (&["--two-hosts", "--jitter-pct", "150"][..], "--jitter-pct"),
        (&["--two-hosts", "--foxglove"][..], "--foxglove"),
    ] {
        rejected(args, &file, field);
    }
    // The wire flags need --two-hosts (a usage error, exit 2).
    rejected(&["--delay-ms", "5"], &file, "--two-hosts");
    // A placement naming an unknown node, or an unknown host.
    let dir = scratch("two_hosts_placement");
    let base = std::fs::read_to_string(&file).unwrap();
    for (table, field) in
        [("[placement]\nghost = \"brain\"\n", "placement.ghost"), ("[placement]\nlqr = \"moon\"\n", "placement.lqr")]
    {
        let f = dir.join(format!("{}.toml", field.replace('.', "_")));
        // `[placement]` before the `[[nodes]]` array, as a hand-written file would have it.
        let (head, nodes) = base.split_at(base.find("[[nodes]]").unwrap());
        std::fs::write(&f, format!("{head}{table}\n{nodes}")).unwrap();
        rejected(&["--two-hosts"], &f, field);
    }
}
