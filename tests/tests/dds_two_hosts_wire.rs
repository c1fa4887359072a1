//! The emulated wire of `acrobot_wire`, measured with UDP datagrams between the two hosts
//! (plant 169.254.1.1 → brain 169.254.1.2), inside the private namespace of `scripts/netns-run`:
//! the achieved one-way delay (send → receive, the same process clock) has its median at the
//! configured delay, stays inside D ± J (+ the scheduling slack), and the delivered fraction under
//! Bernoulli loss lies within 4 standard deviations of the binomial mean. No DDS participant.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use acrobot_wire::{Host, TwoHosts, WireConfig};

#[path = "dds_common/mod.rs"]
mod dds_common;

const PORT: u16 = 47_000;

/// (sockets plant, brain) made inside the hosts.
fn sockets(h: &TwoHosts) -> (UdpSocket, UdpSocket) {
    let tx = h.ns(Host::Plant).in_thread(|| UdpSocket::bind("169.254.1.1:0")).unwrap().expect("bind plant");
    let rx =
        h.ns(Host::Brain).in_thread(|| UdpSocket::bind(format!("169.254.1.2:{PORT}"))).unwrap().expect("bind brain");
    rx.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
    (tx, rx)
}

/// Send `n` datagrams `gap` apart; the one-way delay [ms] of each one received (None: lost).
fn one_way(tx: UdpSocket, rx: UdpSocket, n: usize, gap: Duration) -> Vec<Option<f64>> {
    let origin = Instant::now();
    let sender = std::thread::spawn(move || {
        let mut sent = Vec::with_capacity(n);
        for k in 0..n as u32 {
            sent.push(origin.elapsed().as_secs_f64());
            tx.send_to(&k.to_le_bytes(), format!("169.254.1.2:{PORT}")).expect("send");
            std::thread::sleep(gap);
        }
        sent
    });
    let mut got = vec![None; n];
    let mut buf = [0u8; 16];
    while let Ok(len) = rx.recv(&mut buf) {
        let t = origin.elapsed().as_secs_f64();
        if len == 4 {
            let k = u32::from_le_bytes(buf[..4].try_into().unwrap()) as usize;
            if k < n {
                got[k] = Some(t);
            }
        }
    }
    let sent = sender.join().unwrap();
    got.iter().zip(sent).map(|(r, s)| r.map(|r| (r - s) * 1000.0)).collect()
}

#[test]
fn wire_delay_median_and_jitter_bounds() {
    dds_common::require_netns();
    let cfg = WireConfig { delay_ms: 5.0, jitter_pct: 10.0, loss_pct: 0.0, seed: 7, ..Default::default() };
    let hosts = TwoHosts::create(cfg).expect("two hosts");
    let (tx, rx) = sockets(&hosts);
    let n = 300;
    let d = one_way(tx, rx, n, Duration::from_millis(8));
    let stats = hosts.stop();
    let mut ms: Vec<f64> = d.iter().flatten().copied().collect();
    assert_eq!(ms.len(), n, "no loss configured, every datagram must arrive");
    ms.sort_by(f64::total_cmp);
    let median = ms[n / 2];
    let j = cfg.delay_ms * cfg.jitter_pct / 100.0;
    eprintln!(
        "one-way delay: median {median:.3} ms, min {:.3}, max {:.3} (D = {} ms, J = {j} ms); wire {:?}",
        ms[0],
        ms[n - 1],
        cfg.delay_ms,
        stats.a_to_b
    );
    // Uniform jitter is symmetric: the median sits at D (plus < 1 ms of scheduling slack).
    assert!(median >= cfg.delay_ms - 0.25 && median <= cfg.delay_ms + 1.0, "median {median} ms vs D = 5 ms");
    // Nothing is delivered before D − J (the wire never delivers early).
    assert!(ms[0] >= cfg.delay_ms - j - 0.05, "min {} ms < D − J", ms[0]);
    // The jitter is really there: the spread covers most of [D − J, D + J].
    let q10 = ms[n / 10];
    let q90 = ms[9 * n / 10];
    assert!(q90 - q10 > j, "10–90 % spread {:.3} ms should exceed J = {j} ms", q90 - q10);
    assert!(stats.a_to_b.forwarded >= n as u64 && stats.a_to_b.dropped == 0);
    let wm = stats.a_to_b.delay_median_ms.expect("wire delay samples");
    assert!((wm - cfg.delay_ms).abs() < 1.0, "the wire's own median {wm} ms");
}

#[test]
fn wire_loss_within_binomial_bound() {
    dds_common::require_netns();
    let cfg = WireConfig { delay_ms: 0.0, jitter_pct: 10.0, loss_pct: 10.0, seed: 11, ..Default::default() };
    let hosts = TwoHosts::create(cfg).expect("two hosts");
    let (tx, rx) = sockets(&hosts);
    let n = 2000;
    let d = one_way(tx, rx, n, Duration::from_micros(300));
    let stats = hosts.stop();
    let received = d.iter().flatten().count();
    let p = cfg.loss_pct / 100.0;
    let sigma = (n as f64 * p * (1.0 - p)).sqrt();
    let lost = (n - received) as f64;
    eprintln!("lost {lost} of {n} (expected {:.0} ± {sigma:.1}); wire {:?}", n as f64 * p, stats.a_to_b);
    assert!((lost - n as f64 * p).abs() <= 4.0 * sigma, "lost {lost} of {n}, p = {p}");
    // Every lost datagram was dropped by the wire (nothing else is lost on the way).
    assert_eq!(stats.a_to_b.dropped as f64, lost, "wire drops vs datagrams lost");
    assert_eq!(stats.a_to_b.frames_in, stats.a_to_b.forwarded + stats.a_to_b.dropped);
}

#[test]
fn bad_wire_config_names_the_field() {
    for (cfg, field) in [
        (WireConfig { delay_ms: -1.0, ..Default::default() }, "delay_ms"),
        (WireConfig { delay_ms: f64::NAN, ..Default::default() }, "delay_ms"),
        (WireConfig { loss_pct: 101.0, ..Default::default() }, "loss_pct"),
        (WireConfig { loss_pct: f64::INFINITY, ..Default::default() }, "loss_pct"),
        (WireConfig { rt_priority: Some(0), ..Default::default() }, "rt_priority"),
        (WireConfig { jitter_pct: -5.0, ..Default::default() }, "jitter_pct"),
    ] {
        let e = cfg.validate().expect_err("must be rejected").to_string();
        assert!(e.starts_with(field), "{e} should name {field}");
        // Rejected before anything is made (no namespace needed for this check).
        assert!(TwoHosts::create(cfg).is_err());
    }
}
