//! The paper's data for one configuration: read from `aircraft/<conf>/flex-model.toml` into a
//! serde mirror of the file ([`raw`]), then validated once into [`AircraftModel`], whose
//! matrices every other module uses without re-checking.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use serde::Deserialize;

/// Columns of the rigid derivatives: Table 4 `[0, alpha, alpha_dot, beta, beta_dot, p, q, r]`
/// followed by Table 5 `[dei, deo, dasi, daso, daai, daao, drl, dru]`.
pub const RIGID_COLUMNS: [&str; 16] = [
    "0",
    "alpha",
    "alpha_dot",
    "beta",
    "beta_dot",
    "p",
    "q",
    "r",
    "dei",
    "deo",
    "dasi",
    "daso",
    "daai",
    "daao",
    "drl",
    "dru",
];
/// Rows of the rigid derivatives (Tables 4 and 5).
pub const RIGID_ROWS: [&str; 6] = ["CL", "CD", "CY", "Cl", "Cm", "Cn"];
/// Columns of the generalized forces versus rigid variables (Tables 14, 17, 20).
pub const GENFORCE_COLUMNS: [&str; 14] =
    ["0", "alpha", "beta", "p", "q", "r", "daai", "daao", "dei", "deo", "drl", "dru", "dasi", "daso"];
/// The five flexible variables of Tables 13-21, in the printed sub-table order.
pub const FLEX_VARIABLES: [&str; 5] = ["eta", "eta_dot", "eta_ddot", "lag1", "lag2"];
/// Rows of the incremental-load tables (13, 16, 19): lift, side force, rolling, pitching and
/// yawing moment.
pub const LOAD_ROWS: [&str; 5] = ["dL", "dY", "dRoll", "dM", "dN"];
/// The eight control surfaces, in the order of Table 5.
pub const SURFACES: [&str; 8] = ["dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"];

/// Index of each flexible variable in [`FLEX_VARIABLES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlexVar {
    Eta = 0,
    EtaDot = 1,
    EtaDdot = 2,
    Lag1 = 3,
    Lag2 = 4,
}

/// Rigid-derivative rows (the index into [`RIGID_ROWS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coef {
    CL = 0,
    CD = 1,
    CY = 2,
    Cl = 3,
    Cm = 4,
    Cn = 5,
}

/// What can go wrong reading a data file; every message names the file and the entry.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("unknown configuration {name:?}: expected conf1, conf2 or conf3 (found in {}: \
        {})", dir.display(), if known.is_empty() { "none".to_string() } else { known.join(", ") })]
    UnknownConfiguration { name: String, dir: PathBuf, known: Vec<String> },
    #[error("aircraft folder {} does not exist: run from the repository root or pass --aircraft-dir", dir.display())]
    NoAircraftDir { dir: PathBuf },
    #[error("cannot read {}: {source}; run from the repository root or pass --aircraft-dir", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: not valid flexsim data: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("{}: {table}: {entry}: {problem}", path.display())]
    Invalid { path: PathBuf, table: String, entry: String, problem: String },
}

/// The serde mirror of `flex-model.toml`: exactly the file's layout, nothing checked yet.
pub mod raw {
    use super::*;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct File {
        pub name: String,
        pub n_modes: usize,
        pub flight_condition: FlightCondition,
        pub geometry: Geometry,
        pub mass: Mass,
        pub propulsion: Propulsion,
        pub control_surfaces: ControlSurfaces,
        pub rigid: Table,
        pub modes: Modes,
        pub damping: Damping,
        pub loads: BTreeMap<String, BTreeMap<String, Vec<f64>>>,
        pub genforce_rigid: Table,
        pub genforce_flex: BTreeMap<String, BTreeMap<String, Vec<f64>>>,
        pub paper: Paper,
    }

    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct FlightCondition {
        pub altitude_m: f64,
        pub speed_m_s: f64,
        pub mach: f64,
        pub lag_roots: Vec<f64>,
    }

    /// Table 1 (and the Table 3 profiles).
    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct Geometry {
        pub length_m: f64,
        pub fuselage_radius_m: f64,
        pub sw_m2: f64,
        pub wing_aspect_ratio: f64,
        pub bw_m: f64,
        pub cw_m: f64,
        pub wing_sweep_c4_deg: f64,
        pub wing_taper_ratio: f64,
        pub wing_dihedral_deg: f64,
        pub wing_incidence_deg: f64,
        pub wing_root_c4_z_m: f64,
        pub sh_m2: f64,
        pub ht_aspect_ratio: f64,
        pub bh_m: f64,
        pub ch_m: f64,
        pub ht_sweep_c4_deg: f64,
        pub ht_taper_ratio: f64,
        pub ht_arm_m: f64,
        pub ht_dihedral_deg: f64,
        pub ht_incidence_deg: f64,
        pub ht_root_c4_z_m: f64,
        pub sv_m2: f64,
        pub vt_aspect_ratio: f64,
        pub bv_m: f64,
        pub cv_m: f64,
        pub vt_sweep_c4_deg: f64,
        pub vt_taper_ratio: f64,
        pub vt_arm_m: f64,
        pub wing_profile: String,
        pub ht_profile: String,
        pub vt_profile: String,
    }

    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct Mass {
        pub mass_kg: f64,
        pub ixx_kg_m2: f64,
        pub iyy_kg_m2: f64,
        pub izz_kg_m2: f64,
        pub ixz_kg_m2: f64,
        pub xcg_m: f64,
        pub zcg_m: f64,
    }

    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct Propulsion {
        pub max_thrust_n: f64,
        pub rho_ref_kg_m3: f64,
        pub density_exponent: f64,
        pub thrust_line_z_m: f64,
    }

    /// Table 2: the control surfaces' spans, the same for the three variants. Each pair of
    /// surfaces (inboard and outboard aileron, inboard and outboard elevator, lower and upper
    /// rudder) sits side by side, the outer one `*_tip_gap_m` from the tip.
    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct ControlSurfaces {
        pub aileron_tip_gap_m: f64,
        pub aileron_span_ratio: f64,
        pub inboard_aileron_ratio: f64,
        pub outboard_aileron_ratio: f64,
        pub elevator_tip_gap_m: f64,
        pub elevator_span_ratio: f64,
        pub inboard_elevator_ratio: f64,
        pub outboard_elevator_ratio: f64,
        pub rudder_tip_gap_m: f64,
        pub rudder_span_ratio: f64,
        pub lower_rudder_ratio: f64,
        pub upper_rudder_ratio: f64,
    }

    /// A table with named columns and named rows (`columns = [...]`, then `ROW = [...]`).
    #[derive(Debug, Deserialize)]
    pub struct Table {
        pub columns: Vec<String>,
        #[serde(flatten)]
        pub rows: BTreeMap<String, Vec<f64>>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Modes {
        pub omega_rad_s: Vec<f64>,
        pub mu_kg_m2: Vec<f64>,
        #[serde(rename = "type")]
        pub kind: Vec<String>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Damping {
        pub stable: Vec<f64>,
        pub flutter: Option<Vec<f64>>,
    }

    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    /// A level-flight trim in the layout of Table 10 (also what `flexsim trim --json` prints).
    pub struct TrimValues {
        pub alpha_deg: f64,
        pub theta_deg: f64,
        pub throttle: f64,
        pub dei_deg: f64,
        pub deo_deg: f64,
        pub eta: Vec<f64>,
    }

    #[derive(Debug, Clone, Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    pub struct Pole {
        pub label: String,
        pub re: f64,
        pub im: f64,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct PoleList {
        pub poles: Vec<Pole>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Paper {
        pub trim: TrimValues,
        pub poles_stable: PoleList,
        pub poles_flutter: Option<PoleList>,
    }
}

pub use raw::{ControlSurfaces, FlightCondition, Geometry, Mass, Pole, Propulsion, TrimValues};

/// A NACA 4-digit profile (Table 3), `NACA MPTT`: maximum camber M % of the chord at P tenths of
/// the chord, thickness TT % of the chord.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Naca4 {
    /// Maximum camber, a fraction of the chord (M / 100).
    pub max_camber: f64,
    /// Where the maximum camber is, a fraction of the chord (P / 10); 0 when there is no camber.
    pub camber_position: f64,
    /// Maximum thickness, a fraction of the chord (TT / 100).
    pub thickness: f64,
}

impl Naca4 {
    /// Reads `NACA MPTT` (the prefix in any case, a space or a hyphen or nothing before the four
    /// digits). Refuses anything else, a cambered profile with P = 0 and a zero thickness.
    pub fn parse(designation: &str) -> Result<Naca4, String> {
        let refuse =
            |why: &str| Err(format!("{designation:?} {why}; expected a NACA 4-digit profile such as \"NACA 2412\""));
        let s = designation.trim();
        let digits = match s.get(..4) {
            Some(prefix) if prefix.eq_ignore_ascii_case("naca") => s[4..].trim_start_matches([' ', '-']),
            _ => return refuse("does not start with NACA"),
        };
        let d: Vec<u32> = digits.chars().filter_map(|c| c.to_digit(10)).collect();
        if d.len() != 4 || digits.len() != 4 {
            return refuse("does not end in exactly four digits");
        }
        let (m, p, tt) = (d[0], d[1], 10 * d[2] + d[3]);
        if m > 0 && p == 0 {
            return refuse("has camber but no camber position (P = 0)");
        }
        if tt == 0 {
            return refuse("has zero thickness");
        }
        Ok(Naca4 {
            max_camber: f64::from(m) / 100.0,
            camber_position: if m == 0 { 0.0 } else { f64::from(p) / 10.0 },
            thickness: f64::from(tt) / 100.0,
        })
    }
}

/// The Table 3 profiles, read from [`Geometry`]'s `*_profile` strings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Profiles {
    pub wing: Naca4,
    pub ht: Naca4,
    pub vt: Naca4,
}

/// One flexible mode of Table 9.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Mode {
    pub omega_rad_s: f64,
    pub mu_kg_m2: f64,
    pub symmetric: bool,
}

/// The paper's own results, which the tests compare against.
#[derive(Debug, Clone)]
pub struct PaperResults {
    pub trim: TrimValues,
    pub poles_stable: Vec<Pole>,
    pub poles_flutter: Option<Vec<Pole>>,
}

/// One configuration, validated: every matrix has its documented shape, and the symmetric /
/// anti-symmetric zero pattern holds.
#[derive(Debug, Clone)]
pub struct AircraftModel {
    pub name: String,
    pub source: PathBuf,
    pub flight: FlightCondition,
    pub geometry: Geometry,
    /// Table 3, the profiles of [`Geometry`] parsed.
    pub profiles: Profiles,
    /// Table 2.
    pub control_surfaces: ControlSurfaces,
    pub mass: Mass,
    pub propulsion: Propulsion,
    /// 6 x 16: rows [`RIGID_ROWS`], columns [`RIGID_COLUMNS`].
    pub rigid: DMatrix<f64>,
    pub modes: Vec<Mode>,
    /// Section IV dampings with all flexible modes stable.
    pub damping_stable: Vec<f64>,
    /// Section IV flutter dampings (conf1 only).
    pub damping_flutter: Option<Vec<f64>>,
    /// Tables 13/16/19: for each of [`FLEX_VARIABLES`], 5 x nm (rows [`LOAD_ROWS`]).
    pub loads: [DMatrix<f64>; 5],
    /// Tables 14/17/20: nm x 14 (columns [`GENFORCE_COLUMNS`]).
    pub genforce_rigid: DMatrix<f64>,
    /// Tables 15/18/21: for each of [`FLEX_VARIABLES`], nm x nm (row j: force of mode j).
    pub genforce_flex: [DMatrix<f64>; 5],
    pub paper: PaperResults,
}

impl AircraftModel {
    pub fn n_modes(&self) -> usize {
        self.modes.len()
    }

    /// Loads `aircraft/<name>/flex-model.toml` under `aircraft_dir`.
    pub fn load_named(aircraft_dir: &Path, name: &str) -> Result<Self, ModelError> {
        if !aircraft_dir.is_dir() {
            return Err(ModelError::NoAircraftDir { dir: aircraft_dir.to_path_buf() });
        }
        let valid = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        let path = aircraft_dir.join(name).join("flex-model.toml");
        if !valid || !path.exists() {
            return Err(ModelError::UnknownConfiguration {
                name: name.to_string(),
                dir: aircraft_dir.to_path_buf(),
                known: Self::available(aircraft_dir),
            });
        }
        Self::load(&path)
    }

    /// The configurations found under `aircraft_dir`, sorted.
    pub fn available(aircraft_dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(aircraft_dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.path().join("flex-model.toml").is_file())
            .filter_map(|e| e.file_name().into_string().ok())
            .collect();
        names.sort();
        names
    }

    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.to_path_buf(), source })?;
        Self::parse(&text, path)
    }

    /// Parses and validates the text of a data file; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ModelError> {
        let file: raw::File =
            toml::from_str(text).map_err(|e| ModelError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        Validator { path }.model(file)
    }
}

struct Validator<'a> {
    path: &'a Path,
}

impl Validator<'_> {
    fn err(&self, table: &str, entry: impl Into<String>, problem: impl Into<String>) -> ModelError {
        ModelError::Invalid {
            path: self.path.to_path_buf(),
            table: table.to_string(),
            entry: entry.into(),
            problem: problem.into(),
        }
    }

    fn model(&self, f: raw::File) -> Result<AircraftModel, ModelError> {
        let nm = f.n_modes;
        if nm != 8 && nm != 9 {
            return Err(self.err("n_modes", "n_modes", format!("{nm} modes; the paper has 8 or 9")));
        }
        self.finite_all(&f)?;
        let modes = self.modes(&f.modes, nm)?;
        let fc = &f.flight_condition;
        if fc.speed_m_s <= 0.0 {
            return Err(self.err("flight_condition", "speed_m_s", "must be > 0"));
        }
        if fc.lag_roots.len() != 2 || fc.lag_roots.iter().any(|b| *b <= 0.0) {
            return Err(self.err("flight_condition", "lag_roots", "must be two positive numbers"));
        }
        let profiles = self.geometry(&f.geometry)?;
        self.control_surfaces(&f.control_surfaces)?;
        let m = &f.mass;
        self.positive(
            "mass",
            &[
                ("mass_kg", m.mass_kg),
                ("ixx_kg_m2", m.ixx_kg_m2),
                ("iyy_kg_m2", m.iyy_kg_m2),
                ("izz_kg_m2", m.izz_kg_m2),
            ],
        )?;
        if m.ixx_kg_m2 * m.izz_kg_m2 <= m.ixz_kg_m2 * m.ixz_kg_m2 {
            return Err(self.err("mass", "ixz_kg_m2", "Ixx Izz - Ixz^2 must be > 0"));
        }
        self.positive(
            "propulsion",
            &[("max_thrust_n", f.propulsion.max_thrust_n), ("rho_ref_kg_m3", f.propulsion.rho_ref_kg_m3)],
        )?;

        let rigid = self.table("rigid", &f.rigid, &RIGID_COLUMNS, &RIGID_ROWS.map(String::from))?;
        let rows: Vec<String> = (1..=nm).map(|i| format!("Q{i}")).collect();
        let genforce_rigid = self.table("genforce_rigid", &f.genforce_rigid, &GENFORCE_COLUMNS, &rows)?;
        let loads = self.subtables("loads", &f.loads, &LOAD_ROWS.map(String::from), nm)?;
        let genforce_flex = self.subtables("genforce_flex", &f.genforce_flex, &rows, nm)?;

        self.check_patterns(&modes, &rigid, &loads, &genforce_rigid, &genforce_flex)?;
        let damping_stable = self.damping("damping.stable", f.damping.stable, nm)?;
        let damping_flutter = f.damping.flutter.map(|d| self.damping("damping.flutter", d, nm)).transpose()?;
        if f.paper.trim.eta.len() != nm {
            return Err(self.err("paper.trim", "eta", format!("{} values for {nm} modes", f.paper.trim.eta.len())));
        }
        Ok(AircraftModel {
            name: f.name,
            source: self.path.to_path_buf(),
            flight: f.flight_condition,
            geometry: f.geometry,
            profiles,
            control_surfaces: f.control_surfaces,
            mass: f.mass,
            propulsion: f.propulsion,
            rigid,
            modes,
            damping_stable,
            damping_flutter,
            loads,
            genforce_rigid,
            genforce_flex,
            paper: PaperResults {
                trim: f.paper.trim,
                poles_stable: f.paper.poles_stable.poles,
                poles_flutter: f.paper.poles_flutter.map(|p| p.poles),
            },
        })
    }

    fn finite_all(&self, f: &raw::File) -> Result<(), ModelError> {
        let tables = [("loads", &f.loads), ("genforce_flex", &f.genforce_flex)];
        for (name, t) in tables {
            for (sub, rows) in t {
                for (row, vals) in rows {
                    if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
                        return Err(self.err(
                            &format!("{name}.{sub}"),
                            format!("{row}[{}]", i + 1),
                            "not a finite number",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Table 1's lengths, areas and taper ratios positive, its angles finite, Table 3's profiles
    /// NACA 4-digit.
    fn geometry(&self, g: &Geometry) -> Result<Profiles, ModelError> {
        self.positive(
            "geometry",
            &[
                ("length_m", g.length_m),
                ("fuselage_radius_m", g.fuselage_radius_m),
                ("sw_m2", g.sw_m2),
                ("bw_m", g.bw_m),
                ("cw_m", g.cw_m),
                ("wing_taper_ratio", g.wing_taper_ratio),
                ("sh_m2", g.sh_m2),
                ("bh_m", g.bh_m),
                ("ch_m", g.ch_m),
                ("ht_taper_ratio", g.ht_taper_ratio),
                ("sv_m2", g.sv_m2),
                ("bv_m", g.bv_m),
                ("cv_m", g.cv_m),
                ("vt_taper_ratio", g.vt_taper_ratio),
            ],
        )?;
        let angles = [
            ("wing_sweep_c4_deg", g.wing_sweep_c4_deg),
            ("wing_dihedral_deg", g.wing_dihedral_deg),
            ("wing_incidence_deg", g.wing_incidence_deg),
            ("ht_sweep_c4_deg", g.ht_sweep_c4_deg),
            ("ht_dihedral_deg", g.ht_dihedral_deg),
            ("ht_incidence_deg", g.ht_incidence_deg),
            ("vt_sweep_c4_deg", g.vt_sweep_c4_deg),
        ];
        for (name, v) in angles {
            if !(v.is_finite() && v.abs() < 80.0) {
                return Err(self.err("geometry", name, format!("{v} must be a finite angle below 80 degrees")));
            }
        }
        for (name, v) in [
            ("wing_root_c4_z_m", g.wing_root_c4_z_m),
            ("ht_arm_m", g.ht_arm_m),
            ("ht_root_c4_z_m", g.ht_root_c4_z_m),
            ("vt_arm_m", g.vt_arm_m),
        ] {
            if !v.is_finite() {
                return Err(self.err("geometry", name, format!("{v} is not a finite number")));
            }
        }
        let profile = |name: &str, s: &str| Naca4::parse(s).map_err(|problem| self.err("geometry", name, problem));
        Ok(Profiles {
            wing: profile("wing_profile", &g.wing_profile)?,
            ht: profile("ht_profile", &g.ht_profile)?,
            vt: profile("vt_profile", &g.vt_profile)?,
        })
    }

    /// Table 2: span ratios in (0, 1], each pair summing to 1, gaps at least 0.
    fn control_surfaces(&self, c: &ControlSurfaces) -> Result<(), ModelError> {
        let table = "control_surfaces";
        for (name, v) in [
            ("aileron_tip_gap_m", c.aileron_tip_gap_m),
            ("elevator_tip_gap_m", c.elevator_tip_gap_m),
            ("rudder_tip_gap_m", c.rudder_tip_gap_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.err(table, name, format!("{v} must be >= 0")));
            }
        }
        for (name, v) in [
            ("aileron_span_ratio", c.aileron_span_ratio),
            ("inboard_aileron_ratio", c.inboard_aileron_ratio),
            ("outboard_aileron_ratio", c.outboard_aileron_ratio),
            ("elevator_span_ratio", c.elevator_span_ratio),
            ("inboard_elevator_ratio", c.inboard_elevator_ratio),
            ("outboard_elevator_ratio", c.outboard_elevator_ratio),
            ("rudder_span_ratio", c.rudder_span_ratio),
            ("lower_rudder_ratio", c.lower_rudder_ratio),
            ("upper_rudder_ratio", c.upper_rudder_ratio),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(self.err(table, name, format!("{v} must be in (0, 1]")));
            }
        }
        for (a, b, x, y) in [
            ("inboard_aileron_ratio", "outboard_aileron_ratio", c.inboard_aileron_ratio, c.outboard_aileron_ratio),
            ("inboard_elevator_ratio", "outboard_elevator_ratio", c.inboard_elevator_ratio, c.outboard_elevator_ratio),
            ("lower_rudder_ratio", "upper_rudder_ratio", c.lower_rudder_ratio, c.upper_rudder_ratio),
        ] {
            if (x + y - 1.0).abs() > 1e-9 {
                return Err(self.err(table, format!("{a} + {b}"), format!("{x} + {y} must be 1")));
            }
        }
        Ok(())
    }

    fn positive(&self, table: &str, entries: &[(&str, f64)]) -> Result<(), ModelError> {
        for (name, v) in entries {
            if !(v.is_finite() && *v > 0.0) {
                return Err(self.err(table, *name, format!("{v} must be > 0")));
            }
        }
        Ok(())
    }

    fn modes(&self, m: &raw::Modes, nm: usize) -> Result<Vec<Mode>, ModelError> {
        for (key, len) in [("omega_rad_s", m.omega_rad_s.len()), ("mu_kg_m2", m.mu_kg_m2.len()), ("type", m.kind.len())]
        {
            if len != nm {
                return Err(self.err("modes", key, format!("{len} values for {nm} modes")));
            }
        }
        (0..nm)
            .map(|i| {
                let (omega, mu) = (m.omega_rad_s[i], m.mu_kg_m2[i]);
                if !(omega.is_finite() && omega > 0.0) {
                    return Err(self.err(
                        "modes",
                        format!("mode {}: omega_rad_s", i + 1),
                        format!("{omega} rad/s must be > 0"),
                    ));
                }
                if !(mu.is_finite() && mu > 0.0) {
                    return Err(self.err(
                        "modes",
                        format!("mode {}: mu_kg_m2", i + 1),
                        format!("{mu} kg m^2 must be > 0"),
                    ));
                }
                let symmetric = match m.kind[i].as_str() {
                    "S" => true,
                    "A" => false,
                    other => {
                        return Err(self.err(
                            "modes",
                            format!("mode {}: type", i + 1),
                            format!("{other:?} must be \"S\" or \"A\""),
                        ));
                    }
                };
                Ok(Mode { omega_rad_s: omega, mu_kg_m2: mu, symmetric })
            })
            .collect()
    }

    fn damping(&self, table: &str, z: Vec<f64>, nm: usize) -> Result<Vec<f64>, ModelError> {
        if z.len() != nm {
            return Err(self.err(table, "zeta", format!("{} values for {nm} modes", z.len())));
        }
        if let Some(i) = z.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(self.err(table, format!("mode {}", i + 1), format!("zeta = {} must be >= 0", z[i])));
        }
        Ok(z)
    }

    /// A named-rows table into a matrix (rows in `rows` order, columns checked against `columns`).
    fn table(&self, name: &str, t: &raw::Table, columns: &[&str], rows: &[String]) -> Result<DMatrix<f64>, ModelError> {
        if t.columns.iter().map(String::as_str).ne(columns.iter().copied()) {
            return Err(self.err(name, "columns", format!("must be {columns:?}")));
        }
        self.rows(name, &t.rows, rows, columns.len())
    }

    fn rows(
        &self,
        name: &str,
        t: &BTreeMap<String, Vec<f64>>,
        rows: &[String],
        ncol: usize,
    ) -> Result<DMatrix<f64>, ModelError> {
        if let Some(extra) = t.keys().find(|k| !rows.contains(k)) {
            return Err(self.err(name, extra.clone(), format!("unexpected row; rows are {rows:?}")));
        }
        let mut m = DMatrix::zeros(rows.len(), ncol);
        for (i, row) in rows.iter().enumerate() {
            let vals = t.get(row).ok_or_else(|| self.err(name, row.clone(), "missing row"))?;
            if vals.len() != ncol {
                return Err(self.err(name, row.clone(), format!("{} values, expected {ncol}", vals.len())));
            }
            for (j, v) in vals.iter().enumerate() {
                if !v.is_finite() {
                    return Err(self.err(name, format!("{row}[{}]", j + 1), "not a finite number"));
                }
                m[(i, j)] = *v;
            }
        }
        Ok(m)
    }

    fn subtables(
        &self,
        name: &str,
        t: &BTreeMap<String, BTreeMap<String, Vec<f64>>>,
        rows: &[String],
        nm: usize,
    ) -> Result<[DMatrix<f64>; 5], ModelError> {
        if let Some(extra) = t.keys().find(|k| !FLEX_VARIABLES.contains(&k.as_str())) {
            return Err(self.err(name, extra.clone(), format!("unexpected sub-table; expected {FLEX_VARIABLES:?}")));
        }
        let get = |v: &str| -> Result<DMatrix<f64>, ModelError> {
            let sub = t.get(v).ok_or_else(|| self.err(name, v, "missing sub-table"))?;
            self.rows(&format!("{name}.{v}"), sub, rows, nm)
        };
        Ok([get("eta")?, get("eta_dot")?, get("eta_ddot")?, get("lag1")?, get("lag2")?])
    }

    /// Symmetric modes couple only with longitudinal variables and loads, anti-symmetric ones
    /// only with lateral ones (Table 9 types); a misplaced entry is a transcription error.
    fn check_patterns(
        &self,
        modes: &[Mode],
        rigid: &DMatrix<f64>,
        loads: &[DMatrix<f64>; 5],
        gr: &DMatrix<f64>,
        gf: &[DMatrix<f64>; 5],
    ) -> Result<(), ModelError> {
        let longitudinal_rows = [Coef::CL as usize, Coef::CD as usize, Coef::Cm as usize];
        let longitudinal_cols = ["0", "alpha", "alpha_dot", "q", "dei", "deo", "dasi", "daso"];
        for (i, row) in RIGID_ROWS.iter().enumerate() {
            for (j, col) in RIGID_COLUMNS.iter().enumerate() {
                if longitudinal_rows.contains(&i) != longitudinal_cols.contains(col) && rigid[(i, j)] != 0.0 {
                    return Err(self.err(
                        "rigid",
                        format!("{row}.{col}"),
                        format!("{} couples longitudinal with lateral; must be 0", rigid[(i, j)]),
                    ));
                }
            }
        }
        let sym_loads = [0usize, 3];
        let sym_cols = ["0", "alpha", "q", "dei", "deo", "dasi", "daso"];
        for (j, mode) in modes.iter().enumerate() {
            for (v, var) in FLEX_VARIABLES.iter().enumerate() {
                for (r, row) in LOAD_ROWS.iter().enumerate() {
                    let x = loads[v][(r, j)];
                    if sym_loads.contains(&r) != mode.symmetric && x != 0.0 {
                        return Err(self.err(
                            &format!("loads.{var}"),
                            format!("{row}[{}]", j + 1),
                            pattern_problem(x, mode),
                        ));
                    }
                }
                for (i, other) in modes.iter().enumerate() {
                    let x = gf[v][(i, j)];
                    if other.symmetric != mode.symmetric && x != 0.0 {
                        return Err(self.err(
                            &format!("genforce_flex.{var}"),
                            format!("Q{}[{}]", i + 1, j + 1),
                            pattern_problem(x, mode),
                        ));
                    }
                }
            }
            for (c, col) in GENFORCE_COLUMNS.iter().enumerate() {
                let x = gr[(j, c)];
                if sym_cols.contains(col) != mode.symmetric && x != 0.0 {
                    return Err(self.err("genforce_rigid", format!("Q{}.{col}", j + 1), pattern_problem(x, mode)));
                }
            }
        }
        Ok(())
    }
}

fn pattern_problem(x: f64, mode: &Mode) -> String {
    let kind = if mode.symmetric { "symmetric" } else { "anti-symmetric" };
    format!("{x} breaks the {kind} pattern of Table 9; must be 0")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn conf1_text() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/aircraft/conf1/flex-model.toml")).unwrap()
    }

    fn parse(text: &str) -> Result<AircraftModel, ModelError> {
        AircraftModel::parse(text, Path::new("conf1/flex-model.toml"))
    }

    #[test]
    fn loads_the_shipped_files() {
        for conf in ["conf1", "conf2", "conf3"] {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft");
            let m = AircraftModel::load_named(&dir, conf).unwrap();
            assert_eq!(m.n_modes(), if conf == "conf1" { 8 } else { 9 });
        }
    }

    #[test]
    fn tables_land_in_the_right_cells() {
        let m = parse(&conf1_text()).unwrap();
        // Table 13, rolling-moment row (the second "dL"), mode 2, first sub-table.
        assert_eq!(m.loads[FlexVar::Eta as usize][(2, 1)], 0.0200);
        // Table 14, mode 1, column dasi (second printed block).
        assert_eq!(m.genforce_rigid[(0, 12)], -0.0502);
        // Table 15, lag2 sub-table, row 6 column 8: the glued "1.46940" of the text.
        assert_eq!(m.genforce_flex[FlexVar::Lag2 as usize][(5, 7)], 1.4694);
        let alpha_dot = RIGID_COLUMNS.iter().position(|c| *c == "alpha_dot").unwrap();
        assert_eq!(m.rigid[(Coef::Cm as usize, alpha_dot)], -16.5);
    }

    #[test]
    fn a_wrong_sign_pattern_names_the_entry() {
        let text = conf1_text().replacen("dY    = [       0,  -0.0002,", "dY    = [  0.5000,  -0.0002,", 1);
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("loads.eta") && err.contains("dY[1]") && err.contains("symmetric"), "{err}");
    }

    #[test]
    fn a_negative_mass_names_the_mode() {
        let text = conf1_text().replacen("[  1019,", "[ -1019,", 1);
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("mode 1: mu_kg_m2") && err.contains("-1019"), "{err}");
    }

    #[test]
    fn a_short_row_names_the_row() {
        let text = conf1_text().replacen("Q3 = [       0,        0,  -0.0579,", "Q3 = [       0,  -0.0579,", 1);
        let err = parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("genforce_rigid") && err.contains("Q3") && err.contains("13 values, expected 14"),
            "{err}"
        );
    }

    #[test]
    fn a_wrong_mode_count_is_rejected() {
        let text = conf1_text().replacen("n_modes = 8", "n_modes = 7", 1);
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("n_modes") && err.contains("8 or 9"), "{err}");
    }

    #[test]
    fn naca_4_digit_profiles_parse_and_others_are_refused() {
        assert_eq!(
            Naca4::parse("NACA 2412").unwrap(),
            Naca4 { max_camber: 0.02, camber_position: 0.4, thickness: 0.12 }
        );
        assert_eq!(Naca4::parse("naca0010").unwrap(), Naca4 { max_camber: 0.0, camber_position: 0.0, thickness: 0.1 });
        assert_eq!(Naca4::parse(" NACA-0006 ").unwrap().thickness, 0.06);
        for bad in ["NACA 23012", "NACA 241", "NACA 2012x", "Clark Y", "NACA 2012", "NACA 0000", "NACA", ""] {
            let err = Naca4::parse(bad).unwrap_err();
            assert!(err.contains("NACA 4-digit") && err.contains(&format!("{bad:?}")), "{bad}: {err}");
        }
        let err = parse(&conf1_text().replacen("\"NACA 0010\"", "\"NACA 64A010\"", 1)).unwrap_err().to_string();
        assert!(err.contains("ht_profile") && err.contains("64A010"), "{err}");
    }

    #[test]
    fn table_2_pairs_must_add_up() {
        let m = parse(&conf1_text()).unwrap();
        assert_eq!(m.control_surfaces.aileron_span_ratio, 0.3);
        assert_eq!(m.profiles.wing.thickness, 0.12);
        let text = conf1_text().replacen("outboard_aileron_ratio = 0.4", "outboard_aileron_ratio = 0.5", 1);
        let err = parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("control_surfaces") && err.contains("outboard_aileron_ratio") && err.contains("0.6 + 0.5"),
            "{err}"
        );
        let text = conf1_text().replacen("fuselage_radius_m = 1.5", "fuselage_radius_m = -1.5", 1);
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("fuselage_radius_m") && err.contains("-1.5"), "{err}");
    }

    #[test]
    fn an_unknown_configuration_says_which_exist() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        let err = AircraftModel::load_named(&dir, "conf7").unwrap_err().to_string();
        assert!(err.contains("conf7") && err.contains("conf1, conf2 or conf3"), "{err}");
    }
}
