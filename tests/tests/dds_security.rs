//! DDS Security (SROS2 conventions) over rustdds: `acrobot keystore` + `acrobot run --secure`.
//!
//! * the secured lockstep `lqr_balance` run equals the plain one bit for bit;
//! * a participant with no keys discovers nothing in a secured graph: its `/acrobot/effort`
//!   (and lockstep status) is never applied (in the plain graph it does answer);
//! * a node with a valid identity but no grant to publish `/acrobot/effort` cannot start
//!   (Enforce: rustdds refuses to create the topic, `check_create_topic`, before any writer);
//! * a tampered permissions document, an expired and a not-yet-valid certificate are refused
//!   with a clear error (and rustdds alone refuses the tampered document too);
//! * on the namespace's loopback (tcpdump), the plain run shows the joint names in clear text,
//!   the secured run does not.
//!
//! Keystores are made by the `acrobot` binary (the openssl crate); the S/MIME documents are
//! checked independently with the Debian `openssl smime -verify` CLI.

mod dds_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_sim::{simulate_sampled, AcrobotParams, Integrator, Plant, SampledOptions, State};
use dds_common::*;

const X0: [f64; 4] = [std::f64::consts::PI - 0.05, 0.05, 0.0, 0.0];

fn lqr_scenario(duration: f64, extra: &str) -> String {
    format!(
        r#"
name = "secure_lqr_test"
duration = {duration}
period = 0.02
timing = "lockstep"
[[nodes]]
name = "lqr"
kind = "lqr"
[nodes.params]
effort_topic = "/acrobot/effort"
status_topic = "/acrobot/status"
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
x0 = [{}, {}, {}, {}]
{extra}
"#,
        X0[0], X0[1], X0[2], X0[3]
    )
}

/// `acrobot --json <args>` (no DDS), asserting success; its JSON.
fn acrobot_ok(args: &[&str]) -> serde_json::Value {
    let out = Command::new(acrobot_exe()).arg("--json").args(args).output().expect("run acrobot");
    assert!(out.status.success(), "acrobot {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null)
}

/// A keystore with every node of `scenario` (a file) enrolled.
fn keystore(dir: &Path, scenario: &Path) -> PathBuf {
    let ks = dir.join("keystore");
    acrobot_ok(&["keystore", "init", ks.to_str().unwrap()]);
    acrobot_ok(&["keystore", "enclave", ks.to_str().unwrap(), "--scenario", scenario.to_str().unwrap()]);
    ks
}

/// `acrobot --json --out dir/runs run <file> [extra...]` on `domain`.
fn run_file(
    dir: &Path,
    domain: u16,
    file: &Path,
    extra: &[&str],
    tag: &str,
) -> (std::process::ExitStatus, serde_json::Value, String) {
    let mut child = Command::new(acrobot_exe())
        .arg("--json")
        .arg("--out")
        .arg(dir.join(format!("runs_{tag}")))
        .arg("run")
        .arg(file)
        .args(extra)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join(format!("run_{tag}.json"))).unwrap())
        .stderr(std::fs::File::create(dir.join(format!("run_{tag}.log"))).unwrap())
        .spawn()
        .expect("start acrobot run");
    let status = wait_child(&mut child, Duration::from_secs(120), "acrobot run");
    let log = std::fs::read_to_string(dir.join(format!("run_{tag}.log"))).unwrap_or_default();
    let text = std::fs::read_to_string(dir.join(format!("run_{tag}.json"))).unwrap_or_default();
    (status, serde_json::from_str(text.lines().last().unwrap_or("null")).unwrap_or(serde_json::Value::Null), log)
}

fn run_dir(report: &serde_json::Value) -> PathBuf {
    PathBuf::from(report["run_dir"].as_str().expect("run_dir"))
}

fn node_log(report: &serde_json::Value, node: &str) -> String {
    std::fs::read_to_string(run_dir(report).join("logs").join(format!("{node}.log"))).unwrap_or_default()
}

/// The security environment of enclave `/<name>`.
fn sec_env(ks: &Path, name: &str) -> Vec<(String, String)> {
    vec![
        ("ROS_SECURITY_ENABLE".into(), "true".into()),
        ("ROS_SECURITY_STRATEGY".into(), "Enforce".into()),
        ("ROS_SECURITY_KEYSTORE".into(), ks.display().to_string()),
        ("ROS_SECURITY_ENCLAVE_OVERRIDE".into(), format!("/{name}")),
    ]
}

/// `acrobot node <kind> --name <name> --set ...` with `env`; stdout/stderr to dir/<name>.{json,log}.
fn spawn_node_env(
    dir: &Path,
    domain: u16,
    kind: &str,
    name: &str,
    sets: &[&str],
    env: &[(String, String)],
) -> std::process::Child {
    let mut cmd = Command::new(acrobot_exe());
    cmd.env("ROS_DOMAIN_ID", domain.to_string()).envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())));
    cmd.arg("--json").arg("node").arg(kind).arg("--name").arg(name);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    cmd.stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join(format!("{name}.json"))).unwrap())
        .stderr(std::fs::File::create(dir.join(format!("{name}.log"))).unwrap());
    cmd.spawn().expect("start acrobot node")
}

fn in_process_lqr(duration: f64) -> acrobot_sim::Trajectory {
    let params = AcrobotParams::default();
    let plant = Plant::new(params, Integrator::default()).unwrap();
    let mut lqr = LqrController::upright(&params, &diag_q(&[10.0, 10.0, 1.0, 1.0]).unwrap(), 1.0, Some(5.0)).unwrap();
    simulate_sampled(&plant, &mut lqr, &State::from(X0), &SampledOptions::new(0.02, duration).with_u_max(5.0)).unwrap()
}

#[test]
fn secured_lockstep_lqr_balance_equals_plain_bit_for_bit() {
    require_netns();
    let dir = scratch("dds_sec_lockstep");
    let scenario = tests::peer::workspace_root().join("acrobot_bringup/scenarios/lqr_balance.toml");
    let ks = keystore(&dir, &scenario);
    // The S/MIME documents verify with the Debian openssl CLI (an independent reader).
    for doc in ["enclaves/governance.p7s", "enclaves/lqr/permissions.p7s", "enclaves/recorder/permissions.p7s"] {
        let out = Command::new("openssl")
            .args(["smime", "-verify", "-text", "-in"])
            .arg(ks.join(doc))
            .arg("-CAfile")
            .arg(ks.join("public/permissions_ca.cert.pem"))
            .output()
            .expect("openssl CLI (Debian package openssl)");
        assert!(out.status.success(), "openssl smime -verify {doc}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let lqr_perm = std::fs::read_to_string(ks.join("enclaves/lqr/permissions.xml")).unwrap();
    let sim_perm = std::fs::read_to_string(ks.join("enclaves/simulator/permissions.xml")).unwrap();
    let rec_perm = std::fs::read_to_string(ks.join("enclaves/recorder/permissions.xml")).unwrap();
    let publish_part = |x: &str| x.split("<publish>").nth(1).unwrap().split("</publish>").next().unwrap().to_string();
    assert!(publish_part(&lqr_perm).contains("rt/acrobot/effort"));
    assert!(
        !publish_part(&sim_perm).contains("rt/acrobot/effort") && publish_part(&sim_perm).contains("rt/joint_states")
    );
    for t in ["rt/joint_states", "rt/clock", "rt/acrobot/", "rt/lqr/"] {
        assert!(!publish_part(&rec_perm).contains(t), "the recorder publishes no topic of the graph: {rec_perm}");
    }
    assert!(rec_perm.contains("<topic>rt/*</topic>"), "the recorder subscribes everything");

    let d = ["--duration", "5"];
    let (st, plain, log) = run_file(&dir, 61, &scenario, &d, "plain");
    assert!(st.success(), "plain run failed:\n{log}\n{plain}");
    let ks_s = ks.to_str().unwrap();
    let (st, secured, log) = run_file(&dir, 61, &scenario, &["--duration", "5", "--secure", ks_s], "secured");
    assert!(st.success(), "secured run failed:\n{log}\n{secured}");
    assert_eq!(secured["secured"].as_str(), Some(ks.canonicalize().unwrap().to_str().unwrap()));
    for n in ["lqr", "simulator", "recorder"] {
        assert!(
            node_log(&secured, n).contains("DDS security on: enclave /"),
            "{n} not secured:\n{}",
            node_log(&secured, n)
        );
        assert!(!node_log(&plain, n).contains("DDS security on"));
    }
    let a = load_run(&run_dir(&plain).join("simulator_run.json"));
    let b = load_run(&run_dir(&secured).join("simulator_run.json"));
    assert_eq!(a.t.len(), 251);
    assert_eq!(a.t.len(), b.t.len());
    for k in 0..a.t.len() {
        assert_eq!(a.t[k].to_bits(), b.t[k].to_bits(), "t_{k}");
        for i in 0..4 {
            assert_eq!(a.x[k][i].to_bits(), b.x[k][i].to_bits(), "x_{k}[{i}]");
        }
    }
    for k in 0..a.u.len() {
        assert_eq!(a.u[k].to_bits(), b.u[k].to_bits(), "u_{k}");
    }
    // And both are the in-process closed loop.
    assert!(max_state_diff(&b.x, &in_process_lqr(5.0).x) <= 1e-9);
    // The secured run's recorder wrote its bag, and no key material is in the run folder.
    let files: Vec<PathBuf> = walk(&run_dir(&secured));
    assert!(files.iter().any(|p| p.extension().is_some_and(|e| e == "mcap")), "{files:?}");
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(!contains(&bytes, b"PRIVATE KEY"), "key material in {}", f.display());
    }
    eprintln!(
        "secured == plain bit for bit over {} steps; wall plain {} s, secured {} s",
        a.u.len(),
        plain["wall_s"],
        secured["wall_s"]
    );
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

/// The unsecured intruder: a constant 5 N·m "controller" answering on /acrobot/effort + /acrobot/status.
fn intruder(dir: &Path, domain: u16, env: &[(String, String)]) -> std::process::Child {
    spawn_node_env(
        dir,
        domain,
        "constant",
        "intruder",
        &["value=5.0", "effort_topic=\"/acrobot/effort\"", "status_topic=\"/acrobot/status\""],
        env,
    )
}

/// Cyclone DDS Python with no security on `domain`, publishing 5 N·m on `rt/acrobot/effort`.
fn cyclone_intruder(dir: &Path, domain: u16) -> std::process::Child {
    Command::new(tests::peer::python())
        .arg(tests::peer::workspace_root().join("peers/dds_cyclone_node.py"))
        .args(["--seconds", "6", "--effort", "5.0"])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(std::fs::File::create(dir.join("cyclone.json")).unwrap())
        .stderr(std::fs::File::create(dir.join("cyclone.log")).unwrap())
        .spawn()
        .expect("start the Cyclone peer")
}

/// Wait for the Cyclone peer (it stops by itself) and read what it saw.
fn cyclone_report(child: &mut std::process::Child, dir: &Path) -> serde_json::Value {
    let st = wait_child(child, Duration::from_secs(30), "Cyclone peer");
    assert!(
        st.success(),
        "Cyclone peer failed: {}",
        std::fs::read_to_string(dir.join("cyclone.log")).unwrap_or_default()
    );
    read_json(&dir.join("cyclone.json"))
}

#[test]
fn participant_without_keys_discovers_nothing_and_is_never_applied() {
    require_netns();
    let dir = scratch("dds_sec_nokeys");
    let file = dir.join("scenario.toml");
    std::fs::write(&file, lqr_scenario(3.0, "")).unwrap();
    let ks = keystore(&dir, &file);

    // Plain graph: the intruders (our node with no keys, and Cyclone DDS Python with no security,
    // publishing 5 N·m on /acrobot/effort) see the states.
    let plain_dir = dir.join("plain");
    std::fs::create_dir_all(&plain_dir).unwrap();
    let mut intr = intruder(&plain_dir, 62, &[]);
    let mut cyc = cyclone_intruder(&plain_dir, 62);
    std::thread::sleep(Duration::from_millis(1500));
    let (st, _plain, log) = run_file(&dir, 62, &file, &[], "plain");
    stop_child(&mut intr);
    let cyc_plain = cyclone_report(&mut cyc, &plain_dir);
    assert!(st.success(), "{log}");
    let seen_plain = read_json(&plain_dir.join("intruder.json"));
    assert!(seen_plain["stats"]["answered"].as_u64().unwrap() > 0, "plain: the intruder answers states: {seen_plain}");
    let cyc_states = cyc_plain["joint_states"].as_array().map_or(0, Vec::len);
    assert!(cyc_states > 0, "plain: Cyclone receives the states: {cyc_plain}");

    // Secured graph: the same intruders discover nothing.
    let sec_dir = dir.join("secured");
    std::fs::create_dir_all(&sec_dir).unwrap();
    let mut intr = intruder(&sec_dir, 63, &[]);
    let mut cyc = cyclone_intruder(&sec_dir, 63);
    std::thread::sleep(Duration::from_millis(1500));
    let (st, secured, log) = run_file(&dir, 63, &file, &["--secure", ks.to_str().unwrap()], "secured");
    stop_child(&mut intr);
    let cyc_sec = cyclone_report(&mut cyc, &sec_dir);
    assert!(st.success(), "{log}\n{secured}");
    let seen = read_json(&sec_dir.join("intruder.json"));
    assert_eq!(seen["stats"]["answered"], 0, "secured: the intruder received no state: {seen}");
    assert_eq!(cyc_sec["joint_states"].as_array().map_or(0, Vec::len), 0, "secured: Cyclone received a state");
    // The only plain participant besides Cyclone is our keyless intruder (it publishes effort and
    // subscribes states); the secured simulator's endpoints (states out, effort in) must not show.
    let simulator_side = |v: &serde_json::Value, kind: &str, topic: &str| {
        v["endpoints"].as_array().is_some_and(|e| e.iter().any(|x| x["kind"] == kind && x["topic"] == topic))
    };
    assert!(simulator_side(&cyc_plain, "publication", "rt/joint_states"), "plain: Cyclone discovers the simulator");
    assert!(
        !simulator_side(&cyc_sec, "publication", "rt/joint_states"),
        "secured: Cyclone discovered the simulator's writer"
    );
    assert!(
        !simulator_side(&cyc_sec, "subscription", "rt/acrobot/effort"),
        "secured: Cyclone discovered the simulator's reader"
    );
    eprintln!("no keys: Cyclone received {cyc_states} states from the plain graph, 0 from the secured one");
    let run = load_run(&run_dir(&secured).join("simulator_run.json"));
    assert!(max_state_diff(&run.x, &in_process_lqr(3.0).x) <= 1e-9, "the intruder's 5 N·m was never applied");
    eprintln!("no keys: plain intruder answered {} states, secured 0", seen_plain["stats"]["answered"]);
}

#[test]
fn valid_identity_without_effort_grant_cannot_publish_effort() {
    require_netns();
    let dir = scratch("dds_sec_noperm");
    // The rogue is enrolled as an ordinary controller (its own /rogue/effort), then tries /acrobot/effort.
    let file = dir.join("scenario.toml");
    std::fs::write(&file, lqr_scenario(1.0, "") + "[[nodes]]\nname = \"rogue\"\nkind = \"constant\"\n").unwrap();
    let ks = keystore(&dir, &file);
    let rogue_perm = std::fs::read_to_string(ks.join("enclaves/rogue/permissions.xml")).unwrap();
    assert!(rogue_perm.contains("<topic>rt/rogue/effort</topic>") && !rogue_perm.contains("rt/acrobot/effort"));

    // With its granted topics it starts (and exits on idle).
    let mut ok = spawn_node_env(&dir, 64, "constant", "rogue", &["value=5.0", "idle_exit=1.0"], &sec_env(&ks, "rogue"));
    let st = wait_child(&mut ok, Duration::from_secs(30), "rogue (granted topics)");
    assert!(st.success(), "rogue with its own topics: {}", read_log(&dir, "rogue"));
    assert!(read_log(&dir, "rogue").contains("DDS security on: enclave /rogue"));

    // On /acrobot/effort: Enforce refuses to create the writer, the node cannot start.
    let mut bad = spawn_node_env(
        &dir,
        64,
        "constant",
        "rogue",
        &["value=5.0", "idle_exit=1.0", "effort_topic=\"/acrobot/effort\"", "status_topic=\"/acrobot/status\""],
        &sec_env(&ks, "rogue"),
    );
    let st = wait_child(&mut bad, Duration::from_secs(30), "rogue (effort)");
    let log = read_log(&dir, "rogue");
    assert!(!st.success(), "the rogue must not start:\n{log}");
    // rustdds refuses already at check_create_topic (no publish or subscribe grant for the topic).
    assert!(log.contains("not allowed by security") && log.contains("rt/acrobot/effort"), "{log}");
    eprintln!("rogue refused: {}", log.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or(""));
}

#[test]
fn tampered_expired_and_future_credentials_are_refused_clearly() {
    require_netns();
    let dir = scratch("dds_sec_tamper");
    let file = dir.join("scenario.toml");
    std::fs::write(&file, lqr_scenario(1.0, "")).unwrap();
    let ks = keystore(&dir, &file);
    let ks_s = ks.to_str().unwrap();
    let f = file.to_str().unwrap();

    // Tampered: the simulator's permissions edited to also publish /acrobot/effort.
    let p = ks.join("enclaves/simulator/permissions.p7s");
    let text = std::fs::read_to_string(&p).unwrap();
    let forged = text.replacen(
        "<topic>rt/joint_states</topic>",
        "<topic>rt/joint_states</topic><topic>rt/acrobot/effort</topic>",
        1,
    );
    assert_ne!(text, forged);
    std::fs::write(&p, forged).unwrap();
    let mut n = spawn_node_env(
        &dir,
        65,
        "simulator",
        "simulator",
        &["duration=1.0", "discovery_timeout=2.0"],
        &sec_env(&ks, "simulator"),
    );
    let st = wait_child(&mut n, Duration::from_secs(30), "tampered simulator");
    let log = read_log(&dir, "simulator");
    assert!(!st.success());
    assert!(log.contains("permissions.p7s") && log.contains("S/MIME signature does not verify"), "{log}");
    // rustdds alone (no pre-flight) refuses it too.
    let mut env = sec_env(&ks, "simulator");
    env.push(("ACROBOT_SECURITY_SKIP_PREFLIGHT".into(), "1".into()));
    let mut n = spawn_node_env(&dir, 65, "simulator", "simulator", &["duration=1.0", "discovery_timeout=2.0"], &env);
    let st = wait_child(&mut n, Duration::from_secs(30), "tampered simulator, rustdds only");
    let raw_log = read_log(&dir, "simulator");
    assert!(!st.success(), "{raw_log}");
    assert!(raw_log.contains("DomainParticipant") && !raw_log.contains("discovered"), "{raw_log}");

    // Expired and not-yet-valid identities.
    acrobot_ok(&[
        "keystore",
        "enclave",
        ks_s,
        "lqr",
        "--scenario",
        f,
        "--valid-from-days",
        "-30",
        "--valid-days",
        "10",
    ]);
    let mut n = spawn_node_env(&dir, 65, "lqr", "lqr", &["idle_exit=1.0"], &sec_env(&ks, "lqr"));
    assert!(!wait_child(&mut n, Duration::from_secs(30), "expired lqr").success());
    let log = read_log(&dir, "lqr");
    assert!(log.contains("certificate has expired") && log.contains("CN=/lqr"), "{log}");
    acrobot_ok(&["keystore", "enclave", ks_s, "lqr", "--scenario", f, "--valid-from-days", "3", "--valid-days", "10"]);
    let mut n = spawn_node_env(&dir, 65, "lqr", "lqr", &["idle_exit=1.0"], &sec_env(&ks, "lqr"));
    assert!(!wait_child(&mut n, Duration::from_secs(30), "future lqr").success());
    let log = read_log(&dir, "lqr");
    assert!(log.contains("certificate is not valid yet"), "{log}");

    // A missing enclave: Enforce fails, Permissive runs plain (warned).
    let mut env = sec_env(&ks, "nobody");
    let mut n = spawn_node_env(&dir, 65, "lqr", "nobody", &["idle_exit=0.5"], &env);
    assert!(!wait_child(&mut n, Duration::from_secs(30), "nobody enforce").success());
    assert!(read_log(&dir, "nobody").contains("no enclave directory"), "{}", read_log(&dir, "nobody"));
    env[1].1 = "Permissive".into();
    let mut n = spawn_node_env(&dir, 65, "lqr", "nobody", &["idle_exit=0.5"], &env);
    assert!(wait_child(&mut n, Duration::from_secs(30), "nobody permissive").success(), "{}", read_log(&dir, "nobody"));
    assert!(read_log(&dir, "nobody").contains("running WITHOUT security"));
}

/// tcpdump on the namespace's `lo` while `f` runs; the capture's bytes.
fn capture(dir: &Path, tag: &str, f: impl FnOnce()) -> Vec<u8> {
    let pcap = dir.join(format!("{tag}.pcap"));
    let errf = dir.join(format!("{tag}.tcpdump.log"));
    let mut td = Command::new("tcpdump")
        .args(["-i", "lo", "-U", "-s", "0", "-w"])
        .arg(&pcap)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&errf).unwrap())
        .spawn()
        .expect("tcpdump (Debian package tcpdump; scripts/test installs it)");
    let start = Instant::now();
    while !std::fs::read_to_string(&errf).unwrap_or_default().contains("listening on") {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "tcpdump did not start: {}",
            std::fs::read_to_string(&errf).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    f();
    std::thread::sleep(Duration::from_millis(300));
    stop_child(&mut td);
    std::fs::read(&pcap).expect("pcap written")
}

#[test]
fn secured_traffic_shows_no_clear_text_joint_names() {
    require_netns();
    let dir = scratch("dds_sec_pcap");
    let file = dir.join("scenario.toml");
    std::fs::write(&file, lqr_scenario(1.0, "")).unwrap();
    let ks = keystore(&dir, &file);
    let plain = capture(&dir, "plain", || {
        let (st, _, log) = run_file(&dir, 66, &file, &[], "plain");
        assert!(st.success(), "{log}");
    });
    let secured = capture(&dir, "secured", || {
        let (st, _, log) = run_file(&dir, 66, &file, &["--secure", ks.to_str().unwrap()], "secured");
        assert!(st.success(), "{log}");
    });
    assert!(plain.len() > 10_000 && secured.len() > 10_000, "captured {} / {} bytes", plain.len(), secured.len());
    for name in [&b"shoulder"[..], b"elbow"] {
        assert!(contains(&plain, name), "plain run: {} in clear text", String::from_utf8_lossy(name));
        assert!(!contains(&secured, name), "secured run: {} must not be in clear text", String::from_utf8_lossy(name));
    }
    let topic = contains(&secured, b"joint_states");
    let ty = contains(&secured, b"JointState");
    // Topic and type names still travel in clear text: rustdds 0.15.1 publishes every user topic
    // on the unprotected builtin DCPSTopic writer (src/discovery/discovery.rs line 1951; its
    // security attributes are empty, src/security/access_control/access_control_builtin/
    // local_entity_access_control.rs), and the permissions document (DDS topic names) is sent in
    // the authentication handshake as the DDS Security spec prescribes.
    eprintln!("pcap: plain {} B, secured {} B; joint names absent; in the secured capture: topic name {topic}, type name {ty}", plain.len(), secured.len());
}
