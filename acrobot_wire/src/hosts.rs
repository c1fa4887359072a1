//! Two hosts, "plant" and "brain": two fresh network namespaces, each with `lo` up and a TAP
//! interface `wire0`, joined by the emulated [`Wire`].
//!
//! | | plant | brain |
//! |---|---|---|
//! | `wire0` address | 169.254.1.1/16 | 169.254.1.2/16 |
//! | `wire0` MAC | 02:ac:00:00:00:01 | 02:ac:00:00:00:02 |
//!
//! Link-local addresses only (RFC 3927, never routed), a permanent neighbour entry for the peer
//! (no ARP frames on the wire, so the loss model only hits the traffic under test), IPv6 off on
//! `wire0` (no router solicitations / MLD reports), and `224.0.0.0/4` routed to `wire0`, so
//! a DDS participant with `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` multicasts its SPDP
//! announcements across the wire (and, with `IP_MULTICAST_LOOP`, to the other processes of the
//! same host). There is no other interface: the hosts can reach each other and nothing else.
//! [`TwoHosts::create`] refuses to run unless the process is already inside a private network
//! namespace (`ACROBOT_NETNS=1`, `scripts/netns-run` or `acrobot run --two-hosts` re-running
//! itself under `unshare -n`).

use serde::Serialize;

use crate::netns::NetNs;
use crate::tap::Tap;
use crate::wire::{Wire, WireConfig, WireStats};
use crate::{Result, WireError};

/// The two hosts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Host {
    Plant,
    Brain,
}

impl Host {
    pub const ALL: [Host; 2] = [Host::Plant, Host::Brain];

    pub fn as_str(self) -> &'static str {
        match self {
            Host::Plant => "plant",
            Host::Brain => "brain",
        }
    }

    /// Parse a host name (`plant` or `brain`).
    pub fn parse(s: &str) -> Option<Host> {
        Host::ALL.into_iter().find(|h| h.as_str() == s)
    }

    /// The `wire0` address of the host.
    pub fn address(self) -> &'static str {
        match self {
            Host::Plant => "169.254.1.1",
            Host::Brain => "169.254.1.2",
        }
    }

    fn mac(self) -> &'static str {
        match self {
            Host::Plant => "02:ac:00:00:00:01",
            Host::Brain => "02:ac:00:00:00:02",
        }
    }

    fn peer(self) -> Host {
        match self {
            Host::Plant => Host::Brain,
            Host::Brain => Host::Plant,
        }
    }
}

impl std::fmt::Display for Host {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The TAP interface name in each host.
pub const TAP: &str = "wire0";

/// Plant and brain namespaces and the wire between them.
pub struct TwoHosts {
    plant: NetNs,
    brain: NetNs,
    wire: Wire,
    netem: bool,
}

impl TwoHosts {
    /// Make both hosts and start the wire (`config` validated first).
    pub fn create(config: WireConfig) -> Result<Self> {
        config.validate()?;
        if std::env::var("ACROBOT_NETNS").as_deref() != Ok("1") {
            return Err(WireError::Setup(
                "two hosts are made only inside a private network namespace (ACROBOT_NETNS=1): \
                 run under scripts/netns-run"
                    .into(),
            ));
        }
        let netem = crate::netns::netem_available();
        let plant = NetNs::new()?;
        let brain = NetNs::new()?;
        let tap_p = plant.in_thread(|| Tap::create(TAP))??;
        let tap_b = brain.in_thread(|| Tap::create(TAP))??;
        for (ns, h) in [(&plant, Host::Plant), (&brain, Host::Brain)] {
            configure(ns, h)?;
        }
        let wire = Wire::start(tap_p, tap_b, config)?;
        Ok(TwoHosts { plant, brain, wire, netem })
    }

    /// The namespace of `host`.
    pub fn ns(&self, host: Host) -> &NetNs {
        match host {
            Host::Plant => &self.plant,
            Host::Brain => &self.brain,
        }
    }

    /// Frame counts so far (plant → brain, brain → plant).
    pub fn counts(&self) -> [crate::wire::DirStats; 2] {
        self.wire.counts()
    }

    /// Stop the wire; its statistics (`a_to_b` = plant → brain).
    pub fn stop(self) -> WireStats {
        let mut s = self.wire.stop();
        s.netem_available = Some(self.netem);
        s
    }
}

fn configure(ns: &NetNs, h: Host) -> Result<()> {
    if std::path::Path::new("/proc/sys/net/ipv6").exists() {
        ns.run("sh", &["-c", &format!("echo 1 > /proc/sys/net/ipv6/conf/{TAP}/disable_ipv6")])?;
    }
    let cidr = format!("{}/16", h.address());
    ns.ip(&["link", "set", TAP, "address", h.mac()])?;
    ns.ip(&["link", "set", TAP, "multicast", "on"])?;
    ns.ip(&["addr", "add", &cidr, "dev", TAP])?;
    ns.ip(&["link", "set", TAP, "up"])?;
    ns.ip(&["route", "add", "224.0.0.0/4", "dev", TAP])?;
    let p = h.peer();
    ns.ip(&["neigh", "replace", p.address(), "lladdr", p.mac(), "dev", TAP, "nud", "permanent"])?;
    Ok(())
}
