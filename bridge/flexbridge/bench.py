"""Timing the frame loop: `bench` (JSBSim alone, the floor, or the lockstep loop of a run with a
daemon) and `profile_frames` (where a lockstep frame's time goes). The timings are what `python -m
flexbridge bench` prints; no test asserts them."""

import math
import os
import time
from typing import TYPE_CHECKING, Dict, Optional, Sequence

from . import wire
from .aircraft import Aircraft
from .client import Client, ClientOptions, DaemonError, Session
from .errors import BridgeError
from .fdm import load_fdm
from .inprocess import CORE_DONE
from .lockstep import Lockstep, set_up
from .transport import CoreOptions, connect
from .watch import DEFAULT_ETA_BOUND, EtaWatch

if TYPE_CHECKING:
    import jsbsim

DEFAULT_BENCH_FRAMES = 20000


PROFILE_PARTS = ("read_and_pack", "round_trip", "set_loads", "jsbsim_run")


def profile_frames(fdm: "jsbsim.FGFDMExec", plane: Aircraft, client: Session, first_seq: int,
                   frames: int) -> Dict[str, float]:
    """Where a lockstep frame's time goes, in microseconds (means over `frames` frames, flown on
    from `first_seq`): the frame loop's four parts, each between two clock readings (the readings
    add some 0.1 us to each). In-process, the first three are timed inside the core's frame
    (_core.Frame.advance_profiled). Apart from Lockstep.fly, so that the loop a run flies has no
    clock."""
    clock = time.perf_counter_ns
    step, set_loads, run_jsbsim = client.step_datagram, plane.set_loads, fdm.run
    core = client.core_frame(plane, math.inf, False)
    token = client.token
    spent = [0, 0, 0, 0]
    for seq in range(first_seq, first_seq + frames):
        if core is not None:
            status, (read, exchange, write) = core.advance_profiled(seq)
            if status != CORE_DONE:
                raise BridgeError(f"the profile's frame {seq} was not taken (core status {status})")
            t3 = clock()
        else:
            t0 = clock()
            sent = plane.step_datagram(token, seq)
            t1 = clock()
            reply = step(seq, sent)
            t2 = clock()
            set_loads(reply[wire.REPLY_LOADS_NEXT])
            t3 = clock()
            read, exchange, write = t1 - t0, t2 - t1, t3 - t2
        run_jsbsim()
        t4 = clock()
        spent[0] += read
        spent[1] += exchange
        spent[2] += write
        spent[3] += t4 - t3
    return {part: ns / frames / 1e3 for part, ns in zip(PROFILE_PARTS, spent)}


def bench(root: str, *, port: Optional[int], script: str, host: str = "127.0.0.1",
          frames: int = DEFAULT_BENCH_FRAMES, level: str = "dynamic", damping: Sequence[float] = (),
          options: ClientOptions = ClientOptions(), profile: bool = False, transport: str = "udp",
          core: CoreOptions = CoreOptions()) -> dict:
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
    client = connect(transport, os.path.join(root, "aircraft"), port=port, host=host, options=options,
                     core=core)
    result = {"conf": fdm.get_model_name(), "trim_iterations": 0}
    loop = Lockstep(fdm, plane, client, result)
    try:
        set_up(fdm, plane, client, result, level, damping, False)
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
            "transport": transport if client else None,
            "idle": options.idle if isinstance(client, Client) else None,
            "spin_us": options.spin_us if isinstance(client, Client) and options.idle == "spin-then-block" else None,
            **({"profile_us": result["profile_us"]} if "profile_us" in result else {})}
