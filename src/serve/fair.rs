//! Fairness between the daemon's clients: one session must not starve the others.
//! Two parts, both sans-IO (time and bytes are passed in), so that their rules are unit-tested:
//!
//! - [`Budget`]: each session's expensive work is a token bucket. A frame whose stepper computes a
//!   new state transition (0.3-0.7 ms, against some 5 us for a cached one) costs a token, and so
//!   does a frame refused after computing (Error 12): an error advances nothing, so such a frame
//!   could be replayed forever. Once the bucket is empty, a frame that would cost is refused
//!   before anything is computed ([`OverBudget`], Error 13). Only the first refusal of each
//!   refill interval is answered: a client that resends when the message says needs no more, and
//!   a flood's refusals would otherwise cost the daemon a reply each (a send per datagram).
//! - [`FairQueue`]: the receive loop drains the socket into one bounded queue per source address
//!   and serves the sources in turn, one datagram each, so that a source with a thousand
//!   datagrams waiting delays another by one datagram, not a thousand.

use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// Transitions (or frames refused after computing) a session may spend at once. A legitimate run
/// spends far fewer: conf1's turbulence script computes 19 in 7,201 frames at 120 Hz; a host
/// changing speed fast (30 % of V a second) some 50 a second, which this burst absorbs for seven
/// seconds beyond the rate. Spent at once it delays another source by one transition a turn.
pub const BURST: f64 = 128.0;
/// The bucket's refill: a session computing one transition every frame at 120 Hz for longer than
/// two seconds is not flying, and even at this rate it takes at most some 2 % of a core
/// (32 x 0.7 ms a second).
pub const PER_SECOND: f64 = 32.0;

/// Which frame a charge was for: Step and Equilibrium seqs count apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Step,
    Equilibrium,
}

/// One session's compute budget: a token bucket in the time passed in.
#[derive(Debug, Clone)]
pub struct Budget {
    tokens: f64,
    at: Instant,
    /// The last frame refused after computing: its replays cost again and are refused once the
    /// bucket is empty, even when they would not compute a transition.
    refused: Option<(Kind, u64)>,
    spent: u64,
    denied: u64,
    /// When the last refusal was answered (an Error 13 sent).
    answered: Option<Instant>,
}

/// A frame refused for its session's budget; `wait` is when the next token comes.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("compute budget spent: this session computed {BURST} new state transitions or refused frames in a burst, \
    beyond the {PER_SECOND} a second allowed; this frame would compute another (V, rho or dt moved beyond the cache's \
    tolerance, or it repeats a frame refused after computing), so it was refused and nothing advanced: resend it in {} \
    ms, hold V, rho and dt steadier, or restart a diverged session with an Equilibrium", .wait.as_millis().max(1))]
pub struct OverBudget {
    pub wait: Duration,
    /// Whether to answer it: false within a refill interval of the last refusal answered.
    pub answer: bool,
}

impl Budget {
    /// A full bucket at `now`.
    pub fn new(now: Instant) -> Self {
        Budget { tokens: BURST, at: now, refused: None, spent: 0, denied: 0, answered: None }
    }

    fn refill(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.tokens = (self.tokens + dt * PER_SECOND).min(BURST);
        self.at = self.at.max(now);
    }

    /// Before a frame: whether it may run. `costly` is whether it would compute a transition
    /// (`FlexStepper::would_discretize`); a frame that would not, and does not repeat one refused
    /// after computing, always runs: it costs what any frame costs.
    pub fn admit(&mut self, now: Instant, kind: Kind, seq: u64, costly: bool) -> Result<(), OverBudget> {
        self.refill(now);
        if self.tokens >= 1.0 || !(costly || self.refused == Some((kind, seq))) {
            return Ok(());
        }
        self.denied += 1;
        let answer = self.answered.is_none_or(|t| now.saturating_duration_since(t).as_secs_f64() >= 1.0 / PER_SECOND);
        if answer {
            self.answered = Some(now);
        }
        Err(OverBudget { wait: Duration::from_secs_f64((1.0 - self.tokens) / PER_SECOND), answer })
    }

    /// After a frame that ran: `computed` whether its stepper computed a transition (its
    /// `discretizations()` went up), `refused` whether it was refused after computing.
    pub fn settle(&mut self, now: Instant, kind: Kind, seq: u64, computed: bool, refused: bool) {
        self.refill(now);
        if computed || refused {
            // Never below empty: a frame admitted without a token (not costly) is charged what is left.
            self.tokens = (self.tokens - 1.0).max(0.0);
            self.spent += 1;
        }
        self.refused = refused.then_some((kind, seq));
    }

    /// Frames charged so far.
    pub fn spent(&self) -> u64 {
        self.spent
    }

    /// Frames refused for the budget so far.
    pub fn denied(&self) -> u64 {
        self.denied
    }
}

/// Datagrams waiting per source, served in turn. Bounded per source and in all, so that neither
/// a flood from one address nor one from many (spoofed) addresses grows it without end: what does
/// not fit is dropped and counted, as a full socket buffer would drop it.
pub struct FairQueue {
    queues: HashMap<SocketAddr, VecDeque<Vec<u8>>>,
    /// The sources with something waiting, in serving order: each appears once.
    turn: VecDeque<SocketAddr>,
    per_source: usize,
    capacity: usize,
    len: usize,
    dropped: u64,
    /// Buffers of served datagrams, reused so that a busy loop does not allocate per datagram.
    spare: Vec<Vec<u8>>,
}

impl FairQueue {
    pub fn new(per_source: usize, capacity: usize) -> Self {
        FairQueue {
            queues: HashMap::new(),
            turn: VecDeque::new(),
            per_source: per_source.max(1),
            capacity: capacity.max(1),
            len: 0,
            dropped: 0,
            spare: Vec::new(),
        }
    }

    /// Queues a copy of `datagram` from `from`; false (and counted) if it was dropped.
    pub fn push(&mut self, from: SocketAddr, datagram: &[u8]) -> bool {
        if self.len >= self.capacity || self.queues.get(&from).is_some_and(|q| q.len() >= self.per_source) {
            self.dropped += 1;
            return false;
        }
        let mut buf = self.spare.pop().unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(datagram);
        let queue = self.queues.entry(from).or_default();
        if queue.is_empty() {
            self.turn.push_back(from);
        }
        queue.push_back(buf);
        self.len += 1;
        true
    }

    /// The next source's oldest datagram; the source goes to the back of the turn if it has more.
    pub fn pop(&mut self) -> Option<(SocketAddr, Vec<u8>)> {
        let from = self.turn.pop_front()?;
        let queue = self.queues.get_mut(&from).expect("a source in turn has a queue");
        let datagram = queue.pop_front().expect("a source in turn has a datagram");
        if queue.is_empty() {
            self.queues.remove(&from);
        } else {
            self.turn.push_back(from);
        }
        self.len -= 1;
        Some((from, datagram))
    }

    /// Gives back the buffer of a served datagram for reuse.
    pub fn recycle(&mut self, buf: Vec<u8>) {
        // Enough for a full queue's worth of churn; more would only hold memory.
        if self.spare.len() < self.per_source {
            self.spare.push(buf);
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Datagrams dropped so far for the bounds.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peer(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn a_flooding_source_delays_another_by_one_datagram_at_most() {
        let mut q = FairQueue::new(64, 4096);
        for k in 0..1000u32 {
            q.push(peer(1), &k.to_le_bytes());
        }
        assert_eq!((q.len(), q.dropped()), (64, 936));
        assert!(q.push(peer(2), b"good"));
        let served: Vec<SocketAddr> = std::iter::from_fn(|| q.pop().map(|(from, _)| from)).take(2).collect();
        assert_eq!(served, [peer(1), peer(2)]);
        // The flood's own order is kept: its next datagram is its second.
        assert_eq!(q.pop().map(|(_, d)| d), Some(1u32.to_le_bytes().to_vec()));
    }

    #[test]
    fn sources_take_turns_and_each_keeps_its_order() {
        let mut q = FairQueue::new(8, 100);
        for (port, n) in [(1u16, 3u8), (2, 1), (3, 2)] {
            for k in 0..n {
                q.push(peer(port), &[port as u8, k]);
            }
        }
        let order: Vec<Vec<u8>> = std::iter::from_fn(|| q.pop().map(|(_, d)| d)).collect();
        assert_eq!(order, [[1, 0], [2, 0], [3, 0], [1, 1], [3, 1], [1, 2]].map(|d| d.to_vec()));
        assert!(q.is_empty());
        // A source that comes back after its queue emptied joins the end of the turn.
        q.push(peer(1), b"a");
        q.push(peer(2), b"b");
        q.push(peer(1), b"c");
        let (from, d) = q.pop().unwrap();
        q.recycle(d);
        assert_eq!(from, peer(1));
        assert_eq!(q.pop(), Some((peer(2), b"b".to_vec())));
        assert_eq!(q.pop(), Some((peer(1), b"c".to_vec())));
    }

    #[test]
    fn many_sources_share_the_bound_in_all() {
        let mut q = FairQueue::new(64, 100);
        for port in 0..300u16 {
            q.push(peer(port), b"x");
        }
        assert_eq!((q.len(), q.dropped()), (100, 200));
        q.pop();
        assert!(q.push(peer(1000), b"y"));
    }

    #[test]
    fn the_budget_allows_a_burst_then_its_rate_and_never_refuses_a_cheap_frame() {
        let t0 = Instant::now();
        let mut b = Budget::new(t0);
        for seq in 0..BURST as u64 {
            b.admit(t0, Kind::Step, seq, true).unwrap();
            b.settle(t0, Kind::Step, seq, true, false);
        }
        let e = b.admit(t0, Kind::Step, 64, true).unwrap_err();
        assert!(
            e.wait > Duration::ZERO
                && e.wait <= Duration::from_secs_f64(1.0 / PER_SECOND)
                && e.to_string().contains("Equilibrium"),
            "{e}"
        );
        b.admit(t0, Kind::Step, 64, false).unwrap();
        b.settle(t0, Kind::Step, 64, false, false);
        // One second later: PER_SECOND more, then refused again.
        let t1 = t0 + Duration::from_secs(1);
        let admitted = (0..100u64)
            .take_while(|&k| {
                b.admit(t1, Kind::Step, 65 + k, true).is_ok() && {
                    b.settle(t1, Kind::Step, 65 + k, true, false);
                    true
                }
            })
            .count();
        assert_eq!(admitted, PER_SECOND as usize);
        assert_eq!((b.spent(), b.denied()), (BURST as u64 + PER_SECOND as u64, 2));
    }

    #[test]
    fn one_refusal_a_refill_interval_is_answered() {
        let t0 = Instant::now();
        let mut b = Budget::new(t0);
        for seq in 0..BURST as u64 {
            b.admit(t0, Kind::Step, seq, true).unwrap();
            b.settle(t0, Kind::Step, seq, true, false);
        }
        let interval = Duration::from_secs_f64(1.0 / PER_SECOND);
        let answers: Vec<bool> =
            (0..4u32).map(|k| b.admit(t0 + interval * k / 4, Kind::Step, 200, true).unwrap_err().answer).collect();
        assert_eq!(answers, [true, false, false, false]);
        // A refill interval on, a token has come: the frame runs.
        b.admit(t0 + interval, Kind::Step, 200, true).unwrap();
        assert_eq!(b.denied(), 4);
    }

    #[test]
    fn a_refused_frame_is_charged_and_its_replays_are_refused_once_the_budget_is_spent() {
        let t0 = Instant::now();
        let mut b = Budget::new(t0);
        // Cheap (cached) frames that diverge: each replay is charged.
        for _ in 0..BURST as u64 {
            b.admit(t0, Kind::Step, 7, false).unwrap();
            b.settle(t0, Kind::Step, 7, false, true);
        }
        assert!(b.admit(t0, Kind::Step, 7, false).is_err());
        // Other frames that compute nothing still run; an Equilibrium of the same seq is another frame.
        b.admit(t0, Kind::Equilibrium, 7, false).unwrap();
        b.settle(t0, Kind::Equilibrium, 7, false, false);
        b.admit(t0, Kind::Step, 7, false).unwrap();
    }

    #[test]
    fn a_legitimate_run_never_meets_the_budget() {
        // 50 transitions a second for six seconds, one frame in 2.4 at 120 Hz: far beyond the
        // turbulence script's 19 in a minute.
        let t0 = Instant::now();
        let mut b = Budget::new(t0);
        for k in 0..720u64 {
            let now = t0 + Duration::from_secs_f64(k as f64 / 120.0);
            let costly = k % 12 < 5;
            b.admit(now, Kind::Step, k, costly).unwrap();
            b.settle(now, Kind::Step, k, costly, false);
        }
        assert_eq!(b.denied(), 0);
    }
}
