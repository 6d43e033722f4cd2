//! How a UDP end waits for its next datagram. In lockstep the reply to a frame comes back within
//! tens of microseconds, and a blocking receive spends most of a round trip in scheduler wake-ups
//! (65-120 us on loopback here, against 10-12 us when both ends poll). Polling a non-blocking
//! socket avoids them at the price of a busy core, so the choice is the run's: block, spin for a
//! while then block, or spin.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// How long `spin-then-block` polls before it blocks. In a lockstep run the next frame arrives
/// some 30 us after a reply (JSBSim's step and the bridge's work; budgets of 30 us and less were
/// measured too short), so a few hundred microseconds keep a fast run polling while an idle
/// daemon blocks almost at once (chosen with `flexsim bench`; README, Performance).
pub const DEFAULT_SPIN: Duration = Duration::from_micros(200);

/// A receiving end's idle strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Sleep in the kernel until a datagram arrives: no CPU while idle, a wake-up per datagram.
    Block,
    /// Poll for up to `spin`, then block: a busy core only while datagrams come that often.
    SpinThenBlock { spin: Duration },
    /// Poll without end: one core busy for as long as the end runs.
    Spin,
}

impl Default for WaitStrategy {
    fn default() -> Self {
        WaitStrategy::SpinThenBlock { spin: DEFAULT_SPIN }
    }
}

impl WaitStrategy {
    pub fn name(self) -> &'static str {
        match self {
            WaitStrategy::Block => "block",
            WaitStrategy::SpinThenBlock { .. } => "spin-then-block",
            WaitStrategy::Spin => "spin",
        }
    }

    /// The polling budget in microseconds (0 for block; spin has none, reported as None).
    pub fn spin_us(self) -> Option<u64> {
        match self {
            WaitStrategy::Block => Some(0),
            WaitStrategy::SpinThenBlock { spin } => Some(spin.as_micros().try_into().unwrap_or(u64::MAX)),
            WaitStrategy::Spin => None,
        }
    }
}

/// Receives from a std socket with an [`WaitStrategy`] strategy. `patience` bounds every call: it returns
/// `Ok(None)` when nothing came in that long, so the caller can look at its clock and its stop flag.
pub struct Receiver<'s> {
    socket: &'s UdpSocket,
    wait: WaitStrategy,
    patience: Duration,
    nonblocking: bool,
}

impl<'s> Receiver<'s> {
    pub fn new(socket: &'s UdpSocket, wait: WaitStrategy, patience: Duration) -> io::Result<Self> {
        let patience = patience.max(Duration::from_millis(1));
        socket.set_read_timeout(Some(patience))?;
        let nonblocking = wait != WaitStrategy::Block;
        socket.set_nonblocking(nonblocking)?;
        Ok(Receiver { socket, wait, patience, nonblocking })
    }

    pub fn recv_from(&mut self, buf: &mut [u8]) -> io::Result<Option<(usize, SocketAddr)>> {
        let spin = match self.wait {
            WaitStrategy::Block => Duration::ZERO,
            WaitStrategy::SpinThenBlock { spin } => spin.min(self.patience),
            WaitStrategy::Spin => self.patience,
        };
        if !spin.is_zero() {
            self.set_nonblocking(true)?;
            let until = Instant::now() + spin;
            loop {
                match self.socket.recv_from(buf) {
                    Ok(got) => return Ok(Some(got)),
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                    Err(e) => return Err(e),
                }
                if Instant::now() >= until {
                    break;
                }
                std::hint::spin_loop();
            }
            if self.wait == WaitStrategy::Spin {
                return Ok(None);
            }
        }
        self.set_nonblocking(false)?;
        match self.socket.recv_from(buf) {
            Ok(got) => Ok(Some(got)),
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// A datagram already waiting, or `Ok(None)` at once: how a busy loop drains the socket
    /// between the datagrams it serves.
    pub fn try_recv_from(&mut self, buf: &mut [u8]) -> io::Result<Option<(usize, SocketAddr)>> {
        self.set_nonblocking(true)?;
        match self.socket.recv_from(buf) {
            Ok(got) => Ok(Some(got)),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Only on a change: a mode switch is a system call, and a busy end never blocks.
    fn set_nonblocking(&mut self, on: bool) -> io::Result<()> {
        if self.nonblocking != on {
            self.socket.set_nonblocking(on)?;
            self.nonblocking = on;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_strategy_receives_and_returns_none_when_nothing_comes() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut buf = [0u8; 16];
        for idle in
            [WaitStrategy::Block, WaitStrategy::Spin, WaitStrategy::SpinThenBlock { spin: Duration::from_micros(100) }]
        {
            let mut r = Receiver::new(&rx, idle, Duration::from_millis(5)).unwrap();
            assert_eq!(r.recv_from(&mut buf).unwrap(), None, "{idle:?}");
            tx.send_to(b"abc", rx.local_addr().unwrap()).unwrap();
            let (n, from) = r.recv_from(&mut buf).unwrap().expect("the datagram");
            assert_eq!((&buf[..n], from), (&b"abc"[..], tx.local_addr().unwrap()), "{idle:?}");
            assert_eq!(r.try_recv_from(&mut buf).unwrap(), None, "{idle:?}");
            tx.send_to(b"de", rx.local_addr().unwrap()).unwrap();
            // Loopback delivers at once, but give a loaded machine a moment.
            let got = (0..1000).find_map(|_| {
                r.try_recv_from(&mut buf).unwrap().or_else(|| {
                    std::thread::sleep(Duration::from_millis(1));
                    None
                })
            });
            assert_eq!(got.map(|(n, _)| n), Some(2), "{idle:?}");
        }
    }
}
