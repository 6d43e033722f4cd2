"""The JSBSim properties of a flexsim aircraft the bridge reads and writes, bound once as nodes,
with their units: the per-frame functions that read the rigid state (in SI, in wire order), pack
it as a Step, set the daemon's loads and read what the CSV line takes beside the state."""

import math
from typing import TYPE_CHECKING, Any, Callable, List, Sequence, Tuple

from . import wire
from .errors import BridgeError
from .conversions import FT_M, G0_FT_S2, LBF_FT_N_M, LBF_N, SLUG_FT3_KG_M3

if TYPE_CHECKING:  # only fdm.py imports jsbsim: it must set JSBSIM_DEBUG first
    import jsbsim

SURFACES = ["dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"]
# The incremental loads: (external-reaction magnitude property, SI to JSBSim unit factor).
LOAD_PROPERTIES = [
    ("external_reactions/flex-lift/magnitude", 1.0 / LBF_N),
    ("external_reactions/flex-side/magnitude", 1.0 / LBF_N),
    ("external_reactions/flex-roll/magnitude-lbsft", 1.0 / LBF_FT_N_M),
    ("external_reactions/flex-pitch/magnitude-lbsft", 1.0 / LBF_FT_N_M),
    ("external_reactions/flex-yaw/magnitude-lbsft", 1.0 / LBF_FT_N_M),
]
LOAD_NAMES = ["dL", "dY", "dRoll", "dM", "dN"]

# What row_reads returns, in order: time (s), p q r (rad/s), phi theta psi (rad), h (m), nz and
# ny (g), throttle; the slice is the run the CSV line takes in one piece, between the state's beta
# and its surfaces.
ROW_READS = ("time_s", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad", "theta_rad", "psi_rad", "h_m",
             "nz_g", "ny_g", "throttle")
READ_TIME = ROW_READS.index("time_s")
READ_RATES_TO_NY = slice(ROW_READS.index("p_rad_s"), ROW_READS.index("ny_g") + 1)
READ_THROTTLE = ROW_READS.index("throttle")

# A property node of JSBSim's property tree (jsbsim.FGPropertyNode).
Node = Any


class Aircraft:
    """The JSBSim properties the bridge reads and writes, as cached nodes (no lookups per frame).

    The per-frame work is four functions made once over the nodes' bound getters and setters
    (`_frame_functions`): `state_values`, `step_datagram`, `set_loads`, `row_reads`. A frame then
    costs no property lookup, no attribute lookup and no object but the datagram, the reply's
    tuple and the CSV line. The general path (a FlightState, then wire.step, decode_reply's
    dataclass and struct per field, set_loads by zip) cost some 18 us a frame, more than JSBSim's
    whole step (10 us); this one costs about 3.5 us."""

    def __init__(self, fdm: "jsbsim.FGFDMExec") -> None:
        self.fdm = fdm
        pm = fdm.get_property_manager()

        def node(name: str) -> Node:
            n = pm.get_node(name, False)
            if n is None:
                raise BridgeError(f"aircraft {fdm.get_model_name()!r} has no property {name}: "
                                  f"is it a flexsim aircraft (aircraft/confN/confN.xml, made by "
                                  f"`flexsim gen-aircraft`)?")
            return n

        self.vt, self.rho = node("velocities/vt-fps"), node("atmosphere/rho-slugs_ft3")
        self.alpha, self.beta = node("aero/alpha-rad"), node("aero/beta-rad")
        # The flexible model sees the air-relative rates (turbulence included); the CSV the body rates.
        self.p_aero, self.q_aero, self.r_aero = (node(f"velocities/{a}-aero-rad_sec") for a in "pqr")
        self.p, self.q, self.r = (node(f"velocities/{a}-rad_sec") for a in "pqr")
        # The rates the aircraft's rigid aerodynamics use: this frame's (aero/alphadot-rad_sec is
        # the frame before's; docs/conventions.md, Aerodynamics).
        self.alpha_dot = node("aero/flexsim/alphadot-rad_sec")
        self.beta_dot = node("aero/flexsim/betadot-rad_sec")
        self.phi, self.theta, self.psi = (node(f"attitude/{a}-rad") for a in ("phi", "theta", "psi"))
        # JSBSim's accelerations/Nz and Ny divide forces of the frame before by the mass (its
        # FGAuxiliary runs before the forces are summed): the CSV's nz and ny are this frame's.
        self.h, self.fy, self.fz = node("position/h-sl-ft"), node("forces/fby-total-lbs"), node("forces/fbz-total-lbs")
        self.mass = node("inertia/mass-slugs")
        self.time = node("simulation/sim-time-sec")
        self.surfaces: List[Node] = [node(f"fcs/{s}-rad") for s in SURFACES]
        # The pilot's throttle: the engine position is it times the density lapse (docs/conventions.md).
        self.throttle = node("fcs/throttle-cmd-norm")
        self.loads: List[Tuple[Node, float]] = [(node(name), factor) for name, factor in LOAD_PROPERTIES]
        self.trim_completed = node("simulation/trim-completed")
        # A control law's commands (the actuators' inputs) and the actuators' outputs.
        self.commands: List[Node] = [node(f"fcs/{s}-cmd-rad") for s in SURFACES]
        self.actuators: List[Node] = [node(f"fcs/{s}-act-rad") for s in SURFACES]
        # The state's 18 values in wire order, each getter() * scale (SI), and the loads' setters
        # with their SI to JSBSim factors: what the frame functions and the in-process core's
        # frame (inprocess.InProcessClient.core_frame) read and write.
        get = lambda n: n.get_double_value
        self.state_reads: List[Tuple[Callable[[], float], float]] = [
            (get(self.vt), FT_M), (get(self.rho), SLUG_FT3_KG_M3), (get(self.alpha), 1.0), (get(self.beta), 1.0),
            *((get(n), 1.0) for n in (self.p_aero, self.q_aero, self.r_aero, self.alpha_dot, self.beta_dot)),
            *((get(n), 1.0) for n in self.surfaces), (fdm.get_delta_t, 1.0)]
        self.load_writes: List[Tuple[Callable[[float], None], float]] = [
            (n.set_double_value, factor) for n, factor in self.loads]
        self.command_setters: List[Callable[[float], None]] = [n.set_double_value for n in self.commands]
        self.state_values, self.step_datagram, self.set_loads, self.row_reads = _frame_functions(self)
        self.set_commands, self.actuator_reads = _control_functions(self)

    def flight_state(self) -> wire.FlightState:
        """The rigid state of this frame, SI, as the daemon takes it."""
        return wire.FlightState.unpack(self.state_values())


FrameFunctions = Tuple[Callable[[], tuple], Callable[[int, int], bytes],
                       Callable[[Sequence[float]], None], Callable[[], tuple]]


def _frame_functions(plane: Aircraft) -> FrameFunctions:
    """The Aircraft's per-frame functions, closures over its nodes' bound methods."""
    get = lambda n: n.get_double_value
    vt, rho, alpha, beta = get(plane.vt), get(plane.rho), get(plane.alpha), get(plane.beta)
    p_aero, q_aero, r_aero = get(plane.p_aero), get(plane.q_aero), get(plane.r_aero)
    alpha_dot, beta_dot = get(plane.alpha_dot), get(plane.beta_dot)
    dei, deo, dasi, daso, daai, daao, drl, dru = map(get, plane.surfaces)
    dt = plane.fdm.get_delta_t
    time_s, p, q, r = get(plane.time), get(plane.p), get(plane.q), get(plane.r)
    phi, theta, psi = get(plane.phi), get(plane.theta), get(plane.psi)
    h, fy, fz, mass, throttle = get(plane.h), get(plane.fy), get(plane.fz), get(plane.mass), get(plane.throttle)
    (set_l, f_l), (set_y, f_y), (set_roll, f_roll), (set_m, f_m), (set_n, f_n) = plane.load_writes
    pack = wire.STEP_DATAGRAM.pack
    magic, version, kind = wire.MAGIC, wire.VERSION, wire.STEP
    isfinite = math.isfinite
    reads = plane.state_reads

    def state_values() -> tuple:
        """The FlightState's 18 values in wire order, SI."""
        return tuple([read() * scale for read, scale in reads])

    def step_datagram(token: int, seq: int) -> bytes:
        """Step `seq` of the current state: the bytes of wire.step(token, seq, flight_state()),
        read and packed in one call."""
        return pack(magic, version, kind, token, seq, vt() * FT_M, rho() * SLUG_FT3_KG_M3, alpha(),
                    beta(), p_aero(), q_aero(), r_aero(), alpha_dot(), beta_dot(), dei(), deo(),
                    dasi(), daso(), daai(), daao(), drl(), dru(), dt())

    def set_loads(loads: Sequence[float]) -> None:
        """All five or none: a NaN or Inf given to JSBSim would poison every later frame. (Their
        sum is finite only if each is; one check, then the slow one only to name the culprit.)"""
        dl, dy, droll, dm, dn = loads
        if not isfinite(dl + dy + droll + dm + dn):
            for name, value in zip(LOAD_NAMES, loads):
                if not isfinite(value):
                    raise BridgeError(f"the daemon sent a non-finite load {name} = {value}; it is "
                                      f"not passed to JSBSim")
        set_l(dl * f_l)
        set_y(dy * f_y)
        set_roll(droll * f_roll)
        set_m(dm * f_m)
        set_n(dn * f_n)

    def row_reads() -> tuple:
        """What the CSV line takes from JSBSim beside the state sent (ROW_READS), read once the
        loads are in."""
        weight = mass() * G0_FT_S2
        return (time_s(), p(), q(), r(), phi(), theta(), psi(), h() * FT_M, -fz() / weight, fy() / weight,
                throttle())

    return state_values, step_datagram, set_loads, row_reads


def _control_functions(plane: Aircraft) -> Tuple[Callable[[Sequence[float]], None], Callable[[], tuple]]:
    """Setting a control law's eight commands (rad, SURFACES order) into fcs/<s>-cmd-rad, all or
    none (the daemon never sends a non-finite one; a bridge does not pass one on), and reading
    the eight actuator outputs fcs/<s>-act-rad."""
    setters = plane.command_setters
    getters = [n.get_double_value for n in plane.actuators]
    isfinite = math.isfinite

    def set_commands(commands: Sequence[float]) -> None:
        if not isfinite(sum(commands)):
            bad = next(f"{s} = {c}" for s, c in zip(SURFACES, commands) if not isfinite(c))
            raise BridgeError(f"the daemon sent a non-finite surface command {bad}; it is not passed to JSBSim")
        for set_command, c in zip(setters, commands):
            set_command(c)

    def actuator_reads() -> tuple:
        return tuple(g() for g in getters)

    return set_commands, actuator_reads
