//! `flexsim flightgear`: the real-time aircraft and its 3D model written into the run's folder,
//! the listener in this process, FlightGear as a child (docs/flightgear.md).

use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result};

use flexsim::control::actuator::Actuators;
use flexsim::flex::{FlowCondition, Level, Loads, RigidInputs, Surfaces};
use flexsim::flightgear::script::Schedule;
use flexsim::jsbsim::property;
use flexsim::jsbsim::realtime::{self, NativeSockets};
use flexsim::model::AircraftModel;
use flexsim::units;

use super::load;
use super::serving::{listen_native, native_exchange};
use crate::args::{FlightGearArgs, LoadsArg, ServeNativeArgs};

const APT: &str = "sudo apt-get install flightgear xvfb libgl1-mesa-dri";

pub fn flightgear(dir: PathBuf, a: FlightGearArgs) -> Result<()> {
    let m = load(&dir, &a.conf)?;
    let schedule = match &a.script {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading --script {}", path.display()))?;
            Some(Schedule::parse(&text).with_context(|| format!("--script {}", path.display()))?)
        }
        None => None,
    };
    watch_ctrl_c()?;
    let fgfs = find_fgfs(a.fgfs.as_deref())?;
    if a.headless && which("xvfb-run").is_none() {
        anyhow::bail!("--headless needs xvfb-run, which is not installed: {APT}");
    }
    let out = &a.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize().with_context(|| format!("resolving {}", out.display()))?;
    let run_path = out.join("flightgear.json");
    // Written when the flight starts: whoever waits for it must not find the last run's.
    let _ = std::fs::remove_file(&run_path);
    let fg_home = a.fg_home.clone().unwrap_or_else(|| out.join("fg-home"));
    std::fs::create_dir_all(&fg_home).with_context(|| format!("creating {}", fg_home.display()))?;

    let sockets =
        NativeSockets { listener_host: "localhost".into(), state_port: free_udp_port()?, loads_port: free_udp_port()? };
    let telnet = if a.telnet == 0 { free_tcp_port()? } else { a.telnet };
    let aircraft = write_aircraft(&dir, &m, &sockets, &out)?;
    let level: Level = a.level.into();
    let loads = match (a.loads, level) {
        (_, Level::Rigid) => Loads::default(),
        _ => flexsim::jsbsim::scripts::coupled_trim_loads(&m).context("the coupled trim's loads")?,
    };

    let launch =
        Launch { fgfs: &fgfs, headless: a.headless, geometry: &a.geometry, fg_home: &fg_home, extra: &a.fgfs_args };
    // FlightGear's JSBSim trims on its own Earth (gravity at its latitude, its rotation), a little
    // off the reference's flat one, so the reference's loads are not those at its trim. Trim
    // passes: FlightGear trims with the loads it is given, the flexible model's static loads at
    // that state are the next pass's, until they agree to what the trim resolves.
    let reference_loads = loads;
    let mut passes = Vec::new();
    let mut loads = loads;
    if a.loads == LoadsArg::Live && level != Level::Rigid {
        let zeta = a.damping.resolve(&m)?;
        let model = Arc::new(m.clone());
        let mut history: Vec<(Loads, Loads)> = Vec::new();
        for pass in 1..=a.trim_passes {
            let options = fgfs_options(&m, &aircraft, &loads, telnet, &a.geometry);
            let (child, pid) = launch.spawn(&options, &out.join(format!("fgfs-trim-{pass}.log")))?;
            let child = Mutex::new(child);
            let state = trimmed_state(telnet, &child);
            stop_group(&child, pid)?;
            if INTERRUPTED.load(Ordering::SeqCst) {
                anyhow::bail!("interrupted in trim pass {pass}: FlightGear stopped, nothing flown");
            }
            let (flow, inputs) = state?;
            let at_trim =
                flexsim::flex::FlexStepper::new(model.clone(), zeta.clone(), level)?.start(flow, &inputs)?.loads;
            let change = coefficient_change(&m, flow, &loads, &at_trim);
            println!(
                "flexsim flightgear: trim pass {pass}: the flexible loads at FlightGear's trim differ from those it \
                 trimmed with by {change:.1e} in coefficient"
            );
            passes.push(
                serde_json::json!({ "preset": loads_json(&loads), "at_trim": loads_json(&at_trim), "change": change }),
            );
            if change < TRIM_RESOLUTION {
                loads = at_trim;
                break;
            }
            // Presetting the loads found shrinks the difference by some 0.4 a pass (conf3): from
            // the second pass on, the fixed point of the line through the last two passes.
            let next = match history.last() {
                Some((p, f)) => fixed_point((p, f), (&loads, &at_trim)),
                None => at_trim,
            };
            history.push((loads, at_trim));
            loads = next;
        }
    }
    let options = fgfs_options(&m, &aircraft, &loads, telnet, &a.geometry);
    let log_path = out.join("fgfs.log");
    let record = out.join("listener.csv");
    let listener_args = ServeNativeArgs {
        conf: a.conf.clone(),
        listen: SocketAddr::from(([127, 0, 0, 1], sockets.state_port)),
        reply: SocketAddr::from(([127, 0, 0, 1], sockets.loads_port)),
        level: a.level,
        damping: a.damping.clone(),
        record: Some(record.clone()),
        control: None,
    };
    let listener = match a.loads {
        LoadsArg::Live => Some(native_exchange(&dir, &listener_args)?),
        LoadsArg::Held => None,
    };

    let (child, pid) = launch.spawn(&options, &log_path)?;
    let child = Arc::new(Mutex::new(child));
    let manoeuvre = schedule.map(|s| {
        let child = child.clone();
        std::thread::spawn(move || replay(&s, telnet, &child))
    });
    let run = serde_json::json!({
        "conf": m.name,
        "level": format!("{level:?}"),
        "loads": format!("{:?}", a.loads).to_lowercase(),
        "fgfs": fgfs,
        "fgfs_pid": pid,
        "fgfs_log": log_path,
        "fgfs_options": options,
        "fg_home": fg_home,
        "telnet_port": telnet,
        "state_port": sockets.state_port,
        "loads_port": sockets.loads_port,
        "record": if listener.is_some() { Some(&record) } else { None },
        "trim_loads": loads_json(&loads),
        "reference_trim_loads": loads_json(&reference_loads),
        "trim_passes": passes,
    });
    std::fs::write(&run_path, serde_json::to_string_pretty(&run)?)
        .with_context(|| format!("writing {}", run_path.display()))?;
    println!(
        "flexsim flightgear: FlightGear (pid {pid}) flies {} ({}), log {}; property server on port {telnet}; Ctrl-C \
         stops it",
        realtime::native_name(&m),
        if listener.is_some() { "live loads" } else { "loads held at the coupled trim's" },
        log_path.display()
    );

    let runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    let stop = {
        let child = child.clone();
        async move {
            exited(child).await;
            if !INTERRUPTED.load(Ordering::SeqCst) {
                tracing::info!("FlightGear exited");
            }
        }
    };
    let served = runtime.block_on(async {
        match listener {
            Some((exchange, rec)) => {
                listen_native(listener_args.listen, listener_args.reply, exchange, rec, stop).await
            }
            None => {
                stop.await;
                Ok(())
            }
        }
    });
    let status = stop_group(&child, pid);
    if let Some(thread) = manoeuvre {
        match thread.join() {
            Ok(Err(e)) if !INTERRUPTED.load(Ordering::SeqCst) => {
                tracing::warn!("the script's manoeuvre stopped: {e:#}")
            }
            _ => {}
        }
    }
    served?;
    let status = status?;
    if a.loads == LoadsArg::Live {
        println!("flexsim flightgear: the listener's record is {}", record.display());
    }
    if let Some(code) = status.filter(|s| !s.success()).and_then(|s| s.code()) {
        anyhow::bail!("FlightGear exited with status {code}: see {}", log_path.display());
    }
    Ok(())
}

/// How fgfs is started: the program, on a virtual display or not, its home and the user's options.
struct Launch<'a> {
    fgfs: &'a Path,
    headless: bool,
    geometry: &'a str,
    fg_home: &'a Path,
    extra: &'a [String],
}

impl Launch<'_> {
    /// fgfs in a process group of its own (so that xvfb-run, its X server and fgfs stop together),
    /// its output to `log`.
    fn spawn(&self, options: &[String], log: &Path) -> Result<(Child, u32)> {
        let file = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let mut command = if self.headless {
            let mut c = Command::new("xvfb-run");
            c.args(["-a", "-s", &format!("-screen 0 {}x24", self.geometry)]).arg(self.fgfs);
            c
        } else {
            Command::new(self.fgfs)
        };
        command
            .args(options)
            .args(self.extra)
            .env("FG_HOME", self.fg_home)
            // FlightGear aborts on D-Bus warnings by default, and a headless machine has no session bus.
            .env("DBUS_FATAL_WARNINGS", "0")
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file);
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let child = command.spawn().with_context(|| format!("starting {}", self.fgfs.display()))?;
        let pid = child.id();
        Ok((child, pid))
    }
}

/// Trim passes stop when the loads change by less than this in coefficient (CL, CY, Cl, Cm, Cn):
/// 2e-5 in Cm moves alpha by some 5e-6 rad (Cm_alpha is -3.6 to -4), below what the altitude
/// and pitch of a minute's flight show.
const TRIM_RESOLUTION: f64 = 2e-5;

/// Each load's fixed point of the straight line through two passes (preset p, loads at the
/// trim f): f = f_b + k (p - p_b) with k the slope, so p = f at f_b + k (f_b - p_b) / (1 - k).
/// Where the slope is undefined or does not shrink, the last loads are taken as they are.
fn fixed_point((pa, fa): (&Loads, &Loads), (pb, fb): (&Loads, &Loads)) -> Loads {
    let (pa, fa, pb, fb) = (pa.to_array(), fa.to_array(), pb.to_array(), fb.to_array());
    let next: Vec<f64> = (0..5)
        .map(|i| {
            let k = (fb[i] - fa[i]) / (pb[i] - pa[i]);
            if k.is_finite() && k.abs() < 0.9 { fb[i] + k * (fb[i] - pb[i]) / (1.0 - k) } else { fb[i] }
        })
        .collect();
    Loads::from_slice(&next)
}

/// The largest change between two sets of loads as aerodynamic coefficients at `flow`.
fn coefficient_change(m: &AircraftModel, flow: FlowCondition, a: &Loads, b: &Loads) -> f64 {
    let g = &m.geometry;
    let qs = flow.dynamic_pressure_pa() * g.sw_m2;
    let scale = [qs, qs, qs * g.bw_m, qs * g.cw_m, qs * g.bw_m];
    a.to_array().iter().zip(b.to_array()).zip(scale).map(|((x, y), s)| (x - y).abs() / s).fold(0.0, f64::max)
}

/// How often FlightGear's property server reads its socket (it is also bounded by the pictures).
const PROPS_HZ: u32 = 120;

/// How long FlightGear may take to start and trim (scenery, a first navigation cache).
const START_TIMEOUT: Duration = Duration::from_secs(240);

/// FlightGear's property server once its JSBSim flies (its clock has started after the trim).
fn wait_flying(port: u16, child: &Mutex<Child>) -> Result<Props> {
    let deadline = std::time::Instant::now() + START_TIMEOUT;
    loop {
        if INTERRUPTED.load(Ordering::SeqCst) {
            anyhow::bail!("interrupted");
        }
        if !fgfs_running(child) {
            anyhow::bail!("FlightGear stopped before it flew: see its log in the run's folder");
        }
        if std::time::Instant::now() > deadline {
            anyhow::bail!("FlightGear did not fly within {} s", START_TIMEOUT.as_secs());
        }
        if let Ok(mut p) = Props::connect(port)
            && p.get(SIM_TIME).is_ok_and(|t| t > 0.1)
        {
            return Ok(p);
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

const SIM_TIME: &str = "/fdm/jsbsim/simulation/sim-time-sec";

/// The state FlightGear's JSBSim trimmed to, read from its property server once it flies.
fn trimmed_state(port: u16, child: &Mutex<Child>) -> Result<(FlowCondition, RigidInputs)> {
    let mut props = wait_flying(port, child)?;
    let mut get = |name: &str| props.get(&format!("/fdm/jsbsim/{name}"));
    let j = |i: usize| flexsim::jsbsim::exchange::REQUIRED_STATE[i];
    let flow = FlowCondition::new(get(j(0))? * units::M_PER_FT, get(j(1))? * units::KG_M3_PER_SLUG_FT3)?;
    let surfaces: Vec<f64> = (7..15).map(|i| get(j(i))).collect::<Result<_>>()?;
    let surfaces = Surfaces::from_array(surfaces.try_into().map_err(|_| anyhow::anyhow!("eight surfaces"))?);
    let inputs = RigidInputs::new(get(j(2))?, get(j(3))?, [get(j(4))?, get(j(5))?, get(j(6))?], surfaces)?;
    Ok((flow, inputs))
}

/// A script's manoeuvre on FlightGear's controls, on the JSBSim clock, until it has ended (or
/// FlightGear or Ctrl-C stops the flight). FlightGear answers its property server once a
/// picture, so a command changes at its frame rate (20-40 Hz here): the 0.1 s ramps of the
/// real-time scripts become a few steps.
fn replay(schedule: &Schedule, port: u16, child: &Mutex<Child>) -> Result<()> {
    let mut props = wait_flying(port, child)?;
    let controls = schedule.controls();
    let mut sent = vec![f64::NAN; controls.len()];
    loop {
        if INTERRUPTED.load(Ordering::SeqCst) || !fgfs_running(child) {
            return Ok(());
        }
        let t = props.get(SIM_TIME)?;
        for (c, last) in controls.iter().zip(sent.iter_mut()) {
            let v = c.flightgear_value(schedule.command_at(*c, t));
            if v != *last {
                props.set(c.flightgear_property(), v)?;
                *last = v;
            }
        }
        if t > schedule.end_s() {
            // Answered after the last set: FlightGear has taken it before the connection closes.
            props.get(SIM_TIME)?;
            println!("flexsim flightgear: the script's manoeuvre has been flown (to {t:.1} s)");
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// FlightGear's property server (`--telnet`) in its data mode: one value per `get`.
struct Props {
    reader: std::io::BufReader<std::net::TcpStream>,
    writer: std::net::TcpStream,
}

impl Props {
    fn connect(port: u16) -> Result<Props> {
        let stream = std::net::TcpStream::connect(("127.0.0.1", port))?;
        stream.set_read_timeout(Some(Duration::from_secs(10)))?;
        let mut props = Props { reader: std::io::BufReader::new(stream.try_clone()?), writer: stream };
        std::io::Write::write_all(&mut props.writer, b"data\r\n")?;
        Ok(props)
    }

    /// A value set: the data mode answers a `set` with nothing.
    fn set(&mut self, path: &str, value: f64) -> Result<()> {
        std::io::Write::write_all(&mut self.writer, format!("set {path} {value}\r\n").as_bytes())?;
        Ok(())
    }

    fn get(&mut self, path: &str) -> Result<f64> {
        std::io::Write::write_all(&mut self.writer, format!("get {path}\r\n").as_bytes())?;
        let mut line = String::new();
        std::io::BufRead::read_line(&mut self.reader, &mut line)?;
        line.trim().parse().with_context(|| format!("FlightGear's {path} is {:?}, not a number", line.trim()))
    }
}

/// fgfs's options: the aircraft from the run's folder, in the air at the paper's condition with
/// its own JSBSim atmosphere and no wind (FlightGear's weather would change both), trimmed by
/// FlightGear's JSBSim with the coupled trim's loads already applied, the property server on.
fn fgfs_options(m: &AircraftModel, aircraft: &Path, loads: &Loads, telnet: u16, geometry: &str) -> Vec<String> {
    let f = &m.flight;
    let h_ft = flexsim::atmosphere::geometric_from_geopotential_m(f.altitude_m) / units::M_PER_FT;
    let v_fps = f.speed_m_s / units::M_PER_FT;
    let mut o: Vec<String> = [
        "--fdm=jsb".to_string(),
        format!("--aircraft-dir={}", aircraft.display()),
        format!("--aircraft={}", realtime::native_name(m)),
        "--in-air".into(),
        format!("--altitude={h_ft}"),
        // Body speed with the trim to come: JSBSim's trim keeps the airspeed and finds alpha.
        format!("--uBody={v_fps}"),
        "--vBody=0".into(),
        "--wBody=0".into(),
        format!("--heading={}", flexsim::jsbsim::aircraft::CRUISE_HEADING_DEG),
        "--pitch=0".into(),
        "--roll=0".into(),
        "--trim".into(),
        "--wind=0@0".into(),
        "--turbulence=0".into(),
        "--prop:/environment/params/control-fdm-atmosphere=false".into(),
        // FlightGear sets JSBSim's temperature and sea-level pressure every frame whatever the
        // line above says; its default weather then drifts them from ISA towards its METAR's
        // (+5 K and +2 % pressure in 35 s, and the aircraft climbs). Frozen, they stay ISA.
        "--prop:/environment/params/metar-updates-environment=false".into(),
        // The property server; `--telnet=PORT` would poll it at 2.5 Hz (8 s for 20 reads, measured),
        // this at every picture.
        format!("--props=socket,bi,{PROPS_HZ},,{telnet},tcp"),
        format!("--geometry={geometry}"),
        // Midsummer noon at the start (FlightGear's default, Keflavik, 64 N): the sun high, the
        // same light every run.
        "--start-date-lat=2020:06:21:12:00:00".into(),
        "--disable-sound".into(),
        "--disable-ai-traffic".into(),
        "--disable-real-weather-fetch".into(),
        "--disable-splash-screen".into(),
        "--disable-terrasync".into(),
    ]
    .into();
    for (name, value) in preset_loads(loads) {
        o.push(format!("--prop:/fdm/jsbsim/{name}={value}"));
    }
    o
}

/// The five load properties and their values in JSBSim's units.
fn preset_loads(l: &Loads) -> [(&'static str, f64); 5] {
    [
        (property::FLEX_LIFT_LBF, l.lift_n / units::N_PER_LBF),
        (property::FLEX_SIDE_LBF, l.side_n / units::N_PER_LBF),
        (property::FLEX_ROLL_LBFFT, l.roll_n_m / units::N_M_PER_LBF_FT),
        (property::FLEX_PITCH_LBFFT, l.pitch_n_m / units::N_M_PER_LBF_FT),
        (property::FLEX_YAW_LBFFT, l.yaw_n_m / units::N_M_PER_LBF_FT),
    ]
}

fn loads_json(l: &Loads) -> serde_json::Value {
    preset_loads(l).iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect()
}

/// The real-time aircraft for these sockets, and its 3D model, under OUT/aircraft/; returns the
/// folder FlightGear's --aircraft-dir names.
fn write_aircraft(dir: &Path, m: &AircraftModel, sockets: &NativeSockets, out: &Path) -> Result<PathBuf> {
    let actuators = Actuators::load(dir)?;
    let name = realtime::native_name(m);
    for f in realtime::generate_native(m, &actuators, sockets)
        .into_iter()
        .chain(flexsim::flightgear::aircraft_files(m, sockets))
    {
        let path = out.join(&f.relative_path);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        std::fs::write(&path, &f.text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(out.join("aircraft").join(name))
}

fn find_fgfs(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
        anyhow::bail!("--fgfs {}: no such program", p.display());
    }
    which("fgfs").or_else(|| Some(PathBuf::from("/usr/games/fgfs")).filter(|p| p.is_file())).ok_or_else(|| {
        anyhow::anyhow!(
            "FlightGear is not installed (no fgfs on the PATH or in /usr/games): install it with `{APT}` (Debian, \
             Ubuntu: FlightGear 2020.3, about 1.3 GB), or give the program with --fgfs"
        )
    })
}

fn which(program: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")
        .and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(program)).find(|p| p.is_file()))
}

/// A port that was free a moment ago (FlightGear's JSBSim binds its input itself, the listener
/// its own: neither can be handed a socket).
fn free_udp_port() -> Result<u16> {
    Ok(UdpSocket::bind("127.0.0.1:0").context("finding a free UDP port")?.local_addr()?.port())
}

fn free_tcp_port() -> Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0").context("finding a free TCP port")?.local_addr()?.port())
}

/// Set by Ctrl-C (SIGINT), for every phase: the trim passes as much as the flight.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Ctrl-C from now on sets [`INTERRUPTED`] instead of killing this process, so that FlightGear is
/// never left running without it.
fn watch_ctrl_c() -> Result<()> {
    let runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    let mut sigint = runtime
        .block_on(async { tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt()) })
        .context("installing the Ctrl-C handler")?;
    std::thread::spawn(move || {
        runtime.block_on(async {
            if sigint.recv().await.is_some() {
                tracing::info!("Ctrl-C: stopping FlightGear and the listener");
                INTERRUPTED.store(true, Ordering::SeqCst);
            }
        })
    });
    Ok(())
}

fn fgfs_running(child: &Mutex<Child>) -> bool {
    child.lock().map(|mut c| matches!(c.try_wait(), Ok(None))).unwrap_or(false)
}

/// Resolves when FlightGear exits or Ctrl-C comes.
async fn exited(child: Arc<Mutex<Child>>) {
    loop {
        if !fgfs_running(&child) || INTERRUPTED.load(Ordering::SeqCst) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Stops FlightGear's process group (xvfb-run, its X server and fgfs) if it still runs: SIGTERM,
/// then SIGKILL after 10 s. Its exit status when it had ended by itself.
fn stop_group(child: &Mutex<Child>, pid: u32) -> Result<Option<std::process::ExitStatus>> {
    let mut child = child.lock().map_err(|_| anyhow::anyhow!("FlightGear's process handle is poisoned"))?;
    if let Some(status) = child.try_wait()? {
        signal_group(pid, "TERM");
        return Ok(Some(status));
    }
    signal_group(pid, "TERM");
    for _ in 0..100 {
        if child.try_wait()?.is_some() {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    tracing::warn!(pid, "FlightGear did not stop within 10 s of SIGTERM: killing it");
    signal_group(pid, "KILL");
    child.wait()?;
    Ok(None)
}

/// Signals a whole process group (there is no libc binding here for one system call).
fn signal_group(pgid: u32, signal: &str) {
    let _ =
        Command::new("kill").arg(format!("-{signal}")).arg("--").arg(format!("-{pgid}")).stderr(Stdio::null()).status();
}
