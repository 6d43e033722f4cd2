//! The International Standard Atmosphere below 11 km, with geopotential altitude: the paper's
//! tables fit it at H = 10000 m (rho = 0.41271 kg/m^3).

/// Standard gravity, m/s^2.
pub const G0_M_S2: f64 = 9.80665;
const SEA_LEVEL_T_K: f64 = 288.15;
const SEA_LEVEL_P_PA: f64 = 101_325.0;
const LAPSE_K_M: f64 = 0.0065;
const R_AIR_J_KG_K: f64 = 287.052_87;
const GAMMA_AIR: f64 = 1.4;
/// Top of the troposphere, where this model stops being valid.
pub const TROPOPAUSE_M: f64 = 11_000.0;

/// The Earth radius of the standard atmosphere's geopotential altitude (JSBSim uses the same).
const GEOPOTENTIAL_RADIUS_M: f64 = 6_356_766.0;

/// Geopotential altitude of a geometric altitude (both above sea level).
pub fn geopotential_from_geometric_m(z_m: f64) -> f64 {
    GEOPOTENTIAL_RADIUS_M * z_m / (GEOPOTENTIAL_RADIUS_M + z_m)
}

/// Geometric altitude of a geopotential altitude.
pub fn geometric_from_geopotential_m(h_m: f64) -> f64 {
    GEOPOTENTIAL_RADIUS_M * h_m / (GEOPOTENTIAL_RADIUS_M - h_m)
}

/// Air temperature, pressure and density at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Air {
    pub temperature_k: f64,
    pub pressure_pa: f64,
    pub density_kg_m3: f64,
}

impl Air {
    /// ISA troposphere at geopotential altitude `h_m`; the gradient law is continued past the
    /// tropopause (callers working there should know the coefficients do not hold anyway).
    pub fn at(h_m: f64) -> Air {
        let temperature_k = SEA_LEVEL_T_K - LAPSE_K_M * h_m;
        let exponent = G0_M_S2 / (R_AIR_J_KG_K * LAPSE_K_M);
        let pressure_pa = SEA_LEVEL_P_PA * (temperature_k / SEA_LEVEL_T_K).powf(exponent);
        Air { temperature_k, pressure_pa, density_kg_m3: pressure_pa / (R_AIR_J_KG_K * temperature_k) }
    }

    pub fn speed_of_sound_m_s(&self) -> f64 {
        (GAMMA_AIR * R_AIR_J_KG_K * self.temperature_k).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_condition_is_mach_075_at_the_printed_density() {
        let air = Air::at(10_000.0);
        assert!((air.density_kg_m3 - 0.41271).abs() < 5e-6, "{}", air.density_kg_m3);
        assert!((224.6 / air.speed_of_sound_m_s() - 0.75).abs() < 1e-3);
    }

    #[test]
    fn jsbsims_altitude_for_the_paper_is_10000_m_geopotential() {
        // DESIGN.md section 7: ic/h-sl-ft = 32860 gives the paper's density.
        let h = geopotential_from_geometric_m(32_860.0 * 0.3048);
        assert!((h - 10_000.0).abs() < 1.0, "{h}");
        assert!((geometric_from_geopotential_m(h) - 32_860.0 * 0.3048).abs() < 1e-6);
    }

    #[test]
    fn sea_level_is_standard() {
        let air = Air::at(0.0);
        assert!((air.density_kg_m3 - 1.225).abs() < 1e-4);
    }
}
