//! flexsim: the flexible aircraft of da Silva, Paglione and Yoneyama for JSBSim.
//!
//! The numerical core (no I/O beyond reading the data files): [`model`] holds the paper's data,
//! [`flex`] the flexible subsystem and its frame stepper, [`discretize`] the exact
//! zero-order hold, [`rigid`] and [`coupled`] the reference rigid-body model coupled with the
//! flexibility, [`trim`], [`linear`] and [`poles`] the analyses control engineers use. At the
//! edge, [`wire`] is the UDP protocol's encoding and [`daemon`] the server that steps one
//! flexible aircraft per session for JSBSim; [`native`] serves a real-time host (`jsbsim
//! --realtime`, FlightGear) through JSBSim's own sockets.
//! [`jsbsim_xml`] and [`jsbsim_scripts`] turn a configuration into its JSBSim aircraft and scripts.

pub mod abuse;
pub mod analysis;
pub mod atmosphere;
pub mod convergence;
pub mod coupled;
pub mod daemon;
pub mod discretize;
pub mod fair;
pub mod flex;
pub mod identify;
pub mod idle;
pub mod jsbsim_scripts;
pub mod jsbsim_xml;
pub mod linear;
pub mod model;
pub mod native;
pub mod poles;
pub mod ranges;
mod ratelimit;
pub mod replay;
pub mod report;
pub mod rigid;
pub mod study;
pub mod trim;
pub mod units;
pub mod wire;
