//! Unit factors between SI (the model, the wire) and JSBSim's English units, all exact: the foot
//! and the pound-force are defined in SI, and the slug is the pound-force second squared per foot.

pub const M_PER_FT: f64 = 0.3048;
pub const N_PER_LBF: f64 = 4.448_221_615_260_5;
pub const KG_PER_SLUG: f64 = N_PER_LBF / M_PER_FT;
pub const KG_M2_PER_SLUG_FT2: f64 = N_PER_LBF * M_PER_FT;
pub const N_M_PER_LBF_FT: f64 = N_PER_LBF * M_PER_FT;
pub const KG_M3_PER_SLUG_FT3: f64 = KG_PER_SLUG / (M_PER_FT * M_PER_FT * M_PER_FT);
pub const PA_PER_PSF: f64 = N_PER_LBF / (M_PER_FT * M_PER_FT);
/// A degree Rankine is 5/9 of a kelvin.
pub const K_PER_RANKINE: f64 = 5.0 / 9.0;
