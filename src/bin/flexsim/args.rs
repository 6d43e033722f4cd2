//! The command line: every subcommand's arguments (clap). The handlers are in `commands/`.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

use flexsim::control::design::Objective;
use flexsim::flex::Level;
use flexsim::reference::analysis::DampingChoice;
use flexsim::reference::rigid::ThrustCoupling;
use flexsim::serve::daemon;

use crate::fly;

#[derive(Parser)]
#[command(
    name = "flexsim",
    version,
    about = "The flexible aircraft of da Silva, Paglione and Yoneyama, for JSBSim and for control design"
)]
pub struct Cli {
    /// Folder holding <conf>/flex-model.toml (default: ./aircraft, else the one this binary was built from).
    #[arg(long, global = true, env = "FLEXSIM_AIRCRAFT_DIR")]
    pub aircraft_dir: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum LevelArg {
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
pub struct ConfArgs {
    /// Configuration: conf1, conf2 or conf3.
    #[arg(long)]
    pub conf: String,
    /// Generalized dampings: stable (section IV), flutter (conf1's Table 12 case) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    pub damping: DampingChoice,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Thrust in the translational equations: as in the paper's Eqs 22-24 (no thrust term in the
    /// alpha equation), or along body x in all of them as in JSBSim.
    #[arg(long, value_enum, default_value = "paper")]
    pub thrust: ThrustArg,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ThrustArg {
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

#[derive(Subcommand)]
pub enum Command {
    /// The loaded data of a configuration.
    Model(ModelArgs),
    /// Straight level trim at the paper's condition, beside Table 10.
    Trim(TrimArgs),
    /// Flies a JSBSim script in lockstep with the flexible model and writes its time history.
    Fly(FlyArgs),
    /// Poles of the linearized coupled model at trim, beside Table 11 (or 12); with --control, the
    /// closed loop's, its pole map and its robustness.
    Modes(ModesArgs),
    /// Control studies: design a feedback law on the linear model (docs/control.md).
    #[command(subcommand)]
    Control(ControlCommand),
    /// The README's results: trim and poles of every configuration beside Tables 10-12 (Markdown).
    Results,
    /// Flies a script rigid, quasi-static and dynamic: three CSVs, a figure and a summary.
    Compare(CompareArgs),
    /// Runs a campaign: the product of a spec's configurations, levels, dampings, laws and
    /// disturbances (CS-25 gusts, turbulence seeds, scripts), one lockstep run a case, on this
    /// machine's cores or a Dask cluster; a Parquet row per case, a summary and figures
    /// (docs/campaigns.md).
    Campaign(CampaignArgs),
    /// Flies one script per configuration at several frame rates and replays each: how the
    /// difference from the reference model falls (README, Fidelity).
    Convergence(ConvergenceArgs),
    /// Replays a recorded run's surfaces and throttle through the standalone reference model.
    Replay(ReplayArgs),
    /// A, B, C, D at trim with named, unit-carrying states, inputs and outputs.
    Linearize(LinearizeArgs),
    /// The UDP daemon JSBSim's bridge talks to (docs/protocol.md); Ctrl-C stops it. (`serve
    /// --jsbsim-native ...`, the spelling of earlier releases, still runs `serve-native ...` in
    /// this one, with a deprecation warning.)
    Serve(ServeArgs),
    /// The listener for a real-time host (`jsbsim --realtime`, FlightGear) flying
    /// aircraft/<conf>-rt through JSBSim's own UDP sockets (docs/protocol.md, "The native JSBSim
    /// exchange"); Ctrl-C stops it.
    ServeNative(ServeNativeArgs),
    /// Fly a configuration in FlightGear: its real-time aircraft and 3D model written into the
    /// run's folder, the listener, and FlightGear trimmed at the paper's condition with the
    /// coupled trim's loads; Ctrl-C (or closing FlightGear) stops both (docs/flightgear.md).
    #[command(name = "flightgear")]
    FlightGear(FlightGearArgs),
    /// Frames per second of one script flown by JSBSim alone, and through the bridge at the rigid
    /// and the dynamic level (README, Performance).
    Bench(BenchArgs),
    /// A campaign's frames per second over all its cases with each worker count and transport,
    /// and the scaling over one worker (README, Performance).
    BenchCampaign(BenchCampaignArgs),
    /// Aggregate frames per second and reply latency of many sessions on one daemon: lockstep
    /// for each --sessions count, then --paced-sessions at --rate-hz (README, Performance).
    BenchHosts(BenchHostsArgs),
    /// Write the JSBSim files of every configuration: aircraft/<conf>/<conf>.xml, its Engines/,
    /// the initial condition aircraft/<conf>/cruise.xml and the scripts scripts/<conf>_*.xml;
    /// the real-time variants aircraft/<conf>-rt/ and scripts/<conf>-rt_*.xml.
    GenAircraft(GenAircraftArgs),
    /// Diagnostic: the reference model's rigid aerodynamics, thrust and state derivative at one
    /// state, as JSON in SI units (the JSBSim aircraft tests compare against it).
    RigidForces(RigidForcesArgs),
}

/// The arguments of `flexsim model`.
#[derive(clap::Args)]
pub struct ModelArgs {
    #[arg(long)]
    pub conf: String,
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `flexsim trim`.
#[derive(clap::Args)]
pub struct TrimArgs {
    #[command(flatten)]
    pub args: ConfArgs,
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
    /// The coupled trim of JSBSim and the daemon (through the bridge) instead of the reference model.
    #[arg(long)]
    pub jsbsim: bool,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim fly`.
#[derive(clap::Args)]
pub struct FlyArgs {
    /// A JSBSim script, e.g. scripts/conf1_elevator_doublet.xml.
    pub script: PathBuf,
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
    /// Generalized dampings: stable, flutter (conf1) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    pub damping: DampingChoice,
    /// The CSV to write (default: runs/<script>-<level>.csv).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Trim (the coupled trim) before the first frame even if the script does not ask.
    #[arg(long)]
    pub trim: bool,
    /// Warn, and record in the result, when a modal amplitude |eta_i| first passes this
    /// (the bridge's default: 10); the run goes on.
    #[arg(long, value_parser = positive_f64)]
    pub eta_bound: Option<f64>,
    /// Frames per second instead of the script's (JSBSim's 120 Hz by default); the script's
    /// events keep their times.
    #[arg(long, value_parser = positive_f64)]
    pub rate_hz: Option<f64>,
    /// A control law from `flexsim control design`, run every frame in the daemon (Rust), its
    /// commands written into fcs/<s>-cmd-rad; the CSV gains the commanded and the actuators'
    /// surface columns (docs/control.md).
    #[arg(long, value_name = "LAW.json")]
    pub control: Option<PathBuf>,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim modes`.
#[derive(clap::Args)]
pub struct ModesArgs {
    #[command(flatten)]
    pub args: ConfArgs,
    /// A law from `flexsim control design`: the closed loop's poles (on the law's design model),
    /// its robustness, and a pole map PNG beside the law.
    #[arg(long, value_name = "LAW.json")]
    pub control: Option<PathBuf>,
}

/// `flexsim control ...`.
#[derive(Subcommand)]
pub enum ControlCommand {
    /// Designs a feedback law on the linear model at trim (with the actuators, at the frame rate)
    /// and writes it as LAW.json: its measurements, commands, matrices and closed-loop poles.
    Design(ControlDesignArgs),
}

/// The arguments of `flexsim control design`.
#[derive(clap::Args)]
pub struct ControlDesignArgs {
    /// Configuration: conf1, conf2 or conf3.
    #[arg(long)]
    pub conf: String,
    /// Generalized dampings: stable (section IV), flutter (conf1's Table 12 case) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    pub damping: DampingChoice,
    /// What the law is for: flutter-suppression (damp every flexible mode) or gust-alleviation
    /// (hold the first wing bending mode).
    #[arg(long, value_parser = clap::value_parser!(Objective))]
    pub objective: Objective,
    /// The surfaces it commands (default: all eight for flutter-suppression, dei,deo,dasi,daso
    /// for gust-alleviation).
    #[arg(long, value_delimiter = ',')]
    pub surfaces: Option<Vec<String>>,
    /// The frame rate the law runs at: the script's (the generated scripts run at 120 Hz).
    #[arg(long, default_value_t = 120.0)]
    pub rate_hz: f64,
    /// Where to write the law.
    #[arg(long, value_name = "LAW.json")]
    pub out: PathBuf,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// The Python with SciPy (default: $FLEXSIM_PYTHON, else .venv/bin/python).
    #[arg(long)]
    pub python: Option<PathBuf>,
}

/// The arguments of `flexsim compare`.
#[derive(clap::Args)]
pub struct CompareArgs {
    /// A JSBSim script, e.g. scripts/conf1_elevator_doublet.xml.
    pub script: PathBuf,
    /// Folder for the CSVs, the PNG and the summary (default: runs/).
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    pub damping: DampingChoice,
    /// A control law: the script is flown a fourth time, at the dynamic level with the law, and
    /// the figure and the summary set open loop beside closed loop.
    #[arg(long, value_name = "LAW.json")]
    pub control: Option<PathBuf>,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim campaign`.
#[derive(clap::Args)]
pub struct CampaignArgs {
    /// The campaign file, e.g. campaigns/cs25-gusts.toml (docs/campaigns.md).
    pub spec: PathBuf,
    /// Local worker processes (default: the cores). Without --dask only.
    #[arg(long, value_name = "N", conflicts_with = "dask")]
    pub workers: Option<usize>,
    /// An existing dask.distributed scheduler, e.g. tcp://10.0.0.5:8786: its workers fly the
    /// cases (each needs flexsim: README, Campaigns).
    #[arg(long, value_name = "ADDRESS")]
    pub dask: Option<String>,
    /// Folder for the results (default: runs/campaign-<spec name>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep the cases already finished in --out and run the rest.
    #[arg(long)]
    pub resume: bool,
    /// Check the spec and write --out/plan.json (every case with its script), flying nothing.
    #[arg(long)]
    pub plan_only: bool,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim bench-campaign`.
#[derive(clap::Args)]
pub struct BenchCampaignArgs {
    /// The campaign file, e.g. campaigns/cs25-gusts.toml.
    pub spec: PathBuf,
    /// The local worker counts to fly it with; the first is the scaling's base.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub workers: Vec<usize>,
    /// The transports to fly it over.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "inprocess,udp")]
    pub transports: Vec<fly::Transport>,
    /// Rounds, each through every transport and worker count in turn; the medians are reported.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Folder for the runs, one sub-folder each, flown afresh, and bench.json (default:
    /// runs/bench-campaign-<spec name>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim convergence`.
#[derive(clap::Args)]
pub struct ConvergenceArgs {
    /// Configurations to fly.
    #[arg(long, value_delimiter = ',', default_value = "conf1,conf3")]
    pub confs: Vec<String>,
    /// The script of each: scripts/<conf>_<SCRIPT>.xml.
    #[arg(long, default_value = "elevator_doublet")]
    pub script: String,
    /// Frame rates.
    #[arg(long, value_delimiter = ',', default_value = "30,60,120,240,480")]
    pub rates_hz: Vec<f64>,
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
    /// Folder for the CSVs, convergence.md and convergence.json.
    #[arg(long, default_value = "runs/convergence")]
    pub out: PathBuf,
    /// Print the JSON instead of the Markdown.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// A CSV written by the bridge (flexsim fly --out).
    pub csv: PathBuf,
    #[command(flatten)]
    pub args: ConfArgs,
    /// The level the run was flown at.
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
}

/// The arguments of `flexsim linearize`.
#[derive(clap::Args)]
pub struct LinearizeArgs {
    #[command(flatten)]
    pub args: ConfArgs,
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
    /// Also write DIR/<conf>_linear.json (python-control, numpy) and DIR/<conf>_linear.m (MATLAB, Octave).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The arguments of `flexsim serve`.
#[derive(clap::Args)]
pub struct ServeArgs {
    /// Address to listen on; anything but loopback lets other machines drive the daemon.
    #[arg(long, default_value_t = SocketAddr::from(([127, 0, 0, 1], daemon::DEFAULT_PORT)))]
    pub bind: SocketAddr,
    #[arg(long, default_value_t = daemon::DEFAULT_MAX_SESSIONS)]
    pub max_sessions: usize,
    /// Sessions without a message for this long are closed.
    #[arg(long, default_value_t = daemon::DEFAULT_IDLE_TIMEOUT.as_secs_f64())]
    pub idle_timeout_s: f64,
    #[command(flatten)]
    pub idle: fly::WaitArgs,
    #[command(flatten)]
    pub cache: fly::CacheArgs,
    /// A control law from `flexsim control design` that sessions may run (their Hello asks for
    /// it; docs/protocol.md): its commands come back in every StepReply.
    #[arg(long, value_name = "LAW.json")]
    pub control: Option<PathBuf>,
    /// Stop when standard input ends. A program that starts a daemon for itself gives it a pipe
    /// there, so that the daemon never outlives it, even when it is killed (flexbridge does).
    #[arg(long)]
    pub stop_with_stdin: bool,
}

/// The arguments of `flexsim bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Configuration: conf1, conf2 or conf3.
    #[arg(long)]
    pub conf: String,
    /// The script to fly (default: scripts/<conf>_elevator_doublet.xml under the JSBSim root).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Frames per run; past the script's end JSBSim flies on hands-off.
    #[arg(long, default_value_t = 20_000)]
    pub frames: u64,
    /// Runs of each kind; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Also time each part of a dynamic-level frame (read and pack, round trip, set loads,
    /// fdm.run) over as many frames again.
    #[arg(long)]
    pub profile: bool,
    /// Also fly two in-process runs at once each round (two processes, one per core): what
    /// running cases side by side gains over one.
    #[arg(long)]
    pub side_by_side: bool,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bridge: fly::BridgeArgs,
}

/// The arguments of `flexsim bench-hosts`.
#[derive(clap::Args)]
pub struct BenchHostsArgs {
    /// Session counts for the lockstep loads.
    #[arg(long, value_delimiter = ',', default_value = "1,16,64")]
    pub sessions: Vec<usize>,
    /// Frames per session of each lockstep load.
    #[arg(long, default_value_t = 5_000)]
    pub frames: u64,
    /// Sessions of the paced load (0: none).
    #[arg(long, default_value_t = 100)]
    pub paced_sessions: usize,
    #[arg(long, default_value_t = 120.0)]
    pub rate_hz: f64,
    /// How long the paced load runs.
    #[arg(long, default_value_t = 10.0)]
    pub paced_seconds: f64,
    /// Also one lockstep session of --frames frames beside a session flooding the daemon
    /// with frames that each compute a new transition or are refused after computing, at
    /// this many datagrams a second (0: as fast as it can); prints the lockstep session's
    /// latency and what the flood was refused.
    #[arg(long)]
    pub abuse: Option<f64>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub idle: fly::WaitArgs,
}

/// The arguments of `flexsim gen-aircraft`.
#[derive(clap::Args)]
pub struct GenAircraftArgs {
    /// The JSBSim root to write into (default: the one holding the aircraft folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The address the real-time aircraft send their state lines to (the listener's). A name:
    /// FlightGear's JSBSim cannot open a numeric address ("Could not get host net address").
    #[arg(long, default_value = "localhost")]
    pub native_listener_host: String,
    /// The real-time aircraft's <output> port: `serve-native --listen`.
    #[arg(long, default_value_t = flexsim::jsbsim::exchange::DEFAULT_STATE_PORT)]
    pub native_state_port: u16,
    /// The real-time aircraft's <input> port: `serve-native --reply`.
    #[arg(long, default_value_t = flexsim::jsbsim::exchange::DEFAULT_LOADS_PORT)]
    pub native_loads_port: u16,
}

/// The arguments of `flexsim rigid-forces`.
#[derive(clap::Args)]
pub struct RigidForcesArgs {
    #[arg(long)]
    pub conf: String,
    /// {"v_m_s", "alpha_rad", "beta_rad", "density_kg_m3" (required), "p_rad_s", "q_rad_s",
    /// "r_rad_s", "phi_rad", "theta_rad", "alpha_dot_rad_s", "beta_dot_rad_s", "throttle",
    /// "surfaces_rad": {"dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"}} (default 0)
    #[arg(long)]
    pub state_json: String,
}

/// The arguments of `flexsim serve-native`.
#[derive(clap::Args)]
pub struct ServeNativeArgs {
    /// The configuration the host flies (its aircraft is <conf>-rt).
    #[arg(long, default_value = "conf1")]
    pub conf: String,
    /// Where the host's <output> sends its state lines.
    #[arg(long, default_value_t = SocketAddr::from(([127, 0, 0, 1], flexsim::jsbsim::exchange::DEFAULT_STATE_PORT)))]
    pub listen: SocketAddr,
    /// The host's <input> port, where the loads go.
    #[arg(long, default_value_t = SocketAddr::from(([127, 0, 0, 1], flexsim::jsbsim::exchange::DEFAULT_LOADS_PORT)))]
    pub reply: SocketAddr,
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
    /// Generalized dampings: stable, flutter (conf1) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    pub damping: DampingChoice,
    /// Write every frame (host time, wall time, state, loads, eta) to this CSV.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// A control law from `flexsim control design`, run every frame (the same code as the
    /// lockstep daemon's); its commands go back in each reply, into fcs/<s>-cmd-rad.
    #[arg(long, value_name = "LAW.json")]
    pub control: Option<PathBuf>,
}

/// A number > 0, for clap.
pub fn positive_f64(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{text:?}: give a number > 0")),
    }
}

/// Where FlightGear's flexible loads come from.
#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum LoadsArg {
    /// The listener answers every frame with the flexible model's loads.
    Live,
    /// No listener: JSBSim keeps the coupled trim's loads for the whole flight (the reference a
    /// live flight's drift is measured against).
    Held,
}

/// The arguments of `flexsim flightgear`.
#[derive(clap::Args)]
pub struct FlightGearArgs {
    /// The configuration to fly (its real-time aircraft, <conf>-rt).
    #[arg(long)]
    pub conf: String,
    #[arg(long, value_enum, default_value = "dynamic")]
    pub level: LevelArg,
    /// Generalized dampings: stable, flutter (conf1) or z1,z2,...
    #[arg(long, default_value = "stable", value_parser = clap::value_parser!(DampingChoice))]
    pub damping: DampingChoice,
    #[arg(long, value_enum, default_value = "live")]
    pub loads: LoadsArg,
    /// At most this many trim passes before the flight (each starts FlightGear, some 20 s): they
    /// stop once the flexible loads at FlightGear's trim agree with those it trimmed with. 0
    /// trims with the reference model's loads, which then differ from the listener's first ones
    /// (0.75 % in pitching moment for conf3) and the aircraft leaves its trim a little more.
    #[arg(long, default_value_t = 4)]
    pub trim_passes: u32,
    /// A real-time script's manoeuvre (scripts/confN-rt_*.xml: its elevator, aileron and rudder
    /// events), flown on FlightGear's controls on the JSBSim clock; FlightGear runs no JSBSim
    /// scripts itself.
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// The run's folder: the aircraft FlightGear loads, the listener's record (listener.csv),
    /// FlightGear's log (fgfs.log) and the run's ports (flightgear.json).
    #[arg(long, default_value = "runs/flightgear")]
    pub out: PathBuf,
    /// FlightGear's home, its caches (the first start builds a navigation cache, some 25 s)
    /// [default: OUT/fg-home].
    #[arg(long)]
    pub fg_home: Option<PathBuf>,
    /// FlightGear's program [default: fgfs on the PATH, else /usr/games/fgfs].
    #[arg(long)]
    pub fgfs: Option<PathBuf>,
    /// Run FlightGear on a virtual display (xvfb-run), for a machine without a screen.
    #[arg(long)]
    pub headless: bool,
    /// The TCP port of FlightGear's property server (fgfs --props=socket,bi,120,,PORT,tcp; 0 picks a free one).
    #[arg(long, default_value_t = 0)]
    pub telnet: u16,
    /// FlightGear's window size.
    #[arg(long, default_value = "1280x800")]
    pub geometry: String,
    /// More options for fgfs, after `--` (they come last, so they override ours).
    #[arg(last = true)]
    pub fgfs_args: Vec<String>,
}
