//! flexsim: the flexible aircraft of da Silva, Paglione and Yoneyama for JSBSim.
//!
//! The layers, bottom up (ARCHITECTURE.md is the map):
//! - [`model`], [`units`], [`atmosphere`]: the paper's data files, unit factors, the ISA.
//! - [`flex`]: the flexible subsystem, its exact discretization and the frame stepper that
//!   JSBSim's frames drive.
//! - [`reference`]: the standalone rigid-body model coupled with the flexibility, and the
//!   analyses control engineers use (trim, linear models, poles).
//! - [`control`]: control studies: the actuators, the design model, the law (designed, checked,
//!   run a frame at a time), its closed loop and robustness.
//! - [`study`]: what is made of JSBSim runs (replay against the reference, identification,
//!   convergence, the rigid-versus-flexible summary, the report).
//! - [`jsbsim`]: the JSBSim aircraft and scripts generated from a configuration, and the names of
//!   the socket exchange they share with the native listener.
//! - [`flightgear`]: the FlightGear 3D model of the real-time aircraft (AC3D and model XML),
//!   generated from the same data, its wing bending and control surfaces animated.
//! - [`serve`]: the network services (the wire protocol, the lockstep daemon, the native
//!   listener for real-time hosts) around the core.
//!
//! Everything below [`serve`] does no I/O beyond reading the data files.

pub mod atmosphere;
pub mod campaign;
pub mod control;
pub mod flex;
pub mod flightgear;
pub mod jsbsim;
pub mod model;
pub mod reference;
pub mod serve;
pub mod study;
pub mod units;
