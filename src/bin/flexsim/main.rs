//! `flexsim`: the command line around the numerical core.

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use tracing_subscriber::filter::{EnvFilter, LevelFilter};

use flexsim::reference::analysis::{analyse, trim_at_paper_condition, DampingChoice};
use flexsim::reference::coupled::CoupledModel;
use flexsim::reference::rigid::ThrustCoupling;
use flexsim::serve::daemon::{self, DaemonConfig};

mod bench;
mod compare;
mod devtools;
mod fly;
mod rates;
use flexsim::flex::Level;
use flexsim::model::AircraftModel;
use flexsim::reference::poles::compare;
use flexsim::study::report;

#[derive(Parser)]
#[command(name = "flexsim", version, about = "The flexible aircraft of da Silva, Paglione and Yoneyama, for JSBSim and for control design")]
struct Cli {
    /// Folder holding <conf>/flex-model.toml (default: ./aircraft, else the one this binary was built from).
    #[arg(long, global = true, env = "FLEXSIM_AIRCRAFT_DIR")]
    aircraft_dir: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum LevelArg {
    Rigid,
    QuasiStatic,
    Dynamic,
}

impl From<LevelArg> for Level {
    fn from(l: LevelArg) -> Level {
        match l {
            LevelArg::Rigid => Level::Rigid,
            LevelArg::QuasiStatic => Level::QuasiStatic,
            LevelArg::Dynamic => Level::Dynamic,
        }
    }
}

#[derive(clap::Args)]
struct ConfArgs {
    /// Configuration: conf1, conf2 or conf3.
    #[arg(long)]
    conf: String,
    /// Generalized dampings: stable (section IV), flutter (conf1's Table 12 case) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    damping: DampingChoice,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Thrust in the translational equations: as in the paper's Eqs 22-24 (no thrust term in the
    /// alpha equation), or along body x in all of them as in JSBSim.
    #[arg(long, value_enum, default_value = "paper")]
    thrust: ThrustArg,
}

#[derive(Clone, Copy, ValueEnum)]
enum ThrustArg {
    Paper,
    BodyAxis,
}

impl From<ThrustArg> for ThrustCoupling {
    fn from(t: ThrustArg) -> ThrustCoupling {
        match t {
            ThrustArg::Paper => ThrustCoupling::Paper,
            ThrustArg::BodyAxis => ThrustCoupling::BodyAxis,
        }
    }
}

/// The coupled model a command analyses.
fn coupled<'m>(m: &'m AircraftModel, args: &ConfArgs, level: Level) -> Result<CoupledModel<'m>> {
    let mut c = CoupledModel::new(m, args.damping.resolve(m)?, level)?;
    c.thrust = args.thrust.into();
    Ok(c)
}

#[derive(Subcommand)]
enum Command {
    /// The loaded data of a configuration.
    Model {
        #[arg(long)]
        conf: String,
        #[arg(long)]
        json: bool,
    },
    /// Straight level trim at the paper's condition, beside Table 10.
    Trim {
        #[command(flatten)]
        args: ConfArgs,
        #[arg(long, value_enum, default_value = "dynamic")]
        level: LevelArg,
        /// The coupled trim of JSBSim and the daemon (through the bridge) instead of the reference model.
        #[arg(long)]
        jsbsim: bool,
        #[command(flatten)]
        bridge: fly::BridgeArgs,
    },
    /// Flies a JSBSim script in lockstep with the flexible model and writes its time history.
    Fly {
        /// A JSBSim script, e.g. scripts/conf1_elevator_doublet.xml.
        script: PathBuf,
        #[arg(long, value_enum, default_value = "dynamic")]
        level: LevelArg,
        /// Generalized dampings: stable, flutter (conf1) or z1,z2,...
        #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
        damping: DampingChoice,
        /// The CSV to write (default: runs/<script>-<level>.csv).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Trim (the coupled trim) before the first frame even if the script does not ask.
        #[arg(long)]
        trim: bool,
        /// Warn, and record in the result, when a modal amplitude |eta_i| first passes this
        /// (the bridge's default: 10); the run goes on.
        #[arg(long, value_parser = positive_f64)]
        eta_bound: Option<f64>,
        /// Frames per second instead of the script's (JSBSim's 120 Hz by default); the script's
        /// events keep their times.
        #[arg(long, value_parser = positive_f64)]
        rate_hz: Option<f64>,
        #[command(flatten)]
        bridge: fly::BridgeArgs,
    },
    /// Poles of the linearized coupled model at trim, beside Table 11 (or 12).
    Modes {
        #[command(flatten)]
        args: ConfArgs,
    },
    /// The README's results: trim and poles of every configuration beside Tables 10-12 (Markdown).
    Results,
    /// Flies a script rigid, quasi-static and dynamic: three CSVs, a figure and a summary.
    Compare {
        /// A JSBSim script, e.g. scripts/conf1_elevator_doublet.xml.
        script: PathBuf,
        /// Folder for the CSVs, the PNG and the summary (default: runs/).
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
        damping: DampingChoice,
        #[command(flatten)]
        bridge: fly::BridgeArgs,
    },
    /// Flies one script per configuration at several frame rates and replays each: how the
    /// difference from the reference model falls (README, Fidelity).
    Convergence {
        /// Configurations to fly.
        #[arg(long, value_delimiter = ',', default_value = "conf1,conf3")]
        confs: Vec<String>,
        /// The script of each: scripts/<conf>_<SCRIPT>.xml.
        #[arg(long, default_value = "elevator_doublet")]
        script: String,
        /// Frame rates.
        #[arg(long, value_delimiter = ',', default_value = "30,60,120,240,480")]
        rates_hz: Vec<f64>,
        #[arg(long, value_enum, default_value = "dynamic")]
        level: LevelArg,
        /// Folder for the CSVs, convergence.md and convergence.json.
        #[arg(long, default_value = "runs/convergence")]
        out: PathBuf,
        /// Print the JSON instead of the Markdown.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        bridge: fly::BridgeArgs,
    },
    /// Replays a recorded run's surfaces and throttle through the standalone reference model.
    Replay {
        /// A CSV written by the bridge (flexsim fly --out).
        csv: PathBuf,
        #[command(flatten)]
        args: ConfArgs,
        /// The level the run was flown at.
        #[arg(long, value_enum, default_value = "dynamic")]
        level: LevelArg,
    },
    /// A, B, C, D at trim with named, unit-carrying states, inputs and outputs.
    Linearize {
        #[command(flatten)]
        args: ConfArgs,
        #[arg(long, value_enum, default_value = "dynamic")]
        level: LevelArg,
        /// Also write DIR/<conf>_linear.json (python-control, numpy) and DIR/<conf>_linear.m (MATLAB, Octave).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The UDP daemon JSBSim's bridge talks to (docs/protocol.md); Ctrl-C stops it. With
    /// --jsbsim-native, the listener for a real-time host's own sockets instead.
    Serve {
        /// Address to listen on; anything but loopback lets other machines drive the daemon.
        #[arg(long, default_value_t = SocketAddr::from(([127, 0, 0, 1], daemon::DEFAULT_PORT)), conflicts_with = "jsbsim_native")]
        bind: SocketAddr,
        #[arg(long, default_value_t = daemon::DEFAULT_MAX_SESSIONS, conflicts_with = "jsbsim_native")]
        max_sessions: usize,
        /// Sessions without a message for this long are closed.
        #[arg(long, default_value_t = daemon::DEFAULT_IDLE_TIMEOUT.as_secs_f64(), conflicts_with = "jsbsim_native")]
        idle_timeout_s: f64,
        #[command(flatten)]
        idle: fly::IdleArgs,
        #[command(flatten)]
        cache: fly::CacheArgs,
        #[command(flatten)]
        native: NativeArgs,
    },
    /// Frames per second of one script flown by JSBSim alone, and through the bridge at the rigid
    /// and the dynamic level (README, Performance).
    Bench {
        /// Configuration: conf1, conf2 or conf3.
        #[arg(long)]
        conf: String,
        /// The script to fly (default: scripts/<conf>_elevator_doublet.xml under the JSBSim root).
        #[arg(long)]
        script: Option<PathBuf>,
        /// Frames per run; past the script's end JSBSim flies on hands-off.
        #[arg(long, default_value_t = 20_000)]
        frames: u64,
        /// Runs of each kind; the median is reported.
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Also time each part of a dynamic-level frame (read and pack, round trip, set loads,
        /// fdm.run) over as many frames again.
        #[arg(long)]
        profile: bool,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        bridge: fly::BridgeArgs,
    },
    /// Aggregate frames per second and reply latency of many sessions on one daemon: lockstep
    /// for each --sessions count, then --paced-sessions at --rate-hz (README, Performance).
    BenchHosts {
        /// Session counts for the lockstep loads.
        #[arg(long, value_delimiter = ',', default_value = "1,16,64")]
        sessions: Vec<usize>,
        /// Frames per session of each lockstep load.
        #[arg(long, default_value_t = 5_000)]
        frames: u64,
        /// Sessions of the paced load (0: none).
        #[arg(long, default_value_t = 100)]
        paced_sessions: usize,
        #[arg(long, default_value_t = 120.0)]
        rate_hz: f64,
        /// How long the paced load runs.
        #[arg(long, default_value_t = 10.0)]
        paced_seconds: f64,
        /// Also one lockstep session of --frames frames beside a session flooding the daemon
        /// with frames that each compute a new transition or are refused after computing, at
        /// this many datagrams a second (0: as fast as it can); prints the lockstep session's
        /// latency and what the flood was refused.
        #[arg(long)]
        abuse: Option<f64>,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        idle: fly::IdleArgs,
    },
    /// Write the JSBSim files of every configuration: aircraft/<conf>/<conf>.xml, its Engines/,
    /// the initial condition aircraft/<conf>/cruise.xml and the scripts scripts/<conf>_*.xml;
    /// the real-time variants aircraft/<conf>-rt/ and scripts/<conf>-rt_*.xml.
    GenAircraft {
        /// The JSBSim root to write into (default: the one holding the aircraft folder).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The address the real-time aircraft send their state lines to (the listener's).
        #[arg(long, default_value = "127.0.0.1")]
        native_listener_host: String,
        /// The real-time aircraft's <output> port: `serve --jsbsim-native --listen`.
        #[arg(long, default_value_t = flexsim::jsbsim::exchange::DEFAULT_STATE_PORT)]
        native_state_port: u16,
        /// The real-time aircraft's <input> port: `serve --jsbsim-native --reply`.
        #[arg(long, default_value_t = flexsim::jsbsim::exchange::DEFAULT_LOADS_PORT)]
        native_loads_port: u16,
    },
    /// Diagnostic: the reference model's rigid aerodynamics, thrust and state derivative at one
    /// state, as JSON in SI units (the JSBSim aircraft tests compare against it).
    RigidForces {
        #[arg(long)]
        conf: String,
        /// {"v_m_s", "alpha_rad", "beta_rad", "density_kg_m3" (required), "p_rad_s", "q_rad_s",
        /// "r_rad_s", "phi_rad", "theta_rad", "alpha_dot_rad_s", "beta_dot_rad_s", "throttle",
        /// "surfaces_rad": {"dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"}} (default 0)
        #[arg(long)]
        state_json: String,
    },
}

/// `serve --jsbsim-native`: one real-time host flying aircraft/<conf>-rt through its own sockets.
#[derive(clap::Args)]
struct NativeArgs {
    /// Serve a real-time host (`jsbsim --realtime`, FlightGear) through JSBSim's own UDP sockets
    /// (docs/protocol.md, "The native JSBSim exchange").
    #[arg(long)]
    jsbsim_native: bool,
    /// The configuration the host flies (its aircraft is <conf>-rt).
    #[arg(long, default_value = "conf1", requires = "jsbsim_native")]
    conf: String,
    /// Where the host's <output> sends its state lines.
    #[arg(long, default_value_t = SocketAddr::from(([127, 0, 0, 1], flexsim::jsbsim::exchange::DEFAULT_STATE_PORT)), requires = "jsbsim_native")]
    listen: SocketAddr,
    /// The host's <input> port, where the loads go.
    #[arg(long, default_value_t = SocketAddr::from(([127, 0, 0, 1], flexsim::jsbsim::exchange::DEFAULT_LOADS_PORT)), requires = "jsbsim_native")]
    reply: SocketAddr,
    #[arg(long, value_enum, default_value = "dynamic", requires = "jsbsim_native")]
    level: LevelArg,
    /// Generalized dampings: stable, flutter (conf1) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice), requires = "jsbsim_native")]
    damping: DampingChoice,
    /// Write every frame (host time, wall time, state, loads, eta) to this CSV.
    #[arg(long, requires = "jsbsim_native")]
    record: Option<PathBuf>,
}


fn main() {
    let cli = Cli::parse();
    // A daemon's session lines are its normal output; the analyses stay quiet unless asked.
    let default = if matches!(cli.command, Command::Serve { .. }) { LevelFilter::INFO } else { LevelFilter::ERROR };
    let filter = EnvFilter::builder().with_default_directive(default.into()).from_env_lossy();
    tracing_subscriber::fmt().with_env_filter(filter).with_ansi(std::io::stderr().is_terminal()).with_writer(std::io::stderr).init();
    if let Err(e) = run(cli) {
        eprintln!("flexsim: error: {e:#}");
        std::process::exit(1);
    }
}

fn aircraft_dir(cli: &Option<PathBuf>) -> PathBuf {
    if let Some(dir) = cli {
        return dir.clone();
    }
    let here = PathBuf::from("aircraft");
    if here.is_dir() { here } else { PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft") }
}

fn load(dir: &Path, conf: &str) -> Result<AircraftModel> {
    AircraftModel::load_named(dir, conf).with_context(|| format!("loading configuration {conf} from {}", dir.display()))
}

fn print_json(v: &impl serde::Serialize) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    let dir = aircraft_dir(&cli.aircraft_dir);
    match cli.command {
        Command::Model { conf, json } => {
            let m = load(&dir, &conf)?;
            if json {
                print_json(&report::model_json(&m))?;
            } else {
                println!("{} ({}): {} flexible modes, mass {} kg, Sw {} m^2, bw {} m, cw {} m; use --json for every table", m.name, m.source.display(), m.n_modes(), m.mass.mass_kg, m.geometry.sw_m2, m.geometry.bw_m, m.geometry.cw_m);
            }
        }
        Command::Trim { args, level, jsbsim, bridge } => {
            let m = load(&dir, &args.conf)?;
            let zeta = args.damping.resolve(&m)?;
            let level: Level = level.into();
            let (summary, how) = if jsbsim {
                let bridge = fly::BridgeSetup::find(&dir, bridge)?;
                let out = bridge.run(&fly::bridge_args(level, &zeta, &["trim".into(), "--aircraft".into(), m.name.clone()]))?;
                (serde_json::from_value(out).context("reading the bridge's trim")?, "coupled trim of JSBSim and the daemon")
            } else {
                let trim = trim_at_paper_condition(&coupled(&m, &args, level)?)?;
                (flexsim::model::TrimValues::from(&trim), "reference model")
            };
            if args.json {
                print_json(&summary)?;
            } else {
                print!("{}", report::trim_table(&m, &summary, how));
            }
        }
        Command::Fly { script, level, damping, out, trim, eta_bound, rate_hz, bridge } => {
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
            println!("flexsim fly: {} frames of {} at the {} level: {}", result["frames"], result["conf"].as_str().unwrap_or("?"), level.name(), out.display());
            if let Some(passed) = result.get("eta_bound_passed").filter(|p| !p.is_null()) {
                println!("flexsim fly: eta{} passed the bound {} at t = {} s: the flexible state diverges", passed["mode"], result["eta_bound"], passed["time_s"]);
            }
        }
        Command::Results => {
            let models = AircraftModel::available(&dir).iter().map(|c| load(&dir, c)).collect::<Result<Vec<_>>>()?;
            let mut analyses = Vec::new();
            for m in &models {
                let stable = analyse(&CoupledModel::new(m, m.damping_stable.clone(), Level::Dynamic)?)?;
                let flutter = m.damping_flutter.clone().map(|z| CoupledModel::new(m, z, Level::Dynamic).map_err(anyhow::Error::from).and_then(|c| Ok(analyse(&c)?))).transpose()?;
                analyses.push((m, stable, flutter));
            }
            let refs: Vec<_> = analyses.iter().map(|(m, a, f)| (*m, a, f.as_ref())).collect();
            print!("{}", report::results_markdown(&refs));
        }
        Command::Compare { script, out, damping, bridge } => {
            let bridge = fly::BridgeSetup::find(&dir, bridge)?;
            let w = compare::compare(&dir, &bridge, &script, &out, &damping)?;
            println!("{}", w.markdown);
            println!("figure:  {}\nsummary: {}", w.figure.display(), w.summary.display());
            for c in &w.csvs {
                println!("csv:     {}", c.display());
            }
        }
        Command::Convergence { confs, script, rates_hz, level, out, json, bridge } => {
            let bridge = fly::BridgeSetup::find(&dir, bridge)?;
            let plan = rates::Plan { confs: &confs, script: &script, rates_hz: &rates_hz, level: level.into() };
            let tables = rates::convergence(&dir, &bridge, &plan, &out)?;
            if json {
                print_json(&tables)?;
            } else {
                println!("{}", tables.iter().map(|t| t.markdown()).collect::<Vec<_>>().join("\n"));
            }
        }
        Command::Modes { args } => {
            let m = load(&dir, &args.conf)?;
            let c = coupled(&m, &args, Level::Dynamic)?;
            let a = analyse(&c)?;
            if args.json {
                print_json(&report::poles_json(&a.poles))?;
            } else if let Some((table, paper)) = args.damping.paper_poles(&m) {
                println!("{}: poles at trim, dampings {:?}", m.name, c.zeta);
                print!("{}", report::poles_table(table, &compare(&a.poles, paper), &a.poles));
            } else {
                println!("{}: poles at trim (custom dampings: the paper has no table to compare with)", m.name);
                print!("{}", report::poles_table("-", &[], &a.poles));
            }
        }
        Command::Replay { csv, args, level } => {
            let m = load(&dir, &args.conf)?;
            let zeta = args.damping.resolve(&m)?;
            let text = std::fs::read_to_string(&csv).with_context(|| format!("reading the recording {}", csv.display()))?;
            let rec = flexsim::study::replay::Recording::parse(&text).with_context(|| format!("reading the recording {}", csv.display()))?;
            let coupled = flexsim::study::replay::jsbsim_reference(&m, zeta, level.into())?;
            let result = flexsim::study::replay::replay(&coupled, &rec).with_context(|| format!("replaying {}", csv.display()))?;
            let worst = flexsim::study::replay::worst(&result);
            if args.json {
                let worst = worst.map(|w| serde_json::json!({ "state": w.state, "fraction": w.fraction }));
                print_json(&serde_json::json!({ "conf": m.name, "level": coupled.level.name(), "frames": rec.rows.len(), "states": result, "worst": worst }))?;
            } else {
                println!("{}: {} replayed through the reference model at the {} level ({} frames)", m.name, csv.display(), coupled.level.name(), rec.rows.len());
                println!("{:<10} {:<6} {:>14} {:>14} {:>12}", "state", "unit", "rms diff", "peak excursion", "rms / peak");
                for r in &result {
                    let fraction = if r.moved() { format!("{:>11.4}%", 100.0 * r.fraction) } else { "  did not move".to_string() };
                    println!("{:<10} {:<6} {:>14.6e} {:>14.6e} {fraction}", r.state, r.unit, r.rms_difference, r.peak_excursion);
                }
                match worst {
                    Some(w) => println!("worst: {} {:.4} %", w.state, 100.0 * w.fraction),
                    None => println!("worst: none (no state moved by more than {:e}, loads {:e})", flexsim::study::replay::STILL, flexsim::study::replay::STILL_LOAD),
                }
            }
        }
        Command::Linearize { args, level, out } => {
            let m = load(&dir, &args.conf)?;
            let coupled = coupled(&m, &args, level.into())?;
            let trim = trim_at_paper_condition(&coupled)?;
            let lin = flexsim::reference::linear::linearize(&coupled, &trim)?;
            #[derive(serde::Serialize)]
            struct Out<'a> {
                conf: &'a str,
                level: &'static str,
                damping: &'a [f64],
                thrust: &'static str,
                flight_condition: &'a flexsim::model::FlightCondition,
                #[serde(flatten)]
                model: &'a flexsim::reference::linear::LinearModel,
            }
            let thrust = match coupled.thrust {
                ThrustCoupling::Paper => "paper",
                ThrustCoupling::BodyAxis => "body-axis",
            };
            let doc = Out { conf: &m.name, level: coupled.level.name(), damping: &coupled.zeta, thrust, flight_condition: &m.flight, model: &lin };
            if let Some(dir) = out {
                std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
                let stem = format!("{}_linear", m.name);
                let json_path = dir.join(format!("{stem}.json"));
                std::fs::write(&json_path, serde_json::to_string_pretty(&doc)?).with_context(|| format!("writing {}", json_path.display()))?;
                let title = format!("{} linearized at trim ({} level), {} states", m.name, coupled.level.name(), lin.states.len());
                let m_path = dir.join(format!("{stem}.m"));
                std::fs::write(&m_path, report::matlab_script(&lin, &title)).with_context(|| format!("writing {}", m_path.display()))?;
                eprintln!("wrote {} and {}", json_path.display(), m_path.display());
            }
            if args.json {
                print_json(&doc)?;
            } else {
                let names = |s: &[flexsim::reference::linear::Signal]| s.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(" ");
                println!("{}: linear model at trim ({} level)", m.name, coupled.level.name());
                println!("{} states: {}\n{} inputs: {}\n{} outputs: {}", lin.states.len(), names(&lin.states), lin.inputs.len(), names(&lin.inputs), lin.outputs.len(), names(&lin.outputs));
                println!("add --json for A, B, C, D with units and the operating point, --out DIR for files python-control and MATLAB load");
            }
        }
        Command::Serve { native, idle, .. } if native.jsbsim_native => {
            if !idle.is_default() {
                anyhow::bail!("--idle and --spin-us choose how `flexsim serve` polls its socket; the --jsbsim-native listener serves a real-time host and always blocks: drop them");
            }
            serve_native(&dir, native)?
        }
        Command::Serve { bind, max_sessions, idle_timeout_s, idle, cache, .. } => {
            let idle_timeout = Duration::try_from_secs_f64(idle_timeout_s).map_err(|_| anyhow::anyhow!("--idle-timeout-s {idle_timeout_s}: give a number of seconds > 0"))?;
            serve(bind, DaemonConfig { aircraft_dir: dir, max_sessions, idle_timeout, idle: idle.daemon(), cache: cache.tolerance()?, compute_budget: true })?;
        }
        Command::Bench { conf, script, frames, repeat, profile, json, bridge } => {
            let m = load(&dir, &conf)?;
            let bridge = fly::BridgeSetup::find(&dir, bridge)?;
            let script = script.unwrap_or_else(|| bridge.root.join("scripts").join(format!("{}_elevator_doublet.xml", m.name)));
            let b = bench::jsbsim(&bridge, &script, frames, repeat, profile)?;
            if json {
                print_json(&b)?;
            } else {
                print!("{}", bench::jsbsim_table(&b));
            }
        }
        Command::BenchHosts { sessions, frames, paced_sessions, rate_hz, paced_seconds, abuse, json, idle } => {
            let mut loads: Vec<(usize, bench::Pace)> = sessions.iter().map(|&n| (n, bench::Pace::Lockstep { frames })).collect();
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
        }
        Command::GenAircraft { out, native_listener_host, native_state_port, native_loads_port } => {
            let root = out.unwrap_or_else(|| dir.parent().map(Path::to_path_buf).unwrap_or_default());
            let sockets = flexsim::jsbsim::realtime::NativeSockets { listener_host: native_listener_host, state_port: native_state_port, loads_port: native_loads_port };
            devtools::gen_aircraft(&dir, &root, &sockets)?
        }
        Command::RigidForces { conf, state_json } => {
            let m = load(&dir, &conf)?;
            let s: devtools::StateInput = serde_json::from_str(&state_json).context("--state-json")?;
            print_json(&devtools::rigid_forces(&m, &s)?)?;        }
    }
    Ok(())
}

fn positive_f64(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{text:?}: give a number > 0")),
    }
}

/// The daemon on its own tokio runtime: only this subcommand needs one.
fn serve(bind: SocketAddr, config: DaemonConfig) -> Result<()> {
    config.check()?;
    if AircraftModel::available(&config.aircraft_dir).is_empty() {
        anyhow::bail!("no configurations under {}: run from the repository root or pass --aircraft-dir", config.aircraft_dir.display());
    }
    if !bind.ip().is_loopback() {
        tracing::warn!(%bind, "listening beyond loopback: anyone who can reach this address can open sessions");
    }
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    runtime.block_on(async {
        let socket = tokio::net::UdpSocket::bind(bind)
            .await
            .with_context(|| format!("cannot listen on UDP {bind}: is another `flexsim serve` using it? pass --bind 127.0.0.1:PORT with a free port (0 picks one)"))?;
        println!("flexsim serve: listening on {}", socket.local_addr()?);
        daemon::run(socket, config, ctrl_c()).await?;
        Ok(())
    })
}

/// The native listener on its own tokio runtime.
fn serve_native(dir: &Path, args: NativeArgs) -> Result<()> {
    let m = load(dir, &args.conf)?;
    let zeta = args.damping.resolve(&m)?;
    let config = flexsim::serve::native::NativeConfig { model: std::sync::Arc::new(m), zeta, level: args.level.into(), reply_to: args.reply };
    let exchange = flexsim::serve::native::Exchange::new(config, std::time::Instant::now())?;
    let record: Option<Box<dyn std::io::Write + Send>> = match &args.record {
        Some(path) => {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
            }
            let file = std::fs::File::create(path).with_context(|| format!("creating the record {}", path.display()))?;
            Some(Box::new(std::io::BufWriter::new(file)))
        }
        None => None,
    };
    if !args.listen.ip().is_loopback() {
        tracing::warn!(listen = %args.listen, "listening beyond loopback: anyone who can reach this address can feed the flexible model");
    }
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    runtime.block_on(async {
        let socket = tokio::net::UdpSocket::bind(args.listen)
            .await
            .with_context(|| format!("cannot listen on UDP {}: is another listener using it? pass --listen 127.0.0.1:PORT with the port of the host's <output>", args.listen))?;
        println!("flexsim serve --jsbsim-native: listening on {}, replying to {}", socket.local_addr()?, args.reply);
        flexsim::serve::native::run(socket, exchange, record, ctrl_c()).await?;
        Ok(())
    })
}

/// Resolves on Ctrl-C. If the handler cannot be installed the daemon runs on (until killed)
/// rather than stopping at once.
async fn ctrl_c() {
    if let Err(e) = tokio::signal::ctrl_c().await {
        tracing::warn!(error = %e, "no Ctrl-C handler; stop the daemon with a signal");
        std::future::pending::<()>().await;
    }
    tracing::info!("Ctrl-C: shutting down");
}
