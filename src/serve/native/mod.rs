//! JSBSim's own sockets as the bridge, for real-time hosts (`jsbsim --realtime`, FlightGear):
//! `flexsim serve-native` (docs/protocol.md, "The native JSBSim exchange").
//!
//! The host's `<output type="SOCKET" protocol="UDP">` sends one text line per frame, after a
//! `<LABELS>` line sent once when it initializes; its `<input type="QTJSBSIM">` reads one
//! `stamp,v1,v2,...` datagram per frame and drops any whose stamp is older than the newest it
//! took. This module owns both layouts (the generator of the real-time aircraft writes them from
//! the constants here) and [`Exchange`], the listener's state: it maps labels to inputs, advances
//! the flexible state by the time-stamp difference with the same [`FlexStepper`] as the lockstep
//! daemon, tells a new flight from a late packet, and holds a reply back when the host has not
//! read the previous one yet (its input reads one datagram per frame, so an unread reply would
//! otherwise add a frame of lag for good). [`Exchange`] takes the time as an argument and never
//! touches a socket; [`run`] is the thin tokio loop around it.

use std::fmt::Write as _;
use std::future::Future;
use std::io::Write;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tracing::{debug, info, warn};

use crate::control::law::{Law, LawState, Reading, run_frame};
use crate::flex::ranges::{self, Range};
use crate::flex::{
    FlexError, FlexStepper, FlowCondition, FrameOutput, Input, InputOutOfRange, Level, RigidInputs, Surfaces,
};
use crate::jsbsim::exchange::{
    ALPHA_DOT, APPLIED, BETA_DOT, CONF, CONF_NUMBER, DT, ECHO, FRAME_DT, LOADS_TIME, MAX_REPLY_BYTES, OPTIONAL_STATE,
    REQUIRED_STATE, conf_number, state_properties,
};
use crate::model::AircraftModel;
use crate::serve::is_transient;
use crate::serve::ratelimit::Warnings;
use crate::units;

mod exchange;
mod layout;
mod record;

pub use exchange::{Event, Exchange, Handled, NativeConfig, Start, Stats};
pub use layout::{HostFrame, Layout, reply_text};
use layout::{LABELS_ORIGIN, generated_for};
pub use record::{Row, record_header};

/// A host time that went back by more than this is a new flight; by less, a late packet.
pub const REORDER_WINDOW_S: f64 = 0.5;
/// A gap between frames longer than this (frames lost, the listener away) re-initializes the
/// flexible state at the static equilibrium instead of stepping over it.
pub const MAX_GAP_S: f64 = 0.5;
/// At most this many replies in a row are held back, so that a host that never reads them
/// (a wrong or taken `<input>` port) still gets the loads now and then.
pub const MAX_HELD_IN_ROW: u32 = 3;
/// Replies sent without the host's echo moving before the listener warns that none arrive.
pub const STUCK_REPLIES: u32 = 240;
/// No state line for this long while flying: the host stopped, paused or crashed.
pub const SILENCE: Duration = Duration::from_secs(1);
/// The echo is a printed number (12 digits): replies within this are the same reply.
const TIME_EPS_S: f64 = 1e-6;
/// The listener serves the host whose `<LABELS>` or state line it took first, and refuses every
/// other source address until that host has sent nothing for this long: otherwise anyone who can
/// reach the port could silence the host (a `<LABELS>` line that misses a column), change its
/// loads (one that swaps two surfaces) or restart its flight (any line). A host that exits is
/// silent at once; its restart (a new process, a new source port) is served this long after.
pub const HOST_SWITCH_SILENCE: Duration = Duration::from_secs(2);

#[derive(Debug, thiserror::Error)]
pub enum NativeError {
    #[error("the host's <LABELS> line lacks {}: fly a flexsim real-time aircraft (aircraft/confN-rt, made by `flexsim \
        gen-aircraft`), whose <output> sends them", .0.join(", "))]
    MissingLabels(Vec<String>),
    #[error("a <LABELS> line must start with Time, this one starts with {0:?}")]
    NoTimeLabel(String),
    #[error("a state line of {got} values does not fit the {expected} columns of {origin}")]
    ColumnCount { got: usize, expected: usize, origin: &'static str },
    #[error("state line value {index} ({label}) is {text:?}, not a number")]
    NotANumber { index: usize, label: String, text: String },
    #[error("{label} = {value} {problem}")]
    BadValue { label: &'static str, value: f64, problem: &'static str },
    /// A value outside its physical range (src/flex/ranges.rs), checked in SI: `sent` is the number
    /// on the line, in `unit`, when the host's unit is not SI.
    #[error("{range}{}", .sent.map(|(v, unit)| format!(" (the host sent {} \
        {unit})", crate::flex::ranges::readable(v))).unwrap_or_default())]
    OutOfRange { range: ranges::OutOfRange, sent: Option<(f64, &'static str)> },
    #[error("the state line is not text: {0}")]
    NotText(String),
    #[error("one state line per datagram: this one holds {0}")]
    SeveralLines(usize),
    #[error(
        "the host flies configuration {host} ({CONF_NUMBER}) but this listener serves {serving}: restart it with \
            --conf conf{host}"
    )]
    WrongConfiguration { host: String, serving: String },
    #[error("a reply would be {0} bytes; JSBSim reads at most {MAX_REPLY_BYTES}")]
    ReplyTooLong(usize),
    #[error("a load or eta is not finite ({0}); nothing sent to the host")]
    NotFinite(f64),
    #[error("the flexible model failed: {0}")]
    Model(#[from] FlexError),
    #[error("{0}")]
    Law(String),
    #[error("UDP socket failed: {0}")]
    Socket(std::io::Error),
    #[error("writing the record failed: {0}")]
    Record(std::io::Error),
}

/// Serves the host on `socket` (bound by the caller to the host's `<output>` address), replying
/// to `reply_to` (its `<input>` port), until `shutdown` resolves; writes a row per frame to
/// `record` when given.
pub async fn run(
    socket: UdpSocket,
    mut exchange: Exchange,
    mut record: Option<Box<dyn Write + Send>>,
    shutdown: impl Future<Output = ()>,
) -> Result<Stats, NativeError> {
    let reply_to = exchange.config.reply_to;
    if let Some(w) = record.as_mut() {
        writeln!(w, "{}", record_header(exchange.n_modes())).map_err(NativeError::Record)?;
    }
    let mut ticker = tokio::time::interval(Duration::from_millis(250));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // JSBSim's state lines are a few hundred bytes; a larger datagram is read whole and refused.
    let mut buf = vec![0u8; 65536];
    let addr = socket.local_addr().map_err(NativeError::Socket)?;
    let (conf, level) = (&exchange.config.model.name, exchange.config.level.name());
    let what = "waiting for the host's state lines (its <output> port); loads go to its <input> port";
    info!(listen = %addr, %reply_to, %conf, level, "{what}");
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            _ = ticker.tick() => {
                exchange.tick(Instant::now());
                if let Some(w) = record.as_mut() {
                    w.flush().map_err(NativeError::Record)?;
                }
            }
            received = socket.recv_from(&mut buf) => match received {
                Ok((n, from)) => {
                    let handled = exchange.handle(Instant::now(), from, &buf[..n]);
                    if let Some(reply) = &handled.reply
                        && let Err(e) = socket.send_to(reply, reply_to).await
                    {
                        debug!(%reply_to, error = %e, "reply not sent");
                    }
                    if let (Some(w), Some(row)) = (record.as_mut(), &handled.row) {
                        writeln!(w, "{}", row.csv()).map_err(NativeError::Record)?;
                    }
                }
                // A reply to a host that is not there comes back as ICMP on the next receive.
                Err(e) if is_transient(&e) => {
                    debug!(error = %e, "receive failed; continuing");
                }
                Err(e) => return Err(NativeError::Socket(e)),
            },
        }
    }
    if let Some(w) = record.as_mut() {
        w.flush().map_err(NativeError::Record)?;
    }
    let s = exchange.stats().clone();
    info!(
        lines = s.lines,
        flights = s.flights,
        replies = s.replies,
        held = s.held,
        duplicates = s.duplicates,
        stale = s.stale,
        gaps = s.gaps,
        rejected = s.rejected,
        other_host = s.other_host,
        "native listener stopped"
    );
    Ok(s)
}
