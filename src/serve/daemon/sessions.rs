//! [`Sessions`]: every session of the daemon and the rules of the protocol (docs/protocol.md):
//! exactly-once frames, Equilibria in order, a session served at its own address, error codes, no
//! amplification, idle expiry, the compute budget and a rate-limited log. Synchronous and
//! sans-IO: a datagram and the time in, a reply out.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use tracing::{info, warn};

use super::DaemonConfig;
use crate::control::law::{Law, LawState, Reading, run_frame};
use crate::flex::{
    FlexError, FlexStepper, FlowCondition, FrameOutput, InputOutOfRange, Level, RigidInputs, Surfaces, check_damping,
    ranges,
};
use crate::model::{AircraftModel, ModelError, SURFACES};
use crate::serve::fair::{Budget, Kind};
use crate::serve::ratelimit::{WARN_INTERVAL, Warnings};
use crate::serve::wire::{
    self, Body, Datagram, ErrorCode, FlightState, Frame, Hello, MAX_DATAGRAM, StepReply, Welcome,
};

/// How far an Equilibrium's seq may move past the last one: a seq near 2^64 would make every
/// later Equilibrium stale and the session impossible to restart.
const MAX_EQUILIBRIUM_JUMP: u64 = 1 << 32;
/// How many times a session may move to another address (a resent Hello from there): enough for a
/// client whose NAT rebinds now and then, and a bound on the addresses a session remembers.
const MAX_MOVES: usize = 8;
/// Echoed configuration names are cut to this many characters in messages.
const MAX_ECHO_CHARS: usize = 40;

/// One client's flexible aircraft and where its frames are.
struct Session {
    peer: SocketAddr,
    conf: String,
    level: Level,
    stepper: FlexStepper,
    /// The Hello and its Welcome, to answer a resent Hello (a lost Welcome, or a client that
    /// moved) with the same session.
    hello: Vec<u8>,
    welcome: Vec<u8>,
    /// The addresses the session was at before `peer`, oldest first: a Hello from one of them is a
    /// late duplicate and moves nothing.
    left: Vec<SocketAddr>,
    next_seq: u64,
    last_reply: Option<(u64, Vec<u8>)>,
    /// The last Equilibrium's seq and reply. Equilibrium seqs increase, so that a duplicate
    /// delayed on the network cannot put back the equilibrium of an older state once the client
    /// has moved on: the same seq gets this reply, an older one an error, and neither changes state.
    last_equilibrium: Option<(u64, Vec<u8>)>,
    last_active: Instant,
    /// What its expensive frames may still cost (one session must not starve the others).
    budget: Budget,
    /// The control law it runs, if its Hello asked for the daemon's.
    law: Option<(Arc<Law>, LawState)>,
}

/// Why a request gets an Error reply. `in_session` marks requests with a valid token: only those
/// may get a reply larger than themselves.
#[derive(Debug)]
struct Fault {
    token: u64,
    seq: u64,
    code: ErrorCode,
    message: String,
    in_session: bool,
    /// Logged and counted, but not answered (a refusal for the budget within the interval of one
    /// that was).
    unanswered: bool,
}

impl Fault {
    fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Fault { token: 0, seq: 0, code, message: message.into(), in_session: false, unanswered: false }
    }

    fn about(self, token: u64, seq: u64) -> Self {
        Fault { token, seq, ..self }
    }

    fn in_session(self) -> Self {
        Fault { in_session: true, ..self }
    }
}

/// Every open session, the loaded models, and the warning rate limiter.
pub struct Sessions {
    config: DaemonConfig,
    sessions: HashMap<u64, Session>,
    models: HashMap<String, Arc<AircraftModel>>,
    warnings: Warnings,
}

impl Sessions {
    pub fn new(config: DaemonConfig) -> Self {
        Sessions { config, sessions: HashMap::new(), models: HashMap::new(), warnings: Warnings::default() }
    }

    pub fn len(&self) -> usize {
        self.sessions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sessions.is_empty()
    }

    /// The reply to one datagram from `from` received at `now`, if any.
    pub fn handle(&mut self, now: Instant, from: SocketAddr, datagram: &[u8]) -> Option<Vec<u8>> {
        let answer = match wire::decode(datagram) {
            Ok(d) => self.dispatch(now, from, d.body, datagram),
            Err(e) => Err(Fault::new(e.code(), e.to_string())),
        };
        match answer {
            Ok(reply) => Some(reply),
            Err(fault) => {
                self.warnings.warn(now, from, &fault);
                if fault.unanswered {
                    return None;
                }
                let budget = if fault.in_session { MAX_DATAGRAM } else { datagram.len() };
                wire::encode_error(fault.token, fault.seq, fault.code, &fault.message, budget)
            }
        }
    }

    /// Whether a line of the receive loop's own (no peer's) may be logged at `now`, within the
    /// budget every line shares; if not, it is counted in the summary.
    pub fn admit_line(&mut self, now: Instant) -> bool {
        self.warnings.admit_any(now)
    }

    /// Closes the sessions idle for the timeout or longer; returns how many.
    pub fn expire(&mut self, now: Instant) -> usize {
        let timeout = self.config.idle_timeout;
        let idle: Vec<u64> = self
            .sessions
            .iter()
            .filter(|(_, s)| now.saturating_duration_since(s.last_active) >= timeout)
            .map(|(t, _)| *t)
            .collect();
        for token in &idle {
            self.end(now, *token, "idle timeout");
        }
        self.warnings.prune(now);
        idle.len()
    }

    /// Closes every session and logs the warnings still held back.
    pub fn close_all(&mut self, reason: &str) {
        let now = Instant::now();
        let tokens: Vec<u64> = self.sessions.keys().copied().collect();
        for token in tokens {
            self.end(now, token, reason);
        }
        self.warnings.prune(now + WARN_INTERVAL);
    }

    fn dispatch(&mut self, now: Instant, from: SocketAddr, body: Body, raw: &[u8]) -> Result<Vec<u8>, Fault> {
        match body {
            Body::Hello(hello) => self.open(now, from, hello, raw),
            Body::Step(frame) => self.step(now, from, frame),
            Body::Equilibrium(frame) => self.equilibrium(now, from, frame),
            Body::Close { token } => Ok(self.close(now, token)),
            other => Err(Fault::new(
                ErrorCode::NotAccepted,
                format!("{} is a reply; send Hello, Step, Equilibrium or Close", kind_name(&other)),
            )),
        }
    }

    fn open(&mut self, now: Instant, from: SocketAddr, hello: Hello, raw: &[u8]) -> Result<Vec<u8>, Fault> {
        if let Some(welcome) = self.resent_hello(now, from, raw) {
            return welcome;
        }
        if self.sessions.len() >= self.config.max_sessions {
            self.expire(now);
        }
        if self.sessions.len() >= self.config.max_sessions {
            let n = self.config.max_sessions;
            return Err(Fault::new(
                ErrorCode::SessionLimit,
                format!("all {n} sessions in use: Close one, or raise --max-sessions"),
            ));
        }
        let level = level_of(hello.level)?;
        let (flow, inputs) = checked_state(&hello.state, false)?;
        let model = self.model(&hello.conf)?;
        let zeta = if hello.damping.is_empty() { model.damping_stable.clone() } else { hello.damping };
        check_damping(&model, &zeta).map_err(flex_fault)?;
        let mut stepper =
            FlexStepper::new(model.clone(), zeta, level).map_err(flex_fault)?.with_cache_tolerance(self.config.cache);
        match hello.initial {
            0 => {}
            1 => stepper.set_equilibrium(flow, &inputs).map_err(flex_fault)?,
            other => {
                return Err(Fault::new(
                    ErrorCode::BadOption,
                    format!("initial {other} is not 0 (zero) or 1 (static equilibrium)"),
                ));
            }
        }
        let law = match hello.control {
            0 => None,
            1 => Some(self.session_law(&model, level)?),
            other => {
                return Err(Fault::new(
                    ErrorCode::BadOption,
                    format!("control {other} is not 0 (no law) or 1 (the daemon's --control law)"),
                ));
            }
        };
        let token = self.new_token()?;
        let welcome = Welcome {
            nonce: hello.nonce,
            token,
            n_modes: model.n_modes() as u32,
            idle_timeout_s: self.config.idle_timeout.as_secs_f64(),
        };
        let welcome = wire::encode(&Datagram::new(Body::Welcome(welcome)));
        if self.warnings.admit_any(now) {
            let sessions = self.sessions.len() + 1;
            let token = format_args!("{token:016x}");
            info!(%token, peer = %from, conf = %model.name, level = level.name(), sessions, "session opened");
        }
        let session = Session {
            peer: from,
            conf: model.name.clone(),
            level,
            stepper,
            hello: raw.to_vec(),
            welcome: welcome.clone(),
            left: Vec::new(),
            next_seq: 0,
            last_reply: None,
            last_equilibrium: None,
            last_active: now,
            budget: Budget::new(now),
            law,
        };
        self.sessions.insert(token, session);
        Ok(welcome)
    }

    /// The Welcome already sent for this very Hello: a resend (a lost Welcome), a duplicate the
    /// network delivered late, or the client asking to move its session to the Hello's source;
    /// none opens a session. A client opening another session sends another nonce, hence another
    /// Hello. The session moves to a new address, never back to one it has left (a duplicate
    /// delayed past a move comes from there), and at most MAX_MOVES times.
    fn resent_hello(&mut self, now: Instant, from: SocketAddr, raw: &[u8]) -> Option<Result<Vec<u8>, Fault>> {
        let (token, s) = self.sessions.iter_mut().find(|(_, s)| s.hello == raw)?;
        s.last_active = now;
        if s.peer != from && !s.left.contains(&from) {
            if s.left.len() >= MAX_MOVES {
                return Some(Err(Fault::new(
                    ErrorCode::NotThePeer,
                    format!("this session moved {MAX_MOVES} times already: open a new one (another nonce)"),
                )));
            }
            s.left.push(std::mem::replace(&mut s.peer, from));
            if self.warnings.admit_any(now) {
                let (token, left) = (format_args!("{token:016x}"), s.left[s.left.len() - 1]);
                info!(%token, peer = %from, %left, "session moved");
            }
        }
        Some(Ok(s.welcome.clone()))
    }

    fn step(&mut self, now: Instant, from: SocketAddr, frame: Frame) -> Result<Vec<u8>, Fault> {
        let budgeted = self.config.compute_budget;
        let echo = |f: Fault| f.about(frame.token, frame.seq).in_session();
        let session = self.session(now, from, frame.token, frame.seq)?;
        if let Some((seq, reply)) = &session.last_reply
            && *seq == frame.seq
        {
            return Ok(reply.clone());
        }
        if frame.seq != session.next_seq {
            return Err(echo(Fault::new(ErrorCode::SequenceGap, gap_message(frame.seq, session.next_seq))));
        }
        let (flow, inputs) = checked_state(&frame.state, true).map_err(echo)?;
        // Known before the frame runs: once the budget is spent, it is refused having computed nothing.
        if budgeted {
            session
                .budget
                .admit(now, Kind::Step, frame.seq, session.stepper.would_discretize(flow, None))
                .map_err(|e| echo(over_budget(e)))?;
        }
        if let Some((law, _)) = &session.law {
            law.check_dt(frame.state.dt_s).map_err(|e| echo(Fault::new(ErrorCode::BadValue, e.to_string())))?;
        }
        let before = session.stepper.discretizations();
        let law = session.law.as_mut().map(|(law, state)| (&**law, state));
        let out = run_frame(law, rigid_reading(&frame.state), |accept| {
            session.stepper.step_accepting(flow, &inputs, frame.state.dt_s, accept)
        });
        if budgeted {
            session.budget.settle(now, Kind::Step, frame.seq, session.stepper.discretizations() > before, out.is_err());
        }
        let (out, commands) = out.map_err(|e| echo(flex_fault(e)))?;
        let commands = commands.map(|c| c.to_vec()).unwrap_or_default();
        let reply = step_reply(frame.token, frame.seq, out, commands);
        session.last_reply = Some((frame.seq, reply.clone()));
        session.next_seq += 1;
        Ok(reply)
    }

    fn equilibrium(&mut self, now: Instant, from: SocketAddr, frame: Frame) -> Result<Vec<u8>, Fault> {
        let budgeted = self.config.compute_budget;
        let echo = |f: Fault| f.about(frame.token, frame.seq).in_session();
        let session = self.session(now, from, frame.token, frame.seq)?;
        if let Some((last, reply)) = &session.last_equilibrium {
            if frame.seq == *last {
                return Ok(reply.clone());
            }
            if frame.seq < *last {
                return Err(echo(Fault::new(
                    ErrorCode::SequenceGap,
                    format!(
                        "stale Equilibrium: seq {} is older than the last one, {last}; Equilibrium seqs must increase",
                        frame.seq
                    ),
                )));
            }
            if frame.seq - last > MAX_EQUILIBRIUM_JUMP {
                return Err(echo(Fault::new(
                    ErrorCode::SequenceGap,
                    format!(
                        "Equilibrium seq {} is more than 2^32 past the last one, {last}: count up from it (a client \
                            that lost count opens a new session)",
                        frame.seq
                    ),
                )));
            }
        } else if frame.seq > u64::MAX - MAX_EQUILIBRIUM_JUMP {
            return Err(echo(Fault::new(
                ErrorCode::SequenceGap,
                format!(
                    "Equilibrium seq {} leaves no room for the next ones: start below 2^64 - 2^32 (the bridge starts \
                        at 2^63)",
                    frame.seq
                ),
            )));
        }
        let (flow, inputs) = checked_state(&frame.state, false).map_err(echo)?;
        // An equilibrium computes no transition; only a refused one is charged.
        if budgeted {
            session.budget.admit(now, Kind::Equilibrium, frame.seq, false).map_err(|e| echo(over_budget(e)))?;
        }
        let out = session.stepper.equilibrium(flow, &inputs);
        if budgeted {
            session.budget.settle(now, Kind::Equilibrium, frame.seq, false, out.is_err());
        }
        let out = out.map_err(|e| echo(flex_fault(e)))?;
        // At an equilibrium the law is at rest, and this is the trim it holds.
        let commands = match &mut session.law {
            Some((law, state)) => {
                let reading = Reading { rigid: rigid_reading(&frame.state), eta: &out.eta, eta_dot: &out.eta_dot };
                *state = LawState::at_trim(law, &reading);
                vec![0.0; SURFACES.len()]
            }
            None => Vec::new(),
        };
        let reply = step_reply(frame.token, frame.seq, out, commands);
        session.last_equilibrium = Some((frame.seq, reply.clone()));
        Ok(reply)
    }

    /// Closed whether or not the token was open: a client resending a Close whose Closed was lost
    /// learns the same thing, and the reply is no larger than the request.
    fn close(&mut self, now: Instant, token: u64) -> Vec<u8> {
        let idle = self
            .sessions
            .get(&token)
            .is_some_and(|s| now.saturating_duration_since(s.last_active) >= self.config.idle_timeout);
        self.end(now, token, if idle { "idle timeout" } else { "closed by client" });
        wire::encode(&Datagram::new(Body::Closed { token }))
    }

    /// The live session of `token`, marked active; an expired one is closed first. Only its peer
    /// is served: a reply to another address, which has not shown that it is the client's (a
    /// source address can be forged off loopback), is no larger than the request.
    fn session(&mut self, now: Instant, from: SocketAddr, token: u64, seq: u64) -> Result<&mut Session, Fault> {
        let timeout = self.config.idle_timeout;
        if self.sessions.get(&token).is_some_and(|s| now.saturating_duration_since(s.last_active) >= timeout) {
            self.end(now, token, "idle timeout");
        }
        match self.sessions.get_mut(&token) {
            Some(s) if s.peer != from => Err(Fault::new(
                ErrorCode::NotThePeer,
                "frames of this session come from another address: to move it here, resend its Hello from here",
            )
            .about(token, seq)),
            Some(s) => {
                s.last_active = now;
                Ok(s)
            }
            None => Err(Fault::new(
                ErrorCode::UnknownToken,
                format!("unknown or expired session token {token:#x}: send a Hello to open a session"),
            )
            .about(token, seq)),
        }
    }

    fn end(&mut self, now: Instant, token: u64, reason: &str) {
        if let Some(s) = self.sessions.remove(&token)
            && self.warnings.admit_any(now)
        {
            let token = format_args!("{token:016x}");
            let (peer, level, frames) = (s.peer, s.level.name(), s.next_seq);
            info!(%token, %peer, conf = %s.conf, level, frames, reason, "session closed");
        }
    }

    fn model(&mut self, conf: &str) -> Result<Arc<AircraftModel>, Fault> {
        if let Some(m) = self.models.get(conf) {
            return Ok(m.clone());
        }
        let model = AircraftModel::load_named(&self.config.aircraft_dir, conf).map_err(model_fault)?;
        let model = Arc::new(model);
        self.models.insert(conf.to_string(), model.clone());
        Ok(model)
    }

    /// The daemon's law for a session of `model` at `level` that asks for it.
    fn session_law(&self, model: &AircraftModel, level: Level) -> Result<(Arc<Law>, LawState), Fault> {
        let refuse = |m: String| Fault::new(ErrorCode::BadOption, m);
        let Some(law) = &self.config.control else {
            return Err(refuse("this daemon runs no control law: start it with --control LAW.json".into()));
        };
        law.check_session(&model.name, model.n_modes(), level)
            .map_err(|e| refuse(format!("the daemon's control law (--control): {e}")))?;
        Ok((law.clone(), LawState::new(law)))
    }

    fn new_token(&self) -> Result<u64, Fault> {
        loop {
            let token = getrandom::u64()
                .map_err(|e| Fault::new(ErrorCode::Internal, format!("no random session token: {e}")))?;
            if token != 0 && !self.sessions.contains_key(&token) {
                return Ok(token);
            }
        }
    }
}

fn kind_name(body: &Body) -> &'static str {
    match body {
        Body::Hello(_) => "Hello",
        Body::Step(_) => "Step",
        Body::Equilibrium(_) => "Equilibrium",
        Body::Close { .. } => "Close",
        Body::Welcome(_) => "Welcome",
        Body::StepReply(_) => "StepReply",
        Body::Closed { .. } => "Closed",
        Body::Error(_) => "Error",
    }
}

fn level_of(level: u8) -> Result<Level, Fault> {
    match level {
        0 => Ok(Level::Rigid),
        1 => Ok(Level::QuasiStatic),
        2 => Ok(Level::Dynamic),
        other => Err(Fault::new(
            ErrorCode::BadOption,
            format!("level {other} is not 0 (rigid), 1 (quasi-static) or 2 (dynamic)"),
        )),
    }
}

fn gap_message(got: u64, expected: u64) -> String {
    match expected.checked_sub(1) {
        Some(last) => format!("sequence gap: got seq {got}, expected {expected} (or {last} to repeat the last frame)"),
        None => format!("sequence gap: got seq {got}, expected {expected} (the first frame of a session)"),
    }
}

/// The wire state as the core's types, after the spec's value checks: every field finite and
/// within its physical range (docs/protocol.md). The core's constructors check what they hold;
/// this checks the rest. `uses_dt`: only a Step uses `dt_s`, so only a Step is refused for its
/// range (it must still be finite everywhere).
fn checked_state(s: &FlightState, uses_dt: bool) -> Result<(FlowCondition, RigidInputs), Fault> {
    let bad = |m: String| Fault::new(ErrorCode::BadValue, m);
    let named = |e: InputOutOfRange| bad(e.named(format!("state.{}", FlightState::field_of(e.input))).to_string());
    let flow = FlowCondition::new(s.v_m_s, s.rho_kg_m3).map_err(named)?;
    let inputs = RigidInputs::new(
        s.alpha_rad,
        s.beta_rad,
        [s.p_rad_s, s.q_rad_s, s.r_rad_s],
        Surfaces::from_array(s.surfaces_rad),
    )
    .map_err(named)?;
    // Names spelled out: a name formatted here would cost an allocation every frame.
    for (name, v, range) in [
        ("state.alpha_dot_rad_s", s.alpha_dot_rad_s, ranges::FLOW_ANGLE_RATE_RAD_S),
        ("state.beta_dot_rad_s", s.beta_dot_rad_s, ranges::FLOW_ANGLE_RATE_RAD_S),
    ] {
        range.check(name, v).map_err(|e| bad(e.to_string()))?;
    }
    if uses_dt {
        ranges::DT_S.check("state.dt_s", s.dt_s).map_err(|e| bad(e.to_string()))?;
        if s.dt_s <= 0.0 {
            return Err(bad(format!("state.dt_s = {} s must be > 0", s.dt_s)));
        }
    } else if !s.dt_s.is_finite() {
        return Err(bad(format!("state.dt_s = {} must be finite", s.dt_s)));
    }
    Ok((flow, inputs))
}

fn step_reply(token: u64, seq: u64, out: FrameOutput, commands: Vec<f64>) -> Vec<u8> {
    let reply = StepReply {
        token,
        seq,
        loads: out.loads.to_array(),
        loads_next: out.loads_next.to_array(),
        eta: out.eta.to_vec(),
        eta_dot: out.eta_dot.to_vec(),
        commands,
    };
    wire::encode(&Datagram::new(Body::StepReply(reply)))
}

/// What a law reads of a frame's rigid body: V, alpha, beta, p, q, r.
fn rigid_reading(s: &FlightState) -> [f64; 6] {
    [s.v_m_s, s.alpha_rad, s.beta_rad, s.p_rad_s, s.q_rad_s, s.r_rad_s]
}

fn flex_fault(e: FlexError) -> Fault {
    match e {
        FlexError::OutOfRange(_) | FlexError::BadTimeStep(_) => Fault::new(ErrorCode::BadValue, e.to_string()),
        FlexError::DampingCount { .. } | FlexError::BadDamping { .. } => Fault::new(
            ErrorCode::BadDamping,
            format!("{e}: send one zeta per mode, or none for the paper's stable set"),
        ),
        FlexError::SingularMass { .. }
        | FlexError::SingularFlowAngleRates { .. }
        | FlexError::NoEquilibrium { .. }
        | FlexError::TooManyModes { .. }
        | FlexError::NoEigenbasis => Fault::new(ErrorCode::Internal, e.to_string()),
        FlexError::Diverged { .. } => Fault::new(
            ErrorCode::Diverged,
            format!(
                "{e}: send an Equilibrium to restart from the static equilibrium, or open a session with stable \
                    dampings"
            ),
        ),
    }
}

fn over_budget(e: crate::serve::fair::OverBudget) -> Fault {
    Fault { unanswered: !e.answer, ..Fault::new(ErrorCode::OverBudget, e.to_string()) }
}

fn model_fault(e: ModelError) -> Fault {
    match e {
        ModelError::UnknownConfiguration { name, known, .. } => {
            let shown: String = name.chars().take(MAX_ECHO_CHARS).collect();
            Fault::new(
                ErrorCode::UnknownConfiguration,
                format!("unknown configuration {shown:?}: this daemon has {}", known.join(", ")),
            )
        }
        other => {
            warn!(error = %other, "configuration could not be loaded");
            Fault::new(ErrorCode::Internal, format!("the daemon could not load the configuration: {other}"))
        }
    }
}

impl Warnings {
    fn warn(&mut self, now: Instant, peer: SocketAddr, f: &Fault) {
        if let Some(suppressed) = self.admit(now, peer) {
            let (code, token, seq) = (f.code.as_u16(), format_args!("{:016x}", f.token), f.seq);
            warn!(%peer, code, %token, seq, suppressed, "{}", f.message);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::serve::ratelimit::MAX_WARNINGS_PER_INTERVAL;
    use std::path::PathBuf;
    use std::time::Duration;

    fn sessions(max_sessions: usize) -> Sessions {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        Sessions::new(DaemonConfig { max_sessions, ..DaemonConfig::new(dir) })
    }

    fn peer(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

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

    fn hello(nonce: u64, level: u8) -> Vec<u8> {
        let h = Hello { nonce, conf: "conf1".into(), level, damping: vec![], initial: 0, state: cruise(), control: 0 };
        wire::encode(&Datagram::new(Body::Hello(h)))
    }

    fn frame(kind: fn(Frame) -> Body, token: u64, seq: u64, state: FlightState) -> Vec<u8> {
        wire::encode(&Datagram::new(kind(Frame { token, seq, state })))
    }

    fn body(reply: Option<Vec<u8>>) -> Body {
        wire::decode(&reply.expect("a reply")).expect("a valid reply").body
    }

    /// The seq a StepReply answers (None for any other reply).
    fn answered(reply: Option<Vec<u8>>) -> Option<u64> {
        match body(reply) {
            Body::StepReply(r) => Some(r.seq),
            _ => None,
        }
    }

    fn code(reply: Option<Vec<u8>>) -> u16 {
        match body(reply) {
            Body::Error(e) => e.code,
            other => panic!("not an Error: {other:?}"),
        }
    }

    fn open(s: &mut Sessions, now: Instant, nonce: u64) -> u64 {
        match body(s.handle(now, peer(1), &hello(nonce, 2))) {
            Body::Welcome(w) => {
                assert_eq!((w.nonce, w.n_modes, w.idle_timeout_s), (nonce, 8, 60.0));
                assert_ne!(w.token, 0);
                w.token
            }
            other => panic!("not a Welcome: {other:?}"),
        }
    }

    fn error_text(reply: Option<Vec<u8>>) -> (u16, String) {
        match body(reply) {
            Body::Error(e) => (e.code, e.message),
            other => panic!("not an Error: {other:?}"),
        }
    }

    /// The toy law of `control::law::testing`: dei = 3 dq + 2 xi, dasi = -d(eta_dot1).
    #[test]
    fn a_session_runs_the_daemon_s_law_on_each_frame_and_restarts_it_at_an_equilibrium() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        let law = Arc::new(Law::new(crate::control::law::testing::toy("conf1", 1.0 / 120.0)).unwrap());
        let mut s = Sessions::new(DaemonConfig { control: Some(law.clone()), ..DaemonConfig::new(dir) });
        let now = Instant::now();
        let ask = |nonce: u64, level: u8, control: u8| {
            let h = Hello { nonce, conf: "conf1".into(), level, damping: vec![], initial: 1, state: cruise(), control };
            wire::encode(&Datagram::new(Body::Hello(h)))
        };
        let (code, message) = error_text(s.handle(now, peer(1), &ask(1, 0, 1)));
        assert!(code == 15 && message.contains("dynamic level"), "{message}");
        let (code, message) = error_text(s.handle(now, peer(1), &ask(1, 2, 2)));
        assert!(code == 15 && message.contains("control 2"), "{message}");
        let Body::Welcome(w) = body(s.handle(now, peer(1), &ask(1, 2, 1))) else { panic!("no Welcome") };

        // What the law should say, from the stepper of the session and the law by hand.
        let model = Arc::new(
            AircraftModel::load_named(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft"), "conf1").unwrap(),
        );
        let mut mine = FlexStepper::new(model.clone(), model.damping_stable.clone(), Level::Dynamic).unwrap();
        let (flow, inputs) = checked_state(&cruise(), false).unwrap();
        mine.set_equilibrium(flow, &inputs).unwrap();
        let mut state = LawState::new(&law);
        let mut pitched = cruise();
        for seq in 0..5u64 {
            pitched.q_rad_s = 0.001 * seq as f64;
            let (flow, inputs) = checked_state(&pitched, true).unwrap();
            let out = mine.step(flow, &inputs, pitched.dt_s).unwrap();
            let expected =
                state.frame(&law, &Reading { rigid: rigid_reading(&pitched), eta: &out.eta, eta_dot: &out.eta_dot });
            let Body::StepReply(r) = body(s.handle(now, peer(1), &frame(Body::Step, w.token, seq, pitched))) else {
                panic!("no StepReply")
            };
            assert_eq!(r.commands, expected.commands.to_vec(), "frame {seq}");
            state.commit(expected);
        }
        assert!(
            state.frame(&law, &Reading { rigid: rigid_reading(&pitched), eta: &[0.0; 8], eta_dot: &[0.0; 8] }).commands
                [0]
                != 0.0
        );

        // Another frame time is refused, and changes nothing.
        let (code, message) = error_text(s.handle(
            now,
            peer(1),
            &frame(Body::Step, w.token, 5, FlightState { dt_s: 1.0 / 60.0, ..pitched }),
        ));
        assert!(code == 5 && message.contains("frame time"), "{message}");

        // An Equilibrium answers no command and restarts the law at its state.
        let eq = frame(Body::Equilibrium, w.token, 1 << 63, pitched);
        let Body::StepReply(r) = body(s.handle(now, peer(1), &eq)) else { panic!("no StepReply") };
        assert_eq!(r.commands, vec![0.0; 8]);
        let Body::StepReply(r) = body(s.handle(now, peer(1), &frame(Body::Step, w.token, 5, pitched))) else {
            panic!("no StepReply")
        };
        assert!(r.commands[0].abs() < 1e-12, "at the equilibrium's own state, the law is at rest: {:?}", r.commands);

        // A daemon without a law says how to give it one.
        let mut plain = sessions(4);
        let (code, message) = error_text(plain.handle(now, peer(1), &ask(2, 2, 1)));
        assert!(code == 15 && message.contains("--control LAW.json"), "{message}");
    }

    #[test]
    fn idle_sessions_expire_and_active_ones_do_not() {
        let mut s = sessions(4);
        let t0 = Instant::now();
        let busy = open(&mut s, t0, 1);
        let idle = open(&mut s, t0, 2);
        let later = t0 + Duration::from_secs(40);
        assert!(matches!(body(s.handle(later, peer(1), &frame(Body::Step, busy, 0, cruise()))), Body::StepReply(_)));
        assert_eq!(s.expire(t0 + Duration::from_secs(61)), 1);
        assert_eq!(code(s.handle(t0 + Duration::from_secs(62), peer(1), &frame(Body::Step, idle, 0, cruise()))), 4);
        // Expiry holds exactly even before a sweep runs.
        assert_eq!(code(s.handle(later + Duration::from_secs(60), peer(1), &frame(Body::Step, busy, 1, cruise()))), 4);
        assert!(s.is_empty());
    }

    #[test]
    fn the_session_cap_refuses_with_code_9_until_one_closes() {
        let mut s = sessions(2);
        let now = Instant::now();
        let a = open(&mut s, now, 1);
        open(&mut s, now, 2);
        assert_eq!(code(s.handle(now, peer(1), &hello(3, 2))), 9);
        let closed = body(s.handle(now, peer(1), &wire::encode(&Datagram::new(Body::Close { token: a }))));
        assert!(matches!(closed, Body::Closed { token } if token == a));
        open(&mut s, now, 3);
        assert_eq!(s.len(), 2);
    }

    #[test]
    fn a_resent_or_late_hello_gets_the_same_welcome_and_opens_nothing() {
        let mut s = sessions(4);
        let now = Instant::now();
        let first = s.handle(now, peer(1), &hello(5, 2));
        assert_eq!(s.handle(now, peer(1), &hello(5, 2)), first);
        assert_eq!(s.len(), 1);
        let Body::Welcome(w) = body(first.clone()) else { panic!("no Welcome") };
        for seq in 0..3 {
            assert!(matches!(
                body(s.handle(now, peer(1), &frame(Body::Step, w.token, seq, cruise()))),
                Body::StepReply(_)
            ));
        }
        assert_eq!(s.handle(now, peer(1), &hello(5, 2)), first);
        assert_eq!(s.len(), 1);
        // The session is where it was: frame 3 is next.
        assert_eq!(answered(s.handle(now, peer(1), &frame(Body::Step, w.token, 3, cruise()))), Some(3));
        // Another Hello (another nonce) is another session.
        assert_ne!(s.handle(now, peer(1), &hello(6, 2)), first);
        assert_eq!(s.len(), 2);
    }

    #[test]
    fn bad_level_initial_and_reply_kinds_are_refused() {
        let mut s = sessions(4);
        let now = Instant::now();
        assert_eq!(code(s.handle(now, peer(1), &hello(1, 3))), 15);
        let h = Hello {
            nonce: 1,
            conf: "conf1".into(),
            level: 2,
            damping: vec![],
            initial: 2,
            state: cruise(),
            control: 0,
        };
        assert_eq!(code(s.handle(now, peer(1), &wire::encode(&Datagram::new(Body::Hello(h))))), 15);
        let welcome = Welcome { nonce: 1, token: 2, n_modes: 8, idle_timeout_s: 1.0 };
        assert_eq!(code(s.handle(now, peer(1), &wire::encode(&Datagram::new(Body::Welcome(welcome))))), 10);
        // A Closed (18 bytes) cannot carry an Error back: no reply at all.
        assert_eq!(s.handle(now, peer(1), &wire::encode(&Datagram::new(Body::Closed { token: 2 }))), None);
        assert!(s.is_empty());
    }

    #[test]
    fn values_are_checked_with_the_field_named() {
        let mut s = sessions(4);
        let now = Instant::now();
        let token = open(&mut s, now, 1);
        type Spoil = fn(&mut FlightState);
        let cases: [(Spoil, &str); 13] = [
            (|st| st.v_m_s = 0.0, "v_m_s"),
            (|st| st.v_m_s = 1e-300, "v_m_s = 1e-300 m/s is outside its physical range [1, 1000] m/s"),
            (|st| st.v_m_s = 1e200, "v_m_s"),
            (|st| st.rho_kg_m3 = -1.0, "rho_kg_m3"),
            (|st| st.rho_kg_m3 = 1e300, "rho_kg_m3 = 1e300 kg/m^3 is outside"),
            (|st| st.beta_rad = 1.6, "beta_rad"),
            (|st| st.p_rad_s = 1e300, "p_rad_s = 1e300 rad/s is outside its physical range [-20, 20] rad/s"),
            (|st| st.r_rad_s = -21.0, "r_rad_s"),
            (|st| st.surfaces_rad[0] = 1e300, "surfaces_rad[0] (dei) = 1e300 rad is outside"),
            (|st| st.dt_s = 1.5, "dt_s"),
            (|st| st.dt_s = 0.0, "dt_s"),
            (|st| st.surfaces_rad[6] = f64::INFINITY, "drl"),
            (|st| st.alpha_dot_rad_s = f64::NAN, "alpha_dot_rad_s"),
        ];
        for (spoil, name) in cases {
            let mut st = cruise();
            spoil(&mut st);
            match body(s.handle(now, peer(1), &frame(Body::Step, token, 0, st))) {
                Body::Error(e) => assert!(e.code == 5 && e.message.contains(name) && e.token == token, "{e:?}"),
                other => panic!("{other:?}"),
            }
        }
        // Nothing advanced: frame 0 is still expected.
        assert!(matches!(body(s.handle(now, peer(1), &frame(Body::Step, token, 0, cruise()))), Body::StepReply(_)));
        let mut no_dt = cruise();
        no_dt.dt_s = 0.0;
        assert_eq!(answered(s.handle(now, peer(1), &frame(Body::Equilibrium, token, 9, no_dt))), Some(9));
    }

    #[test]
    fn no_reply_outside_a_session_is_larger_than_its_request() {
        let mut s = sessions(4);
        let now = Instant::now();
        let mut x: u64 = 12345;
        for n in 0..400usize {
            let mut bytes: Vec<u8> = (0..n % 300)
                .map(|_| {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    (x >> 56) as u8
                })
                .collect();
            if n % 2 == 0 && bytes.len() >= 6 {
                bytes[..4].copy_from_slice(b"FLXS");
                bytes[4..6].copy_from_slice(&crate::serve::wire::VERSION.to_le_bytes());
            }
            if let Some(reply) = s.handle(now, peer(3), &bytes) {
                assert!(reply.len() <= bytes.len(), "{} bytes answered with {}", bytes.len(), reply.len());
            }
        }
        let mut long_conf = Hello {
            nonce: 1,
            conf: "x".repeat(100),
            level: 2,
            damping: vec![],
            initial: 0,
            state: cruise(),
            control: 0,
        };
        long_conf.damping = vec![0.1; 3];
        let request = wire::encode(&Datagram::new(Body::Hello(long_conf)));
        let reply = s.handle(now, peer(3), &request).unwrap();
        assert!(reply.len() <= request.len());
        assert!(s.is_empty());
    }

    #[test]
    fn equilibrium_seqs_increase_and_a_repeat_is_answered_from_the_cache() {
        let mut s = sessions(4);
        let now = Instant::now();
        let (a, b) = (open(&mut s, now, 1), open(&mut s, now, 2));
        let first = s.handle(now, peer(1), &frame(Body::Equilibrium, a, 10, cruise()));
        assert!(matches!(body(first.clone()), Body::StepReply(r) if r.seq == 10));
        s.handle(now, peer(1), &frame(Body::Equilibrium, b, 10, cruise()));
        let mut moved = cruise();
        moved.surfaces_rad[0] = 0.05;
        for seq in 0..3 {
            s.handle(now, peer(1), &frame(Body::Step, a, seq, moved));
            s.handle(now, peer(1), &frame(Body::Step, b, seq, moved));
        }
        // A late duplicate of Equilibrium 10 and an older one change nothing in session a.
        assert_eq!(s.handle(now, peer(1), &frame(Body::Equilibrium, a, 10, cruise())), first);
        match body(s.handle(now, peer(1), &frame(Body::Equilibrium, a, 9, cruise()))) {
            Body::Error(e) => assert!(e.code == 6 && e.seq == 9 && e.message.contains("stale"), "{e:?}"),
            other => panic!("{other:?}"),
        }
        let strip = |r: Option<Vec<u8>>| r.expect("a reply")[18..].to_vec();
        assert_eq!(
            strip(s.handle(now, peer(1), &frame(Body::Step, a, 3, moved))),
            strip(s.handle(now, peer(1), &frame(Body::Step, b, 3, moved)))
        );
        assert_eq!(answered(s.handle(now, peer(1), &frame(Body::Equilibrium, a, 11, cruise()))), Some(11));
    }

    #[test]
    fn a_diverging_session_gets_code_12_never_non_finite_loads_and_an_equilibrium_restarts_it() {
        let mut s = sessions(4);
        let now = Instant::now();
        let model =
            AircraftModel::load_named(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft"), "conf1").unwrap();
        let h = Hello {
            nonce: 1,
            conf: "conf1".into(),
            level: 2,
            damping: model.damping_flutter.unwrap(),
            initial: 0,
            state: cruise(),
            control: 0,
        };
        let Body::Welcome(w) = body(s.handle(now, peer(1), &wire::encode(&Datagram::new(Body::Hello(h))))) else {
            panic!("no Welcome")
        };
        let mut slow = cruise();
        slow.dt_s = 1.0;
        let mut seq = 0;
        let e = loop {
            match body(s.handle(now, peer(1), &frame(Body::Step, w.token, seq, slow))) {
                Body::StepReply(r) => {
                    assert!(r.loads.iter().chain(&r.eta).chain(&r.eta_dot).all(|v| v.is_finite()), "frame {seq}")
                }
                Body::Error(e) => break e,
                other => panic!("{other:?}"),
            }
            seq += 1;
            assert!(seq < 5000, "no divergence");
        };
        assert!(e.code == 12 && e.seq == seq && e.message.contains("Equilibrium"), "{e:?}");
        assert_eq!(code(s.handle(now, peer(1), &frame(Body::Step, w.token, seq, slow))), 12);
        assert!(matches!(
            body(s.handle(now, peer(1), &frame(Body::Equilibrium, w.token, 1, cruise()))),
            Body::StepReply(_)
        ));
        assert_eq!(answered(s.handle(now, peer(1), &frame(Body::Step, w.token, seq, cruise()))), Some(seq));
    }

    #[test]
    fn warnings_are_limited_per_peer() {
        let mut w = Warnings::default();
        let now = Instant::now();
        let f = Fault::new(ErrorCode::Malformed, "x");
        for _ in 0..5 {
            w.warn(now, peer(1), &f);
        }
        assert_eq!(w.peers[&peer(1)].suppressed, 4);
        w.warn(now + WARN_INTERVAL, peer(1), &f);
        assert_eq!(w.peers[&peer(1)].suppressed, 0);
        w.prune(now + 3 * WARN_INTERVAL);
        assert!(w.peers.is_empty());
    }

    /// A full session table runs the expiry sweep on every Hello, and each sweep may summarize:
    /// 100,000 Hellos from 200 ports over 2 s, then 100,000 Hello + Close pairs, log at most the
    /// budget's lines a second, summaries included.
    #[test]
    fn no_flood_of_hellos_or_sessions_writes_more_than_the_budget() {
        let mut s = sessions(1);
        let t0 = Instant::now();
        open(&mut s, t0, 1);
        let lines = s.warnings.lines;
        let tick = Duration::from_micros(20);
        for k in 0..100_000u32 {
            assert_eq!(code(s.handle(t0 + tick * k, peer(1000 + (k % 200) as u16), &hello(10 + u64::from(k), 2))), 9);
        }
        let per_second = u64::from(MAX_WARNINGS_PER_INTERVAL) + 1;
        assert!(s.warnings.lines - lines <= 3 * per_second, "{} lines", s.warnings.lines - lines);
        let mut s = sessions(4);
        let t1 = t0 + Duration::from_secs(10);
        let lines = s.warnings.lines;
        for k in 0..100_000u32 {
            let token = match body(s.handle(t1 + tick * k, peer(2000 + (k % 200) as u16), &hello(u64::from(k), 0))) {
                Body::Welcome(w) => w.token,
                other => panic!("{other:?}"),
            };
            s.handle(
                t1 + tick * k,
                peer(2000 + (k % 200) as u16),
                &wire::encode(&Datagram::new(Body::Close { token })),
            );
        }
        assert!(s.warnings.lines - lines <= 3 * per_second, "{} lines", s.warnings.lines - lines);
    }

    /// A session serves its peer only; it moves when its Hello comes from a new address, never
    /// back to one it left (a duplicate delayed past the move), and a late Hello opens nothing.
    #[test]
    fn a_session_moves_by_its_hello_only_and_a_late_hello_opens_nothing() {
        let mut s = sessions(4);
        let now = Instant::now();
        let welcome = s.handle(now, peer(1), &hello(7, 2));
        let Body::Welcome(w) = body(welcome.clone()) else { panic!("no Welcome") };
        let step = |s: &mut Sessions, from: u16, seq: u64| {
            let request = frame(Body::Step, w.token, seq, cruise());
            let reply = s.handle(now, peer(from), &request).expect("a reply");
            (reply.len() <= request.len(), body(Some(reply)))
        };
        assert!(matches!(step(&mut s, 1, 0), (_, Body::StepReply(r)) if r.seq == 0));
        // From another address: refused, no larger than the request, nothing advanced (a resend
        // of frame 0 from there too).
        for seq in [1, 0] {
            let (small, reply) = step(&mut s, 2, seq);
            let Body::Error(e) = reply else { panic!("not an Error: {reply:?}") };
            assert!(small && e.code == 14 && e.token == w.token && e.message.contains("resend its Hello"), "{e:?}");
        }
        // The Hello from there moves it: the same Welcome, frame 1 next.
        assert_eq!(s.handle(now, peer(2), &hello(7, 2)), welcome);
        assert!(matches!(step(&mut s, 2, 1), (_, Body::StepReply(r)) if r.seq == 1));
        assert!(matches!(step(&mut s, 1, 2), (true, Body::Error(e)) if e.code == 14));
        // A duplicate of the first Hello, late: the same Welcome, and the session stays.
        assert_eq!(s.handle(now, peer(1), &hello(7, 2)), welcome);
        assert!(matches!(step(&mut s, 2, 2), (_, Body::StepReply(r)) if r.seq == 2));
        assert_eq!(s.len(), 1);
        // Moves are bounded; beyond, the Hello is refused no larger than itself.
        for k in 0..MAX_MOVES as u16 - 1 {
            assert_eq!(s.handle(now, peer(10 + k), &hello(7, 2)), welcome);
        }
        let request = hello(7, 2);
        let refused = s.handle(now, peer(100), &request).expect("a reply");
        assert!(
            refused.len() <= request.len()
                && matches!(body(Some(refused)), Body::Error(e) if e.code == 14 && e.message.contains("open a new one"))
        );
        assert!(matches!(step(&mut s, 10 + MAX_MOVES as u16 - 2, 3), (_, Body::StepReply(r)) if r.seq == 3));
    }

    /// One Equilibrium near 2^64 used to make every later one stale, for good.
    #[test]
    fn an_equilibrium_seq_cannot_jump_out_of_reach() {
        let mut s = sessions(4);
        let now = Instant::now();
        let token = open(&mut s, now, 1);
        let eq =
            |s: &mut Sessions, seq: u64| body(s.handle(now, peer(1), &frame(Body::Equilibrium, token, seq, cruise())));
        assert!(matches!(eq(&mut s, u64::MAX), Body::Error(e) if e.code == 6 && e.message.contains("no room")));
        assert!(matches!(eq(&mut s, 1 << 63), Body::StepReply(_)));
        assert!(
            matches!(eq(&mut s, u64::MAX), Body::Error(e) if e.code == 6 && e.message.contains("more than 2^32 past"))
        );
        assert!(matches!(eq(&mut s, (1 << 63) + 1), Body::StepReply(_)));
        assert!(matches!(eq(&mut s, (1 << 63) + 1 + (1 << 32)), Body::StepReply(_)));
    }

    #[test]
    fn warnings_from_many_peers_share_one_budget() {
        let mut w = Warnings::default();
        let now = Instant::now();
        let f = Fault::new(ErrorCode::Malformed, "x");
        for port in 0..100 {
            w.warn(now, peer(port), &f);
        }
        assert_eq!(w.peers.len(), MAX_WARNINGS_PER_INTERVAL as usize);
        assert_eq!(w.unlisted, 100 - u64::from(MAX_WARNINGS_PER_INTERVAL));
        w.warn(now + WARN_INTERVAL, peer(200), &f);
        assert!(w.peers.contains_key(&peer(200)));
    }
}
