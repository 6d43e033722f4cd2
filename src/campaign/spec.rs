//! The campaign file (TOML, docs/campaigns.md): the factors whose product is the set of cases,
//! checked entry by entry before any case runs.

use std::collections::BTreeSet;

use crate::flex::Level;
use crate::reference::analysis::DampingChoice;
use crate::study::gust::{GRADIENT_MAX_FT, GRADIENT_MIN_FT, GustDirection};

/// What stands for the configuration in a script or law path (`scripts/{conf}_turbulence.xml`).
pub const CONF_PLACEHOLDER: &str = "{conf}";

/// A law entry that means "no control law".
pub const NO_LAW: &str = "none";

/// The campaign file as written.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// What the campaign is, for the summary's title.
    #[serde(default)]
    pub title: String,
    pub confs: Vec<String>,
    /// "rigid", "quasi-static", "dynamic".
    pub levels: Vec<String>,
    /// "stable", "flutter" or a comma-separated list of modal dampings (default: stable).
    #[serde(default = "stable")]
    pub dampings: Vec<String>,
    /// Control law files (`flexsim control design`), `{conf}` standing for the configuration, or
    /// "none" (the default: no law).
    #[serde(default = "no_law")]
    pub laws: Vec<String>,
    /// Keep every case's full time history (histories/<case>.parquet); turbulence cases keep
    /// nz and eta1 in any case, for the exceedance curves.
    #[serde(default)]
    pub histories: bool,
    pub gusts: Option<Gusts>,
    pub turbulence: Option<Turbulence>,
    pub scripts: Option<Scripts>,
}

fn stable() -> Vec<String> {
    vec!["stable".to_string()]
}

fn no_law() -> Vec<String> {
    vec![NO_LAW.to_string()]
}

/// Discrete gusts of CS 25.341(a), each flown hands-off from the coupled trim.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gusts {
    pub gradients_ft: Vec<f64>,
    pub directions: Vec<GustDirection>,
    /// F_g (default 1: the paper gives no MLW, MZFW or Zmo for the rule's value).
    #[serde(default = "one")]
    pub alleviation_factor: f64,
    /// When the gust's edge reaches the aircraft (s after the trim; default 1).
    #[serde(default = "one")]
    pub onset_s: f64,
    /// How long each run goes on after the onset (s; default 5).
    #[serde(default = "five")]
    pub after_s: f64,
}

fn one() -> f64 {
    1.0
}

fn five() -> f64 {
    5.0
}

/// A turbulence script flown with each seed (JSBSim's simulation/randomseed).
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Turbulence {
    pub script: String,
    pub seeds: Vec<u32>,
    /// Stop each run after this long (s; default: the script's end).
    pub duration_s: Option<f64>,
}

/// Any scripts, flown as they are.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scripts {
    pub files: Vec<String>,
    /// Stop each run after this long (s; default: the script's end).
    pub duration_s: Option<f64>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpecError {
    #[error("{0}: fix that entry (docs/campaigns.md lists every entry of a campaign file)")]
    Toml(String),
    #[error("`{0}` is empty, so the product of the factors has no case: give it at least one value")]
    Empty(&'static str),
    #[error("the campaign names no disturbance, so it has no case: add a [gusts], [turbulence] or [scripts] table")]
    NoDisturbance,
    #[error("`{entry}` lists {value:?} twice: every case would be flown twice; list it once")]
    Duplicate { entry: &'static str, value: String },
    #[error("`levels` has {0:?}: the levels are rigid, quasi-static and dynamic")]
    Level(String),
    #[error("`dampings` has {value:?}: {message}")]
    Damping { value: String, message: String },
    #[error(
        "`gusts.gradients_ft` has {0} ft: CS 25.341(a) covers gradients from {GRADIENT_MIN_FT} to {GRADIENT_MAX_FT} ft"
    )]
    Gradient(f64),
    #[error("`gusts.alleviation_factor` = {0}: F_g is in (0, 1] (1 by default, the conservative value)")]
    AlleviationFactor(f64),
    #[error("`{entry}` = {value} s: give a time of 0 s or more (an onset) or more than 0 s (a duration)")]
    Time { entry: &'static str, value: f64 },
    #[error(
        "`{entry}` has {value:?}: a path, with {CONF_PLACEHOLDER} where the configuration's name goes if it differs"
    )]
    Path { entry: &'static str, value: String },
}

impl Spec {
    /// Reads and checks a campaign file's text.
    pub fn parse(text: &str) -> Result<Spec, SpecError> {
        let spec: Spec = toml::from_str(text).map_err(|e| SpecError::Toml(e.to_string().trim().to_string()))?;
        spec.check()?;
        Ok(spec)
    }

    /// The levels, in the file's order.
    pub fn levels(&self) -> Vec<Level> {
        self.levels.iter().filter_map(|l| level(l)).collect()
    }

    fn check(&self) -> Result<(), SpecError> {
        non_empty("confs", &self.confs)?;
        non_empty("levels", &self.levels)?;
        non_empty("dampings", &self.dampings)?;
        non_empty("laws", &self.laws)?;
        if let Some(l) = self.levels.iter().find(|l| level(l).is_none()) {
            return Err(SpecError::Level(l.clone()));
        }
        for d in &self.dampings {
            d.parse::<DampingChoice>().map_err(|message| SpecError::Damping { value: d.clone(), message })?;
        }
        for law in self.laws.iter().filter(|l| l.as_str() != NO_LAW) {
            path("laws", law)?;
        }
        if self.gusts.is_none() && self.turbulence.is_none() && self.scripts.is_none() {
            return Err(SpecError::NoDisturbance);
        }
        if let Some(g) = &self.gusts {
            non_empty("gusts.gradients_ft", &g.gradients_ft)?;
            non_empty("gusts.directions", &g.directions)?;
            if let Some(&h) = g.gradients_ft.iter().find(|h| !(GRADIENT_MIN_FT..=GRADIENT_MAX_FT).contains(*h)) {
                return Err(SpecError::Gradient(h));
            }
            if !(g.alleviation_factor > 0.0 && g.alleviation_factor <= 1.0) {
                return Err(SpecError::AlleviationFactor(g.alleviation_factor));
            }
            if !(g.onset_s.is_finite() && g.onset_s >= 0.0) {
                return Err(SpecError::Time { entry: "gusts.onset_s", value: g.onset_s });
            }
            if !(g.after_s.is_finite() && g.after_s > 0.0) {
                return Err(SpecError::Time { entry: "gusts.after_s", value: g.after_s });
            }
            unique("gusts.gradients_ft", g.gradients_ft.iter().map(|h| h.to_string()))?;
            unique("gusts.directions", g.directions.iter().map(|d| d.name().to_string()))?;
        }
        if let Some(t) = &self.turbulence {
            non_empty("turbulence.seeds", &t.seeds)?;
            path("turbulence.script", &t.script)?;
            unique("turbulence.seeds", t.seeds.iter().map(u32::to_string))?;
            duration("turbulence.duration_s", t.duration_s)?;
        }
        if let Some(s) = &self.scripts {
            non_empty("scripts.files", &s.files)?;
            for f in &s.files {
                path("scripts.files", f)?;
            }
            unique("scripts.files", s.files.iter().cloned())?;
            duration("scripts.duration_s", s.duration_s)?;
        }
        unique("confs", self.confs.iter().cloned())?;
        unique("levels", self.levels.iter().cloned())?;
        unique("dampings", self.dampings.iter().cloned())?;
        unique("laws", self.laws.iter().cloned())
    }
}

/// A level by its name.
pub fn level(name: &str) -> Option<Level> {
    [Level::Rigid, Level::QuasiStatic, Level::Dynamic].into_iter().find(|l| l.name() == name)
}

/// `path` with the configuration's name in place of [`CONF_PLACEHOLDER`].
pub fn for_conf(path: &str, conf: &str) -> String {
    path.replace(CONF_PLACEHOLDER, conf)
}

fn non_empty<T>(entry: &'static str, values: &[T]) -> Result<(), SpecError> {
    if values.is_empty() { Err(SpecError::Empty(entry)) } else { Ok(()) }
}

fn unique(entry: &'static str, values: impl Iterator<Item = String>) -> Result<(), SpecError> {
    let mut seen = BTreeSet::new();
    for v in values {
        if !seen.insert(v.clone()) {
            return Err(SpecError::Duplicate { entry, value: v });
        }
    }
    Ok(())
}

fn duration(entry: &'static str, value: Option<f64>) -> Result<(), SpecError> {
    match value {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(SpecError::Time { entry, value: v }),
        _ => Ok(()),
    }
}

fn path(entry: &'static str, value: &str) -> Result<(), SpecError> {
    if value.trim().is_empty() || value.contains('\0') {
        return Err(SpecError::Path { entry, value: value.to_string() });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GUSTS: &str = r#"
        confs = ["conf1", "conf3"]
        levels = ["rigid", "dynamic"]
        [gusts]
        gradients_ft = [30, 350]
        directions = ["up", "lateral"]
    "#;

    #[test]
    fn a_gust_campaign_reads_with_its_defaults() {
        let s = Spec::parse(GUSTS).unwrap();
        assert_eq!(s.levels(), vec![Level::Rigid, Level::Dynamic]);
        assert_eq!(
            (s.dampings.as_slice(), s.laws.as_slice()),
            (&["stable".to_string()][..], &[NO_LAW.to_string()][..])
        );
        let g = s.gusts.unwrap();
        assert_eq!((g.alleviation_factor, g.onset_s, g.after_s), (1.0, 1.0, 5.0));
        assert_eq!(g.directions, vec![GustDirection::Up, GustDirection::Lateral]);
    }

    fn error(text: &str) -> String {
        Spec::parse(text).unwrap_err().to_string()
    }

    #[test]
    fn every_bad_entry_is_named_with_its_fix() {
        let unknown = error(&format!("{GUSTS}\nseed = 3"));
        assert!(unknown.contains("unknown field `seed`") && unknown.contains("fix that entry"), "{unknown}");
        let unknown_in_table = error(&GUSTS.replace("[gusts]", "[gusts]\ngradient = 3"));
        assert!(unknown_in_table.contains("unknown field `gradient`"), "{unknown_in_table}");
        assert!(error(&GUSTS.replace("[\"rigid\", \"dynamic\"]", "[]")).contains("`levels` is empty"));
        assert!(error(&GUSTS.replace("[30, 350]", "[]")).contains("`gusts.gradients_ft` is empty"));
        assert!(
            error(&GUSTS.replace("[30, 350]", "[30, 400]"))
                .contains("400 ft: CS 25.341(a) covers gradients from 30 to 350")
        );
        assert!(error(&GUSTS.replace("[30, 350]", "[29.5]")).contains("29.5 ft"));
        assert!(error(&GUSTS.replace("\"lateral\"", "\"sideways\"")).contains("unknown variant `sideways`"));
        assert!(error(&GUSTS.replace("\"rigid\"", "\"stiff\"")).contains("`levels` has \"stiff\""));
        assert!(error(&GUSTS.replace("[30, 350]", "[30, 30]")).contains("lists \"30\" twice"));
        let no_case = error("confs = [\"conf1\"]\nlevels = [\"rigid\"]");
        assert!(no_case.contains("names no disturbance"), "{no_case}");
        let damping = error(&format!("dampings = [\"0.02,x\"]\n{GUSTS}"));
        assert!(damping.contains("`dampings` has \"0.02,x\"") && damping.contains("not a number"), "{damping}");
        let f_g = error(&GUSTS.replace("[gusts]", "[gusts]\nalleviation_factor = 1.5"));
        assert!(f_g.contains("F_g is in (0, 1]"), "{f_g}");
        assert!(error(&GUSTS.replace("[gusts]", "[gusts]\nafter_s = 0")).contains("`gusts.after_s` = 0 s"));
        let seeds = error("confs = [\"conf1\"]\nlevels = [\"rigid\"]\n[turbulence]\nscript = \"s.xml\"\nseeds = []");
        assert!(seeds.contains("`turbulence.seeds` is empty"), "{seeds}");
        let short = error("confs = [\"conf1\"]\nlevels = [\"rigid\"]\n[scripts]\nfiles = [\"s.xml\"]\nduration_s = -1");
        assert!(short.contains("`scripts.duration_s` = -1 s"), "{short}");
        assert!(error("confs = \"conf1\"").contains("invalid type"));
    }

    #[test]
    fn a_path_takes_the_configuration_s_name() {
        assert_eq!(for_conf("scripts/{conf}_turbulence.xml", "conf2"), "scripts/conf2_turbulence.xml");
        assert_eq!(for_conf("laws/mine.json", "conf2"), "laws/mine.json");
    }
}
