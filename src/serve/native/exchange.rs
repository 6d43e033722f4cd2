//! [`Exchange`], the listener's state machine: one host at a time, the flight it announced,
//! new flights told from late packets, replies held back while the host has not read the last.
//! Sans-IO: a datagram and the time in, what to send out.

use super::*;

/// What one datagram did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A `<LABELS>` line: the columns of the lines that follow; a new flight begins.
    Labels,
    /// JSBSim's initial-condition frame (time 0, sent before it trims): a flight begins with the
    /// next frame. No reply: the host keeps the loads it trimmed with.
    InitialCondition,
    /// The flexible state was set at the static equilibrium of this frame; reply sent.
    Started(Start),
    /// Advanced by the time-stamp difference; reply sent unless `held`.
    Stepped { held: bool },
    /// The same time stamp as the last frame: ignored.
    Duplicate,
    /// Older than the last frame by less than [`REORDER_WINDOW_S`]: a late packet, ignored.
    Stale,
    /// Not used (the log says why): a bad line, no layout yet, the wrong configuration.
    Rejected,
    /// From another source address than the host's, while the host is not silent for
    /// [`HOST_SWITCH_SILENCE`]: changes nothing, no reply.
    OtherHost,
}

/// Why the flexible state was (re)set at the static equilibrium.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// The first frame of a flight: after the host's initial condition or `<LABELS>`, or the
    /// first the listener sees.
    NewFlight,
    /// State lines from another address, after the host was silent for [`HOST_SWITCH_SILENCE`]:
    /// another host process.
    NewHost,
    /// The host time went back by more than [`REORDER_WINDOW_S`]: the host was reset.
    TimeWentBack,
    /// More than [`MAX_GAP_S`] since the last frame, within the same flight.
    Gap,
}

/// What the listener did with one datagram; `reply` goes to the host's input port.
#[derive(Debug, Clone)]
pub struct Handled {
    pub event: Event,
    pub reply: Option<Vec<u8>>,
    /// A record row for every frame the model used.
    pub row: Option<Row>,
}

impl Handled {
    fn bare(event: Event) -> Self {
        Handled { event, reply: None, row: None }
    }
}

/// Counts for the log and the tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    pub lines: u64,
    pub flights: u64,
    pub replies: u64,
    pub held: u64,
    pub duplicates: u64,
    pub stale: u64,
    pub gaps: u64,
    pub rejected: u64,
    /// Datagrams refused for coming from another address than the host's.
    pub other_host: u64,
    /// Frames whose interval was not the control law's frame time (it stepped once all the same).
    pub off_rate: u64,
}

/// What the listener serves.
#[derive(Debug, Clone)]
pub struct NativeConfig {
    pub model: Arc<AircraftModel>,
    /// One zeta per mode.
    pub zeta: Vec<f64>,
    pub level: Level,
    /// Where replies go, for the messages.
    pub reply_to: SocketAddr,
    /// The control law flown with the host (`--control`), its commands in every reply.
    pub control: Option<Arc<Law>>,
}

/// A flight under way: the flexible state at the host time of the last frame, and that frame.
struct Flying {
    number: u64,
    stepper: FlexStepper,
    last: HostFrame,
    /// The host time of the newest reply sent in this flight.
    last_sent_s: Option<f64>,
    held_in_row: u32,
    /// The echo last seen, and how many replies went out since it moved.
    echo: Option<f64>,
    replies_since_echo: u32,
    warned_stuck: bool,
    /// The control law's state, and the commands of the last frame.
    law: Option<LawState>,
}

/// What a frame is, from its time stamp and the last frame's.
enum Next {
    Start(Start),
    Step,
    Duplicate,
    Stale,
}

impl Next {
    fn after(last_s: f64, t: f64) -> Next {
        if t == last_s {
            Next::Duplicate
        } else if t < last_s - REORDER_WINDOW_S {
            Next::Start(Start::TimeWentBack)
        } else if t < last_s {
            Next::Stale
        } else if t - last_s > MAX_GAP_S {
            Next::Start(Start::Gap)
        } else {
            Next::Step
        }
    }
}

enum Phase {
    /// Nothing seen yet, or a flight announced (initial condition, labels) but not begun.
    Waiting,
    Flying(Box<Flying>),
}

/// What a log line is about, for the rate limiter: its source and its kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Source {
    from: SocketAddr,
    kind: &'static str,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.from, self.kind)
    }
}

/// The listener's state: the layout, the flight, the reply stamps. One host at a time: the
/// layout and the flight belong to the host (source address) that announced them.
pub struct Exchange {
    pub(super) config: NativeConfig,
    conf_number: Option<u32>,
    started_at: Instant,
    layout: Option<Layout>,
    /// The host: the source of the layout and the flight. Nothing from another source counts
    /// until the host was silent for [`HOST_SWITCH_SILENCE`].
    peer: Option<SocketAddr>,
    /// A good `<LABELS>` line refused for its source: the host sends it once, so a host that
    /// restarts before the old one's silence ran out would otherwise never be read by its labels.
    pending: Option<(SocketAddr, Layout)>,
    phase: Phase,
    /// Stamps never go back while the listener runs: JSBSim keeps its newest stamp for good, so
    /// a host reset in-process would otherwise drop every reply until its clock caught up.
    stamp_offset_s: f64,
    last_stamp_s: f64,
    /// When the host last sent anything.
    last_line: Option<Instant>,
    silent: bool,
    /// Every log line a peer can cause goes through it.
    log: Warnings<Source>,
    stats: Stats,
}

impl Exchange {
    pub fn new(config: NativeConfig, now: Instant) -> Result<Self, NativeError> {
        crate::flex::check_damping(&config.model, &config.zeta)?;
        if let Some(law) = &config.control {
            law.check_session(&config.model.name, config.model.n_modes(), config.level)
                .map_err(|e| NativeError::Law(format!("the control law (--control): {e}")))?;
        }
        let conf_number = conf_number(&config.model.name);
        Ok(Exchange {
            config,
            conf_number,
            started_at: now,
            layout: None,
            peer: None,
            pending: None,
            phase: Phase::Waiting,
            stamp_offset_s: 0.0,
            last_stamp_s: 0.0,
            last_line: None,
            silent: false,
            log: Warnings::default(),
            stats: Stats::default(),
        })
    }

    pub fn n_modes(&self) -> usize {
        self.config.model.n_modes()
    }

    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// One datagram from `from`, received at `now`.
    pub fn handle(&mut self, now: Instant, from: SocketAddr, datagram: &[u8]) -> Handled {
        self.stats.lines += 1;
        let switching = match self.peer {
            Some(host) if host != from => {
                if self.last_line.is_some_and(|t| now.saturating_duration_since(t) < HOST_SWITCH_SILENCE) {
                    return self.other_host(now, from, host, datagram);
                }
                true
            }
            Some(_) => {
                if self.silent {
                    let quiet = self.last_line.map_or(0.0, |t| now.saturating_duration_since(t).as_secs_f64());
                    if self.may_log(now, from, "again") {
                        info!(%from, after_s = format_args!("{quiet:.1}"), "state lines again");
                    }
                    self.silent = false;
                }
                self.last_line = Some(now);
                false
            }
            None => false,
        };
        let text = match std::str::from_utf8(datagram) {
            Ok(t) => t.trim_end_matches(['\r', '\n']),
            Err(e) => return self.reject(now, from, "not-text", NativeError::NotText(e.to_string())),
        };
        if text.contains('\n') {
            return self.reject(now, from, "lines", NativeError::SeveralLines(text.lines().count()));
        }
        if text.trim_start().starts_with("<LABELS>") {
            return self.labels(now, from, text, switching);
        }
        let parsed = if switching {
            // The old host's layout is not the new one's: its own labels if it sent them, else
            // the generated layout, as for a listener started after the host.
            let layout = match self.pending.take_if(|(source, _)| *source == from) {
                Some((_, layout)) => Ok(layout),
                None => generated_for(text),
            };
            layout.and_then(|l| l.parse(text).map(|f| (f, Some(l))))
        } else {
            self.layout_for(now, from, text).and_then(|l| l.parse(text)).map(|f| (f, None))
        };
        let (frame, layout) = match parsed {
            Ok(p) => p,
            Err(e) => return self.reject(now, from, "line", e),
        };
        if let (Some(host), Some(serving)) = (frame.conf_number, self.conf_number)
            && host != f64::from(serving)
        {
            let e = NativeError::WrongConfiguration { host: host.to_string(), serving: self.config.model.name.clone() };
            return self.reject(now, from, "conf", e);
        }
        if let Some(layout) = layout {
            if layout.origin != LABELS_ORIGIN && self.may_log(now, from, "no-labels") {
                info!(%from, columns = layout.columns(), "no <LABELS> line seen from this host: reading its lines in \
                    the layout of the generated real-time aircraft");
            }
            self.layout = Some(layout);
        }
        if switching {
            self.switch_to(now, from, "state lines");
        }
        self.bind(now, from);
        if frame.time_s <= 0.0 {
            if self.may_log(now, from, "initial-condition") {
                info!(%from, "the host's initial condition (time 0, before its trim): a new flight begins with its \
                    next frame");
            }
            self.phase = Phase::Waiting;
            return Handled::bare(Event::InitialCondition);
        }
        self.dispatch(now, from, frame, switching)
    }

    /// A datagram from another source than the host's, while the host is not silent: nothing
    /// changes, but a good `<LABELS>` line is kept for the day its source takes over.
    fn other_host(&mut self, now: Instant, from: SocketAddr, host: SocketAddr, datagram: &[u8]) -> Handled {
        self.stats.other_host += 1;
        if let Ok(text) = std::str::from_utf8(datagram)
            && text.trim_start().starts_with("<LABELS>")
            && let Ok(layout) = Layout::from_labels(text.trim_end_matches(['\r', '\n']))
        {
            self.pending = Some((from, layout));
        }
        if self.may_log(now, from, "other-host") {
            warn!(%from, %host, "a datagram from another address than the host's was refused: the listener serves the \
                host at {host} until it has been silent for {} s", HOST_SWITCH_SILENCE.as_secs_f64());
        }
        Handled::bare(Event::OtherHost)
    }

    fn switch_to(&mut self, now: Instant, from: SocketAddr, what: &str) {
        let was = self.peer.map(|p| p.to_string()).unwrap_or_default();
        let quiet_s = self.last_line.map_or(0.0, |t| now.saturating_duration_since(t).as_secs_f64());
        if self.may_log(now, from, "new-host") {
            info!(%from, %was, quiet_s = format_args!("{quiet_s:.1}"), "{what} from another address, the host there \
                silent for more than {} s: a new host, a new flight", HOST_SWITCH_SILENCE.as_secs_f64());
        }
    }

    fn bind(&mut self, now: Instant, from: SocketAddr) {
        if self.peer != Some(from) {
            self.pending = None;
            self.silent = false;
        }
        self.peer = Some(from);
        self.last_line = Some(now);
    }

    /// Whether a line of `kind` that `from` caused may be logged now (src/serve/ratelimit.rs); when
    /// some of that kind were not, says how many first.
    fn may_log(&mut self, now: Instant, from: SocketAddr, kind: &'static str) -> bool {
        let key = Source { from, kind };
        match self.log.admit(now, key) {
            None => false,
            Some(0) => true,
            Some(suppressed) => {
                warn!(source = %key, suppressed, "further lines of this kind were not logged");
                true
            }
        }
    }

    /// A frame of the current host: a start, a step, or nothing.
    fn dispatch(&mut self, now: Instant, from: SocketAddr, frame: HostFrame, new_host: bool) -> Handled {
        let next = match &self.phase {
            Phase::Waiting => Next::Start(Start::NewFlight),
            Phase::Flying(_) if new_host => Next::Start(Start::NewHost),
            Phase::Flying(f) => Next::after(f.last.time_s, frame.time_s),
        };
        let answer = match next {
            Next::Duplicate => {
                self.stats.duplicates += 1;
                debug!(time_s = frame.time_s, "duplicate frame ignored");
                return Handled::bare(Event::Duplicate);
            }
            Next::Stale => {
                self.stats.stale += 1;
                debug!(time_s = frame.time_s, "late frame ignored");
                return Handled::bare(Event::Stale);
            }
            Next::Start(Start::TimeWentBack) => {
                if self.may_log(now, from, "time-back") {
                    info!(to_s = frame.time_s, "the host time went back: the host was reset, a new flight");
                }
                self.start(now, from, frame, Start::TimeWentBack)
            }
            Next::Start(Start::Gap) => {
                self.stats.gaps += 1;
                if self.may_log(now, from, "gap") {
                    warn!(
                        time_s = frame.time_s,
                        "no frames for longer than {MAX_GAP_S} s (lost, or the listener was away): the flexible state \
                            restarts at the static equilibrium"
                    );
                }
                self.start(now, from, frame, Start::Gap)
            }
            Next::Start(why) => self.start(now, from, frame, why),
            Next::Step => self.step(now, from, frame),
        };
        answer.unwrap_or_else(|e| self.reject(now, from, "model", e))
    }

    /// Called now and then: notices a host that went quiet, and says what the log's rate limit kept out.
    pub fn tick(&mut self, now: Instant) {
        if let (Phase::Flying(f), Some(last), Some(host)) = (&self.phase, self.last_line, self.peer)
            && !self.silent
            && now.saturating_duration_since(last) >= SILENCE
        {
            let last_time_s = f.last.time_s;
            if self.may_log(now, host, "silent") {
                warn!(
                    last_time_s,
                    "no state lines from the host for {} s: it stopped, paused or crashed; the flight goes on when its \
                        lines come back, a new one starts when it restarts",
                    SILENCE.as_secs_f64()
                );
            }
            self.silent = true;
        }
        self.log.prune(now);
    }

    fn labels(&mut self, now: Instant, from: SocketAddr, text: &str, switching: bool) -> Handled {
        match Layout::from_labels(text) {
            Ok(layout) => {
                if switching {
                    self.switch_to(now, from, "a <LABELS> line");
                }
                self.bind(now, from);
                let missing: Vec<&str> = OPTIONAL_STATE.iter().filter(|p| !layout.has(p)).copied().collect();
                if self.may_log(now, from, "labels") {
                    info!(%from, columns = layout.columns(), "the host announced its columns (<LABELS>): it has just \
                        started");
                    if missing.contains(&LOADS_TIME) {
                        warn!(
                            "no {LOADS_TIME} in the host's lines: replies are never held back, so a late reply adds a \
                                frame of lag for the rest of the flight"
                        );
                    }
                }
                if !missing.is_empty() {
                    debug!(?missing, "optional columns absent");
                }
                self.layout = Some(layout);
                self.phase = Phase::Waiting;
                Handled::bare(Event::Labels)
            }
            Err(e) => self.reject(now, from, "bad-labels", e),
        }
    }

    /// The announced layout, or the generated one when no `<LABELS>` line came (a listener
    /// started after the host) and the column count fits it.
    fn layout_for(&mut self, now: Instant, from: SocketAddr, text: &str) -> Result<&Layout, NativeError> {
        if self.layout.is_none() {
            let generated = generated_for(text)?;
            if self.may_log(now, from, "no-labels") {
                info!(
                    columns = generated.columns(),
                    "no <LABELS> line seen (the host started first): reading its lines in the layout of the generated \
                        real-time aircraft"
                );
            }
            self.layout = Some(generated);
        }
        Ok(self.layout.get_or_insert_with(Layout::generated))
    }

    fn start(&mut self, now: Instant, from: SocketAddr, frame: HostFrame, why: Start) -> Result<Handled, NativeError> {
        let mut stepper = FlexStepper::new(self.config.model.clone(), self.config.zeta.clone(), self.config.level)?;
        let out = stepper.start(frame.flow, &frame.inputs)?;
        let number = match (&self.phase, why) {
            (Phase::Flying(f), Start::Gap) => f.number,
            _ => {
                self.stats.flights += 1;
                self.stamp_offset_s = self.last_stamp_s;
                if self.may_log(now, from, "flight") {
                    let (flight, time_s, level) = (self.stats.flights, frame.time_s, self.config.level.name());
                    let conf = &self.config.model.name;
                    info!(
                        flight,
                        time_s,
                        %conf,
                        level,
                        "flight started at the static aeroelastic equilibrium of the host's state"
                    );
                }
                self.stats.flights
            }
        };
        let (held_in_row, last_sent_s, echo) = match &self.phase {
            Phase::Flying(f) if why == Start::Gap => (f.held_in_row, f.last_sent_s, f.echo),
            _ => (0, None, None),
        };
        // A flight starts at the static equilibrium of the host's state: the trim the law holds.
        let law = self.config.control.as_ref().map(|law| {
            LawState::at_trim(law, &Reading { rigid: rigid_reading(&frame), eta: &out.eta, eta_dot: &out.eta_dot })
        });
        let flying = Flying {
            number,
            stepper,
            last: frame.clone(),
            last_sent_s,
            held_in_row,
            echo,
            replies_since_echo: 0,
            warned_stuck: false,
            law,
        };
        self.phase = Phase::Flying(Box::new(flying));
        self.answer(now, from, frame, (out, [0.0; 8]), Event::Started(why), false)
    }

    fn step(&mut self, now: Instant, from: SocketAddr, frame: HostFrame) -> Result<Handled, NativeError> {
        let Phase::Flying(f) = &mut self.phase else { return self.start(now, from, frame, Start::NewFlight) };
        // As in lockstep: x advanced from the last frame to this one, the loads at this frame,
        // and those predicted for the next, which the host applies there (its step is fixed:
        // the next interval is this one's).
        let elapsed = frame.time_s - f.last.time_s;
        let law = match (&self.config.control, &mut f.law) {
            (Some(law), Some(state)) => Some((&**law, state)),
            _ => None,
        };
        let (out, commands) = run_frame(law, rigid_reading(&frame), |accept| {
            f.stepper.step_after_accepting(frame.flow, &frame.inputs, elapsed, elapsed, accept)
        })?;
        let commands = commands.unwrap_or([0.0; 8]);
        // A law's matrices hold for its frame time; a host that skips a frame (a lost datagram)
        // gets one law step for two frames, and a warning. (1 %: the host's time stamps carry 12
        // digits, 1e-9 s of an hour's flight.)
        let off_rate = self.config.control.as_ref().is_some_and(|law| (elapsed / law.file.dt_s - 1.0).abs() > 0.01);
        f.last = frame.clone();
        // The host reads one datagram per frame: when it has not applied the newest reply yet,
        // one more would wait behind it and every later one a frame longer, for good.
        let unread = match (frame.loads_time_s, f.last_sent_s) {
            (Some(echo), Some(sent)) => echo < sent - TIME_EPS_S,
            _ => false,
        };
        let hold = unread && f.held_in_row < MAX_HELD_IN_ROW;
        if off_rate {
            self.stats.off_rate += 1;
            if self.may_log(now, from, "law rate") {
                let dt = self.config.control.as_ref().map_or(0.0, |l| l.file.dt_s);
                warn!(
                    elapsed,
                    dt, "the host's frame interval is not the control law's frame time: the law stepped once"
                );
            }
        }
        self.answer(now, from, frame, (out, commands), Event::Stepped { held: hold }, hold)
    }

    fn answer(
        &mut self,
        now: Instant,
        from: SocketAddr,
        frame: HostFrame,
        (out, commands): (FrameOutput, [f64; 8]),
        event: Event,
        hold: bool,
    ) -> Result<Handled, NativeError> {
        let Phase::Flying(f) = &mut self.phase else { return Ok(Handled::bare(event)) };
        let number = f.number;
        let mut stuck = None;
        let reply = if hold {
            f.held_in_row += 1;
            self.stats.held += 1;
            debug!(time_s = frame.time_s, "reply held back: the host has not read the last one yet");
            None
        } else {
            let stamp = (self.stamp_offset_s + frame.time_s).max(self.last_stamp_s);
            let text = reply_text(stamp, frame.time_s, &out, &commands)?;
            self.last_stamp_s = stamp;
            f.held_in_row = 0;
            f.last_sent_s = Some(frame.time_s);
            self.stats.replies += 1;
            stuck = watch_echo(f, frame.loads_time_s);
            Some(text)
        };
        if let Some(echo_s) = stuck
            && self.may_log(now, from, "stuck")
        {
            let reply_to = self.config.reply_to;
            warn!(%reply_to, echo_s, "the host applied none of the last {STUCK_REPLIES} replies ({LOADS_TIME} stays \
                put): is its <input> port the --reply port, and free? (JSBSim says \"Could not bind\" when it is \
                taken)");
        }
        let row = Row {
            wall_s: now.saturating_duration_since(self.started_at).as_secs_f64(),
            flight: number,
            event,
            replied: reply.is_some(),
            frame,
            out,
            commands,
        };
        Ok(Handled { event, reply, row: Some(row) })
    }

    fn reject(&mut self, now: Instant, from: SocketAddr, kind: &'static str, e: NativeError) -> Handled {
        self.stats.rejected += 1;
        if self.may_log(now, from, kind) {
            warn!(%from, "{e}");
        }
        Handled::bare(Event::Rejected)
    }
}

/// What a law reads of a host frame's rigid body: V, alpha, beta, p, q, r.
fn rigid_reading(frame: &HostFrame) -> [f64; 6] {
    let [p, q, r] = frame.inputs.rates_rad_s();
    [frame.flow.speed_m_s(), frame.inputs.alpha_rad(), frame.inputs.beta_rad(), p, q, r]
}

/// The echo, once per flight, when it stayed put while [`STUCK_REPLIES`] replies went out: they
/// do not reach the host's input.
fn watch_echo(f: &mut Flying, echo: Option<f64>) -> Option<f64> {
    let echo = echo?;
    if f.echo != Some(echo) {
        f.echo = Some(echo);
        f.replies_since_echo = 0;
        return None;
    }
    f.replies_since_echo += 1;
    if f.replies_since_echo >= STUCK_REPLIES && !f.warned_stuck {
        f.warned_stuck = true;
        return Some(echo);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flex::Modal;
    use crate::jsbsim::exchange::loads_properties;
    use crate::jsbsim::property;
    use std::path::Path;

    const DT_S: f64 = 1.0 / 120.0;

    fn model(name: &str) -> Arc<AircraftModel> {
        Arc::new(AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), name).unwrap())
    }

    fn exchange(now: Instant) -> Exchange {
        let m = model("conf1");
        let config = NativeConfig {
            zeta: m.damping_stable.clone(),
            model: m,
            level: Level::Dynamic,
            reply_to: host(9),
            control: None,
        };
        Exchange::new(config, now).unwrap()
    }

    fn host(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    /// A host state at cruise, alpha and q varying with `k`, in JSBSim's units.
    struct Host {
        time_s: f64,
        alpha_rad: f64,
        q_rad_s: f64,
        echo_s: f64,
        conf: f64,
    }

    impl Host {
        fn at(k: usize) -> Host {
            let s = k as f64 * DT_S;
            Host {
                time_s: s,
                alpha_rad: 0.008 + 0.002 * (3.0 * s).sin(),
                q_rad_s: 0.006 * (3.0 * s).cos(),
                echo_s: (k as f64 - 1.0) * DT_S,
                conf: 1.0,
            }
        }

        /// The values of [`state_properties`] after the time stamp.
        fn values(&self) -> Vec<f64> {
            let surfaces = [0.023, 0.023, 0.0, 0.0, 0.001, 0.001, 0.0, 0.0];
            let mut v =
                vec![736.8766, 0.412708 / units::KG_M3_PER_SLUG_FT3, self.alpha_rad, 0.0, 0.0, self.q_rad_s, 0.0];
            v.extend(surfaces);
            v.extend([0.001, 0.0, self.echo_s, self.conf, 726.5, 0.0, 0.0, -16170.0, 0.0, DT_S]);
            v
        }

        /// As JSBSim prints it: width 12, 12 significant digits.
        fn line(&self) -> String {
            std::iter::once(self.time_s)
                .chain(self.values())
                .map(|v| format!("{:>12}", format!("{v}")))
                .collect::<Vec<_>>()
                .join(",")
                + "\n"
        }
    }

    fn labels() -> String {
        let names: Vec<&str> = std::iter::once("Time").chain(state_properties()).collect();
        format!("<LABELS> ,{}\n", names.join(","))
    }

    /// The reply's values as FGUDPInputSocket takes them, after checking each against its
    /// number format `^\s*[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?\s*$`.
    fn jsbsim_reads(reply: &[u8]) -> Vec<f64> {
        assert!(reply.len() <= MAX_REPLY_BYTES);
        let text = std::str::from_utf8(reply).unwrap();
        text.split(',')
            .map(|token| {
                let s = token.trim();
                let (mantissa, exponent) = s.split_once(['e', 'E']).unwrap_or((s, "0"));
                let m = mantissa.trim_start_matches(['+', '-']);
                let (int, frac) = m.split_once('.').unwrap_or((m, ""));
                let digits = |d: &str| d.chars().all(|c| c.is_ascii_digit());
                assert!(
                    !(int.is_empty() && frac.is_empty()) && digits(int) && digits(frac),
                    "{token:?} is not a JSBSim number"
                );
                let e = exponent.trim_start_matches(['+', '-']);
                assert!(!e.is_empty() && digits(e), "{token:?} has a bad exponent");
                s.parse().unwrap()
            })
            .collect()
    }

    fn fly(x: &mut Exchange, now: Instant, h: &Host) -> Handled {
        x.handle(now, host(1), h.line().as_bytes())
    }

    #[test]
    fn the_generated_aircraft_sends_and_reads_these_layouts() {
        let m = model("conf2");
        let actuators = crate::control::actuator::Actuators::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"),
        )
        .unwrap();
        let files = crate::jsbsim::realtime::generate_native(
            &m,
            &actuators,
            &crate::jsbsim::realtime::NativeSockets::default(),
        );
        let doc = roxmltree::Document::parse(&files[0].text).unwrap();
        let element = |tag: &str| doc.root_element().children().find(|c| c.has_tag_name(tag)).unwrap();
        let output = element("output");
        assert_eq!(
            (output.attribute("type"), output.attribute("protocol"), output.attribute("port")),
            (Some("SOCKET"), Some("UDP"), Some("5491"))
        );
        let sent: Vec<(&str, &str)> = output
            .children()
            .filter(|c| c.has_tag_name("property"))
            .map(|p| (p.attribute("caption").unwrap(), p.text().unwrap()))
            .collect();
        assert!(sent.iter().all(|(caption, name)| caption == name));
        assert_eq!(sent.iter().map(|(_, n)| *n).collect::<Vec<_>>(), state_properties());
        let input = element("input");
        assert_eq!((input.attribute("type"), input.attribute("port")), (Some("QTJSBSIM"), Some("5492")));
        let read: Vec<&str> =
            input.children().filter(|c| c.has_tag_name("property")).map(|p| p.text().unwrap()).collect();
        assert_eq!(read, loads_properties(9));
        for (k, s) in crate::model::SURFACES.iter().enumerate() {
            assert_eq!(REQUIRED_STATE[7 + k], property::surface_rad(s));
        }
        assert_eq!(Layout::generated().labels, std::iter::once("Time").chain(state_properties()).collect::<Vec<_>>());
    }

    #[test]
    fn labels_map_to_inputs_in_any_order_and_every_missing_one_is_named() {
        let mut names: Vec<&str> = state_properties();
        names.reverse();
        let line = format!("<LABELS> ,Time,{}", names.join(","));
        let layout = Layout::from_labels(&line).unwrap();
        let mut values = Host::at(3).values();
        values.reverse();
        let text =
            std::iter::once(Host::at(3).time_s).chain(values).map(|v| v.to_string()).collect::<Vec<_>>().join(",");
        let f = layout.parse(&text).unwrap();
        assert_eq!(
            (f.inputs.alpha_rad(), f.inputs.rates_rad_s()[1], f.loads_time_s, f.conf_number),
            (Host::at(3).alpha_rad, Host::at(3).q_rad_s, Some(2.0 * DT_S), Some(1.0))
        );
        assert!((f.flow.speed_m_s() - 736.8766 * 0.3048).abs() < 1e-9);
        assert!((f.flow.density_kg_m3() - 0.412708).abs() < 1e-9);
        assert_eq!(f.inputs.surfaces().dei_rad, 0.023);
        assert!((f.applied_loads.unwrap()[3] - -16170.0 * units::N_M_PER_LBF_FT).abs() < 1e-6);

        let err = Layout::from_labels("<LABELS> ,Time,vt-fps,aero/alpha-rad,velocities/q-aero-rad_sec")
            .unwrap_err()
            .to_string();
        for missing in ["velocities/vt-fps", "atmosphere/rho-slugs_ft3", "aero/beta-rad", "fcs/dru-rad"] {
            assert!(err.contains(missing), "{err}");
        }
        assert!(!err.contains("aero/alpha-rad,") && err.contains("confN-rt"), "{err}");
        assert!(Layout::from_labels("<LABELS> ,time,a").unwrap_err().to_string().contains("Time"));
        // Only the required ones: the optional columns are simply absent.
        let minimal = Layout::from_labels(&format!("<LABELS> ,Time,{}", REQUIRED_STATE.join(","))).unwrap();
        assert!(!minimal.has(LOADS_TIME) && Layout::generated().has(LOADS_TIME));
    }

    #[test]
    fn bad_values_are_refused_with_the_property_named() {
        let layout = Layout::generated();
        let mut h = Host::at(1);
        h.alpha_rad = 2.0;
        assert!(layout.parse(&h.line()).unwrap_err().to_string().contains("aero/alpha-rad = 2"));
        let mut values = Host::at(1).values();
        values[1] = f64::NAN;
        let text = std::iter::once(0.1).chain(values).map(|v| v.to_string()).collect::<Vec<_>>().join(",");
        assert!(layout.parse(&text).unwrap_err().to_string().contains("atmosphere/rho-slugs_ft3 = NaN"));
        let e = layout.parse("0.1,oops").unwrap_err().to_string();
        assert!(e.contains("2 values") && e.contains("26 columns"), "{e}");
        let e = layout.parse(&Host::at(1).line().replacen("736.8766", "x7", 1)).unwrap_err().to_string();
        assert!(e.contains("velocities/vt-fps") && e.contains("x7"), "{e}");
    }

    #[test]
    fn a_flight_answers_exactly_what_the_lockstep_stepper_does() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        assert_eq!(x.handle(t0, host(1), labels().as_bytes()).event, Event::Labels);
        // JSBSim's initial-condition frame comes before its trim: no reply, the host keeps its loads.
        let ic = fly(&mut x, t0, &Host { alpha_rad: 0.0, ..Host::at(0) });
        assert_eq!((ic.event, ic.reply.is_none()), (Event::InitialCondition, true));

        let m = model("conf1");
        let mut lockstep = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let layout = Layout::generated();
        for k in 1..=240 {
            let h = Host::at(k);
            let handled = fly(&mut x, t0 + Duration::from_secs_f64(h.time_s), &h);
            let f = layout.parse(&h.line()).unwrap();
            if k == 1 {
                assert_eq!(handled.event, Event::Started(Start::NewFlight));
                lockstep.set_equilibrium(f.flow, &f.inputs).unwrap();
            } else {
                assert_eq!(handled.event, Event::Stepped { held: false });
            }
            let expected = lockstep.step(f.flow, &f.inputs, DT_S).unwrap();
            let got = jsbsim_reads(handled.reply.as_deref().unwrap());
            assert_eq!(got.len(), 1 + loads_properties(8).len());
            assert_eq!((got[0], got[1]), (h.time_s, h.time_s), "stamp and the host time answered");
            let lbf = [
                expected.loads_next.lift_n / units::N_PER_LBF,
                expected.loads_next.pitch_n_m / units::N_M_PER_LBF_FT,
                expected.eta[0],
            ];
            for (g, e) in [got[2], got[5], got[7]].iter().zip(lbf) {
                assert!((g - e).abs() <= 1e-9 * e.abs().max(1.0), "frame {k}: {g} vs {e}");
            }
            let row = handled.row.unwrap();
            assert!(
                row.replied && row.flight == 1 && row.csv().split(',').count() == record_header(8).split(',').count()
            );
        }
        assert_eq!(x.stats().replies, 240);
        assert!(x.stats().held == 0 && x.stats().flights == 1);
    }

    /// With a law (the toy of `control::law::testing`), each reply ends with its eight commands:
    /// those of the law run by hand on the same frames, zero at the flight's start.
    #[test]
    fn a_flight_with_a_law_answers_its_commands() {
        let t0 = Instant::now();
        let m = model("conf1");
        let law = Arc::new(Law::new(crate::control::law::testing::toy("conf1", DT_S)).unwrap());
        let config = NativeConfig {
            zeta: m.damping_stable.clone(),
            model: m.clone(),
            level: Level::Dynamic,
            reply_to: host(9),
            control: Some(law.clone()),
        };
        let mut x = Exchange::new(config.clone(), t0).unwrap();
        x.handle(t0, host(1), labels().as_bytes());
        fly(&mut x, t0, &Host { alpha_rad: 0.0, ..Host::at(0) });
        let mut mine = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let (mut state, mut last_s) = (None, 0.0);
        let layout = Layout::generated();
        let mut moved = false;
        for k in 1..=60 {
            let h = Host::at(k);
            let got = jsbsim_reads(fly(&mut x, t0 + Duration::from_secs_f64(h.time_s), &h).reply.as_deref().unwrap());
            let f = layout.parse(&h.line()).unwrap();
            let reading = |out: &FrameOutput| {
                LawState::frame(
                    state.as_ref().unwrap(),
                    &law,
                    &Reading { rigid: rigid_reading(&f), eta: &out.eta, eta_dot: &out.eta_dot },
                )
            };
            let expected = if k == 1 {
                let out = mine.start(f.flow, &f.inputs).unwrap();
                state = Some(LawState::at_trim(
                    &law,
                    &Reading { rigid: rigid_reading(&f), eta: &out.eta, eta_dot: &out.eta_dot },
                ));
                [0.0; 8]
            } else {
                let elapsed = f.time_s - last_s;
                let out = mine.step_after(f.flow, &f.inputs, elapsed, elapsed).unwrap();
                let next = reading(&out);
                let c = next.commands;
                state.as_mut().unwrap().commit(next);
                c
            };
            last_s = f.time_s;
            assert_eq!(got.len(), 1 + loads_properties(8).len());
            assert_eq!(&got[15..], &expected[..], "frame {k}");
            moved |= expected[0] != 0.0;
        }
        assert!(moved, "the host's q moves: the law answers");
        // A law for another configuration, or at another level, is refused up front.
        let other =
            NativeConfig { model: model("conf3"), zeta: model("conf3").damping_stable.clone(), ..config.clone() };
        assert!(matches!(Exchange::new(other, t0), Err(NativeError::Law(e)) if e.contains("designed for conf1")));
        let rigid = NativeConfig { level: Level::Rigid, ..config };
        assert!(matches!(Exchange::new(rigid, t0), Err(NativeError::Law(e)) if e.contains("dynamic level")));
    }

    #[test]
    fn duplicates_and_late_frames_are_ignored_and_time_going_back_is_a_new_flight() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        for k in 1..=100 {
            fly(&mut x, t0, &Host::at(k));
        }
        assert_eq!(fly(&mut x, t0, &Host::at(100)).event, Event::Duplicate);
        let late = fly(&mut x, t0, &Host::at(97));
        assert_eq!((late.event, late.reply.is_none(), late.row.is_none()), (Event::Stale, true, true));
        // Nothing advanced: the next frame steps over one interval.
        assert_eq!(fly(&mut x, t0, &Host::at(101)).event, Event::Stepped { held: false });
        let restarted = fly(&mut x, t0, &Host::at(3));
        assert_eq!(restarted.event, Event::Started(Start::TimeWentBack));
        assert_eq!(restarted.row.unwrap().flight, 2);
        // The host's initial condition after a restart announces the new flight too.
        assert_eq!(fly(&mut x, t0, &Host::at(0)).event, Event::InitialCondition);
        assert_eq!(fly(&mut x, t0, &Host::at(1)).event, Event::Started(Start::NewFlight));
        assert_eq!((x.stats().duplicates, x.stats().stale, x.stats().flights), (1, 1, 3));
    }

    #[test]
    fn a_host_printing_seven_digits_flies_as_one_printing_twelve() {
        // FlightGear's JSBSim ignores precision="12": at 5000 s its stamps are 1 ms apart, an
        // eighth of a frame, and its echo of a reply's time is as coarse.
        let seven = |v: f64| -> String {
            let r: f64 = format!("{v:.6e}").parse().unwrap();
            format!("{r}")
        };
        let t0 = Instant::now();
        let (mut fine, mut coarse) = (exchange(t0), exchange(t0));
        let start = 600_000;
        for k in start..start + 600 {
            let h = Host::at(k);
            let a = fly(&mut fine, t0, &h);
            let line = std::iter::once(h.time_s).chain(h.values()).map(seven).collect::<Vec<_>>().join(",") + "\n";
            let b = coarse.handle(t0, host(1), line.as_bytes());
            assert_eq!(a.event, b.event, "frame {k}");
            assert!(b.reply.is_some(), "frame {k}: no reply held back for a coarse echo");
            let (ra, rb) = (a.row.unwrap(), b.row.unwrap());
            // On the grid of the printed frame time, whose own rounding (4e-8) is all that is left.
            assert!((ra.frame.time_s - rb.frame.time_s).abs() < 1e-7 * ra.frame.time_s, "frame {k}: off the grid");
            let (la, lb) = (ra.out.loads_next.to_array(), rb.out.loads_next.to_array());
            for (x, y) in la.iter().zip(lb) {
                // The state itself arrives rounded to 7 digits: that, not the time, is the difference.
                assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "frame {k}: {la:?} against {lb:?}");
            }
        }
        assert_eq!((coarse.stats().held, coarse.stats().duplicates), (0, 0));
    }

    #[test]
    fn another_address_is_a_new_host_and_a_long_gap_restarts_at_the_equilibrium() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        for k in 1..=10 {
            fly(&mut x, t0, &Host::at(k));
        }
        // Another address is refused while the host is not silent, and served once it is.
        let early = x.handle(t0 + HOST_SWITCH_SILENCE / 2, host(2), Host::at(11).line().as_bytes());
        assert_eq!((early.event, early.reply.is_none()), (Event::OtherHost, true));
        let later = t0 + HOST_SWITCH_SILENCE;
        let other = x.handle(later, host(2), Host::at(11).line().as_bytes());
        assert_eq!(other.event, Event::Started(Start::NewHost));
        let gap = x.handle(later, host(2), Host::at(11 + 61).line().as_bytes());
        assert_eq!(gap.event, Event::Started(Start::Gap));
        let row = gap.row.unwrap();
        assert!(row.replied && row.flight == 2, "a gap is the same flight");
        assert_eq!(*row.out.eta_dot, [0.0; 8], "at the static equilibrium");
        assert_eq!(x.stats().gaps, 1);
    }

    #[test]
    fn a_reply_is_held_back_while_the_host_has_not_read_the_last_one() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        for k in 1..=5 {
            assert!(fly(&mut x, t0, &Host::at(k)).reply.is_some());
        }
        // Frame 6 ran before reply 5 arrived (a catch-up burst): its echo is still frame 4.
        let burst = fly(&mut x, t0, &Host { echo_s: 4.0 * DT_S, ..Host::at(6) });
        assert_eq!((burst.event, burst.reply.is_none()), (Event::Stepped { held: true }, true));
        // Frame 7 read reply 5, the only one waiting: answered again, one frame of lag restored.
        let next = fly(&mut x, t0, &Host { echo_s: 5.0 * DT_S, ..Host::at(7) });
        assert_eq!(next.event, Event::Stepped { held: false });
        // A host that never reads still gets one reply in MAX_HELD_IN_ROW + 1.
        let mut replies = 0;
        for k in 8..8 + 4 * (MAX_HELD_IN_ROW as usize + 1) {
            replies += usize::from(fly(&mut x, t0, &Host { echo_s: 5.0 * DT_S, ..Host::at(k) }).reply.is_some());
        }
        assert_eq!(replies, 4);
        assert_eq!(x.stats().held, 1 + 4 * u64::from(MAX_HELD_IN_ROW));
    }

    #[test]
    fn without_labels_the_generated_layout_is_assumed_and_another_width_refused() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        // A listener started after the host sees no <LABELS> line, and starts mid-flight.
        let first = fly(&mut x, t0, &Host::at(500));
        assert_eq!(first.event, Event::Started(Start::NewFlight));
        let mut y = exchange(t0);
        assert_eq!(y.handle(t0, host(1), b"4.1,736.8,0.01").event, Event::Rejected);
        assert_eq!(y.stats().rejected, 1);
        assert_eq!(y.handle(t0, host(1), b"\xff\xfe").event, Event::Rejected);
        assert_eq!(y.handle(t0, host(1), b"1,2\n3,4\n").event, Event::Rejected);
    }

    #[test]
    fn another_configuration_is_refused() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        let h = Host { conf: 3.0, ..Host::at(1) };
        assert_eq!(fly(&mut x, t0, &h).event, Event::Rejected);
        assert_eq!(x.stats().flights, 0);
        let e = NativeError::WrongConfiguration { host: "3".into(), serving: "conf1".into() }.to_string();
        assert!(e.contains("--conf conf3"), "{e}");
    }

    #[test]
    fn stamps_never_go_back_while_the_listener_runs() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        let mut last = 0.0;
        let mut stamps = Vec::new();
        for flight in 0..3 {
            let start = if flight == 0 { 1 } else { 0 };
            for k in start..=120 {
                if let Some(r) = fly(&mut x, t0, &Host::at(k)).reply {
                    let v = jsbsim_reads(&r);
                    assert!(v[0] >= last, "stamp {} after {last}", v[0]);
                    last = v[0];
                    stamps.push(v[0]);
                }
            }
        }
        assert_eq!(x.stats().flights, 3);
        assert!(last > 2.0 * 120.0 * DT_S, "each flight's stamps continue the last's: {last}");
    }

    #[test]
    fn a_quiet_host_is_noticed_once() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        fly(&mut x, t0, &Host::at(1));
        x.tick(t0 + SILENCE / 2);
        assert!(!x.silent);
        x.tick(t0 + SILENCE);
        assert!(x.silent);
        fly(&mut x, t0 + 2 * SILENCE, &Host::at(2));
        assert!(!x.silent);
    }

    #[test]
    fn replies_fit_jsbsims_buffer_and_refuse_non_finite_values() {
        let out = FrameOutput {
            loads: crate::flex::Loads {
                lift_n: -1.234_567_890_123_456_7e-300,
                side_n: 1e300,
                roll_n_m: 0.0,
                pitch_n_m: -0.0,
                yaw_n_m: 5.0,
            },
            loads_next: crate::flex::Loads {
                lift_n: -1.234_567_890_123_456_7e-300,
                side_n: 1e300,
                roll_n_m: 0.0,
                pitch_n_m: -0.0,
                yaw_n_m: 5.0,
            },
            eta: Modal::from_slice(&[-1.234_567_890_123_456_7e-300; 9]),
            eta_dot: Modal::zeros(0),
        };
        let commands = [-1.234_567_890_123_456_7e-3, 0.349, -0.0, 0.0, 1e-300, -1e-9, 0.25, -0.125];
        let reply = reply_text(123456.789, 123456.789, &out, &commands).unwrap();
        assert!(reply.len() < 900, "{}", reply.len());
        let v = jsbsim_reads(&reply);
        assert_eq!(v.len(), 24);
        assert_eq!(
            (v[2], v[3], v[7], v[16], v[23]),
            (
                out.loads.lift_n / units::N_PER_LBF,
                out.loads.side_n / units::N_PER_LBF,
                out.eta[0],
                commands[0],
                commands[7]
            ),
            "read back exactly"
        );
        let bad = FrameOutput { eta: Modal::from_slice(&[f64::NAN]), ..out.clone() };
        assert!(matches!(reply_text(1.0, 1.0, &bad, &commands), Err(NativeError::NotFinite(_))));
        let mut bad_command = commands;
        bad_command[3] = f64::INFINITY;
        assert!(matches!(reply_text(1.0, 1.0, &out, &bad_command), Err(NativeError::NotFinite(_))));
    }

    /// `labels()` with the labels `a` and `b` swapped: the same columns, two surfaces exchanged.
    fn labels_swapped(a: &str, b: &str) -> String {
        let names: Vec<&str> = std::iter::once("Time")
            .chain(state_properties())
            .map(|n| {
                if n == a {
                    b
                } else if n == b {
                    a
                } else {
                    n
                }
            })
            .collect();
        format!("<LABELS> ,{}\n", names.join(","))
    }

    /// A flight of `frames` frames from host(1) at real-time pace, `disturb` called before each
    /// frame k; the replies, bit for bit.
    fn flight(
        frames: usize,
        mut disturb: impl FnMut(&mut Exchange, Instant, usize),
    ) -> (Vec<Option<Vec<u8>>>, Exchange) {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        assert_eq!(x.handle(t0, host(1), labels().as_bytes()).event, Event::Labels);
        let mut replies = Vec::new();
        for k in 0..=frames {
            let h = Host::at(k);
            let now = t0 + Duration::from_secs_f64(h.time_s);
            disturb(&mut x, now, k);
            replies.push(fly(&mut x, now, &h).reply);
        }
        (replies, x)
    }

    #[test]
    fn labels_and_lines_from_another_port_neither_silence_the_host_nor_change_its_loads_nor_restart_its_flight() {
        let (undisturbed, _) = flight(240, |_, _, _| {});
        let (disturbed, x) = flight(240, |x, now, k| {
            let intruder = host(3);
            let datagram = match k {
                // One that lacks a column: taken, it would refuse every later line of the host.
                40 => format!("<LABELS> ,Time,{}\n", REQUIRED_STATE[..14].join(",")),
                // Two surfaces swapped: taken, it would change the loads silently.
                80 => labels_swapped("fcs/dei-rad", "fcs/dru-rad"),
                // Lines that would restart the flight: time back, time 0, and a new host.
                120 => Host::at(3).line(),
                160 => Host::at(0).line(),
                200 => Host::at(k).line(),
                _ => return,
            };
            let handled = x.handle(now, intruder, datagram.as_bytes());
            assert_eq!(
                (handled.event, handled.reply.is_none(), handled.row.is_none()),
                (Event::OtherHost, true, true),
                "frame {k}"
            );
        });
        assert_eq!(disturbed.len(), undisturbed.len());
        for (k, (d, u)) in disturbed.iter().zip(&undisturbed).enumerate() {
            assert_eq!(d, u, "frame {k}: the reply differs from the undisturbed run's");
        }
        assert!(undisturbed[1..].iter().all(Option::is_some));
        assert_eq!((x.stats().flights, x.stats().other_host, x.stats().rejected), (1, 5, 0));
    }

    #[test]
    fn after_the_hosts_silence_a_new_host_is_served_by_its_own_labels() {
        let t0 = Instant::now();
        let mut x = exchange(t0);
        x.handle(t0, host(1), labels().as_bytes());
        for k in 1..=10 {
            fly(&mut x, t0, &Host::at(k));
        }
        // The new host (a restarted process) announces its columns while the old one is not yet
        // silent: refused, but its labels are kept for it.
        let swapped = labels_swapped("fcs/dei-rad", "fcs/dru-rad");
        assert_eq!(x.handle(t0 + HOST_SWITCH_SILENCE / 2, host(2), swapped.as_bytes()).event, Event::OtherHost);
        // Someone else's datagrams do not count as the host's: the silence still ends on time.
        assert_eq!(
            x.handle(t0 + HOST_SWITCH_SILENCE - Duration::from_millis(1), host(3), Host::at(11).line().as_bytes())
                .event,
            Event::OtherHost
        );
        let mut h = Host::at(1);
        h.alpha_rad = 0.02;
        let line = h.line();
        let mut fields: Vec<&str> = line.trim().split(',').collect();
        let (dei, dru) = (
            1 + REQUIRED_STATE.iter().position(|p| *p == "fcs/dei-rad").unwrap(),
            1 + REQUIRED_STATE.iter().position(|p| *p == "fcs/dru-rad").unwrap(),
        );
        fields.swap(dei, dru);
        let text = fields.join(",");
        let later = t0 + HOST_SWITCH_SILENCE;
        let first = x.handle(later, host(2), text.as_bytes());
        assert_eq!(first.event, Event::Started(Start::NewHost));
        let row = first.row.unwrap();
        assert_eq!(
            (
                row.flight,
                row.frame.inputs.alpha_rad(),
                row.frame.inputs.surfaces().dei_rad,
                row.frame.inputs.surfaces().dru_rad
            ),
            (2, 0.02, 0.023, 0.0),
            "read by the new host's labels"
        );
        // The old host is now the other one.
        assert_eq!(fly(&mut x, later, &Host::at(11)).event, Event::OtherHost);
        // A new host may also take over with its <LABELS> line.
        let quiet = later + HOST_SWITCH_SILENCE;
        assert_eq!(x.handle(quiet, host(1), labels().as_bytes()).event, Event::Labels);
        assert_eq!(fly(&mut x, quiet, &Host::at(1)).event, Event::Started(Start::NewFlight));
        // Garbage from a third address after a silence binds nothing.
        let mut y = exchange(t0);
        fly(&mut y, t0, &Host::at(1));
        assert_eq!(y.handle(t0 + HOST_SWITCH_SILENCE, host(4), b"1,2").event, Event::Rejected);
        assert_eq!(fly(&mut y, t0 + HOST_SWITCH_SILENCE, &Host::at(2)).event, Event::Stepped { held: false });
    }

    #[test]
    fn values_outside_their_physical_range_are_refused_naming_label_value_and_range() {
        let layout = Layout::generated();
        let with = |column: usize, v: f64| {
            let mut values = Host::at(1).values();
            values[column] = v;
            std::iter::once(0.1).chain(values).map(|v| v.to_string()).collect::<Vec<_>>().join(",")
        };
        let e = layout.parse(&with(0, 1e200)).unwrap_err();
        assert!(matches!(e, NativeError::OutOfRange { .. }), "{e:?}");
        let e = e.to_string();
        assert!(
            e.contains("velocities/vt-fps = 3.048e199 m/s")
                && e.contains("[1, 1000] m/s")
                && e.contains("the host sent 1e200 ft/s"),
            "{e}"
        );
        let e = layout.parse(&with(7, 1e300)).unwrap_err().to_string();
        assert!(
            e.contains("fcs/dei-rad = 1e300 rad") && e.contains("[-1, 1] rad") && !e.contains("the host sent"),
            "{e}"
        );
        for (column, v, label) in [
            (1, 1e-9, "atmosphere/rho-slugs_ft3"),
            (5, 25.0, "velocities/q-aero-rad_sec"),
            (15, -30.0, "aero/flexsim/alphadot-rad_sec"),
            (3, -2.0, "aero/beta-rad"),
        ] {
            let e = layout.parse(&with(column, v)).unwrap_err().to_string();
            assert!(e.contains(label) && e.contains("physical range"), "{e}");
        }
        // The bounds themselves are in range.
        assert!(
            layout.parse(&with(7, -1.0)).is_ok()
                && layout.parse(&with(0, 1000.0 / units::M_PER_FT * (1.0 - 1e-12))).is_ok()
        );
        // The listener refuses the line and nothing advances.
        let t0 = Instant::now();
        let mut x = exchange(t0);
        fly(&mut x, t0, &Host::at(1));
        assert_eq!(x.handle(t0, host(1), with(0, 1e200).as_bytes()).event, Event::Rejected);
        assert_eq!(fly(&mut x, t0, &Host::at(2)).event, Event::Stepped { held: false });
    }

    /// What `f` logs at the default level (info): lines and bytes.
    fn logged(f: impl FnOnce()) -> (usize, usize, String) {
        #[derive(Clone, Default)]
        struct Buffer(Arc<std::sync::Mutex<Vec<u8>>>);
        impl Write for Buffer {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0.lock().unwrap().extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let buffer = Buffer::default();
        let writer = buffer.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_max_level(tracing::Level::INFO)
            .with_ansi(false)
            .with_writer(move || writer.clone())
            .finish();
        tracing::subscriber::with_default(subscriber, f);
        let text = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
        (text.lines().count(), text.len(), text)
    }

    #[test]
    fn a_hundred_thousand_hostile_lines_of_each_kind_write_a_few_kb_of_log() {
        const N: usize = 100_000;
        let many = |i: usize| SocketAddr::from(([127, (i >> 16) as u8, (i >> 8) as u8, i as u8], 7));
        type Hostile = Box<dyn Fn(usize) -> (SocketAddr, Vec<u8>)>;
        let kinds: Vec<(&str, usize, Hostile)> = vec![
            ("bad <LABELS> from the host", N, Box::new(|_| (host(1), b"<LABELS> ,Time,aero/alpha-rad".to_vec()))),
            ("good <LABELS> from the host", N, Box::new(|_| (host(1), labels().into_bytes()))),
            ("<LABELS> from other ports", N, Box::new(move |i| (many(i), labels().into_bytes()))),
            (
                "lines from alternating ports",
                N,
                Box::new(|i| (host(2 + (i % 2) as u16), Host::at(50 + i).line().into_bytes())),
            ),
            ("lines from many ports", N, Box::new(move |i| (many(i), Host::at(50 + i).line().into_bytes()))),
            ("time zero from the host", N, Box::new(|_| (host(1), Host::at(0).line().into_bytes()))),
            (
                "bad lines from the host",
                N,
                Box::new(|i| (host(1), if i % 2 == 0 { b"\xff\xfe".to_vec() } else { b"1,2,3".to_vec() })),
            ),
            (
                "out of range from the host",
                N,
                Box::new(|i| (host(1), Host::at(50 + i).line().replacen("736.8766", "1e200", 1).into_bytes())),
            ),
            // Each restarts the flexible state: a tenth as many keep the test quick.
            ("gaps from the host", N / 10, Box::new(|i| (host(1), Host::at(50 + 61 * i).line().into_bytes()))),
            (
                "time going back from the host",
                N / 10,
                Box::new(|i| (host(1), Host::at(if i % 2 == 0 { 5000 } else { 50 }).line().into_bytes())),
            ),
        ];
        for (kind, n, hostile) in kinds {
            let t0 = Instant::now();
            let mut x = exchange(t0);
            x.handle(t0, host(1), labels().as_bytes());
            for k in 1..=10 {
                fly(&mut x, t0, &Host::at(k));
            }
            // The whole flood within one second, as fast as a loopback sender manages.
            let (lines, bytes, text) = logged(|| {
                for i in 0..n {
                    let (from, datagram) = hostile(i);
                    x.handle(t0 + Duration::from_micros(10 * i as u64), from, &datagram);
                }
                for s in 1..=4 {
                    x.tick(t0 + s * Duration::from_secs(1));
                }
            });
            assert!(x.stats().lines >= n as u64);
            eprintln!("{kind}: {n} datagrams, {lines} log lines, {bytes} bytes");
            assert!(
                lines <= 150 && bytes <= 40_000,
                "{kind}: {lines} lines, {bytes} bytes of log:\n{}",
                &text[..text.len().min(4000)]
            );
            assert!(lines >= 1, "{kind}: the flood was not logged at all");
        }
    }
}
