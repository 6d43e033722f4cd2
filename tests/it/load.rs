//! Load: 64 concurrent sessions of 10,000 frames each against one in-process daemon on
//! 127.0.0.1, every session on a client thread of its own, lockstep as the bridge is. Each
//! session flies its own inputs on its own configuration and speed, and every reply must equal,
//! bit for bit, a local `FlexStepper` driven identically: no crossed, lost or repeated state.
//! Then one session flooding the daemon with expensive and refused frames beside a
//! lockstep client, which must get the replies of an undisturbed run while the flood stays within
//! its compute budget. Prints throughput and the reply latency's percentiles (not asserted: they
//! depend on the machine; `flexsim bench-hosts --abuse` measures them) straight to stderr, past
//! the test harness's capture, so `make test` shows them.

use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use flexsim::flex::{FlexStepper, Level};
use flexsim::model::AircraftModel;
use flexsim::serve::abuse::Flood;
use flexsim::serve::daemon::{self, DaemonConfig};
use flexsim::serve::fair;
use flexsim::serve::wire::{self, Body, Datagram, FlightState, Frame, Hello};

use crate::support::{aircraft_dir, core};

const SESSIONS: usize = 64;
const FRAMES: u64 = 10_000;
const DT_S: f64 = 1.0 / 120.0;
/// Loopback rarely drops, but a full receive buffer can: resend as the bridge does.
const RESEND: Duration = Duration::from_millis(200);
const GIVE_UP: Duration = Duration::from_secs(10);

/// Session `i`'s own flight: its configuration, level, speed and elevator input.
struct Plan {
    conf: &'static str,
    level: Level,
    speed_m_s: f64,
    amplitude_rad: f64,
    omega_rad_s: f64,
}

impl Plan {
    fn of(i: usize) -> Plan {
        let level = if i % 8 == 7 { Level::QuasiStatic } else { Level::Dynamic };
        Plan {
            conf: ["conf1", "conf2", "conf3"][i % 3],
            level,
            speed_m_s: 200.0 + i as f64,
            amplitude_rad: 0.002 * (1 + i % 5) as f64,
            omega_rad_s: 1.0 + 0.37 * i as f64,
        }
    }

    fn state(&self, k: u64) -> FlightState {
        let t = k as f64 * DT_S;
        let de = 0.02 + self.amplitude_rad * (self.omega_rad_s * t).sin();
        FlightState {
            v_m_s: self.speed_m_s,
            rho_kg_m3: 0.41271,
            alpha_rad: 0.02 + 0.1 * self.amplitude_rad * (self.omega_rad_s * t).cos(),
            q_rad_s: self.amplitude_rad * (self.omega_rad_s * t).cos(),
            surfaces_rad: [de, de, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            dt_s: DT_S,
            ..Default::default()
        }
    }
}

/// What one session saw: per-frame latencies (µs), resends, and a checksum of every reply.
struct Outcome {
    latencies_us: Vec<u32>,
    resends: u64,
    checksum: u64,
}

/// FNV-1a over the bits of the values: equal sums for equal sequences, order included.
fn fold(mut h: u64, values: impl IntoIterator<Item = f64>) -> u64 {
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// Sends `request` until a reply `accept` takes arrives; returns it and how many resends it took.
fn ask(socket: &UdpSocket, request: &[u8], accept: impl Fn(&Body) -> bool) -> (Body, u64) {
    let start = Instant::now();
    let mut buf = [0u8; 2048];
    for resends in 0.. {
        assert!(start.elapsed() < GIVE_UP, "no reply in {GIVE_UP:?}");
        socket.send(request).unwrap();
        let sent = Instant::now();
        while sent.elapsed() < RESEND {
            let Ok(n) = socket.recv(&mut buf) else { break };
            let body = wire::decode(&buf[..n]).expect("the daemon sends valid datagrams").body;
            if accept(&body) {
                return (body, resends);
            }
        }
    }
    unreachable!()
}

fn fly(daemon: SocketAddr, i: usize, model: Arc<AircraftModel>) -> Outcome {
    let plan = Plan::of(i);
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.connect(daemon).unwrap();
    socket.set_read_timeout(Some(RESEND)).unwrap();
    let level = match plan.level {
        Level::Rigid => 0,
        Level::QuasiStatic => 1,
        Level::Dynamic => 2,
    };
    let nonce = i as u64 + 1;
    let hello =
        Hello { nonce, conf: plan.conf.into(), level, damping: vec![], initial: 1, state: plan.state(0), control: 0 };
    let (welcome, _) = ask(
        &socket,
        &wire::encode(&Datagram::new(Body::Hello(hello))),
        |b| matches!(b, Body::Welcome(w) if w.nonce == nonce),
    );
    let Body::Welcome(w) = welcome else { unreachable!() };

    let mut mine = FlexStepper::new(model.clone(), model.damping_stable.clone(), plan.level).unwrap();
    let s0 = plan.state(0);
    let (flow, inputs) = core(&s0);
    mine.set_equilibrium(flow, &inputs).unwrap();
    let mut out =
        Outcome { latencies_us: Vec::with_capacity(FRAMES as usize), resends: 0, checksum: 0xcbf2_9ce4_8422_2325 };
    let mut expected = out.checksum;
    for k in 0..FRAMES {
        let state = plan.state(k);
        let request = wire::encode(&Datagram::new(Body::Step(Frame { token: w.token, seq: k, state })));
        let t0 = Instant::now();
        let (reply, resends) = ask(&socket, &request, |b| {
            matches!(b, Body::StepReply(r) if r.seq == k) || matches!(b, Body::Error(e) if e.seq == k)
        });
        out.latencies_us.push(t0.elapsed().as_micros().min(u128::from(u32::MAX)) as u32);
        out.resends += resends;
        let Body::StepReply(r) = reply else { panic!("session {i} frame {k}: {reply:?}") };
        assert_eq!(r.token, w.token, "session {i} frame {k}: another session's reply");
        let (flow, inputs) = core(&state);
        let local = mine.step(flow, &inputs, state.dt_s).unwrap();
        out.checksum = fold(out.checksum, r.loads.iter().chain(&r.eta).chain(&r.eta_dot).copied());
        expected = fold(expected, local.loads.to_array().iter().chain(&local.eta).chain(&local.eta_dot).copied());
        assert_eq!(
            out.checksum, expected,
            "session {i} ({} at {} m/s) departs from its local stepper at frame {k}",
            plan.conf, plan.speed_m_s
        );
    }
    let close = wire::encode(&Datagram::new(Body::Close { token: w.token }));
    ask(&socket, &close, |b| matches!(b, Body::Closed { token } if *token == w.token));
    out
}

fn percentile(sorted: &[u32], p: f64) -> u32 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn sixty_four_sessions_of_ten_thousand_frames_never_cross() {
    let (addr, stop) = spawn_daemon();
    let models: Vec<Arc<AircraftModel>> = ["conf1", "conf2", "conf3"]
        .iter()
        .map(|c| Arc::new(AircraftModel::load_named(&aircraft_dir(), c).unwrap()))
        .collect();

    let start = Instant::now();
    let clients: Vec<_> = (0..SESSIONS)
        .map(|i| {
            let model = models[i % 3].clone();
            std::thread::spawn(move || fly(addr, i, model))
        })
        .collect();
    let outcomes: Vec<Outcome> = clients.into_iter().map(|c| c.join().expect("a session failed")).collect();
    let wall = start.elapsed();
    stop();

    let checksums: std::collections::HashSet<u64> = outcomes.iter().map(|o| o.checksum).collect();
    assert_eq!(checksums.len(), SESSIONS, "two sessions saw the same replies");
    let mut all: Vec<u32> = outcomes.iter().flat_map(|o| o.latencies_us.iter().copied()).collect();
    assert_eq!(all.len(), SESSIONS * FRAMES as usize);
    all.sort_unstable();
    let resends: u64 = outcomes.iter().map(|o| o.resends).sum();
    let frames = all.len() as f64;
    // Straight to the process's stderr: the harness captures only print!/eprint!.
    let _ = writeln!(
        std::io::stderr(),
        "load: {SESSIONS} sessions x {FRAMES} frames = {} replies in {:.1} s: {:.0} frames/s; reply latency p50 {} us, \
            p99 {} us, max {} us; {resends} resends",
        all.len(),
        wall.as_secs_f64(),
        frames / wall.as_secs_f64(),
        percentile(&all, 0.50),
        percentile(&all, 0.99),
        all[all.len() - 1],
    );
}

/// An in-process daemon on 127.0.0.1: its address, and what stops it.
fn spawn_daemon() -> (SocketAddr, impl FnOnce()) {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let socket = runtime.block_on(tokio::net::UdpSocket::bind("127.0.0.1:0")).unwrap();
    let addr = socket.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = std::thread::spawn(move || {
        runtime.block_on(daemon::run(socket, DaemonConfig::new(aircraft_dir()), async {
            let _ = stopped.await;
        }))
    });
    (addr, move || {
        stop.send(()).unwrap();
        server.join().unwrap().unwrap();
    })
}

const GOOD_FRAMES: u64 = 1000;

/// A lockstep client's run: each reply's bytes past the session token, and each frame's latency (µs).
fn lockstep(daemon: SocketAddr, nonce: u64) -> (Vec<Vec<u8>>, Vec<u32>) {
    let plan = Plan::of(1);
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.connect(daemon).unwrap();
    socket.set_read_timeout(Some(RESEND)).unwrap();
    let hello = Hello {
        nonce,
        conf: plan.conf.into(),
        level: 2,
        damping: vec![],
        initial: 1,
        state: plan.state(0),
        control: 0,
    };
    let (welcome, _) = ask(
        &socket,
        &wire::encode(&Datagram::new(Body::Hello(hello))),
        |b| matches!(b, Body::Welcome(w) if w.nonce == nonce),
    );
    let Body::Welcome(w) = welcome else { unreachable!() };
    let (mut replies, mut latencies) = (Vec::new(), Vec::new());
    for k in 0..GOOD_FRAMES {
        let request = wire::encode(&Datagram::new(Body::Step(Frame { token: w.token, seq: k, state: plan.state(k) })));
        let t0 = Instant::now();
        let (reply, _) = ask(&socket, &request, |b| {
            matches!(b, Body::StepReply(r) if r.seq == k) || matches!(b, Body::Error(e) if e.seq == k)
        });
        latencies.push(t0.elapsed().as_micros().min(u128::from(u32::MAX)) as u32);
        let Body::StepReply(r) = reply else { panic!("the good client's frame {k}: {reply:?}") };
        let bytes = wire::encode(&Datagram::new(Body::StepReply(r)));
        // magic, version, kind, token: 18 bytes, the token the only thing a session's own.
        replies.push(bytes[18..].to_vec());
    }
    ask(
        &socket,
        &wire::encode(&Datagram::new(Body::Close { token: w.token })),
        |b| matches!(b, Body::Closed { token } if *token == w.token),
    );
    (replies, latencies)
}

#[test]
fn a_flooding_session_changes_nothing_for_a_lockstep_client_and_stays_within_its_budget() {
    let (addr, stop) = spawn_daemon();
    let (undisturbed, _) = lockstep(addr, 1);
    let model = AircraftModel::load_named(&aircraft_dir(), "conf1").unwrap();
    let flood =
        Flood::start(addr, "conf1", model.damping_flutter.clone().expect("conf1 has a flutter set"), None).unwrap();
    let (disturbed, mut latencies) = lockstep(addr, 2);
    // However the machine's load split the time, the flood runs until the budget has refused it.
    let waited = Instant::now();
    while flood.over_budget() == 0 && waited.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let stats = flood.stop().unwrap();
    stop();

    assert_eq!(disturbed.len(), GOOD_FRAMES as usize, "every good frame is answered");
    if let Some(k) = (0..disturbed.len()).find(|&k| disturbed[k] != undisturbed[k]) {
        panic!("the flood changed the good client's reply to frame {k}");
    }
    assert!(stats.over_budget > 0, "the flood was never refused for its budget: {stats:?}");
    let allowed = fair::BURST + fair::PER_SECOND * stats.seconds;
    assert!(
        stats.computed as f64 <= allowed + 1.0,
        "the flood had {} frames computed in {:.2} s, beyond its budget of {allowed:.0}: {stats:?}",
        stats.computed,
        stats.seconds
    );
    latencies.sort_unstable();
    let _ = writeln!(
        std::io::stderr(),
        "load, flood: good client p50 {} us, p99 {} us, max {} us over {GOOD_FRAMES} frames; the flood: {} sent in \
            {:.2} s, {} computed ({} committed, {} diverged), {} refused for its budget, {} replays, {} other errors",
        percentile(&latencies, 0.50),
        percentile(&latencies, 0.99),
        latencies[latencies.len() - 1],
        stats.sent,
        stats.seconds,
        stats.computed,
        stats.committed,
        stats.diverged,
        stats.over_budget,
        stats.replays,
        stats.other_errors,
    );
}
