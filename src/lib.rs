//! flexsim: the flexible aircraft of da Silva, Paglione and Yoneyama for JSBSim.
//!
//! The numerical core (no I/O beyond reading the data files): [`model`] holds the paper's data,
//! [`flex`] the flexible subsystem and its frame stepper, [`discretize`] the exact
//! zero-order hold, [`rigid`] and [`coupled`] the reference rigid-body model coupled with the
//! flexibility, [`trim`], [`linear`] and [`poles`] the analyses control engineers use.
//! [`jsbsim_xml`] turns a configuration into the text of its JSBSim aircraft (no I/O either).

pub mod analysis;
pub mod atmosphere;
pub mod coupled;
pub mod discretize;
pub mod flex;
pub mod jsbsim_xml;
pub mod linear;
pub mod model;
pub mod poles;
pub mod report;
pub mod rigid;
pub mod trim;
