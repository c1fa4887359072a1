//! Durability: a recording process SIGKILLed mid-run, then `bags::recover`
//! (what `acrobot bag recover` calls) keeps every message older than one second.
//!
//! The test re-runs its own binary as the recording child
//! (`child_records_joint_states_until_killed`, ignored in normal runs and only
//! active with `BAGS_CHILD_DIR` set): it writes synthetic JointState messages
//! at 2 kHz into a bag directory with log time = wall clock, printing its
//! progress. The parent kills it with SIGKILL after ~2.5 s, checks that the
//! strict reader reports the damage (file, offset, recover hint), recovers,
//! and checks the recovered file: a gap-free prefix of the sequence, the
//! values as generated, the last recovered message less than 1 s before the
//! kill, and the Python `mcap` reader agrees on the count.

use bags::reader::ReadRun;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use acrobot_msgs::{JointState, RosMessage};
use bags::{BagError, BagWriter, TopicSpec, WriterSettings};

const RATE_HZ: f64 = 2000.0;

fn value(k: u64) -> f64 {
    k as f64 * 1e-3
}

#[test]
#[ignore = "child process of sigkill_then_recover_keeps_everything_older_than_one_second"]
fn child_records_joint_states_until_killed() {
    let Ok(dir) = std::env::var("BAGS_CHILD_DIR") else { return };
    let mut w = BagWriter::create_bag_dir(std::path::Path::new(&dir), WriterSettings::default()).expect("create bag");
    let id =
        w.add_topic(&TopicSpec::new("/joint_states", JointState::ROS_TYPE, JointState::DEFINITION)).expect("topic");
    let start = Instant::now();
    for k in 0u64.. {
        let target = start + Duration::from_secs_f64(k as f64 / RATE_HZ);
        if let Some(d) = target.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let x = acrobot_sim::State::new(value(k), -value(k), 2.0 * value(k), 0.5);
        let msg = bags::synth::joint_state(k as f64 / RATE_HZ, &x, value(k));
        let now = bags::writer::now_ns();
        w.write(id, now, now, &acrobot_msgs::to_cdr(&msg).unwrap()).expect("write");
        if k % 200 == 0 {
            println!("SYNTH {k} {now}");
        }
        if k > 60_000 {
            break; // 30 s: the parent kills long before
        }
    }
}

#[test]
fn sigkill_then_recover_keeps_everything_older_than_one_second() {
    let root =
        tests::peer::workspace_root().join("target").join("bags-tests").join(format!("recover-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let dir = root.join("killed_run");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_records_joint_states_until_killed", "--ignored", "--nocapture", "--test-threads", "1"])
        .env("BAGS_CHILD_DIR", &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn recording child");
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let mut written = 0u64;
    let started = Instant::now();
    while let Some(Ok(line)) = lines.next() {
        if let Some(rest) = line.strip_prefix("SYNTH ") {
            written = rest.split_whitespace().next().unwrap().parse().unwrap();
            if written >= (RATE_HZ * 2.5) as u64 {
                break;
            }
        }
        assert!(started.elapsed() < Duration::from_secs(30), "child too slow");
    }
    let kill_ns = bags::writer::now_ns();
    child.kill().expect("SIGKILL"); // std's kill is SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert!(written >= 5000);

    let mcap = dir.join("killed_run_0.mcap");
    assert!(mcap.exists());
    assert!(!dir.join("metadata.yaml").exists(), "a killed run has no metadata.yaml");
    // The strict reader names the file, the offset and the way out.
    match bags::reader::RunSeries::read(&mcap) {
        Err(e @ BagError::Corrupt { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("killed_run_0.mcap") && msg.contains("offset") && msg.contains("acrobot bag recover"),
                "{msg}"
            );
        }
        other => panic!("expected a Corrupt error, got {other:?}"),
    }
    let out = root.join("recovered.mcap");
    let rep = bags::recover::recover(&mcap, &out).expect("recover");
    assert!(!rep.input_complete);
    assert!(rep.chunks >= 2, "{rep:?}");
    let scan = bags::scan::read_strict(&out).expect("recovered file reads strictly");
    assert!(scan.complete);
    assert_eq!(scan.profile, "ros2");
    let n = scan.messages.len() as u64;
    assert_eq!(n, rep.messages);
    for (k, m) in scan.messages.iter().enumerate() {
        assert_eq!(m.sequence as usize, k, "gap-free prefix");
        let js: JointState = acrobot_msgs::from_cdr(&m.data).unwrap();
        assert_eq!(js.position, vec![value(k as u64), -value(k as u64)]);
        assert_eq!(js.effort, vec![0.0, value(k as u64)]);
    }
    let last = scan.messages.last().unwrap().log_time;
    assert!(kill_ns - last < 1_000_000_000, "lost {:.3} s before the kill", (kill_ns - last) as f64 * 1e-9);
    // At most one second (RATE_HZ messages) of what the child reported is missing.
    assert!(n + RATE_HZ as u64 >= written, "recovered {n} of at least {written} reported");
    // An independent reader agrees.
    let py = tests::peer::run_peer("mcap_read.py", &[out.display().to_string()], None);
    assert_eq!(py["mcap"]["counts"]["/joint_states"].as_u64(), Some(n));
    assert_eq!(py["rosbags_mcap"]["counts"]["/joint_states"].as_u64(), Some(n));
    // Recovering a complete file is a faithful copy.
    let again = bags::recover::recover(&out, &root.join("again.mcap")).unwrap();
    assert!(again.input_complete);
    assert_eq!(again.messages, n);
}
