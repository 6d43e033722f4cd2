//! The commands that fly JSBSim through the bridge: `fly`, `compare`, `convergence`.

use std::path::{Path, PathBuf};

use anyhow::Result;

use flexsim::flex::Level;
use flexsim::reference::analysis::DampingChoice;

use super::{load, print_json};
use crate::args::*;
use crate::{compare, fly, rates};

pub fn fly(dir: PathBuf, a: FlyArgs) -> Result<()> {
    let FlyArgs { script, level, damping, out, trim, eta_bound, rate_hz, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let level: Level = level.into();
    let zeta = match &damping {
        DampingChoice::Stable => Vec::new(),
        choice => {
            let conf = fly::script_aircraft(&script)?;
            choice.resolve(&load(&dir, &conf)?)?
        }
    };
    let out = out.unwrap_or_else(|| fly::default_csv(Path::new("runs"), &script, level));
    let result = bridge.fly(&script, &out, &fly::FlyOptions { level, zeta, trim, eta_bound, rate_hz })?;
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
    let CompareArgs { script, out, damping, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let w = compare::compare(&dir, &bridge, &script, &out, &damping)?;
    println!("{}", w.markdown);
    println!("figure:  {}\nsummary: {}", w.figure.display(), w.summary.display());
    for c in &w.csvs {
        println!("csv:     {}", c.display());
    }
    Ok(())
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
