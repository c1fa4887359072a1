//! `from_cdr` never panics: random bytes, every truncation of valid encodings, and bit flips of
//! them, for every acrobot_msgs type. Truncated valid messages must be rejected (every type here
//! ends in data, not padding, so a shorter buffer cannot hold the same message).

use acrobot_msgs::*;
use proptest::prelude::*;

fn decode_all(bytes: &[u8]) {
    let _ = from_cdr::<Time>(bytes);
    let _ = from_cdr::<Header>(bytes);
    let _ = from_cdr::<Float64>(bytes);
    let _ = from_cdr::<Clock>(bytes);
    let _ = from_cdr::<JointState>(bytes);
    let _ = from_cdr::<ControllerStatus>(bytes);
    let _ = from_cdr::<HybridStatus>(bytes);
}

/// A valid encoding and a check that its type decodes given bytes.
type Sample = (Vec<u8>, fn(&[u8]) -> bool);

fn samples() -> Vec<Sample> {
    fn ok<T: RosMessage>(b: &[u8]) -> bool {
        from_cdr::<T>(b).is_ok()
    }
    let js = JointState {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "base"),
        name: vec!["shoulder".into(), "elbow".into()],
        position: vec![1.0, 2.0],
        velocity: vec![3.0, 4.0],
        effort: vec![5.0, 6.0],
    };
    let hs = HybridStatus {
        mode: "balance".into(),
        candidates: vec!["lqr".into(), "mpc".into()],
        candidate_age: vec![0.1, 0.2],
        candidate_stale: vec![true, false],
        fallback_detail: "stale".into(),
        ..Default::default()
    };
    let cs = ControllerStatus { controller: "lqr".into(), solver_status_name: "solved".into(), ..Default::default() };
    vec![
        (to_cdr(&js).unwrap(), ok::<JointState>),
        (to_cdr(&hs).unwrap(), ok::<HybridStatus>),
        (to_cdr(&cs).unwrap(), ok::<ControllerStatus>),
        (to_cdr(&Clock { clock: Time { sec: 3, nanosec: 4 } }).unwrap(), ok::<Clock>),
        (to_cdr(&Float64 { data: 1.0 }).unwrap(), ok::<Float64>),
    ]
}

#[test]
fn every_truncation_is_rejected_without_panic() {
    for (bytes, decodes) in samples() {
        assert!(decodes(&bytes), "the full message decodes");
        for n in 0..bytes.len() {
            decode_all(&bytes[..n]);
            assert!(!decodes(&bytes[..n]), "truncated to {n} of {} bytes still decoded", bytes.len());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..256), le in any::<bool>()) {
        if le && bytes.len() >= 2 {
            bytes[0] = 0;
            bytes[1] = 1;
        }
        decode_all(&bytes);
    }

    #[test]
    fn bit_flips_never_panic(which in 0usize..5, pos in any::<prop::sample::Index>(), bit in 0u8..8) {
        let (mut bytes, _) = samples().swap_remove(which);
        let i = pos.index(bytes.len());
        bytes[i] ^= 1 << bit;
        decode_all(&bytes);
    }

    #[test]
    fn huge_lengths_are_errors_not_allocations(len in any::<u32>()) {
        // A JointState whose name sequence claims `len` elements but has no data (and no arrays
        // after it), so it must fail quickly with Eof instead of allocating `len` strings.
        let mut bytes = vec![0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0];
        bytes.extend_from_slice(&len.to_le_bytes());
        let r = from_cdr::<JointState>(&bytes);
        prop_assert!(r.is_err());
    }
}
