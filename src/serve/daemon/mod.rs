//! The UDP daemon behind `flexsim serve` (`docs/protocol.md`). [`Sessions`] holds every session
//! and answers one datagram at a time: it is synchronous, takes the time as an argument and never
//! touches a socket, so the protocol's rules (exactly-once frames, Equilibria in order, error
//! codes, no amplification, idle expiry, a rate-limited log) are unit-tested without I/O. [`run`]
//! is the thin edge: a receive loop (waiting as its [`WaitStrategy`] says) asks [`Sessions`],
//! sends the answer back to the sender and sweeps idle sessions, until the shutdown future
//! resolves. The caller binds the socket, so tests can use `127.0.0.1:0`.

use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tracing::{debug, info, warn};

use crate::control::law::Law;
use crate::flex::CacheTolerance;
use crate::serve::fair::FairQueue;
use crate::serve::is_transient;
use crate::serve::ratelimit::WARN_INTERVAL;
use crate::serve::wait::{Receiver, WaitStrategy};
use crate::serve::wire::MAX_DATAGRAM;

mod sessions;

pub use sessions::Sessions;

pub const DEFAULT_PORT: u16 = 5490;
pub const DEFAULT_MAX_SESSIONS: usize = 256;
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// The longest a stop waits for the receive loop when its wake-up datagram does not arrive.
const STOP_PATIENCE: Duration = Duration::from_millis(100);
/// Datagrams waiting per source: more than a lockstep client ever has in flight, and more than
/// the load generator's 100 paced sessions on one socket; beyond it a flood is dropped.
const QUEUE_PER_SOURCE: usize = 128;
/// Datagrams waiting in all (at most 4 MiB), whatever the number of (spoofed) sources.
const QUEUE_CAPACITY: usize = 4096;
/// At most this many datagrams are taken in per datagram served, so that a flood that never lets
/// the socket run dry still gets served.
const MAX_DRAIN: usize = 256;

/// What the daemon serves and its limits.
#[derive(Debug, Clone)]
pub struct DaemonConfig {
    /// Folder holding `<conf>/flex-model.toml`.
    pub aircraft_dir: PathBuf,
    pub max_sessions: usize,
    pub idle_timeout: Duration,
    /// How the receive loop waits for datagrams.
    pub wait: WaitStrategy,
    /// When a session's stepper may reuse a state transition (`--cache-tolerance`).
    pub cache: CacheTolerance,
    /// Whether each session's expensive frames are held to the compute budget (src/serve/fair.rs).
    /// `flexsim serve` holds them; the daemon `flexsim fly` starts in-process serves only its own
    /// bridge on loopback, and with `--cache-tolerance 0` computes a transition every frame.
    pub compute_budget: bool,
    /// The control law a session may ask for (`--control LAW.json`, checked against the
    /// aircraft's actuators when loaded); its commands come back in each StepReply.
    pub control: Option<Arc<Law>>,
}

impl DaemonConfig {
    /// The defaults of the spec: 256 sessions, 60 s idle timeout; spin-then-block.
    pub fn new(aircraft_dir: impl Into<PathBuf>) -> Self {
        DaemonConfig {
            aircraft_dir: aircraft_dir.into(),
            max_sessions: DEFAULT_MAX_SESSIONS,
            idle_timeout: DEFAULT_IDLE_TIMEOUT,
            wait: WaitStrategy::default(),
            cache: CacheTolerance::default(),
            compute_budget: true,
            control: None,
        }
    }

    pub fn check(&self) -> Result<(), DaemonError> {
        if self.max_sessions == 0 {
            return Err(DaemonError::NoSessions);
        }
        if self.idle_timeout.is_zero() {
            return Err(DaemonError::ZeroIdleTimeout);
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("a session limit of 0 refuses every client: allow at least 1 session")]
    NoSessions,
    #[error("an idle timeout of 0 s closes every session at once: give a timeout > 0")]
    ZeroIdleTimeout,
    #[error("UDP socket failed: {0}")]
    Socket(#[from] std::io::Error),
    #[error("the daemon's receive loop ended abnormally: {0}")]
    Worker(String),
}

/// Serves the protocol on `socket` until `shutdown` resolves, then closes every session. The
/// socket is served from a thread of the runtime's blocking pool with the configured
/// [`WaitStrategy`] (a polling loop must not hold up the runtime's own thread); on shutdown, or
/// when this future is dropped, the loop is told to stop and woken by an empty datagram.
pub async fn run(
    socket: UdpSocket,
    config: DaemonConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<(), DaemonError> {
    config.check()?;
    let socket = socket.into_std()?;
    let local = socket.local_addr()?;
    info!(addr = %local, idle = config.wait.name(), spin_us = ?config.wait.spin_us(), "flexsim daemon serving");
    let stop = Arc::new(AtomicBool::new(false));
    let _stop_when_dropped = StopOnDrop { stop: stop.clone(), local };
    let mut worker = tokio::task::spawn_blocking({
        let stop = stop.clone();
        move || serve(&socket, config, &stop)
    });
    tokio::select! {
        () = shutdown => {}
        ended = &mut worker => return ended.map_err(|e| DaemonError::Worker(e.to_string()))?,
    }
    stop.store(true, Ordering::Relaxed);
    wake(local);
    worker.await.map_err(|e| DaemonError::Worker(e.to_string()))?
}

/// Stops the receive loop when [`run`]'s future goes away without its shutdown: a runtime that
/// shuts down (after a panic in its caller, say) drops the future, then waits for its blocking
/// threads, and would wait for this loop forever.
struct StopOnDrop {
    stop: Arc<AtomicBool>,
    local: SocketAddr,
}

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        if !self.stop.swap(true, Ordering::Relaxed) {
            wake(self.local);
        }
    }
}

/// The receive loop: what the socket holds is drained into per-source queues, the sources are
/// served one datagram each in turn (a reply out for each), idle sessions swept, until `stop`.
fn serve(socket: &std::net::UdpSocket, config: DaemonConfig, stop: &AtomicBool) -> Result<(), DaemonError> {
    let sweep = sweep_period(config.idle_timeout);
    widen_receive_buffer(socket);
    // Bounds how long a stop waits should the wake-up datagram be lost.
    let mut receiver = Receiver::new(socket, config.wait, sweep.min(STOP_PATIENCE))?;
    let mut sessions = Sessions::new(config);
    let mut queue = FairQueue::new(QUEUE_PER_SOURCE, QUEUE_CAPACITY);
    let mut next_sweep = Instant::now() + sweep;
    let mut drops = Drops::default();
    // One byte more than allowed, so that an oversized datagram is seen as such, not cut to fit.
    let mut buf = vec![0u8; MAX_DATAGRAM + 1];
    while !stop.load(Ordering::Relaxed) {
        // Wait (as the WaitStrategy says) only with nothing queued; then take in whatever else
        // has arrived, so that a datagram behind a flood in the socket's buffer gets its turn
        // after one of the flood's, not after all of them.
        let waited = queue.is_empty() && queued(receiver.recv_from(&mut buf), &buf, &mut queue)?;
        if waited || !queue.is_empty() {
            for _ in 0..MAX_DRAIN {
                if !queued(receiver.try_recv_from(&mut buf), &buf, &mut queue)? {
                    break;
                }
            }
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
        // The model work is a few small matrix products per frame (a matrix exponential when V,
        // rho or dt move, bounded per session by its budget): short enough to do inline, one
        // datagram per source in turn, which also keeps each session's frames in order.
        if let Some((from, datagram)) = queue.pop() {
            if let Some(reply) = sessions.handle(Instant::now(), from, &datagram)
                && let Err(e) = socket.send_to(&reply, from)
            {
                debug!(%from, error = %e, "reply not sent");
            }
            queue.recycle(datagram);
        }
        let now = Instant::now();
        if now >= next_sweep {
            sessions.expire(now);
            next_sweep = now + sweep;
            drops.report(now, queue.dropped(), &mut sessions);
        }
    }
    sessions.close_all("daemon shutdown");
    Ok(())
}

/// The socket's receive buffer, asked for (the system caps it at `net.core.rmem_max`). The default
/// (some 200 datagrams on Linux) fills in 3 ms under a flood of 64,000 a second, and what the
/// kernel drops it drops without regard to source: a lockstep client's frame then waits a resend.
const RECEIVE_BUFFER: usize = 4 << 20;

fn widen_receive_buffer(socket: &std::net::UdpSocket) {
    let socket = socket2::SockRef::from(socket);
    if let Err(e) = socket.set_recv_buffer_size(RECEIVE_BUFFER) {
        debug!(error = %e, "the receive buffer keeps its default size");
    }
    debug!(bytes = ?socket.recv_buffer_size().ok(), "receive buffer");
}

/// Queues what a receive gave; whether it gave a datagram. A transient error gave nothing.
fn queued(
    received: std::io::Result<Option<(usize, SocketAddr)>>,
    buf: &[u8],
    queue: &mut FairQueue,
) -> Result<bool, DaemonError> {
    match received {
        Ok(Some((n, from))) => {
            queue.push(from, &buf[..n]);
            Ok(true)
        }
        Ok(None) => Ok(false),
        Err(e) if is_transient(&e) => {
            debug!(error = %e, "receive failed; continuing");
            Ok(false)
        }
        Err(e) => Err(e.into()),
    }
}

/// Datagrams the fair queue dropped: a source sending faster than it is served is worth a line,
/// at most once a second, and within the log's budget of all lines (`Sessions::admit_line`).
#[derive(Default)]
struct Drops {
    logged: u64,
    at: Option<Instant>,
}

impl Drops {
    fn report(&mut self, now: Instant, dropped: u64, sessions: &mut Sessions) {
        if dropped > self.logged
            && self.at.is_none_or(|t| now.saturating_duration_since(t) >= WARN_INTERVAL)
            && sessions.admit_line(now)
        {
            warn!(
                dropped = dropped - self.logged,
                per_source = QUEUE_PER_SOURCE,
                capacity = QUEUE_CAPACITY,
                "datagrams dropped: a source had more waiting than its queue holds (it sends faster than it is served)"
            );
            (self.logged, self.at) = (dropped, Some(now));
        }
    }
}

/// An empty datagram to the daemon's own address ends a blocking receive at once.
fn wake(local: SocketAddr) {
    let target = match local.ip() {
        ip if ip.is_unspecified() && local.is_ipv4() => SocketAddr::from((std::net::Ipv4Addr::LOCALHOST, local.port())),
        ip if ip.is_unspecified() => SocketAddr::from((std::net::Ipv6Addr::LOCALHOST, local.port())),
        _ => local,
    };
    let from: SocketAddr = if target.is_ipv4() {
        (std::net::Ipv4Addr::UNSPECIFIED, 0).into()
    } else {
        (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
    };
    if let Err(e) = std::net::UdpSocket::bind(from).and_then(|s| s.send_to(&[], target)) {
        debug!(error = %e, "no wake-up datagram; the daemon stops at its next receive timeout");
    }
}

/// Often enough that a session outlives its timeout by at most a quarter of it.
fn sweep_period(idle_timeout: Duration) -> Duration {
    (idle_timeout / 4).clamp(Duration::from_millis(10), Duration::from_secs(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A runtime dropped while the daemon serves (a test that panicked, a binary that returned)
    /// gets its blocking thread back: it used to wait for the receive loop forever.
    #[test]
    fn dropping_the_runtime_stops_the_receive_loop() {
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            runtime.block_on(async {
                let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
                let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft");
                let config = DaemonConfig { wait: WaitStrategy::Block, ..DaemonConfig::new(dir) };
                tokio::spawn(run(socket, config, std::future::pending()));
                tokio::task::yield_now().await;
            });
            drop(runtime);
            done.send(()).unwrap();
        });
        // Generous: the loop stops within one receive's patience once told; a hang never does.
        assert!(finished.recv_timeout(Duration::from_secs(120)).is_ok(), "the runtime never shut down");
    }
}
