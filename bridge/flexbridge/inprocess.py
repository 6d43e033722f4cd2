"""The in-process transport: a session with the flexsim daemon's own core (flexbridge._core, the
Rust `Sessions` of `flexsim serve`) compiled into this package, with no socket between.

Each request is the datagram a UDP client would send and each reply the bytes the daemon would
answer, so a run flies the same numbers as over UDP, bit for bit (bridge/tests/test_inprocess.py
holds the CSVs of both to each other); what goes is the round trip, the kernel's part of every
frame. Nothing is lost or reordered in a call, so there is no resend and no timeout.
"""

from typing import Callable, Optional, Sequence

from . import wire
from .client import EQUILIBRIUM_SEQ_BASE, DaemonError, Session, error_of
from .errors import BridgeError

try:
    from . import _core
except ImportError as e:  # a source tree without the built extension
    _core = None
    _CORE_MISSING = str(e)


def core_daemon(aircraft_dir: str, cache_tolerance: Optional[float] = None,
                cached_flows: Optional[int] = None, control_law: Optional[str] = None) -> "_core.Daemon":
    """The daemon's core for the configurations under `aircraft_dir`, its cache and control law
    as `flexsim fly` sets them (--cache-tolerance, --cached-flows, --control); BridgeError, naming
    the fix, when the package has no compiled core or an option is wrong."""
    if _core is None:
        raise BridgeError(f"flexbridge has no compiled core ({_CORE_MISSING}): install the package "
                          f"with `pip install ./bridge` (or `make venv`), which builds it, or use "
                          f"transport=\"udp\"")
    if _core.PROTOCOL_VERSION != wire.VERSION:
        raise BridgeError(f"flexbridge's compiled core speaks protocol version {_core.PROTOCOL_VERSION}, "
                          f"its Python {wire.VERSION}: reinstall the package (`pip install ./bridge`)")
    try:
        return _core.Daemon(aircraft_dir, cache_tolerance, cached_flows, control_law)
    except _core.CoreError as e:
        raise BridgeError(str(e)) from None


class InProcessClient(Session):
    """One session with a daemon core in this process (`core_daemon`); the methods of Session,
    but `step_datagram` takes the frame's state values, not their datagram (`takes_values`)."""

    takes_values = True

    def __init__(self, daemon: "_core.Daemon") -> None:
        super().__init__()
        self._core, self._exchange = daemon, daemon.exchange
        self.closed = False

    def _request(self, payload: bytes, accept: Optional[Callable[[wire.Reply], bool]],
                 what: Optional[str], step_seq: Optional[int] = None,
                 while_waiting: Optional[Callable[[], None]] = None, reply: Optional[bytes] = None) -> object:
        """The reply to `payload` (`reply`: already exchanged), flat for a Step (as Client's);
        `while_waiting` runs after the exchange."""
        if self.closed:
            raise BridgeError("this session is closed: open a new one")
        if reply is None:
            reply = self._exchange(payload)
        if while_waiting is not None:
            while_waiting()
        what = what or f"Step {step_seq}"
        if reply is None:
            raise DaemonError(f"flexsim daemon: no reply to {what}")
        if step_seq is not None:
            flat = self._replies.read(reply, len(reply), self.token, step_seq)
            if flat is not None:
                return flat
        decoded = wire.decode_reply(reply)
        if isinstance(decoded, wire.Error):
            raise error_of(decoded)
        if accept is None:
            accept = self._for_me(step_seq)
        if not accept(decoded):
            raise DaemonError(f"flexsim daemon: answered {what} with a {type(decoded).__name__}")
        return decoded if step_seq is None else wire.step_reply_tuple(decoded)

    def open(self, *args, **kwargs) -> wire.Welcome:
        """Session.open, then the per-frame path made for this session (`_step_path`)."""
        welcome = super().open(*args, **kwargs)
        self.step_datagram = self._step_path()
        return welcome

    def _step_path(self) -> Callable[..., tuple]:
        """step_datagram for the open session, as a closure over its token: a frame is one call
        into the core (`_core.Daemon.step`: the Step datagram made of the 18 state values, its
        exchange and the reply's unpacking, in Rust; the same bytes as a Python pack and unpack,
        some 3 us less). Anything but this session's StepReply of that seq (an Error) goes the
        general way."""
        core_step, token, general = self._core.step, self.token, self._request
        limit = EQUILIBRIUM_SEQ_BASE

        def step_datagram(seq: int, state: Sequence[float],
                          while_waiting: Optional[Callable[[], None]] = None) -> tuple:
            """Step `seq` of the rigid state `state` (Aircraft.state_values: 18 values, wire
            order), its reply flat; `while_waiting` runs after it."""
            if self.closed or seq >= limit:
                return Session.step_datagram(self, seq, wire.step(token, seq, wire.FlightState.unpack(state)),
                                             while_waiting)
            flat = core_step(token, seq, state)
            if while_waiting is not None:
                while_waiting()
            if type(flat) is tuple:
                return flat
            if flat is None:
                raise DaemonError(f"flexsim daemon: no reply to Step {seq}")
            return general(b"", None, None, seq, None, flat)

        return step_datagram

    def close(self) -> None:
        """Closes the session in the core (its memory freed); idempotent."""
        if self.token and not self.closed:
            self._exchange(wire.close(self.token))
        self.token = 0
        self.closed = True
