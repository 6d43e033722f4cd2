//! The rigid-versus-flexible study of one script: from the runs at the three levels, the peak
//! excursions from trim, and the short-period and first flexible mode identified in the dynamic
//! run's free response beside the linear model's poles. Pure: recordings in, a summary out.

use std::fmt::Write;

use nalgebra::Complex;

use crate::reference::poles::Pole;
use crate::study::identify::{closest, matrix_pencil};
use crate::study::replay::{Recording, ReplayError, STILL};

/// The signals whose peaks the summary shows: (CSV column, label, factor to the shown unit).
const PEAK_SIGNALS: [(&str, &str, f64); 6] = [
    ("alpha_rad", "alpha (deg)", 180.0 / std::f64::consts::PI),
    ("q_rad_s", "q (deg/s)", 180.0 / std::f64::consts::PI),
    ("nz_g", "nz (g)", 1.0),
    ("theta_rad", "theta (deg)", 180.0 / std::f64::consts::PI),
    ("h_m", "h (m)", 1.0),
    ("eta1", "eta1", 1.0),
];

/// The lateral-directional signals, shown beside PEAK_SIGNALS when the manoeuvre moved any of
/// them (an aileron or rudder input, a side gust; a symmetric one leaves them at rounding).
const LATERAL_SIGNALS: [(&str, &str, f64); 5] = [
    ("beta_rad", "beta (deg)", 180.0 / std::f64::consts::PI),
    ("p_rad_s", "p (deg/s)", 180.0 / std::f64::consts::PI),
    ("r_rad_s", "r (deg/s)", 180.0 / std::f64::consts::PI),
    ("phi_rad", "phi (deg)", 180.0 / std::f64::consts::PI),
    ("ny_g", "ny (g)", 1.0),
];

/// A mode as frequency and damping ratio.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModeEstimate {
    pub frequency_rad_s: f64,
    pub damping_ratio: f64,
}

impl From<Complex<f64>> for ModeEstimate {
    fn from(p: Complex<f64>) -> Self {
        ModeEstimate { frequency_rad_s: p.norm(), damping_ratio: -p.re / p.norm() }
    }
}

/// One mode: as identified in the dynamic run (None when the run does not excite it) and in the
/// linear model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModeComparison {
    pub mode: String,
    pub signal: String,
    pub identified: Option<ModeEstimate>,
    pub linear: Option<ModeEstimate>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    pub title: String,
    pub levels: Vec<String>,
    /// (label, peak excursion from the first frame per level; None where the column is absent).
    pub peaks: Vec<(String, Vec<Option<f64>>)>,
    /// (label, RMS of the excursion from the first frame per level), the same signals.
    pub rms: Vec<(String, Vec<Option<f64>>)>,
    /// Identified in the dynamic run (open loop).
    pub modes: Vec<ModeComparison>,
    /// Identified in the closed-loop run, beside the closed loop's linear poles (empty without).
    pub closed_loop_modes: Vec<ModeComparison>,
    /// When the pilot's last input moved (in the first run, which has no law): the free response
    /// starts there.
    pub free_from_s: f64,
    /// What forces the runs throughout (turbulence), when something does: they have no free
    /// response, and no mode is identified.
    pub forced_by: Option<String>,
}

/// The label of the row of the control surfaces' activity: the largest of the eight actuator
/// outputs (`<s>_act_rad`, present only in a run with a control law), in degrees.
pub const SURFACE_ACTIVITY: &str = "largest control-law surface (deg)";

/// Summarizes `runs` (label, recording). The first has no control law (its surfaces are the
/// pilot's). Without `closed_loop_poles` the last run is the dynamic one; with them, the last is
/// the closed-loop run and the one before it the dynamic run open loop. `poles` are the linear
/// model's at trim. `forced_by`: what disturbs the runs throughout, if anything (then only the
/// linear model's modes are given).
pub fn summarize(
    title: &str,
    runs: &[(&str, &Recording)],
    poles: &[Pole],
    closed_loop_poles: Option<&[Pole]>,
    forced_by: Option<&str>,
) -> Result<Summary, ReplayError> {
    let (mut peaks, mut rms) = (Vec::new(), Vec::new());
    let lateral = LATERAL_SIGNALS
        .iter()
        .any(|(column, ..)| runs.iter().filter_map(|(_, r)| r.column(column).ok()).any(|c| peak_excursion(&c) > STILL));
    let shown = PEAK_SIGNALS.iter().chain(if lateral { &LATERAL_SIGNALS[..] } else { &[] });
    for &(column, label, factor) in shown {
        let of =
            |f: fn(&[f64]) -> f64| runs.iter().map(|(_, r)| r.column(column).ok().map(|c| factor * f(&c))).collect();
        peaks.push((label.to_string(), of(peak_excursion)));
        rms.push((label.to_string(), of(rms_excursion)));
    }
    let activity = |f: fn(&[f64]) -> f64| -> Vec<Option<f64>> {
        runs.iter()
            .map(|(_, r)| {
                let cols: Vec<Vec<f64>> =
                    crate::model::SURFACES.iter().filter_map(|s| r.column(&format!("{s}_act_rad")).ok()).collect();
                (!cols.is_empty()).then(|| cols.iter().map(|c| f(c).to_degrees()).fold(0.0, f64::max))
            })
            .collect()
    };
    if runs.iter().any(|(_, r)| r.columns.iter().any(|c| c.ends_with("_act_rad"))) {
        peaks.push((SURFACE_ACTIVITY.to_string(), activity(peak_excursion)));
        rms.push((SURFACE_ACTIVITY.to_string(), activity(rms_excursion)));
    }
    let (_, first) = runs.first().ok_or(ReplayError::TooShort)?;
    let free_from_s = last_input_change(first, &first.column("time_s")?)?;
    let modes_of = |run: &Recording, poles: &[Pole]| -> Result<Vec<ModeComparison>, ReplayError> {
        let time = run.column("time_s")?;
        let linear =
            |label: &str| poles.iter().find(|p| p.label == label && p.im > 0.0).map(|p| ModeEstimate::from(p.value()));
        let mut wanted = vec![("q_rad_s", "short period", 8.0, 20.0), ("eta1", "flexible mode 1", 6.0, 60.0)];
        if lateral {
            wanted.push(("r_rad_s", "dutch roll", 12.0, 20.0));
        }
        wanted
            .into_iter()
            .map(|(signal, mode, window_s, rate_hz)| match forced_by {
                // A forced response is no free one: a fit there would be the forcing's, not the mode's.
                Some(_) => Ok(ModeComparison {
                    mode: mode.to_string(),
                    signal: signal.to_string(),
                    identified: None,
                    linear: linear(mode),
                }),
                None => identify(run, &time, free_from_s, signal, mode, window_s, rate_hz, linear(mode)),
            })
            .collect()
    };
    let n = runs.len();
    let (modes, closed_loop_modes) = match closed_loop_poles {
        Some(closed) if n >= 2 => (modes_of(runs[n - 2].1, poles)?, modes_of(runs[n - 1].1, closed)?),
        _ => (modes_of(runs[n - 1].1, poles)?, Vec::new()),
    };
    Ok(Summary {
        title: title.to_string(),
        levels: runs.iter().map(|(l, _)| l.to_string()).collect(),
        peaks,
        rms,
        modes,
        closed_loop_modes,
        free_from_s,
        forced_by: forced_by.map(str::to_string),
    })
}

fn peak_excursion(c: &[f64]) -> f64 {
    c.iter().map(|v| (v - c[0]).abs()).fold(0.0, f64::max)
}

fn rms_excursion(c: &[f64]) -> f64 {
    (c.iter().map(|v| (v - c[0]).powi(2)).sum::<f64>() / c.len().max(1) as f64).sqrt()
}

/// The time of the last frame at which a surface or the throttle changed.
fn last_input_change(r: &Recording, time: &[f64]) -> Result<f64, ReplayError> {
    let inputs: Vec<Vec<f64>> = r
        .columns
        .iter()
        .filter(|c| c.ends_with("_rad") && c.starts_with('d') || *c == "throttle")
        .map(|c| r.column(c))
        .collect::<Result<_, _>>()?;
    let last = (1..time.len()).rev().find(|&k| inputs.iter().any(|c| (c[k] - c[k - 1]).abs() > 1e-12)).unwrap_or(0);
    Ok(time[last])
}

/// The mode of `signal` nearest the linear model's, identified over `window_s` of free response
/// resampled at about `rate_hz`.
#[allow(clippy::too_many_arguments)]
fn identify(
    r: &Recording,
    time: &[f64],
    from_s: f64,
    signal: &str,
    mode: &str,
    window_s: f64,
    rate_hz: f64,
    linear: Option<ModeEstimate>,
) -> Result<ModeComparison, ReplayError> {
    let y = r.column(signal)?;
    let dt = (time[time.len() - 1] - time[0]) / (time.len() - 1).max(1) as f64;
    let stride = ((1.0 / rate_hz) / dt).round().max(1.0) as usize;
    let samples: Vec<f64> = time
        .iter()
        .zip(&y)
        .filter(|(t, _)| **t > from_s + 0.25 && **t <= from_s + 0.25 + window_s)
        .map(|(_, v)| *v)
        .step_by(stride)
        .collect();
    let identified = match (linear, matrix_pencil(&samples, dt * stride as f64, 10)) {
        (Some(l), Ok(p)) => {
            let target = Complex::new(
                -l.damping_ratio * l.frequency_rad_s,
                l.frequency_rad_s * (1.0 - l.damping_ratio.powi(2)).max(0.0).sqrt(),
            );
            closest(&p, target).map(ModeEstimate::from)
        }
        _ => None,
    };
    Ok(ModeComparison { mode: mode.to_string(), signal: signal.to_string(), identified, linear })
}

impl Summary {
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n\n", self.title);
        for (what, rows) in [("peak excursion from trim", &self.peaks), ("RMS excursion from trim", &self.rms)] {
            let _ = writeln!(s, "| {what} | {} |", self.levels.join(" | "));
            let _ = writeln!(s, "| --- |{}", " ---: |".repeat(self.levels.len()));
            for (label, values) in rows {
                let cells: Vec<String> = values.iter().map(|v| v.map_or("-".into(), |v| format!("{v:.4}"))).collect();
                let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
            }
            s.push('\n');
        }
        let unidentified = if self.forced_by.is_some() { "not identified" } else { "not excited" };
        let cell = |m: Option<ModeEstimate>| {
            m.map_or((unidentified.to_string(), "-".to_string()), |m| {
                (format!("{:.3}", m.frequency_rad_s), format!("{:.3}", m.damping_ratio))
            })
        };
        for (run, model, modes) in
            [("dynamic run", "linear model", &self.modes), ("closed-loop run", "closed loop", &self.closed_loop_modes)]
        {
            if modes.is_empty() {
                continue;
            }
            let _ = match &self.forced_by {
                Some(by) => writeln!(
                    s,
                    "Modes of the {model} at trim; none identified in the {run}: {by} forces it throughout, so it \
                        has no free response to fit:\n"
                ),
                None => writeln!(
                    s,
                    "Modes of the {run}, identified (matrix pencil) in its free response from t = {:.2} s, beside \
                        the {model} at trim:\n",
                    self.free_from_s
                ),
            };
            let _ = writeln!(
                s,
                "| mode | signal | identified w (rad/s) | identified zeta | linear w (rad/s) | linear zeta |"
            );
            let _ = writeln!(s, "| --- | --- | ---: | ---: | ---: | ---: |");
            for m in modes {
                let (iw, iz) = cell(m.identified);
                let (lw, lz) = cell(m.linear);
                let _ = writeln!(s, "| {} | {} | {iw} | {iz} | {lw} | {lz} |", m.mode, m.signal);
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording of 60 frames whose lateral states move by `lateral` (0: a symmetric manoeuvre).
    fn recording(lateral: f64) -> Recording {
        let mut csv =
            String::from("time_s,alpha_rad,q_rad_s,nz_g,theta_rad,h_m,eta1,beta_rad,p_rad_s,r_rad_s,phi_rad,ny_g\n");
        for k in 0..60 {
            let (t, w) = (k as f64 / 120.0, (k as f64 * 0.3).sin());
            let l = lateral * w;
            let _ = writeln!(
                csv,
                "{t},{},{},{},0.02,10000,{},{l},{l},{l},{l},{l}",
                0.02 + 1e-3 * w,
                1e-3 * w,
                1.0 + 0.01 * w,
                0.1 * w
            );
        }
        Recording::parse(&csv).unwrap()
    }

    fn labels(s: &Summary) -> Vec<&str> {
        s.peaks.iter().map(|(l, _)| l.as_str()).collect()
    }

    #[test]
    fn the_lateral_rows_and_the_dutch_roll_come_only_with_a_lateral_manoeuvre() {
        let longitudinal = ["alpha (deg)", "q (deg/s)", "nz (g)", "theta (deg)", "h (m)", "eta1"];
        // Rounding in the lateral states (a symmetric manoeuvre) is not a lateral manoeuvre.
        let symmetric = recording(1e-10);
        let s = summarize("doublet", &[("dynamic", &symmetric)], &[], None, None).unwrap();
        assert_eq!(labels(&s), longitudinal);
        assert!(s.modes.iter().all(|m| m.mode != "dutch roll"));
        let lateral = recording(1e-3);
        let s = summarize("rudder", &[("dynamic", &lateral)], &[], None, None).unwrap();
        let lateral_rows = ["beta (deg)", "p (deg/s)", "r (deg/s)", "phi (deg)", "ny (g)"];
        assert_eq!(labels(&s), [&longitudinal[..], &lateral_rows[..]].concat());
        assert_eq!(s.rms.len(), s.peaks.len());
        assert!(s.modes.iter().any(|m| m.mode == "dutch roll" && m.signal == "r_rad_s"));
    }

    #[test]
    fn a_run_forced_throughout_has_no_mode_identified() {
        let poles = [Pole { re: -0.8, im: 2.3, label: "short period".into() }];
        let run = recording(1e-3);
        let free = summarize("rudder", &[("dynamic", &run)], &poles, None, None).unwrap();
        assert!(free.markdown().contains("free response from t = "));
        let forced = summarize("turbulence", &[("dynamic", &run)], &poles, None, Some("JSBSim's turbulence")).unwrap();
        assert!(forced.modes.iter().all(|m| m.identified.is_none()), "{:?}", forced.modes);
        let short = forced.modes.iter().find(|m| m.mode == "short period").unwrap();
        assert_eq!(short.linear, Some(ModeEstimate::from(poles[0].value())));
        let md = forced.markdown();
        assert!(
            md.contains("JSBSim's turbulence forces it throughout") && md.contains("| not identified | - |"),
            "{md}"
        );
        assert!(!md.contains("not excited"), "{md}");
    }
}
