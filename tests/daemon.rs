//! The daemon over real UDP sockets: in-process on 127.0.0.1:0 with a client speaking
//! `flexsim::wire`, and the real binary through `flexsim serve --bind 127.0.0.1:0`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use flexsim::daemon::{self, DaemonConfig, DaemonError};
use flexsim::flex::{FlexStepper, FlowCondition, FrameOutput, Level, RigidInputs, Surfaces};
use flexsim::model::AircraftModel;
use flexsim::wire::{self, Body, Datagram, ErrorReply, FlightState, Frame, Hello, StepReply, Welcome};
use tokio::net::UdpSocket;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

const DT_S: f64 = 1.0 / 120.0;
const WAIT: Duration = Duration::from_secs(5);

fn aircraft_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft")
}

struct Daemon {
    addr: SocketAddr,
    stop: oneshot::Sender<()>,
    task: JoinHandle<Result<(), DaemonError>>,
}

impl Daemon {
    async fn start() -> Daemon {
        let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = socket.local_addr().unwrap();
        let (stop, stopped) = oneshot::channel::<()>();
        let shutdown = async {
            let _ = stopped.await;
        };
        let task = tokio::spawn(daemon::run(socket, DaemonConfig::new(aircraft_dir()), shutdown));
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

    async fn hello(&self, conf: &str, level: u8, damping: Vec<f64>, initial: u8, state: FlightState) -> Body {
        self.ask(Body::Hello(Hello { nonce: 77, conf: conf.into(), level, damping, initial, state })).await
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

/// The same state in the core's types, converted here independently of the daemon.
fn core(s: &FlightState) -> (FlowCondition, RigidInputs) {
    let flow = FlowCondition { speed_m_s: s.v_m_s, density_kg_m3: s.rho_kg_m3 };
    let inputs = RigidInputs { alpha_rad: s.alpha_rad, beta_rad: s.beta_rad, p_rad_s: s.p_rad_s, q_rad_s: s.q_rad_s, r_rad_s: s.r_rad_s, surfaces: Surfaces::from_array(s.surfaces_rad) };
    (flow, inputs)
}

fn local(conf: &str, level: Level) -> FlexStepper {
    let model = Arc::new(AircraftModel::load_named(&aircraft_dir(), conf).unwrap());
    FlexStepper::new(model.clone(), model.damping_stable.clone(), level).unwrap()
}

fn local_step(stepper: &mut FlexStepper, s: &FlightState) -> FrameOutput {
    let (flow, inputs) = core(s);
    stepper.step(flow, &inputs, s.dt_s).unwrap()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Bit for bit: the daemon must compute exactly what the library computes.
fn assert_same(reply: &Body, token: u64, seq: u64, expected: &FrameOutput) {
    let Body::StepReply(StepReply { token: t, seq: s, loads, eta, eta_dot }) = reply else { panic!("not a StepReply: {reply:?}") };
    assert_eq!((*t, *s), (token, seq));
    assert_eq!(bits(loads), bits(&expected.loads.to_array()), "loads of frame {seq}");
    assert_eq!(bits(eta), bits(&expected.eta), "eta of frame {seq}");
    assert_eq!(bits(eta_dot), bits(&expected.eta_dot), "eta_dot of frame {seq}");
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
    let b = c.open("conf3", 2).await;
    assert_ne!(a.token, b.token);
    assert_eq!(b.n_modes, 9);
    let (mut mine_a, mut mine_b) = (local("conf1", Level::Dynamic), local("conf3", Level::Dynamic));
    let (sa, sb) = (cruise(0.02), cruise(-0.05));
    for seq in 0..30 {
        assert_same(&c.step(a.token, seq, sa).await, a.token, seq, &local_step(&mut mine_a, &sa));
        // A session belongs to its token: any socket may carry its frames.
        let carrier = if seq % 2 == 0 { &c } else { &other_socket };
        assert_same(&carrier.step(b.token, seq, sb).await, b.token, seq, &local_step(&mut mine_b, &sb));
    }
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
    let Body::StepReply(r) = c.ask(Body::Equilibrium(Frame { token: rigid.token, seq: 41, state: cruise(0.02) })).await else { panic!("not a StepReply") };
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
    use std::process::{Command, Stdio};

    let mut child = Command::new(env!("CARGO_BIN_EXE_flexsim"))
        .args(["serve", "--bind", "127.0.0.1:0"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr: SocketAddr = line.trim().strip_prefix("flexsim serve: listening on ").unwrap_or_else(|| panic!("unexpected first line {line:?}")).parse().unwrap();

    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(WAIT)).unwrap();
    let ask = |body: Body| {
        socket.send_to(&wire::encode(&Datagram::new(body)), addr).unwrap();
        let mut buf = [0u8; 2048];
        let (n, _) = socket.recv_from(&mut buf).unwrap();
        wire::decode(&buf[..n]).unwrap().body
    };
    let hello = Hello { nonce: 3, conf: "conf1".into(), level: 2, damping: vec![], initial: 0, state: cruise(0.02) };
    let Body::Welcome(w) = ask(Body::Hello(hello)) else { panic!("not a Welcome") };
    let mut mine = local("conf1", Level::Dynamic);
    assert_same(&ask(Body::Step(Frame { token: w.token, seq: 0, state: cruise(0.02) })), w.token, 0, &local_step(&mut mine, &cruise(0.02)));

    let interrupted = Command::new("kill").args(["-INT", &child.id().to_string()]).status().map(|s| s.success()).unwrap_or(false);
    let deadline = std::time::Instant::now() + WAIT;
    while interrupted && std::time::Instant::now() < deadline {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "exit after Ctrl-C: {status}");
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    panic!("the daemon did not stop on SIGINT");
}
