//! `flexsim bench` and `flexsim bench-hosts`: what a frame costs end to end (README, Performance).
//! Both measure and print; nothing here asserts a speed.
//!
//! - [`jsbsim`]: one script flown by JSBSim alone, then through the bridge at the rigid and the
//!   dynamic level against an in-process daemon; frames per second of each.
//! - [`hosts`]: many sessions against one daemon from a load generator on a thread of its own:
//!   lockstep as fast as the daemon answers, and paced as real-time hosts are; with `--abuse`,
//!   a lockstep session beside a session flooding the daemon with expensive frames.

use std::collections::HashMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use flexsim::flex::Level;
use flexsim::serve::abuse::{Flood, FloodStats};
use flexsim::serve::wait::WaitStrategy;
use flexsim::serve::wire::{self, Body, Datagram, FlightState, Frame, Hello};

use crate::fly::{BridgeSetup, ComputeBudget, InProcess, Transport, bridge_args, with_daemon};

/// The comparison `flexsim bench` prints, with the keys the issues asked for. A transport not
/// timed (`--transport` the other one) has its keys null.
#[derive(Debug, Serialize)]
pub struct JsbsimBench {
    pub conf: String,
    pub script: String,
    pub frames: u64,
    pub repeat: usize,
    pub idle: String,
    pub jsbsim_fps: f64,
    /// The rigid level over the first transport timed (UDP unless `--transport inprocess`).
    pub rigid_bridge_fps: f64,
    pub rigid_over_jsbsim: f64,
    /// The dynamic level over UDP.
    pub flex_fps: Option<f64>,
    pub flex_over_jsbsim: Option<f64>,
    /// The dynamic level in-process.
    pub inprocess_fps: Option<f64>,
    pub inprocess_over_jsbsim: Option<f64>,
    /// With `--profile`: where a dynamic-level frame's time goes, microseconds per part (the
    /// bridge's `bench --profile`, last round), over UDP and in-process (its "round_trip" is the
    /// call into the core).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flex_profile_us: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inprocess_profile_us: Option<serde_json::Value>,
    /// With `--side-by-side`: two in-process runs at once, their frames per second summed, and
    /// that over one run's (`inprocess_fps`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side_by_side_fps: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side_by_side_over_one: Option<f64>,
}

/// What a bench measures beyond the frames per second of each way.
#[derive(Debug, Clone, Copy, Default)]
pub struct Extras {
    /// Each part of a dynamic-level frame, timed over as many frames again.
    pub profile: bool,
    /// Two in-process runs at once.
    pub side_by_side: bool,
}

/// The frames per second of each round, and the profile of the last.
#[derive(Default)]
struct Timings {
    fps: Vec<f64>,
    profile: Option<serde_json::Value>,
}

impl Timings {
    fn push(&mut self, out: serde_json::Value) {
        self.fps.push(out["fps"].as_f64().unwrap_or(f64::NAN));
        self.profile = out.get("profile_us").cloned();
    }

    fn median(&mut self) -> Option<f64> {
        (!self.fps.is_empty()).then(|| median(&mut self.fps))
    }
}

/// Flies `script` `frames` frames (on past its end, hands-off) `repeat` times each way (JSBSim
/// alone, the rigid level, the dynamic level over each transport timed), the ways interleaved so
/// that a slow moment of the machine does not fall on one of them; the median of each. Only the
/// frame loop is timed (the bridge's `bench`): not Python's start, not the load.
pub fn jsbsim(bridge: &BridgeSetup, script: &Path, frames: u64, repeat: usize, extras: Extras) -> Result<JsbsimBench> {
    let Extras { profile, side_by_side } = extras;
    if frames == 0 || repeat == 0 {
        bail!("--frames and --repeat must be at least 1");
    }
    let script = script.canonicalize().with_context(|| format!("no script at {}", script.display()))?;
    let conf = crate::fly::script_aircraft(&script)?;
    let transports = match bridge.transport_arg {
        Some(t) => vec![t],
        None => vec![Transport::Udp, Transport::Inprocess],
    };
    // One run of the bridge's bench: JSBSim alone (no level), or at `level` over `transport`
    // (over UDP to the daemon at `port`).
    let bench = |level: Option<Level>, transport: Transport, port: u16| -> Result<serde_json::Value> {
        let mut rest = vec!["bench".to_string(), script.display().to_string(), "--frames".into(), frames.to_string()];
        if profile && level == Some(Level::Dynamic) {
            rest.push("--profile".into());
        }
        let out = match (level, transport) {
            (None, _) => bridge.bridge(&rest)?,
            (Some(level), Transport::Udp) => bridge
                .bridge(&[vec!["--port".to_string(), port.to_string()], bridge_args(level, &[], &rest)].concat())?,
            (Some(level), Transport::Inprocess) => {
                bridge.run_with(Transport::Inprocess, &bridge_args(level, &[], &rest), None)?
            }
        };
        if out["frames"].as_u64() != Some(frames) || !out["fps"].is_f64() {
            bail!("the bridge's bench was asked for {frames} frames and printed {out}");
        }
        Ok(out)
    };
    if side_by_side && !transports.contains(&Transport::Inprocess) {
        bail!("--side-by-side flies in-process runs: drop --transport udp");
    }
    let (mut alone, mut rigid, mut udp, mut inprocess) =
        (Timings::default(), Timings::default(), Timings::default(), Timings::default());
    let mut pairs = Vec::new();
    let daemon =
        InProcess { wait: bridge.idle.daemon(), cache: bridge.cache, budget: ComputeBudget::Off, control: None };
    with_daemon(&bridge.root.join("aircraft"), daemon, |port| {
        for round in 1..=repeat {
            let ways: Vec<&str> = transports.iter().map(|t| t.name()).collect();
            eprintln!(
                "flexsim bench: round {round} of {repeat}: JSBSim alone, rigid, dynamic over {} ({frames} frames each)",
                ways.join(" and ")
            );
            alone.push(bench(None, transports[0], port)?);
            rigid.push(bench(Some(Level::Rigid), transports[0], port)?);
            for t in &transports {
                let out = bench(Some(Level::Dynamic), *t, port)?;
                match t {
                    Transport::Udp => udp.push(out),
                    Transport::Inprocess => inprocess.push(out),
                }
            }
            if side_by_side {
                let pair = std::thread::scope(|scope| {
                    let runs: Vec<_> = (0..2)
                        .map(|_| scope.spawn(|| bench(Some(Level::Dynamic), Transport::Inprocess, port)))
                        .collect();
                    runs.into_iter().map(|r| r.join().expect("a bench thread")).collect::<Result<Vec<_>>>()
                })?;
                pairs.push(pair.iter().map(|out| out["fps"].as_f64().unwrap_or(f64::NAN)).sum::<f64>());
            }
        }
        Ok(())
    })?;
    let jsbsim_fps = alone.median().unwrap_or(f64::NAN);
    let rigid_bridge_fps = rigid.median().unwrap_or(f64::NAN);
    let (flex_fps, inprocess_fps) = (udp.median(), inprocess.median());
    let side_by_side_fps = (!pairs.is_empty()).then(|| median(&mut pairs));
    Ok(JsbsimBench {
        conf,
        script: script.display().to_string(),
        frames,
        repeat,
        idle: bridge.idle.describe(),
        jsbsim_fps,
        rigid_bridge_fps,
        rigid_over_jsbsim: rigid_bridge_fps / jsbsim_fps,
        flex_fps,
        flex_over_jsbsim: flex_fps.map(|f| f / jsbsim_fps),
        inprocess_fps,
        inprocess_over_jsbsim: inprocess_fps.map(|f| f / jsbsim_fps),
        flex_profile_us: udp.profile,
        inprocess_profile_us: inprocess.profile,
        side_by_side_fps,
        side_by_side_over_one: side_by_side_fps.zip(inprocess_fps).map(|(two, one)| two / one),
    })
}

pub fn jsbsim_table(b: &JsbsimBench) -> String {
    let line = |what: &str, fps: f64, ratio: Option<f64>| {
        let ratio = ratio.map(|r| format!("  {r:.2} of JSBSim alone")).unwrap_or_default();
        format!("  {what:<32}{fps:>10.0} frames/s  {:>6.1} us/frame{ratio}\n", 1e6 / fps)
    };
    let profile = |what: &str, p: &Option<serde_json::Value>| match p {
        Some(p) => {
            let us = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
            format!(
                "  a dynamic frame {what}, by part: read and pack {:.1} us, exchange {:.1} us, set loads {:.1} us, \
                 fdm.run {:.1} us\n",
                us("read_and_pack"),
                us("round_trip"),
                us("set_loads"),
                us("jsbsim_run")
            )
        }
        None => String::new(),
    };
    let mut text = format!(
        "flexsim bench: {} ({}), {} frames, median of {}, idle {}\n{}{}",
        b.conf,
        b.script,
        b.frames,
        b.repeat,
        b.idle,
        line("JSBSim alone", b.jsbsim_fps, None),
        line("bridge, rigid level", b.rigid_bridge_fps, Some(b.rigid_over_jsbsim)),
    );
    if let Some(fps) = b.flex_fps {
        text += &line("bridge, dynamic level, udp", fps, b.flex_over_jsbsim);
    }
    if let Some(fps) = b.inprocess_fps {
        text += &line("bridge, dynamic level, inprocess", fps, b.inprocess_over_jsbsim);
    }
    if let (Some(fps), Some(ratio)) = (b.side_by_side_fps, b.side_by_side_over_one) {
        text += &format!("  two in-process runs at once       {fps:>10.0} frames/s in all  {ratio:.2} of one\n");
    }
    text + &profile("over udp", &b.flex_profile_us) + &profile("in-process", &b.inprocess_profile_us)
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

/// How the load generator sends.
#[derive(Debug, Clone, Copy)]
pub enum Pace {
    /// Each session's next Step as soon as its reply is in: the daemon's throughput.
    Lockstep { frames: u64 },
    /// Each session at `rate_hz` for `seconds`, the sessions' phases spread over a period, as
    /// independent real-time hosts would be.
    Rate { rate_hz: f64, seconds: f64 },
    /// Lockstep, beside a flood (`flexsim::serve::abuse`) of `rate_hz` datagrams a second (None: as fast
    /// as it can) from a session of its own on another socket: what one abusive client costs the others.
    Abused { frames: u64, rate_hz: Option<f64> },
}

/// One load: how many sessions, how they sent, and what they saw.
#[derive(Debug, Serialize)]
pub struct HostsRow {
    pub sessions: usize,
    /// None: lockstep, as fast as the replies come.
    pub rate_hz: Option<f64>,
    pub frames: u64,
    pub seconds: f64,
    pub fps: f64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub resends: u64,
    /// With a flood beside the load: what the flood saw (its refusals are the budget at work).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flood: Option<FloodStats>,
}

/// A lost datagram is resent after this long (loopback rarely drops, a full buffer can).
const RESEND: Duration = Duration::from_millis(200);
/// No reply at all for this long: the daemon is not answering.
const GIVE_UP: Duration = Duration::from_secs(10);
const DT_S: f64 = 1.0 / 120.0;

/// Runs every load in turn against one in-process daemon with `idle`.
pub fn hosts(aircraft_dir: &Path, idle: WaitStrategy, loads: &[(usize, Pace)]) -> Result<Vec<HostsRow>> {
    for &(sessions, pace) in loads {
        match pace {
            _ if sessions == 0 => bail!("a load of 0 sessions: give counts of at least 1"),
            Pace::Rate { rate_hz, seconds }
                if !(rate_hz.is_finite() && rate_hz > 0.0 && seconds.is_finite() && seconds > 0.0) =>
            {
                bail!("the rate ({rate_hz} Hz) and the duration ({seconds} s) must be finite and > 0")
            }
            Pace::Rate { rate_hz, seconds } if (rate_hz * seconds).round() < 1.0 => {
                bail!("{rate_hz} Hz for {seconds} s is not even one frame")
            }
            Pace::Abused { rate_hz: Some(hz), .. } if !(hz.is_finite() && hz > 0.0) => {
                bail!("a flood of {hz} datagrams a second: give a rate > 0, or 0 for as fast as it can")
            }
            _ => {}
        }
    }
    let daemon = InProcess {
        wait: idle,
        cache: flexsim::flex::CacheTolerance::default(),
        budget: ComputeBudget::AsServe,
        control: None,
    };
    with_daemon(aircraft_dir, daemon, |port| {
        let daemon = SocketAddr::from(([127, 0, 0, 1], port));
        loads
            .iter()
            .map(|&(sessions, pace)| {
                eprintln!(
                    "flexsim bench-hosts: {sessions} sessions, {}",
                    match pace {
                        Pace::Lockstep { frames } => format!("lockstep, {frames} frames each"),
                        Pace::Rate { rate_hz, seconds } => format!("{rate_hz} Hz for {seconds} s"),
                        Pace::Abused { frames, rate_hz } => format!(
                            "lockstep, {frames} frames each, beside a flood of {}",
                            rate_hz.map_or("as many datagrams a second as it can send".to_string(), |hz| format!(
                                "{hz} datagrams a second"
                            ))
                        ),
                    }
                );
                match pace {
                    Pace::Abused { frames, rate_hz } => {
                        let flutter = flexsim::model::AircraftModel::load_named(aircraft_dir, "conf1")?
                            .damping_flutter
                            .context("conf1 has no flutter damping set for the flood")?;
                        let flood = Flood::start(daemon, "conf1", flutter, rate_hz).context("starting the flood")?;
                        let row = drive(daemon, sessions, Pace::Lockstep { frames });
                        let stats = flood.stop().context("the flood failed")?;
                        Ok(HostsRow { flood: Some(stats), ..row? })
                    }
                    _ => drive(daemon, sessions, pace),
                }
            })
            .collect()
    })
}

/// Session `i`'s flight at frame `k`: configurations in turn, a slow swing of airspeed (so the
/// daemon re-discretizes now and then, as in flight) and an elevator input of its own.
fn flight(i: usize, k: u64) -> FlightState {
    let t = k as f64 * DT_S;
    let w = 1.0 + 0.37 * i as f64;
    let de = 0.01 + 0.005 * (w * t).sin();
    FlightState {
        v_m_s: 224.6 + (0.5 * t + i as f64).sin(),
        rho_kg_m3: 0.41271,
        alpha_rad: 0.02 + 0.002 * (w * t).sin(),
        q_rad_s: 0.002 * w * (w * t).cos(),
        surfaces_rad: [de, de, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dt_s: DT_S,
        ..Default::default()
    }
}

const CONFS: [&str; 3] = ["conf1", "conf2", "conf3"];

/// A session of the load generator: its token, its next frame, the request in flight.
struct Host {
    token: u64,
    /// Frame 0 is the warm-up `open` sends: the frames timed are 1..=frames.
    next: u64,
    due: Instant,
    in_flight: Option<InFlight>,
}

/// A Step sent and not yet answered: latency counts from `first`, resends from `last`.
struct InFlight {
    seq: u64,
    first: Instant,
    last: Instant,
    request: Vec<u8>,
}

/// One socket carries every session (the daemon tells sessions apart by token, not by address),
/// so that one polling thread measures each reply the moment it arrives.
fn drive(daemon: SocketAddr, n: usize, pace: Pace) -> Result<HostsRow> {
    let socket = UdpSocket::bind("127.0.0.1:0").context("binding the load generator's socket")?;
    socket.connect(daemon)?;
    let mut hosts = open(&socket, n)?;
    let by_token: HashMap<u64, usize> = hosts.iter().enumerate().map(|(i, h)| (h.token, i)).collect();
    let (frames_each, period) = match pace {
        Pace::Lockstep { frames } | Pace::Abused { frames, .. } => (frames, Duration::ZERO),
        Pace::Rate { rate_hz, seconds } => ((rate_hz * seconds).round() as u64, Duration::from_secs_f64(1.0 / rate_hz)),
    };
    let start = Instant::now();
    for (i, h) in hosts.iter_mut().enumerate() {
        h.due = start + period.mul_f64(i as f64 / n as f64);
    }
    socket.set_nonblocking(true)?;
    let mut latencies_ns: Vec<u64> = Vec::with_capacity(n * frames_each as usize);
    let (mut resends, mut finished) = (0u64, 0usize);
    let mut last_reply = Instant::now();
    let mut buf = [0u8; wire::MAX_DATAGRAM + 1];
    while finished < n {
        let now = Instant::now();
        for (i, h) in hosts.iter_mut().enumerate() {
            match &mut h.in_flight {
                None if h.next <= frames_each && h.due <= now => {
                    let request = wire::encode(&Datagram::new(Body::Step(Frame {
                        token: h.token,
                        seq: h.next,
                        state: flight(i, h.next),
                    })));
                    send(&socket, &request)?;
                    let sent = Instant::now();
                    h.in_flight = Some(InFlight { seq: h.next, first: sent, last: sent, request });
                    h.due += period;
                }
                Some(f) if now.duration_since(f.last) >= RESEND => {
                    send(&socket, &f.request)?;
                    f.last = Instant::now();
                    resends += 1;
                }
                _ => {}
            }
        }
        let n_read = match socket.recv(&mut buf) {
            Ok(n_read) => n_read,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if last_reply.elapsed() > GIVE_UP {
                    bail!("the daemon stopped answering: no reply in {GIVE_UP:?}");
                }
                continue;
            }
            Err(e) => return Err(e).context("receiving a reply"),
        };
        let arrived = Instant::now();
        last_reply = arrived;
        let reply = match wire::decode(&buf[..n_read]) {
            Ok(d) => d.body,
            Err(e) => bail!("the daemon sent an undecodable datagram: {e}"),
        };
        let (token, seq) = match reply {
            Body::StepReply(r) => (r.token, r.seq),
            Body::Error(e) => {
                bail!("the daemon refused frame {} of session {:#x}: {} (error {})", e.seq, e.token, e.message, e.code)
            }
            other => bail!("unexpected reply {other:?}"),
        };
        let Some(h) = by_token.get(&token).map(|&i| &mut hosts[i]) else { continue };
        // A reply to a resent frame may come twice: only the first counts.
        if let Some(f) = &h.in_flight
            && f.seq == seq
        {
            latencies_ns.push(arrived.duration_since(f.first).as_nanos().try_into().unwrap_or(u64::MAX));
            h.in_flight = None;
            h.next += 1;
            if h.next > frames_each {
                finished += 1;
            }
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    socket.set_nonblocking(false)?;
    close(&socket, &hosts);
    latencies_ns.sort_unstable();
    let pct = |p: f64| {
        latencies_ns.get(((latencies_ns.len() - 1) as f64 * p).round() as usize).map_or(0.0, |&ns| ns as f64 / 1e3)
    };
    let frames = latencies_ns.len() as u64;
    Ok(HostsRow {
        sessions: n,
        rate_hz: match pace {
            Pace::Rate { rate_hz, .. } => Some(rate_hz),
            Pace::Lockstep { .. } | Pace::Abused { .. } => None,
        },
        frames,
        seconds,
        fps: frames as f64 / seconds,
        p50_us: pct(0.50),
        p99_us: pct(0.99),
        max_us: pct(1.0),
        resends,
        flood: None,
    })
}

/// A full receive buffer is a drop, as on the network: the resend covers it.
fn send(socket: &UdpSocket, request: &[u8]) -> Result<()> {
    match socket.send(request) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
        Err(e) => Err(e).context("sending a request to the daemon"),
    }
}

/// `n` sessions from the static equilibrium, each with its Welcome and its first frame.
fn open(socket: &UdpSocket, n: usize) -> Result<Vec<Host>> {
    socket.set_read_timeout(Some(RESEND))?;
    (0..n)
        .map(|i| {
            let nonce = i as u64 + 1;
            let hello = Hello {
                nonce,
                conf: CONFS[i % CONFS.len()].into(),
                level: 2,
                damping: vec![],
                initial: 1,
                state: flight(i, 0),
                control: 0,
            };
            let token =
                ask(socket, &Datagram::new(Body::Hello(hello)), &format!("session {i}'s Hello"), |b| match b {
                    Body::Welcome(w) if w.nonce == nonce => Some(Ok(w.token)),
                    Body::Error(e) if e.token == 0 => {
                        Some(Err(anyhow::anyhow!("the daemon refused session {i}: {} (error {})", e.message, e.code)))
                    }
                    _ => None,
                })?;
            // Frame 0 discretizes (a few hundred microseconds): done before the clock starts, as
            // a host that has flown a while would have it done.
            let step0 = Datagram::new(Body::Step(Frame { token, seq: 0, state: flight(i, 0) }));
            ask(socket, &step0, &format!("session {i}'s first frame"), |b| match b {
                Body::StepReply(r) if r.token == token && r.seq == 0 => Some(Ok(())),
                Body::Error(e) if e.token == token => Some(Err(anyhow::anyhow!(
                    "the daemon refused session {i}'s first frame: {} (error {})",
                    e.message,
                    e.code
                ))),
                _ => None,
            })?;
            Ok(Host { token, next: 1, due: Instant::now(), in_flight: None })
        })
        .collect()
}

/// Sends `request` every [`RESEND`] until `answer` makes something of a reply; gives up after
/// [`GIVE_UP`]. For the set-up, on the blocking socket.
fn ask<T>(socket: &UdpSocket, request: &Datagram, what: &str, answer: impl Fn(Body) -> Option<Result<T>>) -> Result<T> {
    let request = wire::encode(request);
    let mut buf = [0u8; wire::MAX_DATAGRAM + 1];
    let asked = Instant::now();
    while asked.elapsed() < GIVE_UP {
        socket.send(&request).with_context(|| format!("sending {what}"))?;
        while let Ok(got) = socket.recv(&mut buf) {
            if let Some(result) = wire::decode(&buf[..got]).ok().and_then(|d| answer(d.body)) {
                return result;
            }
        }
    }
    bail!("no reply from the daemon to {what} in {GIVE_UP:?}")
}

/// Best effort: the daemon expires what a lost Close leaves open.
fn close(socket: &UdpSocket, hosts: &[Host]) {
    for h in hosts {
        let _ = socket.send(&wire::encode(&Datagram::new(Body::Close { token: h.token })));
    }
    let _ = socket.set_read_timeout(Some(Duration::from_millis(50)));
    let mut buf = [0u8; wire::MAX_DATAGRAM + 1];
    while socket.recv(&mut buf).is_ok() {}
}

pub fn hosts_table(rows: &[HostsRow], idle: &str) -> String {
    let mut out = format!(
        "flexsim bench-hosts: one daemon (idle {idle}), sessions from one polling \
            thread\n  sessions  pace         frames   seconds   frames/s   p50 us   p99 us   max us  resends\n"
    );
    for r in rows {
        let pace = r.rate_hz.map_or("lockstep".to_string(), |hz| format!("{hz} Hz"));
        let pace = if r.flood.is_some() { "+ flood".to_string() } else { pace };
        out += &format!(
            "  {:>8}  {pace:<10} {:>8} {:>9.2} {:>10.0} {:>8.1} {:>8.1} {:>8.1} {:>8}\n",
            r.sessions, r.frames, r.seconds, r.fps, r.p50_us, r.p99_us, r.max_us, r.resends
        );
        if let Some(f) = &r.flood {
            out += &format!(
                "            the flood: {} datagrams in {:.2} s; {} computed ({} committed, {} diverged), {} refused \
                    for its budget (Error 13), {} replays, {} other errors\n",
                f.sent, f.seconds, f.computed, f.committed, f.diverged, f.over_budget, f.replays, f.other_errors
            );
        }
    }
    out
}
