//! What a control engineer reads about a law on its design model: the closed loop's poles beside
//! the open loop's, the figures the targets are stated in, and the robustness cases.

use std::fmt::Write;

use crate::control::closed_loop::Case;
use crate::reference::poles::Pole;

/// The closed loop's figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// The largest real part of any closed-loop pole (1/s): stable when negative.
    pub max_real_1_s: f64,
    /// The least damping ratio of the poles labelled a flexible mode.
    pub min_flexible_zeta: f64,
    pub short_period_zeta: Option<f64>,
    pub dutch_roll_zeta: Option<f64>,
    pub robustness: Vec<Case>,
    /// Every pole in the left half plane and every robustness case stable.
    pub stable_and_robust: bool,
}

/// The least-damped pole of a label.
pub fn least_damped(poles: &[Pole], label: &str) -> Option<f64> {
    poles.iter().filter(|p| p.label == label).map(Pole::damping_ratio).reduce(f64::min)
}

pub fn summarize(closed: &[Pole], robustness: Vec<Case>) -> Summary {
    let max_real_1_s = closed.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
    let min_flexible_zeta = closed
        .iter()
        .filter(|p| p.label.starts_with("flexible mode"))
        .map(Pole::damping_ratio)
        .fold(f64::INFINITY, f64::min);
    let stable_and_robust = max_real_1_s < 0.0 && robustness.iter().all(|c| c.stable);
    Summary {
        max_real_1_s,
        min_flexible_zeta,
        short_period_zeta: least_damped(closed, "short period"),
        dutch_roll_zeta: least_damped(closed, "dutch roll"),
        robustness,
        stable_and_robust,
    }
}

/// The rigid and flexible poles (not the lags, not the actuators; one of each pair), open loop
/// beside closed loop, then the robustness cases.
pub fn table(open: &[Pole], closed: &[Pole], s: &Summary) -> String {
    let shown = |p: &&Pole| p.im >= 0.0 && !["lag", "actuator", "filter"].contains(&p.label.as_str());
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<18} {:>10} {:>10} {:>8}   {:>10} {:>10} {:>8}",
        "mode", "open re", "open im", "zeta", "closed re", "closed im", "zeta"
    );
    let mut labels: Vec<&str> = Vec::new();
    for p in open.iter().chain(closed).filter(shown) {
        if !labels.contains(&p.label.as_str()) {
            labels.push(&p.label);
        }
    }
    labels.sort_by_key(|l| {
        (!l.starts_with("flexible"), l.strip_prefix("flexible mode ").and_then(|k| k.parse::<u32>().ok()), *l)
    });
    for label in labels {
        let o: Vec<&Pole> = open.iter().filter(shown).filter(|p| p.label == label).collect();
        let c: Vec<&Pole> = closed.iter().filter(shown).filter(|p| p.label == label).collect();
        for i in 0..o.len().max(c.len()) {
            let cell = |p: Option<&&Pole>| match p {
                Some(p) => format!("{:>10.4} {:>10.4} {:>8.4}", p.re, p.im, p.damping_ratio()),
                None => format!("{:>10} {:>10} {:>8}", "", "", ""),
            };
            let _ = writeln!(out, "{:<18} {}   {}", if i == 0 { label } else { "" }, cell(o.get(i)), cell(c.get(i)));
        }
    }
    let filter: Vec<&Pole> = closed.iter().filter(|p| p.label == "filter").collect();
    if let Some(slowest) = filter.iter().max_by(|a, b| a.re.total_cmp(&b.re)) {
        let _ = writeln!(
            out,
            "(the law's filter: {} poles, the slowest at {:.4} {:+.4}i; lags and actuators not shown)",
            filter.len(),
            slowest.re,
            slowest.im.abs()
        );
    }
    let _ = writeln!(
        out,
        "\nclosed loop: largest real part {:.4} 1/s, least flexible damping ratio {:.4}",
        s.max_real_1_s, s.min_flexible_zeta
    );
    let _ = writeln!(out, "\nrobustness (closed loop on the design model):");
    for c in &s.robustness {
        let _ = writeln!(
            out,
            "  {:<24} largest real part {:>9.4} 1/s  {}",
            c.case,
            c.max_real_1_s,
            if c.stable { "stable" } else { "UNSTABLE" }
        );
    }
    out
}
