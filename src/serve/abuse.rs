//! A flood of expensive frames, as a load generator for the daemon's own tests and benchmarks
//! (tests/it/load.rs, `flexsim bench-hosts --abuse`). One session, on a socket of its own and with a
//! damping set that flutters, first flies steadily (cheap frames: one transition, then the cache)
//! until it diverges; then it sends Steps as fast as it can (or at a given rate), replaying the
//! frame it is refused, each with an airspeed and a time step of its own (golden-ratio sequences:
//! no two within the cache's tolerance). Each such frame makes the daemon compute a new state
//! transition, and then refuse it (Error 12: a refused frame caches nothing, so its replay
//! computes again) or commit it (its successor then computes another).
//!
//! What it counts from the flood on tells what the daemon computed for it: every first reply to a
//! seq and every Error 12 is a frame computed (a new transition each at most); Error 13 is a frame
//! refused for the session's budget before anything was computed; a repeated reply is a replay.

use std::collections::HashSet;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::serve::wire::{self, Body, Datagram, ErrorCode, FlightState, Frame, Hello};

/// What the flood saw of the daemon's replies.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FloodStats {
    pub sent: u64,
    /// Frames the daemon computed: first StepReplies of a seq, and Error 12s.
    pub computed: u64,
    pub committed: u64,
    pub diverged: u64,
    pub over_budget: u64,
    /// Other errors (a sequence gap from a late reply crossing a newer frame, ...).
    pub other_errors: u64,
    pub replays: u64,
    /// From the Hello to the end of the flood.
    pub seconds: f64,
}

impl FloodStats {
    /// Counts one reply; the seq it committed, if it is the first reply to that seq.
    fn tally(&mut self, datagram: &[u8], answered: &mut HashSet<u64>) -> Option<u64> {
        match wire::decode(datagram).map(|d| d.body) {
            Ok(Body::StepReply(r)) if answered.insert(r.seq) => {
                self.committed += 1;
                return Some(r.seq);
            }
            Ok(Body::StepReply(_)) => self.replays += 1,
            Ok(Body::Error(e)) if e.code == ErrorCode::Diverged.as_u16() => self.diverged += 1,
            Ok(Body::Error(e)) if e.code == ErrorCode::OverBudget.as_u16() => self.over_budget += 1,
            _ => self.other_errors += 1,
        }
        None
    }
}

/// The flood's steady flight to its divergence ends here at the latest (conf1's flutter set
/// diverges within some hundreds of frames).
const MAX_STEADY: u64 = 20_000;

/// A flood running on a thread of its own.
pub struct Flood {
    stop: Arc<AtomicBool>,
    over_budget: Arc<AtomicU64>,
    thread: JoinHandle<io::Result<FloodStats>>,
    /// When its Hello was first sent.
    began: Instant,
}

/// The flood's airspeed and time step at its `n`th datagram: spread over 200-250 m/s and 0.3-0.9 s.
fn state(n: u64) -> FlightState {
    let frac = |x: f64| x - x.floor();
    let (a, b) = (frac(n as f64 * 0.618_033_988_749_895), frac(n as f64 * 0.414_213_562_373_095 + 0.5));
    FlightState {
        v_m_s: 200.0 + 50.0 * a,
        rho_kg_m3: 0.41271,
        alpha_rad: 0.02,
        surfaces_rad: [0.01, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dt_s: 0.3 + 0.6 * b,
        ..Default::default()
    }
}

impl Flood {
    /// Opens a session of `conf` with `damping` (a set that flutters makes it diverge), flies it
    /// steadily until it diverges (or for [`MAX_STEADY`] frames), then floods it, at `rate_hz`
    /// datagrams a second or, with None, as fast as it can, until [`Self::stop`]. Returns once
    /// the flood has begun.
    pub fn start(daemon: SocketAddr, conf: &str, damping: Vec<f64>, rate_hz: Option<f64>) -> io::Result<Flood> {
        let socket = UdpSocket::bind(if daemon.is_ipv4() { "127.0.0.1:0" } else { "[::1]:0" })?;
        socket.connect(daemon)?;
        socket.set_read_timeout(Some(Duration::from_millis(200)))?;
        let began = Instant::now();
        let hello = wire::encode(&Datagram::new(Body::Hello(Hello {
            nonce: 0xab05e,
            conf: conf.into(),
            level: 2,
            damping,
            initial: 0,
            state: state(0),
            control: 0,
        })));
        let mut buf = [0u8; wire::MAX_DATAGRAM + 1];
        let token = loop {
            if began.elapsed() > Duration::from_secs(10) {
                return Err(io::Error::new(io::ErrorKind::TimedOut, "the daemon did not answer the flood's Hello"));
            }
            socket.send(&hello)?;
            match socket.recv(&mut buf).ok().and_then(|n| wire::decode(&buf[..n]).ok()).map(|d| d.body) {
                Some(Body::Welcome(w)) => break w.token,
                Some(Body::Error(e)) => {
                    return Err(io::Error::other(format!(
                        "the daemon refused the flood's session: {} (error {})",
                        e.message, e.code
                    )));
                }
                _ => {}
            }
        };
        // A steady flight to the divergence: cheap frames (one transition, then the cache), so
        // that the flood starts with the frame that diverges, as the attack of the issue did.
        let mut steady = state(0);
        (steady.v_m_s, steady.dt_s) = (224.6, 1.0);
        let mut seq = 0;
        while seq < MAX_STEADY && began.elapsed() < Duration::from_secs(30) {
            socket.send(&wire::encode(&Datagram::new(Body::Step(Frame { token, seq, state: steady }))))?;
            match socket.recv(&mut buf).ok().and_then(|n| wire::decode(&buf[..n]).ok()).map(|d| d.body) {
                Some(Body::StepReply(r)) if r.seq == seq => seq += 1,
                Some(Body::Error(e)) if e.seq == seq => break,
                _ => {}
            }
        }
        socket.set_nonblocking(true)?;
        let (stop, over_budget) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
        let (begun, first_sent) = std::sync::mpsc::channel();
        let thread = std::thread::spawn({
            let (stop, over_budget) = (stop.clone(), over_budget.clone());
            move || run(&socket, token, seq, rate_hz, &stop, &over_budget, begun)
        });
        let flood = Flood { stop, over_budget, thread, began };
        // Begun means sent: on a busy machine the thread may otherwise not run before the load
        // it is meant to disturb has ended.
        if first_sent.recv().is_err() {
            return Err(flood.stop().err().unwrap_or_else(|| io::Error::other("the flood ended before it began")));
        }
        Ok(flood)
    }

    /// Error 13s so far: the daemon has refused this flood for its budget.
    pub fn over_budget(&self) -> u64 {
        self.over_budget.load(Ordering::Relaxed)
    }

    /// Ends the flood; what it saw.
    pub fn stop(self) -> io::Result<FloodStats> {
        self.stop.store(true, Ordering::Relaxed);
        let stats = self.thread.join().map_err(|_| io::Error::other("the flood's thread panicked"))??;
        Ok(FloodStats { seconds: self.began.elapsed().as_secs_f64(), ..stats })
    }
}

fn run(
    socket: &UdpSocket,
    token: u64,
    mut seq: u64,
    rate_hz: Option<f64>,
    stop: &AtomicBool,
    over_budget: &AtomicU64,
    begun: std::sync::mpsc::Sender<()>,
) -> io::Result<FloodStats> {
    let mut stats = FloodStats::default();
    let mut answered: HashSet<u64> = HashSet::new();
    let mut buf = [0u8; wire::MAX_DATAGRAM + 1];
    let period = rate_hz.map(|hz| Duration::from_secs_f64(1.0 / hz));
    let mut due = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if period.is_none_or(|_| Instant::now() >= due) {
            let request = wire::encode(&Datagram::new(Body::Step(Frame { token, seq, state: state(stats.sent + 1) })));
            match socket.send(&request) {
                Ok(_) => {
                    stats.sent += 1;
                    if stats.sent == 1 {
                        let _ = begun.send(());
                    }
                }
                // A full buffer drops, as the network would.
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::ConnectionRefused) => {}
                Err(e) => return Err(e),
            }
            if let Some(p) = period {
                due += p;
            }
        }
        loop {
            let n = match socket.recv(&mut buf) {
                Ok(n) => n,
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::ConnectionRefused) => break,
                Err(e) => return Err(e),
            };
            if let Some(done) = stats.tally(&buf[..n], &mut answered) {
                seq = seq.max(done + 1);
            }
            over_budget.store(stats.over_budget, Ordering::Relaxed);
        }
        // Paced, it sleeps to its next datagram: an abuser on another machine would not take
        // a core of the daemon's, and on a small one a spinning flood measures the scheduler.
        if period.is_some() {
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
    }
    // The replies still on their way.
    socket.set_nonblocking(false)?;
    socket.set_read_timeout(Some(Duration::from_millis(50)))?;
    while let Ok(n) = socket.recv(&mut buf) {
        stats.tally(&buf[..n], &mut answered);
    }
    let _ = socket.send(&wire::encode(&Datagram::new(Body::Close { token })));
    stats.computed = stats.committed + stats.diverged;
    Ok(stats)
}
