//! QoS chosen on purpose, set explicitly on both ends.
//!
//! ros2-client's subscription default is BestEffort / KeepLast(1), which would
//! silently drop lockstep answers; every writer and reader here passes one of
//! these profiles instead.
//!
//! | profile | topics | reliability | durability | history |
//! |---|---|---|---|---|
//! | [`state`] | `/joint_states`, `/clock` | Reliable (publish waits ≤ 1 s for window space) | **TransientLocal**: a late joiner (recorder, `ros2 topic echo --qos-durability transient_local`) gets the latest [`STATE_DEPTH`] samples | KeepLast([`STATE_DEPTH`] = 10) |
//! | [`command`] | `/acrobot/effort`, `/<ctrl>/effort`, `/<ctrl>/status`, `/acrobot/status`, `/hybrid/status` | Reliable (wait ≤ 1 s) | Volatile: an old command must never drive a newly started simulator | KeepLast([`COMMAND_DEPTH`] = 10) |
//!
//! Readers request the same reliability and history; the state readers request
//! Volatile (a Volatile reader matches a TransientLocal writer, the reverse
//! would not match), so the controllers only see states published after they
//! joined — in lockstep the simulator re-sends the pending state until it is
//! answered, so a slow joiner cannot stall a run.
//!
//! Rustdds compares the reliability/durability/history policies when matching
//! (the RxO rules of DDS 1.4 §2.2.3); a Cyclone or rmw peer asking for
//! Reliable + Volatile matches both profiles.

use std::time::Duration;

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;

/// History depth of the state topics (what a late joiner can get).
pub const STATE_DEPTH: usize = 10;
/// History depth of the command and status topics.
pub const COMMAND_DEPTH: usize = 10;

const RELIABLE: Reliability = Reliability::Reliable { when_full: WhenFull::Wait(Duration::from_secs(1)) };

/// Writer profile of `/joint_states` and `/clock`.
pub fn state() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(RELIABLE)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: STATE_DEPTH })
}

/// Reader profile of `/joint_states` and `/clock` (Volatile, see the module docs).
pub fn state_reader() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(RELIABLE)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: STATE_DEPTH })
}

/// Writer profile of `/robot_description` (as robot_state_publisher: reliable, transient local,
/// keep last 1: every late joiner gets the one URDF).
pub fn description() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(RELIABLE)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// Writer and reader profile of the command and status topics.
pub fn command() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(RELIABLE)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: COMMAND_DEPTH })
}

/// A plain-data description of a profile (for logs, status JSON and the
/// recorder's `offered_qos_profiles`).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct QosSummary {
    pub reliability: &'static str,
    pub durability: &'static str,
    pub history: &'static str,
    pub depth: usize,
}

/// Describe a profile.
pub fn summary(q: &QosProfile) -> QosSummary {
    let (history, depth) = match q.history {
        History::KeepLast { depth } => ("keep_last", depth),
        History::KeepAll => ("keep_all", 0),
    };
    QosSummary {
        reliability: match q.reliability {
            Reliability::BestEffort => "best_effort",
            Reliability::Reliable { .. } => "reliable",
        },
        durability: match q.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
        },
        history,
        depth,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_are_explicit() {
        let s = summary(&state());
        assert_eq!(
            s,
            QosSummary {
                reliability: "reliable",
                durability: "transient_local",
                history: "keep_last",
                depth: STATE_DEPTH
            }
        );
        let r = summary(&state_reader());
        assert_eq!((r.reliability, r.durability), ("reliable", "volatile"));
        let c = summary(&command());
        assert_eq!((c.reliability, c.durability, c.depth), ("reliable", "volatile", COMMAND_DEPTH));
        // Not the ros2-client subscription default.
        assert_ne!(state_reader(), QosProfile::subscription_default());
    }
}
