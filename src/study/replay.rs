//! Replays a recorded run (the bridge's CSV) through the standalone reference model: the same
//! surfaces and throttle, linear between recorded frames, from the same initial state; then says,
//! for every state and output the recording has, how far apart the two histories are (RMS
//! difference as a fraction of the recorded peak excursion).
//!
//! The recording's h_m is geometric, as the reference model's h is: no conversion. Its loads
//! and its nz are those of the frame's own time t_k (the bridge computes nz from the forces of
//! the frame, not JSBSim's accelerations/Nz, which is a frame late).

use nalgebra::DVector;

use crate::flex::{FlexError, Level};
use crate::model::SURFACES;
use crate::reference::coupled::{CoupledModel, Evaluation};
use crate::reference::rigid::{Controls, RigidState};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("the recording has no header line")]
    Empty,
    #[error("the recording lacks the column {0:?}: is it a CSV written by the bridge (flexsim fly --out)?")]
    MissingColumn(String),
    #[error(
        "the recording lacks the column {column:?} that a {level} replay compares: it was flown without the daemon \
            (JSBSim alone); replay it with --level rigid, or fly it with `flexsim fly --level {level} --out FILE.csv`"
    )]
    NoModes { column: String, level: &'static str },
    #[error("line {line}: {problem}")]
    BadRow { line: usize, problem: String },
    #[error("the recording has fewer than two frames")]
    TooShort,
    #[error("the recording has {found} modes, the configuration {expected}")]
    ModeCount { found: usize, expected: usize },
    #[error(transparent)]
    Model(#[from] FlexError),
}

/// A numeric CSV with named columns.
#[derive(Debug, Clone)]
pub struct Recording {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Recording {
    pub fn parse(text: &str) -> Result<Self, ReplayError> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or(ReplayError::Empty)?;
        let columns: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        let mut rows = Vec::new();
        for (i, line) in lines {
            let row = line
                .split(',')
                .map(|v| {
                    v.trim()
                        .parse::<f64>()
                        .map_err(|_| ReplayError::BadRow { line: i + 1, problem: format!("{v:?} is not a number") })
                })
                .collect::<Result<Vec<f64>, _>>()?;
            if row.len() != columns.len() {
                return Err(ReplayError::BadRow {
                    line: i + 1,
                    problem: format!("{} values for {} columns", row.len(), columns.len()),
                });
            }
            rows.push(row);
        }
        Ok(Recording { columns, rows })
    }

    pub fn has_column(&self, name: &str) -> bool {
        self.columns.iter().any(|c| c == name)
    }

    pub fn column(&self, name: &str) -> Result<Vec<f64>, ReplayError> {
        let j =
            self.columns.iter().position(|c| c == name).ok_or_else(|| ReplayError::MissingColumn(name.to_string()))?;
        Ok(self.rows.iter().map(|r| r[j]).collect())
    }

    fn n_modes(&self) -> usize {
        (1..).take_while(|i| self.has_column(&format!("eta{i}"))).count()
    }
}

/// A peak excursion at or below this, in the state's SI unit (rad, m, m/s, rad/s, g, modal
/// amplitude), means the state did not move, and its fraction is reported as 0. In a
/// symmetric manoeuvre the lateral states carry only the trim's rounding (1e-16), amplified by
/// JSBSim's integration (to 1e-8 at most): a fraction of such dust would be noise over noise.
pub const STILL: f64 = 1e-6;

/// The same for the loads (N, N m): the lateral loads of an elevator doublet are such dust at
/// 1e-5 to 3e-4 N or N m, against a weight of 4.4e5 N and trim moments of 1e5 N m; a
/// thousandth of a newton is 2e-9 of the weight.
pub const STILL_LOAD: f64 = 1e-3;

/// What "did not move" is for a quantity in `unit`.
pub fn still(unit: &str) -> f64 {
    if unit.starts_with('N') { STILL_LOAD } else { STILL }
}

/// The largest RK4 substep of the replay, s (a 120 Hz frame takes 9 of 0.93 ms). Measured on
/// the conf3 dynamic elevator doublet (`flexsim fly scripts/conf3_elevator_doublet.xml`, 120 Hz,
/// 20 s): going to 0.25 ms changes no fraction by more than 3.3e-10 of its excursion (eta_dot8;
/// eta_dot4 1e-10, V 9e-12, q 5e-13), and 2 ms would change them by up to 3.4e-9; a conf1
/// recording made by the reference model itself at 0.23 ms replays within 1e-7 of every
/// excursion (tests/it/simulation.rs). Either is far below the 1e-3 to 1e-2 by which JSBSim's runs
/// differ from the reference.
pub const MAX_SUBSTEP_S: f64 = 1e-3;

/// How one state's replayed history compares with the recorded one.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StateComparison {
    pub state: String,
    pub unit: String,
    pub rms_difference: f64,
    /// max |x - x(0)| over the recorded history.
    pub peak_excursion: f64,
    /// rms_difference / peak_excursion (0 when the state did not move: peak <= [`still`]).
    pub fraction: f64,
}

impl StateComparison {
    pub fn moved(&self) -> bool {
        self.peak_excursion > still(&self.unit)
    }
}

/// The state with the largest fraction among those that moved.
pub fn worst(states: &[StateComparison]) -> Option<&StateComparison> {
    states.iter().filter(|s| s.moved()).max_by(|a, b| a.fraction.total_cmp(&b.fraction))
}

/// The recorded rigid states, in [`RigidState::NAMES`] order, by their CSV column.
const RECORDED_RIGID_STATES: [&str; 10] =
    ["V_m_s", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad", "theta_rad", "psi_rad", "h_m"];
const PSI: usize = 8;
/// The incremental loads: compared name, unit, CSV column, in [`crate::flex::Loads::to_array`] order.
const LOADS: [(&str, &str, &str); 5] = [
    ("dL", "N", "dL_N"),
    ("dY", "N", "dY_N"),
    ("dRoll", "N m", "dRoll_N_m"),
    ("dM", "N m", "dM_N_m"),
    ("dN", "N m", "dN_N_m"),
];

/// Replays `rec` through `coupled` (which should use the body-axis thrust, as JSBSim does).
pub fn replay(coupled: &CoupledModel, rec: &Recording) -> Result<Vec<StateComparison>, ReplayError> {
    replay_with_substep(coupled, rec, MAX_SUBSTEP_S)
}

/// [`replay`] with RK4 substeps of at most `max_substep_s`.
pub fn replay_with_substep(
    coupled: &CoupledModel,
    rec: &Recording,
    max_substep_s: f64,
) -> Result<Vec<StateComparison>, ReplayError> {
    if rec.rows.len() < 2 {
        return Err(ReplayError::TooShort);
    }
    let nm = coupled.model.n_modes();
    let level = coupled.level;
    let found = rec.n_modes();
    if found == 0 && level != Level::Rigid {
        return Err(ReplayError::NoModes { column: "eta1".into(), level: level.name() });
    }
    // JSBSim alone has no modes; any other count is another configuration's recording.
    if found != 0 && found != nm {
        return Err(ReplayError::ModeCount { found, expected: nm });
    }
    let time = rec.column("time_s")?;
    let rigid: Vec<Vec<f64>> = RECORDED_RIGID_STATES.iter().map(|c| rec.column(c)).collect::<Result<_, _>>()?;
    let nz = rec.column("nz_g")?;
    // Recordings made before the bridge wrote ny have none: nothing to compare then.
    let ny = if rec.has_column("ny_g") { Some(rec.column("ny_g")?) } else { None };
    let surfaces: Vec<Vec<f64>> = SURFACES.iter().map(|s| rec.column(&format!("{s}_rad"))).collect::<Result<_, _>>()?;
    let throttle = rec.column("throttle")?;
    let (etas, eta_dots) = if level == Level::Rigid {
        (Vec::new(), Vec::new())
    } else {
        let etas: Vec<Vec<f64>> = (1..=nm).map(|i| rec.column(&format!("eta{i}"))).collect::<Result<_, _>>()?;
        let eta_dots: Vec<Vec<f64>> = if level == Level::Dynamic {
            (1..=nm).map(|i| rec.column(&format!("eta_dot{i}_1_s"))).collect::<Result<_, _>>()?
        } else {
            Vec::new()
        };
        (etas, eta_dots)
    };
    let loads: Vec<Vec<f64>> = if level == Level::Rigid {
        // JSBSim alone writes them as zeros, or a foreign tool not at all: nothing to compare.
        let present = LOADS.iter().all(|(_, _, c)| rec.has_column(c));
        let cols: Vec<Vec<f64>> =
            if present { LOADS.iter().map(|(_, _, c)| rec.column(c)).collect::<Result<_, _>>()? } else { Vec::new() };
        if cols.iter().flatten().all(|v| *v == 0.0) { Vec::new() } else { cols }
    } else {
        LOADS.iter().map(|(_, _, c)| rec.column(c)).collect::<Result<_, _>>()?
    };
    let controls_at = |k: usize| {
        let mut u = [0.0; Controls::LEN];
        for (j, col) in surfaces.iter().enumerate() {
            u[j] = col[k];
        }
        u[8] = throttle[k];
        Controls::from_slice(&u)
    };

    let rigid0: Vec<f64> = rigid.iter().map(|c| c[0]).collect();
    let rigid0 = RigidState::from_slice(&rigid0);
    let mut x = coupled.state(&rigid0, &initial_flex(coupled, &rigid0, &etas, &eta_dots));

    let frames = rec.rows.len();
    let mut states = vec![x.clone()];
    let mut outputs = vec![coupled.evaluate(&x, &controls_at(0))?];
    for k in 0..frames - 1 {
        let dt = time[k + 1] - time[k];
        let substeps = (dt / max_substep_s).ceil().max(1.0) as usize;
        let (c0, c1) = (controls_at(k).to_array(), controls_at(k + 1).to_array());
        // First-order hold: JSBSim's multistep integrators see a sampled input as the straight
        // line between its samples, and the scripts' ramps are sampled exactly at frames.
        let at = |t: f64| {
            let w = t / dt;
            let u: [f64; Controls::LEN] = std::array::from_fn(|j| c0[j] + w * (c1[j] - c0[j]));
            Controls::from_slice(&u)
        };
        x = coupled.simulate(&x, at, dt / substeps as f64, dt, |_, _, _| {})?;
        outputs.push(coupled.evaluate(&x, &controls_at(k + 1))?);
        states.push(x.clone());
    }

    let series = |f: &dyn Fn(&DVector<f64>, &Evaluation) -> f64| -> Vec<f64> {
        states.iter().zip(&outputs).map(|(x, e)| f(x, e)).collect()
    };
    let mut out = Vec::new();
    for (i, (name, unit)) in RigidState::NAMES.iter().enumerate() {
        let replayed = series(&|x, _| x[i]);
        out.push(if i == PSI {
            compare_angle(name, unit, &rigid[i], &replayed)
        } else {
            compare(name, unit, &rigid[i], &replayed)
        });
    }
    out.push(compare("nz", "g", &nz, &series(&|_, e| e.nz)));
    if let Some(ny) = &ny {
        out.push(compare("ny", "g", ny, &series(&|_, e| e.ny)));
    }
    for (i, eta) in etas.iter().enumerate() {
        // The state at the dynamic level, the static equilibrium at the quasi-static one.
        out.push(compare(&format!("eta{}", i + 1), "1", eta, &series(&|_, e| e.eta[i])));
    }
    for (i, eta_dot) in eta_dots.iter().enumerate() {
        out.push(compare(&format!("eta_dot{}", i + 1), "1/s", eta_dot, &series(&|x, _| x[RigidState::LEN + nm + i])));
    }
    for (j, recorded) in loads.iter().enumerate() {
        let (name, unit, _) = LOADS[j];
        out.push(compare(name, unit, recorded, &series(&|_, e| e.loads.to_array()[j])));
    }
    Ok(out)
}

/// eta and eta_dot as recorded; each lag at the value it settles to under a steady eta_dot.
fn initial_flex(coupled: &CoupledModel, rigid: &RigidState, etas: &[Vec<f64>], eta_dots: &[Vec<f64>]) -> DVector<f64> {
    if coupled.level != Level::Dynamic {
        return DVector::zeros(0);
    }
    let nm = etas.len();
    let b = coupled.model.geometry.cw_m / 2.0;
    let mut xf = DVector::zeros(4 * nm);
    for i in 0..nm {
        xf[i] = etas[i][0];
        xf[nm + i] = eta_dots[i][0];
        for (n, beta_n) in coupled.model.flight.lag_roots.iter().enumerate() {
            xf[(2 + n) * nm + i] = eta_dots[i][0] / (rigid.v_m_s / b * beta_n);
        }
    }
    xf
}

fn compare(name: &str, unit: &str, recorded: &[f64], replayed: &[f64]) -> StateComparison {
    let differences: Vec<f64> = recorded.iter().zip(replayed).map(|(a, b)| a - b).collect();
    let excursions: Vec<f64> = recorded.iter().map(|v| v - recorded[0]).collect();
    comparison(name, unit, &differences, &excursions)
}

/// An angle that JSBSim reports in [0, 2 pi) (psi): a heading near north jumps between 0 and
/// 6.28 there, so differences and excursions are taken modulo a turn, into (-pi, pi].
fn compare_angle(name: &str, unit: &str, recorded: &[f64], replayed: &[f64]) -> StateComparison {
    let differences: Vec<f64> = recorded.iter().zip(replayed).map(|(a, b)| wrap(a - b)).collect();
    let excursions: Vec<f64> = recorded.iter().map(|v| wrap(v - recorded[0])).collect();
    comparison(name, unit, &differences, &excursions)
}

fn wrap(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let a = angle_rad.rem_euclid(TAU);
    if a > PI { a - TAU } else { a }
}

fn comparison(name: &str, unit: &str, differences: &[f64], excursions: &[f64]) -> StateComparison {
    let rms = (differences.iter().map(|d| d * d).sum::<f64>() / differences.len() as f64).sqrt();
    let peak = excursions.iter().map(|e| e.abs()).fold(0.0, f64::max);
    let mut s = StateComparison {
        state: name.to_string(),
        unit: unit.to_string(),
        rms_difference: rms,
        peak_excursion: peak,
        fraction: 0.0,
    };
    if s.moved() {
        s.fraction = rms / peak;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_csv_names_the_line() {
        let err = Recording::parse("time_s,V_m_s\n0,224.6\n0.1,abc\n").unwrap_err().to_string();
        assert!(err.contains("line 3") && err.contains("\"abc\""), "{err}");
        let err = Recording::parse("time_s,V_m_s\n0\n").unwrap_err().to_string();
        assert!(err.contains("1 values for 2 columns"), "{err}");
    }

    #[test]
    fn a_foreign_csv_names_the_missing_column() {
        let rec = Recording::parse("t,x\n0,1\n1,2\n").unwrap();
        assert!(matches!(rec.column("time_s"), Err(ReplayError::MissingColumn(_))));
    }

    #[test]
    fn a_heading_across_north_is_a_small_difference() {
        let tau = std::f64::consts::TAU;
        let s = compare_angle("psi", "rad", &[tau - 1e-3, 1e-3, 2e-3], &[tau - 1e-3, tau - 1e-3, 1e-3]);
        assert!((s.peak_excursion - 3e-3).abs() < 1e-12, "{s:?}");
        let rms = ((4e-6f64 + 1e-6) / 3.0).sqrt();
        assert!((s.rms_difference - rms).abs() < 1e-12, "{s:?}");
        assert!(
            (wrap(std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-15
                && (wrap(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-15
        );
    }
}
