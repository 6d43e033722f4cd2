//! The standard atmosphere below 11 km as JSBSim computes it (FGStandardAtmosphere: the US 1976
//! standard, with its sea-level pressure of 2116.228 lbf/ft^2), so that the reference model and
//! the JSBSim aircraft fly in the same air: the ISA's 101325 Pa would make the density 4.4e-6
//! lower at the paper's altitude, a lift difference of 2 N that moves a 20 s replay's altitude by
//! centimetres. The paper's tables fit it at geopotential H = 10000 m (rho = 0.41271 kg/m^3).

use crate::units::{K_PER_RANKINE, M_PER_FT, PA_PER_PSF};

/// Standard gravity, m/s^2.
pub const G0_M_S2: f64 = 9.80665;
/// JSBSim's StdDaySLtemperature and StdDaySLpressure (FGAtmosphere.h), in its units.
const SEA_LEVEL_T_R: f64 = 518.67;
const SEA_LEVEL_P_PSF: f64 = 2116.228;
/// The first layer of JSBSim's temperature table: 389.97 R at 36089.2388 ft geopotential (11 km).
const TROPOPAUSE_T_R: f64 = 389.97;
const TROPOPAUSE_FT: f64 = 36_089.238_8;
/// Rstar / Mair (8.31432 J/(mol K) over 28.9645 g/mol), JSBSim's Rdry, in J/(kg K).
const R_AIR_J_KG_K: f64 = 8.31432 / 28.9645e-3;
const GAMMA_AIR: f64 = 1.4;

/// The Earth radius of the standard atmosphere's geopotential altitude (JSBSim's EarthRadius in
/// FGStandardAtmosphere.h, the US 1976 r0).
pub const GEOPOTENTIAL_RADIUS_M: f64 = 6_356_766.0;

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
    /// The troposphere at geopotential altitude `h_m`; the gradient law is continued past the
    /// tropopause (callers working there should know the coefficients do not hold anyway).
    pub fn at(h_m: f64) -> Air {
        // In JSBSim's units, as it computes them; the gas constant is the same in both.
        let lapse_r_ft = (TROPOPAUSE_T_R - SEA_LEVEL_T_R) / TROPOPAUSE_FT;
        let t_r = SEA_LEVEL_T_R + lapse_r_ft * h_m / M_PER_FT;
        let r_ft2_s2_r = R_AIR_J_KG_K * K_PER_RANKINE / (M_PER_FT * M_PER_FT);
        let exponent = -(G0_M_S2 / M_PER_FT) / (r_ft2_s2_r * lapse_r_ft);
        let pressure_pa = SEA_LEVEL_P_PSF * (t_r / SEA_LEVEL_T_R).powf(exponent) * PA_PER_PSF;
        let temperature_k = t_r * K_PER_RANKINE;
        Air { temperature_k, pressure_pa, density_kg_m3: pressure_pa / (R_AIR_J_KG_K * temperature_k) }
    }

    /// The air at geometric altitude `z_m`: the state of the flat-Earth equations is geometric
    /// (JSBSim's too), the atmosphere is tabulated in geopotential altitude.
    pub fn at_geometric(z_m: f64) -> Air {
        Air::at(geopotential_from_geometric_m(z_m))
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
    fn the_density_is_jsbsims() {
        // JSBSim's formulas in its units at ic/h-sl-ft = 32860.09204697793 (its atmosphere/rho-slugs_ft3
        // at a trimmed state 2.2e-7 m higher, 0.41270798176 kg/m^3, agrees to 3e-11).
        let rho = Air::at_geometric(32_860.092_046_977_93 * M_PER_FT).density_kg_m3 / crate::units::KG_M3_PER_SLUG_FT3;
        assert!((rho / 0.000_800_785_688_812_889 - 1.0).abs() < 1e-12, "{rho}");
    }

    #[test]
    fn jsbsims_altitude_for_the_paper_is_10000_m_geopotential() {
        let h = geopotential_from_geometric_m(32_860.0 * 0.3048);
        assert!((h - 10_000.0).abs() < 1.0, "{h}");
        assert!((geometric_from_geopotential_m(h) - 32_860.0 * 0.3048).abs() < 1e-6);
    }

    #[test]
    fn sea_level_is_standard() {
        let air = Air::at(0.0);
        assert!((air.density_kg_m3 - 1.225).abs() < 1e-4);
        assert!((air.temperature_k - 288.15).abs() < 1e-12);
    }
}
