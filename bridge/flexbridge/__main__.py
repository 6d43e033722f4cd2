"""`python -m flexbridge run|trim|bench|plot|campaign ...`: run and trim are normally started by `flexsim fly`
and `flexsim trim --jsbsim`; bench times the frame loop (JSBSim alone, or in lockstep with a
daemon); plot draws the CSVs run writes (plot.py). The command line only: it parses, calls
lockstep.run, trim.trim_only, bench.bench or plot.plot, and prints their JSON."""

import argparse
import json
import math
import os
import signal
import sys
from typing import Callable, List, Optional, Sequence

from .bench import DEFAULT_BENCH_FRAMES, bench
from .client import (DEFAULT_IDLE, DEFAULT_RESEND_S, DEFAULT_SPIN_US, DEFAULT_TIMEOUT_S, IDLES,
                     ClientOptions, DaemonError)
from .errors import BridgeError
from .lockstep import run
from .transport import TRANSPORTS, CoreOptions
from .trim import trim_only
from .watch import DEFAULT_ETA_BOUND


def damping(text: str) -> List[float]:
    if not text or text == "stable":
        return []
    try:
        return [float(z) for z in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give stable or a comma-separated list z1,z2,...")


def _number(text: str, ok: Callable[[float], bool], what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"{text!r}: give a number {what}")
    return value


def positive(text: str) -> float:
    return _number(text, lambda v: v > 0, "> 0")


def non_negative(text: str) -> float:
    return _number(text, lambda v: v >= 0, ">= 0")


def count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give a whole number >= 1")
    return value


def bound(text: str) -> Optional[float]:
    return None if text == "none" else positive(text)


def labels(text: str) -> List[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated labels, none empty")
    return names


def plot_command(a: argparse.Namespace) -> int:
    # matplotlib is imported here only: `run` and `trim` start without it.
    from .plot import PlotError, plot
    try:
        result = plot(a.csvs, a.out, labels=a.labels, title=a.title)
    except PlotError as e:
        print(f"flexbridge: error: {e}", file=sys.stderr)
        return 1
    print(json.dumps(result))
    return 0


def campaign_command(a: argparse.Namespace) -> int:
    # pandas, pyarrow and dask are imported here only: `run` and `trim` start without them.
    from .campaign.run import run_campaign
    # A process started in the background by a shell without job control inherits SIGINT
    # ignored, and Python then never raises KeyboardInterrupt: the campaign's Ctrl-C (or a
    # `kill -INT`) must stop it cleanly wherever it was started.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        result = run_campaign(a.dir, workers=a.workers, dask=a.dask, resume=a.resume)
    except BridgeError as e:
        print(f"flexsim campaign: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    with open(result["summary"]) as f:
        print(f.read())
    print(json.dumps(result))
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The command line; its exit status."""
    p = argparse.ArgumentParser(prog="flexbridge", description=__doc__)
    p.add_argument("--root", default=os.getcwd(), help="JSBSim root (holds aircraft/ and scripts/)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int,
                   help="the flexsim daemon's UDP port (run, bench: none flies JSBSim alone)")
    p.add_argument("--level", choices=["rigid", "quasi-static", "dynamic"], default="dynamic")
    p.add_argument("--damping", type=damping, default=[], help="stable, or z1,z2,... one per mode")
    p.add_argument("--resend-s", type=positive, default=DEFAULT_RESEND_S, metavar="S",
                   help=f"resend a request after this long without its reply (default {DEFAULT_RESEND_S})")
    p.add_argument("--timeout-s", type=positive, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"give up on the daemon after this long without a reply (default {DEFAULT_TIMEOUT_S})")
    p.add_argument("--idle", choices=IDLES, default=DEFAULT_IDLE,
                   help=f"how to wait for each reply (default {DEFAULT_IDLE}): spin keeps one core busy "
                        f"the whole run; spin-then-block spins --spin-us after each send, then sleeps; "
                        f"block sleeps, and each reply costs a scheduler wake-up (50-100 us)")
    p.add_argument("--spin-us", type=non_negative, default=DEFAULT_SPIN_US, metavar="US",
                   help=f"spin-then-block's spin budget after each send, in microseconds "
                        f"(default {DEFAULT_SPIN_US:g})")
    p.add_argument("--transport", choices=TRANSPORTS, default="udp",
                   help="udp: the daemon at --host/--port (run, bench: none flies JSBSim alone); "
                        "inprocess: the daemon's core in this process, no socket")
    p.add_argument("--cache-tolerance", type=float, metavar="REL",
                   help="inprocess: the daemon's --cache-tolerance (default its own)")
    p.add_argument("--cached-flows", type=int, metavar="N",
                   help="inprocess: the daemon's --cached-flows (default its own)")
    p.add_argument("--control-law", metavar="LAW.json",
                   help="inprocess: the control law sessions may run (flexsim serve --control)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="fly a JSBSim script (or an aircraft) in lockstep")
    r.add_argument("script", nargs="?", help="a JSBSim script, e.g. scripts/conf1_doublet.xml")
    r.add_argument("--aircraft", help="fly this aircraft from its generated initial condition "
                                      "(aircraft/NAME/cruise.xml, the paper's) instead of a script")
    r.add_argument("--duration", type=float, help="stop after this many seconds")
    r.add_argument("--trim", action="store_true", help="coupled trim before the first frame")
    r.add_argument("--dt", type=positive, metavar="S",
                   help="frame time step in seconds instead of the script's (its events keep their times)")
    r.add_argument("--out", help="CSV time history to write")
    r.add_argument("--control", action="store_true",
                   help="run the daemon's control law (flexsim serve --control) in the session")
    r.add_argument("--eta-bound", type=bound, default=DEFAULT_ETA_BOUND, metavar="ETA",
                   help=f"warn (once) and record in the result when a |eta_i| first passes this "
                        f"(default {DEFAULT_ETA_BOUND:g}; none: never); the run goes on")
    b = sub.add_parser("bench", help="time the frame loop of a script, as one JSON line: JSBSim alone "
                                     "without --port, else in lockstep with the daemon there")
    b.add_argument("script", help="a JSBSim script, e.g. scripts/conf1_elevator_doublet.xml")
    b.add_argument("--frames", type=count, default=DEFAULT_BENCH_FRAMES,
                   help=f"frames to time, past the script's end if need be (default {DEFAULT_BENCH_FRAMES})")
    b.add_argument("--profile", action="store_true",
                   help="with --port: fly as many frames again, timing each part of the frame "
                        "(read and pack, round trip, set loads, fdm.run) into profile_us")
    t = sub.add_parser("trim", help="coupled trim at the aircraft's generated initial condition "
                                    "(the paper's), as JSON")
    t.add_argument("--aircraft", required=True)
    f = sub.add_parser("plot", help="overlay CSV time histories (flexsim fly --out) in one figure")
    f.add_argument("csvs", nargs="+", metavar="CSV", help="e.g. RIGID.csv QUASI.csv DYNAMIC.csv")
    f.add_argument("--out", required=True, metavar="FIG.png", help="the figure to write (PNG)")
    f.add_argument("--title", help="the figure's title (default: the run name in the file names)")
    f.add_argument("--labels", type=labels, metavar="A,B,...",
                   help="one legend label per CSV (default: rigid,quasi-static,dynamic for three "
                        "CSVs, else the file names)")
    c = sub.add_parser("campaign", help="fly a campaign's plan (flexsim campaign writes DIR/plan.json) "
                                        "and write its results in DIR")
    c.add_argument("dir", metavar="DIR", help="the campaign's folder, holding plan.json")
    c.add_argument("--workers", type=count, help="local worker processes (default: the cores)")
    c.add_argument("--dask", metavar="ADDRESS", help="a dask.distributed scheduler, e.g. tcp://host:8786")
    c.add_argument("--resume", action="store_true", help="keep the finished cases in DIR, run the rest")
    a = p.parse_args(argv)
    if a.command == "plot":
        return plot_command(a)
    if a.command == "campaign":
        return campaign_command(a)
    try:
        options = ClientOptions(resend_s=a.resend_s, timeout_s=a.timeout_s, idle=a.idle,
                                spin_us=a.spin_us)
    except ValueError as e:
        p.error(str(e))
    core = CoreOptions(cache_tolerance=a.cache_tolerance, cached_flows=a.cached_flows,
                       control_law=a.control_law)
    connection = dict(port=a.port, host=a.host, options=options, transport=a.transport, core=core)
    try:
        if a.command == "run":
            if not a.script and not a.aircraft:
                p.error("give a script or --aircraft")
            result = run(a.root, script=a.script, aircraft=a.aircraft, duration_s=a.duration,
                         level=a.level, damping=a.damping, out_csv=a.out, trim=a.trim,
                         eta_bound=a.eta_bound, dt_s=a.dt, control=a.control, **connection)
        elif a.command == "bench":
            if a.profile and a.port is None and a.transport == "udp":
                p.error("bench --profile times the parts of a lockstep frame: give --port or "
                        "--transport inprocess")
            result = bench(a.root, script=a.script, frames=a.frames, level=a.level,
                           damping=a.damping, profile=a.profile, **connection)
        else:
            if a.port is None and a.transport == "udp":
                p.error("trim needs --port or --transport inprocess")
            result = trim_only(a.root, aircraft=a.aircraft, level=a.level, damping=a.damping,
                               **connection)
    except (BridgeError, DaemonError) as e:
        print(f"flexbridge: error: {e}", file=sys.stderr)
        partial = getattr(e, "result", None)
        if partial is not None:  # what a stopped run did, for a study's driver to read
            print(json.dumps(partial))
        return 1
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
