//! The messages of the UDP protocol (`docs/protocol.md`, version 2) and their byte encoding. This
//! is the only module that calls bincode, so the layout the Python bridge reads with `struct` is
//! decided here and nowhere else. The types mirror the wire exactly; turning them into the core's
//! `FlowCondition` and `RigidInputs` (and checking their values) is the daemon's job. Decoding
//! never panics: any byte string either decodes or gives a [`WireError`].

use bincode::Options;
use serde::{Deserialize, Serialize};

use crate::flex::Input;
use crate::flex::ranges::Range;

/// `b"FLXS"` read as a little-endian u32.
pub const MAGIC: u32 = u32::from_le_bytes(*b"FLXS");
pub const VERSION: u16 = 3;
/// The largest datagram either side may send.
pub const MAX_DATAGRAM: usize = 1024;
/// magic u32, version u16, kind u32.
pub const HEADER_LEN: usize = 10;

/// Reals in a [`FlightState`]: nine rates and angles, eight surfaces, the time step. (The spec's
/// "17 reals, 136 bytes" miscounts its own list, which has 18: 144 bytes.)
pub const FLIGHT_STATE_REALS: usize = 18;

/// The rigid state of one frame as JSBSim has it, SI units, in the order of the spec.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FlightState {
    pub v_m_s: f64,
    pub rho_kg_m3: f64,
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub p_rad_s: f64,
    pub q_rad_s: f64,
    pub r_rad_s: f64,
    pub alpha_dot_rad_s: f64,
    pub beta_dot_rad_s: f64,
    /// dei deo dasi daso daai daao drl dru, the paper's signs.
    pub surfaces_rad: [f64; 8],
    /// The time from this frame to the next.
    pub dt_s: f64,
}

impl FlightState {
    /// The state of its values in wire order (as [`Self::named_fields`] lists them).
    pub fn from_values(v: [f64; FLIGHT_STATE_REALS]) -> Self {
        FlightState {
            v_m_s: v[0],
            rho_kg_m3: v[1],
            alpha_rad: v[2],
            beta_rad: v[3],
            p_rad_s: v[4],
            q_rad_s: v[5],
            r_rad_s: v[6],
            alpha_dot_rad_s: v[7],
            beta_dot_rad_s: v[8],
            surfaces_rad: [v[9], v[10], v[11], v[12], v[13], v[14], v[15], v[16]],
            dt_s: v[17],
        }
    }

    /// Every field with its wire name, so that a bad value can be reported by name.
    pub fn named_fields(&self) -> [(&'static str, f64); FLIGHT_STATE_REALS] {
        let s = self.surfaces_rad;
        [
            ("v_m_s", self.v_m_s),
            ("rho_kg_m3", self.rho_kg_m3),
            ("alpha_rad", self.alpha_rad),
            ("beta_rad", self.beta_rad),
            ("p_rad_s", self.p_rad_s),
            ("q_rad_s", self.q_rad_s),
            ("r_rad_s", self.r_rad_s),
            ("alpha_dot_rad_s", self.alpha_dot_rad_s),
            ("beta_dot_rad_s", self.beta_dot_rad_s),
            ("surfaces_rad[0] (dei)", s[0]),
            ("surfaces_rad[1] (deo)", s[1]),
            ("surfaces_rad[2] (dasi)", s[2]),
            ("surfaces_rad[3] (daso)", s[3]),
            ("surfaces_rad[4] (daai)", s[4]),
            ("surfaces_rad[5] (daao)", s[5]),
            ("surfaces_rad[6] (drl)", s[6]),
            ("surfaces_rad[7] (dru)", s[7]),
            ("dt_s", self.dt_s),
        ]
    }

    /// The name of the field that carries a model input (as [`Self::named_fields`] names it).
    pub fn field_of(input: Input) -> &'static str {
        // The wire sends alpha_dot and beta_dot between the rates and the surfaces.
        let i = input.index();
        FlightState::default().named_fields()[if i < 7 { i } else { i + 2 }].0
    }

    /// The physical range of each field, in the order of [`Self::named_fields`].
    pub fn ranges() -> [Range; FLIGHT_STATE_REALS] {
        use crate::flex::ranges::*;
        let s = SURFACE_RAD;
        [
            SPEED_M_S,
            DENSITY_KG_M3,
            FLOW_ANGLE_RAD,
            FLOW_ANGLE_RAD,
            BODY_RATE_RAD_S,
            BODY_RATE_RAD_S,
            BODY_RATE_RAD_S,
            FLOW_ANGLE_RATE_RAD_S,
            FLOW_ANGLE_RATE_RAD_S,
            s,
            s,
            s,
            s,
            s,
            s,
            s,
            s,
            DT_S,
        ]
    }
}

/// Kind 0: opens a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    pub nonce: u64,
    pub conf: String,
    /// 0 rigid, 1 quasi-static, 2 dynamic.
    pub level: u8,
    /// Empty for the paper's stable set, else one zeta per mode.
    pub damping: Vec<f64>,
    /// 0 zero flexible state, 1 the static equilibrium of `state`.
    pub initial: u8,
    pub state: FlightState,
    /// 0 no control law, 1 the daemon's (`serve --control LAW.json`): its commands come back in
    /// every StepReply.
    pub control: u8,
}

/// Kinds 1 (Step) and 2 (Equilibrium): one frame of a session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub token: u64,
    pub seq: u64,
    pub state: FlightState,
}

/// Kind 4: the session is open.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    pub nonce: u64,
    pub token: u64,
    pub n_modes: u32,
    pub idle_timeout_s: f64,
}

/// Kind 5: the answer to a Step or an Equilibrium.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepReply {
    pub token: u64,
    pub seq: u64,
    /// dL, dY (N, wind axes), dRoll, dM, dN (N m, body axes), at the frame's own time t_k.
    pub loads: [f64; 5],
    /// The loads to apply over the coming frame: those predicted for t_(k+1), where the client's
    /// next force evaluation happens (JSBSim's, at the end of its next step).
    pub loads_next: [f64; 5],
    pub eta: Vec<f64>,
    pub eta_dot: Vec<f64>,
    /// The control law's command of each surface (rad, the paper's sign, dei deo dasi daso daai
    /// daao drl dru), for fcs/<s>-cmd-rad; empty in a session without a law.
    pub commands: Vec<f64>,
}

/// Kind 7: what was wrong and how to fix it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorReply {
    pub token: u64,
    pub seq: u64,
    pub code: u16,
    pub message: String,
}

/// Every message; the variant order is the `kind` number on the wire, so never reorder it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Body {
    Hello(Hello),
    Step(Frame),
    Equilibrium(Frame),
    Close { token: u64 },
    Welcome(Welcome),
    StepReply(StepReply),
    Closed { token: u64 },
    Error(ErrorReply),
}

/// One datagram: the header fields and the message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Datagram {
    pub magic: u32,
    pub version: u16,
    pub body: Body,
}

impl Datagram {
    /// A datagram of this protocol version carrying `body`.
    pub fn new(body: Body) -> Self {
        Datagram { magic: MAGIC, version: VERSION, body }
    }
}

/// The error codes of the spec.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum ErrorCode {
    Malformed = 1,
    BadMagic = 2,
    BadVersion = 3,
    UnknownToken = 4,
    BadValue = 5,
    SequenceGap = 6,
    UnknownConfiguration = 7,
    BadDamping = 8,
    SessionLimit = 9,
    NotAccepted = 10,
    Internal = 11,
    /// The session's flexible state would overflow (a damping set that flutters): the frame is
    /// refused, nothing advances, an Equilibrium restarts the session.
    Diverged = 12,
    /// The session spent its compute budget (new state transitions, frames refused after
    /// computing; `fair::Budget`): this frame would cost more, so it is refused before anything is
    /// computed and nothing advances; the message says when to resend.
    OverBudget = 13,
    /// A frame with a valid token from an address that is not the session's: refused, with a
    /// reply no larger than the request; a client that moved resends its Hello from the new
    /// address to move the session there.
    NotThePeer = 14,
    /// A Hello whose level or initial flag is none of the values the spec lists.
    BadOption = 15,
}

impl ErrorCode {
    pub fn as_u16(self) -> u16 {
        self as u16
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("datagram of {len} bytes is shorter than the {HEADER_LEN}-byte header (magic, version, kind)")]
    TooShort { len: usize },
    #[error("datagram is longer than the {MAX_DATAGRAM} bytes allowed ({len} read)")]
    TooLong { len: usize },
    #[error("wrong magic {found:#010x}: a flexsim datagram starts with b\"FLXS\" ({MAGIC:#010x})")]
    BadMagic { found: u32 },
    #[error("protocol version {found} is not supported: this daemon speaks version {VERSION}")]
    BadVersion { found: u16 },
    #[error("malformed datagram: {0}; see docs/protocol.md for the layout")]
    Malformed(String),
}

impl WireError {
    /// The code an Error reply carries for this failure.
    pub fn code(&self) -> ErrorCode {
        match self {
            WireError::BadMagic { .. } => ErrorCode::BadMagic,
            WireError::BadVersion { .. } => ErrorCode::BadVersion,
            _ => ErrorCode::Malformed,
        }
    }
}

fn options() -> impl Options {
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
        .reject_trailing_bytes()
        .with_limit(MAX_DATAGRAM as u64)
}

/// The bytes of a datagram. A datagram larger than [`MAX_DATAGRAM`] (only possible with a long
/// string or damping list) comes out whole, so that tests can send one; [`decode`] rejects it.
pub fn encode(datagram: &Datagram) -> Vec<u8> {
    // Room for any datagram a peer accepts, so that writing one never grows the buffer (a Step
    // reply of 9 modes is past 256 bytes: growing it was a tenth of the daemon's work a frame).
    let mut out = Vec::with_capacity(MAX_DATAGRAM);
    // Without the size limit (it guards decoding), writing these plain types into a Vec cannot
    // fail; were it ever to, the empty datagram sent would be refused by any peer as malformed.
    let unlimited = bincode::DefaultOptions::new().with_fixint_encoding().with_little_endian();
    match unlimited.serialize_into(&mut out, datagram) {
        Ok(()) => out,
        Err(_) => Vec::new(),
    }
}

/// The datagram in `bytes`. Magic and version are read from the raw bytes first, so that a
/// foreign or newer sender is told so rather than that its datagram is malformed.
pub fn decode(bytes: &[u8]) -> Result<Datagram, WireError> {
    let len = bytes.len();
    if len > MAX_DATAGRAM {
        return Err(WireError::TooLong { len });
    }
    let short = WireError::TooShort { len };
    let magic = bytes.get(0..4).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes).ok_or(short.clone())?;
    if magic != MAGIC {
        return Err(WireError::BadMagic { found: magic });
    }
    let version = bytes.get(4..6).and_then(|b| b.try_into().ok()).map(u16::from_le_bytes).ok_or(short)?;
    if version != VERSION {
        return Err(WireError::BadVersion { found: version });
    }
    if len < HEADER_LEN {
        return Err(WireError::TooShort { len });
    }
    options().deserialize(bytes).map_err(|e| WireError::Malformed(e.to_string()))
}

/// An Error datagram no longer than `max_len` bytes, its message cut (at a character boundary)
/// to fit; `None` when even an empty message does not fit (the no-amplification rule).
pub fn encode_error(token: u64, seq: u64, code: ErrorCode, message: &str, max_len: usize) -> Option<Vec<u8>> {
    let bare =
        |m: String| encode(&Datagram::new(Body::Error(ErrorReply { token, seq, code: code.as_u16(), message: m })));
    let overhead = bare(String::new()).len();
    let room = max_len.min(MAX_DATAGRAM).checked_sub(overhead)?;
    let mut cut = message.len().min(room);
    while !message.is_char_boundary(cut) {
        cut -= 1;
    }
    Some(bare(message[..cut].to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> FlightState {
        FlightState {
            v_m_s: 224.6,
            rho_kg_m3: 0.41271,
            alpha_rad: 0.02,
            beta_rad: -0.001,
            p_rad_s: 0.1,
            q_rad_s: 0.2,
            r_rad_s: 0.3,
            alpha_dot_rad_s: 0.4,
            beta_dot_rad_s: 0.5,
            surfaces_rad: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
            dt_s: 1.0 / 120.0,
        }
    }

    fn every_kind() -> Vec<Body> {
        let frame = Frame { token: 0xDEAD_BEEF_0123_4567, seq: 42, state: state() };
        vec![
            Body::Hello(Hello {
                nonce: 7,
                conf: "conf1".into(),
                level: 2,
                damping: vec![0.01, 0.02],
                initial: 1,
                state: state(),
                control: 0,
            }),
            Body::Step(frame),
            Body::Equilibrium(frame),
            Body::Close { token: 9 },
            Body::Welcome(Welcome { nonce: 7, token: 9, n_modes: 8, idle_timeout_s: 60.0 }),
            Body::StepReply(StepReply {
                token: 9,
                seq: 3,
                loads: [1.0, -2.0, 3.5, -4.25, 5e6],
                loads_next: [1.5, -2.5, 3.0, -4.0, 4e6],
                eta: vec![0.1; 8],
                eta_dot: vec![-0.2; 8],
                commands: vec![],
            }),
            Body::Closed { token: 9 },
            Body::Error(ErrorReply { token: 9, seq: 3, code: 6, message: "sequence gap: expected seq 4".into() }),
        ]
    }

    /// What Python's `struct.pack('<IHI', ...)` gives for the header.
    fn header(kind: u32) -> Vec<u8> {
        let mut b = b"FLXS".to_vec();
        b.extend(VERSION.to_le_bytes());
        b.extend(kind.to_le_bytes());
        b
    }

    fn reals(b: &mut Vec<u8>, values: &[f64]) {
        for v in values {
            b.extend(v.to_le_bytes());
        }
    }

    fn state_bytes(b: &mut Vec<u8>) {
        let s = state();
        reals(
            b,
            &[
                s.v_m_s,
                s.rho_kg_m3,
                s.alpha_rad,
                s.beta_rad,
                s.p_rad_s,
                s.q_rad_s,
                s.r_rad_s,
                s.alpha_dot_rad_s,
                s.beta_dot_rad_s,
            ],
        );
        reals(b, &s.surfaces_rad);
        reals(b, &[s.dt_s]);
    }

    #[test]
    fn every_kind_round_trips_with_its_kind_number() {
        for (kind, body) in every_kind().into_iter().enumerate() {
            let d = Datagram::new(body);
            let bytes = encode(&d);
            assert_eq!(&bytes[..HEADER_LEN], &header(kind as u32)[..], "kind {kind}");
            assert_eq!(decode(&bytes), Ok(d));
        }
    }

    #[test]
    fn a_step_has_the_documented_layout() {
        let d = Datagram::new(Body::Step(Frame { token: 0xDEAD_BEEF_0123_4567, seq: 42, state: state() }));
        let mut expected = header(1);
        expected.extend(0xDEAD_BEEF_0123_4567u64.to_le_bytes());
        expected.extend(42u64.to_le_bytes());
        state_bytes(&mut expected);
        assert_eq!(expected.len(), HEADER_LEN + 16 + 8 * FLIGHT_STATE_REALS);
        assert_eq!(encode(&d), expected);
    }

    #[test]
    fn a_step_reply_has_the_documented_layout() {
        let d = Datagram::new(Body::StepReply(StepReply {
            token: 3,
            seq: 4,
            loads: [1.0, 2.0, 3.0, 4.0, 5.0],
            loads_next: [6.0, 7.0, 8.0, 9.0, 10.0],
            eta: vec![0.5],
            eta_dot: vec![-0.5, 0.25],
            commands: vec![0.125],
        }));
        let mut expected = header(5);
        expected.extend(3u64.to_le_bytes());
        expected.extend(4u64.to_le_bytes());
        for v in 1..=10 {
            expected.extend(f64::from(v).to_le_bytes());
        }
        expected.extend(1u64.to_le_bytes());
        reals(&mut expected, &[0.5]);
        expected.extend(2u64.to_le_bytes());
        reals(&mut expected, &[-0.5, 0.25]);
        expected.extend(1u64.to_le_bytes());
        reals(&mut expected, &[0.125]);
        assert_eq!(encode(&d), expected);
    }

    #[test]
    fn a_hello_has_the_documented_layout() {
        let d = Datagram::new(Body::Hello(Hello {
            nonce: 7,
            conf: "conf1".into(),
            level: 2,
            damping: vec![0.01, 0.02],
            initial: 1,
            state: state(),
            control: 1,
        }));
        let mut expected = header(0);
        expected.extend(7u64.to_le_bytes());
        expected.extend(5u64.to_le_bytes());
        expected.extend(b"conf1");
        expected.push(2);
        expected.extend(2u64.to_le_bytes());
        reals(&mut expected, &[0.01, 0.02]);
        expected.push(1);
        state_bytes(&mut expected);
        expected.push(1);
        assert_eq!(encode(&d), expected);
    }

    #[test]
    fn the_header_is_checked_before_the_body() {
        let mut bytes = encode(&Datagram::new(Body::Close { token: 1 }));
        bytes[0] = b'X';
        assert!(matches!(decode(&bytes), Err(WireError::BadMagic { .. })));
        assert!(matches!(decode(b"XY"), Err(WireError::TooShort { len: 2 })));
        assert_eq!(decode(b"FLXS"), Err(WireError::TooShort { len: 4 }));
        // Version 1 replied with the loads of the frame's start only: a client of it would
        // apply them a frame late.
        assert_eq!(decode(b"FLXS\x01\x00"), Err(WireError::BadVersion { found: 1 }));
        // Version 2 had no control law: its Hello and StepReply are a field shorter.
        assert_eq!(decode(b"FLXS\x02\x00"), Err(WireError::BadVersion { found: 2 }));
        assert_eq!(decode(b"FLXS\x03\x00\x03"), Err(WireError::TooShort { len: 7 }));
        assert_eq!(decode(&[]), Err(WireError::TooShort { len: 0 }));
        assert_eq!(WireError::BadVersion { found: 1 }.code(), ErrorCode::BadVersion);
    }

    #[test]
    fn truncated_oversized_and_trailing_datagrams_are_errors() {
        for body in every_kind() {
            let bytes = encode(&Datagram::new(body));
            for n in 0..bytes.len() {
                assert!(decode(&bytes[..n]).is_err(), "{n} of {} bytes", bytes.len());
            }
            let mut longer = bytes.clone();
            longer.push(0);
            assert_eq!(decode(&longer).map_err(|e| e.code()), Err(ErrorCode::Malformed));
        }
        let huge = Datagram::new(Body::Hello(Hello {
            nonce: 1,
            conf: "c".repeat(2000),
            level: 0,
            damping: vec![],
            initial: 0,
            state: state(),
            control: 0,
        }));
        let bytes = encode(&huge);
        assert!(bytes.len() > MAX_DATAGRAM);
        assert_eq!(decode(&bytes), Err(WireError::TooLong { len: bytes.len() }));
        let mut unknown_kind = header(8);
        unknown_kind.extend(0u64.to_le_bytes());
        assert!(matches!(decode(&unknown_kind), Err(WireError::Malformed(_))));
    }

    #[test]
    fn random_bytes_never_panic() {
        // xorshift64*: deterministic, so a failure is reproducible.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            x.wrapping_mul(0x2545_F491_4F6C_DD1D)
        };
        let valid: Vec<Vec<u8>> = every_kind().into_iter().map(|b| encode(&Datagram::new(b))).collect();
        for i in 0..20_000 {
            let r = next();
            let mut bytes = if i % 2 == 0 {
                (0..(r % 1100) as usize).map(|_| next() as u8).collect::<Vec<u8>>()
            } else {
                valid[(r % valid.len() as u64) as usize].clone()
            };
            // Keep a valid header on some so that the body decoder is exercised too.
            if i % 2 == 0 && bytes.len() >= HEADER_LEN && r % 3 == 0 {
                bytes[..HEADER_LEN].copy_from_slice(&header((next() % 9) as u32));
            }
            if i % 2 == 1 && !bytes.is_empty() {
                let at = (next() % bytes.len() as u64) as usize;
                bytes[at] = next() as u8;
            }
            let _ = decode(&bytes);
        }
    }

    #[test]
    fn error_replies_are_cut_to_fit() {
        let full = encode_error(1, 2, ErrorCode::BadValue, "state.v_m_s = -1 must be > 0", 1024).unwrap();
        let overhead = HEADER_LEN + 8 + 8 + 2 + 8;
        assert_eq!(full.len(), overhead + 28);
        let cut = encode_error(1, 2, ErrorCode::BadValue, "ééé", overhead + 3).unwrap();
        let Ok(Datagram { body: Body::Error(e), .. }) = decode(&cut) else { panic!("not an Error") };
        assert_eq!(e.message, "é");
        assert_eq!(encode_error(1, 2, ErrorCode::Malformed, "x", overhead - 1), None);
        assert!(encode_error(0, 0, ErrorCode::Malformed, &"x".repeat(5000), usize::MAX).unwrap().len() <= MAX_DATAGRAM);
    }

    #[test]
    fn named_fields_follow_the_wire_order() {
        let f = state().named_fields();
        assert_eq!(f[0], ("v_m_s", 224.6));
        assert_eq!(f[9].1, 1.0);
        assert_eq!(f[17], ("dt_s", 1.0 / 120.0));
        assert_eq!(FlightState::field_of(Input::Speed), "v_m_s");
        assert_eq!(FlightState::field_of(Input::R), "r_rad_s");
        assert_eq!(FlightState::field_of(Input::Surface(0)), "surfaces_rad[0] (dei)");
        assert_eq!(FlightState::field_of(Input::Surface(7)), "surfaces_rad[7] (dru)");
    }
}
