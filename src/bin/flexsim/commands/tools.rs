//! Benchmarks and developer tools: `bench`, `bench-hosts`, `gen-aircraft`, `rigid-forces`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::{load, print_json};
use crate::args::*;
use crate::{bench, devtools, fly};

pub fn bench(dir: PathBuf, a: BenchArgs) -> Result<()> {
    let BenchArgs { conf, script, frames, repeat, profile, side_by_side, json, bridge } = a;
    let m = load(&dir, &conf)?;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let script = script.unwrap_or_else(|| bridge.root.join("scripts").join(format!("{}_elevator_doublet.xml", m.name)));
    let b = bench::jsbsim(&bridge, &script, frames, repeat, bench::Extras { profile, side_by_side })?;
    if json {
        print_json(&b)?;
    } else {
        print!("{}", bench::jsbsim_table(&b));
    }
    Ok(())
}

pub fn bench_hosts(dir: PathBuf, a: BenchHostsArgs) -> Result<()> {
    let BenchHostsArgs { sessions, frames, paced_sessions, rate_hz, paced_seconds, abuse, json, idle } = a;
    let mut loads: Vec<(usize, bench::Pace)> =
        sessions.iter().map(|&n| (n, bench::Pace::Lockstep { frames })).collect();
    if paced_sessions > 0 {
        loads.push((paced_sessions, bench::Pace::Rate { rate_hz, seconds: paced_seconds }));
    }
    if let Some(hz) = abuse {
        loads.push((1, bench::Pace::Abused { frames, rate_hz: (hz != 0.0).then_some(hz) }));
    }
    let rows = bench::hosts(&dir, idle.daemon(), &loads)?;
    if json {
        print_json(&serde_json::json!({ "idle": idle.describe(), "loads": rows }))?;
    } else {
        print!("{}", bench::hosts_table(&rows, &idle.describe()));
    }
    Ok(())
}

pub fn gen_aircraft(dir: PathBuf, a: GenAircraftArgs) -> Result<()> {
    let GenAircraftArgs { out, native_listener_host, native_state_port, native_loads_port } = a;
    let root = out.unwrap_or_else(|| dir.parent().map(Path::to_path_buf).unwrap_or_default());
    let sockets = flexsim::jsbsim::realtime::NativeSockets {
        listener_host: native_listener_host,
        state_port: native_state_port,
        loads_port: native_loads_port,
    };
    devtools::gen_aircraft(&dir, &root, &sockets)?;
    Ok(())
}

pub fn rigid_forces(dir: PathBuf, a: RigidForcesArgs) -> Result<()> {
    let RigidForcesArgs { conf, state_json } = a;
    let m = load(&dir, &conf)?;
    let s: devtools::StateInput = serde_json::from_str(&state_json).context("--state-json")?;
    print_json(&devtools::rigid_forces(&m, &s)?)?;
    Ok(())
}
