//! `flexsim`: the command line around the numerical core.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use flexsim::analysis::{analyse, trim_at_paper_condition, DampingChoice};
use flexsim::flex::{Level, Surfaces};
use flexsim::model::AircraftModel;
use flexsim::poles::compare;
use flexsim::report;
use flexsim::rigid::{self, RigidState};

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
    },
    /// Poles of the linearized coupled model at trim, beside Table 11 (or 12).
    Modes {
        #[command(flatten)]
        args: ConfArgs,
    },
    /// A, B, C, D at trim with named, unit-carrying states, inputs and outputs.
    Linearize {
        #[command(flatten)]
        args: ConfArgs,
        #[arg(long, value_enum, default_value = "dynamic")]
        level: LevelArg,
    },
    /// Write the JSBSim aircraft of every configuration: <conf>/<conf>.xml, <conf>/Engines/ and
    /// the initial condition <conf>/cruise.xml.
    GenAircraft {
        /// Folder to write into (default: the aircraft folder the data files are read from).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Diagnostic: the reference model's rigid aerodynamics, thrust and state derivative at one
    /// state, as JSON in SI units (the JSBSim aircraft tests compare against it).
    RigidForces {
        #[arg(long)]
        conf: String,
        /// {"v_m_s", "alpha_rad", "beta_rad", "density_kg_m3" (required), "p_rad_s", "q_rad_s",
        /// "r_rad_s", "phi_rad", "theta_rad", "alpha_dot_rad_s", "beta_dot_rad_s", "throttle",
        /// "surfaces_rad": {"dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"}} (default 0),
        /// "gravity_m_s2" (default 9.80665)
        #[arg(long)]
        state_json: String,
    },
}

/// The `rigid-forces` state: SI units, the paper's signs.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StateInput {
    v_m_s: f64,
    alpha_rad: f64,
    beta_rad: f64,
    density_kg_m3: f64,
    #[serde(default)]
    p_rad_s: f64,
    #[serde(default)]
    q_rad_s: f64,
    #[serde(default)]
    r_rad_s: f64,
    #[serde(default)]
    phi_rad: f64,
    #[serde(default)]
    theta_rad: f64,
    #[serde(default)]
    alpha_dot_rad_s: f64,
    #[serde(default)]
    beta_dot_rad_s: f64,
    #[serde(default)]
    throttle: f64,
    #[serde(default = "standard_gravity")]
    gravity_m_s2: f64,
    #[serde(default)]
    surfaces_rad: SurfacesInput,
}

fn standard_gravity() -> f64 {
    flexsim::atmosphere::G0_M_S2
}

#[derive(Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct SurfacesInput {
    dei: f64,
    deo: f64,
    dasi: f64,
    daso: f64,
    daai: f64,
    daao: f64,
    drl: f64,
    dru: f64,
}

fn main() {
    tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::from_default_env()).with_writer(std::io::stderr).init();
    if let Err(e) = run(Cli::parse()) {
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

fn load(dir: &std::path::Path, conf: &str) -> Result<AircraftModel> {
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
        Command::Trim { args, level } => {
            let m = load(&dir, &args.conf)?;
            let zeta = args.damping.resolve(&m)?;
            let (_, trim) = trim_at_paper_condition(&m, zeta, level.into())?;
            if args.json {
                print_json(&report::trim_json(&trim))?;
            } else {
                print!("{}", report::trim_table(&m, &trim));
            }
        }
        Command::Modes { args } => {
            let m = load(&dir, &args.conf)?;
            let zeta = args.damping.resolve(&m)?;
            let a = analyse(&m, zeta, Level::Dynamic)?;
            if args.json {
                print_json(&report::poles_json(&a.poles))?;
            } else if let Some((table, paper)) = args.damping.paper_poles(&m) {
                println!("{}: poles at trim, dampings {:?}", m.name, args.damping.resolve(&m)?);
                print!("{}", report::poles_table(table, &compare(&a.poles, paper), &a.poles));
            } else {
                println!("{}: poles at trim (custom dampings: the paper has no table to compare with)", m.name);
                print!("{}", report::poles_table("-", &[], &a.poles));
            }
        }
        Command::Linearize { args, level } => {
            let m = load(&dir, &args.conf)?;
            let zeta = args.damping.resolve(&m)?;
            let (coupled, trim) = trim_at_paper_condition(&m, zeta.clone(), level.into())?;
            let lin = flexsim::linear::linearize(&coupled, &trim)?;
            if !args.json {
                let names = |s: &[flexsim::linear::Signal]| s.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(" ");
                println!("{}: linear model at trim ({} level)", m.name, coupled.level.name());
                println!("{} states: {}\n{} inputs: {}\n{} outputs: {}", lin.states.len(), names(&lin.states), lin.inputs.len(), names(&lin.inputs), lin.outputs.len(), names(&lin.outputs));
                println!("add --json for A, B, C, D with units and the operating point");
                return Ok(());
            }
            #[derive(serde::Serialize)]
            struct Out<'a> {
                conf: &'a str,
                level: &'static str,
                damping: Vec<f64>,
                flight_condition: &'a flexsim::model::FlightCondition,
                #[serde(flatten)]
                model: flexsim::linear::LinearModel,
            }
            print_json(&Out { conf: &m.name, level: coupled.level.name(), damping: zeta, flight_condition: &m.flight, model: lin })?;
        }
        Command::GenAircraft { out } => gen_aircraft(&dir, out.as_deref().unwrap_or(&dir))?,
        Command::RigidForces { conf, state_json } => {
            let m = load(&dir, &conf)?;
            let s: StateInput = serde_json::from_str(&state_json).context("--state-json")?;
            print_json(&rigid_forces(&m, &s)?)?;
        }
    }
    Ok(())
}

fn gen_aircraft(dir: &Path, out: &Path) -> Result<()> {
    let confs = AircraftModel::available(dir);
    if confs.is_empty() {
        anyhow::bail!("no <conf>/flex-model.toml under {}: run from the repository root or pass --aircraft-dir", dir.display());
    }
    for conf in confs {
        let m = load(dir, &conf)?;
        for f in flexsim::jsbsim_xml::generate(&m) {
            let path = out.join(&f.relative_path);
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
            }
            std::fs::write(&path, &f.text).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}

fn rigid_forces(m: &AircraftModel, s: &StateInput) -> Result<serde_json::Value> {
    let values = [s.v_m_s, s.alpha_rad, s.beta_rad, s.density_kg_m3, s.p_rad_s, s.q_rad_s, s.r_rad_s, s.phi_rad, s.theta_rad, s.alpha_dot_rad_s, s.beta_dot_rad_s, s.throttle, s.gravity_m_s2];
    if values.iter().any(|v| !v.is_finite()) || !(s.v_m_s > 0.0 && s.density_kg_m3 > 0.0) {
        anyhow::bail!("--state-json: every value must be finite, v_m_s and density_kg_m3 > 0");
    }
    let rigid = RigidState { v_m_s: s.v_m_s, alpha_rad: s.alpha_rad, beta_rad: s.beta_rad, p_rad_s: s.p_rad_s, q_rad_s: s.q_rad_s, r_rad_s: s.r_rad_s, phi_rad: s.phi_rad, theta_rad: s.theta_rad, ..Default::default() };
    let d = &s.surfaces_rad;
    let surfaces = Surfaces::from_array([d.dei, d.deo, d.dasi, d.daso, d.daai, d.daao, d.drl, d.dru]);
    let qd_pa = 0.5 * s.density_kg_m3 * s.v_m_s * s.v_m_s;
    let aero = rigid::rigid_aero(m, &rigid, s.alpha_dot_rad_s, s.beta_dot_rad_s, &surfaces, qd_pa);
    let thrust = rigid::thrust(m, s.throttle, s.density_kg_m3);
    let derivatives = rigid::derivatives_in_gravity(m, &rigid, &aero, thrust.0, thrust.1, s.gravity_m_s2);
    Ok(report::rigid_forces_json(&aero, aero.body_force_n(s.alpha_rad, s.beta_rad), thrust, &derivatives))
}
