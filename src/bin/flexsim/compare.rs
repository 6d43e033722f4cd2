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

use crate::fly::{BridgeSetup, FlyOptions, RunLaw, RunStopped, default_csv, script_aircraft, script_sets_turbulence};

/// `<stem>-dynamic-control.csv` beside `<stem>-dynamic.csv`.
fn closed_loop_csv(dynamic: &Path) -> String {
    let stem = dynamic.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    format!("{stem}-control.csv")
}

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
    law: Option<RunLaw>,
) -> Result<Written> {
    let conf = script_aircraft(script)?;
    let m = AircraftModel::load_named(aircraft_dir, &conf)
        .with_context(|| format!("loading {conf}, the aircraft of {}", script.display()))?;
    let zeta = damping.resolve(&m)?;
    let levels = [Level::Rigid, Level::QuasiStatic, Level::Dynamic];
    let mut runs: Vec<(String, PathBuf, Level, Option<RunLaw>)> =
        levels.iter().map(|l| (l.name().to_string(), default_csv(out_dir, script, *l), *l, None)).collect();
    if let Some(law) = &law {
        let stem = default_csv(out_dir, script, Level::Dynamic);
        runs.push((
            "closed loop".into(),
            stem.with_file_name(closed_loop_csv(&stem)),
            Level::Dynamic,
            Some(law.clone()),
        ));
    }
    let mut csvs = Vec::new();
    let mut stopped = Vec::new();
    for (name, out, level, control) in runs.iter().cloned() {
        eprintln!("flexsim compare: flying {} ({name})", script.display());
        let opts = FlyOptions { level, zeta: zeta.clone(), trim: false, eta_bound: None, rate_hz: None, control };
        match bridge.fly(script, &out, &opts) {
            Ok(_) => {}
            // An open-loop run of a fluttering configuration diverges: what it flew is the result.
            Err(e) if e.downcast_ref::<RunStopped>().is_some() && name != "closed loop" => {
                eprintln!("flexsim compare: the {name} run stopped; comparing the frames it flew ({e:#})");
                stopped.push(name.clone());
            }
            Err(e) => return Err(e),
        }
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
    let mut coupled = CoupledModel::new(&m, zeta.clone(), Level::Dynamic)?;
    coupled.thrust = ThrustCoupling::BodyAxis;
    let poles = analyse(&coupled)?.poles;
    let closed = match &law {
        Some(law) => {
            let actuators = flexsim::control::actuator::Actuators::load(aircraft_dir)?;
            Some(flexsim::control::closed_loop_poles(&m, zeta, &actuators, &law.law)?.1)
        }
        None => None,
    };
    let stem = script.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
    let title = match &law {
        Some(_) => format!("{stem}: {conf} rigid, quasi-static, dynamic open and closed loop"),
        None => format!("{stem}: {conf} rigid, quasi-static and dynamic"),
    };
    let named: Vec<(&str, &Recording)> = runs.iter().map(|r| r.0.as_str()).zip(&recordings).collect();
    let forced = script_sets_turbulence(script)?.then_some("JSBSim's turbulence");
    let summary = summary::summarize(&title, &named, &poles, closed.as_deref(), forced)?;
    let mut markdown = summary.markdown();
    for name in &stopped {
        let frames = recordings[runs.iter().position(|r| &r.0 == name).expect("a run")].rows.len();
        markdown.push_str(&format!(
            "The {name} run stopped after {frames} frames (the flexible state diverged): its figures are those of \
             the frames it flew.\n"
        ));
    }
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
    args.push(runs.iter().map(|r| r.0.as_str()).collect::<Vec<_>>().join(","));
    for c in &csvs {
        args.push(std::path::absolute(c)?.display().to_string());
    }
    bridge.bridge(&args)?;
    Ok(Written { csvs, figure, summary: summary_path, markdown })
}
