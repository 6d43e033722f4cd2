//! What the linear model predicts for a campaign's turbulence cases: for each configuration,
//! level, damping set and script, the RMS of nz, eta and the rest over the run's window, from
//! the turbulence the script sets (docs/turbulence.md), beside which the summary sets the
//! Monte Carlo over the seeds.

use std::collections::BTreeMap;

use crate::campaign::plan::{Case, Kind};
use crate::campaign::spec::NO_LAW;
use crate::flex::Level;
use crate::model::AircraftModel;
use crate::study::turbulence::{Dryden, TurbulenceError, TurbulenceForm, predict, predict_run};

/// The property a script sets to fix the turbulence's axes (the generated ones, at 0).
const PSIW: &str = "atmosphere/psiw-rad";

/// The prediction for one group of turbulence cases (the seeds of one script at one
/// configuration, level and damping set, without a control law).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Prediction {
    pub conf: String,
    pub level: String,
    pub damping: String,
    pub script: String,
    /// The window the RMS is over: the run from its start (the filters at rest, the aircraft at
    /// trim) to its end.
    pub end_s: f64,
    pub nz_rms_g: f64,
    pub eta1_rms: f64,
    pub q_rms_rad_s: f64,
    pub alpha_rms_rad: f64,
    /// The stationary values (an infinitely long run).
    pub stationary_nz_rms_g: f64,
    pub stationary_eta1_rms: f64,
}

/// The turbulence a script sets in its `<run>` (JSBSim's Milspec or Tustin forms, with the wind
/// azimuth pinned) and the run's end; None for a script without them, which gets no prediction.
pub fn script_turbulence(text: &str) -> Option<(Dryden, f64)> {
    let doc = roxmltree::Document::parse(text).ok()?;
    let run = doc.descendants().find(|n| n.has_tag_name("run"))?;
    let dt_s: f64 = run.attribute("dt")?.trim().parse().ok()?;
    let end_s: f64 = run.attribute("end")?.trim().parse().ok()?;
    let property = |name: &str| -> Option<f64> {
        run.children()
            .filter(|n| n.has_tag_name("property") && n.text().map(str::trim) == Some(name))
            .find_map(|n| n.attribute("value")?.trim().parse().ok())
    };
    let form = match property("atmosphere/turb-type")? as i64 {
        3 => TurbulenceForm::Milspec,
        4 => TurbulenceForm::Tustin,
        _ => return None,
    };
    // The azimuth: a value the script sets, or none to rely on (docs/turbulence.md).
    let psiw_rad = doc
        .descendants()
        .filter(|n| n.has_tag_name("set") && n.attribute("name") == Some(PSIW))
        .find_map(|n| n.attribute("value")?.trim().parse().ok())?;
    let dryden = Dryden {
        form,
        windspeed_at_20ft_fps: property("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps")?,
        severity: property("atmosphere/turbulence/milspec/severity")? as u32,
        dt_s,
        psiw_rad,
    };
    Some((dryden, end_s))
}

/// One prediction per group of open-loop turbulence cases whose script [`script_turbulence`]
/// reads, in the cases' order.
pub fn predictions(
    cases: &[Case],
    models: &BTreeMap<String, AircraftModel>,
) -> Result<Vec<Prediction>, TurbulenceError> {
    let mut out: Vec<Prediction> = Vec::new();
    for c in cases.iter().filter(|c| c.kind == Kind::Turbulence && c.law == NO_LAW) {
        let seen =
            |p: &Prediction| (&p.conf, &p.level, &p.damping, &p.script) == (&c.conf, &c.level, &c.damping, &c.script);
        if out.iter().any(seen) {
            continue;
        }
        let (Some((dryden, script_end_s)), Some(m)) = (script_turbulence(&c.script_text), models.get(&c.conf)) else {
            continue;
        };
        let level = crate::campaign::spec::level(&c.level).unwrap_or(Level::Dynamic);
        let zeta = if c.zeta.is_empty() { m.damping_stable.clone() } else { c.zeta.clone() };
        let end_s = c.end_s.map_or(script_end_s, |e| e.min(script_end_s));
        let run = predict_run(m, zeta.clone(), level, &dryden, 0.0, end_s)?;
        let stationary = predict(m, zeta, level, &dryden)?;
        out.push(Prediction {
            conf: c.conf.clone(),
            level: c.level.clone(),
            damping: c.damping.clone(),
            script: c.script.clone(),
            end_s,
            nz_rms_g: run.nz_g,
            eta1_rms: run.eta.first().copied().unwrap_or(0.0),
            q_rms_rad_s: run.q_rad_s,
            alpha_rms_rad: run.alpha_rad,
            stationary_nz_rms_g: stationary.nz_rms_g,
            stationary_eta1_rms: stationary.eta_rms.first().copied().unwrap_or(0.0),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_generated_turbulence_script_is_read_and_a_script_without_a_pinned_azimuth_is_not() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(root.join("scripts/conf1_turbulence.xml")).unwrap();
        let (d, end_s) = script_turbulence(&text).unwrap();
        assert_eq!(
            (d.form, d.windspeed_at_20ft_fps, d.severity, d.psiw_rad, end_s),
            (TurbulenceForm::Milspec, 50.0, 4, 0.0, 60.0)
        );
        assert_eq!(d.dt_s, 1.0 / 120.0);
        let unpinned = text.replace(PSIW, "atmosphere/other");
        assert!(script_turbulence(&unpinned).is_none());
        let doublet = std::fs::read_to_string(root.join("scripts/conf1_elevator_doublet.xml")).unwrap();
        assert!(script_turbulence(&doublet).is_none());
    }
}
