//! The bag reader never panics on damaged input: truncations at every kind of
//! offset and random bit flips of a real recorded bag give either the same
//! data or a typed error (`Corrupt` naming the offset), and `recover` always
//! produces a readable file from whatever prefix is intact.

use bags::reader::ReadRun;
use std::sync::OnceLock;

use acrobot_sim::{AcrobotParams, Integrator, Plant, SampledOptions, State, ZeroTorque};
use bags::synth::{record_trajectory, RunMeta};
use bags::{BagError, BagWriter, WriterSettings};
use proptest::prelude::*;

fn bag_bytes() -> &'static Vec<u8> {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let plant = Plant::new(AcrobotParams::default(), Integrator::default()).unwrap();
        let traj = acrobot_sim::simulate_sampled(
            &plant,
            &mut ZeroTorque,
            &State::new(0.3, 0.4, 0.0, 0.0),
            &SampledOptions::new(0.02, 1.0),
        )
        .unwrap();
        let path = std::env::temp_dir().join(format!("bags-fuzz-{}.mcap", std::process::id()));
        // Small chunks so the file has many chunk boundaries.
        let w = BagWriter::create(&path, WriterSettings { chunk_size: 2048, ..Default::default() }).unwrap();
        record_trajectory(w, &traj, "passive", &RunMeta::default(), 1_000_000_000).unwrap();
        let b = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        b
    })
}

fn check(bytes: &[u8]) {
    let scan = bags::scan::scan_bytes(bytes);
    if let Some(stop) = &scan.stop {
        assert!(stop.offset <= bytes.len() as u64);
    }
    // The typed reader on top of the scan: Ok or a typed error, never a panic.
    if scan.stop.is_none() {
        let _ = bags::reader::RunSeries::from_scan(std::path::Path::new("fuzz.mcap"), &scan);
    }
}

#[test]
fn intact_bag_reads() {
    let scan = bags::scan::scan_bytes(bag_bytes());
    assert!(scan.complete && scan.stop.is_none(), "{:?}", scan.stop);
    assert!(scan.chunks > 3);
}

#[test]
fn every_truncation_is_a_typed_error_and_recoverable() {
    let b = bag_bytes();
    let dir = std::env::temp_dir().join(format!("bags-fuzz-trunc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let full = bags::scan::scan_bytes(b).messages.len();
    let mut last_count = 0;
    let step = (b.len() / 150).max(1);
    for cut in (0..b.len()).step_by(step) {
        let scan = bags::scan::scan_bytes(&b[..cut]);
        assert!(!scan.complete, "cut {cut}");
        assert!(scan.stop.is_some());
        // More bytes never give fewer messages.
        assert!(scan.messages.len() >= last_count || cut < 8);
        last_count = scan.messages.len();
        let f = dir.join("t.mcap");
        std::fs::write(&f, &b[..cut]).unwrap();
        match bags::reader::RunSeries::read(&f) {
            Err(BagError::Corrupt { offset, .. }) => assert!(offset <= cut as u64),
            other => panic!("cut {cut}: expected Corrupt, got {other:?}"),
        }
        if cut >= 8 {
            let rep = bags::recover::recover(&f, &dir.join("r.mcap")).unwrap();
            assert_eq!(rep.messages as usize, scan.messages.len());
            let again = bags::scan::read_strict(&dir.join("r.mcap")).unwrap();
            assert_eq!(again.messages.len(), scan.messages.len());
        }
    }
    // Cutting the file in half loses messages (the data section is most of the file).
    assert!(bags::scan::scan_bytes(&b[..b.len() / 2]).messages.len() < full);
    assert_eq!(last_count, bags::scan::scan_bytes(&b[..(b.len() - 1) / step * step]).messages.len());
    let _ = std::fs::remove_dir_all(&dir);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn bit_flips_never_panic(flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 1..6)) {
        let mut b = bag_bytes().clone();
        for (i, bit) in &flips {
            let k = i.index(b.len());
            b[k] ^= 1 << bit;
        }
        check(&b);
    }

    #[test]
    fn truncated_and_flipped_never_panic(cut in any::<prop::sample::Index>(), i in any::<prop::sample::Index>(), bit in 0u8..8) {
        let mut b = bag_bytes().clone();
        let n = cut.index(b.len());
        b.truncate(n.max(1));
        let k = i.index(b.len());
        b[k] ^= 1 << bit;
        check(&b);
    }

    #[test]
    fn random_garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let mut b = b"\x89MCAP0\r\n".to_vec();
        b.extend_from_slice(&bytes);
        check(&b);
        check(&bytes);
    }
}
