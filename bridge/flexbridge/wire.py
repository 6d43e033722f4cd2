"""The flexsim UDP protocol, version 2 (docs/protocol.md), with the standard library's struct.

Every message is `magic, version, kind` then the fields of that kind, little-endian, fixed width.
Every kind can be encoded and decoded (the bridge sends requests and reads replies; tests play
the daemon's side too); tests/fixtures/wire/ holds the bytes both this and src/serve/wire.rs must make.
The per-frame path works on flat tuples instead of dataclasses; their layouts are named here
(STATE_*, REPLY_*), so that no other module indexes them by number.
"""

import struct
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple, Union

MAGIC = 0x53584C46  # b"FLXS"
VERSION = 3
MAX_DATAGRAM = 1024

HELLO, STEP, EQUILIBRIUM, CLOSE, WELCOME, STEP_REPLY, CLOSED, ERROR = range(8)

LEVELS = {"rigid": 0, "quasi-static": 1, "dynamic": 2}

_HEADER = struct.Struct("<IHI")
# The FlightState's 18 reals in wire order (FlightState's fields), and where they sit in its flat
# tuple (FlightState.unpack, step_state, aircraft.Aircraft.state_values).
N_STATE = 18
N_SURFACES = 8
STATE_V, STATE_RHO, STATE_ALPHA, STATE_BETA = range(4)
STATE_SURFACES = slice(9, 9 + N_SURFACES)
STATE_DT = 9 + N_SURFACES
_STATE = struct.Struct(f"<{N_STATE}d")
_U64 = struct.Struct("<Q")
# A whole Step datagram: header, token, seq, the FlightState's 18 reals in order. The bridge
# packs one per frame from JSBSim's properties in one call (aircraft.Aircraft.step_datagram); the
# bytes are those of `step`.
STEP_DATAGRAM = struct.Struct(f"<IHIQQ{N_STATE}d")
STEP_STATE_OFFSET = STEP_DATAGRAM.size - _STATE.size


class WireError(Exception):
    """A datagram that is not a valid message of this protocol version."""


class VersionMismatch(WireError):
    """A flexsim datagram of another protocol version: the peer is of another release."""

    def __init__(self, found: int) -> None:
        super().__init__(f"protocol version {found}, this bridge speaks {VERSION}")
        self.found = found


@dataclass
class FlightState:
    """The rigid state of one frame, SI (radians, m/s, kg/m^3, s)."""

    v_m_s: float
    rho_kg_m3: float
    alpha_rad: float
    beta_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    alpha_dot_rad_s: float
    beta_dot_rad_s: float
    surfaces_rad: Sequence[float]  # dei deo dasi daso daai daao drl dru
    dt_s: float

    def pack(self) -> bytes:
        return _STATE.pack(self.v_m_s, self.rho_kg_m3, self.alpha_rad, self.beta_rad, self.p_rad_s,
                           self.q_rad_s, self.r_rad_s, self.alpha_dot_rad_s, self.beta_dot_rad_s,
                           *self.surfaces_rad, self.dt_s)

    @classmethod
    def unpack(cls, values: Sequence[float]) -> "FlightState":
        """The FlightState of its 18 values in wire order (STATE_*)."""
        v = list(values)
        return cls(*v[:STATE_SURFACES.start], surfaces_rad=v[STATE_SURFACES], dt_s=v[STATE_DT])


@dataclass
class Hello:
    nonce: int
    conf: str
    level: int  # 0 rigid, 1 quasi-static, 2 dynamic
    damping: List[float]
    initial: int  # 0 zero, 1 static equilibrium
    state: FlightState
    control: int = 0  # 0 no law, 1 the daemon's control law


@dataclass
class Step:
    token: int
    seq: int
    state: FlightState


@dataclass
class Equilibrium:
    token: int
    seq: int
    state: FlightState


@dataclass
class Close:
    token: int


@dataclass
class Welcome:
    nonce: int
    token: int
    n_modes: int
    idle_timeout_s: float


@dataclass
class StepReply:
    token: int
    seq: int
    loads: List[float]  # dL (N), dY (N), dRoll, dM, dN (N m) at the frame's time t_k
    loads_next: List[float]  # the loads to apply over the coming frame (predicted for t_(k+1))
    eta: List[float] = field(default_factory=list)
    eta_dot: List[float] = field(default_factory=list)
    # The control law's command of each surface (rad, SURFACES order); empty without a law.
    commands: List[float] = field(default_factory=list)


@dataclass
class Closed:
    token: int


@dataclass
class Error:
    token: int
    seq: int
    code: int
    message: str


# Any message, and the daemon's replies among them.
Message = Union[Hello, Step, Equilibrium, Close, Welcome, StepReply, Closed, Error]
Reply = Union[Welcome, StepReply, Closed, Error]


def _header(kind: int) -> bytes:
    return _HEADER.pack(MAGIC, VERSION, kind)


def _string(s: str) -> bytes:
    b = s.encode("utf-8")
    return _U64.pack(len(b)) + b


def _reals(xs: Sequence[float]) -> bytes:
    return _U64.pack(len(xs)) + struct.pack(f"<{len(xs)}d", *xs)


def hello(nonce: int, conf: str, level: str, damping: Sequence[float], initial_equilibrium: bool,
          state: FlightState, control: bool = False) -> bytes:
    """`control`: run the daemon's control law (`flexsim serve --control`) in this session."""
    if level not in LEVELS:
        raise ValueError(f"level {level!r}: expected one of {', '.join(LEVELS)}")
    return (_header(HELLO) + _U64.pack(nonce) + _string(conf) + struct.pack("<B", LEVELS[level])
            + _reals(damping) + struct.pack("<B", 1 if initial_equilibrium else 0) + state.pack()
            + struct.pack("<B", 1 if control else 0))


def step(token: int, seq: int, state: FlightState) -> bytes:
    return _header(STEP) + struct.pack("<QQ", token, seq) + state.pack()


def step_state(datagram: bytes) -> tuple:
    """The FlightState values of a Step (or Equilibrium) datagram, in order, as sent."""
    return _STATE.unpack_from(datagram, STEP_STATE_OFFSET)


def equilibrium(token: int, seq: int, state: FlightState) -> bytes:
    return _header(EQUILIBRIUM) + struct.pack("<QQ", token, seq) + state.pack()


def close(token: int) -> bytes:
    return _header(CLOSE) + _U64.pack(token)


def welcome(nonce: int, token: int, n_modes: int, idle_timeout_s: float) -> bytes:
    return _header(WELCOME) + struct.pack("<QQId", nonce, token, n_modes, idle_timeout_s)


def step_reply(token: int, seq: int, loads: Sequence[float], loads_next: Sequence[float],
               eta: Sequence[float], eta_dot: Sequence[float], commands: Sequence[float] = ()) -> bytes:
    return (_header(STEP_REPLY) + struct.pack("<QQ5d5d", token, seq, *loads, *loads_next)
            + _reals(eta) + _reals(eta_dot) + _reals(commands))


# Where the fields of a StepReply sit in its flat tuple (step_reply_tuple, StepReplyReader.read):
# magic, version, kind, token, seq, the 5 loads, the 5 loads_next, len(eta), eta...,
# len(eta_dot), eta_dot..., len(commands), commands...
N_LOADS = 5
REPLY_MAGIC, REPLY_VERSION, REPLY_KIND, REPLY_TOKEN, REPLY_SEQ = range(5)
REPLY_LOADS = slice(REPLY_SEQ + 1, REPLY_SEQ + 1 + N_LOADS)
REPLY_LOADS_NEXT = slice(REPLY_LOADS.stop, REPLY_LOADS.stop + N_LOADS)
REPLY_N_ETA = REPLY_LOADS_NEXT.stop  # len(eta); eta follows, then len(eta_dot) and eta_dot


def reply_eta(t: tuple) -> tuple:
    """eta of a flat StepReply."""
    return t[REPLY_N_ETA + 1:REPLY_N_ETA + 1 + t[REPLY_N_ETA]]


def reply_eta_dot(t: tuple) -> tuple:
    """eta_dot of a flat StepReply."""
    at = REPLY_N_ETA + 1 + t[REPLY_N_ETA]
    return t[at + 1:at + 1 + t[at]]


def reply_commands(t: tuple) -> tuple:
    """The control law's commands of a flat StepReply (empty without a law)."""
    at = REPLY_N_ETA + 1 + t[REPLY_N_ETA]
    at += 1 + t[at]
    return t[at + 1:]


def step_reply_tuple(msg: StepReply) -> tuple:
    """A StepReply flat, in wire order, as StepReplyReader.read returns it (REPLY_*)."""
    return (MAGIC, VERSION, STEP_REPLY, msg.token, msg.seq, *msg.loads, *msg.loads_next,
            len(msg.eta), *msg.eta, len(msg.eta_dot), *msg.eta_dot, len(msg.commands), *msg.commands)


def step_reply_from_tuple(t: tuple) -> StepReply:
    """The StepReply of a flat one: step_reply_tuple's inverse."""
    return StepReply(t[REPLY_TOKEN], t[REPLY_SEQ], list(t[REPLY_LOADS]), list(t[REPLY_LOADS_NEXT]),
                     list(reply_eta(t)), list(reply_eta_dot(t)), list(reply_commands(t)))


class StepReplyReader:
    """The StepReply of one session, read by one precompiled unpack: a session's replies all have
    its n_modes etas and eta_dots and its n_commands commands (8 with a control law, else 0), so
    their layout is fixed, and decoding one the general way (a
    dataclass, a struct per field) would cost as much as JSBSim's whole step.

    `read` takes only that exact shape for the expected token and seq; anything else (an Error, a
    reply to another seq, another length, a malformed datagram) is None, for the caller to decode
    the general way, so that what is accepted, dropped or refused is what `decode_reply` says."""

    def __init__(self, n_modes: int, n_commands: int = 0) -> None:
        self.n_modes, self.n_commands = n_modes, n_commands
        self.struct = struct.Struct(f"<IHIQQ{N_LOADS}d{N_LOADS}dQ{n_modes}dQ{n_modes}dQ{n_commands}d")
        self.size = self.struct.size
        # Everything `read` uses is a local of this closure: it runs once a frame.
        size, unpack, n = self.size, self.struct.unpack_from, n_modes
        at_seq, at_token, at_magic, at_version, at_kind = (REPLY_SEQ, REPLY_TOKEN, REPLY_MAGIC,
                                                           REPLY_VERSION, REPLY_KIND)
        at_n_eta, at_n_eta_dot = REPLY_N_ETA, REPLY_N_ETA + 1 + n_modes
        at_n_commands, n_cmd = REPLY_N_ETA + 2 + 2 * n_modes, n_commands
        magic, version, kind = MAGIC, VERSION, STEP_REPLY

        def read(data, length: int, token: int, seq: int) -> Optional[tuple]:
            """The first `length` bytes of `data` as step_reply_tuple's flat tuple, or None."""
            if length != size:
                return None
            t = unpack(data)
            if (t[at_seq] == seq and t[at_token] == token and t[at_magic] == magic
                    and t[at_version] == version and t[at_kind] == kind and t[at_n_eta] == n
                    and t[at_n_eta_dot] == n and t[at_n_commands] == n_cmd):
                return t
            return None

        self.read = read


def closed(token: int) -> bytes:
    return _header(CLOSED) + _U64.pack(token)


def error(token: int, seq: int, code: int, message: str) -> bytes:
    return _header(ERROR) + struct.pack("<QQH", token, seq, code) + _string(message)


class _Reader:
    def __init__(self, data: bytes, offset: int) -> None:
        self.data, self.at = data, offset

    def take(self, fmt: str) -> Tuple:
        s = struct.Struct("<" + fmt)
        if self.at + s.size > len(self.data):
            raise WireError("truncated datagram")
        values = s.unpack_from(self.data, self.at)
        self.at += s.size
        return values

    def reals(self) -> List[float]:
        (n,) = self.take("Q")
        if n > MAX_DATAGRAM:
            raise WireError(f"length {n} is absurd")
        return list(self.take(f"{n}d")) if n else []

    def string(self) -> str:
        (n,) = self.take("Q")
        if self.at + n > len(self.data):
            raise WireError("truncated string")
        try:
            s = self.data[self.at:self.at + n].decode("utf-8")
        except UnicodeDecodeError as e:
            raise WireError(f"string is not UTF-8: {e}") from None
        self.at += n
        return s

    def done(self) -> None:
        if self.at != len(self.data):
            raise WireError(f"{len(self.data) - self.at} trailing bytes")


def decode(data: bytes) -> "Message":
    """Any message of protocol version 3, as its dataclass; WireError for anything else."""
    if len(data) > MAX_DATAGRAM:
        raise WireError(f"datagram of {len(data)} bytes is longer than the {MAX_DATAGRAM} allowed")
    if len(data) < _HEADER.size:
        raise WireError(f"datagram of {len(data)} bytes is shorter than the header")
    magic, version, kind = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError(f"wrong magic 0x{magic:08x}")
    if version != VERSION:
        raise VersionMismatch(version)
    r = _Reader(data, _HEADER.size)
    if kind == HELLO:
        (nonce,) = r.take("Q")
        conf = r.string()
        (level,) = r.take("B")
        damping = r.reals()
        (initial,) = r.take("B")
        state = FlightState.unpack(r.take(f"{N_STATE}d"))
        (control,) = r.take("B")
        msg = Hello(nonce, conf, level, damping, initial, state, control)
    elif kind in (STEP, EQUILIBRIUM):
        token, seq = r.take("QQ")
        msg = (Step if kind == STEP else Equilibrium)(token, seq, FlightState.unpack(r.take(f"{N_STATE}d")))
    elif kind == CLOSE:
        msg = Close(*r.take("Q"))
    elif kind == WELCOME:
        msg = Welcome(*r.take("QQId"))
    elif kind == STEP_REPLY:
        token, seq = r.take("QQ")
        loads, loads_next = list(r.take("5d")), list(r.take("5d"))
        msg = StepReply(token, seq, loads, loads_next, r.reals(), r.reals(), r.reals())
    elif kind == CLOSED:
        msg = Closed(*r.take("Q"))
    elif kind == ERROR:
        token, seq, code = r.take("QQH")
        msg = Error(token, seq, code, r.string())
    else:
        raise WireError(f"unknown message kind {kind}")
    r.done()
    return msg


def decode_reply(data: bytes) -> "Reply":
    """A daemon reply: Welcome, StepReply, Closed or Error."""
    msg = decode(data)
    if not isinstance(msg, (Welcome, StepReply, Closed, Error)):
        raise WireError(f"{type(msg).__name__} is a request, not a reply")
    return msg
