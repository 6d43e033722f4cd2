//! `flexsim campaign SPEC.toml`: every file the spec names read and checked, its cases planned
//! (`flexsim::campaign`) and written to DIR/plan.json, then the Python bridge's campaign runner
//! (flexbridge.campaign) in this process's place: it flies the cases and writes the results.

use std::collections::BTreeMap;
use std::net::{TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};

use flexsim::campaign::plan::{self, Case, Resolved};
use flexsim::campaign::spec::{NO_LAW, Spec, for_conf};
use flexsim::campaign::theory::Prediction;
use flexsim::control::actuator::Actuators;
use flexsim::model::AircraftModel;

use super::control::law_for;
use crate::args::{BenchCampaignArgs, CampaignArgs};
use crate::fly;

/// How long a Dask scheduler has to accept a connection before the campaign says nobody answers.
const DASK_CONNECT: Duration = Duration::from_secs(5);

pub fn campaign(dir: PathBuf, a: CampaignArgs) -> Result<()> {
    let CampaignArgs { spec: spec_path, workers, dask, out, resume, plan_only, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let prepared = Prepared::read(&dir, &bridge.root, &spec_path)?;
    if let Some(address) = dask.as_deref().filter(|_| !plan_only) {
        check_dask(address)?;
    }
    if workers == Some(0) {
        bail!("--workers 0: give at least one worker process (default: the cores)");
    }
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("campaign-{}", prepared.stem)));
    let (out, plan_file) = prepared.write(&out, &bridge, bridge.transport())?;
    if plan_only {
        println!("flexsim campaign: {} cases planned in {}", prepared.cases.len(), plan_file.display());
        return Ok(());
    }
    let mut args = vec!["campaign".to_string(), out.display().to_string()];
    match (&dask, workers) {
        (Some(address), _) => args.extend(["--dask".to_string(), address.clone()]),
        (None, Some(n)) => args.extend(["--workers".to_string(), n.to_string()]),
        (None, None) => {}
    }
    if resume {
        args.push("--resume".into());
    }
    Err(bridge.exec(&args)).context("the campaign runner could not start")
}

/// `flexsim bench-campaign SPEC`: the whole campaign flown afresh for every transport and worker
/// count; its frames per second and the scaling over one worker (README, Performance).
pub fn bench_campaign(dir: PathBuf, a: BenchCampaignArgs) -> Result<()> {
    let BenchCampaignArgs { spec: spec_path, workers, transports, repeat, out, json, bridge } = a;
    let bridge = fly::BridgeSetup::find(&dir, bridge)?;
    let prepared = Prepared::read(&dir, &bridge.root, &spec_path)?;
    if workers.contains(&0) || repeat == 0 {
        bail!(
            "--workers has 0 or --repeat is 0: give worker counts and a repeat of 1 or more, e.g. --workers 1,2 --repeat 3"
        );
    }
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("bench-campaign-{}", prepared.stem)));
    // Rounds go through every count in turn, so that a slow minute of the machine falls on
    // each alike; each count's figure is its median over the rounds.
    let mut fps: BTreeMap<(usize, usize), Vec<f64>> = BTreeMap::new();
    // Where the time goes: the cases' own time summed, and the share of the workers' time
    // (workers x wall) spent in cases; the rest is the pool's start, writing and waiting.
    let mut in_cases: BTreeMap<(usize, usize), Vec<f64>> = BTreeMap::new();
    let mut busy: BTreeMap<(usize, usize), Vec<f64>> = BTreeMap::new();
    let mut last = BTreeMap::new();
    for _ in 0..repeat {
        for (t, &transport) in transports.iter().enumerate() {
            for (w, &n) in workers.iter().enumerate() {
                let folder = out.join(format!("{}-{n}w", transport.name()));
                if folder.exists() {
                    std::fs::remove_dir_all(&folder).with_context(|| format!("clearing {}", folder.display()))?;
                }
                let (folder, _) = prepared.write(&folder, &bridge, transport)?;
                let r = bridge.bridge(&[
                    "campaign".to_string(),
                    folder.display().to_string(),
                    "--workers".into(),
                    n.to_string(),
                ])?;
                let figure = |key: &str| r[key].as_f64().with_context(|| format!("the campaign reported no {key}"));
                let (cases_s, wall_s) = (figure("cases_wall_s")?, figure("wall_s")?);
                fps.entry((t, w)).or_default().push(figure("frames_per_s")?);
                in_cases.entry((t, w)).or_default().push(cases_s);
                busy.entry((t, w)).or_default().push(cases_s / (n as f64 * wall_s));
                last.insert((t, w), r);
            }
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut rows = Vec::new();
    for ((t, w), runs) in &fps {
        let r = &last[&(*t, *w)];
        let base = median(&fps[&(*t, 0)]);
        let key = (*t, *w);
        rows.push(serde_json::json!({
            "transport": transports[*t].name(), "workers": workers[*w], "cases": r["cases"], "failed": r["failed"],
            "idle": r["idle"], "pinned": r["workers_pinned"], "frames": r["frames"], "frames_per_s": median(runs),
            "frames_per_s_rounds": runs, "scaling": median(runs) / base,
            // scaling ~ (workers / base workers) x (busy / base busy) / case_time, exact round by
            // round and close for the medians: the cases' own slowdown beside each other (the
            // machine), and the time outside them (the pool).
            "busy": median(&busy[&key]), "busy_rounds": busy[&key],
            "case_time": median(&in_cases[&key]) / median(&in_cases[&(*t, 0)]), "cases_wall_s_rounds": in_cases[&key],
        }));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let report = serde_json::json!({ "spec": spec_path, "cores": cores, "repeat": repeat, "runs": rows });
    std::fs::write(out.join("bench.json"), serde_json::to_string_pretty(&report)? + "\n")?;
    if json {
        return super::print_json(&report);
    }
    println!(
        "| transport | workers | idle | cases | frames | frames/s (median of {repeat}) | each round | over {} worker(s) | \
         workers' time in cases | a case's time over {0} worker(s) |\n\
         |---|---:|---|---:|---:|---:|---|---:|---:|---:|",
        workers[0]
    );
    for r in &rows {
        let rounds: Vec<String> = r["frames_per_s_rounds"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|v| format!("{:.0}", v.as_f64().unwrap_or(f64::NAN)))
            .collect();
        let idle = match (r["idle"].as_str(), r["pinned"].as_bool()) {
            (Some(idle), Some(true)) => format!("{idle}, pinned"),
            (Some(idle), _) => idle.to_string(),
            (None, _) => "-".into(),
        };
        let number = |key: &str| r[key].as_f64().unwrap_or(f64::NAN);
        println!(
            "| {} | {} | {idle} | {} | {} | {:.0} | {} | {:.2} | {:.0} % | {:.2} |",
            r["transport"].as_str().unwrap_or("?"),
            r["workers"],
            r["cases"],
            r["frames"],
            number("frames_per_s"),
            rounds.join(", "),
            number("scaling"),
            100.0 * number("busy"),
            number("case_time")
        );
    }
    Ok(())
}

/// A campaign file read, checked and planned: its cases and the turbulence predictions.
struct Prepared {
    spec_path: PathBuf,
    spec: Spec,
    stem: String,
    cases: Vec<Case>,
    theory: Vec<Prediction>,
    /// Each configuration's flexible modes (Table 9), for the report's mode columns.
    modes: BTreeMap<String, Vec<flexsim::model::Mode>>,
}

impl Prepared {
    fn read(dir: &Path, root: &Path, spec_path: &Path) -> Result<Prepared> {
        let text = std::fs::read_to_string(spec_path).with_context(|| {
            format!("no campaign file at {}: give its path (e.g. campaigns/smoke.toml)", spec_path.display())
        })?;
        let what = || format!("the campaign file {}", spec_path.display());
        let spec = Spec::parse(&text).with_context(what)?;
        let (cases, models) = plan_cases(dir, root, &spec).with_context(what)?;
        let theory = flexsim::campaign::theory::predictions(&cases, &models)
            .context("predicting the turbulence cases' RMS from the linear model")?;
        let stem = spec_path.file_stem().map_or_else(|| "campaign".into(), |s| s.to_string_lossy().into_owned());
        let modes = models.into_iter().map(|(conf, m)| (conf, m.modes)).collect();
        Ok(Prepared { spec_path: spec_path.to_path_buf(), spec, stem, cases, theory, modes })
    }
    /// `out`/plan.json for flying over `transport` (the folder made); the folder, absolute, and the file.
    fn write(&self, out: &Path, bridge: &fly::BridgeSetup, transport: fly::Transport) -> Result<(PathBuf, PathBuf)> {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let out = out.canonicalize()?;
        let plan = serde_json::json!({
            "spec": std::path::absolute(&self.spec_path)?,
            "title": if self.spec.title.is_empty() { self.stem.clone() } else { self.spec.title.clone() },
            "root": bridge.root,
            "transport": transport.name(),
            "cache_tolerance": bridge.cache.relative_flow,
            "cached_flows": bridge.cache.flows,
            "histories": self.spec.histories,
            // Not given, the runner chooses by where the cases run (campaign/pool.py).
            "idle": { "strategy": bridge.idle.idle.map(|_| bridge.idle.name()), "spin_us": bridge.idle.spin_us },
            "theory": self.theory,
            "modes": self.modes,
            "cases": self.cases,
        });
        let plan_file = out.join("plan.json");
        std::fs::write(&plan_file, serde_json::to_string_pretty(&plan)? + "\n")
            .with_context(|| format!("writing {}", plan_file.display()))?;
        Ok((out, plan_file))
    }
}

/// The spec's cases, every file it names read and checked first: each configuration loaded,
/// each script read (relative paths from the flexsim root) and flying its configuration, each
/// law checked against its configuration and its script's frame time.
fn plan_cases(dir: &Path, root: &Path, spec: &Spec) -> Result<(Vec<Case>, BTreeMap<String, AircraftModel>)> {
    let mut models = BTreeMap::new();
    for conf in &spec.confs {
        let m = AircraftModel::load_named(dir, conf).map_err(|e| {
            anyhow::anyhow!(
                "`confs` has {conf:?}, which {} cannot load ({e}): the configurations are {}",
                dir.display(),
                configurations(dir)
            )
        })?;
        models.insert(conf.clone(), m);
    }
    let mut scripts = BTreeMap::new();
    // The frame times each configuration's cases fly at, which its laws are checked against.
    let has_laws = spec.laws.iter().any(|l| l != NO_LAW);
    let mut frame_times: BTreeMap<&String, Vec<f64>> = BTreeMap::new();
    if has_laws && spec.gusts.is_some() {
        for conf in &spec.confs {
            frame_times.entry(conf).or_default().push(1.0 / flexsim::jsbsim::scripts::FRAME_HZ);
        }
    }
    let named = spec
        .turbulence
        .iter()
        .map(|t| ("turbulence.script", t.script.clone()))
        .chain(spec.scripts.iter().flat_map(|s| s.files.iter().map(|f| ("scripts.files", f.clone()))));
    for (entry, path) in named {
        for conf in &spec.confs {
            let resolved = for_conf(&path, conf);
            let file = root.join(&resolved);
            let text = std::fs::read_to_string(&file).map_err(|e| {
                anyhow::anyhow!(
                    "`{entry}` {path:?} is {} for {conf}, which cannot be read ({e}): paths are from the flexsim root \
                     {}; fix the path (with {{conf}} where the configuration's name goes)",
                    file.display(),
                    root.display()
                )
            })?;
            let flies = fly::script_aircraft(&file)?;
            if flies != *conf {
                bail!(
                    "`{entry}` {path:?} is {} for {conf}, but that script flies {flies}: write {{conf}} in the path \
                     where the configuration's name goes",
                    file.display()
                );
            }
            if has_laws {
                frame_times.entry(conf).or_default().push(fly::script_dt(&file)?);
            }
            scripts.insert(resolved, text);
        }
    }
    let mut laws = BTreeMap::new();
    if has_laws {
        let actuators = Actuators::load(dir)?;
        for law in spec.laws.iter().filter(|l| l.as_str() != NO_LAW) {
            for (conf, m) in &models {
                let resolved = for_conf(law, conf);
                let file = root.join(&resolved);
                for &dt in frame_times.get(conf).into_iter().flatten() {
                    law_for(&actuators, &file, Some(m), Some(dt))
                        .with_context(|| format!("`laws` has {law:?}, which is {} for {conf}", file.display()))?;
                }
                laws.insert(resolved, file.canonicalize()?);
            }
        }
    }
    let cases = plan::cases(spec, &Resolved { models: &models, scripts: &scripts, laws: &laws })?;
    Ok((cases, models))
}

/// The configurations in the aircraft folder (those with a flex-model.toml).
fn configurations(dir: &Path) -> String {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join("flex-model.toml").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    if names.is_empty() { "none (is this the flexsim root?)".to_string() } else { names.join(", ") }
}

/// A scheduler answers at `address` (tcp://HOST:PORT), or the campaign stops before any case.
fn check_dask(address: &str) -> Result<()> {
    let hostport = address.strip_prefix("tcp://").unwrap_or(address);
    let fix = "start a scheduler (`dask scheduler`, README Campaigns) and give the address it prints, or drop --dask \
               to run on this machine's cores";
    let addrs: Vec<_> = hostport
        .to_socket_addrs()
        .map_err(|e| anyhow::anyhow!("--dask {address}: not an address of the form tcp://HOST:PORT ({e}): {fix}"))?
        .collect();
    let mut last = None;
    for a in &addrs {
        match TcpStream::connect_timeout(a, DASK_CONNECT) {
            Ok(_) => return Ok(()),
            Err(e) => last = Some(e),
        }
    }
    match last {
        Some(e) => bail!("--dask {address}: nobody answers there ({e}): {fix}"),
        None => bail!("--dask {address}: the name resolves to no address: {fix}"),
    }
}
