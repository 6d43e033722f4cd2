"""JSBSim in lockstep with the flexsim daemon: the frame loop (Lockstep), one for a run and a
bench, and `run`, which flies a script (or an aircraft) through it into a CSV.

Each frame k: read the rigid state from JSBSim at t_k, send it as Step k; the daemon advances the
flexible state to t_k and answers the loads at t_k (for the CSV) and those predicted for t_{k+1};
the bridge sets the latter as the magnitudes of the aircraft's external reactions, then
`fdm.run()` advances JSBSim to t_{k+1}, where its force evaluation uses them (JSBSim integrates
first, then evaluates the forces of the new state: docs/coupling.md). On a terminal, a
one-line progress bar on stderr (progress.Progress) shows how far the run is.

A long study must not lose what it has: every CSV line is flushed as it is written, so when the
run stops (the daemon gone, a non-finite load refused, JSBSim leaving the model's range) the file
holds every frame up to the last one, and the error says which. A diverging run (conf1's flutter
dampings) goes on; watch.EtaWatch flags the first frame whose |eta_i| passes a bound.
"""

import math
import os
from typing import TYPE_CHECKING, Callable, Optional, Sequence, TextIO, Tuple

from . import wire
from .aircraft import Aircraft
from .client import ClientOptions, DaemonError, Session
from .errors import BridgeError, RunStopped
from .fdm import load_fdm, script_end_s
from .inprocess import CORE_ETA_PASSED, CORE_NO_REPLY, CORE_UNCHECKED
from .progress import Progress
from .record import control_text, control_values, open_csv, row_text, row_values
from .transport import CoreOptions, connect
from .trim import TRIM_FULL, TRIM_NONE, trim_jsbsim
from .watch import DEFAULT_ETA_BOUND, EtaWatch

if TYPE_CHECKING:
    import jsbsim

# The reply of a frame flown without a daemon, flat as wire.StepReplyReader's: zero loads, no modes.
NO_REPLY = wire.step_reply_tuple(wire.StepReply(0, 0, [0.0] * wire.N_LOADS, [0.0] * wire.N_LOADS, [], [], []))
NO_COMMANDS = [0.0] * wire.N_SURFACES


class Lockstep:
    """The frame loop, one for `run`, `bench` and flexible.Flexible, so that the benchmark times
    what a run does and a user's own loop flies what `flexsim fly` flies.

    Each frame k: the state as Step k (one pack), its reply (one unpack), the loads into JSBSim,
    the CSV line, `fdm.run()`; a trim the script asked for mid-run becomes a coupled trim.
    `frames` counts the frames flown, also when one raises (the run's error names the frame).

    With a daemon over UDP, frame k's CSV line is formatted and written while the daemon computes
    frame k+1 (the client calls back once Step k+1 is sent): its reprs cost more than the reply
    takes to come, and would otherwise add to every frame. The line holds the values read in
    frame k; a stop writes every line of the frames flown, as before (`flush`)."""

    def __init__(self, fdm: "jsbsim.FGFDMExec", plane: Aircraft, client: Optional[Session],
                 result: dict, control: bool = False) -> None:
        """`control`: the session runs the daemon's control law; each reply's commands go into
        fcs/<s>-cmd-rad before JSBSim's next step, and the CSV gains record.control_columns."""
        self.fdm, self.plane, self.client, self.result = fdm, plane, client, result
        self.control = control and client is not None
        self.frames = 0
        # The reply of the last frame flown (flat, wire.REPLY_*), for a caller's own loop: set by
        # frame_function.
        self.last_reply: Callable[[], tuple] = lambda: NO_REPLY

    def trim(self) -> int:
        """The coupled trim of the current state, the law at rest (the daemon restarts it at the
        trim's Equilibrium), counted in the result; the iterations it took."""
        if self.control:
            self.plane.set_commands(NO_COMMANDS)
        iterations = trim_jsbsim(self.fdm, self.plane, self.client, TRIM_FULL)
        self.result["trim_iterations"] += iterations
        return iterations

    def frame_function(self, out: Optional[TextIO], watch: EtaWatch,
                       rows: Optional[Callable[[tuple], None]] = None) -> Tuple[Callable[[int], bool],
                                                                                Callable[[], None]]:
        """(frame, flush): `frame(seq)` flies frame `seq` and returns what `fdm.run()` did (False
        once the script has ended); `flush()` writes the CSV line still pending. With `rows`
        (lockstep runs only), each frame's values in the CSV's columns go to it instead, as a
        tuple: what the line would hold, without the 45 us of formatting. Everything a frame uses
        is a local name of the closure: at JSBSim's 10 us a frame, each attribute lookup saved
        is measurable. In-process, the frame's reads, exchange and writes are one call into the
        core (the session's `core_frame`), with the same values in the same order."""
        plane, client, last = self.plane, self.client, [NO_REPLY]
        now_s = plane.time.get_double_value
        clear_trim = plane.trim_completed.set_double_value
        trimmed = plane.trim_completed.get_double_value
        run_jsbsim = self.fdm.run
        step_datagram, set_loads = plane.step_datagram, plane.set_loads
        state_values, row_reads, line_of = plane.state_values, plane.row_reads, row_text
        step_state = wire.step_state
        loads_next, eta_of = wire.REPLY_LOADS_NEXT, wire.reply_eta
        control, set_commands, actuator_reads = self.control, plane.set_commands, plane.actuator_reads
        commands_of = wire.reply_commands
        coupled_trim = self.trim
        recording = out is not None or rows is not None
        bound = watch.bound if watch.bound is not None else math.inf
        core = client.core_frame(plane, bound, control) if client is not None else None
        # (datagram, row reads, reply, actuator reads or None) of the frame whose line is not
        # written yet (over UDP)
        pending = None

        def write(state: tuple, reads: tuple, reply: tuple, acts: Optional[tuple]) -> None:
            if rows is not None:
                row = row_values(state, reads, reply)
                rows(row if acts is None else row + control_values(reply, acts))
                return
            line = line_of(state, reads, reply)
            out.write(line if acts is None else line[:-2] + control_text(reply, acts) + "\r\n")

        def flush() -> None:
            nonlocal pending
            if pending is not None:
                (sent, reads, reply, acts), pending = pending, None
                write(step_state(sent), reads, reply, acts)

        def taken(seq: int, reply: tuple) -> None:
            """The loads (and commands) of `reply` into JSBSim, its etas watched."""
            set_loads(reply[loads_next])
            if control:
                set_commands(commands_of(reply))
            eta = eta_of(reply)
            # Not max |eta_i| <= bound (as check has it, NaN included), without a call
            # per frame; check then flags the frame, once.
            if eta and not (max(eta) <= bound and min(eta) >= -bound):
                watch.check(seq, now_s(), eta)

        def run_on() -> bool:
            clear_trim(0)
            running = run_jsbsim()
            if client is not None and trimmed() == 1:
                # The script trimmed JSBSim with stale loads: redo it with the flexibility.
                coupled_trim()
            return running

        if core is not None:
            advance, state_of, reply_of, refusal = core.advance, core.state, core.reply, core.refusal

            def last_reply() -> tuple:
                """The frame's reply, made a tuple once for every read of it (a user's loop
                reading eta and the loads each frame)."""
                if last[0] is None:
                    last[0] = reply_of() or NO_REPLY
                return last[0]

            self.last_reply = last_reply

            def unusual(seq: int, status: int) -> None:
                """What the core left to the loop (_core.Frame's statuses): the watch's flag, or
                the error of a reply it did not take."""
                if status == CORE_ETA_PASSED:
                    watch.check(seq, now_s(), eta_of(last_reply()))
                    return
                if status == CORE_NO_REPLY:
                    raise DaemonError(f"flexsim daemon: no reply to Step {seq}")
                if status == CORE_UNCHECKED:  # a non-finite load or command: refused by name
                    taken(seq, wire.step_reply_tuple(wire.decode_reply(refusal())))
                else:
                    client.refused(seq, refusal())
                raise DaemonError(f"flexsim daemon: Step {seq}'s reply was not taken (status {status})")

            def frame(seq: int) -> bool:
                status = advance(seq)
                last[0] = None
                if status:
                    unusual(seq, status)
                if recording:
                    write(state_of(), row_reads(), last_reply(), actuator_reads() if control else None)
                return run_on()

            return frame, flush

        self.last_reply = lambda: last[0]
        step = client.step_datagram if client is not None else None
        token = client.token if client is not None else 0

        def frame(seq: int) -> bool:
            nonlocal pending
            if step is not None:
                sent = step_datagram(token, seq)
                reply = step(seq, sent, flush if pending is not None else None)
                taken(seq, reply)
                last[0] = reply
                if recording:
                    pending = (sent, row_reads(), reply, actuator_reads() if control else None)
            elif recording:
                write(state_values(), row_reads(), NO_REPLY, None)
            return run_on()

        return frame, flush

    def fly(self, *, frames: Optional[int] = None, to_script_end: bool = True,
            duration_s: Optional[float] = None, out: Optional[TextIO] = None,
            watch: Optional[EtaWatch] = None, progress: Optional[Progress] = None) -> None:
        """Flies until the script's end (with `to_script_end`; else JSBSim flies on hands-off,
        as it does after a script ends), `duration_s` of simulated time or `frames` frames in all,
        whichever comes first."""
        now_s = self.plane.time.get_double_value
        frame, flush = self.frame_function(out, watch if watch is not None else EtaWatch(None))
        stop_at = -1 if frames is None else frames
        every = Progress.EVERY
        seq = self.frames
        try:
            while seq != stop_at:
                if progress is not None and seq % every == 0:
                    progress.update(seq, now_s())
                if duration_s is not None and now_s() > duration_s + 1e-9:
                    break
                running = frame(seq)
                seq += 1
                if not running and to_script_end:
                    break
        finally:
            self.frames = seq
            flush()


def set_up(fdm: "jsbsim.FGFDMExec", plane: Aircraft, client: Optional[Session], result: dict,
           level: str, damping: Sequence[float], trim: bool, control: bool = False) -> int:
    """Opens the session (with the daemon's control law if `control`) and trims as asked
    (`trim`, or the initialization file's <trim>), the same for `run` and `bench`; the number of
    modes (0 without a daemon)."""
    n_modes = 0
    if client:
        n_modes = client.open(result["conf"], level, damping, True, plane.flight_state(), control).n_modes
    requested = fdm.get_ic().trim_requested()  # an initialization file's <trim>
    if trim or requested != TRIM_NONE:
        mode = TRIM_FULL if requested == TRIM_NONE else requested
        result["trim_iterations"] += trim_jsbsim(fdm, plane, client, mode)
    return n_modes


def run(root: str, *, port: Optional[int], host: str = "127.0.0.1", script: Optional[str] = None,
        aircraft: Optional[str] = None, duration_s: Optional[float] = None, level: str = "dynamic",
        damping: Sequence[float] = (), out_csv: Optional[str] = None, trim: bool = False,
        eta_bound: Optional[float] = DEFAULT_ETA_BOUND, options: ClientOptions = ClientOptions(),
        dt_s: Optional[float] = None, control: bool = False, transport: str = "udp",
        core: CoreOptions = CoreOptions()) -> dict:
    """Flies the script (or `aircraft` from its generated initial condition, for `duration_s` or
    until stopped) frame by frame, every `dt_s` instead of the script's step if given, with the
    daemon at host:port at `level` (modal dampings `damping`, none: the model's stable ones);
    `trim` trims first, as the initialization file's <trim> does. `port=None` flies JSBSim alone
    (no daemon, no loads set), the reference for the rigid level. Writes every frame to `out_csv`
    if given; flags the first |eta_i| past `eta_bound`. With `control`, the daemon's control law
    flies too (Lockstep). `transport` "inprocess" flies with the daemon's core in this process
    (`core` its options) instead of one at a port. The result JSON; raises RunStopped when it
    cannot finish."""
    watch = EtaWatch(eta_bound)
    fdm = load_fdm(root, script, aircraft, dt_s)
    plane = Aircraft(fdm)
    client = connect(transport, os.path.join(root, "aircraft"), port=port, host=host, options=options,
                     core=core)
    progress, out = None, None
    result = {"frames": 0, "conf": fdm.get_model_name(), "level": level if client else "jsbsim alone",
              "csv": out_csv, "trim_iterations": 0, "eta_bound": eta_bound, "eta_bound_passed": None,
              "control": bool(control and client)}
    loop = Lockstep(fdm, plane, client, result, control)
    try:
        n_modes = set_up(fdm, plane, client, result, level, damping, trim, loop.control)
        out = open_csv(out_csv, n_modes, loop.control) if out_csv else None
        end_s = script_end_s(root, script) if script else None
        if duration_s is not None:
            end_s = duration_s if end_s is None else min(end_s, duration_s)
        progress = Progress.for_stderr(end_s)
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
        where = _stopped_message(e, loop.frames, plane.time.get_double_value(), out_csv if out else None)
        raise RunStopped(where, result) from e
    finally:
        if progress is not None:
            progress.finish()
        if out:
            out.close()
        if client:
            client.close()


def _stopped_message(e: Exception, frame: int, time_s: float, out_csv: Optional[str]) -> str:
    """The error of a run stopped at `frame`, with what its CSV (if any) holds."""
    where = f"the run stopped at frame {frame} (t = {time_s:.3f} s)"
    if out_csv is None:
        return f"{e}; {where}"
    held = f"frames 0-{frame - 1}, every line complete" if frame else "only its header"
    return f"{e}; {where}: {out_csv} holds {held}"
