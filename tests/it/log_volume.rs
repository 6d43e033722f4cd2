//! How much log hostile traffic can cause: 100,000 datagrams of every kind a peer can send, from
//! 200 ports, through the daemon's core with its log captured (the test's own thread only, where
//! the core runs, so that every line counted is one this traffic caused).

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use flexsim::serve::daemon::{DaemonConfig, Sessions};
use flexsim::serve::wire::{self, Body, ErrorReply, FlightState, Frame, Hello};

use crate::support::{Log, aircraft_dir, encode};

fn cruise() -> FlightState {
    FlightState {
        v_m_s: 224.6,
        rho_kg_m3: 0.41271,
        alpha_rad: 0.02,
        surfaces_rad: [0.01, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dt_s: 1.0 / 120.0,
        ..Default::default()
    }
}

fn hello(nonce: u64, conf: &str) -> Vec<u8> {
    encode(Body::Hello(Hello {
        nonce,
        conf: conf.into(),
        level: 2,
        damping: vec![],
        initial: 0,
        state: cruise(),
        control: 0,
    }))
}

#[test]
fn a_hundred_thousand_hostile_datagrams_write_a_bounded_log() {
    let log = Log::capture();

    let mut s = Sessions::new(DaemonConfig { max_sessions: 2, ..DaemonConfig::new(aircraft_dir()) });
    let t0 = Instant::now();
    let from = |k: u32| SocketAddr::from(([127, 0, 0, 1], 20_000 + (k % 200) as u16));
    let Body::Welcome(w) = wire::decode(&s.handle(t0, from(0), &hello(1, "conf1")).unwrap()).unwrap().body else {
        panic!("no Welcome")
    };
    let opened = log.0.lock().unwrap().len();

    let mut bad = cruise();
    bad.v_m_s = 1e200;
    let kinds: Vec<Box<dyn Fn(u32) -> Vec<u8>>> = vec![
        Box::new(|k| vec![k as u8; 3]),
        Box::new(|k| vec![0x5a; 40 + (k % 60) as usize]),
        Box::new(|k| hello(1000 + u64::from(k), "conf9")),
        Box::new(|k| hello(1_000_000 + u64::from(k), "conf1")),
        Box::new(|k| encode(Body::Step(Frame { token: 0xdead_0000 + u64::from(k), seq: 0, state: cruise() }))),
        Box::new(move |k| encode(Body::Step(Frame { token: w.token, seq: 5 + u64::from(k), state: cruise() }))),
        Box::new(move |_| encode(Body::Step(Frame { token: w.token, seq: 0, state: bad }))),
        Box::new(|_| {
            encode(Body::Welcome(flexsim::serve::wire::Welcome {
                nonce: 1,
                token: 2,
                n_modes: 8,
                idle_timeout_s: 60.0,
            }))
        }),
        Box::new(|k| {
            encode(Body::Error(ErrorReply { token: u64::from(k), seq: 0, code: 1, message: "x".repeat(200) }))
        }),
        Box::new(|k| encode(Body::Close { token: 0xbeef_0000 + u64::from(k) })),
    ];
    // 100,000 datagrams over 0.2 s: one window of the limiter and the start of the next.
    let n = 100_000u32;
    let tick = Duration::from_micros(2);
    for k in 0..n {
        let kind = &kinds[(k as usize) % kinds.len()];
        s.handle(t0 + tick * k, from(k), &kind(k));
    }
    // The sweep after the traffic: what was held back is counted in a line or two.
    s.expire(t0 + tick * n + Duration::from_secs(1));
    s.expire(t0 + tick * n + Duration::from_secs(2));

    let text = String::from_utf8(log.0.lock().unwrap()[opened..].to_vec()).unwrap();
    let lines = text.lines().count();
    // The budget is 64 lines a second and one summary: the traffic spans one window, the sweeps
    // after it one more. (Before the summary went through the limiter, every Hello to a full
    // table wrote one: 10,000 lines here.)
    assert!(lines <= 2 * 65, "{lines} lines:\n{text}");
    assert!(text.len() <= 24 * 1024, "{} bytes of log", text.len());
    assert!(text.contains("were not logged"), "no summary of what was held back:\n{text}");
    eprintln!("{n} hostile datagrams: {lines} log lines, {} bytes", text.len());
}
