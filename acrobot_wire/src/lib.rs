//! Two hosts on one machine: network namespaces "plant" and "brain", each with `lo` and one TAP
//! device, joined by an emulated Ethernet wire with one-way delay, jitter and loss.
//!
//! This machine's kernel has no `netem` qdisc (`tc qdisc add … netem` → "Specified qdisc kind is
//! unknown"), so the impairment is done in user space: [`wire::Wire`] holds the TAP file
//! descriptor of each namespace and moves whole Ethernet frames between them (see its docs for
//! the delay / jitter / loss model). [`netns::netem_available`] detects netem; it is reported, but
//! the emulated wire is used in every case (the netem path cannot be tested on this kernel).
//!
//! Namespaces are never named (no `/run/netns` entry, nothing that can leak): a namespace is an
//! open file descriptor ([`netns::NetNs`]), made by a short-lived thread that calls
//! `unshare(CLONE_NEWNET)` (a network namespace is a per-thread attribute) and opens
//! `/proc/thread-self/ns/net`. It lives while that descriptor or a process inside it lives.
//! Processes are started inside with `setns(2)` between fork and exec ([`netns::NetNs::command`]).
//! [`hosts::TwoHosts`] builds the pair: link-local addresses (169.254.0.0/16 only), static
//! neighbour entries (no ARP on the wire), IPv6 off on the TAPs, multicast routed to the TAP
//! so DDS SPDP discovery crosses the wire. It refuses to run outside a private network namespace
//! (`ACROBOT_NETNS=1`, set by `scripts/netns-run`): nothing here ever addresses the host network.

pub mod hosts;
pub mod netns;
pub mod tap;
pub mod wire;

pub use hosts::{Host, TwoHosts};
pub use wire::{Wire, WireConfig, WireStats};

/// Errors of the wire and the namespaces.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// A configuration value out of range; `field` names it.
    #[error("{field}: {reason}")]
    BadField { field: String, reason: String },
    #[error("{what}: {source}")]
    Os { what: String, source: std::io::Error },
    #[error("{0}")]
    Setup(String),
}

impl WireError {
    pub(crate) fn os(what: impl Into<String>) -> Self {
        WireError::Os { what: what.into(), source: std::io::Error::last_os_error() }
    }
}

pub type Result<T> = std::result::Result<T, WireError>;
