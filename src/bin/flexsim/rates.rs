//! `flexsim convergence`: one script per configuration flown at several frame rates and each run
//! replayed through the reference model; the table of how the difference falls
//! (`flexsim::study::convergence`), as Markdown and JSON.

use std::path::Path;

use anyhow::{Context, Result};

use flexsim::flex::Level;
use flexsim::model::AircraftModel;
use flexsim::reference::coupled::CoupledModel;
use flexsim::study::convergence::Convergence;
use flexsim::study::replay::{Recording, StateComparison, replay};

use crate::fly::{BridgeSetup, FlyOptions};

/// What to fly: `scripts/<conf>_<script>.xml` for each configuration at each rate.
pub struct Plan<'a> {
    pub confs: &'a [String],
    pub script: &'a str,
    pub rates_hz: &'a [f64],
    pub level: Level,
}

/// Flies and replays the plan, the CSVs into `out`; one table per configuration. Each replay runs
/// beside the next flight (a 20 s replay costs about what a 480 Hz flight does).
pub fn convergence(aircraft_dir: &Path, bridge: &BridgeSetup, plan: &Plan, out: &Path) -> Result<Vec<Convergence>> {
    if plan.rates_hz.len() < 2 {
        anyhow::bail!("--rates-hz {:?}: give at least two frame rates", plan.rates_hz);
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let models = plan
        .confs
        .iter()
        .map(|c| AircraftModel::load_named(aircraft_dir, c).with_context(|| format!("loading {c}")))
        .collect::<Result<Vec<_>>>()?;
    let mut tables = Vec::new();
    for m in &models {
        let script = bridge.root.join("scripts").join(format!("{}_{}.xml", m.name, plan.script));
        let runs: Vec<Vec<StateComparison>> = std::thread::scope(|scope| -> Result<Vec<Vec<StateComparison>>> {
            let mut replays = Vec::new();
            for hz in plan.rates_hz {
                let csv = out.join(format!("{}_{}-{}-{hz}hz.csv", m.name, plan.script, plan.level.name()));
                eprintln!("flexsim convergence: flying {} at {hz} Hz", script.display());
                bridge.fly(
                    &script,
                    &csv,
                    &FlyOptions {
                        level: plan.level,
                        zeta: Vec::new(),
                        trim: false,
                        eta_bound: None,
                        rate_hz: Some(*hz),
                        control: None,
                    },
                )?;
                replays.push(scope.spawn(move || -> Result<Vec<StateComparison>> {
                    let text = std::fs::read_to_string(&csv).with_context(|| format!("reading {}", csv.display()))?;
                    let coupled = CoupledModel::as_jsbsim_flies(m, m.damping_stable.clone(), plan.level)?;
                    replay(&coupled, &Recording::parse(&text)?).with_context(|| format!("replaying {}", csv.display()))
                }));
            }
            replays.into_iter().map(|h| h.join().map_err(|_| anyhow::anyhow!("a replay panicked"))?).collect()
        })?;
        tables.push(Convergence::new(&m.name, plan.script, plan.level.name(), plan.rates_hz, &runs));
    }
    let markdown: String = tables.iter().map(|t| t.markdown()).collect::<Vec<_>>().join("\n");
    std::fs::write(out.join("convergence.md"), &markdown)
        .with_context(|| format!("writing {}", out.join("convergence.md").display()))?;
    std::fs::write(out.join("convergence.json"), serde_json::to_string_pretty(&tables)?)
        .with_context(|| format!("writing {}", out.join("convergence.json").display()))?;
    Ok(tables)
}
