//! A control law as a file (LAW.json, docs/control.md has its layout) and the law running frame
//! by frame: the same [`LawState`] in the lockstep daemon and the real-time listener.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::control::actuator::{Actuator, Actuators};
use crate::control::design::{Objective, Weights};
use crate::flex::{FlexError, FrameOutput, Level};
use crate::model::SURFACES;
use crate::reference::linear::{from_rows, rows};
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
    #[error("designed for {found}, not for this run's {expected}: {fix}")]
    Mismatch { expected: String, found: String, fix: String },
    #[error("a control law runs at the dynamic level (it measures the modes), not at {0}")]
    NotDynamic(&'static str),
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
    #[serde(rename = "A", serialize_with = "rows", deserialize_with = "from_rows")]
    pub a: DMatrix<f64>,
    #[serde(rename = "B", serialize_with = "rows", deserialize_with = "from_rows")]
    pub b: DMatrix<f64>,
    #[serde(rename = "C", serialize_with = "rows", deserialize_with = "from_rows")]
    pub c: DMatrix<f64>,
    #[serde(rename = "D", serialize_with = "rows", deserialize_with = "from_rows")]
    pub d: DMatrix<f64>,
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

/// `m` checked as `nrows x ncols`, every number finite. A matrix without rows is read as 0 x 0 (its
/// row length unknown): with `nrows` 0 it takes its `ncols`.
fn fit(m: &mut DMatrix<f64>, nrows: usize, ncols: usize, name: &str) -> Result<(), String> {
    if m.nrows() == 0 && nrows == 0 {
        *m = DMatrix::zeros(0, ncols);
    }
    if m.shape() != (nrows, ncols) {
        return Err(format!("{name} must be {nrows} x {ncols}"));
    }
    if let Some((i, j)) = (0..nrows).flat_map(|i| (0..ncols).map(move |j| (i, j))).find(|&ij| !m[ij].is_finite()) {
        return Err(format!("{name}[{i}][{j}] = {} is not finite", m[(i, j)]));
    }
    Ok(())
}

/// A law checked and ready to run: the file, and where each input and output goes.
#[derive(Debug, Clone, PartialEq)]
pub struct Law {
    pub file: ControlLaw,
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
    pub fn new(mut file: ControlLaw) -> Result<Law, String> {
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
        fit(&mut file.a, nx, nx, "A")?;
        fit(&mut file.b, nx, ny, "B")?;
        fit(&mut file.c, nu, nx, "C")?;
        fit(&mut file.d, nu, ny, "D")?;
        Ok(Law { file, measurements, surfaces })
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

    /// Refuses a session (of the daemon, or the native listener's flight) the law cannot run in:
    /// [`Law::check_conf`], and any level but dynamic.
    pub fn check_session(&self, conf: &str, n_modes: usize, level: Level) -> Result<(), LawError> {
        if level != Level::Dynamic {
            return Err(LawError::NotDynamic(level.name()));
        }
        self.check_conf(conf, n_modes)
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
        LawState { xi: DVector::zeros(law.file.a.nrows()), trim: None }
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
        LawState { xi: DVector::zeros(law.file.a.nrows()), trim: Some(Self::measure(law, r)) }
    }

    /// The commands of a frame; the state is left as it was until [`LawState::commit`].
    pub fn frame(&self, law: &Law, r: &Reading) -> LawFrame {
        let y = Self::measure(law, r);
        let trim = self.trim.clone().unwrap_or_else(|| y.clone());
        let dy = &y - &trim;
        let f = &law.file;
        let u = &f.c * &self.xi + &f.d * &dy;
        let xi = &f.a * &self.xi + &f.b * &dy;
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

/// One frame of a stepper with a law on its output, as both services run it: `step` runs the
/// stepper's frame with the hook it is given (`FlexStepper::step_accepting`,
/// `step_after_accepting`), the law reads the frame's output there, and the law is committed only
/// when the frame is (a non-finite command refuses the frame, as a non-finite load does). The
/// output, and the law's commands when there is one.
pub fn run_frame(
    law: Option<(&Law, &mut LawState)>,
    rigid: [f64; 6],
    step: impl FnOnce(&mut dyn FnMut(&FrameOutput) -> Result<(), FlexError>) -> Result<FrameOutput, FlexError>,
) -> Result<(FrameOutput, Option<[f64; 8]>), FlexError> {
    let Some((law, state)) = law else { return Ok((step(&mut |_| Ok(()))?, None)) };
    let mut next = None;
    let out = step(&mut |out| {
        let f = state.frame(law, &Reading { rigid, eta: &out.eta, eta_dot: &out.eta_dot });
        if !f.is_finite() {
            return Err(FlexError::Diverged { what: "the control law's commands" });
        }
        next = Some(f);
        Ok(())
    })?;
    let f = next.expect("a committed frame ran its hook");
    let commands = f.commands;
    state.commit(f);
    Ok((out, Some(commands)))
}

/// Small laws for the services' tests.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    /// A law of one state for `conf` at `dt_s`: xi' = 0.5 xi + dq, dei = 2 xi + 3 dq and
    /// dasi = -eta_dot1 (dq, eta_dot1: deviations from the trim).
    pub(crate) fn toy(conf: &str, dt_s: f64) -> ControlLaw {
        let actuator = Actuator { lag_rad_s: 80.0, rate_limit_deg_s: 60.0, limit_deg: 20.0 };
        let channel = |name: &str, unit: &str| Channel { name: name.into(), unit: unit.into() };
        ControlLaw {
            format: FORMAT.into(),
            conf: conf.into(),
            objective: Objective::FlutterSuppression,
            dt_s,
            method: "a test law".into(),
            condition: DesignCondition {
                speed_m_s: 224.6,
                altitude_m: 10000.0,
                alpha_rad: 0.008,
                dampings: vec![],
                actuators: vec![actuator, actuator],
            },
            inputs: vec![channel("q", "rad/s"), channel("eta_dot1", "1/s")],
            outputs: vec![channel("dei", "rad"), channel("dasi", "rad")],
            states: vec!["ctl".into()],
            a: DMatrix::from_element(1, 1, 0.5),
            b: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            c: DMatrix::from_row_slice(2, 1, &[2.0, 0.0]),
            d: DMatrix::from_row_slice(2, 2, &[3.0, 0.0, 0.0, -1.0]),
            weights: Weights::of(Objective::FlutterSuppression, &[10.0]),
            closed_loop_poles: vec![],
            open_loop_poles: vec![],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::toy;
    use super::*;

    fn reading(q: f64, eta_dot1: f64) -> ([f64; 6], Vec<f64>, Vec<f64>) {
        ([224.6, 0.008, 0.0, 0.0, q, 0.0], vec![0.0; 8], std::iter::once(eta_dot1).chain([0.0; 7]).collect())
    }

    #[test]
    fn a_law_runs_about_its_trim_and_moves_only_when_committed() {
        let law = Law::new(toy("conf1", 1.0 / 120.0)).unwrap();
        let (rigid, eta, eta_dot) = reading(0.01, 0.2);
        let mut state = LawState::at_trim(&law, &Reading { rigid, eta: &eta, eta_dot: &eta_dot });
        // At its trim: no command.
        let f = state.frame(&law, &Reading { rigid, eta: &eta, eta_dot: &eta_dot });
        assert_eq!(f.commands, [0.0; 8]);
        // dq = 0.001, d(eta_dot1) = 0.1: dei = 3 dq, dasi = -0.1; xi' = dq.
        let (rigid, eta, eta_dot) = reading(0.011, 0.3);
        let r = Reading { rigid, eta: &eta, eta_dot: &eta_dot };
        let f = state.frame(&law, &r);
        assert!((f.commands[0] - 0.003).abs() < 1e-15 && (f.commands[2] + 0.1).abs() < 1e-15, "{:?}", f.commands);
        assert_eq!(&f.commands[3..], &[0.0; 5]);
        // Not committed: the same frame again gives the same commands.
        assert_eq!(state.frame(&law, &r), f);
        state.commit(f);
        // Committed: xi = 0.001 now adds 2 xi to dei.
        let g = state.frame(&law, &r);
        assert!((g.commands[0] - 0.005).abs() < 1e-15, "{:?}", g.commands);
        // Without a trim, the first frame is the point it holds.
        let fresh = LawState::new(&law);
        assert_eq!(fresh.frame(&law, &r).commands, [0.0; 8]);
    }

    #[test]
    fn a_bad_law_is_refused_by_what_is_wrong() {
        let bad = |edit: fn(&mut ControlLaw)| {
            let mut l = toy("conf1", 1.0 / 120.0);
            edit(&mut l);
            Law::new(l).unwrap_err()
        };
        assert!(bad(|l| l.format = "other/1".into()).contains("is not \"flexsim-control-law/1\""));
        assert!(bad(|l| l.dt_s = f64::NAN).contains("dt_s = NaN"));
        assert!(bad(|l| l.outputs[1].name = "flap".into()).contains("\"flap\" is not a surface"));
        assert!(bad(|l| l.outputs[1].name = "dei".into()).contains("named twice"));
        assert!(bad(|l| l.inputs[0].name = "nz".into()).contains("\"nz\" is not a measurement"));
        assert!(bad(|l| l.a = DMatrix::from_row_slice(1, 2, &[0.5, 0.0])).contains("A must be 1 x 1"));
        assert!(bad(|l| l.d[(1, 1)] = f64::INFINITY).contains("D[1][1] = inf is not finite"));
        assert!(bad(|l| l.condition.actuators.pop().map(|_| ()).unwrap_or(())).contains("1 actuators for 2 outputs"));
    }

    #[test]
    fn a_law_fits_its_own_run_only() {
        let law = Law::new(toy("conf1", 1.0 / 120.0)).unwrap();
        assert!(law.check_conf("conf1", 8).is_ok() && law.check_dt(1.0 / 120.0).is_ok());
        let e = law.check_conf("conf3", 9).unwrap_err().to_string();
        assert!(e.contains("designed for conf1, not for this run's conf3"), "{e}");
        let e = law.check_dt(1.0 / 240.0).unwrap_err().to_string();
        assert!(e.contains("120.0000 Hz") && e.contains("240.0000 Hz"), "{e}");
        let shipped = Actuators::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft")).unwrap();
        assert!(law.check_actuators(&shipped).is_ok());
        let mut slower = shipped.clone();
        slower.0[2].lag_rad_s = 40.0;
        let e = law.check_actuators(&slower).unwrap_err().to_string();
        assert!(e.contains("dasi's actuator"), "{e}");
        // A law measuring a mode the configuration lacks.
        let mut file = toy("conf1", 1.0 / 120.0);
        file.inputs[1].name = "eta_dot9".into();
        let e = Law::new(file).unwrap().check_conf("conf1", 8).unwrap_err().to_string();
        assert!(e.contains("mode 9"), "{e}");
    }
}
