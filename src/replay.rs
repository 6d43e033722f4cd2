//! Replays a recorded run (the bridge's CSV) through the standalone reference model: the same
//! surfaces and throttle, held over each recorded frame, from the same initial state; then says,
//! for each state, how far apart the two histories are (RMS difference as a fraction of the
//! recorded peak excursion).

use nalgebra::DVector;

use crate::coupled::CoupledModel;
use crate::flex::{FlexError, Level, Surfaces};
use crate::model::SURFACES;
use crate::rigid::{Controls, RigidState};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("the recording has no header line")]
    Empty,
    #[error("the recording lacks the column {0:?}: is it a CSV written by the bridge (flexsim fly --out)?")]
    MissingColumn(String),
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
                .map(|v| v.trim().parse::<f64>().map_err(|_| ReplayError::BadRow { line: i + 1, problem: format!("{v:?} is not a number") }))
                .collect::<Result<Vec<f64>, _>>()?;
            if row.len() != columns.len() {
                return Err(ReplayError::BadRow { line: i + 1, problem: format!("{} values for {} columns", row.len(), columns.len()) });
            }
            rows.push(row);
        }
        Ok(Recording { columns, rows })
    }

    pub fn column(&self, name: &str) -> Result<Vec<f64>, ReplayError> {
        let j = self.columns.iter().position(|c| c == name).ok_or_else(|| ReplayError::MissingColumn(name.to_string()))?;
        Ok(self.rows.iter().map(|r| r[j]).collect())
    }

    fn n_modes(&self) -> usize {
        (1..).take_while(|i| self.columns.iter().any(|c| *c == format!("eta{i}"))).count()
    }
}

/// A peak excursion at or below this (in the state's SI unit) means the state did not move.
pub const STILL: f64 = 1e-9;

/// How one state's replayed history compares with the recorded one.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StateComparison {
    pub state: String,
    pub rms_difference: f64,
    pub peak_excursion: f64,
    /// rms_difference / peak_excursion (0 when the state did not move: peak <= [`STILL`]).
    pub fraction: f64,
}

/// The recorded rigid states, in [`RigidState::NAMES`] order, by their CSV column.
const RIGID_COLUMNS: [&str; 10] = ["V_m_s", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad", "theta_rad", "psi_rad", "h_m"];

/// Replays `rec` through `coupled` (which should use the body-axis thrust, as JSBSim does).
pub fn replay(coupled: &CoupledModel, rec: &Recording) -> Result<Vec<StateComparison>, ReplayError> {
    if rec.rows.len() < 2 {
        return Err(ReplayError::TooShort);
    }
    let nm = coupled.model.n_modes();
    if rec.n_modes() != nm {
        return Err(ReplayError::ModeCount { found: rec.n_modes(), expected: nm });
    }
    let time = rec.column("time_s")?;
    let recorded: Vec<Vec<f64>> = RIGID_COLUMNS.iter().map(|c| rec.column(c)).collect::<Result<_, _>>()?;
    let etas: Vec<Vec<f64>> = (1..=nm).map(|i| rec.column(&format!("eta{i}"))).collect::<Result<_, _>>()?;
    let eta_dots: Vec<Vec<f64>> = (1..=nm).map(|i| rec.column(&format!("eta_dot{i}_1_s"))).collect::<Result<_, _>>()?;
    let surfaces: Vec<Vec<f64>> = SURFACES.iter().map(|s| rec.column(&format!("{s}_rad"))).collect::<Result<_, _>>()?;
    let throttle = rec.column("throttle")?;
    let controls_at = |k: usize| {
        let mut s = [0.0; 8];
        for (j, col) in surfaces.iter().enumerate() {
            s[j] = col[k];
        }
        Controls { surfaces: Surfaces::from_array(s), throttle: throttle[k] }
    };

    let rigid0: Vec<f64> = recorded.iter().map(|c| c[0]).collect();
    let rigid0 = RigidState::from_slice(&rigid0);
    let flex0 = initial_flex(coupled, &rigid0, &etas, &eta_dots);
    let mut x = coupled.state(&rigid0, &flex0);

    let mut replayed = vec![x.clone()];
    for k in 0..rec.rows.len() - 1 {
        let dt = time[k + 1] - time[k];
        let substeps = (dt / 1e-3).ceil().max(1.0) as usize;
        let (c0, c1) = (controls_at(k), controls_at(k + 1));
        let foh = std::env::var_os("FOH").is_some();
        let at = |t: f64| {
            if !foh { return c0; }
            let w = t / dt;
            let (a, b) = (c0.surfaces.to_array(), c1.surfaces.to_array());
            let mut s = [0.0; 8];
            for j in 0..8 { s[j] = a[j] + w * (b[j] - a[j]); }
            Controls { surfaces: Surfaces::from_array(s), throttle: c0.throttle + w * (c1.throttle - c0.throttle) }
        };
        x = coupled.simulate(&x, at, dt / substeps as f64, dt, |_, _, _| {})?;
        replayed.push(x.clone());
    }

    if let Some(path) = std::env::var_os("REPLAY_DUMP") {
        let text: String = replayed.iter().zip(&time).map(|(x, t)| format!("{t},{}\n", x.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","))).collect();
        std::fs::write(path, text).unwrap();
    }
    let mut out = Vec::new();
    for (i, (name, _)) in RigidState::NAMES.iter().enumerate() {
        let rep: Vec<f64> = replayed.iter().map(|x| x[i]).collect();
        out.push(compare(name, &recorded[i], &rep));
    }
    if coupled.level == Level::Dynamic {
        for (i, eta) in etas.iter().enumerate() {
            let rep: Vec<f64> = replayed.iter().map(|x| x[RigidState::LEN + i]).collect();
            out.push(compare(&format!("eta{}", i + 1), eta, &rep));
        }
    }
    Ok(out)
}

/// eta and eta_dot as recorded; each lag at the value it settles to under a steady eta_dot.
fn initial_flex(coupled: &CoupledModel, rigid: &RigidState, etas: &[Vec<f64>], eta_dots: &[Vec<f64>]) -> DVector<f64> {
    let nm = etas.len();
    if coupled.level != Level::Dynamic {
        return DVector::zeros(0);
    }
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

fn compare(name: &str, recorded: &[f64], replayed: &[f64]) -> StateComparison {
    let n = recorded.len() as f64;
    let rms = (recorded.iter().zip(replayed).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n).sqrt();
    let peak = recorded.iter().map(|v| (v - recorded[0]).abs()).fold(0.0, f64::max);
    // Below this a state only carries rounding noise (an anti-symmetric mode in a doublet): a
    // fraction of it would be noise over noise.
    let moved = peak > STILL;
    StateComparison { state: name.to_string(), rms_difference: rms, peak_excursion: peak, fraction: if moved { rms / peak } else { 0.0 } }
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
}
