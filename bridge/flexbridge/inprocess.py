"""The in-process transport: a session with the flexsim daemon's own core (flexbridge._core, the
Rust `Sessions` of `flexsim serve`) compiled into this package, with no socket between.

Each request is the datagram a UDP client would send and each reply the bytes the daemon would
answer, so a run flies the same numbers as over UDP, bit for bit (bridge/tests/test_inprocess.py
holds the CSVs of both to each other); what goes is the round trip, the kernel's part of every
frame. Nothing is lost or reordered in a call, so there is no resend and no timeout.
"""

from typing import Callable, Optional

from . import wire
from .aircraft import Aircraft
from .client import DaemonError, Session, error_of
from .errors import BridgeError

try:
    from . import _core
except ImportError as e:  # a source tree without the built extension
    _core = None
    _CORE_MISSING = str(e)

# What a core frame's advance(seq) did (bridge/src/lib.rs): everything (0), everything with an
# |eta_i| past the bound, nothing as a load or command is not finite, nothing as the reply is
# not the frame's StepReply, nothing as there was no reply.
CORE_DONE, CORE_ETA_PASSED, CORE_UNCHECKED, CORE_REFUSED, CORE_NO_REPLY = (
    (_core.DONE, _core.ETA_PASSED, _core.UNCHECKED, _core.REFUSED, _core.NO_REPLY) if _core else range(5))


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
    and the frame loop's in-process half (`core_frame`)."""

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

    def core_frame(self, plane: Aircraft, eta_bound: float, control: bool) -> "_core.Frame":
        """The open session's frame in the core (`_core.Frame`): `advance(seq)` reads the state
        through `plane`'s getters, exchanges Step `seq` and sets the loads (and, with `control`,
        the law's commands) through its setters; `eta_bound` is the watch's (inf: none)."""
        return self._core.frame(self.token, plane.state_reads, plane.load_writes,
                                plane.command_setters if control else [], eta_bound)

    def refused(self, seq: int, reply: bytes) -> None:
        """Raises the error of `reply`, Step `seq`'s answer that the core's frame did not take."""
        self._request(b"", None, None, seq, None, reply)

    def close(self) -> None:
        """Closes the session in the core (its memory freed); idempotent."""
        if self.token and not self.closed:
            self._exchange(wire.close(self.token))
        self.token = 0
        self.closed = True
