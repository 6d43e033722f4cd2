//! The wire codec and the daemon core against arbitrary input: property tests (proptest), the
//! stable-toolchain stand-in for the cargo-fuzz targets in `fuzz/`, and the golden byte fixtures
//! in `tests/fixtures/wire/` that the Python bridge's tests read too.
//!
//! `PROPTEST_CASES=N` overrides every property's case count (README: Robustness).
//! `FLEXSIM_BLESS=1 cargo test --release --test it wire::` rewrites the fixtures after a deliberate
//! protocol change.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use flexsim::flex::{FlexStepper, FlowCondition, Level, RigidInputs, Surfaces};
use flexsim::model::AircraftModel;
use flexsim::serve::daemon::{DaemonConfig, Sessions};
use flexsim::serve::wire::{
    self, Body, Datagram, ErrorReply, FlightState, Frame, HEADER_LEN, Hello, MAX_DATAGRAM, StepReply, Welcome,
    WireError,
};
use proptest::prelude::*;
use proptest::test_runner::Config;

use crate::support::{aircraft_dir, bits, root};

/// `default_cases`, unless `PROPTEST_CASES` says otherwise (for a long manual run).
fn config(default_cases: u32) -> Config {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(default_cases);
    Config { cases, ..Config::default() }
}

// ---- strategies ----------------------------------------------------------------------------

/// Every f64 but NaN (NaN != NaN would fail a structural round trip for no fault of the codec).
fn real() -> BoxedStrategy<f64> {
    use proptest::num::f64 as f;
    prop_oneof![
        3 => -1e3..1e3f64,
        1 => f::POSITIVE | f::NEGATIVE | f::NORMAL | f::SUBNORMAL | f::ZERO | f::INFINITE,
    ]
    .boxed()
}

/// Every bit pattern, NaN payloads included.
fn any_bits() -> BoxedStrategy<f64> {
    any::<u64>().prop_map(f64::from_bits).boxed()
}

fn state(r: BoxedStrategy<f64>) -> BoxedStrategy<FlightState> {
    prop::collection::vec(r, 18).prop_map(|v| FlightState::from_values(v.try_into().expect("18 values"))).boxed()
}

/// Any Unicode, up to about 1200 bytes: long enough to push a Hello or an Error past the limit.
fn text() -> BoxedStrategy<String> {
    prop_oneof![prop::collection::vec(any::<char>(), 0..40), prop::collection::vec(any::<char>(), 0..300)]
        .prop_map(String::from_iter)
        .boxed()
}

/// A message of every kind, its reals drawn from `r`.
fn body(r: BoxedStrategy<f64>) -> BoxedStrategy<Body> {
    let st = state(r.clone());
    let frame = (any::<u64>(), any::<u64>(), st.clone()).prop_map(|(token, seq, state)| Frame { token, seq, state });
    prop_oneof![
        (any::<u64>(), text(), any::<u8>(), prop::collection::vec(r.clone(), 0..140), any::<u8>(), st, any::<u8>())
            .prop_map(|(nonce, conf, level, damping, initial, state, control)| Body::Hello(Hello {
                nonce,
                conf,
                level,
                damping,
                initial,
                state,
                control
            })),
        frame.clone().prop_map(Body::Step),
        frame.prop_map(Body::Equilibrium),
        any::<u64>().prop_map(|token| Body::Close { token }),
        (any::<u64>(), any::<u64>(), any::<u32>(), r.clone()).prop_map(|(nonce, token, n_modes, idle_timeout_s)| {
            Body::Welcome(Welcome { nonce, token, n_modes, idle_timeout_s })
        }),
        (
            any::<u64>(),
            any::<u64>(),
            prop::array::uniform5(r.clone()),
            prop::array::uniform5(r.clone()),
            prop::collection::vec(r.clone(), 0..70),
            prop::collection::vec(r.clone(), 0..70),
            prop::collection::vec(r, 0..10)
        )
            .prop_map(|(token, seq, loads, loads_next, eta, eta_dot, commands)| Body::StepReply(StepReply {
                token,
                seq,
                loads,
                loads_next,
                eta,
                eta_dot,
                commands
            })),
        any::<u64>().prop_map(|token| Body::Closed { token }),
        (any::<u64>(), any::<u64>(), any::<u16>(), text())
            .prop_map(|(token, seq, code, message)| Body::Error(ErrorReply { token, seq, code, message })),
    ]
    .boxed()
}

/// One way to spoil a valid datagram.
#[derive(Debug, Clone)]
enum Spoil {
    Set(prop::sample::Index, u8),
    Truncate(prop::sample::Index),
    Append(Vec<u8>),
    Insert(prop::sample::Index, u8),
}

fn spoil() -> impl Strategy<Value = Spoil> {
    prop_oneof![
        (any::<prop::sample::Index>(), any::<u8>()).prop_map(|(i, b)| Spoil::Set(i, b)),
        any::<prop::sample::Index>().prop_map(Spoil::Truncate),
        prop::collection::vec(any::<u8>(), 1..8).prop_map(Spoil::Append),
        (any::<prop::sample::Index>(), any::<u8>()).prop_map(|(i, b)| Spoil::Insert(i, b)),
    ]
}

fn apply(mut bytes: Vec<u8>, spoils: &[Spoil]) -> Vec<u8> {
    for s in spoils {
        match s {
            Spoil::Set(i, b) if !bytes.is_empty() => {
                let at = i.index(bytes.len());
                bytes[at] = *b;
            }
            Spoil::Truncate(i) if !bytes.is_empty() => bytes.truncate(i.index(bytes.len())),
            Spoil::Append(tail) => bytes.extend(tail),
            Spoil::Insert(i, b) => {
                let at = i.index(bytes.len() + 1);
                bytes.insert(at, *b);
            }
            _ => {}
        }
    }
    bytes
}

/// What a hostile or broken peer sends: noise, a valid header over noise, a valid datagram
/// spoiled, and plausible requests (real configuration names, values near and past the limits).
fn datagram() -> BoxedStrategy<Vec<u8>> {
    let header = (0u32..10).prop_map(|kind| {
        let mut h = b"FLXS".to_vec();
        h.extend(wire::VERSION.to_le_bytes());
        h.extend(kind.to_le_bytes());
        h
    });
    prop_oneof![
        prop::collection::vec(any::<u8>(), 0..1100),
        (header, prop::collection::vec(any::<u8>(), 0..400)).prop_map(|(mut h, tail)| {
            h.extend(tail);
            h
        }),
        (body(any_bits()), prop::collection::vec(spoil(), 1..4))
            .prop_map(|(b, s)| apply(wire::encode(&Datagram::new(b)), &s)),
        request().prop_map(|b| wire::encode(&Datagram::new(b))),
    ]
    .boxed()
}

/// A state near the paper's cruise, often past one of the spec's limits.
fn plausible_state() -> BoxedStrategy<FlightState> {
    (
        -10.0..400.0f64,
        -0.1..1.5f64,
        -1.7..1.7f64,
        -1.7..1.7f64,
        -0.2..0.2f64,
        -0.2..2.0f64,
        prop_oneof![Just(1.0 / 120.0), -0.1..2.0f64],
    )
        .prop_map(|(v, rho, alpha, beta, q, de, dt)| FlightState {
            v_m_s: v,
            rho_kg_m3: rho,
            alpha_rad: alpha,
            beta_rad: beta,
            q_rad_s: q,
            surfaces_rad: [de, de, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            dt_s: dt,
            ..Default::default()
        })
        .boxed()
}

fn request() -> BoxedStrategy<Body> {
    // Weighted towards what a daemon accepts, so that the session-opening paths are exercised.
    let conf =
        prop_oneof![3 => prop::sample::select(vec!["conf1", "conf2", "conf3"]).prop_map(String::from), 1 => text()];
    let st = prop_oneof![3 => plausible_state(), 1 => state(real())];
    let damping = prop_oneof![
        3 => Just(vec![]),
        1 => prop::collection::vec(0.0..0.5f64, 8..=9),
        1 => prop::collection::vec(-0.1..0.5f64, 0..12),
        1 => prop::collection::vec(any_bits(), 0..12)
    ];
    let frame = (any::<u64>(), 0u64..4, st.clone()).prop_map(|(token, seq, state)| Frame { token, seq, state });
    let level = prop_oneof![3 => 0u8..3, 1 => any::<u8>()];
    let initial = prop_oneof![3 => 0u8..2, 1 => any::<u8>()];
    let control = prop_oneof![3 => Just(0u8), 1 => any::<u8>()];
    let hello = (any::<u64>(), conf, level, damping, initial, st, control).prop_map(
        |(nonce, conf, level, damping, initial, state, control)| {
            Body::Hello(Hello { nonce, conf, level, damping, initial, state, control })
        },
    );
    prop_oneof![
        3 => hello,
        1 => frame.clone().prop_map(Body::Step),
        1 => frame.prop_map(Body::Equilibrium),
        1 => any::<u64>().prop_map(|token| Body::Close { token }),
    ]
    .boxed()
}

fn sessions() -> Sessions {
    Sessions::new(DaemonConfig::new(aircraft_dir()))
}

fn peer(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

// ---- properties ----------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(2000))]

    /// decode(encode(m)) == m for every kind, or TooLong when the message cannot fit.
    #[test]
    fn every_message_round_trips(b in body(real())) {
        let d = Datagram::new(b);
        let bytes = wire::encode(&d);
        if bytes.len() <= MAX_DATAGRAM {
            prop_assert_eq!(wire::decode(&bytes), Ok(d));
        } else {
            prop_assert_eq!(wire::decode(&bytes), Err(WireError::TooLong { len: bytes.len() }));
        }
    }

    /// The encoding is canonical, bit for bit, NaN payloads included: what decodes re-encodes
    /// to the same bytes.
    #[test]
    fn decoding_keeps_every_bit(b in body(any_bits())) {
        let bytes = wire::encode(&Datagram::new(b));
        if bytes.len() <= MAX_DATAGRAM {
            let d = wire::decode(&bytes).expect("a valid encoding decodes");
            prop_assert_eq!(wire::encode(&d), bytes);
        }
    }

    /// Arbitrary bytes never panic; they give an error with a code of the spec, or, rarely, a
    /// valid datagram, which then is exactly its bytes.
    #[test]
    fn arbitrary_bytes_decode_to_an_error_or_exactly_themselves(bytes in datagram()) {
        match wire::decode(&bytes) {
            Ok(d) => prop_assert_eq!(&wire::encode(&d), &bytes),
            Err(e) => prop_assert!((1..=3).contains(&e.code().as_u16()), "{e}"),
        }
        let magic_and_version = [b"FLXS".as_slice(), &wire::VERSION.to_le_bytes()].concat();
        if bytes.len() < HEADER_LEN || !bytes.starts_with(&magic_and_version) {
            prop_assert!(wire::decode(&bytes).is_err());
        }
    }

    /// Every strict prefix of a valid datagram is an error, and so is any trailing byte.
    #[test]
    fn cut_or_extended_datagrams_are_errors(
        b in body(any_bits()),
        cut in any::<prop::sample::Index>(),
        extra in any::<u8>()
    ) {
        let mut bytes = wire::encode(&Datagram::new(b));
        prop_assert!(wire::decode(&bytes[..cut.index(bytes.len())]).is_err());
        bytes.push(extra);
        prop_assert!(wire::decode(&bytes).is_err());
    }
}

proptest! {
    #![proptest_config(config(2000))]

    /// Before a session exists the daemon core never panics and never answers with more bytes
    /// than it was sent (no amplification), and what it answers is a reply it may send.
    #[test]
    fn a_fresh_daemon_never_replies_larger_than_the_request(
        bytes in prop_oneof![datagram(), request().prop_map(|b| wire::encode(&Datagram::new(b)))]
    ) {
        let mut s = sessions();
        if let Some(reply) = s.handle(Instant::now(), peer(9), &bytes) {
            prop_assert!(reply.len() <= bytes.len(), "{} bytes answered with {}", bytes.len(), reply.len());
            let d = wire::decode(&reply).expect("the daemon sends valid datagrams");
            prop_assert!(matches!(d.body, Body::Welcome(_) | Body::Closed { .. } | Body::Error(_)), "{:?}", d.body);
        }
    }
}

/// One thing that happens between two good frames of the session under watch.
#[derive(Debug, Clone)]
enum Between {
    /// Any datagram from another peer.
    Noise(Vec<u8>),
    /// A bad or out-of-order frame carrying the watched session's token, from its peer or not.
    Spoiled { seq_offset: i8, state: FlightState, equilibrium: bool, own_peer: bool },
    /// The last good frame again (a resend).
    Repeat,
}

fn between() -> impl Strategy<Value = Between> {
    prop_oneof![
        3 => datagram().prop_map(Between::Noise),
        2 => (-3i8..3, state(any_bits()), any::<bool>(), any::<bool>()).prop_map(spoiled),
        2 => (-3i8..3, physical_state(), any::<bool>(), any::<bool>()).prop_map(spoiled),
        1 => Just(Between::Repeat),
    ]
}

fn spoiled((seq_offset, state, equilibrium, own_peer): (i8, FlightState, bool, bool)) -> Between {
    Between::Spoiled { seq_offset, state, equilibrium, own_peer }
}

/// A state within every physical range, at flow conditions far from the watched session's: were
/// a refused frame to touch the session's discretization cache, it would evict or add entries.
fn physical_state() -> BoxedStrategy<FlightState> {
    (150.0..300.0f64, 0.3..1.2f64, -0.1..0.1f64, -0.1..0.1f64, 1e-3..0.05f64)
        .prop_map(|(v, rho, angle, rate, dt)| FlightState {
            v_m_s: v,
            rho_kg_m3: rho,
            alpha_rad: angle,
            beta_rad: -angle,
            p_rad_s: rate,
            q_rad_s: -rate,
            r_rad_s: rate,
            surfaces_rad: [angle; 8],
            dt_s: dt,
            ..Default::default()
        })
        .boxed()
}

fn local_stepper() -> FlexStepper {
    let m = Arc::new(AircraftModel::load_named(&aircraft_dir(), "conf1").expect("conf1 loads"));
    FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).expect("a stepper")
}

/// Frame k of the watched session: its airspeed steps through 20 values 0.7 % apart, each beyond
/// the cache tolerance of the others and more than a stepper keeps, so that its frames keep
/// adding and evicting cached transitions.
fn cruise(k: u64) -> FlightState {
    let de = 0.02 + 0.01 * ((k as f64) * 0.3).sin();
    FlightState {
        v_m_s: 224.6 * (0.93 + 0.007 * (k % 20) as f64),
        rho_kg_m3: 0.41271,
        alpha_rad: 0.02,
        q_rad_s: 0.001,
        surfaces_rad: [de, de, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dt_s: 1.0 / 120.0,
        ..Default::default()
    }
}

/// The spec's value limits (docs/protocol.md, code 5: every field finite and within its
/// physical range); `dt_s` only counts for a Step.
fn in_range(s: &FlightState, uses_dt: bool) -> bool {
    s.named_fields()
        .iter()
        .zip(FlightState::ranges())
        .all(|((name, v), range)| v.is_finite() && (*name == "dt_s" && !uses_dt || range.check(name, *v).is_ok()))
        && (!uses_dt || s.dt_s > 0.0)
}

proptest! {
    #![proptest_config(config(128))]

    /// A session's frames are exactly those of a local stepper whatever arrives between them:
    /// noise from other peers, bad values, gaps, stale seqs and resends under its own token (from
    /// its peer or another address, which gets no reply larger than its request), and
    /// refused frames at flow conditions far from its own while its own frames keep adding and
    /// evicting cached transitions. An invalid frame (non-finite, out of range, wrong seq)
    /// changes nothing, the cache included.
    #[test]
    fn noise_between_frames_never_disturbs_a_session(noise in prop::collection::vec(between(), 0..60)) {
        let mut s = sessions();
        let now = Instant::now();
        let hello = Hello { nonce: 1, conf: "conf1".into(), level: 2, damping: vec![], initial: 0, state: cruise(0), control: 0 };
        let opened = s.handle(now, peer(1), &wire::encode(&Datagram::new(Body::Hello(hello)))).expect("a Welcome");
        let Body::Welcome(w) = wire::decode(&opened).expect("valid").body else {
            panic!("not a Welcome")
        };
        let mut mine = local_stepper();
        let step = |seq: u64, state: FlightState| {
            wire::encode(&Datagram::new(Body::Step(Frame { token: w.token, seq, state })))
        };
        for (k, between) in noise.iter().enumerate() {
            let k = k as u64;
            let reply = s.handle(now, peer(1), &step(k, cruise(k))).expect("a reply");
            let st = cruise(k);
            let flow = FlowCondition::new(st.v_m_s, st.rho_kg_m3).unwrap();
            let surfaces = Surfaces::from_array(st.surfaces_rad);
            let inputs = RigidInputs::new(st.alpha_rad, 0.0, [0.0, st.q_rad_s, 0.0], surfaces).unwrap();
            let expected = mine.step(flow, &inputs, st.dt_s).expect("a local frame");
            let Body::StepReply(r) = wire::decode(&reply).expect("valid").body else {
                panic!("frame {k}: not a StepReply")
            };
            prop_assert_eq!((r.token, r.seq), (w.token, k));
            prop_assert_eq!(bits(&r.loads), bits(&expected.loads.to_array()));
            prop_assert_eq!(bits(&r.eta), bits(&expected.eta));
            prop_assert_eq!(bits(&r.eta_dot), bits(&expected.eta_dot));
            match between {
                Between::Noise(bytes) => {
                    if let Some(reply) = s.handle(now, peer(2), bytes) {
                        prop_assert!(reply.len() <= bytes.len());
                    }
                }
                Between::Spoiled { seq_offset, state, equilibrium, own_peer } => {
                    let peer_of_spoiled = if *own_peer { 1 } else { 2 };
                    let seq = (k + 1).wrapping_add_signed(i64::from(*seq_offset));
                    // Only what must be refused is sent: from the session's peer, a valid next
                    // frame or a valid Equilibrium would rightly move the session, and seq k is a
                    // resend; from another address, every frame is refused.
                    let refused = if *equilibrium {
                        !in_range(state, false)
                    } else {
                        seq != k && !(seq == k + 1 && in_range(state, true))
                    };
                    let send = !own_peer || refused;
                    if send {
                        let kind = if *equilibrium { Body::Equilibrium } else { Body::Step };
                        let frame = Frame { token: w.token, seq, state: *state };
                        let request = wire::encode(&Datagram::new(kind(frame)));
                        let reply = s.handle(now, peer(peer_of_spoiled), &request).expect("an answer");
                        prop_assert!(matches!(wire::decode(&reply).expect("valid").body, Body::Error(_)));
                        // An address that is not the session's gets no more than it sent.
                        prop_assert!(peer_of_spoiled == 1 || reply.len() <= request.len());
                    }
                }
                Between::Repeat => {
                    prop_assert_eq!(s.handle(now, peer(1), &step(k, cruise(k))), Some(reply));
                    // From elsewhere: refused, no larger than the request, nothing advanced.
                    let request = step(k, cruise(k));
                    let refused = s.handle(now, peer(3), &request).expect("an answer");
                    prop_assert!(refused.len() <= request.len());
                    prop_assert!(matches!(wire::decode(&refused).expect("valid").body, Body::Error(e) if e.code == 14));
                }
            }
        }
    }
}

// ---- golden fixtures -----------------------------------------------------------------------

fn fixtures_dir() -> PathBuf {
    root().join("tests/fixtures/wire")
}

fn fixture_state() -> FlightState {
    FlightState {
        v_m_s: 224.6,
        rho_kg_m3: 0.41271,
        alpha_rad: 0.00828,
        beta_rad: -0.0,
        p_rad_s: 0.015625,
        q_rad_s: -0.001953125,
        r_rad_s: 5e-324,
        alpha_dot_rad_s: 1.0 / 3.0,
        beta_dot_rad_s: -1.0e-300,
        surfaces_rad: [0.0229, 0.0229, 0.001, -0.002, 0.003, -0.004, 0.005, -0.006],
        dt_s: 1.0 / 120.0,
    }
}

/// One message of each kind, with values that catch byte-order, sign and width mistakes:
/// tokens above 2^63, negative zero, a subnormal, a non-ASCII message.
fn fixtures() -> Vec<(&'static str, Body)> {
    let token = 0xFEDC_BA98_7654_3210;
    let frame = Frame { token, seq: 41, state: fixture_state() };
    vec![
        (
            "hello",
            Body::Hello(Hello {
                nonce: 0x0123_4567_89AB_CDEF,
                conf: "conf1".into(),
                level: 2,
                damping: vec![0.02; 8],
                initial: 1,
                state: fixture_state(),
                control: 1,
            }),
        ),
        ("step", Body::Step(frame)),
        ("equilibrium", Body::Equilibrium(Frame { seq: (1 << 63) + 3, ..frame })),
        ("close", Body::Close { token }),
        ("welcome", Body::Welcome(Welcome { nonce: 0x0123_4567_89AB_CDEF, token, n_modes: 8, idle_timeout_s: 60.0 })),
        (
            "step_reply",
            Body::StepReply(StepReply {
                token,
                seq: 41,
                loads: [-52011.75, 12.5, -3.0e6, -21924.463319662333, 0.0],
                loads_next: [-52011.5, 12.25, -2.9e6, -21924.25, -0.0],
                eta: vec![-0.8414, 0.0125, -0.0, 1e-9, -2.5, 3.25, 0.0678, -1.0e-12],
                eta_dot: vec![0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, -0.8],
                commands: vec![0.001, -0.002, 0.0, -0.0, 0.0125, -0.25, 1e-7, 0.349],
            }),
        ),
        ("closed", Body::Closed { token }),
        (
            "error",
            Body::Error(ErrorReply {
                token,
                seq: 42,
                code: 6,
                message: "sequence gap: got seq 42, expected 41 — resend 41".into(),
            }),
        ),
    ]
}

fn check_or_bless(path: &Path, expected: &[u8], bless: bool) {
    if bless {
        std::fs::create_dir_all(path.parent().expect("a folder")).expect("the fixtures folder");
        std::fs::write(path, expected).expect("a fixture written");
        return;
    }
    let found = std::fs::read(path).unwrap_or_else(|e| {
        panic!("{}: {e}; write it with FLEXSIM_BLESS=1 cargo test --release --test wire", path.display())
    });
    assert!(
        found == expected,
        "{} differs from what the code makes: a protocol change? then FLEXSIM_BLESS=1 cargo test --release --test wire \
            and update docs/protocol.md",
        path.display()
    );
}

/// `NAME.bin` is the datagram, `NAME.json` its fields (serde's layout of `Datagram`), for the
/// Python tests (bridge/tests/test_wire_fixtures.py) to encode and decode against.
#[test]
fn the_golden_fixtures_are_what_the_code_encodes() {
    let bless = std::env::var_os("FLEXSIM_BLESS").is_some();
    let all = fixtures();
    assert_eq!(all.len(), 8, "one per message kind");
    for (kind, (name, body)) in all.into_iter().enumerate() {
        let d = Datagram::new(body);
        let bytes = wire::encode(&d);
        assert_eq!(u32::from_le_bytes(bytes[6..10].try_into().unwrap()), kind as u32, "{name}");
        check_or_bless(&fixtures_dir().join(format!("{name}.bin")), &bytes, bless);
        let json = serde_json::to_string_pretty(&d).unwrap() + "\n";
        check_or_bless(&fixtures_dir().join(format!("{name}.json")), json.as_bytes(), bless);
        let read = std::fs::read(fixtures_dir().join(format!("{name}.bin"))).unwrap();
        assert_eq!(wire::encode(&wire::decode(&read).unwrap()), bytes, "{name}");
        assert_eq!(format!("{:?}", wire::decode(&read).unwrap()), format!("{d:?}"), "{name}");
    }
}
