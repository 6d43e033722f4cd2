//! The surface actuators of the control path (`aircraft/actuators.toml`): read once, checked, and
//! discretized exactly as JSBSim's `<actuator>` does, so that the design model and the flown
//! aircraft hold the same lag.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::model::SURFACES;

/// The file beside the configurations' folders.
pub const FILE: &str = "actuators.toml";

#[derive(Debug, thiserror::Error)]
pub enum ActuatorError {
    #[error("cannot read {path}: {source}; it ships in the repository's aircraft/ folder")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a valid actuator file: {message}")]
    Parse { path: PathBuf, message: String },
}

/// One surface's actuator.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    pub lag_rad_s: f64,
    pub rate_limit_deg_s: f64,
    pub limit_deg: f64,
}

impl Actuator {
    /// JSBSim's first-order lag as it runs it (FGActuator, the bilinear transform at the frame
    /// time): `out_k = ca (in_k + in_(k-1)) + cb out_(k-1)`.
    pub fn tustin(&self, dt_s: f64) -> (f64, f64) {
        let l = self.lag_rad_s;
        (dt_s * l / (2.0 + dt_s * l), (2.0 - dt_s * l) / (2.0 + dt_s * l))
    }
}

/// The eight surfaces' actuators, in the order of [`SURFACES`].
#[derive(Debug, Clone, PartialEq)]
pub struct Actuators(pub [Actuator; 8]);

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    surfaces: std::collections::BTreeMap<String, Actuator>,
}

impl Actuators {
    /// Reads `aircraft_dir/actuators.toml`.
    pub fn load(aircraft_dir: &Path) -> Result<Self, ActuatorError> {
        let path = aircraft_dir.join(FILE);
        let text =
            std::fs::read_to_string(&path).map_err(|source| ActuatorError::Read { path: path.clone(), source })?;
        Self::parse(&text).map_err(|message| ActuatorError::Parse { path, message })
    }

    /// Every surface of Table 5 exactly once, every number finite and positive.
    pub fn parse(text: &str) -> Result<Self, String> {
        let raw: Raw = toml::from_str(text).map_err(|e| e.to_string())?;
        if let Some(extra) = raw.surfaces.keys().find(|k| !SURFACES.contains(&k.as_str())) {
            return Err(format!("[surfaces.{extra}] is not a surface; the surfaces are {}", SURFACES.join(", ")));
        }
        let mut out = [Actuator { lag_rad_s: 0.0, rate_limit_deg_s: 0.0, limit_deg: 0.0 }; 8];
        for (slot, s) in out.iter_mut().zip(SURFACES) {
            let a = raw.surfaces.get(s).ok_or_else(|| format!("[surfaces.{s}] is missing"))?;
            for (name, v) in
                [("lag_rad_s", a.lag_rad_s), ("rate_limit_deg_s", a.rate_limit_deg_s), ("limit_deg", a.limit_deg)]
            {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("surfaces.{s}.{name} = {v} must be a positive number"));
                }
            }
            *slot = *a;
        }
        Ok(Actuators(out))
    }

    /// The actuator of a surface named as in [`SURFACES`].
    pub fn of(&self, surface: &str) -> Option<&Actuator> {
        SURFACES.iter().position(|s| *s == surface).map(|i| &self.0[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> Actuators {
        Actuators::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft")).unwrap()
    }

    #[test]
    fn the_shipped_file_has_every_surface() {
        let a = shipped();
        assert_eq!(a.of("dei").unwrap().lag_rad_s, 80.0);
        assert_eq!(a.of("dru").unwrap().lag_rad_s, 60.0);
        assert!(a.of("throttle").is_none());
    }

    #[test]
    fn bad_files_are_refused_by_name() {
        let good = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft").join(FILE)).unwrap();
        let e = Actuators::parse(&good.replace("[surfaces.dru]", "[surfaces.flap]")).unwrap_err();
        assert!(e.contains("[surfaces.flap] is not a surface"), "{e}");
        let e = Actuators::parse(&good.replacen("lag_rad_s = 80.0", "lag_rad_s = -1.0", 1)).unwrap_err();
        assert!(e.contains("surfaces.dei.lag_rad_s = -1"), "{e}");
        let cut = good.split("[surfaces.dru]").next().unwrap();
        assert!(Actuators::parse(cut).unwrap_err().contains("[surfaces.dru] is missing"));
    }

    /// The lag's response to a unit step against the continuous lag's, with the input linear
    /// between the two samples that straddle the step (what the bilinear transform assumes): off
    /// by 2 % at 120 Hz, and ten times less at four times the rate (better than first order's
    /// four); the steady state is exactly the input.
    #[test]
    fn the_tustin_lag_follows_the_continuous_lag() {
        let a = Actuator { lag_rad_s: 80.0, rate_limit_deg_s: 60.0, limit_deg: 20.0 };
        let worst = |dt: f64| {
            let (ca, cb) = a.tustin(dt);
            let (mut out, mut prev_in, mut worst) = (0.0, 0.0, 0.0_f64);
            for k in 1..=400 {
                out = ca * (1.0 + prev_in) + cb * out;
                prev_in = 1.0;
                let (t, l) = (k as f64 * dt, a.lag_rad_s);
                let exact = 1.0 - ((l * dt).exp() - 1.0) / (l * dt) * (-l * t).exp();
                worst = worst.max((out - exact).abs());
            }
            assert!((out - 1.0).abs() < 1e-12);
            worst
        };
        let (coarse, fine) = (worst(1.0 / 120.0), worst(1.0 / 480.0));
        assert!(coarse < 0.025 && fine < 0.0025 && coarse / fine > 8.0, "{coarse} {fine}");
    }
}
