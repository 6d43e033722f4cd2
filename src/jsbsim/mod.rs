//! JSBSim's side, generated from a configuration: the aircraft files ([`aircraft`]) and their
//! real-time variant ([`realtime`]), the scripts ([`scripts`]), the property names ([`property`]),
//! and the socket exchange's names and layout ([`exchange`]), which the real-time aircraft declares
//! and the native listener (`serve::native`) reads. Pure: a model in, text out.

pub mod aircraft;
pub mod exchange;
pub mod property;
mod propulsion;
pub mod realtime;
pub mod scripts;
pub(crate) mod xml;
