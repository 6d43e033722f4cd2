"""A lockstep client of the flexsim daemon: one session, resend on a lost datagram.

Every request is resent every `resend_s` until its reply arrives or `timeout_s` has passed since
it was first sent; then the daemon is taken to be gone (DaemonError). Replies to anything but the
request in flight (duplicates, late answers to an earlier resend) are read and dropped, so loss,
duplication and reordering on the network change nothing but the time a frame takes.

How the client waits for a reply (`idle`) is chosen per run; it changes the CPU a run takes and
the latency of each frame, never what is sent, accepted or dropped:
- "block": sleep in poll() until the reply (or the resend time) comes. No CPU while waiting, but
  every reply costs a scheduler wake-up, some 50-100 us on the 2-core development machine: more
  than JSBSim's whole step (about 10 us).
- "spin": ask the socket again and again until the reply comes, up to the resend time. The reply
  is seen within a microsecond, but one core is busy for the whole run, waiting included.
- "spin-then-block" (the default): spin for `spin_us` after each send, then block. A lockstep run
  waits for its own reply only (the bridge has nothing else to do meanwhile), so spinning costs
  CPU and no work; the budget bounds that waste when the daemon is slow (a lost datagram, a
  stopped daemon). Busy only while replies come within the budget.

The four settings (resend_s, timeout_s, idle, spin_us) are one ClientOptions, passed whole from
the command line to the Client.
"""

import math
import random
import select
import socket
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Optional, Sequence

from . import wire

if TYPE_CHECKING:
    from .aircraft import Aircraft

# Equilibrium seqs live in the upper half of the u64 range: their replies can never be taken for
# a Step's (both are StepReply, matched by seq), and they increase over a session as the daemon
# requires (docs/protocol.md), across every coupled trim of a run.
EQUILIBRIUM_SEQ_BASE = 1 << 63

DEFAULT_RESEND_S = 0.1
DEFAULT_TIMEOUT_S = 5.0

IDLES = ("block", "spin", "spin-then-block")
DEFAULT_IDLE = "spin-then-block"
# A reply normally comes in 10-50 us; one that re-discretizes the flexible model (V or rho beyond
# 0.1 % of every flow condition the session keeps) takes 170-230 us (conf1 to conf3). The budget
# covers both with room for a slower or busier machine. Measured on conf1's turbulence when the
# daemon still re-discretized every fifth frame, at 330-420 us, 20000 frames, us a frame: block
# 139, a budget of 100 us 126, 300 us 123, 500 us 119, 1000 us 119, spin 120. It bounds the waste
# at 1 ms a resend when no reply comes.
DEFAULT_SPIN_US = 1000.0

_monotonic = time.monotonic


@dataclass(frozen=True)
class ClientOptions:
    """How a client talks to the daemon (the command line's --resend-s, --timeout-s, --idle,
    --spin-us): resend a request every `resend_s` without its reply, give up after `timeout_s`,
    wait for each reply as `idle` says, spinning `spin_us` first with spin-then-block. They change
    the time and CPU a run takes, never what it sends or accepts. ValueError, naming the fix, for
    values the client cannot use."""

    resend_s: float = DEFAULT_RESEND_S
    timeout_s: float = DEFAULT_TIMEOUT_S
    idle: str = DEFAULT_IDLE
    spin_us: float = DEFAULT_SPIN_US

    def __post_init__(self) -> None:
        if not (self.resend_s > 0 and self.timeout_s > 0):
            raise ValueError(f"resend_s = {self.resend_s} and timeout_s = {self.timeout_s} must be > 0")
        if self.idle not in IDLES:
            raise ValueError(f"idle strategy {self.idle!r}: expected one of {', '.join(IDLES)}")
        if not (math.isfinite(self.spin_us) and self.spin_us >= 0):
            raise ValueError(f"spin budget {self.spin_us:g} us: give a finite time >= 0 (0 with "
                             f"spin-then-block is block; spin spins up to each resend)")

    @property
    def spin_s(self) -> float:
        """The spin budget in seconds."""
        return self.spin_us * 1e-6


class DaemonError(Exception):
    """The daemon answered with an error, or could not be reached."""


class DaemonGone(DaemonError):
    """No reply within the timeout: the daemon stopped, or the network between is down."""


class Session:
    """One session with a flexsim daemon, whatever carries its datagrams: `open` it, then `step`
    (or `step_datagram`, the per-frame path) and `equilibrium`, then `close`. A transport is a
    subclass that sends a request and returns its reply (`_request`): Client over UDP,
    inprocess.InProcessClient to the daemon's core in this process. Both send the same bytes and
    take the same replies, so a run's numbers do not depend on the transport."""

    def __init__(self) -> None:
        self.token = 0
        self.n_modes = 0
        self.level: Optional[str] = None  # the open session's
        self._replies: Optional[wire.StepReplyReader] = None
        self.next_equilibrium_seq = EQUILIBRIUM_SEQ_BASE

    def _request(self, payload: bytes, accept: Optional[Callable[[wire.Reply], bool]],
                 what: Optional[str], step_seq: Optional[int] = None,
                 while_waiting: Optional[Callable[[], None]] = None) -> object:
        """The reply to `payload` that `accept` recognizes (see Client._request)."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def core_frame(self, plane: "Aircraft", eta_bound: float, control: bool) -> Optional[object]:
        """The frame loop's work done in the daemon's core, where the transport has one
        (inprocess.InProcessClient); None: the loop does it (lockstep.Lockstep)."""
        return None

    def open(self, conf: str, level: str, damping: Sequence[float], initial_equilibrium: bool,
             state: wire.FlightState, control: bool = False) -> wire.Welcome:
        """Opens the session (Hello, Welcome): aircraft `conf` at `level` with the modal dampings
        `damping` (none: the model's stable ones), its flexible state at zero or, with
        `initial_equilibrium`, at the static equilibrium of `state`; with `control`, the daemon's
        control law runs in it and every reply carries its surface commands."""
        nonce = random.getrandbits(64)
        msg = wire.hello(nonce, conf, level, damping, initial_equilibrium, state, control)
        welcome = self._request(msg, lambda r: getattr(r, "nonce", None) == nonce
                                or (isinstance(r, wire.Error) and r.token == 0), "the Hello")
        self.token, self.n_modes, self.level = welcome.token, welcome.n_modes, level
        self._replies = wire.StepReplyReader(welcome.n_modes, wire.N_SURFACES if control else 0)
        return welcome

    def _for_me(self, seq: int) -> Callable[[wire.Reply], bool]:
        return lambda r: getattr(r, "token", None) == self.token and getattr(r, "seq", None) == seq

    def step(self, seq: int, state: wire.FlightState) -> wire.StepReply:
        """Step `seq` of the session with the rigid state `state`: the loads at its time and those
        to apply over the coming frame. A seq already answered gets the same reply again."""
        if seq >= EQUILIBRIUM_SEQ_BASE:
            raise ValueError(f"Step seq {seq} is in the Equilibrium range (>= 2^63)")
        return self._request(wire.step(self.token, seq, state), self._for_me(seq), f"Step {seq}")

    def step_datagram(self, seq: int, datagram: bytes,
                      while_waiting: Optional[Callable[[], None]] = None) -> tuple:
        """Step `seq`, already packed by the caller (aircraft.Aircraft.step_datagram: the bytes of
        wire.step), with the reply flat, as wire.StepReplyReader.read returns it: the per-frame
        path, one pack and one unpack. `while_waiting` is called once the Step is sent."""
        if seq >= EQUILIBRIUM_SEQ_BASE:
            raise ValueError(f"Step seq {seq} is in the Equilibrium range (>= 2^63)")
        return self._request(datagram, None, None, seq, while_waiting)

    def equilibrium(self, state: wire.FlightState) -> wire.StepReply:
        """The static equilibrium of `state`; each call takes the session's next Equilibrium seq."""
        seq = self.next_equilibrium_seq
        self.next_equilibrium_seq += 1
        return self._request(wire.equilibrium(self.token, seq, state), self._for_me(seq),
                             f"Equilibrium {seq - EQUILIBRIUM_SEQ_BASE}")


def error_of(reply: "wire.Error") -> DaemonError:
    """The exception of a daemon's Error reply, worded as the command line prints it."""
    return DaemonError(f"flexsim daemon: {reply.message} (error {reply.code})")


class Client(Session):
    """One session with the daemon at (host, port) over UDP."""

    def __init__(self, host: str, port: int, options: ClientOptions = ClientOptions()) -> None:
        super().__init__()
        self.address = (host, port)
        self.options = options
        # A timeout shorter than one resend interval would never resend.
        self.resend_s, self.timeout_s = options.resend_s, max(options.timeout_s, options.resend_s)
        # How long to spin after each send: the three strategies are one loop.
        self._spin_for = {"block": 0.0, "spin": math.inf, "spin-then-block": options.spin_s}[options.idle]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # A connected socket reports "port unreachable" instead of waiting out the timeout.
        self.sock.connect(self.address)
        # Never blocking: poll() does the waiting, so that spinning and blocking share one loop.
        self.sock.settimeout(0)
        self._poll = select.poll()
        self._poll.register(self.sock, select.POLLIN)
        # Every reply is read into this one buffer: no allocation for a reply the fast path takes.
        self._buf = bytearray(wire.MAX_DATAGRAM)
        self._view = memoryview(self._buf)
        self.gone = False

    def _request(self, payload: bytes, accept: Optional[Callable[[wire.Reply], bool]],
                 what: Optional[str], step_seq: Optional[int] = None,
                 while_waiting: Optional[Callable[[], None]] = None) -> object:
        """Sends `payload` until a reply that `accept` recognizes arrives (others are dropped);
        `what` names the request in the error when none comes. `while_waiting` is called once,
        after the first send: work that needs no reply, done while the daemon computes it.

        With `step_seq`, the reply is returned flat (wire.StepReplyReader's tuple): the StepReply
        of this session's shape for that seq is taken by one unpack; any other datagram goes the
        general way (decode, accept), so what is accepted or dropped is the same either way. Then
        `accept` and `what` may be None, made from the seq only if needed (not per frame)."""
        poll, recv_into, buf = self._poll.poll, self.sock.recv_into, self._buf
        reader = self._replies if step_seq is not None else None
        spin_for = self._spin_for
        start = _monotonic()
        deadline = start + self.timeout_s
        while True:
            now = _monotonic()
            if now >= deadline:
                break
            try:
                self.sock.send(payload)
            except (ConnectionRefusedError, BlockingIOError):
                # An ICMP error from an earlier send, or (never seen on loopback) a full send
                # buffer: either way this send is lost, and the next resend may get through.
                pass
            if while_waiting is not None:
                while_waiting, work = None, while_waiting
                work()
            resend_at = min(now + self.resend_s, deadline)
            spin_until = now + spin_for
            while True:
                now = _monotonic()
                wait = resend_at - now
                if wait <= 0:
                    break
                # Spinning asks with a zero timeout: poll(0) costs 0.7 us a try here, a failed
                # non-blocking recv 2.8 us (Python raises an exception each time), so the reply
                # is seen sooner. poll rounds a timeout up to the next millisecond.
                if not poll(0 if now < spin_until else wait * 1000.0):
                    continue
                try:
                    n = recv_into(buf)
                except BlockingIOError:
                    continue
                except ConnectionRefusedError:
                    # Nobody listens (yet, or any more): wait out this interval, then resend.
                    time.sleep(max(resend_at - _monotonic(), 0))
                    break
                if reader is not None:
                    flat = reader.read(buf, n, self.token, step_seq)
                    if flat is not None:
                        return flat
                try:
                    reply = wire.decode_reply(bytes(self._view[:n]))
                except wire.VersionMismatch as e:
                    host, port = self.address
                    raise DaemonError(
                        f"flexsim daemon at {host}:{port} speaks protocol version {e.found}, this bridge "
                        f"{wire.VERSION}: run the flexsim and the bridge of the same release") from e
                except wire.WireError:
                    continue
                if accept is None:
                    accept = self._for_me(step_seq)
                if not accept(reply):
                    continue
                if isinstance(reply, wire.Error):
                    raise error_of(reply)
                return reply if step_seq is None else wire.step_reply_tuple(reply)
        self.gone = True
        host, port = self.address
        what = what or f"Step {step_seq}"
        if not self.token:
            raise DaemonGone(
                f"flexsim daemon at {host}:{port} is not reachable: no reply to {what} in "
                f"{self.timeout_s:g} s (resent every {self.resend_s:g} s). Start it with "
                f"`flexsim serve --bind {host}:{port}`, or run the script with `flexsim fly`, "
                f"which starts one.")
        raise DaemonGone(
            f"flexsim daemon at {host}:{port} stopped answering: no reply to {what} in "
            f"{self.timeout_s:g} s (resent every {self.resend_s:g} s); was it stopped or killed?")

    def close(self) -> None:
        """Best effort, one interval at most: the daemon expires an idle session by itself, and a
        run that lost its daemon must not wait a second timeout to exit."""
        if self.token and not self.gone:
            try:
                self.sock.send(wire.close(self.token))
                deadline = _monotonic() + self.resend_s
                while True:
                    wait = deadline - _monotonic()
                    if wait <= 0:
                        break
                    if not self._poll.poll(wait * 1000.0):
                        continue
                    try:
                        n = self.sock.recv_into(self._buf)
                    except BlockingIOError:
                        continue
                    reply = wire.decode_reply(bytes(self._view[:n]))
                    if isinstance(reply, wire.Closed) and reply.token == self.token:
                        break
            except (OSError, wire.WireError):
                pass
        self.token = 0
        self.sock.close()
