//! `flexbridge._core`: the daemon's session table in the Python process, for the in-process
//! transport (flexbridge/inprocess.py). A `Daemon` takes the very datagrams a UDP client sends
//! and answers the very bytes `flexsim serve` would, from the same `Sessions` (exactly-once
//! frames, Equilibria in order, the same `FlexStepper`, the same control law), so that a run
//! flies the same numbers whichever transport carries its frames. Nothing but the socket is
//! left out.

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

    /// Step `seq` of session `token` with the rigid state `state` (the 18 values of a
    /// FlightState in wire order): the Step datagram these make, exchanged, and its reply as the
    /// flat tuple of `wire.StepReplyReader` when it is this session's StepReply of that seq; else
    /// the reply's bytes (an Error) for the general decoding, or None. The per-frame path: one
    /// call instead of a Python pack, an exchange and a Python unpack, with the same bytes between.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        token: u64,
        seq: u64,
        state: &Bound<'py, PyTuple>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if state.len() != wire::FLIGHT_STATE_REALS {
            return Err(PyValueError::new_err(format!(
                "a FlightState has {} values, not {}",
                wire::FLIGHT_STATE_REALS,
                state.len()
            )));
        }
        let mut values = [0.0; wire::FLIGHT_STATE_REALS];
        for (i, v) in values.iter_mut().enumerate() {
            *v = state.get_borrowed_item(i)?.extract::<f64>()?;
        }
        let request =
            wire::encode(&Datagram::new(Body::Step(Frame { token, seq, state: FlightState::from_values(values) })));
        let Some(reply) = self.sessions.handle(Instant::now(), HERE, &request) else {
            return Ok(py.None().into_bound(py));
        };
        match flat_reply(py, &reply, token, seq)? {
            Some(flat) => Ok(flat.into_any()),
            None => Ok(PyBytes::new(py, &reply).into_any()),
        }
    }

    /// How many sessions are open.
    fn __len__(&self) -> usize {
        self.sessions.len()
    }
}

/// The wire's kind number of a StepReply: its place in `wire::Body` (docs/protocol.md).
const STEP_REPLY_KIND: u32 = 5;

/// A reply's bytes as the flat tuple `struct.unpack` gives of a StepReply (flexbridge/wire.py's
/// StepReplyReader: magic, version, kind, token, seq, loads, loads_next, then each vector's
/// length and values), when they are this session's StepReply of `seq`; else None. Read in
/// place, as the Python reader does, with no decoding into vectors on the way.
fn flat_reply<'py>(py: Python<'py>, raw: &[u8], token: u64, seq: u64) -> PyResult<Option<Bound<'py, PyTuple>>> {
    let word = |at: usize| raw.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    const HEADER: usize = 10;
    let (Some(magic), Some(version), Some(kind)) = (
        raw.get(0..4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes"))),
        raw.get(4..6).map(|b| u16::from_le_bytes(b.try_into().expect("2 bytes"))),
        raw.get(6..HEADER).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes"))),
    ) else {
        return Ok(None);
    };
    if magic != wire::MAGIC || version != wire::VERSION || kind != STEP_REPLY_KIND {
        return Ok(None);
    }
    if word(HEADER) != Some(token) || word(HEADER + 8) != Some(seq) {
        return Ok(None);
    }
    // Offsets of the three length words: after token, seq and the ten loads; after each vector.
    let mut counts = [0usize; 3];
    let mut at = HEADER + 16 + 80;
    for n in &mut counts {
        let Some(len) = word(at).and_then(|w| usize::try_from(w).ok()).filter(|&w| w <= wire::MAX_DATAGRAM / 8) else {
            return Ok(None);
        };
        *n = len;
        at += 8 + 8 * len;
    }
    if at != raw.len() {
        return Ok(None);
    }
    // Item k of the tuple: the five header and id fields, then every 8-byte word after seq as a
    // float but the three lengths, which are ints.
    let lengths = [15, 16 + counts[0], 17 + counts[0] + counts[1]];
    let n_items = 18 + counts.iter().sum::<usize>();
    let item = |k: usize| -> PyResult<Bound<'py, PyAny>> {
        Ok(match k {
            0 => u64::from(magic).into_pyobject(py)?.into_any(),
            1 => u64::from(version).into_pyobject(py)?.into_any(),
            2 => u64::from(kind).into_pyobject(py)?.into_any(),
            3 => token.into_pyobject(py)?.into_any(),
            4 => seq.into_pyobject(py)?.into_any(),
            k => {
                let w = word(HEADER + 16 + 8 * (k - 5)).expect("within the checked length");
                if lengths.contains(&k) {
                    w.into_pyobject(py)?.into_any()
                } else {
                    PyFloat::new(py, f64::from_bits(w)).into_any()
                }
            }
        })
    };
    let items = (0..n_items).map(item).collect::<PyResult<Vec<_>>>()?;
    Ok(Some(PyTuple::new(py, items)?))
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
    m.add("CoreError", m.py().get_type::<CoreError>())?;
    // The wire protocol this core speaks: flexbridge/wire.py must speak the same.
    m.add("PROTOCOL_VERSION", wire::VERSION)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
