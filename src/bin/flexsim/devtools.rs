//! The developer commands: `gen-aircraft` (write the generated JSBSim files) and the
//! `rigid-forces` diagnostic the JSBSim aircraft tests compare against.

use std::path::Path;

use anyhow::{Context, Result};

use flexsim::flex::Surfaces;
use flexsim::model::AircraftModel;
use flexsim::reference::rigid::{self, RigidState};
use flexsim::study::report;

/// The `rigid-forces` state: SI units, the paper's signs.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateInput {
    v_m_s: f64,
    alpha_rad: f64,
    beta_rad: f64,
    density_kg_m3: f64,
    #[serde(default)]
    p_rad_s: f64,
    #[serde(default)]
    q_rad_s: f64,
    #[serde(default)]
    r_rad_s: f64,
    #[serde(default)]
    phi_rad: f64,
    #[serde(default)]
    theta_rad: f64,
    #[serde(default)]
    alpha_dot_rad_s: f64,
    #[serde(default)]
    beta_dot_rad_s: f64,
    #[serde(default)]
    throttle: f64,
    #[serde(default)]
    surfaces_rad: SurfacesInput,
}

#[derive(Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfacesInput {
    dei: f64,
    deo: f64,
    dasi: f64,
    daso: f64,
    daai: f64,
    daao: f64,
    drl: f64,
    dru: f64,
}

pub fn gen_aircraft(dir: &Path, out: &Path, sockets: &flexsim::jsbsim::realtime::NativeSockets) -> Result<()> {
    let confs = AircraftModel::available(dir);
    if confs.is_empty() {
        anyhow::bail!(
            "no <conf>/flex-model.toml under {}: run from the repository root or pass --aircraft-dir",
            dir.display()
        );
    }
    let actuators = flexsim::control::actuator::Actuators::load(dir)?;
    for conf in confs {
        let m = AircraftModel::load_named(dir, &conf).with_context(|| format!("loading {conf}"))?;
        let native = flexsim::jsbsim::scripts::native_scripts(&m)
            .with_context(|| format!("the coupled trim of {conf} for its real-time scripts"))?;
        let files = flexsim::jsbsim::aircraft::generate(&m, &actuators)
            .into_iter()
            .chain(flexsim::jsbsim::scripts::scripts(&m))
            .chain(flexsim::jsbsim::realtime::generate_native(&m, &actuators, sockets))
            .chain(flexsim::flightgear::aircraft_files(&m, sockets))
            .chain(native);
        for f in files {
            let path = out.join(&f.relative_path);
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
            }
            std::fs::write(&path, &f.text).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}

pub fn rigid_forces(m: &AircraftModel, s: &StateInput) -> Result<serde_json::Value> {
    let values = [
        s.v_m_s,
        s.alpha_rad,
        s.beta_rad,
        s.density_kg_m3,
        s.p_rad_s,
        s.q_rad_s,
        s.r_rad_s,
        s.phi_rad,
        s.theta_rad,
        s.alpha_dot_rad_s,
        s.beta_dot_rad_s,
        s.throttle,
    ];
    if values.iter().any(|v| !v.is_finite()) || !(s.v_m_s > 0.0 && s.density_kg_m3 > 0.0) {
        anyhow::bail!("--state-json: every value must be finite, v_m_s and density_kg_m3 > 0");
    }
    let rigid = RigidState {
        v_m_s: s.v_m_s,
        alpha_rad: s.alpha_rad,
        beta_rad: s.beta_rad,
        p_rad_s: s.p_rad_s,
        q_rad_s: s.q_rad_s,
        r_rad_s: s.r_rad_s,
        phi_rad: s.phi_rad,
        theta_rad: s.theta_rad,
        ..Default::default()
    };
    let d = &s.surfaces_rad;
    let surfaces = Surfaces::from_array([d.dei, d.deo, d.dasi, d.daso, d.daai, d.daao, d.drl, d.dru]);
    let qd_pa = 0.5 * s.density_kg_m3 * s.v_m_s * s.v_m_s;
    let aero = rigid::rigid_aero(m, &rigid, s.alpha_dot_rad_s, s.beta_dot_rad_s, &surfaces, qd_pa);
    let thrust = rigid::thrust(m, s.throttle, s.density_kg_m3);
    // JSBSim is a full 6-DOF model: thrust enters the alpha equation there.
    let derivatives = rigid::derivatives(m, &rigid, &aero, thrust.0, thrust.1, rigid::ThrustCoupling::BodyAxis);
    Ok(report::rigid_forces_json(&aero, aero.body_force_n(s.alpha_rad, s.beta_rad), thrust, &derivatives))
}
