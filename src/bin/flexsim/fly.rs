//! Flying JSBSim from the command line: a daemon in-process on a free loopback port, and the
//! Python bridge (bridge/flexbridge, the jsbsim module) as a child process talking to it.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};

use flexsim::control::law::Law;
use flexsim::flex::{CacheTolerance, Level};
use flexsim::serve::daemon::{self, DaemonConfig};
use flexsim::serve::wait::{DEFAULT_SPIN, WaitStrategy};

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum WaitArg {
    Block,
    SpinThenBlock,
    Spin,
}

/// The idle strategy of each end of the socket (README, Performance).
#[derive(Clone, Copy, clap::Args)]
pub struct WaitArgs {
    /// How each end (the daemon, the bridge) waits for the next datagram: block (no CPU while
    /// waiting, a scheduler wake-up per datagram), spin-then-block (poll for --spin-us, then
    /// block; the default, but a campaign blocks, each local worker and its daemon pinned to a
    /// core of their own) or spin (a core busy for the whole run).
    #[arg(long, value_enum)]
    pub idle: Option<WaitArg>,
    /// spin-then-block's polling budget in microseconds (default: each end's own; the daemon's is 200).
    #[arg(long)]
    pub spin_us: Option<u64>,
}

impl WaitArgs {
    pub fn name(&self) -> &'static str {
        self.daemon().name()
    }

    /// The strategy as a report names it: `spin-then-block`, `spin-then-block 500 us`, `spin`.
    pub fn describe(&self) -> String {
        match (self.daemon(), self.spin_us) {
            (WaitStrategy::SpinThenBlock { .. }, Some(us)) => format!("{} {us} us", self.name()),
            (idle, _) => idle.name().to_string(),
        }
    }

    pub fn daemon(&self) -> WaitStrategy {
        match self.idle {
            Some(WaitArg::Block) => WaitStrategy::Block,
            Some(WaitArg::Spin) => WaitStrategy::Spin,
            Some(WaitArg::SpinThenBlock) | None => {
                WaitStrategy::SpinThenBlock { spin: self.spin_us.map_or(DEFAULT_SPIN, Duration::from_micros) }
            }
        }
    }

    /// The bridge's own options for the same strategy.
    pub fn bridge(&self) -> Vec<String> {
        let mut args = vec!["--idle".to_string(), self.name().to_string()];
        if let Some(us) = self.spin_us {
            args.extend(["--spin-us".to_string(), us.to_string()]);
        }
        args
    }
}

/// How the bridge reaches the flexible model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// A daemon here on a loopback UDP port (the design for daemons and hosts: docs/protocol.md).
    Udp,
    /// The same daemon core compiled into the bridge's Python package (flexbridge._core): no
    /// socket, the same numbers, two and a half times the frames a second (README, Performance).
    Inprocess,
}

impl Transport {
    pub fn name(self) -> &'static str {
        match self {
            Transport::Udp => "udp",
            Transport::Inprocess => "inprocess",
        }
    }
}

/// The options of every command that runs the bridge.
#[derive(Clone, clap::Args)]
pub struct BridgeArgs {
    /// The Python that has jsbsim (default: $FLEXSIM_PYTHON, else .venv/bin/python).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// How the bridge reaches the flexible model: inprocess (the daemon's core in the bridge's
    /// Python, no socket: the default, the faster by measurement, README Performance) or udp (a
    /// daemon on a loopback port, as a host or a remote client has it). The numbers are the same.
    /// `bench` times both unless one is given.
    #[arg(long, value_enum)]
    pub transport: Option<Transport>,
    #[command(flatten)]
    pub idle: WaitArgs,
    #[command(flatten)]
    pub cache: CacheArgs,
}

/// How far a session's stepper may reuse a state transition.
#[derive(Clone, Copy, Default, clap::Args)]
pub struct CacheArgs {
    /// Relative change of V and rho within which the daemon reuses a discretized state transition
    /// (default 0.003; 0: only for the very same flow condition). The loads and the static
    /// equilibrium follow every frame's V and rho exactly whatever this is (README, Fidelity).
    /// `flexsim serve` holds each session to 32 new transitions a second after a burst of 128
    /// (Error 13 beyond); the daemon of `fly` and `compare` serves only its own bridge, unbounded.
    #[arg(long, value_name = "REL")]
    pub cache_tolerance: Option<f64>,
    /// How many flow conditions' transitions each session keeps (default 16). A session's memory
    /// is about this many times 15 kB (conf1) or 20 kB (conf3), plus 10 kB: with the default
    /// 256 sessions of conf3, some 84 MB (docs/threat-model.md). Fewer means more
    /// re-discretizations in turbulence, none means one every frame.
    #[arg(long, value_name = "N")]
    pub cached_flows: Option<usize>,
}

impl CacheArgs {
    pub fn tolerance(&self) -> Result<CacheTolerance> {
        Ok(CacheTolerance::with_options(self.cache_tolerance, self.cached_flows)?)
    }
}

/// The JSBSim root (holding aircraft/ and scripts/) and the project's Python: an explicit
/// interpreter, else $FLEXSIM_PYTHON, else the root's venv.
pub fn find_python(aircraft_dir: &Path, python: Option<PathBuf>) -> Result<(PathBuf, PathBuf)> {
    let root = aircraft_dir.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let root = if root.as_os_str().is_empty() { PathBuf::from(".") } else { root };
    let root = root.canonicalize().with_context(|| format!("the JSBSim root {} does not exist", root.display()))?;
    let python = python
        .or_else(|| std::env::var_os("FLEXSIM_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| root.join(".venv/bin/python"));
    if !python.exists() {
        bail!(
            "no Python with jsbsim at {}: run `make venv` in {} (it creates .venv from bridge/requirements.txt), \
                or pass --python",
            python.display(),
            root.display()
        );
    }
    Ok((root, python))
}

/// Where the bridge runs: the JSBSim root (holding aircraft/ and scripts/), its Python, and how
/// both ends wait.
pub struct BridgeSetup {
    pub root: PathBuf,
    pub python: PathBuf,
    pub idle: WaitArgs,
    pub cache: CacheTolerance,
    /// As given (None: the command's default, [`BridgeSetup::transport`]).
    pub transport_arg: Option<Transport>,
}

impl BridgeSetup {
    /// `python`: an explicit interpreter, else $FLEXSIM_PYTHON, else the project venv.
    pub fn find(aircraft_dir: &Path, args: BridgeArgs) -> Result<Self> {
        let BridgeArgs { python, transport, idle, cache } = args;
        let cache = cache.tolerance()?;
        let (root, python) = find_python(aircraft_dir, python)?;
        Ok(BridgeSetup { root, python, idle, cache, transport_arg: transport })
    }

    /// The transport of a run: as given, else in-process (the faster; the same numbers).
    pub fn transport(&self) -> Transport {
        self.transport_arg.unwrap_or(Transport::Inprocess)
    }

    /// Runs `python -m flexbridge ARGS...` with the daemon's core in it, or against a daemon
    /// started here (`--port PORT`), as [`BridgeSetup::transport`] says, and returns what the
    /// bridge printed on stdout (one JSON line).
    pub fn run(&self, args: &[String]) -> Result<serde_json::Value> {
        self.run_with(self.transport(), args, None)
    }

    /// [`BridgeSetup::run`] over `transport`, with a daemon that runs `control` for sessions that ask.
    pub fn run_with(
        &self,
        transport: Transport,
        args: &[String],
        control: Option<&RunLaw>,
    ) -> Result<serde_json::Value> {
        match transport {
            Transport::Inprocess => {
                let mut all = vec![
                    "--transport".to_string(),
                    "inprocess".into(),
                    "--cache-tolerance".into(),
                    self.cache.relative_flow.to_string(),
                    "--cached-flows".into(),
                    self.cache.flows.to_string(),
                ];
                if let Some(law) = control {
                    all.extend(["--control-law".to_string(), law.file.display().to_string()]);
                }
                all.extend_from_slice(args);
                self.bridge(&all)
            }
            Transport::Udp => {
                let control = control.map(|c| c.law.clone());
                let daemon =
                    InProcess { wait: self.idle.daemon(), cache: self.cache, budget: ComputeBudget::Off, control };
                with_daemon(&self.root.join("aircraft"), daemon, |port| {
                    let mut all = vec!["--port".to_string(), port.to_string()];
                    all.extend_from_slice(args);
                    self.bridge(&all)
                })
            }
        }
    }

    /// `python -m flexbridge --root ROOT ARGS...` in this process's place (its output, its exit
    /// status and Ctrl-C are the bridge's); returns only if it could not start.
    pub fn exec(&self, args: &[String]) -> std::io::Error {
        use std::io::Write;
        use std::os::unix::process::CommandExt;
        let _ = std::io::stdout().flush();
        self.command(args).exec()
    }

    fn command(&self, args: &[String]) -> Command {
        let mut c = Command::new(&self.python);
        c.arg("-m")
            .arg("flexbridge")
            .arg("--root")
            .arg(&self.root)
            .args(self.idle.bridge())
            .args(args)
            .env("PYTHONPATH", self.root.join("bridge"));
        c
    }

    /// `python -m flexbridge --root ROOT ARGS...`, its JSON result line.
    pub fn bridge(&self, args: &[String]) -> Result<serde_json::Value> {
        let out = self
            .command(args)
            .stdin(Stdio::null())
            .stderr(Stdio::inherit())
            .output()
            .with_context(|| format!("starting the bridge with {}", self.python.display()))?;
        let text = String::from_utf8_lossy(&out.stdout);
        let last = text.lines().last().unwrap_or_default();
        if !out.status.success() {
            // A run that stopped part way prints what it flew: a study may go on with it.
            if let Ok(partial) = serde_json::from_str::<serde_json::Value>(last)
                && partial.get("completed") == Some(&serde_json::Value::Bool(false))
            {
                return Err(anyhow::Error::new(RunStopped { result: partial })
                    .context(format!("the bridge failed ({}); its message is above", out.status)));
            }
            bail!("the bridge failed ({}); its message is above", out.status);
        }
        serde_json::from_str(last).with_context(|| format!("the bridge printed {last:?}, not its JSON result"))
    }
}

/// A run the bridge stopped part way (the daemon refused a frame, JSBSim left the model's range):
/// its CSV holds every frame flown, and `result` says how many.
#[derive(Debug, thiserror::Error)]
#[error("the run stopped at frame {}: {}", .result["frames"], .result["error"].as_str().unwrap_or("see above"))]
pub struct RunStopped {
    pub result: serde_json::Value,
}

/// The bridge's options before its subcommand (level and dampings; empty: the stable set), then `rest`.
pub fn bridge_args(level: Level, zeta: &[f64], rest: &[String]) -> Vec<String> {
    let mut args = vec!["--level".to_string(), level.name().to_string()];
    if !zeta.is_empty() {
        args.push("--damping".into());
        args.push(zeta.iter().map(f64::to_string).collect::<Vec<_>>().join(","));
    }
    args.extend_from_slice(rest);
    args
}

/// How to fly a script.
pub struct FlyOptions {
    pub level: Level,
    /// Empty: the paper's stable set.
    pub zeta: Vec<f64>,
    /// Trim before the first frame even if the script does not ask.
    pub trim: bool,
    /// The bridge's --eta-bound: warn when a |eta_i| first passes it (None: the bridge's default).
    pub eta_bound: Option<f64>,
    /// Frames per second instead of the script's (its events keep their times).
    pub rate_hz: Option<f64>,
    /// A control law, checked for this run (`fly --control`): the daemon runs it, the bridge
    /// writes its commands.
    pub control: Option<RunLaw>,
}

/// A control law checked for a run, and its file (which an in-process core loads itself).
#[derive(Clone)]
pub struct RunLaw {
    pub law: Arc<Law>,
    pub file: PathBuf,
}

impl BridgeSetup {
    /// Flies `script` and writes its time history to `out` (folders created); the bridge's result.
    pub fn fly(&self, script: &Path, out: &Path, opts: &FlyOptions) -> Result<serde_json::Value> {
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        let script = script.canonicalize().with_context(|| format!("no script at {}", script.display()))?;
        let out = std::path::absolute(out)?;
        let mut args = bridge_args(
            opts.level,
            &opts.zeta,
            &["run".to_string(), script.display().to_string(), "--out".into(), out.display().to_string()],
        );
        if opts.trim {
            args.push("--trim".into());
        }
        if let Some(bound) = opts.eta_bound {
            args.extend(["--eta-bound".to_string(), bound.to_string()]);
        }
        if let Some(hz) = opts.rate_hz {
            if !(hz.is_finite() && (10.0..=100_000.0).contains(&hz)) {
                bail!("--rate-hz {hz}: give the frames per second, 10 to 100000 (JSBSim's default is 120)");
            }
            args.extend(["--dt".to_string(), (1.0 / hz).to_string()]);
        }
        if opts.control.is_some() {
            args.push("--control".into());
        }
        self.run_with(self.transport(), &args, opts.control.as_ref())
    }
}

/// A daemon on 127.0.0.1 (a free port) for the duration of `f`. `ComputeBudget::Off` when its only
/// client is this run's own bridge (no compute budget: with --cache-tolerance 0 every frame
/// computes a transition, by the user's choice); `ComputeBudget::AsServe` to measure `flexsim serve`'s.
pub fn with_daemon<T>(aircraft_dir: &Path, d: InProcess, f: impl FnOnce(u16) -> Result<T>) -> Result<T> {
    let config = DaemonConfig {
        idle_timeout: Duration::from_secs(600),
        wait: d.wait,
        cache: d.cache,
        compute_budget: d.budget == ComputeBudget::AsServe,
        control: d.control,
        ..DaemonConfig::new(aircraft_dir.to_path_buf())
    };
    let runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    let socket = runtime
        .block_on(tokio::net::UdpSocket::bind("127.0.0.1:0"))
        .context("binding a loopback UDP port for the daemon")?;
    let port = socket.local_addr()?.port();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = std::thread::spawn(move || {
        runtime.block_on(daemon::run(socket, config, async {
            let _ = stopped.await;
        }))
    });
    let result = f(port);
    let _ = stop.send(());
    match server.join() {
        Ok(Ok(())) => result,
        Ok(Err(e)) => result.and(Err(e).context("the in-process daemon failed")),
        Err(_) => result.and(Err(anyhow::anyhow!("the in-process daemon panicked"))),
    }
}

/// How an in-process daemon serves.
pub struct InProcess {
    pub wait: WaitStrategy,
    pub cache: CacheTolerance,
    pub budget: ComputeBudget,
    pub control: Option<Arc<Law>>,
}

/// Whether an in-process daemon holds its sessions to `flexsim serve`'s compute budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ComputeBudget {
    Off,
    AsServe,
}

/// The aircraft a JSBSim script flies (its `<use aircraft="...">`).
pub fn script_aircraft(script: &Path) -> Result<String> {
    let text = std::fs::read_to_string(script).with_context(|| format!("reading the script {}", script.display()))?;
    let start = text.find("aircraft=\"").map(|i| i + "aircraft=\"".len());
    match start.and_then(|s| text[s..].find('"').map(|e| text[s..s + e].to_string())) {
        Some(name) => Ok(name),
        None => bail!("{} has no <use aircraft=\"...\"/>: is it a JSBSim script?", script.display()),
    }
}

/// The frame time of a JSBSim script (its `<run ... dt="...">`).
pub fn script_dt(script: &Path) -> Result<f64> {
    let text = std::fs::read_to_string(script).with_context(|| format!("reading the script {}", script.display()))?;
    let run = text.find("<run ").map(|i| &text[i..]).and_then(|r| r.find('>').map(|e| &r[..e]));
    let dt = run.and_then(|r| r.find("dt=\"").map(|i| &r[i + 4..])).and_then(|r| r.split('"').next());
    match dt.and_then(|d| d.trim().parse::<f64>().ok()).filter(|d| d.is_finite() && *d > 0.0) {
        Some(dt) => Ok(dt),
        None => {
            bail!("{} has no <run ... dt=\"...\"> with a positive time step: is it a JSBSim script?", script.display())
        }
    }
}

/// Whether a JSBSim script turns on JSBSim's turbulence (`atmosphere/turb-type` nonzero, in its
/// `<run>`'s properties or by an event): a run forced throughout, with no free response.
pub fn script_sets_turbulence(script: &Path) -> Result<bool> {
    const TURB_TYPE: &str = "atmosphere/turb-type";
    let text = std::fs::read_to_string(script).with_context(|| format!("reading the script {}", script.display()))?;
    let doc = roxmltree::Document::parse(&text).with_context(|| format!("{} is not XML", script.display()))?;
    let nonzero = |v: Option<&str>| v.and_then(|v| v.trim().parse::<f64>().ok()).is_some_and(|v| v != 0.0);
    Ok(doc.descendants().any(|n| {
        (n.has_tag_name("property") && n.text().map(str::trim) == Some(TURB_TYPE) && nonzero(n.attribute("value")))
            || (n.has_tag_name("set") && n.attribute("name") == Some(TURB_TYPE) && nonzero(n.attribute("value")))
    }))
}

/// `DIR/<script stem>-<level>.csv`.
pub fn default_csv(dir: &Path, script: &Path, level: Level) -> PathBuf {
    let stem = script.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
    dir.join(format!("{stem}-{}.csv", level.name()))
}
