//! The network services around the core: the wire protocol ([`wire`]) and the physical ranges
//! every state is checked against ([`ranges`]); the lockstep daemon ([`daemon`]) with its
//! fairness ([`fair`]) and how it waits ([`wait`]); the native listener for real-time hosts
//! ([`native`]); the one rate limiter both log through (`ratelimit`); and a flood generator
//! for the daemon's load tests and benchmarks ([`abuse`]).

pub mod abuse;
pub mod daemon;
pub mod fair;
pub mod native;
mod ratelimit;
pub mod wait;
pub mod wire;

/// A receive error that concerns one datagram or one peer, not the socket: ICMP errors from an
/// earlier send surface on the next receive on some systems, and a wake-up can find nothing there.
pub(crate) fn is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(e.kind(), ConnectionReset | ConnectionRefused | Interrupted | WouldBlock)
}
