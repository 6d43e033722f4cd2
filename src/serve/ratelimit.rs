//! The log's rate limiter, shared by the lockstep daemon and the native listener: every log line
//! a peer can cause goes through it, so that no sender (nor many spoofed ones) can flood the log.
//! Per key (the daemon's peer; the listener's source and kind of message) one line per
//! [`WARN_INTERVAL`], [`MAX_WARNINGS_PER_INTERVAL`] lines per interval from all keys together,
//! and the rest counted into summary lines that are limited too (one per key that was logged, and
//! one line an interval for everything beyond the budget).

use std::collections::HashMap;
use std::fmt::Display;
use std::hash::Hash;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use tracing::warn;

/// At most one warning per key per interval, so that a misbehaving client cannot flood the log.
pub(crate) const WARN_INTERVAL: Duration = Duration::from_secs(1);
/// Bounds the rate limiter's memory when datagrams come from very many addresses.
pub(crate) const MAX_WARN_PEERS: usize = 4096;
/// At most this many warnings per interval from all keys together: spoofed source addresses
/// each pass the per-key limit, and must not flood the log either.
pub(crate) const MAX_WARNINGS_PER_INTERVAL: u32 = 64;

/// When a key was last logged, and how many of its lines were not logged since.
pub(crate) struct Muted {
    pub(crate) since: Instant,
    pub(crate) suppressed: u64,
}

pub(crate) struct Warnings<K = SocketAddr> {
    pub(crate) peers: HashMap<K, Muted>,
    /// Lines not logged for the global budget, or from keys the table had no room for.
    pub(crate) unlisted: u64,
    /// The start of the current budget interval and the lines logged in it.
    window: Option<(Instant, u32)>,
    /// When the line about `unlisted` was last logged: it is limited like the rest.
    summarized: Option<Instant>,
    /// Lines logged, for tests.
    pub(crate) lines: u64,
}

impl<K> Default for Warnings<K> {
    fn default() -> Self {
        Warnings { peers: HashMap::new(), unlisted: 0, window: None, summarized: None, lines: 0 }
    }
}

impl<K: Hash + Eq + Copy + Display> Warnings<K> {
    /// Whether a line of `key` may be logged at `now`: `Some` of how many of its lines were not
    /// logged since its last one (the caller says so on the line), or `None` (counted, not logged).
    pub(crate) fn admit(&mut self, now: Instant, key: K) -> Option<u64> {
        if !self.within_budget(now) {
            self.unlisted += 1;
            return None;
        }
        let full = self.peers.len() >= MAX_WARN_PEERS;
        let suppressed = match self.peers.get_mut(&key) {
            Some(m) if now.saturating_duration_since(m.since) < WARN_INTERVAL => {
                m.suppressed += 1;
                return None;
            }
            Some(m) => std::mem::replace(m, Muted { since: now, suppressed: 0 }).suppressed,
            None if full => {
                self.unlisted += 1;
                return None;
            }
            None => {
                self.peers.insert(key, Muted { since: now, suppressed: 0 });
                0
            }
        };
        self.spend(now);
        Some(suppressed)
    }

    /// Whether a line that belongs to no key (a session opened or closed) may be logged at
    /// `now`, within the same budget; if not, it is counted in the summary.
    pub(crate) fn admit_any(&mut self, now: Instant) -> bool {
        if self.within_budget(now) {
            self.spend(now);
            true
        } else {
            self.unlisted += 1;
            false
        }
    }

    fn within_budget(&self, now: Instant) -> bool {
        match self.window {
            Some((start, logged)) => {
                now.saturating_duration_since(start) >= WARN_INTERVAL || logged < MAX_WARNINGS_PER_INTERVAL
            }
            None => true,
        }
    }

    fn spend(&mut self, now: Instant) {
        self.lines += 1;
        self.window = match self.window {
            Some((start, logged)) if now.saturating_duration_since(start) < WARN_INTERVAL => Some((start, logged + 1)),
            _ => Some((now, 1)),
        };
    }

    /// Forgets the keys quiet for an interval, saying how many of their lines were not logged,
    /// and at most once an interval how many lines the budget or the table's size kept out.
    pub(crate) fn prune(&mut self, now: Instant) {
        let mut held = Vec::new();
        self.peers.retain(|peer, m| {
            let quiet = now.saturating_duration_since(m.since) >= WARN_INTERVAL;
            if quiet && m.suppressed > 0 {
                held.push((*peer, m.suppressed));
            }
            !quiet
        });
        // The per-key counts within the budget too: up to 4096 keys may go quiet at once.
        for (peer, suppressed) in held {
            if self.within_budget(now) {
                self.spend(now);
                warn!(%peer, suppressed, "further errors from this peer were not logged");
            } else {
                self.unlisted += suppressed;
            }
        }
        // Once per interval: the daemon's expiry sweep runs on every Hello while its table is full.
        let due = self.summarized.is_none_or(|t| now.saturating_duration_since(t) >= WARN_INTERVAL);
        if self.unlisted > 0 && due {
            self.lines += 1;
            warn!(
                suppressed = self.unlisted,
                "log lines beyond the rate limit (too many peers or too many lines) were not logged"
            );
            self.unlisted = 0;
            self.summarized = Some(now);
        }
    }
}
