//! The commands that fly JSBSim through the bridge: `fly`, `compare`, `convergence`.

use std::path::{Path, PathBuf};

use anyhow::Result;

use flexsim::flex::Level;
use flexsim::reference::analysis::DampingChoice;

use super::{load, print_json};
use crate::args::*;
use crate::{compare, fly, rates};

pub fn fly(dir: PathBuf, a: FlyArgs) -> Result<()> {
    let FlyArgs { script, level, damping, out, trim, eta_bound, rate_hz, control, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let level: Level = level.into();
    let zeta = match &damping {
        DampingChoice::Stable => Vec::new(),
        choice => {
            let conf = fly::script_aircraft(&script)?;
            choice.resolve(&load(&dir, &conf)?)?
        }
    };
    let control = match &control {
        Some(path) => Some(run_law(&dir, path, &script, level, rate_hz)?),
        None => None,
    };
    let out = out.unwrap_or_else(|| fly::default_csv(Path::new("runs"), &script, level));
    let result = bridge.fly(&script, &out, &fly::FlyOptions { level, zeta, trim, eta_bound, rate_hz, control })?;
    println!(
        "flexsim fly: {} frames of {} at the {} level: {}",
        result["frames"],
        result["conf"].as_str().unwrap_or("?"),
        level.name(),
        out.display()
    );
    if let Some(passed) = result.get("eta_bound_passed").filter(|p| !p.is_null()) {
        println!(
            "flexsim fly: eta{} passed the bound {} at t = {} s: the flexible state diverges",
            passed["mode"], result["eta_bound"], passed["time_s"]
        );
    }
    Ok(())
}

pub fn compare(dir: PathBuf, a: CompareArgs) -> Result<()> {
    let CompareArgs { script, out, damping, control, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let law = match &control {
        Some(path) => Some(run_law(&dir, path, &script, Level::Dynamic, None)?),
        None => None,
    };
    let w = compare::compare(&dir, &bridge, &script, &out, &damping, law)?;
    println!("{}", w.markdown);
    println!("figure:  {}\nsummary: {}", w.figure.display(), w.summary.display());
    for c in &w.csvs {
        println!("csv:     {}", c.display());
    }
    Ok(())
}

/// A law for flying `script` at `level` (and `rate_hz`, else the script's rate): the script's
/// aircraft, the frame time and the actuators checked before anything flies.
fn run_law(dir: &Path, path: &Path, script: &Path, level: Level, rate_hz: Option<f64>) -> Result<fly::RunLaw> {
    if level != Level::Dynamic {
        anyhow::bail!(
            "--control runs at the dynamic level (the law measures the modes), not at {}: drop --level",
            level.name()
        );
    }
    let m = load(dir, &fly::script_aircraft(script)?)?;
    let dt = match rate_hz {
        Some(hz) => 1.0 / hz,
        None => fly::script_dt(script)?,
    };
    let law = super::control::law_for(&flexsim::control::actuator::Actuators::load(dir)?, path, Some(&m), Some(dt))?;
    Ok(fly::RunLaw { law, file: std::path::absolute(path)? })
}

pub fn convergence(dir: PathBuf, a: ConvergenceArgs) -> Result<()> {
    let ConvergenceArgs { confs, script, rates_hz, level, out, json, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let plan = rates::Plan { confs: &confs, script: &script, rates_hz: &rates_hz, level: level.into() };
    let tables = rates::convergence(&dir, &bridge, &plan, &out)?;
    if json {
        print_json(&tables)?;
    } else {
        println!("{}", tables.iter().map(|t| t.markdown()).collect::<Vec<_>>().join("\n"));
    }
    Ok(())
}
