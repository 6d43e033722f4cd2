//! The daemon over real UDP sockets: in-process on 127.0.0.1:0 with a client speaking
//! `flexsim::serve::wire`, and the real binary through `flexsim serve --bind 127.0.0.1:0`. The
//! bad-input suite sends every kind of bad datagram between the frames of a good session and
//! checks each answer, each log line (captured in-process) and the good session's replies.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use flexsim::flex::{FlexStepper, FrameOutput, Level};
use flexsim::model::AircraftModel;
use flexsim::serve::daemon::{self, DaemonConfig, DaemonError};
use flexsim::serve::wait::WaitStrategy;
use flexsim::serve::wire::{self, Body, Datagram, ErrorReply, FlightState, Frame, Hello, StepReply, Welcome};
use tokio::net::UdpSocket;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

use crate::support::{Log, aircraft_dir, bits, core, encode, flexsim_cmd, sigint, wait_until};

const DT_S: f64 = 1.0 / 120.0;
const WAIT: Duration = Duration::from_secs(5);

struct Daemon {
    addr: SocketAddr,
    stop: oneshot::Sender<()>,
    task: JoinHandle<Result<(), DaemonError>>,
}

impl Daemon {
    async fn start() -> Daemon {
        Daemon::start_with(DaemonConfig::new(aircraft_dir())).await
    }

    async fn start_with(config: DaemonConfig) -> Daemon {
        let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = socket.local_addr().unwrap();
        let (stop, stopped) = oneshot::channel::<()>();
        let shutdown = async {
            let _ = stopped.await;
        };
        let task = tokio::spawn(daemon::run(socket, config, shutdown));
        Daemon { addr, stop, task }
    }

    async fn stop(self) {
        self.stop.send(()).unwrap();
        tokio::time::timeout(WAIT, self.task).await.expect("the daemon stops").unwrap().unwrap();
    }
}

struct Client {
    socket: UdpSocket,
}

impl Client {
    async fn new(daemon: &Daemon) -> Client {
        let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        socket.connect(daemon.addr).await.unwrap();
        Client { socket }
    }

    async fn raw(&self, bytes: &[u8], wait: Duration) -> Option<Vec<u8>> {
        self.socket.send(bytes).await.unwrap();
        let mut buf = vec![0u8; 2048];
        let n = tokio::time::timeout(wait, self.socket.recv(&mut buf)).await.ok()?.unwrap();
        buf.truncate(n);
        Some(buf)
    }

    async fn ask(&self, body: Body) -> Body {
        let reply = self.raw(&wire::encode(&Datagram::new(body)), WAIT).await.expect("a reply");
        wire::decode(&reply).expect("a valid reply").body
    }

    /// A Hello with a nonce of its own, as a client opening another session sends (the same bytes
    /// again would be a resend, or a move of the session to this socket). Counted per thread: a
    /// test, its daemon and its clients run on its own thread, so each test's first Hello is 77
    /// whatever other tests run beside it.
    async fn hello(&self, conf: &str, level: u8, damping: Vec<f64>, initial: u8, state: FlightState) -> Body {
        thread_local!(static NONCE: std::cell::Cell<u64> = const { std::cell::Cell::new(77) });
        let nonce = NONCE.replace(NONCE.get() + 1);
        self.ask(Body::Hello(Hello { nonce, conf: conf.into(), level, damping, initial, state, control: 0 })).await
    }

    async fn open(&self, conf: &str, level: u8) -> Welcome {
        match self.hello(conf, level, vec![], 0, cruise(0.02)).await {
            Body::Welcome(w) => w,
            other => panic!("not a Welcome: {other:?}"),
        }
    }

    async fn step(&self, token: u64, seq: u64, state: FlightState) -> Body {
        self.ask(Body::Step(Frame { token, seq, state })).await
    }
}

fn cruise(elevator_rad: f64) -> FlightState {
    FlightState {
        v_m_s: 224.6,
        rho_kg_m3: 0.41271,
        alpha_rad: 0.021,
        q_rad_s: 0.001,
        surfaces_rad: [elevator_rad, elevator_rad, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dt_s: DT_S,
        ..Default::default()
    }
}

fn local(conf: &str, level: Level) -> FlexStepper {
    let model = Arc::new(AircraftModel::load_named(&aircraft_dir(), conf).unwrap());
    FlexStepper::new(model.clone(), model.damping_stable.clone(), level).unwrap()
}

fn local_step(stepper: &mut FlexStepper, s: &FlightState) -> FrameOutput {
    let (flow, inputs) = core(s);
    stepper.step(flow, &inputs, s.dt_s).unwrap()
}

/// Bit for bit: the daemon must compute exactly what the library computes.
fn assert_same(reply: &Body, token: u64, seq: u64, expected: &FrameOutput) {
    let Body::StepReply(StepReply { token: t, seq: s, loads, loads_next, eta, eta_dot, commands }) = reply else {
        panic!("not a StepReply: {reply:?}")
    };
    assert_eq!((*t, *s), (token, seq));
    assert_eq!(bits(loads), bits(&expected.loads.to_array()), "loads of frame {seq}");
    assert_eq!(bits(loads_next), bits(&expected.loads_next.to_array()), "loads to apply after frame {seq}");
    assert_eq!(bits(eta), bits(&expected.eta), "eta of frame {seq}");
    assert_eq!(bits(eta_dot), bits(&expected.eta_dot), "eta_dot of frame {seq}");
    assert!(commands.is_empty(), "no control law, no commands: {commands:?}");
}

fn error(reply: Body) -> ErrorReply {
    match reply {
        Body::Error(e) => e,
        other => panic!("not an Error: {other:?}"),
    }
}

#[tokio::test]
async fn a_dynamic_session_matches_a_local_stepper_bit_for_bit() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let w = c.open("conf1", 2).await;
    assert_eq!((w.nonce, w.n_modes, w.idle_timeout_s), (77, 8, 60.0));
    assert_ne!(w.token, 0);
    let mut mine = local("conf1", Level::Dynamic);
    let state = cruise(0.02);
    for seq in 0..200 {
        let reply = c.step(w.token, seq, state).await;
        assert_same(&reply, w.token, seq, &local_step(&mut mine, &state));
    }
    d.stop().await;
}

/// The wait strategy changes how the daemon waits, never what it answers; each one stops on
/// shutdown, a polling one included.
#[tokio::test]
async fn every_wait_strategy_gives_the_same_replies_and_stops() {
    for wait in
        [WaitStrategy::Block, WaitStrategy::SpinThenBlock { spin: Duration::from_micros(50) }, WaitStrategy::Spin]
    {
        let d = Daemon::start_with(DaemonConfig { wait, ..DaemonConfig::new(aircraft_dir()) }).await;
        let c = Client::new(&d).await;
        let w = c.open("conf3", 2).await;
        let mut mine = local("conf3", Level::Dynamic);
        for seq in 0..50 {
            let state = cruise(0.02 + 0.001 * seq as f64);
            let reply = c.step(w.token, seq, state).await;
            assert_same(&reply, w.token, seq, &local_step(&mut mine, &state));
            // A pause longer than the spin budget: the next frame is received after blocking.
            if seq % 10 == 9 {
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
        }
        d.stop().await;
    }
}

#[tokio::test]
async fn a_repeated_seq_returns_the_cached_reply_and_does_not_advance() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let w = c.open("conf1", 2).await;
    let mut mine = local("conf1", Level::Dynamic);
    let state = cruise(0.02);
    let frame = |seq| wire::encode(&Datagram::new(Body::Step(Frame { token: w.token, seq, state })));
    c.raw(&frame(0), WAIT).await.unwrap();
    local_step(&mut mine, &state);
    let first = c.raw(&frame(1), WAIT).await.unwrap();
    local_step(&mut mine, &state);
    assert_eq!(c.raw(&frame(1), WAIT).await.unwrap(), first);
    assert_eq!(c.raw(&frame(1), WAIT).await.unwrap(), first);
    // Had a repeat advanced the state, frame 2 would differ from the local frame 2.
    assert_same(&c.step(w.token, 2, state).await, w.token, 2, &local_step(&mut mine, &state));
    d.stop().await;
}

#[tokio::test]
async fn a_gap_is_code_6_naming_the_expected_seq() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let w = c.open("conf1", 2).await;
    let e = error(c.step(w.token, 1, cruise(0.02)).await);
    assert_eq!((e.code, e.token, e.seq), (6, w.token, 1));
    assert!(e.message.contains("expected 0"), "{}", e.message);
    c.step(w.token, 0, cruise(0.02)).await;
    let e = error(c.step(w.token, 5, cruise(0.02)).await);
    assert!(e.code == 6 && e.message.contains("expected 1"), "{e:?}");
    assert!(matches!(c.step(w.token, 1, cruise(0.02)).await, Body::StepReply(r) if r.seq == 1));
    d.stop().await;
}

#[tokio::test]
async fn an_unknown_conf_is_code_7_naming_it() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let e = error(c.hello("conf9", 2, vec![], 0, cruise(0.0)).await);
    assert_eq!(e.code, 7);
    assert!(e.message.contains("conf9") && e.message.contains("conf1"), "{}", e.message);
    d.stop().await;
}

#[tokio::test]
async fn a_wrong_damping_count_is_code_8() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let e = error(c.hello("conf1", 2, vec![0.02; 3], 0, cruise(0.0)).await);
    assert_eq!(e.code, 8);
    assert!(e.message.contains("3 dampings") && e.message.contains("8 modes"), "{}", e.message);
    let e = error(c.hello("conf1", 2, vec![-0.1; 8], 0, cruise(0.0)).await);
    assert_eq!(e.code, 8);
    d.stop().await;
}

#[tokio::test]
async fn nan_is_code_5_naming_the_field() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let w = c.open("conf1", 2).await;
    let mut state = cruise(0.02);
    state.q_rad_s = f64::NAN;
    let e = error(c.step(w.token, 0, state).await);
    assert_eq!(e.code, 5);
    assert!(e.message.contains("q_rad_s"), "{}", e.message);
    let e = error(c.hello("conf1", 2, vec![], 1, state).await);
    assert_eq!(e.code, 5);
    d.stop().await;
}

#[tokio::test]
async fn an_unknown_token_is_code_4() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let e = error(c.step(0x1234_5678, 0, cruise(0.02)).await);
    assert_eq!((e.code, e.token, e.seq), (4, 0x1234_5678, 0));
    d.stop().await;
}

#[tokio::test]
async fn two_concurrent_sessions_do_not_cross() {
    let d = Daemon::start().await;
    let (c, other_socket) = (Client::new(&d).await, Client::new(&d).await);
    let a = c.open("conf1", 2).await;
    let b_hello = hello_bytes("conf3", 2, vec![], 0, cruise(0.02));
    let Body::Welcome(b) = wire::decode(&c.raw(&b_hello, WAIT).await.unwrap()).unwrap().body else {
        panic!("no Welcome")
    };
    assert_ne!(a.token, b.token);
    assert_eq!(b.n_modes, 9);
    let (mut mine_a, mut mine_b) = (local("conf1", Level::Dynamic), local("conf3", Level::Dynamic));
    let (sa, sb) = (cruise(0.02), cruise(-0.05));
    for seq in 0..30 {
        assert_same(&c.step(a.token, seq, sa).await, a.token, seq, &local_step(&mut mine_a, &sa));
        // A session serves its own address: from another socket its frame is refused, no larger
        // than the request, and nothing advances.
        let request = step_bytes(b.token, seq, sb);
        let refused = other_socket.raw(&request, WAIT).await.expect("an answer");
        assert!(refused.len() <= request.len() && error(wire::decode(&refused).unwrap().body).code == 14);
        assert_same(&c.step(b.token, seq, sb).await, b.token, seq, &local_step(&mut mine_b, &sb));
    }
    // Its Hello from the other socket moves it there, where it was.
    let moved = wire::decode(&other_socket.raw(&b_hello, WAIT).await.unwrap()).unwrap().body;
    assert!(matches!(moved, Body::Welcome(w) if w.token == b.token));
    assert_same(&other_socket.step(b.token, 30, sb).await, b.token, 30, &local_step(&mut mine_b, &sb));
    assert_eq!(error(c.step(b.token, 31, sb).await).code, 14);
    d.stop().await;
}

#[tokio::test]
async fn close_then_step_is_code_4() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let w = c.open("conf2", 1).await;
    assert!(matches!(c.step(w.token, 0, cruise(0.02)).await, Body::StepReply(_)));
    assert_eq!(c.ask(Body::Close { token: w.token }).await, Body::Closed { token: w.token });
    assert_eq!(error(c.step(w.token, 1, cruise(0.02)).await).code, 4);
    // A resent Close (its Closed lost) gets the same answer.
    assert_eq!(c.ask(Body::Close { token: w.token }).await, Body::Closed { token: w.token });
    d.stop().await;
}

#[tokio::test]
async fn a_3_byte_datagram_gets_no_reply_larger_than_itself() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    if let Some(reply) = c.raw(b"FLX", Duration::from_millis(300)).await {
        assert!(reply.len() <= 3, "{} bytes", reply.len());
    }
    // The daemon is still there.
    c.open("conf1", 0).await;
    d.stop().await;
}

#[tokio::test]
async fn equilibrium_is_zero_at_the_rigid_level_and_leaves_the_sequence_alone() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let rigid = c.open("conf1", 0).await;
    let Body::StepReply(r) = c.ask(Body::Equilibrium(Frame { token: rigid.token, seq: 41, state: cruise(0.02) })).await
    else {
        panic!("not a StepReply")
    };
    assert_eq!((r.token, r.seq, r.loads), (rigid.token, 41, [0.0; 5]));
    assert_eq!((r.eta, r.eta_dot), (vec![0.0; 8], vec![0.0; 8]));

    let dynamic = c.open("conf1", 2).await;
    let mut mine = local("conf1", Level::Dynamic);
    let state = cruise(0.02);
    let (flow, inputs) = core(&state);
    assert_same(&c.step(dynamic.token, 0, state).await, dynamic.token, 0, &local_step(&mut mine, &state));
    let eq = c.ask(Body::Equilibrium(Frame { token: dynamic.token, seq: 7, state })).await;
    assert_same(&eq, dynamic.token, 7, &mine.equilibrium(flow, &inputs).unwrap());
    assert!(matches!(&eq, Body::StepReply(r) if r.loads[3] != 0.0));
    // The next frame is 1, run from the equilibrium.
    assert_same(&c.step(dynamic.token, 1, state).await, dynamic.token, 1, &local_step(&mut mine, &state));
    d.stop().await;
}

#[tokio::test]
async fn initial_1_starts_at_the_static_equilibrium() {
    let d = Daemon::start().await;
    let c = Client::new(&d).await;
    let state = cruise(0.02);
    let Body::Welcome(w) = c.hello("conf2", 2, vec![], 1, state).await else { panic!("not a Welcome") };
    let mut mine = local("conf2", Level::Dynamic);
    let (flow, inputs) = core(&state);
    mine.set_equilibrium(flow, &inputs).unwrap();
    for seq in 0..5 {
        assert_same(&c.step(w.token, seq, state).await, w.token, seq, &local_step(&mut mine, &state));
    }
    d.stop().await;
}

/// The real binary: parse the port it picked, run one frame, stop it with Ctrl-C (SIGINT).
#[test]
fn the_binary_serves_on_a_free_port() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;

    let mut child = flexsim_cmd()
        .args(["serve", "--bind", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr: SocketAddr = line
        .trim()
        .strip_prefix("flexsim serve: listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .parse()
        .unwrap();

    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(WAIT)).unwrap();
    let ask = |body: Body| {
        socket.send_to(&wire::encode(&Datagram::new(body)), addr).unwrap();
        let mut buf = [0u8; 2048];
        let (n, _) = socket.recv_from(&mut buf).unwrap();
        wire::decode(&buf[..n]).unwrap().body
    };
    let hello = Hello {
        nonce: 3,
        conf: "conf1".into(),
        level: 2,
        damping: vec![],
        initial: 0,
        state: cruise(0.02),
        control: 0,
    };
    let Body::Welcome(w) = ask(Body::Hello(hello)) else { panic!("not a Welcome") };
    let mut mine = local("conf1", Level::Dynamic);
    assert_same(
        &ask(Body::Step(Frame { token: w.token, seq: 0, state: cruise(0.02) })),
        w.token,
        0,
        &local_step(&mut mine, &cruise(0.02)),
    );

    assert!(sigint(&child), "kill -INT failed");
    exits_cleanly(child, "SIGINT");
}

/// Holds that `child` exits, cleanly, within WAIT after `how` (killed if it does not).
fn exits_cleanly(mut child: std::process::Child, how: &str) {
    let status = wait_until(&mut child, WAIT);
    if status.is_none() {
        child.kill().unwrap();
        child.wait().unwrap();
    }
    assert!(status.is_some_and(|s| s.success()), "the daemon did not stop cleanly after {how}: {status:?}");
}

/// `--stop-with-stdin`: the daemon stops, cleanly, when its standard input closes (the program
/// that started it has gone), and Ctrl-C still stops it while that input stays open.
#[test]
fn with_stop_with_stdin_the_daemon_stops_when_its_input_closes() {
    let (mut child, addr) = serve(&["--bind", "127.0.0.1:0", "--stop-with-stdin"]);
    assert!(addr.is_some(), "the daemon listens");
    drop(child.stdin.take());
    exits_cleanly(child, "its standard input closed");

    let (child, _) = serve(&["--bind", "127.0.0.1:0", "--stop-with-stdin"]);
    assert!(sigint(&child), "kill -INT failed");
    exits_cleanly(child, "SIGINT with its standard input open");
}

// ---- the bad-input suite --------------------------------------------------------------------

// The daemon's log, captured in-process (`support::Log`): the lines of the test's own thread
// and of its runtime's, the daemon's receive loop included. Within it, lines are told apart by
// the peers' addresses, unique per socket.
impl Log {
    fn lines(&self) -> Vec<String> {
        String::from_utf8_lossy(&self.0.lock().unwrap()).lines().map(String::from).collect()
    }

    /// How many lines the log holds now: a mark for [`Self::warnings_about_since`].
    fn mark(&self) -> usize {
        self.lines().len()
    }

    /// The WARN lines about `peer` (its address ends the field, hence the space) logged after
    /// `mark`: lines before it may name an earlier socket that had the port.
    fn warnings_about_since(&self, mark: usize, peer: SocketAddr) -> Vec<String> {
        let tag = format!("peer={peer} ");
        self.lines().into_iter().skip(mark).filter(|l| l.contains("WARN") && l.contains(&tag)).collect()
    }
}

fn step_bytes(token: u64, seq: u64, state: FlightState) -> Vec<u8> {
    encode(Body::Step(Frame { token, seq, state }))
}

fn hello_bytes(conf: &str, level: u8, damping: Vec<f64>, initial: u8, state: FlightState) -> Vec<u8> {
    encode(Body::Hello(Hello { nonce: 5, conf: conf.into(), level, damping, initial, state, control: 0 }))
}

fn spoiled(spoil: impl Fn(&mut FlightState)) -> FlightState {
    let mut s = cruise(0.02);
    spoil(&mut s);
    s
}

/// What a bad datagram must get back.
enum Expect {
    /// Nothing: the request is too short to carry an Error (no amplification).
    Silence,
    /// An Error with this code, echoing this token and seq, its message saying `says`.
    Error { code: u16, token: u64, seq: u64, says: &'static str },
    /// Exactly these bytes: a cached reply, not an error, and not logged.
    Bytes(Vec<u8>),
}

struct Case {
    name: &'static str,
    request: Vec<u8>,
    expect: Expect,
    /// Carries a live session's token: only then may the reply be larger than the request.
    in_session: bool,
}

fn case(name: &'static str, request: Vec<u8>, code: u16, says: &'static str) -> Case {
    Case { name, request, expect: Expect::Error { code, token: 0, seq: 0, says }, in_session: false }
}

fn frame_case(name: &'static str, token: u64, seq: u64, state: FlightState, code: u16, says: &'static str) -> Case {
    Case {
        name,
        request: step_bytes(token, seq, state),
        expect: Expect::Error { code, token, seq, says },
        in_session: true,
    }
}

/// Every bad datagram that needs no session, with its answer.
fn sessionless_cases() -> Vec<Case> {
    let step = step_bytes(0x1234, 0, cruise(0.02));
    let with = |at: usize, bytes: &[u8]| {
        let mut b = step.clone();
        b[at..at + bytes.len()].copy_from_slice(bytes);
        b
    };
    let mut trailing = step.clone();
    trailing.push(0);
    let mut oversized = step.clone();
    oversized.resize(1070, 0);
    let welcome = encode(Body::Welcome(Welcome { nonce: 1, token: 2, n_modes: 8, idle_timeout_s: 1.0 }));
    let reply = encode(Body::StepReply(StepReply {
        token: 2,
        seq: 0,
        loads: [0.0; 5],
        loads_next: [0.0; 5],
        eta: vec![0.0; 8],
        eta_dot: vec![0.0; 8],
        commands: vec![],
    }));
    let nan_hello = hello_bytes("conf1", 2, vec![], 1, spoiled(|s| s.alpha_rad = f64::NAN));
    vec![
        Case { name: "empty datagram", request: vec![], expect: Expect::Silence, in_session: false },
        Case { name: "a header cut short", request: step[..9].to_vec(), expect: Expect::Silence, in_session: false },
        case("a truncated Step", step[..100].to_vec(), 1, "malformed"),
        case("trailing bytes", trailing, 1, "malformed"),
        case("oversized (1070 bytes)", oversized, 1, "longer than the 1024 bytes"),
        case("oversized (4000 bytes)", vec![0x46; 4000], 1, "longer than the 1024 bytes"),
        case("wrong magic", with(0, b"XLXS"), 2, "wrong magic"),
        case("wrong version", with(4, &1u16.to_le_bytes()), 3, "version 1 is not supported"),
        case("unknown kind", with(6, &8u32.to_le_bytes()), 1, "malformed"),
        case("a reply kind sent to the daemon", reply, 10, "StepReply is a reply; send Hello, Step"),
        // 38 bytes: room for 2 bytes of message, no more.
        case("a short reply kind sent to the daemon", welcome, 10, "We"),
        frame_case("unknown token", 0x1234, 0, cruise(0.02), 4, "unknown or expired session token"),
        case(
            "Hello: unknown configuration",
            hello_bytes("conf9", 2, vec![], 0, cruise(0.02)),
            7,
            "unknown configuration \"conf9\"",
        ),
        case(
            "Hello: wrong damping count",
            hello_bytes("conf1", 2, vec![0.02; 3], 0, cruise(0.02)),
            8,
            "3 dampings given for 8 modes",
        ),
        case("Hello: negative damping", hello_bytes("conf1", 2, vec![-0.1; 8], 0, cruise(0.02)), 8, "damping of mode"),
        case("Hello: unknown level", hello_bytes("conf1", 7, vec![], 0, cruise(0.02)), 15, "level 7"),
        case("Hello: unknown initial state", hello_bytes("conf1", 2, vec![], 4, cruise(0.02)), 15, "initial 4"),
        case("Hello: NaN in its state", nan_hello, 5, "alpha_rad = NaN"),
    ]
}

/// Bad frames for a live session `token` whose next frame is `next` and whose last frame's
/// reply was `last` (None before the first).
fn in_session_cases(token: u64, next: u64, last: Option<Vec<u8>>) -> Vec<Case> {
    let mut cases = vec![
        frame_case("NaN", token, next, spoiled(|s| s.q_rad_s = f64::NAN), 5, "q_rad_s = NaN"),
        frame_case("Inf", token, next, spoiled(|s| s.surfaces_rad[3] = f64::NEG_INFINITY), 5, "(daso) = -inf"),
        frame_case(
            "V = 0",
            token,
            next,
            spoiled(|s| s.v_m_s = 0.0),
            5,
            "v_m_s = 0 m/s is outside its physical range [1, 1000] m/s",
        ),
        frame_case("V = 1e-300", token, next, spoiled(|s| s.v_m_s = 1e-300), 5, "v_m_s = 1e-300 m/s is outside"),
        frame_case("V = 1e200", token, next, spoiled(|s| s.v_m_s = 1e200), 5, "v_m_s = 1e200 m/s is outside"),
        frame_case(
            "rho = 1e300",
            token,
            next,
            spoiled(|s| s.rho_kg_m3 = 1e300),
            5,
            "rho_kg_m3 = 1e300 kg/m^3 is outside its physical range [0.001, 2.5] kg/m^3",
        ),
        frame_case(
            "p = 1e300",
            token,
            next,
            spoiled(|s| s.p_rad_s = 1e300),
            5,
            "p_rad_s = 1e300 rad/s is outside its physical range [-20, 20] rad/s",
        ),
        frame_case(
            "a surface of 1e300",
            token,
            next,
            spoiled(|s| s.surfaces_rad[7] = 1e300),
            5,
            "(dru) = 1e300 rad is outside its physical range [-1, 1] rad",
        ),
        frame_case("V < 0", token, next, spoiled(|s| s.v_m_s = -224.6), 5, "v_m_s = -224.6"),
        frame_case("rho <= 0", token, next, spoiled(|s| s.rho_kg_m3 = 0.0), 5, "rho_kg_m3 = 0"),
        frame_case(
            "alpha > 90 deg",
            token,
            next,
            spoiled(|s| s.alpha_rad = 1.6),
            5,
            "alpha_rad = 1.6 rad is outside its physical range [-pi/2, pi/2] rad (+-90 deg)",
        ),
        frame_case("beta < -90 deg", token, next, spoiled(|s| s.beta_rad = -2.0), 5, "beta_rad = -2"),
        frame_case("dt = 0", token, next, spoiled(|s| s.dt_s = 0.0), 5, "dt_s = 0 s"),
        frame_case("dt < 0", token, next, spoiled(|s| s.dt_s = -0.01), 5, "dt_s = -0.01 s"),
        frame_case("dt absurd (10 s)", token, next, spoiled(|s| s.dt_s = 10.0), 5, "(0, 1] s"),
        frame_case("dt absurd (1e300 s)", token, next, spoiled(|s| s.dt_s = 1e300), 5, "(0, 1] s"),
        frame_case("a seq gap", token, next + 5, cruise(0.02), 6, "expected"),
    ];
    if let Some(last) = last {
        cases.push(Case {
            name: "a repeated seq",
            request: step_bytes(token, next - 1, cruise(0.5)),
            expect: Expect::Bytes(last),
            in_session: true,
        });
        cases.push(frame_case("an old seq", token, next.saturating_sub(2), cruise(0.02), 6, "sequence gap"));
    }
    cases
}

async fn good_frame(
    c: &Client,
    token: u64,
    k: u64,
    states: &[FlightState],
    undisturbed: &[Vec<u8>],
    mine: &mut FlexStepper,
) {
    let reply = c.raw(&step_bytes(token, k, states[k as usize]), WAIT).await.expect("the good session is answered");
    // After the 18 bytes of header and token, the undisturbed run's reply, byte for byte.
    assert_eq!(reply[18..], undisturbed[k as usize][18..], "frame {k} differs from the undisturbed run");
    assert_same(&wire::decode(&reply).unwrap().body, token, k, &local_step(mine, &states[k as usize]));
}

/// Sends one bad datagram and checks the answer: a sessionless one from a socket of its own (so
/// that its log line is its own), returned so that the caller keeps it open and no concurrent test
/// reuses its port (the log is shared); one in a session from `peer`, the session's own socket (a
/// session serves no other).
async fn send_bad(d: &Daemon, case: &Case, peer: Option<&Client>) -> Option<Client> {
    let own = match peer {
        Some(_) => None,
        None => Some(Client::new(d).await),
    };
    let c = peer.or(own.as_ref()).unwrap();
    let wait = if matches!(case.expect, Expect::Silence) { Duration::from_millis(150) } else { WAIT };
    let reply = c.raw(&case.request, wait).await;
    let name = case.name;
    match (&case.expect, reply) {
        (Expect::Silence, reply) => assert_eq!(reply, None, "{name}: no reply expected"),
        (Expect::Bytes(expected), reply) => assert_eq!(reply.as_ref(), Some(expected), "{name}"),
        (Expect::Error { code, token, seq, says }, Some(reply)) => {
            if !case.in_session {
                assert!(
                    reply.len() <= case.request.len(),
                    "{name}: {} bytes answered with {}",
                    case.request.len(),
                    reply.len()
                );
            }
            let e = error(wire::decode(&reply).unwrap_or_else(|e| panic!("{name}: {e}")).body);
            assert_eq!((e.code, e.token, e.seq), (*code, *token, *seq), "{name}: {}", e.message);
            assert!(e.message.contains(says), "{name}: {:?} does not say {says:?}", e.message);
        }
        (Expect::Error { .. }, None) => panic!("{name}: no reply"),
    }
    own
}

#[test]
fn every_bad_input_gets_its_answer_and_one_log_line_while_a_good_session_runs_on() {
    // The daemon's receive loop runs on the runtime's blocking pool: the capture goes there too.
    let log = Log::capture();
    log.runtime().block_on(bad_input_suite(log.clone()));
}

async fn bad_input_suite(log: Log) {
    let mark = log.mark();
    let idle_timeout = Duration::from_millis(1000);
    let d = Daemon::start_with(DaemonConfig { idle_timeout, ..DaemonConfig::new(aircraft_dir()) }).await;
    let states: Vec<FlightState> = (0..400).map(|k| cruise(0.02 + 0.01 * (k as f64 * 0.2).sin())).collect();

    // The reference: the same frames, undisturbed.
    let good = Client::new(&d).await;
    let w = good.open("conf1", 2).await;
    let mut undisturbed = Vec::new();
    for (k, s) in states.iter().enumerate() {
        undisturbed.push(good.raw(&step_bytes(w.token, k as u64, *s), WAIT).await.unwrap());
    }
    good.ask(Body::Close { token: w.token }).await;

    // Now with a bad datagram between every two frames.
    let w = good.open("conf1", 2).await;
    let expiring = Client::new(&d).await.open("conf3", 1).await;
    let opened = std::time::Instant::now();
    let victim = Client::new(&d).await;
    let v = victim.open("conf2", 2).await;
    let mut v_last = None;
    for seq in 0..3 {
        v_last = Some(victim.raw(&step_bytes(v.token, seq, cruise(0.01)), WAIT).await.unwrap());
    }
    let eq = |seq: u64, state: FlightState| encode(Body::Equilibrium(Frame { token: v.token, seq, state }));
    let eq_reply = victim.raw(&eq(100, cruise(0.01)), WAIT).await.unwrap();

    // Who sends each case: None, a socket of its own; else the session's own socket.
    let mut cases: Vec<(Case, Option<&Client>)> = sessionless_cases().into_iter().map(|c| (c, None)).collect();
    cases.extend(in_session_cases(v.token, 3, v_last).into_iter().map(|c| (c, Some(&victim))));
    cases.push((
        Case {
            name: "a repeated Equilibrium",
            request: eq(100, cruise(0.3)),
            expect: Expect::Bytes(eq_reply),
            in_session: true,
        },
        Some(&victim),
    ));
    cases.push((
        Case {
            name: "a stale Equilibrium",
            request: eq(99, cruise(0.01)),
            expect: Expect::Error { code: 6, token: v.token, seq: 99, says: "stale Equilibrium" },
            in_session: true,
        },
        Some(&victim),
    ));
    // A frame with the victim's token from another socket: refused, no larger than itself.
    cases.push((frame_case("another address", v.token, 3, cruise(0.01), 14, "resend its Hello"), None));
    cases.last_mut().unwrap().0.in_session = false;
    // Bad frames under the good session's own token change nothing in it either: case i is sent
    // after good frame i, when frame i + 1 is next.
    for name in ["NaN", "V = 0", "dt absurd (10 s)", "a seq gap"] {
        let next = cases.len() as u64 + 1;
        cases.extend(
            in_session_cases(w.token, next, None).into_iter().filter(|c| c.name == name).map(|c| (c, Some(&good))),
        );
    }

    let mut mine = local("conf1", Level::Dynamic);
    let mut senders = Vec::new();
    let mut k = 0;
    for (case, peer) in &cases {
        good_frame(&good, w.token, k, &states, &undisturbed, &mut mine).await;
        k += 1;
        senders.push(send_bad(&d, case, *peer).await);
    }
    // The expired token: the good session keeps stepping while the other one idles out.
    while opened.elapsed() < idle_timeout + Duration::from_millis(300) {
        good_frame(&good, w.token, k, &states, &undisturbed, &mut mine).await;
        k += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let expired = frame_case("expired token", expiring.token, 0, cruise(0.02), 4, "unknown or expired session token");
    senders.push(send_bad(&d, &expired, None).await);
    cases.push((expired, None));
    // One peer repeating itself is logged once, and how many it sent is told afterwards.
    let flood = Client::new(&d).await;
    let garbage = with_magic(&step_bytes(1, 0, cruise(0.0)), b"JUNK");
    for _ in 0..200 {
        assert_eq!(error(wire::decode(&flood.raw(&garbage, WAIT).await.unwrap()).unwrap().body).code, 2);
    }
    good_frame(&good, w.token, k, &states, &undisturbed, &mut mine).await;
    d.stop().await; // closing every session also flushes the rate limiter's counts

    for ((case, _), sender) in cases.iter().zip(&senders) {
        let Some(sender) = sender else { continue };
        let lines = log.warnings_about_since(mark, sender.socket.local_addr().unwrap());
        match &case.expect {
            Expect::Bytes(_) => assert!(lines.is_empty(), "{}: {lines:?}", case.name),
            Expect::Silence => assert!(lines.len() == 1 && lines[0].contains("code=1"), "{}: {lines:?}", case.name),
            Expect::Error { code, .. } => {
                assert!(lines.len() == 1 && lines[0].contains(&format!("code={code} ")), "{}: {lines:?}", case.name)
            }
        }
    }
    // A session's own socket is one peer: its errors are logged once a second, the rest counted
    // (on the next line, or in the summary once it is quiet); every one is told.
    for peer in [&victim, &good] {
        let sent = cases
            .iter()
            .filter(|(c, p)| p.is_some_and(|p| std::ptr::eq(p, peer)) && matches!(c.expect, Expect::Error { .. }))
            .count() as u64;
        let lines = log.warnings_about_since(mark, peer.socket.local_addr().unwrap());
        let (logged, suppressed) = told(&lines);
        assert_eq!(logged + suppressed, sent, "{lines:?}");
    }
    let flood_lines = log.warnings_about_since(mark, flood.socket.local_addr().unwrap());
    assert_eq!(flood_lines.len(), 2, "{flood_lines:?}");
    assert!(
        flood_lines[0].contains("wrong magic")
            && flood_lines[1].contains("not logged")
            && flood_lines[1].contains("suppressed=199"),
        "{flood_lines:?}"
    );
    let expiry = format!("token={:016x}", expiring.token);
    assert!(
        log.lines()
            .iter()
            .any(|l| l.contains("session closed") && l.contains(&expiry) && l.contains("reason=\"idle timeout\"")),
        "no expiry logged"
    );
    eprintln!("{} bad datagrams between {} good frames", cases.len() + 200, k + 1);
}

fn with_magic(bytes: &[u8], magic: &[u8; 4]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[..4].copy_from_slice(magic);
    b
}

#[tokio::test]
async fn the_session_cap_refuses_without_amplification_and_idle_expiry_frees_a_place() {
    let config =
        DaemonConfig { max_sessions: 3, idle_timeout: Duration::from_millis(300), ..DaemonConfig::new(aircraft_dir()) };
    let d = Daemon::start_with(config).await;
    let c = Client::new(&d).await;
    let mut tokens = Vec::new();
    for conf in ["conf1", "conf2", "conf3"] {
        tokens.push(c.open(conf, 2).await.token);
    }
    let hello = hello_bytes("conf1", 2, vec![], 0, cruise(0.02));
    let reply = c.raw(&hello, WAIT).await.expect("an answer");
    assert!(reply.len() <= hello.len());
    let e = error(wire::decode(&reply).unwrap().body);
    assert!(
        e.code == 9 && e.message.contains("all 3 sessions in use") && e.message.contains("--max-sessions"),
        "{e:?}"
    );
    // The first session stays busy, the other two idle out; their places are free again.
    let start = std::time::Instant::now();
    let mut seq = 0;
    while start.elapsed() < Duration::from_millis(450) {
        assert!(matches!(c.step(tokens[0], seq, cruise(0.02)).await, Body::StepReply(_)));
        seq += 1;
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    assert_eq!(error(c.step(tokens[1], 0, cruise(0.02)).await).code, 4);
    assert!(matches!(wire::decode(&c.raw(&hello, WAIT).await.unwrap()).unwrap().body, Body::Welcome(_)));
    assert!(matches!(c.step(tokens[0], seq, cruise(0.02)).await, Body::StepReply(_)));
    d.stop().await;
}

/// `flexsim serve` with its stderr and a pipe on its standard input (`--stop-with-stdin`), on a
/// free loopback port.
fn serve(args: &[&str]) -> (std::process::Child, Option<SocketAddr>) {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let mut child = flexsim_cmd()
        .arg("serve")
        .args(args)
        .env_remove("RUST_LOG")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.trim().strip_prefix("flexsim serve: listening on ").map(|a| a.parse().unwrap());
    (child, addr)
}

/// SIGINT, then everything the daemon wrote on stderr.
fn interrupt(mut child: std::process::Child) -> String {
    use std::io::Read;
    sigint(&child);
    if wait_until(&mut child, WAIT).is_none() {
        child.kill().unwrap();
        panic!("the daemon did not stop on SIGINT");
    }
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    stderr
}

#[test]
fn the_binary_logs_a_misbehaving_peer_once_on_stderr() {
    let (child, addr) = serve(&["--bind", "127.0.0.1:0"]);
    let addr = addr.expect("the daemon listens");
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(WAIT)).unwrap();
    let junk = with_magic(&step_bytes(1, 0, cruise(0.0)), b"JUNK");
    let started = std::time::Instant::now();
    for _ in 0..50 {
        socket.send_to(&junk, addr).unwrap();
        let mut buf = [0u8; 2048];
        let (n, _) = socket.recv_from(&mut buf).unwrap();
        assert!(n <= junk.len());
    }
    let took = started.elapsed();
    let stderr = interrupt(child);
    let me = format!("peer={} ", socket.local_addr().unwrap());
    let about_me: Vec<String> =
        stderr.lines().filter(|l| l.contains("WARN") && l.contains(&me)).map(String::from).collect();
    // One line per second of the flood (a quiet machine sends all 50 within the first), and
    // every datagram told: logged, or counted on a later line.
    let (logged, suppressed) = told(&about_me);
    assert!(about_me[0].contains("wrong magic") && logged + suppressed == 50, "{stderr}");
    assert!(logged <= 1 + took.as_secs(), "{stderr}");
    assert!(!stderr.contains("beyond loopback"), "{stderr}");
}

/// How many of these log lines are errors logged, and how many more they say were not logged.
fn told(lines: &[String]) -> (u64, u64) {
    let suppressed = lines
        .iter()
        .map(|l| {
            l.split("suppressed=")
                .nth(1)
                .and_then(|v| v.split(' ').next())
                .and_then(|v| v.parse::<u64>().ok())
                .expect("a count")
        })
        .sum();
    (lines.iter().filter(|l| l.contains("code=")).count() as u64, suppressed)
}

#[test]
fn serving_beyond_loopback_warns() {
    // 192.0.2.1 (TEST-NET-1) is on no interface here: the warning comes before the bind fails,
    // so nothing ever listens beyond loopback.
    let (child, addr) = serve(&["--bind", "192.0.2.1:0"]);
    if addr.is_some() {
        let stderr = interrupt(child);
        assert!(stderr.contains("listening beyond loopback"), "{stderr}");
        return;
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("WARN")
            && stderr.contains("listening beyond loopback: anyone who can reach this address can open sessions"),
        "{stderr}"
    );
    assert!(stderr.contains("cannot listen on UDP 192.0.2.1:0"), "{stderr}");
}

#[test]
fn serve_refuses_limits_that_would_refuse_everyone() {
    for (args, says) in
        [(["--max-sessions", "0"], "session limit of 0"), (["--idle-timeout-s", "0"], "idle timeout of 0 s")]
    {
        let out = flexsim_cmd().arg("serve").args(["--bind", "127.0.0.1:0"]).args(args).output().unwrap();
        assert!(
            !out.status.success() && String::from_utf8_lossy(&out.stderr).contains(says),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let help = flexsim_cmd().args(["serve", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("[default: 127.0.0.1:5490]") && help.contains("[default: 256]") && help.contains("[default: 60]"),
        "{help}"
    );
}
