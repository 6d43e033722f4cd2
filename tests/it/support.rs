//! What more than one test file needs: the repository's paths, the project's Python, the
//! `flexsim` binary, a few conversions, and the daemon's log captured in-process per test.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::{Arc, Mutex, Once};
use std::time::{Duration, Instant};

use flexsim::flex::{FlowCondition, RigidInputs, Surfaces};
use flexsim::model::AircraftModel;
use flexsim::serve::wire::{self, Body, Datagram, FlightState};
use tracing_subscriber::Layer;
use tracing_subscriber::filter::{LevelFilter, dynamic_filter_fn};
use tracing_subscriber::layer::SubscriberExt;

/// The repository: the crate's manifest directory.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The committed aircraft and their data files.
pub fn aircraft_dir() -> PathBuf {
    root().join("aircraft")
}

/// A configuration of the paper, from its data file.
pub fn conf(name: &str) -> AircraftModel {
    AircraftModel::load_named(&aircraft_dir(), name).unwrap()
}

/// The project venv's Python (or `FLEXSIM_PYTHON`), which has the jsbsim package.
pub fn python() -> PathBuf {
    let p = std::env::var_os("FLEXSIM_PYTHON").map(PathBuf::from).unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(p.exists(), "{} is missing: run `make venv` (make test does)", p.display());
    p
}

/// The `flexsim` binary built for these tests, run from the repository.
pub fn flexsim_cmd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_flexsim"));
    c.current_dir(root());
    c
}

/// Ctrl-C (SIGINT) to `child`, as a user stops a service; whether `kill` sent it.
pub fn sigint(child: &Child) -> bool {
    Command::new("kill").args(["-INT", &child.id().to_string()]).status().map(|s| s.success()).unwrap_or(false)
}

/// `child`'s exit status once it has exited, or None if it is still running after `deadline`.
pub fn wait_until(child: &mut Child, deadline: Duration) -> Option<ExitStatus> {
    let end = Instant::now() + deadline;
    while Instant::now() < end {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// A CSV as columns by name.
pub fn columns(path: &Path) -> std::collections::HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for line in lines {
        for (c, v) in cols.iter_mut().zip(line.split(',')) {
            c.push(v.parse().unwrap());
        }
    }
    names.into_iter().zip(cols).collect()
}

/// A number of a data file, written as a float or an integer.
pub fn num(v: &toml::Value) -> f64 {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64)).unwrap()
}

/// The bits of each value, for comparisons bit for bit.
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// One datagram carrying `body`.
pub fn encode(body: Body) -> Vec<u8> {
    wire::encode(&Datagram::new(body))
}

/// A wire state in the core's types, converted here independently of the daemon.
pub fn core(s: &FlightState) -> (FlowCondition, RigidInputs) {
    let flow = FlowCondition::new(s.v_m_s, s.rho_kg_m3).unwrap();
    let rates = [s.p_rad_s, s.q_rad_s, s.r_rad_s];
    let inputs = RigidInputs::new(s.alpha_rad, s.beta_rad, rates, Surfaces::from_array(s.surfaces_rad)).unwrap();
    (flow, inputs)
}

// ---- the captured log -----------------------------------------------------------------------
//
// All tests run in one process, in parallel threads, so the log is captured per thread: one
// global subscriber (installed once) formats the INFO-and-above lines of a thread that has a
// capture, into that capture, and ignores every other thread (its filter, asked at every event,
// says so before anything is formatted). A test hands its capture to exactly the threads it owns: its own, and those it
// starts (`Log::attach`, or `Log::runtime` for a tokio runtime and its blocking pool).
//
// Not a thread-scoped subscriber per test (`tracing::subscriber::set_default`): tracing caches
// each callsite's interest, and while one scoped subscriber is the only one, a callsite first
// reached on another thread (no subscriber there) is cached as never enabled, so the test's own
// lines at that callsite would be lost.

/// Everything the threads given this log log at INFO and above, as written.
#[derive(Clone, Default)]
pub struct Log(pub Arc<Mutex<Vec<u8>>>);

thread_local! {
    /// The log this thread's lines go to, if any.
    static CAPTURE: RefCell<Option<Log>> = const { RefCell::new(None) };
}

fn capturing() -> bool {
    CAPTURE.try_with(|c| c.borrow().is_some()).unwrap_or(false)
}

/// The global subscriber's writer: the capture of the thread that logs.
struct ToCapture;

impl std::io::Write for ToCapture {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let _ = CAPTURE.try_with(|c| {
            if let Some(log) = &*c.borrow() {
                log.0.lock().unwrap().extend_from_slice(b);
            }
        });
        Ok(b.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn install_router() {
    static ROUTER: Once = Once::new();
    ROUTER.call_once(|| {
        // Dynamic: asked at every event (a `filter_fn` would be asked once per callsite, on
        // whichever thread reached it first, and its answer cached for every thread).
        let only_captured = dynamic_filter_fn(|meta, _| *meta.level() <= tracing::Level::INFO && capturing())
            .with_max_level_hint(LevelFilter::INFO);
        let layer =
            tracing_subscriber::fmt::layer().with_writer(|| ToCapture).with_ansi(false).with_filter(only_captured);
        tracing::subscriber::set_global_default(tracing_subscriber::registry().with(layer))
            .expect("the only global subscriber");
    });
}

impl Log {
    /// A new log capturing what the calling thread logs from now on.
    pub fn capture() -> Log {
        let log = Log::default();
        log.attach();
        log
    }

    /// What the calling thread logs from now on goes (also) to this log: for a thread the test
    /// started.
    pub fn attach(&self) {
        install_router();
        CAPTURE.with(|c| *c.borrow_mut() = Some(self.clone()));
    }

    /// A current-thread tokio runtime (what `#[tokio::test]` builds) whose every thread, the
    /// blocking pool's included, logs to this log; to be run on a thread attached to it.
    pub fn runtime(&self) -> tokio::runtime::Runtime {
        let log = self.clone();
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .on_thread_start(move || log.attach())
            .build()
            .expect("a tokio runtime")
    }
}
