//! A campaign's cases: the product of its factors, each case one lockstep run with everything it
//! needs (its script's text, its dampings, its law's file), so that a worker anywhere flies it
//! from the case alone.

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::campaign::spec::{NO_LAW, Spec, for_conf};
use crate::flex::Level;
use crate::jsbsim::scripts::gust_script;
use crate::model::AircraftModel;
use crate::reference::analysis::{AnalysisError, DampingChoice};
use crate::study::gust::{DesignGust, GustDirection, GustError};

/// What a campaign's files resolved to, by the spec's entries with `{conf}` replaced: the shell
/// reads them and checks them before planning.
pub struct Resolved<'a> {
    pub models: &'a BTreeMap<String, AircraftModel>,
    /// Script path (as the spec gives it, for one configuration) -> its text.
    pub scripts: &'a BTreeMap<String, String>,
    /// Law path (as the spec gives it, for one configuration) -> the checked file.
    pub laws: &'a BTreeMap<String, PathBuf>,
}

/// What disturbs the aircraft in a case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Gust,
    Turbulence,
    Script,
}

/// One run of the campaign.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Case {
    /// Unique in the campaign and the same for the same factors: the name of its result files.
    pub id: String,
    pub conf: String,
    pub level: String,
    /// The spec's entry ("stable", "flutter" or the list).
    pub damping: String,
    /// Its dampings (empty: the model's stable set).
    pub zeta: Vec<f64>,
    /// The spec's entry for this configuration, or "none".
    pub law: String,
    pub law_file: Option<PathBuf>,
    pub kind: Kind,
    /// The script's path as the spec gives it, or "generated" for a gust.
    pub script: String,
    pub script_text: String,
    pub seed: Option<u32>,
    pub direction: Option<GustDirection>,
    pub gradient_ft: Option<f64>,
    pub gust: Option<DesignGust>,
    /// When the disturbance starts (s): the figures are excursions from the state at this time.
    pub onset_s: f64,
    /// Where the run stops (s; None: the script's end).
    pub end_s: Option<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("`confs` has {0:?}, which was not loaded")]
    Conf(String),
    #[error("the script {0} was not read")]
    Script(String),
    #[error("the control law {0} was not checked")]
    Law(String),
    #[error("`dampings` has {value:?}: {message}")]
    DampingText { value: String, message: String },
    #[error("`dampings` has {value:?} for {conf}: {source}")]
    Damping { conf: String, value: String, source: AnalysisError },
    #[error("a gust for {conf}: {source}")]
    Gust { conf: String, source: GustError },
    #[error(
        "every case of the product pairs a control law with a level other than dynamic, and a law runs at the \
         dynamic level only: add \"dynamic\" to `levels`"
    )]
    NoCase,
}

/// The spec's cases, in the order conf, level, damping, law, disturbance (gusts by direction and
/// gradient, turbulence by seed, then the scripts). A law is flown at the dynamic level only
/// (it measures the modes): its pairs with other levels are not cases.
pub fn cases(spec: &Spec, files: &Resolved) -> Result<Vec<Case>, PlanError> {
    let mut out = Vec::new();
    for conf in &spec.confs {
        let m = files.models.get(conf).ok_or_else(|| PlanError::Conf(conf.clone()))?;
        let disturbances = disturbances(spec, m, files)?;
        for level in spec.levels() {
            for damping in &spec.dampings {
                let choice = damping
                    .parse::<DampingChoice>()
                    .map_err(|message| PlanError::DampingText { value: damping.clone(), message })?;
                let zeta = match choice {
                    DampingChoice::Stable => Vec::new(),
                    choice => choice.resolve(m).map_err(|source| PlanError::Damping {
                        conf: conf.clone(),
                        value: damping.clone(),
                        source,
                    })?,
                };
                let damping_tag = damping_tag(spec, damping);
                for law in &spec.laws {
                    let (law, law_file) = if law == NO_LAW {
                        (NO_LAW.to_string(), None)
                    } else {
                        if level != Level::Dynamic {
                            continue;
                        }
                        let path = for_conf(law, conf);
                        let file = files.laws.get(&path).ok_or_else(|| PlanError::Law(path.clone()))?;
                        (path, Some(file.clone()))
                    };
                    let law_tag = law_file.as_ref().map_or_else(
                        || "open".to_string(),
                        |f| f.file_stem().map_or("law".into(), |s| s.to_string_lossy().into_owned()),
                    );
                    for d in &disturbances {
                        out.push(Case {
                            id: format!("{conf}-{}-{damping_tag}-{law_tag}-{}", level.name(), d.tag),
                            conf: conf.clone(),
                            level: level.name().to_string(),
                            damping: damping.clone(),
                            zeta: zeta.clone(),
                            law: law.clone(),
                            law_file: law_file.clone(),
                            kind: d.kind,
                            script: d.script.clone(),
                            script_text: d.text.clone(),
                            seed: d.seed,
                            direction: d.gust.map(|g| g.direction),
                            gradient_ft: d.gust.map(|g| g.gradient_ft),
                            gust: d.gust,
                            onset_s: d.onset_s,
                            end_s: d.end_s,
                        });
                    }
                }
            }
        }
    }
    if out.is_empty() {
        return Err(PlanError::NoCase);
    }
    Ok(out)
}

/// A damping entry in a case's id: its name, or `zeta<k>` for the spec's k-th (from 1) list.
fn damping_tag(spec: &Spec, damping: &str) -> String {
    match damping {
        "stable" | "flutter" => damping.to_string(),
        _ => format!("zeta{}", spec.dampings.iter().position(|d| d == damping).map_or(0, |i| i + 1)),
    }
}

struct Disturbance {
    kind: Kind,
    tag: String,
    script: String,
    text: String,
    seed: Option<u32>,
    gust: Option<DesignGust>,
    onset_s: f64,
    end_s: Option<f64>,
}

fn disturbances(spec: &Spec, m: &AircraftModel, files: &Resolved) -> Result<Vec<Disturbance>, PlanError> {
    let mut out = Vec::new();
    if let Some(g) = &spec.gusts {
        for &direction in &g.directions {
            for &h in &g.gradients_ft {
                let gust = DesignGust::new(h, direction, g.alleviation_factor, m.flight.altitude_m, m.flight.speed_m_s)
                    .map_err(|source| PlanError::Gust { conf: m.name.clone(), source })?;
                out.push(Disturbance {
                    kind: Kind::Gust,
                    tag: format!("gust-{}-{h}ft", direction.name()),
                    script: "generated".to_string(),
                    text: gust_script(m, &gust, g.onset_s, g.onset_s + g.after_s, "`flexsim campaign`"),
                    seed: None,
                    gust: Some(gust),
                    onset_s: g.onset_s,
                    end_s: None,
                });
            }
        }
    }
    let text = |path: &str| files.scripts.get(path).cloned().ok_or_else(|| PlanError::Script(path.to_string()));
    if let Some(t) = &spec.turbulence {
        let path = for_conf(&t.script, &m.name);
        let body = text(&path)?;
        for &seed in &t.seeds {
            out.push(Disturbance {
                kind: Kind::Turbulence,
                tag: format!("turbulence-{}-seed{seed}", stem(&path)),
                script: path.clone(),
                text: body.clone(),
                seed: Some(seed),
                gust: None,
                onset_s: 0.0,
                end_s: t.duration_s,
            });
        }
    }
    if let Some(s) = &spec.scripts {
        for file in &s.files {
            let path = for_conf(file, &m.name);
            out.push(Disturbance {
                kind: Kind::Script,
                tag: format!("script-{}", stem(&path)),
                text: text(&path)?,
                script: path,
                seed: None,
                gust: None,
                onset_s: 0.0,
                end_s: s.duration_s,
            });
        }
    }
    Ok(out)
}

fn stem(path: &str) -> String {
    std::path::Path::new(path).file_stem().map_or_else(|| path.to_string(), |s| s.to_string_lossy().into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn models(names: &[&str]) -> BTreeMap<String, AircraftModel> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        names.iter().map(|n| (n.to_string(), AircraftModel::load_named(&dir, n).unwrap())).collect()
    }

    #[test]
    fn the_cases_are_the_product_of_the_factors_each_with_its_own_id() {
        let spec = Spec::parse(
            r#"
            confs = ["conf1", "conf3"]
            levels = ["rigid", "dynamic"]
            dampings = ["stable", "0.05,0.05,0.05,0.05,0.05,0.05,0.05,0.05"]
            [gusts]
            gradients_ft = [30, 350]
            directions = ["up", "lateral"]
            [turbulence]
            script = "scripts/{conf}_turbulence.xml"
            seeds = [1, 2, 3]
            "#,
        )
        .unwrap();
        let scripts: BTreeMap<String, String> = ["conf1", "conf3"]
            .iter()
            .map(|c| (format!("scripts/{c}_turbulence.xml"), format!("<runscript> {c} </runscript>")))
            .collect();
        let models = models(&["conf1", "conf3"]);
        let laws = BTreeMap::new();
        // conf3 has nine modes: its eight-damping list is refused by name.
        let e = cases(&spec, &Resolved { models: &models, scripts: &scripts, laws: &laws }).unwrap_err();
        assert!(e.to_string().contains("for conf3") && e.to_string().contains("8 dampings"), "{e}");
        let spec = Spec { confs: vec!["conf1".into(), "conf3".into()], dampings: vec!["stable".into()], ..spec };
        let c = cases(&spec, &Resolved { models: &models, scripts: &scripts, laws: &laws }).unwrap();
        // 2 confs x 2 levels x (4 gusts + 3 seeds).
        assert_eq!(c.len(), 2 * 2 * 7);
        let ids: std::collections::BTreeSet<&str> = c.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids.len(), c.len());
        assert_eq!(c[0].id, "conf1-rigid-stable-open-gust-up-30ft");
        assert_eq!(c[6].id, "conf1-rigid-stable-open-turbulence-conf1_turbulence-seed3");
        let gust = c[3].gust.unwrap();
        assert_eq!((gust.direction, gust.gradient_ft), (GustDirection::Lateral, 350.0));
        assert!(c[3].script_text.contains("atmosphere/gust-east-fps"), "{}", c[3].script_text);
        assert_eq!(c[6].script_text, "<runscript> conf1 </runscript>");
        assert_eq!((c[6].seed, c[6].onset_s, c[0].onset_s), (Some(3), 0.0, 1.0));
        assert!(c.iter().all(|c| c.zeta.is_empty() && c.law_file.is_none()));
    }

    #[test]
    fn a_law_flies_at_the_dynamic_level_only() {
        let spec = Spec::parse(
            "confs = [\"conf1\"]\nlevels = [\"rigid\", \"dynamic\"]\nlaws = [\"none\", \"laws/{conf}.json\"]\n\
             [scripts]\nfiles = [\"scripts/{conf}_cruise.xml\"]",
        )
        .unwrap();
        let scripts = BTreeMap::from([("scripts/conf1_cruise.xml".to_string(), "x".to_string())]);
        let laws = BTreeMap::from([("laws/conf1.json".to_string(), PathBuf::from("/abs/laws/conf1.json"))]);
        let models = models(&["conf1"]);
        let c = cases(&spec, &Resolved { models: &models, scripts: &scripts, laws: &laws }).unwrap();
        let ids: Vec<&str> = c.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "conf1-rigid-stable-open-script-conf1_cruise",
                "conf1-dynamic-stable-open-script-conf1_cruise",
                "conf1-dynamic-stable-conf1-script-conf1_cruise"
            ]
        );
        let rigid_only = Spec { levels: vec!["rigid".into()], laws: vec!["laws/{conf}.json".into()], ..spec };
        let e = cases(&rigid_only, &Resolved { models: &models, scripts: &scripts, laws: &laws }).unwrap_err();
        assert!(matches!(e, PlanError::NoCase), "{e}");
    }
}
