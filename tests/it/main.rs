//! The integration tests, one binary: each module the tests of one part of the project, their
//! shared helpers in `support`. One binary links the crate once, and its tests run in parallel
//! threads of one process (so a test captures only its own threads' log: see `support::Log`).

mod support;

mod aircraft_xml;
mod cli;
mod control;
mod daemon;
mod fair;
mod jsbsim;
mod load;
mod log_volume;
mod paper;
mod realtime;
mod simulation;
mod wire;
