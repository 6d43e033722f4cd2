//! The standalone reference model and its analyses: the paper's rigid-body equations
//! ([`rigid`]) coupled with the flexible subsystem ([`coupled`]), its trim ([`trim`]), linear
//! model ([`linear`]) and poles ([`poles`]), and the paper's condition analysed end to end
//! ([`analysis`]). Pure: a model in, numbers out.

pub mod analysis;
pub mod coupled;
pub mod linear;
pub mod poles;
pub mod rigid;
pub mod trim;
