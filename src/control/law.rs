//! A control law as a file (LAW.json, docs/control.md has its layout) and the law running frame
//! by frame: the same [`LawState`] in the lockstep daemon and the real-time listener.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::control::actuator::{Actuator, Actuators};
use crate::control::design::{Objective, Weights};
use crate::model::SURFACES;
use crate::reference::poles::Pole;

/// The file format's name and version, first in every law file.
pub const FORMAT: &str = "flexsim-control-law/1";

#[derive(Debug, thiserror::Error)]
pub enum LawError {
    #[error("cannot read the control law {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path} is not a control law: {message}; make one with `flexsim control design`")]
    Parse { path: String, message: String },
    #[error("the control law {path} is inconsistent: {message}; make it again with `flexsim control design`")]
    Invalid { path: String, message: String },
    #[error("the control law was designed for {found}, not for this run's {expected}: {fix}")]
    Mismatch { expected: String, found: String, fix: String },
}

/// A named signal of the law with its value at the design trim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    pub name: String,
    pub unit: String,
}

/// Where the law was designed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignCondition {
    pub speed_m_s: f64,
    pub altitude_m: f64,
    pub alpha_rad: f64,
    pub dampings: Vec<f64>,
    /// Each commanded surface's actuator, as designed on (aircraft/actuators.toml then).
    pub actuators: Vec<Actuator>,
}

/// The law file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlLaw {
    pub format: String,
    pub conf: String,
    pub objective: Objective,
    /// The frame time the law runs at (s): its matrices are for this step only.
    pub dt_s: f64,
    pub method: String,
    pub condition: DesignCondition,
    /// The measurements, read as deviations from the session's trim.
    pub inputs: Vec<Channel>,
    /// The surface commands (rad, the paper's signs), written to fcs/<s>-cmd-rad.
    pub outputs: Vec<Channel>,
    /// xi_(k+1) = A xi_k + B y_k, u_k = C xi_k + D y_k.
    pub states: Vec<String>,
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    pub b: Vec<Vec<f64>>,
    #[serde(rename = "C")]
    pub c: Vec<Vec<f64>>,
    #[serde(rename = "D")]
    pub d: Vec<Vec<f64>>,
    pub weights: Weights,
    /// The closed loop on the design model (1/s, s = ln z / dt).
    pub closed_loop_poles: Vec<Pole>,
    pub open_loop_poles: Vec<Pole>,
}

/// One measurement the daemon can read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measurement {
    /// V, alpha, beta, p, q, r: index into [`crate::control::design::RIGID_MEASUREMENTS`].
    Rigid(usize),
    Eta(usize),
    EtaDot(usize),
}

impl Measurement {
    pub fn parse(name: &str) -> Option<Measurement> {
        if let Some(i) = crate::control::design::RIGID_MEASUREMENTS.iter().position(|m| *m == name) {
            return Some(Measurement::Rigid(i));
        }
        let mode = |p: &str| name.strip_prefix(p).and_then(|k| k.parse::<usize>().ok()).filter(|k| *k >= 1);
        mode("eta_dot").map(|k| Measurement::EtaDot(k - 1)).or_else(|| mode("eta").map(|k| Measurement::Eta(k - 1)))
    }
}

fn matrix(rows: &[Vec<f64>], nrows: usize, ncols: usize, name: &str) -> Result<DMatrix<f64>, String> {
    if rows.len() != nrows || rows.iter().any(|r| r.len() != ncols) {
        return Err(format!("{name} must be {nrows} x {ncols}"));
    }
    if let Some((i, j)) =
        (0..nrows).flat_map(|i| (0..ncols).map(move |j| (i, j))).find(|(i, j)| !rows[*i][*j].is_finite())
    {
        return Err(format!("{name}[{i}][{j}] = {} is not finite", rows[i][j]));
    }
    Ok(DMatrix::from_fn(nrows, ncols, |i, j| rows[i][j]))
}

/// A law checked and ready to run: its matrices, and where each input and output goes.
#[derive(Debug, Clone, PartialEq)]
pub struct Law {
    pub file: ControlLaw,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub measurements: Vec<Measurement>,
    /// Index into [`SURFACES`] of each output.
    pub surfaces: Vec<usize>,
}

impl Law {
    /// Reads and checks a law file.
    pub fn load(path: &Path) -> Result<Law, LawError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| LawError::Read { path: shown.clone(), source })?;
        let file: ControlLaw =
            serde_json::from_str(&text).map_err(|e| LawError::Parse { path: shown.clone(), message: e.to_string() })?;
        Law::new(file).map_err(|message| LawError::Invalid { path: shown, message })
    }

    /// Checks a law: its format, its matrices' shapes and numbers, its channels' names.
    pub fn new(file: ControlLaw) -> Result<Law, String> {
        if file.format != FORMAT {
            return Err(format!("format {:?} is not {FORMAT:?}", file.format));
        }
        if !(file.dt_s.is_finite() && file.dt_s > 0.0) {
            return Err(format!("dt_s = {} is not a positive number", file.dt_s));
        }
        let (nx, ny, nu) = (file.states.len(), file.inputs.len(), file.outputs.len());
        if nu == 0 {
            return Err("the law commands no surface".into());
        }
        let measurements = file
            .inputs
            .iter()
            .map(|c| Measurement::parse(&c.name).ok_or_else(|| format!("input {:?} is not a measurement", c.name)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut surfaces = Vec::new();
        for c in &file.outputs {
            let i = SURFACES
                .iter()
                .position(|s| *s == c.name)
                .ok_or_else(|| format!("output {:?} is not a surface ({})", c.name, SURFACES.join(", ")))?;
            if surfaces.contains(&i) {
                return Err(format!("output {:?} is named twice", c.name));
            }
            surfaces.push(i);
        }
        if file.condition.actuators.len() != nu {
            return Err(format!("{} actuators for {nu} outputs", file.condition.actuators.len()));
        }
        let a = matrix(&file.a, nx, nx, "A")?;
        let b = matrix(&file.b, nx, ny, "B")?;
        let c = matrix(&file.c, nu, nx, "C")?;
        let d = matrix(&file.d, nu, ny, "D")?;
        Ok(Law { file, a, b, c, d, measurements, surfaces })
    }

    /// Refuses a run the law was not designed for: another configuration, or a mode it measures
    /// that the configuration lacks.
    pub fn check_conf(&self, conf: &str, n_modes: usize) -> Result<(), LawError> {
        let f = &self.file;
        if f.conf != conf {
            return Err(LawError::Mismatch {
                expected: conf.into(),
                found: f.conf.clone(),
                fix: "design one for this configuration with `flexsim control design --conf`".into(),
            });
        }
        if let Some(k) = self.measurements.iter().find_map(|m| match m {
            Measurement::Eta(k) | Measurement::EtaDot(k) if *k >= n_modes => Some(k + 1),
            _ => None,
        }) {
            return Err(LawError::Mismatch {
                expected: format!("{conf}'s {n_modes} modes"),
                found: format!("a law measuring mode {k}"),
                fix: "design it again for these data files".into(),
            });
        }
        Ok(())
    }

    /// Refuses another frame time than the law's (its matrices hold for one step only).
    pub fn check_dt(&self, dt_s: f64) -> Result<(), LawError> {
        let f = &self.file;
        if (dt_s - f.dt_s).abs() <= 1e-9 * f.dt_s {
            return Ok(());
        }
        Err(LawError::Mismatch {
            expected: format!("frame time {dt_s} s ({:.4} Hz)", 1.0 / dt_s),
            found: format!("frame time {} s ({:.4} Hz)", f.dt_s, 1.0 / f.dt_s),
            fix: "design it at the run's rate with `flexsim control design --rate-hz`".into(),
        })
    }

    /// Refuses actuators other than those it was designed with (aircraft/actuators.toml).
    pub fn check_actuators(&self, actuators: &Actuators) -> Result<(), LawError> {
        for (s, designed) in self.surfaces.iter().zip(&self.file.condition.actuators) {
            let now = &actuators.0[*s];
            if now != designed {
                return Err(LawError::Mismatch {
                    expected: format!("{}'s actuator {now:?} (aircraft/actuators.toml)", SURFACES[*s]),
                    found: format!("{designed:?}"),
                    fix: "design it again with the aircraft's actuators".into(),
                });
            }
        }
        Ok(())
    }

    /// The names of the surfaces the law commands.
    pub fn surface_names(&self) -> Vec<&'static str> {
        self.surfaces.iter().map(|i| SURFACES[*i]).collect()
    }
}

/// What the law reads in a frame.
#[derive(Debug, Clone, Copy)]
pub struct Reading<'a> {
    /// V, alpha, beta, p, q, r (SI).
    pub rigid: [f64; 6],
    pub eta: &'a [f64],
    pub eta_dot: &'a [f64],
}

/// A law running: its state and the trim it regulates about.
#[derive(Debug, Clone, PartialEq)]
pub struct LawState {
    xi: DVector<f64>,
    /// The measurements at the session's trim (the last Equilibrium, else the first frame).
    trim: Option<DVector<f64>>,
}

/// One frame's commands and the state they leave, committed only if the frame is.
#[derive(Debug, Clone, PartialEq)]
pub struct LawFrame {
    /// The command of each surface of [`SURFACES`] (0 for those the law does not drive).
    pub commands: [f64; 8],
    next: LawState,
}

impl LawState {
    pub fn new(law: &Law) -> LawState {
        LawState { xi: DVector::zeros(law.a.nrows()), trim: None }
    }

    fn measure(law: &Law, r: &Reading) -> DVector<f64> {
        DVector::from_iterator(
            law.measurements.len(),
            law.measurements.iter().map(|m| match *m {
                Measurement::Rigid(i) => r.rigid[i],
                Measurement::Eta(k) => r.eta[k],
                Measurement::EtaDot(k) => r.eta_dot[k],
            }),
        )
    }

    /// At rest at this reading's trim: the state zero, the reading the point the law holds.
    pub fn at_trim(law: &Law, r: &Reading) -> LawState {
        LawState { xi: DVector::zeros(law.a.nrows()), trim: Some(Self::measure(law, r)) }
    }

    /// The commands of a frame; the state is left as it was until [`LawState::commit`].
    pub fn frame(&self, law: &Law, r: &Reading) -> LawFrame {
        let y = Self::measure(law, r);
        let trim = self.trim.clone().unwrap_or_else(|| y.clone());
        let dy = &y - &trim;
        let u = &law.c * &self.xi + &law.d * &dy;
        let xi = &law.a * &self.xi + &law.b * &dy;
        let mut commands = [0.0; 8];
        for (s, v) in law.surfaces.iter().zip(u.iter()) {
            commands[*s] = *v;
        }
        LawFrame { commands, next: LawState { xi, trim: Some(trim) } }
    }

    pub fn commit(&mut self, frame: LawFrame) {
        *self = frame.next;
    }
}

impl LawFrame {
    /// Every number finite (a diverging law is refused as the frame is).
    pub fn is_finite(&self) -> bool {
        self.commands.iter().all(|v| v.is_finite()) && self.next.xi.iter().all(|v| v.is_finite())
    }
}
