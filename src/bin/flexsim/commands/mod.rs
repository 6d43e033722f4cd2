//! One handler per command: each takes the aircraft folder and its arguments (`crate::args`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use flexsim::model::AircraftModel;

use crate::args::{Cli, Command};

mod analyses;
mod campaign;
mod control;
mod flightgear;
mod runs;
mod serving;
mod tools;

/// Runs the command the line asked for.
pub fn run(cli: Cli) -> Result<()> {
    let dir = aircraft_dir(&cli.aircraft_dir);
    match cli.command {
        Command::Model(a) => analyses::model(dir, a),
        Command::Trim(a) => analyses::trim(dir, a),
        Command::Fly(a) => runs::fly(dir, a),
        Command::Modes(a) => analyses::modes(dir, a),
        Command::Control(c) => control::run(dir, c),
        Command::Results => analyses::results(dir),
        Command::Compare(a) => runs::compare(dir, a),
        Command::Campaign(a) => campaign::campaign(dir, a),
        Command::Convergence(a) => runs::convergence(dir, a),
        Command::Replay(a) => analyses::replay(dir, a),
        Command::Linearize(a) => analyses::linearize(dir, a),
        Command::Serve(a) => serving::serve(dir, a),
        Command::ServeNative(a) => serving::serve_native(dir, a),
        Command::FlightGear(a) => flightgear::flightgear(dir, a),
        Command::Bench(a) => tools::bench(dir, a),
        Command::BenchCampaign(a) => campaign::bench_campaign(dir, a),
        Command::BenchHosts(a) => tools::bench_hosts(dir, a),
        Command::GenAircraft(a) => tools::gen_aircraft(dir, a),
        Command::RigidForces(a) => tools::rigid_forces(dir, a),
    }
}

pub fn aircraft_dir(cli: &Option<PathBuf>) -> PathBuf {
    if let Some(dir) = cli {
        return dir.clone();
    }
    let here = PathBuf::from("aircraft");
    if here.is_dir() { here } else { PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft") }
}

pub fn load(dir: &Path, conf: &str) -> Result<AircraftModel> {
    AircraftModel::load_named(dir, conf).with_context(|| format!("loading configuration {conf} from {}", dir.display()))
}

pub fn print_json(v: &impl serde::Serialize) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}
