//! The discrete design gust of CS 25.341(a) (FAR 25.341(a) is the same): a one-minus-cosine
//! velocity profile over twice the gradient distance, its design velocity set by altitude and
//! gradient (docs/campaigns.md). Pure: a flight condition in, the gust's numbers out.

use std::f64::consts::PI;

use crate::atmosphere::Air;
use crate::units::M_PER_FT;

/// The gradient distances the rule covers (ft).
pub const GRADIENT_MIN_FT: f64 = 30.0;
pub const GRADIENT_MAX_FT: f64 = 350.0;

/// The reference gust velocity's table, (altitude ft, U_ref m/s EAS), linear between; the rule
/// states no value above 60,000 ft.
const U_REF_EAS: [(f64, f64); 3] = [(0.0, 17.07), (15_000.0, 13.41), (60_000.0, 6.36)];

/// Which way the gust blows: vertical up or down (along the local vertical) or lateral (across
/// the flight path, toward the right wing).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GustDirection {
    Up,
    Down,
    Lateral,
}

impl GustDirection {
    pub fn name(self) -> &'static str {
        match self {
            GustDirection::Up => "up",
            GustDirection::Down => "down",
            GustDirection::Lateral => "lateral",
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GustError {
    #[error(
        "gust gradient {0} ft: CS 25.341(a) covers gradients from {GRADIENT_MIN_FT} to {GRADIENT_MAX_FT} ft; give one \
         in that range"
    )]
    Gradient(f64),
    #[error("flight profile alleviation factor F_g = {0}: it is in (0, 1] (1, the conservative value, by default)")]
    AlleviationFactor(f64),
    #[error(
        "altitude {0} m: CS 25.341(a) tabulates the reference gust velocity from sea level to 60,000 ft (18,288 m)"
    )]
    Altitude(f64),
    #[error("true airspeed {0} m/s: a gust needs a positive, finite airspeed to be flown through")]
    Airspeed(f64),
}

/// The reference gust velocity U_ref (m/s EAS) at `altitude_m` (geopotential, which is the
/// standard atmosphere's pressure altitude).
pub fn u_ref_eas_m_s(altitude_m: f64) -> Result<f64, GustError> {
    let ft = altitude_m / M_PER_FT;
    let top = U_REF_EAS[U_REF_EAS.len() - 1].0;
    // A metre's rounding at the table's ends is not a reason to refuse.
    if !(ft.is_finite() && (-1e-6..=top + 1e-6).contains(&ft)) {
        return Err(GustError::Altitude(altitude_m));
    }
    let ft = ft.clamp(0.0, top);
    let i = U_REF_EAS.windows(2).position(|w| ft <= w[1].0).unwrap_or(U_REF_EAS.len() - 2);
    let ((h0, u0), (h1, u1)) = (U_REF_EAS[i], U_REF_EAS[i + 1]);
    Ok(u0 + (u1 - u0) * (ft - h0) / (h1 - h0))
}

/// One design gust at one flight condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DesignGust {
    pub gradient_ft: f64,
    pub direction: GustDirection,
    pub alleviation_factor: f64,
    pub u_ref_eas_m_s: f64,
    /// U_ds = U_ref F_g (H / 350 ft)^(1/6), equivalent airspeed.
    pub u_ds_eas_m_s: f64,
    /// U_ds at the flight condition's density: what the air moves at.
    pub u_ds_tas_m_s: f64,
    /// The true airspeed the gust is flown through.
    pub airspeed_m_s: f64,
    /// H / V: the time from the gust's edge to its peak; the whole gust lasts twice this.
    pub ramp_s: f64,
}

impl DesignGust {
    /// The gust of gradient `gradient_ft` met at true airspeed `airspeed_m_s` and geopotential
    /// altitude `altitude_m`, in the standard atmosphere.
    pub fn new(
        gradient_ft: f64,
        direction: GustDirection,
        alleviation_factor: f64,
        altitude_m: f64,
        airspeed_m_s: f64,
    ) -> Result<DesignGust, GustError> {
        if !(gradient_ft.is_finite() && (GRADIENT_MIN_FT..=GRADIENT_MAX_FT).contains(&gradient_ft)) {
            return Err(GustError::Gradient(gradient_ft));
        }
        if !(alleviation_factor.is_finite() && alleviation_factor > 0.0 && alleviation_factor <= 1.0) {
            return Err(GustError::AlleviationFactor(alleviation_factor));
        }
        if !(airspeed_m_s.is_finite() && airspeed_m_s > 0.0) {
            return Err(GustError::Airspeed(airspeed_m_s));
        }
        let u_ref = u_ref_eas_m_s(altitude_m)?;
        let u_ds_eas = u_ref * alleviation_factor * (gradient_ft / GRADIENT_MAX_FT).powf(1.0 / 6.0);
        // Equal dynamic pressure: U_tas^2 rho = U_eas^2 rho_0.
        let density_ratio = Air::at(0.0).density_kg_m3 / Air::at(altitude_m).density_kg_m3;
        Ok(DesignGust {
            gradient_ft,
            direction,
            alleviation_factor,
            u_ref_eas_m_s: u_ref,
            u_ds_eas_m_s: u_ds_eas,
            u_ds_tas_m_s: u_ds_eas * density_ratio.sqrt(),
            airspeed_m_s,
            ramp_s: gradient_ft * M_PER_FT / airspeed_m_s,
        })
    }

    /// The gust velocity (m/s TAS) `t_s` after its edge reached the aircraft:
    /// U = (U_ds / 2)(1 - cos(pi s / H)) for the distance s = V t from 0 to 2H, zero outside.
    pub fn velocity_m_s(&self, t_s: f64) -> f64 {
        if (0.0..=2.0 * self.ramp_s).contains(&t_s) {
            0.5 * self.u_ds_tas_m_s * (1.0 - (PI * t_s / self.ramp_s).cos())
        } else {
            0.0
        }
    }

    /// How long the gust lasts (s): 2H / V.
    pub fn duration_s(&self) -> f64 {
        2.0 * self.ramp_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_velocity_is_the_rule_s_table_and_linear_between() {
        assert_eq!(u_ref_eas_m_s(0.0).unwrap(), 17.07);
        assert!((u_ref_eas_m_s(15_000.0 * M_PER_FT).unwrap() - 13.41).abs() < 1e-12);
        assert!((u_ref_eas_m_s(60_000.0 * M_PER_FT).unwrap() - 6.36).abs() < 1e-12);
        // Half way from sea level to 15,000 ft, and a third of the way from there to 60,000 ft.
        assert!((u_ref_eas_m_s(7_500.0 * M_PER_FT).unwrap() - (17.07 + 13.41) / 2.0).abs() < 1e-12);
        assert!((u_ref_eas_m_s(30_000.0 * M_PER_FT).unwrap() - (13.41 - 7.05 / 3.0)).abs() < 1e-12);
        assert_eq!(u_ref_eas_m_s(-100.0), Err(GustError::Altitude(-100.0)));
        assert_eq!(u_ref_eas_m_s(20_000.0), Err(GustError::Altitude(20_000.0)));
        assert!(u_ref_eas_m_s(f64::NAN).is_err());
    }

    #[test]
    fn the_design_velocity_follows_the_gradient_to_the_sixth_root_and_the_density() {
        let sea = DesignGust::new(350.0, GustDirection::Up, 1.0, 0.0, 100.0).unwrap();
        assert!((sea.u_ds_eas_m_s - 17.07).abs() < 1e-12);
        assert!((sea.u_ds_tas_m_s - 17.07).abs() < 1e-9, "{sea:?}");
        let short = DesignGust::new(30.0, GustDirection::Up, 0.5, 0.0, 100.0).unwrap();
        assert!((short.u_ds_eas_m_s - 17.07 * 0.5 * (30.0f64 / 350.0).powf(1.0 / 6.0)).abs() < 1e-12);
        // The paper's condition: 10,000 m, where rho / rho_0 = 0.41271 / 1.225.
        let cruise = DesignGust::new(350.0, GustDirection::Lateral, 1.0, 10_000.0, 224.6).unwrap();
        let ratio = (1.225f64 / 0.41271).sqrt();
        assert!((cruise.u_ds_tas_m_s / cruise.u_ds_eas_m_s - ratio).abs() < 1e-4 * ratio, "{cruise:?}");
        assert!((cruise.ramp_s - 350.0 * 0.3048 / 224.6).abs() < 1e-12);
    }

    #[test]
    fn the_profile_is_one_minus_cosine_over_twice_the_gradient() {
        let g = DesignGust::new(100.0, GustDirection::Down, 1.0, 10_000.0, 224.6).unwrap();
        let h = g.ramp_s;
        assert_eq!(g.velocity_m_s(0.0), 0.0);
        assert!((g.velocity_m_s(h) - g.u_ds_tas_m_s).abs() < 1e-12);
        assert!((g.velocity_m_s(h / 2.0) - g.u_ds_tas_m_s / 2.0).abs() < 1e-12);
        assert!(g.velocity_m_s(2.0 * h).abs() < 1e-12);
        assert_eq!((g.velocity_m_s(-1e-9), g.velocity_m_s(2.0 * h + 1e-9)), (0.0, 0.0));
        assert!((g.duration_s() - 2.0 * h).abs() < 1e-15);
    }

    #[test]
    fn a_gust_outside_the_rule_is_refused_by_name() {
        for h in [29.9, 350.1, f64::NAN] {
            let e = DesignGust::new(h, GustDirection::Up, 1.0, 0.0, 100.0).unwrap_err();
            assert!(e.to_string().contains("from 30 to 350 ft"), "{e}");
        }
        assert_eq!(DesignGust::new(100.0, GustDirection::Up, 0.0, 0.0, 1.0), Err(GustError::AlleviationFactor(0.0)));
        assert_eq!(DesignGust::new(100.0, GustDirection::Up, 1.2, 0.0, 1.0), Err(GustError::AlleviationFactor(1.2)));
        assert_eq!(DesignGust::new(100.0, GustDirection::Up, 1.0, 0.0, 0.0), Err(GustError::Airspeed(0.0)));
    }
}
