//! The network services around the core: the wire protocol ([`wire`]) and the physical ranges
//! every state is checked against ([`ranges`]); the lockstep daemon ([`daemon`]) with its
//! fairness ([`fair`]) and how it waits ([`idle`]); the native listener for real-time hosts
//! ([`native`]); the one rate limiter both log through (`ratelimit`); and a flood generator
//! for the daemon's load tests and benchmarks ([`abuse`]).

pub mod abuse;
pub mod daemon;
pub mod fair;
pub mod idle;
pub mod native;
pub mod ranges;
mod ratelimit;
pub mod wire;
