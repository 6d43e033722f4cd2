//! `flexsim compare`: one JSBSim script flown rigid, quasi-static and dynamic; the three CSVs,
//! the figure (drawn by the bridge with matplotlib) and the summary (`study`) beside the linear
//! model's poles.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use flexsim::flex::Level;
use flexsim::model::AircraftModel;
use flexsim::reference::analysis::{DampingChoice, analyse};
use flexsim::reference::coupled::CoupledModel;
use flexsim::reference::rigid::ThrustCoupling;
use flexsim::study::replay::Recording;
use flexsim::study::summary;

use crate::fly::{BridgeSetup, FlyOptions, default_csv, script_aircraft};

/// What a comparison wrote.
pub struct Written {
    pub csvs: Vec<PathBuf>,
    pub figure: PathBuf,
    pub summary: PathBuf,
    pub markdown: String,
}

pub fn compare(
    aircraft_dir: &Path,
    bridge: &BridgeSetup,
    script: &Path,
    out_dir: &Path,
    damping: &DampingChoice,
) -> Result<Written> {
    let conf = script_aircraft(script)?;
    let m = AircraftModel::load_named(aircraft_dir, &conf)
        .with_context(|| format!("loading {conf}, the aircraft of {}", script.display()))?;
    let zeta = damping.resolve(&m)?;
    let levels = [Level::Rigid, Level::QuasiStatic, Level::Dynamic];
    let mut csvs = Vec::new();
    for level in levels {
        let out = default_csv(out_dir, script, level);
        eprintln!("flexsim compare: flying {} at the {} level", script.display(), level.name());
        bridge.fly(
            script,
            &out,
            &FlyOptions { level, zeta: zeta.clone(), trim: false, eta_bound: None, rate_hz: None },
        )?;
        csvs.push(out);
    }
    let recordings = csvs
        .iter()
        .map(|p| {
            std::fs::read_to_string(p)
                .map_err(anyhow::Error::from)
                .and_then(|t| Ok(Recording::parse(&t)?))
                .with_context(|| format!("reading {}", p.display()))
        })
        .collect::<Result<Vec<_>>>()?;

    // JSBSim's equations have thrust in the alpha equation: the linear model should too.
    let mut coupled = CoupledModel::new(&m, zeta, Level::Dynamic)?;
    coupled.thrust = ThrustCoupling::BodyAxis;
    let poles = analyse(&coupled)?.poles;
    let stem = script.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
    let title = format!("{stem}: {conf} rigid, quasi-static and dynamic");
    let runs: Vec<(&str, &Recording)> = levels.iter().map(|l| l.name()).zip(&recordings).collect();
    let summary = summary::summarize(&title, &runs, &poles)?;
    let markdown = summary.markdown();
    let summary_path = out_dir.join(format!("{stem}-summary.md"));
    std::fs::write(&summary_path, &markdown).with_context(|| format!("writing {}", summary_path.display()))?;
    let json_path = out_dir.join(format!("{stem}-summary.json"));
    std::fs::write(&json_path, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("writing {}", json_path.display()))?;

    let figure = out_dir.join(format!("{stem}.png"));
    let mut args = vec![
        "plot".to_string(),
        "--out".into(),
        std::path::absolute(&figure)?.display().to_string(),
        "--title".into(),
        title,
    ];
    args.push("--labels".into());
    args.push(levels.iter().map(|l| l.name()).collect::<Vec<_>>().join(","));
    for c in &csvs {
        args.push(std::path::absolute(c)?.display().to_string());
    }
    bridge.bridge(&args)?;
    Ok(Written { csvs, figure, summary: summary_path, markdown })
}
