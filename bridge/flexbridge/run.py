"""JSBSim in lockstep with the flexsim daemon.

Each frame k: read the rigid state from JSBSim at t_k, send it as Step k; the daemon advances the
flexible state to t_k and answers the loads at t_k (for the CSV) and those predicted for t_{k+1};
the bridge sets the latter as the magnitudes of the aircraft's external reactions, then
`fdm.run()` advances JSBSim to t_{k+1}, where its force evaluation uses them (JSBSim integrates
first, then evaluates the forces of the new state: docs/coupling.md). On a terminal, a
one-line progress bar on stderr (`_Progress`) shows how far the run is.

A long study must not lose what it has: every CSV line is flushed as it is written, so when the
run stops (the daemon gone, a non-finite load refused, JSBSim leaving the model's range) the file
holds every frame up to the last one, and the error says which. A diverging run (conf1's flutter
dampings) goes on; `EtaWatch` flags the first frame whose |eta_i| passes a bound.
"""

import csv
import math
import os
import shutil
import sys
import time
import xml.etree.ElementTree as ET
from typing import List, Optional, Sequence, TextIO

# JSBSim prints a banner when an executive is built, before any set_debug_level can stop it.
os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

from . import wire
from .client import (DEFAULT_IDLE, DEFAULT_RESEND_S, DEFAULT_SPIN_US, DEFAULT_TIMEOUT_S, Client,
                     DaemonError)

FT_M = 0.3048
LBF_N = 4.4482216152605
LBF_FT_N_M = LBF_N * FT_M
# A slug is a pound-force second squared per foot: exact, as src/units.rs has it.
SLUG_FT3_KG_M3 = LBF_N / FT_M / FT_M ** 3
# JSBSim's Nz divides by standard gravity in its units.
G0_FT_S2 = 9.80665 / FT_M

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
# |eta_i| beyond this flags a diverging run: about twelve times conf1's trim eta1 (-0.84).
DEFAULT_ETA_BOUND = 10.0
# The paper's flight condition: 10000 m geopotential (DESIGN.md section 7), 224.6 m/s.
PAPER_ALTITUDE_FT = 32860.0
PAPER_SPEED_M_S = 224.6


class BridgeError(Exception):
    """A run that cannot go on; the message says why and what to do."""


class RunStopped(BridgeError):
    """A run that stopped mid-way; `result` is what it had done (the JSON of a finished run, with
    "completed": false and the error), the CSV holds every frame before the stop."""

    def __init__(self, message: str, result: dict):
        super().__init__(message)
        self.result = result


class EtaWatch:
    """Flags the first frame whose largest |eta_i| passes `bound` (None: never): a warning on
    stderr, once, and `passed` for the result JSON. The run goes on."""

    def __init__(self, bound: Optional[float], stream: Optional[TextIO] = None):
        if bound is not None and not (math.isfinite(bound) and bound > 0):
            raise BridgeError(f"--eta-bound {bound}: give a modal amplitude > 0")
        self.bound, self.stream = bound, stream
        self.passed: Optional[dict] = None

    def check(self, frame: int, time_s: float, eta: Sequence[float]):
        if self.passed is not None or self.bound is None or not eta:
            return
        if max(map(abs, eta)) <= self.bound:
            return
        i = max(range(len(eta)), key=lambda j: abs(eta[j]))
        self.passed = {"frame": frame, "time_s": time_s, "mode": i + 1, "eta": eta[i]}
        stream = self.stream if self.stream is not None else sys.stderr
        print(f"flexbridge: warning: |eta{i + 1}| = {abs(eta[i]):.4g} passed --eta-bound "
              f"{self.bound:g} at t = {time_s:.3f} s (frame {frame}): the flexible state is "
              f"diverging (flutter dampings?); the run goes on", file=stream, flush=True)


class Aircraft:
    """The JSBSim properties the bridge reads and writes, as cached nodes (no lookups per frame).

    The per-frame work is five functions made once over the nodes' bound getters and setters
    (`_frame_functions`): a frame then costs no property lookup, no attribute lookup and no object
    but the datagram, the reply's tuple and the CSV line. The general path (a FlightState, then
    wire.step, decode_reply's dataclass and struct per field, set_loads by zip) cost some 18 us a
    frame, more than JSBSim's whole step (10 us); this one costs about 3.5 us."""

    def __init__(self, fdm: jsbsim.FGFDMExec):
        self.fdm = fdm
        pm = fdm.get_property_manager()

        def node(name: str):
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
        self.alpha_dot, self.beta_dot = node("aero/flexsim/alphadot-rad_sec"), node("aero/flexsim/betadot-rad_sec")
        self.phi, self.theta, self.psi = (node(f"attitude/{a}-rad") for a in ("phi", "theta", "psi"))
        # JSBSim's accelerations/Nz divides forces of the frame before by the mass (its
        # FGAuxiliary runs before the forces are summed): the CSV's nz is this frame's.
        self.h, self.fz, self.mass = node("position/h-sl-ft"), node("forces/fbz-total-lbs"), node("inertia/mass-slugs")
        self.time = node("simulation/sim-time-sec")
        self.surfaces = [node(f"fcs/{s}-rad") for s in SURFACES]
        # The pilot's throttle: the engine position is it times the density lapse (docs/conventions.md).
        self.throttle = node("fcs/throttle-cmd-norm")
        self.loads = [(node(name), factor) for name, factor in LOAD_PROPERTIES]
        self.trim_completed = node("simulation/trim-completed")
        (self.state_values, self.step_datagram, self.set_loads, self.row_reads,
         self.row_text) = _frame_functions(self)

    def flight_state(self) -> wire.FlightState:
        return wire.FlightState.unpack(self.state_values())


def _frame_functions(plane: Aircraft):
    """The Aircraft's per-frame functions, closures over its nodes' bound methods."""
    get = lambda n: n.get_double_value
    vt, rho, alpha, beta = get(plane.vt), get(plane.rho), get(plane.alpha), get(plane.beta)
    p_aero, q_aero, r_aero = get(plane.p_aero), get(plane.q_aero), get(plane.r_aero)
    alpha_dot, beta_dot = get(plane.alpha_dot), get(plane.beta_dot)
    dei, deo, dasi, daso, daai, daao, drl, dru = map(get, plane.surfaces)
    dt = plane.fdm.get_delta_t
    time_s, p, q, r = get(plane.time), get(plane.p), get(plane.q), get(plane.r)
    phi, theta, psi = get(plane.phi), get(plane.theta), get(plane.psi)
    h, fz, mass, throttle = get(plane.h), get(plane.fz), get(plane.mass), get(plane.throttle)
    (set_l, f_l), (set_y, f_y), (set_roll, f_roll), (set_m, f_m), (set_n, f_n) = (
        (n.set_double_value, factor) for n, factor in plane.loads)
    pack = wire.STEP_DATAGRAM.pack
    magic, version, kind = wire.MAGIC, wire.VERSION, wire.STEP
    isfinite = math.isfinite

    def state_values() -> tuple:
        """The FlightState's 18 values in wire order, SI."""
        return (vt() * FT_M, rho() * SLUG_FT3_KG_M3, alpha(), beta(), p_aero(), q_aero(), r_aero(),
                alpha_dot(), beta_dot(), dei(), deo(), dasi(), daso(), daai(), daao(), drl(), dru(),
                dt())

    def step_datagram(token: int, seq: int) -> bytes:
        """Step `seq` of the current state: the bytes of wire.step(token, seq, flight_state()),
        read and packed in one call."""
        return pack(magic, version, kind, token, seq, vt() * FT_M, rho() * SLUG_FT3_KG_M3, alpha(),
                    beta(), p_aero(), q_aero(), r_aero(), alpha_dot(), beta_dot(), dei(), deo(),
                    dasi(), daso(), daai(), daao(), drl(), dru(), dt())

    def set_loads(loads: Sequence[float]):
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
        """What the CSV line takes from JSBSim beside the state sent, read once the loads are in."""
        return (time_s(), p(), q(), r(), phi(), theta(), psi(), h() * FT_M, -fz() / (mass() * G0_FT_S2),
                throttle())

    loads_now, eta_of, eta_dot_of = wire.REPLY_LOADS, wire.reply_eta, wire.reply_eta_dot

    def row_text(state: Sequence[float], reads: tuple, reply: tuple) -> str:
        """The CSV line of a frame (csv_header's columns): `state` as sent (state_values' order),
        `reads` from row_reads, `reply` flat (wire.StepReplyReader's tuple): the modal state and
        the loads at the frame's time. Exactly the bytes csv.writer wrote for these floats (each
        is its repr, none needs quoting), without its per-field checks; the reprs still cost
        some 45 us a line."""
        return ",".join(map(repr, (
            reads[0], state[0], state[2], state[3], *reads[1:9], *state[9:17], reads[9],
            *eta_of(reply), *eta_dot_of(reply), *reply[loads_now]))) + "\r\n"

    return state_values, step_datagram, set_loads, row_reads, row_text


def csv_header(n_modes: int) -> List[str]:
    return (["time_s", "V_m_s", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad",
             "theta_rad", "psi_rad", "h_m", "nz_g"] + [f"{s}_rad" for s in SURFACES] + ["throttle"]
            + [f"eta{i + 1}" for i in range(n_modes)] + [f"eta_dot{i + 1}_1_s" for i in range(n_modes)]
            + ["dL_N", "dY_N", "dRoll_N_m", "dM_N_m", "dN_N_m"])


def load_fdm(root: str, script: Optional[str], aircraft: Optional[str],
             dt_s: Optional[float] = None) -> jsbsim.FGFDMExec:
    """JSBSim with the script (or the aircraft at the paper's condition) loaded and initialized;
    `dt_s` replaces the script's time step (its events are in time, they fire at the same times)."""
    if dt_s is not None and not (math.isfinite(dt_s) and 0 < dt_s <= 0.1):
        raise BridgeError(f"--dt {dt_s}: give a frame time step in seconds, above 0 and at most 0.1 "
                          f"(JSBSim's 120 Hz is 0.008333...)")
    fdm = jsbsim.FGFDMExec(root)
    fdm.set_debug_level(0)
    fdm.disable_output()
    if script:
        if not fdm.load_script(script):
            raise BridgeError(f"JSBSim could not load the script {script}")
    else:
        if not fdm.load_model(aircraft):
            raise BridgeError(f"JSBSim could not load aircraft {aircraft!r} from {root}/aircraft")
        fdm["ic/h-sl-ft"] = PAPER_ALTITUDE_FT
        fdm["ic/vt-fps"] = PAPER_SPEED_M_S / FT_M
        fdm["ic/gamma-deg"] = 0.0
    if dt_s is not None:
        fdm.set_dt(dt_s)
    fdm.run_ic()
    return fdm


TRIM_FULL, TRIM_NONE = 1, 6  # JSBSim's TrimMode: tFull, tNone


def coupled_trim(fdm, plane: Aircraft, client: Client, mode: int = TRIM_FULL,
                 tolerance_n: float = 1e-3, max_iterations: int = 30) -> int:
    """JSBSim trims with the current loads (its trim never reads sockets); the daemon returns the
    static aeroelastic equilibrium of the trimmed state; repeat until the loads settle. Leaves the
    daemon's flexible state at that equilibrium, so the run starts with no transient."""
    previous = None
    for i in range(1, max_iterations + 1):
        try:
            fdm.do_trim(mode)
        except Exception as e:  # jsbsim raises its own TrimFailureError
            raise BridgeError(f"JSBSim's trim failed at coupled-trim iteration {i}: {e}") from e
        reply = client.equilibrium(plane.flight_state())
        plane.set_loads(reply.loads)
        change = math.inf if previous is None else max(abs(a - b) for a, b in zip(reply.loads, previous))
        previous = reply.loads
        if change < tolerance_n:
            fdm.do_trim(mode)
            plane.trim_completed.set_double_value(0)
            return i
    raise BridgeError(f"the coupled trim did not settle in {max_iterations} iterations "
                      f"(last load change {change:.3g})")


def script_end_s(root: str, script: str) -> Optional[float]:
    """The `end` of the script's `<run>`, or None when it cannot be read (JSBSim has loaded the
    script already, so only the progress bar loses its percentage). A relative path is under the
    JSBSim root, as JSBSim resolves it."""
    path = script if os.path.isabs(script) else os.path.join(root, script)
    try:
        element = ET.parse(path).getroot().find("run")
        return float(element.get("end")) if element is not None else None
    except (OSError, ET.ParseError, TypeError, ValueError):
        return None


class _Progress:
    """A single-line bar on a terminal: `\r`, the bar, percentage, sim time / end time, frames per
    second. Drawn only after `delay_s` of wall time (a short run stays quiet) and at most every
    `interval_s`; `finish` draws the last state and ends the line. The caller calls `update` only
    every EVERY frames, so the per-frame cost is one modulo."""

    EVERY = 16  # frames between looks at the clock: about 100 a second at JSBSim's pace

    def __init__(self, end_s: Optional[float], stream: TextIO, *, delay_s: float = 0.5,
                 interval_s: float = 0.25, width: Optional[int] = None, clock=time.monotonic):
        self.end_s = end_s if end_s is not None and end_s > 0 else None
        self.stream, self.clock = stream, clock
        self.delay_s, self.interval_s, self.width = delay_s, interval_s, width
        self.start = clock()
        self.next_draw = self.start + delay_s
        self.drawn = False
        self.last_length = 0
        self.frames, self.sim_s = 0, 0.0

    @classmethod
    def for_stderr(cls, end_s: Optional[float]) -> Optional["_Progress"]:
        """A bar when stderr is a terminal; None (nothing at all) in tests, CI and pipes."""
        stream = sys.stderr
        try:
            tty = stream is not None and stream.isatty()
        except (AttributeError, ValueError):
            tty = False
        return cls(end_s, stream) if tty else None

    def update(self, frames: int, sim_s: float):
        self.frames, self.sim_s = frames, sim_s
        now = self.clock()
        if now >= self.next_draw:
            self.next_draw = now + self.interval_s
            self._draw(now)

    def finish(self, frames: Optional[int] = None, sim_s: Optional[float] = None):
        """Ends the line if a bar was drawn; a run too short for one prints nothing."""
        if frames is not None:
            self.frames, self.sim_s = frames, sim_s
        if self.drawn:
            self._draw(self.clock())
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False

    def line(self, now: float) -> str:
        elapsed = now - self.start
        fps = f"{self.frames / elapsed:.0f} frames/s" if elapsed > 0 else "- frames/s"
        if self.end_s is None:
            return f"t = {self.sim_s:.1f} s  {fps}"
        fraction = min(max(self.sim_s / self.end_s, 0.0), 1.0)
        text = f" {100 * fraction:3.0f}%  t = {self.sim_s:.1f} / {self.end_s:.1f} s  {fps}"
        columns = self.width or shutil.get_terminal_size((80, 24)).columns
        # Never as wide as the terminal: a line that wraps breaks `\r`.
        bar = max(min(40, columns - len(text) - 3), 0)
        if not bar:
            return text.strip()
        full = round(fraction * bar)
        return f"[{'#' * full}{'.' * (bar - full)}]{text}"

    def _draw(self, now: float):
        line = self.line(now)
        # \r, the line, and blanks over what a longer previous line left.
        pad = max(self.last_length - len(line), 0)
        self.last_length = len(line)
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()
        self.drawn = True


# The reply of a frame flown without a daemon, flat as wire.StepReplyReader's: zero loads, no modes.
NO_REPLY = wire.step_reply_tuple(wire.StepReply(0, 0, [0.0] * 5, [0.0] * 5, [], []))


class Lockstep:
    """The frame loop, one for `run` and `bench`, so that the benchmark times what a run does.

    Each frame k: the state as Step k (one pack), its reply (one unpack), the loads into JSBSim,
    the CSV line, `fdm.run()`; a trim the script asked for mid-run becomes a coupled trim.
    `frames` counts the frames flown, also when one raises (the run's error names the frame).

    With a daemon, frame k's CSV line is formatted and written while the daemon computes frame
    k+1 (the client calls back once Step k+1 is sent): its reprs cost more than the reply takes
    to come, and would otherwise add to every frame. The line holds the values read in frame k;
    a stop writes every line of the frames flown, as before (the last one in `finally`)."""

    def __init__(self, fdm, plane: Aircraft, client: Optional[Client], result: dict):
        self.fdm, self.plane, self.client, self.result = fdm, plane, client, result
        self.frames = 0

    def fly(self, *, frames: Optional[int] = None, to_script_end: bool = True,
            duration_s: Optional[float] = None, out: Optional[TextIO] = None,
            watch: Optional[EtaWatch] = None, progress: Optional["_Progress"] = None):
        """Flies until the script's end (with `to_script_end`; else JSBSim flies on hands-off,
        as it does after a script ends), `duration_s` of simulated time or `frames` frames in all,
        whichever comes first. Everything a frame uses is a local name: at JSBSim's 10 us a
        frame, each attribute lookup saved is measurable."""
        fdm, plane, client = self.fdm, self.plane, self.client
        now_s = plane.time.get_double_value
        clear_trim = plane.trim_completed.set_double_value
        trimmed = plane.trim_completed.get_double_value
        run_jsbsim = fdm.run
        step_datagram, set_loads = plane.step_datagram, plane.set_loads
        state_values, row_reads, row_text = plane.state_values, plane.row_reads, plane.row_text
        step_state = wire.step_state
        loads_next, eta_of = wire.REPLY_LOADS_NEXT, wire.reply_eta
        pending = None  # (datagram, row reads, reply) of the frame whose line is not written yet

        def write_pending():
            nonlocal pending
            (sent, reads, reply), pending = pending, None
            out.write(row_text(step_state(sent), reads, reply))

        step = client.step_datagram if client is not None else None
        token = client.token if client is not None else 0
        watch = watch if watch is not None else EtaWatch(None)
        bound = watch.bound if watch.bound is not None else math.inf
        stop_at = -1 if frames is None else frames
        every = _Progress.EVERY
        reply = NO_REPLY
        seq = self.frames
        try:
            while seq != stop_at:
                if progress is not None and seq % every == 0:
                    progress.update(seq, now_s())
                if duration_s is not None and now_s() > duration_s + 1e-9:
                    break
                if step is not None:
                    sent = step_datagram(token, seq)
                    reply = step(seq, sent, write_pending if pending is not None else None)
                    set_loads(reply[loads_next])
                    eta = eta_of(reply)
                    # Not max |eta_i| <= bound (as check has it, NaN included), without a call
                    # per frame; check then flags the frame, once.
                    if eta and not (max(eta) <= bound and min(eta) >= -bound):
                        watch.check(seq, now_s(), eta)
                if out is not None:
                    if step is not None:
                        pending = (sent, row_reads(), reply)
                    else:
                        out.write(row_text(state_values(), row_reads(), reply))
                clear_trim(0)
                running = run_jsbsim()
                if step is not None and trimmed() == 1:
                    # The script trimmed JSBSim with stale loads: redo it with the flexibility.
                    self.result["trim_iterations"] += trim_jsbsim(fdm, plane, client, TRIM_FULL)
                seq += 1
                if not running and to_script_end:
                    break
        finally:
            self.frames = seq
            if pending is not None:
                write_pending()


def _set_up(fdm, plane: Aircraft, client: Optional[Client], result: dict, level: str,
            damping: Sequence[float], trim: bool) -> int:
    """Opens the session and trims as asked (`trim`, or the initialization file's <trim>), the
    same for `run` and `bench`; the number of modes (0 without a daemon)."""
    n_modes = 0
    if client:
        n_modes = client.open(result["conf"], level, damping, True, plane.flight_state()).n_modes
    requested = fdm.get_ic().trim_requested()  # an initialization file's <trim>
    if trim or requested != TRIM_NONE:
        mode = TRIM_FULL if requested == TRIM_NONE else requested
        result["trim_iterations"] += trim_jsbsim(fdm, plane, client, mode)
    return n_modes


def run(root: str, *, port: Optional[int], host: str = "127.0.0.1", script: Optional[str] = None,
        aircraft: Optional[str] = None, duration_s: Optional[float] = None, level: str = "dynamic",
        damping: Sequence[float] = (), out_csv: Optional[str] = None, trim: bool = False,
        eta_bound: Optional[float] = DEFAULT_ETA_BOUND, resend_s: float = DEFAULT_RESEND_S,
        timeout_s: float = DEFAULT_TIMEOUT_S, idle: str = DEFAULT_IDLE,
        spin_s: float = DEFAULT_SPIN_US * 1e-6, dt_s: Optional[float] = None) -> dict:
    """Flies the script frame by frame (every `dt_s` instead of the script's step if given);
    `port=None` flies JSBSim alone (no daemon, no loads set), the reference for the rigid level.
    Raises RunStopped when it cannot finish."""
    watch = EtaWatch(eta_bound)
    fdm = load_fdm(root, script, aircraft, dt_s)
    plane = Aircraft(fdm)
    client = (Client(host, port, resend_s=resend_s, timeout_s=timeout_s, idle=idle, spin_s=spin_s)
              if port is not None else None)
    progress, out = None, None
    result = {"frames": 0, "conf": fdm.get_model_name(), "level": level if client else "jsbsim alone",
              "csv": out_csv, "trim_iterations": 0, "eta_bound": eta_bound, "eta_bound_passed": None}
    loop = Lockstep(fdm, plane, client, result)
    try:
        n_modes = _set_up(fdm, plane, client, result, level, damping, trim)
        # Line-buffered: each row reaches the file whole, as it is written.
        out = open(out_csv, "w", newline="", buffering=1) if out_csv else None
        if out:
            csv.writer(out).writerow(csv_header(n_modes))
        end_s = script_end_s(root, script) if script else None
        if duration_s is not None:
            end_s = duration_s if end_s is None else min(end_s, duration_s)
        progress = _Progress.for_stderr(end_s)
        loop.fly(duration_s=duration_s, out=out, watch=watch, progress=progress)
        if progress is not None:
            progress.finish(loop.frames, plane.time.get_double_value())
            progress = None
        result.update(frames=loop.frames, eta_bound_passed=watch.passed, completed=True)
        return result
    except (BridgeError, DaemonError) as e:
        if progress is not None:  # the message then starts on its own line
            progress.finish()
            progress = None
        result.update(frames=loop.frames, eta_bound_passed=watch.passed, completed=False, error=str(e))
        raise RunStopped(_stopped_message(e, loop.frames, plane.time.get_double_value(), out_csv if out else None), result) from e
    finally:
        if progress is not None:
            progress.finish()
        if out:
            out.close()
        if client:
            client.close()


DEFAULT_BENCH_FRAMES = 20000


PROFILE_PARTS = ("read_and_pack", "round_trip", "set_loads", "jsbsim_run")


def profile_frames(fdm, plane: Aircraft, client: Client, first_seq: int, frames: int) -> dict:
    """Where a lockstep frame's time goes, in microseconds (means over `frames` frames, flown on
    from `first_seq`): the frame loop's four parts, each between two clock readings (the readings
    add some 0.1 us to each). Apart from Lockstep.fly, so that the loop a run flies has no clock."""
    clock = time.perf_counter_ns
    step_datagram, step, set_loads, run_jsbsim = (plane.step_datagram, client.step_datagram,
                                                  plane.set_loads, fdm.run)
    token = client.token
    spent = [0, 0, 0, 0]
    for seq in range(first_seq, first_seq + frames):
        t0 = clock()
        sent = step_datagram(token, seq)
        t1 = clock()
        reply = step(seq, sent)
        t2 = clock()
        set_loads(reply[wire.REPLY_LOADS_NEXT])
        t3 = clock()
        run_jsbsim()
        t4 = clock()
        spent[0] += t1 - t0
        spent[1] += t2 - t1
        spent[2] += t3 - t2
        spent[3] += t4 - t3
    return {part: ns / frames / 1e3 for part, ns in zip(PROFILE_PARTS, spent)}


def bench(root: str, *, port: Optional[int], script: str, host: str = "127.0.0.1",
          frames: int = DEFAULT_BENCH_FRAMES, level: str = "dynamic", damping: Sequence[float] = (),
          resend_s: float = DEFAULT_RESEND_S, timeout_s: float = DEFAULT_TIMEOUT_S,
          idle: str = DEFAULT_IDLE, spin_s: float = DEFAULT_SPIN_US * 1e-6,
          profile: bool = False) -> dict:
    """Times `frames` frames of the script, as `bench` prints them. Without a daemon, `frames`
    plain fdm.run() calls: the floor, what JSBSim costs with no bridge at all. With one, the frame
    loop of `run` (Lockstep) after the same set-up (session, trim), no CSV and no progress bar;
    only the loop is timed. Either way `frames` frames are flown, the script's end or not:
    JSBSim flies on hands-off after it (fdm.run() then returns False), so a short script still
    gives a long, steady measurement. With `profile` (and a daemon), as many frames again are
    flown by profile_frames, its breakdown under "profile_us"."""
    if frames < 1:
        raise BridgeError(f"--frames {frames}: give at least 1")
    fdm = load_fdm(root, script, None)
    plane = Aircraft(fdm)
    client = (Client(host, port, resend_s=resend_s, timeout_s=timeout_s, idle=idle, spin_s=spin_s)
              if port is not None else None)
    result = {"conf": fdm.get_model_name(), "trim_iterations": 0}
    loop = Lockstep(fdm, plane, client, result)
    try:
        _set_up(fdm, plane, client, result, level, damping, False)
        if client is None:
            run_jsbsim = fdm.run
            start = time.perf_counter()
            for _ in range(frames):
                run_jsbsim()
            seconds = time.perf_counter() - start
        else:
            watch = EtaWatch(DEFAULT_ETA_BOUND)  # as a run has it by default
            start = time.perf_counter()
            try:
                loop.fly(frames=frames, to_script_end=False, watch=watch)
            except (BridgeError, DaemonError) as e:
                raise BridgeError(f"{e}; the bench stopped at frame {loop.frames}") from e
            seconds = time.perf_counter() - start
            if profile:
                result["profile_us"] = profile_frames(fdm, plane, client, loop.frames, frames)
    finally:
        if client:
            client.close()
    # spin_us is spin-then-block's budget; null for block (none) and spin (up to each resend).
    flown = loop.frames if client else frames
    return {"what": level if client else "jsbsim alone", "conf": result["conf"], "frames": flown,
            "seconds": seconds, "fps": flown / seconds if seconds > 0 else None,
            "idle": client.idle if client else None,
            "spin_us": client.spin_s * 1e6 if client and client.idle == "spin-then-block" else None,
            **({"profile_us": result["profile_us"]} if "profile_us" in result else {})}


def _stopped_message(e: Exception, frame: int, time_s: float, out_csv: Optional[str]) -> str:
    where = f"the run stopped at frame {frame} (t = {time_s:.3f} s)"
    if out_csv is None:
        return f"{e}; {where}"
    held = f"frames 0-{frame - 1}, every line complete" if frame else "only its header"
    return f"{e}; {where}: {out_csv} holds {held}"


def trim_jsbsim(fdm, plane: Aircraft, client: Optional[Client], mode: int) -> int:
    """The coupled trim, or JSBSim's own when there are no loads (no daemon, or the rigid level,
    whose loads are zero: the same steps as JSBSim alone, so that the rigid level stays JSBSim
    alone bit for bit); a full trim (straight and level) is then refined to the last bit
    (refine_level_trim). The iterations it took."""
    flexible = client if client is not None and client.level != "rigid" else None
    if flexible:
        iterations = coupled_trim(fdm, plane, flexible, mode)
    else:
        fdm.do_trim(mode)
        iterations = 1
    if mode == TRIM_FULL:
        iterations += refine_level_trim(fdm, plane, flexible)
    return iterations


# What refine_level_trim moves: alpha (theta with it, the flight path kept), throttle and the
# pitch trim, as JSBSim's own full trim does for the longitudinal axes.
LEVEL_TRIM_CONTROLS = ("ic/alpha-rad", "fcs/throttle-cmd-norm", "fcs/pitch-trim-cmd-norm")
# The residual: udot, wdot (m/s^2) and qdot times 10 m, so that the three weigh alike.
_QDOT_LENGTH_M = 10.0


def refine_level_trim(fdm, plane: Aircraft, client: Optional[Client], max_iterations: int = 12,
                      step: float = 1e-6) -> int:
    """Newton's method on alpha, throttle and pitch trim until udot, wdot and qdot stop falling.

    JSBSim's trim stops at its tolerance, 1e-3 ft/s^2 on udot and wdot: it leaves up to 2e-4 m/s^2
    in wdot (conf3, dynamic level), a drift of centimetres in 20 s hands-off, and its altitude
    never follows so slow a descent (on the aircraft's 1e10 m planet a frame's climb below half a
    position ulp, 0.6 um, is lost): replays against the reference model then see millimetres of
    altitude that are nobody's dynamics. Each evaluation sets the state through JSBSim's initial
    condition, as its trim does, and with a daemon first puts the loads at the static aeroelastic
    equilibrium of that state (the coupled trim's fixed point); central differences give the
    Jacobian. It ends at the best point found, with the loads and the daemon's flexible state at
    its equilibrium: residuals of 1e-14 m/s^2, rounding. The iterations it took."""
    get = lambda: [fdm[n] for n in LEVEL_TRIM_CONTROLS]
    z = get()
    z[0] = plane.alpha.get_double_value()  # ic/alpha-rad is the initial condition's, not the trimmed

    def residual(values):
        for name, v in zip(LEVEL_TRIM_CONTROLS, values):
            fdm[name] = v
        fdm.run_ic()
        if client is not None:
            plane.set_loads(client.equilibrium(plane.flight_state()).loads)
            fdm.run_ic()
        return [fdm["accelerations/udot-ft_sec2"] * FT_M, fdm["accelerations/wdot-ft_sec2"] * FT_M,
                fdm["accelerations/qdot-rad_sec2"] * _QDOT_LENGTH_M]

    norm = lambda r: math.sqrt(sum(v * v for v in r))
    r = residual(z)
    best, best_norm = list(z), norm(r)
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        jac = [[0.0] * 3 for _ in range(3)]
        for j in range(3):
            up, down = list(z), list(z)
            up[j] += step
            down[j] -= step
            ru, rd = residual(up), residual(down)
            for i in range(3):
                jac[i][j] = (ru[i] - rd[i]) / (2 * step)
        try:
            dz = _solve3(jac, [-v for v in r])
        except ZeroDivisionError:
            break
        z = [a + b for a, b in zip(z, dz)]
        r = residual(z)
        if norm(r) < best_norm:
            best, best_norm = list(z), norm(r)
        elif iterations > 2:
            break  # at the rounding floor: the residual no longer falls
    residual(best)
    return iterations


def _solve3(a, b):
    """x with a x = b, 3 x 3, by Cramer's rule (ZeroDivisionError when singular)."""
    det = lambda m: (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                     - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                     + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    d = det(a)
    if d == 0 or not math.isfinite(d):
        raise ZeroDivisionError("singular trim Jacobian")
    out = []
    for k in range(3):
        m = [row[:] for row in a]
        for i in range(3):
            m[i][k] = b[i]
        out.append(det(m) / d)
    return out


def trim_only(root: str, *, port: int, host: str = "127.0.0.1", aircraft: str, level: str = "dynamic",
              damping: Sequence[float] = (), resend_s: float = DEFAULT_RESEND_S,
              timeout_s: float = DEFAULT_TIMEOUT_S, idle: str = DEFAULT_IDLE,
              spin_s: float = DEFAULT_SPIN_US * 1e-6) -> dict:
    """The coupled trim at the paper's condition, in the JSON of `flexsim trim`."""
    fdm = load_fdm(root, None, aircraft)
    plane = Aircraft(fdm)
    client = Client(host, port, resend_s=resend_s, timeout_s=timeout_s, idle=idle, spin_s=spin_s)
    try:
        client.open(aircraft, level, damping, True, plane.flight_state())
        iterations = trim_jsbsim(fdm, plane, client, TRIM_FULL)
        state = plane.flight_state()
        reply = client.equilibrium(state)
        return {
            "alpha_deg": math.degrees(state.alpha_rad),
            "theta_deg": math.degrees(plane.theta.get_double_value()),
            "throttle": plane.throttle.get_double_value(),
            "dei_deg": math.degrees(state.surfaces_rad[0]),
            "deo_deg": math.degrees(state.surfaces_rad[1]),
            "eta": list(reply.eta),
        }
    finally:
        client.close()
