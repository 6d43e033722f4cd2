//! The compute budget through `Sessions::handle`, sans-IO (the time is passed in):
//! a session that keeps making the daemon compute new transitions, or replays a frame refused
//! after computing, is refused with Error 13 before anything is computed once it has spent its
//! budget, and the refusal changes nothing in it.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use flexsim::model::AircraftModel;
use flexsim::serve::daemon::{DaemonConfig, Sessions};
use flexsim::serve::fair::{BURST, PER_SECOND};
use flexsim::serve::wire::{self, Body, Datagram, ErrorReply, FlightState, Frame, Hello};

use crate::support::aircraft_dir;

fn peer() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 4000))
}

fn cruise(v_m_s: f64) -> FlightState {
    FlightState {
        v_m_s,
        rho_kg_m3: 0.41271,
        alpha_rad: 0.02,
        surfaces_rad: [0.01, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dt_s: 1.0 / 120.0,
        ..Default::default()
    }
}

fn open(s: &mut Sessions, now: Instant, nonce: u64, damping: Vec<f64>) -> u64 {
    let hello = Hello { nonce, conf: "conf1".into(), level: 2, damping, initial: 0, state: cruise(224.6), control: 0 };
    match s
        .handle(now, peer(), &wire::encode(&Datagram::new(Body::Hello(hello))))
        .map(|r| wire::decode(&r).unwrap().body)
    {
        Some(Body::Welcome(w)) => w.token,
        other => panic!("no Welcome: {other:?}"),
    }
}

fn step(s: &mut Sessions, now: Instant, token: u64, seq: u64, state: FlightState) -> Body {
    try_step(s, now, token, seq, state).expect("a reply")
}

/// The reply, if the daemon answers: a refusal for the budget within a refill interval of the
/// last one answered gets none.
fn try_step(s: &mut Sessions, now: Instant, token: u64, seq: u64, state: FlightState) -> Option<Body> {
    let reply = s.handle(now, peer(), &wire::encode(&Datagram::new(Body::Step(Frame { token, seq, state }))))?;
    Some(wire::decode(&reply).unwrap().body)
}

fn refused(body: Body) -> ErrorReply {
    match body {
        Body::Error(e) => e,
        other => panic!("not an Error: {other:?}"),
    }
}

/// Speeds 1 % apart: each frame's mid-frame flow is beyond the cache's tolerance of every other.
fn speed(k: u64) -> f64 {
    150.0 * 1.01f64.powi((k % 100) as i32)
}

#[test]
fn new_transitions_beyond_the_budget_are_code_13_and_change_nothing() {
    let t0 = Instant::now();
    let mut s = Sessions::new(DaemonConfig::new(aircraft_dir()));
    let (a, b) = (open(&mut s, t0, 1, vec![]), open(&mut s, t0, 2, vec![]));
    // Frame 0 has nothing to advance: no transition. Then every frame computes one.
    let burst = BURST as u64;
    for seq in 0..=burst {
        assert!(matches!(step(&mut s, t0, a, seq, cruise(speed(seq))), Body::StepReply(_)), "frame {seq}");
        assert!(matches!(step(&mut s, t0, b, seq, cruise(speed(seq))), Body::StepReply(_)), "frame {seq}");
    }
    let e = refused(step(&mut s, t0, a, burst + 1, cruise(speed(burst + 1))));
    assert!(
        e.code == 13
            && e.token == a
            && e.seq == burst + 1
            && e.message.contains("budget")
            && e.message.contains("resend it in"),
        "{e:?}"
    );
    // Refused as often as it is replayed, answered only the first time within a refill interval
    // (the next token comes no sooner), and nothing advanced: a frame the cache serves (the last
    // speed again) runs, and gives what session b, never refused, gives.
    for k in 1..1000u64 {
        assert!(
            try_step(&mut s, t0 + Duration::from_micros(k), a, burst + 1, cruise(speed(burst + 2))).is_none(),
            "replay {k} answered"
        );
    }
    let strip = |body: Body| match body {
        Body::StepReply(r) => (r.seq, r.loads.map(f64::to_bits), r.eta.iter().map(|v| v.to_bits()).collect::<Vec<_>>()),
        other => panic!("{other:?}"),
    };
    // (The mid-frame flow of the last committed frame, hence its transition.)
    let last = cruise(speed(burst - 1));
    assert_eq!(strip(step(&mut s, t0, a, burst + 1, last)), strip(step(&mut s, t0, b, burst + 1, last)));
    // The bucket refills in the time passed in: a second later, PER_SECOND more.
    let t1 = t0 + Duration::from_secs(1);
    let more = (burst + 2..burst + 200)
        .take_while(|&seq| matches!(step(&mut s, t1, a, seq, cruise(speed(seq))), Body::StepReply(_)))
        .count();
    assert_eq!(more, PER_SECOND as usize);
}

#[test]
fn replays_of_a_diverged_frame_are_charged_then_refused_before_computing() {
    let t0 = Instant::now();
    let mut s = Sessions::new(DaemonConfig::new(aircraft_dir()));
    let model = AircraftModel::load_named(&aircraft_dir(), "conf1").unwrap();
    let token = open(&mut s, t0, 1, model.damping_flutter.unwrap());
    let mut slow = cruise(224.6);
    slow.dt_s = 1.0;
    // A steady flight: one transition, then the cache; it diverges in the end.
    let mut seq = 0;
    let first = loop {
        match step(&mut s, t0, token, seq, slow) {
            Body::StepReply(_) => seq += 1,
            Body::Error(e) => break e,
            other => panic!("{other:?}"),
        }
        assert!(seq < 5000, "no divergence");
    };
    assert_eq!(first.code, 12);
    // The same frame again computes again (cached transition or not) and is charged each time:
    // BURST frames in all (the transition and the divergence included), then 13.
    // (Replays a microsecond apart: only the first refusal of a refill interval is answered.)
    let mut codes = vec![Some(12)];
    for k in 0..2 * BURST as u32 {
        codes
            .push(try_step(&mut s, t0 + Duration::from_nanos(u64::from(k)), token, seq, slow).map(|b| refused(b).code));
    }
    let diverged = codes.iter().take_while(|&&c| c == Some(12)).count();
    assert_eq!(diverged, BURST as usize - 1, "{codes:?}");
    assert_eq!(codes[diverged], Some(13), "{codes:?}");
    assert!(codes[diverged + 1..].iter().all(Option::is_none), "{codes:?}");
    // An Equilibrium still restarts the session: it computes no transition.
    let eq = s
        .handle(
            t0,
            peer(),
            &wire::encode(&Datagram::new(Body::Equilibrium(Frame { token, seq: 1, state: cruise(224.6) }))),
        )
        .unwrap();
    assert!(matches!(wire::decode(&eq).unwrap().body, Body::StepReply(_)));
    assert!(matches!(step(&mut s, t0, token, seq, cruise(224.6)), Body::StepReply(r) if r.seq == seq));
}
