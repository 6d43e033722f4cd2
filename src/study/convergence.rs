//! How a JSBSim run's difference from the reference model falls with the frame rate: one script
//! flown at several rates, each replayed ([`crate::study::replay`]); per state, the fraction of its
//! excursion at each rate and the order fitted over the rates from [`ORDER_FROM_HZ`] up. Pure:
//! replay results in, a table out (`flexsim convergence` flies and replays).

use std::fmt::Write;

use crate::study::replay::StateComparison;

/// The order is fitted over these rates and above (the 60-480 Hz; at 30 Hz a conf3
/// frame is a fifth of the first mode's period, outside the asymptotic range).
pub const ORDER_FROM_HZ: f64 = 60.0;

/// A state that stops falling below this fraction of its excursion has reached the floor of
/// JSBSim's own arithmetic on its planet (docs/coupling.md: V and h stay at 3e-5 to 7e-5 from
/// 120 Hz on, whatever the coupling does), where an order says nothing about the exchange.
pub const FLOOR: f64 = 1e-4;

/// The states the table shows (every state is in the JSON).
pub const SHOWN: [&str; 8] = ["V", "alpha", "q", "theta", "h", "nz", "eta1", "dM"];

/// One state across the rates.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StateConvergence {
    pub state: String,
    pub unit: String,
    /// RMS difference over peak excursion at each rate (0: did not move).
    pub fractions: Vec<f64>,
    /// The least-squares slope of log(fraction) against log(dt) over the rates from
    /// [`ORDER_FROM_HZ`] (None when the state did not move at one of them).
    pub order: Option<f64>,
    /// Whether it stopped falling (less than halved over the last doubling of the rate) below
    /// [`FLOOR`]: an order that says nothing of the coupling.
    pub at_floor: bool,
}

/// One script at several rates.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Convergence {
    pub conf: String,
    pub script: String,
    pub level: String,
    pub rates_hz: Vec<f64>,
    pub states: Vec<StateConvergence>,
    /// The state with the largest fraction at each rate, and that fraction.
    pub worst: Vec<(String, f64)>,
    /// The lowest order among the states above the floor.
    pub lowest_order: Option<(String, f64)>,
}

impl Convergence {
    /// From each rate's replay (the same states in the same order at every rate).
    pub fn new(conf: &str, script: &str, level: &str, rates_hz: &[f64], runs: &[Vec<StateComparison>]) -> Convergence {
        let first = runs.first().map(Vec::as_slice).unwrap_or_default();
        let fitted: Vec<usize> = (0..rates_hz.len()).filter(|&i| rates_hz[i] >= ORDER_FROM_HZ).collect();
        let states: Vec<StateConvergence> = first
            .iter()
            .enumerate()
            .map(|(j, s)| {
                let fractions: Vec<f64> = runs.iter().map(|r| r[j].fraction).collect();
                let points: Vec<(f64, f64)> = fitted
                    .iter()
                    .map(|&i| ((1.0 / rates_hz[i]).ln(), fractions[i]))
                    .filter(|(_, f)| *f > 0.0)
                    .map(|(x, f)| (x, f.ln()))
                    .collect();
                let order = (points.len() == fitted.len() && points.len() >= 2).then(|| slope(&points));
                let at_floor = match fractions.as_slice() {
                    [.., before, last] => *last < FLOOR && *before < 2.0 * *last,
                    _ => false,
                };
                StateConvergence { state: s.state.clone(), unit: s.unit.clone(), fractions, order, at_floor }
            })
            .collect();
        let worst = runs
            .iter()
            .map(|r| {
                crate::study::replay::worst(r).map_or((String::from("none"), 0.0), |w| (w.state.clone(), w.fraction))
            })
            .collect();
        let lowest_order = states
            .iter()
            .filter(|s| !s.at_floor)
            .filter_map(|s| s.order.map(|o| (s.state.clone(), o)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        Convergence {
            conf: conf.into(),
            script: script.into(),
            level: level.into(),
            rates_hz: rates_hz.to_vec(),
            states,
            worst,
            lowest_order,
        }
    }

    /// The table: rates down, [`SHOWN`] across, in % of each state's excursion; the fitted
    /// orders last; then which states sit at the floor.
    pub fn markdown(&self) -> String {
        let shown: Vec<&StateConvergence> =
            SHOWN.iter().filter_map(|n| self.states.iter().find(|s| s.state == *n)).collect();
        let mut t = format!(
            "{} {}, {} level: RMS difference from the reference model, % of each state's excursion\n\n",
            self.conf, self.script, self.level
        );
        let _ = writeln!(
            t,
            "| rate | {} | worst state |",
            shown.iter().map(|s| s.state.as_str()).collect::<Vec<_>>().join(" | ")
        );
        let _ = writeln!(t, "| --- |{} --- |", " ---: |".repeat(shown.len()));
        for (i, hz) in self.rates_hz.iter().enumerate() {
            let cells: Vec<String> = shown.iter().map(|s| percent(s.fractions[i])).collect();
            let (w, f) = &self.worst[i];
            let _ = writeln!(t, "| {hz} Hz | {} | {w} {} |", cells.join(" | "), percent(*f));
        }
        let orders: Vec<String> = shown
            .iter()
            .map(|s| s.order.map_or("-".into(), |o| if s.at_floor { format!("({o:.2})") } else { format!("{o:.2}") }))
            .collect();
        let _ = writeln!(
            t,
            "| order, {ORDER_FROM_HZ}-{} Hz | {} | |",
            self.rates_hz.last().copied().unwrap_or(0.0),
            orders.join(" | ")
        );
        let floor: Vec<&str> =
            self.states.iter().filter(|s| s.at_floor && s.order.is_some()).map(|s| s.state.as_str()).collect();
        match &self.lowest_order {
            Some((state, order)) => {
                let _ = write!(
                    t,
                    "\nLowest order over the {} states that moved and stay above {} of their excursion: {order:.2} \
                        ({state}).",
                    self.states.iter().filter(|s| s.order.is_some() && !s.at_floor).count(),
                    FLOOR
                );
            }
            None => t.push_str("\nNo state stays above the floor."),
        }
        if !floor.is_empty() {
            let _ = write!(
                t,
                " Stopped falling below {FLOOR} of their excursion, at the floor of JSBSim's arithmetic on its planet \
                    (order in brackets): {}.",
                floor.join(", ")
            );
        }
        t.push('\n');
        t
    }
}

fn percent(f: f64) -> String {
    if f == 0.0 { "still".into() } else { format!("{:.4} %", 100.0 * f) }
}

/// The least-squares slope through (x, y).
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(name: &str, fraction: f64) -> StateComparison {
        StateComparison {
            state: name.into(),
            unit: "rad".into(),
            rms_difference: fraction,
            peak_excursion: 1.0,
            fraction,
        }
    }

    #[test]
    fn a_second_order_error_has_order_two_and_a_floor_is_named() {
        let rates = [30.0, 60.0, 120.0, 240.0, 480.0];
        let runs: Vec<Vec<StateComparison>> = rates
            .iter()
            .map(|hz| vec![state("alpha", 3.6 / (hz * hz)), state("h", 5e-5 + 1e-6 * 30.0 / hz), state("beta", 0.0)])
            .collect();
        let c = Convergence::new("conf1", "x", "dynamic", &rates, &runs);
        let alpha = &c.states[0];
        assert!((alpha.order.unwrap() - 2.0).abs() < 1e-9 && !alpha.at_floor);
        assert!(c.states[1].at_floor && c.states[2].order.is_none());
        assert_eq!(c.lowest_order.as_ref().map(|(s, _)| s.as_str()), Some("alpha"));
        assert_eq!(c.worst[0].0, "alpha");
        let md = c.markdown();
        assert!(
            md.contains("| 120 Hz |")
                && md.contains("order, 60-480 Hz")
                && md.contains("Stopped falling")
                && md.contains(": h."),
            "{md}"
        );
    }
}
