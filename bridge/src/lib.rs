//! `flexbridge._core`: the daemon's session table in the Python process, for the in-process
//! transport (flexbridge/inprocess.py). A `Daemon` takes the very datagrams a UDP client sends
//! and answers the very bytes `flexsim serve` would, from the same `Sessions` (exactly-once
//! frames, Equilibria in order, the same `FlexStepper`, the same control law), so that a run
//! flies the same numbers whichever transport carries its frames. Nothing but the socket is
//! left out. A `Frame` is the frame loop's per-frame half in one call: the state read from
//! JSBSim, the Step exchanged, the loads set.

use std::net::{Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyFloat, PyTuple};

use flexsim::control::actuator::Actuators;
use flexsim::control::law::Law;
use flexsim::flex::CacheTolerance;
use flexsim::model::SURFACES;
use flexsim::serve::daemon::{DaemonConfig, Sessions};
use flexsim::serve::wire::{self, Body, Datagram, FlightState, Frame};

create_exception!(_core, CoreError, PyException, "The in-process daemon could not be set up.");

/// The source address every datagram of an in-process daemon comes from: a session is served
/// at its own address, and here there is only one.
const HERE: SocketAddr = SocketAddr::new(std::net::IpAddr::V4(Ipv4Addr::LOCALHOST), 0);

/// A flexsim daemon without its socket: `exchange(datagram)` is one datagram sent and its reply
/// received.
#[pyclass(module = "flexbridge._core")]
struct Daemon {
    sessions: Sessions,
}

#[pymethods]
impl Daemon {
    /// A daemon serving the configurations under `aircraft_dir` (`<conf>/flex-model.toml`), its
    /// sessions' transition cache as `flexsim fly --cache-tolerance --cached-flows` (None: the
    /// defaults), with the control law at `control_law` for sessions that ask (checked against
    /// `aircraft_dir/actuators.toml`). As `flexsim fly`'s own daemon: no compute budget (its one
    /// client is this process) and no idle expiry.
    #[new]
    #[pyo3(signature = (aircraft_dir, cache_tolerance=None, cached_flows=None, control_law=None))]
    fn new(
        aircraft_dir: PathBuf,
        cache_tolerance: Option<f64>,
        cached_flows: Option<usize>,
        control_law: Option<PathBuf>,
    ) -> PyResult<Self> {
        let cache = CacheTolerance::with_options(cache_tolerance, cached_flows)
            .map_err(|e| CoreError::new_err(e.to_string()))?;
        let control = match control_law {
            None => None,
            Some(path) => Some(Arc::new(load_law(&aircraft_dir, &path)?)),
        };
        let config = DaemonConfig {
            idle_timeout: Duration::MAX,
            cache,
            compute_budget: false,
            control,
            ..DaemonConfig::new(aircraft_dir)
        };
        Ok(Daemon { sessions: Sessions::new(config) })
    }

    /// The reply to `datagram` (any bytes: what is not a request gets the daemon's Error), or
    /// None where `flexsim serve` would send none.
    fn exchange<'py>(&mut self, py: Python<'py>, datagram: &[u8]) -> Option<Bound<'py, PyBytes>> {
        self.sessions.handle(Instant::now(), HERE, datagram).map(|reply| PyBytes::new(py, &reply))
    }

    /// The frame loop's in-process half for the open session `token` (`Frame`): the rigid state
    /// read through `reads` (18 `(getter, scale)`, wire order: each value is `getter() * scale`),
    /// the loads to apply set through `loads` (5 `(setter, factor)`: `setter(load * factor)`),
    /// a control law's 8 commands through `commands` (empty: the session runs none), and the
    /// watch's `eta_bound` (inf: none).
    fn frame(
        slf: &Bound<'_, Self>,
        token: u64,
        reads: Vec<(Py<PyAny>, f64)>,
        loads: Vec<(Py<PyAny>, f64)>,
        commands: Vec<Py<PyAny>>,
        eta_bound: f64,
    ) -> PyResult<CoreFrame> {
        let reads: [(Py<PyAny>, f64); wire::FLIGHT_STATE_REALS] = reads.try_into().map_err(|r: Vec<_>| {
            PyValueError::new_err(format!("a FlightState has {} values, not {}", wire::FLIGHT_STATE_REALS, r.len()))
        })?;
        let loads: [(Py<PyAny>, f64); N_LOADS] = loads
            .try_into()
            .map_err(|l: Vec<_>| PyValueError::new_err(format!("{N_LOADS} loads are set, not {}", l.len())))?;
        if !(commands.is_empty() || commands.len() == SURFACES.len()) {
            return Err(PyValueError::new_err(format!(
                "a control law commands {} surfaces, not {}",
                SURFACES.len(),
                commands.len()
            )));
        }
        Ok(CoreFrame {
            daemon: slf.clone().unbind(),
            token,
            reads,
            loads,
            commands,
            eta_bound,
            state: None,
            reply: None,
            refusal: None,
        })
    }

    /// How many sessions are open.
    fn __len__(&self) -> usize {
        self.sessions.len()
    }
}

/// The incremental loads a StepReply carries twice (at the frame's time, and to apply next).
const N_LOADS: usize = 5;

/// What `Frame.advance` did, for the Python frame loop (flexbridge/lockstep.py), which does the
/// rest in the rare cases: `DONE` everything; `ETA_PASSED` everything, and an |eta_i| passed
/// the bound (the watch flags it); `UNCHECKED` nothing set, as a load or command is not finite
/// (the loop's own setters refuse it by name: `refusal()`); `REFUSED` the reply is not this
/// frame's StepReply (an Error: `refusal()`); `NO_REPLY` the daemon sent none.
const DONE: u8 = 0;
const ETA_PASSED: u8 = 1;
const UNCHECKED: u8 = 2;
const REFUSED: u8 = 3;
const NO_REPLY: u8 = 4;

/// One in-process frame of a session, in a single call from the frame loop: the rigid state
/// read from JSBSim, the very Step datagram the UDP bridge would send, the daemon's reply, the
/// loads (and a law's commands) set into JSBSim. The Python loop does this same work with one
/// interpreted call per property; here it costs a frame some 3 us less (README, Performance).
/// The values and the order of every write are the Python loop's, so both fly the same bits.
#[pyclass(module = "flexbridge._core", name = "Frame")]
struct CoreFrame {
    daemon: Py<Daemon>,
    token: u64,
    reads: [(Py<PyAny>, f64); wire::FLIGHT_STATE_REALS],
    loads: [(Py<PyAny>, f64); N_LOADS],
    commands: Vec<Py<PyAny>>,
    eta_bound: f64,
    /// The last frame's state, the last StepReply taken (with its layout), and the last reply
    /// not taken.
    state: Option<[f64; wire::FLIGHT_STATE_REALS]>,
    reply: Option<(Vec<u8>, ReplyLayout)>,
    refusal: Option<Vec<u8>>,
}

#[pymethods]
impl CoreFrame {
    /// Frame `seq`: what it did (`DONE`, `ETA_PASSED`, `UNCHECKED`, `REFUSED`, `NO_REPLY`).
    fn advance(&mut self, py: Python<'_>, seq: u64) -> PyResult<u8> {
        self.advance_marking(py, seq, |_| {})
    }

    /// `advance`, and the nanoseconds its three parts took: reading and packing the state, the
    /// exchange with the daemon, setting the loads (`flexsim bench --profile`).
    fn advance_profiled(&mut self, py: Python<'_>, seq: u64) -> PyResult<(u8, [u64; 3])> {
        let mut last = Instant::now();
        let mut spent = [0u64; 3];
        let status = self.advance_marking(py, seq, |part| {
            let now = Instant::now();
            spent[part] = u64::try_from((now - last).as_nanos()).unwrap_or(u64::MAX);
            last = now;
        })?;
        Ok((status, spent))
    }

    /// The state the last frame sent: its 18 values in wire order (None before the first).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyTuple>>> {
        self.state.map(|s| PyTuple::new(py, s)).transpose()
    }

    /// The last StepReply taken, flat (`flexbridge.wire.StepReplyReader`'s tuple; None before the
    /// first).
    fn reply<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyTuple>>> {
        self.reply.as_ref().map(|(raw, layout)| layout.flat(py, raw)).transpose()
    }

    /// The last reply not taken (`UNCHECKED`, `REFUSED`), as bytes.
    fn refusal<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyBytes>> {
        self.refusal.as_ref().map(|r| PyBytes::new(py, r))
    }
}

impl CoreFrame {
    /// The frame, with `mark(k)` called as part k ends (0 read and pack, 1 exchange, 2 set loads).
    fn advance_marking(&mut self, py: Python<'_>, seq: u64, mut mark: impl FnMut(usize)) -> PyResult<u8> {
        if seq >= EQUILIBRIUM_SEQ_BASE {
            return Err(PyValueError::new_err(format!("Step seq {seq} is in the Equilibrium range (>= 2^63)")));
        }
        let mut values = [0.0; wire::FLIGHT_STATE_REALS];
        for (v, (read, scale)) in values.iter_mut().zip(&self.reads) {
            *v = read.bind(py).call0()?.extract::<f64>()? * scale;
        }
        self.state = Some(values);
        let token = self.token;
        let request =
            wire::encode(&Datagram::new(Body::Step(Frame { token, seq, state: FlightState::from_values(values) })));
        mark(0);
        let reply = self.daemon.borrow_mut(py).sessions.handle(Instant::now(), HERE, &request);
        let layout = reply.as_deref().and_then(|r| ReplyLayout::of(r, token, seq));
        mark(1);
        let Some(reply) = reply else { return Ok(NO_REPLY) };
        let Some(layout) = layout else {
            self.refusal = Some(reply);
            return Ok(REFUSED);
        };
        let loads_next = layout.loads_next(&reply);
        let finite = loads_next.iter().all(|l| l.is_finite())
            && (self.commands.is_empty() || layout.commands(&reply).all(f64::is_finite));
        let within = layout.eta(&reply).all(|e| e <= self.eta_bound && e >= -self.eta_bound);
        if !finite {
            self.refusal = Some(reply);
            return Ok(UNCHECKED);
        }
        for ((set, factor), load) in self.loads.iter().zip(loads_next) {
            set.call1(py, (load * factor,))?;
        }
        for (set, command) in self.commands.iter().zip(layout.commands(&reply)) {
            set.call1(py, (command,))?;
        }
        self.reply = Some((reply, layout));
        mark(2);
        Ok(if within { DONE } else { ETA_PASSED })
    }
}

/// The wire's kind number of a StepReply: its place in `wire::Body` (docs/protocol.md).
const STEP_REPLY_KIND: u32 = 5;
/// The first seq of the Equilibrium range (flexbridge/client.py).
const EQUILIBRIUM_SEQ_BASE: u64 = 1 << 63;

/// Where a StepReply's fields sit in its bytes, read in place with no decoding into vectors:
/// header, token, seq, loads, loads_next, then each vector's length and values (eta, eta_dot,
/// commands).
struct ReplyLayout {
    counts: [usize; 3],
}

impl ReplyLayout {
    const HEADER: usize = wire::HEADER_LEN;
    const LOADS: usize = Self::HEADER + 16;

    fn word(raw: &[u8], at: usize) -> Option<u64> {
        raw.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    /// The layout of `raw` when it is the StepReply of session `token`'s frame `seq`, else None.
    fn of(raw: &[u8], token: u64, seq: u64) -> Option<Self> {
        let magic = u32::from_le_bytes(raw.get(0..4)?.try_into().ok()?);
        let version = u16::from_le_bytes(raw.get(4..6)?.try_into().ok()?);
        let kind = u32::from_le_bytes(raw.get(6..Self::HEADER)?.try_into().ok()?);
        if magic != wire::MAGIC || version != wire::VERSION || kind != STEP_REPLY_KIND {
            return None;
        }
        if Self::word(raw, Self::HEADER)? != token || Self::word(raw, Self::HEADER + 8)? != seq {
            return None;
        }
        let mut counts = [0usize; 3];
        let mut at = Self::LOADS + 16 * N_LOADS;
        for n in &mut counts {
            *n = usize::try_from(Self::word(raw, at)?).ok().filter(|&w| w <= wire::MAX_DATAGRAM / 8)?;
            at += 8 + 8 * *n;
        }
        (at == raw.len()).then_some(ReplyLayout { counts })
    }

    fn reals(raw: &[u8], at: usize, n: usize) -> impl Iterator<Item = f64> + '_ {
        raw[at..at + 8 * n].chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn loads_next(&self, raw: &[u8]) -> [f64; N_LOADS] {
        let mut loads = [0.0; N_LOADS];
        for (l, v) in loads.iter_mut().zip(Self::reals(raw, Self::LOADS + 8 * N_LOADS, N_LOADS)) {
            *l = v;
        }
        loads
    }

    fn eta<'a>(&self, raw: &'a [u8]) -> impl Iterator<Item = f64> + 'a {
        Self::reals(raw, Self::LOADS + 16 * N_LOADS + 8, self.counts[0])
    }

    fn commands<'a>(&self, raw: &'a [u8]) -> impl Iterator<Item = f64> + 'a {
        let at = Self::LOADS + 16 * N_LOADS + 24 + 8 * (self.counts[0] + self.counts[1]);
        Self::reals(raw, at, self.counts[2])
    }

    /// The reply as the flat tuple `struct.unpack` gives (flexbridge/wire.py's StepReplyReader):
    /// the five header and id fields, then every 8-byte word after seq as a float but the three
    /// lengths, which are ints.
    fn flat<'py>(&self, py: Python<'py>, raw: &[u8]) -> PyResult<Bound<'py, PyTuple>> {
        let counts = self.counts;
        let lengths = [15, 16 + counts[0], 17 + counts[0] + counts[1]];
        let n_items = 18 + counts.iter().sum::<usize>();
        let item = |k: usize| -> PyResult<Bound<'py, PyAny>> {
            Ok(match k {
                0 => u64::from(wire::MAGIC).into_pyobject(py)?.into_any(),
                1 => u64::from(wire::VERSION).into_pyobject(py)?.into_any(),
                2 => u64::from(STEP_REPLY_KIND).into_pyobject(py)?.into_any(),
                3 | 4 => Self::word(raw, Self::HEADER + 8 * (k - 3)).expect("checked").into_pyobject(py)?.into_any(),
                k => {
                    let w = Self::word(raw, Self::LOADS + 8 * (k - 5)).expect("within the checked length");
                    if lengths.contains(&k) {
                        w.into_pyobject(py)?.into_any()
                    } else {
                        PyFloat::new(py, f64::from_bits(w)).into_any()
                    }
                }
            })
        };
        let items = (0..n_items).map(item).collect::<PyResult<Vec<_>>>()?;
        PyTuple::new(py, items)
    }
}

fn load_law(aircraft_dir: &std::path::Path, path: &std::path::Path) -> PyResult<Law> {
    let fail = |e: String| CoreError::new_err(format!("the control law {}: {e}", path.display()));
    let law = Law::load(path).map_err(|e| fail(e.to_string()))?;
    let actuators = Actuators::load(aircraft_dir).map_err(|e| fail(e.to_string()))?;
    law.check_actuators(&actuators).map_err(|e| fail(e.to_string()))?;
    Ok(law)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Daemon>()?;
    m.add_class::<CoreFrame>()?;
    for (name, value) in [
        ("DONE", DONE),
        ("ETA_PASSED", ETA_PASSED),
        ("UNCHECKED", UNCHECKED),
        ("REFUSED", REFUSED),
        ("NO_REPLY", NO_REPLY),
    ] {
        m.add(name, value)?;
    }
    m.add("CoreError", m.py().get_type::<CoreError>())?;
    // The wire protocol this core speaks: flexbridge/wire.py must speak the same.
    m.add("PROTOCOL_VERSION", wire::VERSION)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
