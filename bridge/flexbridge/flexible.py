"""`Flexible`: flexsim's flexible aircraft in your own JSBSim loop. It replaces `fdm.run()`: each
`run()` sets the incremental loads, advances JSBSim one frame and the flexible state with it,
exactly as `flexsim fly` does (the same frame loop, lockstep.Lockstep, the same session with the
daemon's core), so a script flown either way gives the same CSV, bit for bit.

    fdm = jsbsim.FGFDMExec(root)
    fdm.load_script("scripts/conf3_turbulence.xml")
    fdm.run_ic()
    with Flexible(fdm, conf="conf3", level="dynamic") as flex:
        flex.trim()
        while flex.run():
            eta, loads = flex.eta, flex.loads

The transport ("inprocess", the default: the daemon's core compiled into this package; "udp": a
`flexsim serve` at `daemon=(host, port)`, or one started for this aircraft and stopped on close)
changes how long a frame takes, never its numbers.
"""

import math
import os
import shutil
import subprocess
from typing import TYPE_CHECKING, Any, Callable, List, NamedTuple, Optional, Sequence, Tuple, Union

from . import wire
from .aircraft import SURFACES, Aircraft
from .client import ClientOptions, Session
from .errors import BridgeError
from .lockstep import Lockstep, set_up
from .record import csv_header, open_csv
from .transport import TRANSPORTS, CoreOptions, connect
from .watch import DEFAULT_ETA_BOUND, EtaWatch

if TYPE_CHECKING:
    import jsbsim

PathLike = Union[str, "os.PathLike[str]"]


class Loads(NamedTuple):
    """The five incremental loads: lift and side force (N, wind axes), rolling, pitching and yawing
    moments (N m, body axes)."""

    dL: float
    dY: float
    dRoll: float
    dM: float
    dN: float


class Flexible:
    """flexsim's flexible aircraft on a JSBSim executive the caller has loaded and initialized
    (`fdm.load_script(...)` or `fdm.load_model(...)`, then `fdm.run_ic()`) with a flexsim
    aircraft (aircraft/confN, `flexsim gen-aircraft`).

    `conf`: the configuration (None: the aircraft's name; given, it must be it). `level`: "rigid",
    "quasi-static" or "dynamic". `damping`: one modal damping per flexible mode (None: the model's
    stable set). `transport`: "inprocess" or "udp" (`daemon=(host, port)` an existing
    `flexsim serve`; without it, one is started on a free loopback port, `flexsim` found as
    `flexsim_bin`, $FLEXSIM_BIN, on PATH, or the repository's target/release). `control`: a
    control law file (`flexsim control design`) the session runs, its commands added to the
    surfaces; with `daemon=`, True runs that daemon's own --control law. `record`: a CSV time
    history of every frame (`flexsim fly --out`'s columns); `rows`, instead, a function given each
    frame's values in those columns (`columns`) as a tuple, unformatted (a campaign's histories).
    `eta_bound`: warn once when a |eta_i| first passes it (None: never). `cache_tolerance`, `cached_flows`: the transition cache, as
    `flexsim fly --cache-tolerance --cached-flows`. `options`: the UDP client's resend, timeout
    and idle settings (a daemon started here waits the same way).

    The session opens (and an initialization file's <trim> becomes the coupled trim) before
    anything of the FDM is written: a bad configuration, level, damping count, a missing
    property or an unreachable daemon raises BridgeError or DaemonError with the FDM untouched.
    A context manager; `close()` ends the session, writes the CSV's last line and stops a started
    daemon. Not thread-safe: one Flexible per thread, as one FGFDMExec."""

    def __init__(self, fdm: "jsbsim.FGFDMExec", conf: Optional[str] = None, level: str = "dynamic",
                 damping: Optional[Sequence[float]] = None, *, transport: str = "inprocess",
                 daemon: Optional[Tuple[str, int]] = None, control: Union[PathLike, bool, None] = None,
                 record: Optional[PathLike] = None, eta_bound: Optional[float] = DEFAULT_ETA_BOUND,
                 cache_tolerance: Optional[float] = None, cached_flows: Optional[int] = None,
                 options: ClientOptions = ClientOptions(), flexsim_bin: Optional[PathLike] = None,
                 rows: Optional[Callable[[tuple], None]] = None) -> None:
        self._closed = True  # until the session is open: close() then has nothing to undo
        self._serve: Optional[subprocess.Popen] = None
        self._client: Optional[Session] = None
        self._out = None
        if level not in wire.LEVELS:
            raise BridgeError(f"level {level!r}: expected one of {', '.join(wire.LEVELS)}")
        if transport not in TRANSPORTS:
            raise BridgeError(f"transport {transport!r}: expected one of {', '.join(TRANSPORTS)}")
        if record is not None and rows is not None:
            raise BridgeError("give record= (a CSV) or rows= (each frame's values), not both")
        if daemon is not None and transport != "udp":
            raise BridgeError("daemon=(host, port) is a UDP daemon's address: give transport=\"udp\"")
        zeta = _dampings(damping)
        watch = EtaWatch(eta_bound)
        plane = Aircraft(fdm)
        name = fdm.get_model_name()
        if conf is not None and conf != name:
            raise BridgeError(f"conf={conf!r}, but the FDM flies {name!r}: load aircraft/{conf} "
                              f"(a script of it), or give conf={name!r}")
        if not plane.vt.get_double_value() > 0:
            raise BridgeError("the FDM is not initialized (airspeed 0): call fdm.run_ic() after "
                              "loading the script or the aircraft")
        aircraft_dir = os.path.dirname(os.path.normpath(fdm.get_full_aircraft_path()))
        law, law_flag = _law(control, daemon)
        core = CoreOptions(cache_tolerance, cached_flows, law)
        try:
            if transport == "udp" and daemon is None:
                self._serve, daemon = _start_serve(aircraft_dir, core, flexsim_bin, options)
            host, port = daemon if daemon is not None else ("127.0.0.1", None)
            self._client = connect(transport, aircraft_dir, port=port, host=host, options=options, core=core)
            self.result = {"frames": 0, "conf": name, "level": level, "trim_iterations": 0,
                           "eta_bound": eta_bound, "eta_bound_passed": None, "control": law_flag,
                           "transport": transport}
            self._loop = Lockstep(fdm, plane, self._client, self.result, law_flag)
            n_modes = set_up(fdm, plane, self._client, self.result, level, zeta, False, law_flag)
            self._out = open_csv(os.fspath(record), n_modes, law_flag) if record is not None else None
        except BaseException:
            self._shut()
            raise
        self.fdm, self._plane, self._watch = fdm, plane, watch
        self.conf, self.level, self.transport, self.n_modes = name, level, transport, n_modes
        self.columns: List[str] = csv_header(n_modes, law_flag)
        self._frame, self._flush = self._loop.frame_function(self._out, watch, rows)
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise BridgeError("this Flexible is closed: make a new one (the FDM was not touched)")

    def run(self) -> bool:
        """One frame, in place of `fdm.run()`: the loads of this frame's state set, JSBSim
        advanced one step, the flexible state advanced to it; what `fdm.run()` returned (False
        once the script has ended). A trim the script asks for is the coupled trim."""
        self._check_open()
        loop = self._loop
        running = self._frame(loop.frames)
        loop.frames += 1
        return running

    def trim(self) -> int:
        """The coupled trim (straight and level; JSBSim trims with the loads, the flexible state
        follows at its static equilibrium, until the loads settle); the iterations it took. The
        rigid level is JSBSim's own trim."""
        self._check_open()
        return self._loop.trim()

    @property
    def plane(self) -> Aircraft:
        """The aircraft's JSBSim properties as bound nodes (aircraft.Aircraft): the rigid state,
        the surfaces, a control's commands (`plane.set_commands`, fcs/<s>-cmd-rad)."""
        return self._plane

    @property
    def _reply(self) -> tuple:
        return self._loop.last_reply()

    @property
    def frames(self) -> int:
        """Frames flown."""
        return self._loop.frames

    @property
    def eta(self) -> Tuple[float, ...]:
        """The modal amplitudes at the last frame's time (empty before the first frame)."""
        return wire.reply_eta(self._reply)

    @property
    def eta_dot(self) -> Tuple[float, ...]:
        """Their rates (1/s)."""
        return wire.reply_eta_dot(self._reply)

    @property
    def loads(self) -> Loads:
        """The incremental loads at the last frame's time (what its CSV line holds)."""
        return Loads(*self._reply[wire.REPLY_LOADS])

    @property
    def loads_applied(self) -> Loads:
        """The loads JSBSim applies over the step `run()` just took (those predicted for its end)."""
        return Loads(*self._reply[wire.REPLY_LOADS_NEXT])

    @property
    def commands(self) -> dict:
        """A control law's surface commands of the last frame (rad, by surface; empty without)."""
        return dict(zip(SURFACES, wire.reply_commands(self._reply)))

    @property
    def eta_bound_passed(self) -> Optional[dict]:
        """The first frame whose |eta_i| passed `eta_bound`, or None."""
        return self._watch.passed

    def close(self) -> None:
        """Ends the session, writes the CSV's pending line and closes it, stops a daemon this
        Flexible started; the FDM stays as it is. Idempotent."""
        if not self._closed:
            self._closed = True
            self.result.update(frames=self._loop.frames, eta_bound_passed=self._watch.passed)
            try:
                self._flush()
            finally:
                self._shut()

    def _shut(self) -> None:
        try:
            if self._out is not None:
                self._out.close()
            if self._client is not None:
                self._client.close()
        finally:
            self._out, self._client = None, None
            if self._serve is not None:
                _stop_serve(self._serve)
                self._serve = None

    def __enter__(self) -> "Flexible":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{self.frames} frames"
        return f"Flexible({self.conf!r}, level={self.level!r}, transport={self.transport!r}, {state})"


def _dampings(damping: Optional[Sequence[float]]) -> List[float]:
    if damping is None:
        return []
    try:
        zeta = [float(z) for z in damping]
    except (TypeError, ValueError):
        raise BridgeError(f"damping {damping!r}: give one number per flexible mode, or None for "
                          f"the model's stable set") from None
    if not all(math.isfinite(z) for z in zeta):
        raise BridgeError(f"damping {zeta}: every modal damping must be finite")
    return zeta


def _law(control: Union[PathLike, bool, None], daemon: Optional[Tuple[str, int]]) -> Tuple[Optional[str], bool]:
    """(the law file for a core or a started daemon, whether the session runs a law)."""
    if control is None or control is False:
        return None, False
    if control is True:
        if daemon is None:
            raise BridgeError("control=True runs the law of the daemon at daemon=(host, port); "
                              "give the law file instead: control=\"LAW.json\"")
        return None, True
    path = os.fspath(control)
    if daemon is not None:
        raise BridgeError(f"control={path!r}: the daemon at {daemon[0]}:{daemon[1]} runs its own "
                          f"--control law; give control=True, or no daemon=")
    if not os.path.isfile(path):
        raise BridgeError(f"no control law at {path}: `flexsim control design ... --out {path}` makes one")
    return os.path.abspath(path), True


def _flexsim(aircraft_dir: str, given: Optional[PathLike]) -> str:
    """The flexsim binary to start: given, $FLEXSIM_BIN, on PATH, or the repository's build."""
    candidates = [os.fspath(given)] if given is not None else [
        os.environ.get("FLEXSIM_BIN"), shutil.which("flexsim"),
        os.path.join(os.path.dirname(aircraft_dir), "target", "release", "flexsim")]
    for c in candidates:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    raise BridgeError("transport=\"udp\" without daemon= starts `flexsim serve`, and no flexsim binary "
                      "was found: build it (`cargo build --release`), put it on PATH or give "
                      "flexsim_bin=; or use transport=\"inprocess\"")


def _start_serve(aircraft_dir: str, core: CoreOptions, flexsim_bin: Optional[PathLike],
                 options: ClientOptions) -> Tuple[subprocess.Popen, Tuple[str, int]]:
    """`flexsim serve` on a free loopback port for these aircraft, waiting for datagrams by the
    client's strategy (`options.idle`; its spin budget the daemon's own), and its address."""
    # --stop-with-stdin: the daemon stops when the pipe it reads closes, which the kernel does
    # however this process ends (a campaign worker killed after its grace runs no clean-up).
    args = [_flexsim(aircraft_dir, flexsim_bin), "serve", "--bind", "127.0.0.1:0", "--aircraft-dir", aircraft_dir,
            "--idle", options.idle, "--stop-with-stdin"]
    if core.cache_tolerance is not None:
        args += ["--cache-tolerance", repr(core.cache_tolerance)]
    if core.cached_flows is not None:
        args += ["--cached-flows", str(core.cached_flows)]
    if core.control_law is not None:
        args += ["--control", core.control_law]
    # Its warnings go where ours do (a pipe nobody reads would fill and stop it); its session
    # lines would only repeat what this Flexible does (RUST_LOG set by the user wins).
    env = {**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "warn")}
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stdin=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        if "listening on" not in line:
            raise BridgeError(f"`{' '.join(args)}` did not start (its message is above)")
        return proc, ("127.0.0.1", int(line.rsplit(":", 1)[1]))
    except BaseException:
        # Whatever stops us here (a campaign worker's SIGTERM as the campaign is stopped), the
        # daemon is not ours to leave behind: nobody else knows it is there.
        _stop_serve(proc, kill=True)
        raise


def _stop_serve(proc: subprocess.Popen, kill: bool = False) -> None:
    """Stops a daemon of _start_serve's and closes its pipes."""
    if kill:
        proc.kill()
    else:
        proc.terminate()
    proc.wait()
    for pipe in (proc.stdin, proc.stdout):
        if pipe is not None:
            pipe.close()

