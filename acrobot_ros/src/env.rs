//! The DDS participant, built from ROS 2 Jazzy's environment conventions, and
//! the network-namespace guard.
//!
//! | variable | supported | what we do |
//! |---|---|---|
//! | `ROS_DOMAIN_ID` | yes | the DDS domain (0–232, as rmw allows for UDP port arithmetic; default 0). ros2-client's `Context::new()` ignores it, so [`participant`] builds the `DomainParticipant` itself. |
//! | `ROS_AUTOMATIC_DISCOVERY_RANGE` | `LOCALHOST` (our default), `SUBNET`, `SYSTEM_DEFAULT`; `OFF` is rejected | `LOCALHOST`: rustdds' `with_only_networks([127.0.0.1])` (only loopback is joined for multicast and advertised in SPDP/SEDP locators) plus `same_host_loopback(true)` (SPDP announced to the well-known unicast ports on 127.0.0.1). `SUBNET`/`SYSTEM_DEFAULT`: every interface (rustdds default). `OFF`: rustdds cannot turn multicast discovery off, so it is an error rather than a silent lie. |
//! | `ROS_STATIC_PEERS` | no (warned about) | rustdds 0.15 has no initial-peers list; a non-empty value is reported on stderr and ignored. With LOCALHOST every same-host peer is found anyway. |
//!
//! Note: the default of the range differs from ROS 2 Jazzy's (SUBNET) on
//! purpose: the demo must not talk to anything beyond this machine.
//!
//! What LOCALHOST means in rustdds 0.15.1 (read from its source, checked by
//! `tests/tests/dds_loopback.rs`, which counts the packets leaving through a veth beside loopback):
//! multicast sender sockets are made only for the `only_networks` interfaces
//! (`network/udp_sender.rs` `new_with_networks`), multicast groups are joined only there
//! (`network/udp_listener.rs` `new_multicast_with_buf_size`), and only 127.0.0.1 unicast locators
//! are advertised (`network/util.rs` `get_local_unicast_locators_inner`). On a host whose `lo` has
//! no MULTICAST flag (the Linux default) there is no multicast socket at all and discovery runs on
//! the unicast SPDP sent to the well-known ports on 127.0.0.1 (`same_host_loopback`). The listening
//! sockets are still bound to 0.0.0.0 (rustdds has no bind-address option): a datagram that a
//! remote host sends to our ports is received, and a remote participant announced that way would
//! be answered on its own locators. Nothing of ours ever announces or multicasts beyond loopback.
//!
//! The guard ([`check_netns_guard`]): with LOCALHOST a participant is opened anywhere (as a plain
//! user, on the host network); with SUBNET or SYSTEM_DEFAULT only when `ACROBOT_NETNS=1` (set by
//! `scripts/netns-run`) or `ACROBOT_ALLOW_HOST_NETWORK=1` (an explicit opt-in).
//!
//! DDS Security (`ROS_SECURITY_ENABLE`, `ROS_SECURITY_STRATEGY`, `ROS_SECURITY_KEYSTORE`,
//! `ROS_SECURITY_ENCLAVE_OVERRIDE`) is read by [`participant`] through [`crate::security`].

use std::net::{IpAddr, Ipv4Addr};

use rustdds::{DomainParticipant, DomainParticipantBuilder};

use crate::error::{Result, RosError};

/// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum DiscoveryRange {
    Localhost,
    Subnet,
    SystemDefault,
}

impl std::fmt::Display for DiscoveryRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DiscoveryRange::Localhost => "LOCALHOST",
            DiscoveryRange::Subnet => "SUBNET",
            DiscoveryRange::SystemDefault => "SYSTEM_DEFAULT",
        })
    }
}

/// The DDS-relevant part of the process environment.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct DdsEnv {
    pub domain_id: u16,
    pub discovery_range: DiscoveryRange,
    /// `ROS_STATIC_PEERS`, parsed (`;`-separated) but not supported by rustdds.
    pub static_peers: Vec<String>,
}

impl Default for DdsEnv {
    fn default() -> Self {
        Self { domain_id: 0, discovery_range: DiscoveryRange::Localhost, static_peers: Vec::new() }
    }
}

impl DdsEnv {
    /// Read the variables from the process environment.
    pub fn from_env() -> Result<Self> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// Read the variables through `get` (testable without touching the environment).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let mut env = DdsEnv::default();
        if let Some(v) = get("ROS_DOMAIN_ID") {
            let t = v.trim();
            if !t.is_empty() {
                let id: u16 = t.parse().map_err(|_| RosError::BadEnv {
                    var: "ROS_DOMAIN_ID",
                    value: v.clone(),
                    reason: "not an integer".into(),
                })?;
                if id > 232 {
                    return Err(RosError::BadEnv { var: "ROS_DOMAIN_ID", value: v, reason: "must be 0..=232".into() });
                }
                env.domain_id = id;
            }
        }
        if let Some(v) = get("ROS_AUTOMATIC_DISCOVERY_RANGE") {
            env.discovery_range = match v.trim().to_ascii_uppercase().as_str() {
                "" | "LOCALHOST" => DiscoveryRange::Localhost,
                "SUBNET" => DiscoveryRange::Subnet,
                "SYSTEM_DEFAULT" => DiscoveryRange::SystemDefault,
                "OFF" => {
                    return Err(RosError::BadEnv {
                        var: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                        value: v,
                        reason: "OFF is not supported by rustdds (multicast discovery cannot be disabled)".into(),
                    })
                }
                _ => {
                    return Err(RosError::BadEnv {
                        var: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                        value: v,
                        reason: "expected LOCALHOST, SUBNET or SYSTEM_DEFAULT".into(),
                    })
                }
            };
        }
        if let Some(v) = get("ROS_STATIC_PEERS") {
            env.static_peers = v.split(';').map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect();
        }
        Ok(env)
    }
}

/// LOCALHOST is allowed anywhere; a wider discovery range only inside `scripts/netns-run` or
/// when explicitly allowed.
pub fn check_netns_guard(range: DiscoveryRange) -> Result<()> {
    netns_guard_with(range, |k| std::env::var(k).ok())
}

/// True when the process runs inside `scripts/netns-run` (`ACROBOT_NETNS=1`) or the user opted in
/// to the host network (`ACROBOT_ALLOW_HOST_NETWORK=1`).
pub fn host_network_allowed(get: impl Fn(&str) -> Option<String>) -> bool {
    let on = |k: &str| get(k).map(|v| v.trim() == "1").unwrap_or(false);
    on("ACROBOT_NETNS") || on("ACROBOT_ALLOW_HOST_NETWORK")
}

/// [`check_netns_guard`] with an injectable environment.
pub fn netns_guard_with(range: DiscoveryRange, get: impl Fn(&str) -> Option<String>) -> Result<()> {
    if range == DiscoveryRange::Localhost || host_network_allowed(get) {
        Ok(())
    } else {
        Err(RosError::NotInNetns { range })
    }
}

/// Build the DDS participant for `env` (after the netns guard).
pub fn participant(env: &DdsEnv) -> Result<DomainParticipant> {
    check_netns_guard(env.discovery_range)?;
    register_type_hashes();
    if !env.static_peers.is_empty() {
        eprintln!(
            "acrobot_ros: ROS_STATIC_PEERS={:?} ignored: rustdds has no static/initial peer list (same-host peers are found via loopback)",
            env.static_peers
        );
    }
    let mut b = DomainParticipantBuilder::new(env.domain_id).same_host_loopback(true);
    if env.discovery_range == DiscoveryRange::Localhost {
        b = b.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let sec = crate::security::SecurityEnv::from_env();
    if let Some(_dir) = sec.resolve()? {
        #[cfg(feature = "security")]
        {
            b = crate::security::secure_builder(b, &_dir, sec.skip_preflight)?;
            eprintln!("acrobot_ros: DDS security on: enclave {} ({})", sec.enclave, _dir.display());
        }
    }
    b.build().map_err(|e| RosError::create(format!("DomainParticipant(domain {})", env.domain_id), e))
}

/// A ros2-client `Context` on the participant from [`participant`].
pub fn context(env: &DdsEnv) -> Result<ros2_client::Context> {
    let dp = participant(env)?;
    ros2_client::Context::from_domain_participant(dp).map_err(|e| RosError::create("ros2 Context", e))
}

/// The USER_DATA ROS 2 middlewares announce on an endpoint of type `ros_type`:
/// `typehash=RIHS01_<hex>;` (rmw_dds_common's `encode_type_hash_for_user_data_qos`).
pub fn type_hash_user_data(ros_type: &str) -> Option<String> {
    acrobot_msgs::type_hash::type_hash(ros_type).ok().map(|h| format!("typehash={h};"))
}

/// Register every embedded message type's [`type_hash_user_data`] with rustdds (patched, see
/// `vendor/rustdds/ACROBOT_PATCH.md`), so every endpoint of these types announces its type hash in
/// SEDP as rmw_cyclonedds / rmw_fastrtps do; ros2-client's `QosProfile` cannot carry USER_DATA.
pub fn register_type_hashes() {
    for t in acrobot_msgs::all_types() {
        if let Some(ud) = type_hash_user_data(t.ros_type) {
            rustdds::set_type_user_data(t.dds_type, ud.into_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn look(m: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = m.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn env_parsing() {
        let e = DdsEnv::from_lookup(look(&[])).unwrap();
        assert_eq!(e, DdsEnv::default());
        let e = DdsEnv::from_lookup(look(&[
            ("ROS_DOMAIN_ID", "42"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "subnet"),
            ("ROS_STATIC_PEERS", "10.0.0.1; host"),
        ]))
        .unwrap();
        assert_eq!(e.domain_id, 42);
        assert_eq!(e.discovery_range, DiscoveryRange::Subnet);
        assert_eq!(e.static_peers, vec!["10.0.0.1".to_string(), "host".to_string()]);
        assert!(matches!(DdsEnv::from_lookup(look(&[("ROS_DOMAIN_ID", "x")])), Err(RosError::BadEnv { .. })));
        assert!(matches!(DdsEnv::from_lookup(look(&[("ROS_DOMAIN_ID", "300")])), Err(RosError::BadEnv { .. })));
        assert!(matches!(
            DdsEnv::from_lookup(look(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")])),
            Err(RosError::BadEnv { .. })
        ));
    }

    #[test]
    fn guard() {
        use DiscoveryRange::*;
        // LOCALHOST needs no namespace and no opt-in.
        assert!(netns_guard_with(Localhost, look(&[])).is_ok());
        for wide in [Subnet, SystemDefault] {
            assert!(matches!(netns_guard_with(wide, look(&[])), Err(RosError::NotInNetns { .. })));
            assert!(matches!(
                netns_guard_with(wide, look(&[("ACROBOT_NETNS", "0")])),
                Err(RosError::NotInNetns { .. })
            ));
            assert!(netns_guard_with(wide, look(&[("ACROBOT_NETNS", "1")])).is_ok());
            assert!(netns_guard_with(wide, look(&[("ACROBOT_ALLOW_HOST_NETWORK", "1")])).is_ok());
        }
    }
}
