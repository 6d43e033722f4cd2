"""A campaign from its folder's plan.json (`flexsim campaign` writes it): the cases not already
finished flown on a pool, each case's row written as it ends, a bar over the cases, then
results.parquet, the summary and the figures. Ctrl-C stops at once, every finished case kept;
`--resume` then runs the rest."""

import json
import os
import re
import sys
import time
from typing import List, Optional, TextIO

from ..errors import BridgeError
from ..wire import LEVELS
from . import report, results
from .pool import UDP_IDLE, DaskPool, LocalPool, cores


def load_plan(out_dir: str) -> dict:
    path = os.path.join(out_dir, "plan.json")
    try:
        with open(path) as f:
            plan = json.load(f)
    except (OSError, ValueError) as e:
        raise BridgeError(f"no campaign plan at {path} ({e}): run `flexsim campaign SPEC.toml --out "
                          f"{out_dir}`, which writes it") from e
    if not isinstance(plan.get("cases"), list):
        raise BridgeError(f"{path} has no list of cases: write it again with `flexsim campaign`")
    return plan


def run_campaign(out_dir: str, *, workers: Optional[int] = None, dask: Optional[str] = None,
                 resume: bool = False, stream: TextIO = sys.stderr) -> dict:
    """Flies the plan in `out_dir` and writes its results there; what it did (campaign.json).
    Raises BridgeError before any case runs when the folder holds finished cases and `resume`
    is not given, or the Dask scheduler does not answer; KeyboardInterrupt after stopping."""
    plan = load_plan(out_dir)
    cases = plan["cases"]
    settings = {k: plan.get(k) for k in ("root", "transport", "cache_tolerance", "cached_flows", "histories", "idle",
                                         "modes")}
    hashes = {c["id"]: results.case_hash(c) for c in cases}
    done = results.finished(out_dir)
    kept = [c for c in cases if done.get(c["id"]) == hashes[c["id"]]]
    if done and not resume:
        raise BridgeError(f"{out_dir} holds {len(done)} finished case(s) already: give --resume to keep "
                          f"them and run the rest, or another --out")
    todo = longest_first([c for c in cases if done.get(c["id"]) != hashes[c["id"]]])
    pool = DaskPool(dask) if dask else LocalPool(workers or cores())
    idle = dict(settings.get("idle") or {})
    if idle.get("strategy") is None:
        idle["strategy"] = UDP_IDLE
    settings["idle"] = idle
    where = pool.describe()
    print(f"flexsim campaign: {len(cases)} cases, {len(kept)} kept from before, {len(todo)} to fly "
          f"on {where}", file=stream, flush=True)
    bar = _bar(len(cases), len(kept), stream)
    started, frames, failed, in_cases_s = time.perf_counter(), 0, 0, 0.0
    try:
        for case, row in pool.run(todo, settings, out_dir, hashes):
            frames += int(row["frames"])
            in_cases_s += float(row["wall_s"])
            if not row["completed"]:
                failed += 1
                _note(bar, stream, f"flexsim campaign: case {case['id']} failed: {row['error']}")
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        pool.stop()
        if bar is not None:
            bar.close()
            bar = None
        held = len(results.finished(out_dir))
        print(f"\nflexsim campaign: stopped; {held} of {len(cases)} cases are kept in {out_dir}: "
              f"`flexsim campaign SPEC --out {out_dir} --resume` runs the rest", file=stream, flush=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    wall_s = time.perf_counter() - started
    pool.close()
    table = results.gather(out_dir, cases)
    summary = {"cases": len(cases), "flown": len(todo), "kept": len(kept), "failed": failed,
               "where": where, "transport": settings["transport"],
               "workers": None if dask else (workers or cores()), "dask": dask,
               "idle": idle["strategy"] if settings["transport"] == "udp" else None,
               "case_files_written_by": "workers" if pool.workers_write else "campaign", "workers_pinned": pool.pinned,
               "frames": frames, "wall_s": wall_s, "frames_per_s": frames / wall_s if wall_s > 0 and frames else None,
               # What the cases took, each from its start to its end, summed: the rest of the
               # workers' time (workers x wall_s) is the pool's start, writing and waiting.
               "cases_wall_s": in_cases_s}
    files = report.write(out_dir, plan, table, summary)
    summary.update(files)
    with open(os.path.join(out_dir, "campaign.json"), "w") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
    return summary


_RUN = re.compile(r"<run\b[^>]*>")
_ATTRIBUTE = re.compile(r'\b(start|end|dt)\s*=\s*"([^"]*)"')


def frames_of(script_text: str, end_s: Optional[float] = None) -> float:
    """The frames a script's <run> asks for, (end - start) / dt, up to `end_s` (a case's own
    end); 0 when the script does not say."""
    run = _RUN.search(script_text)
    try:
        at = dict(_ATTRIBUTE.findall(run.group(0))) if run else {}
        end = float(at["end"]) if end_s is None else min(float(at["end"]), end_s)
        return max(0.0, (end - float(at.get("start", 0))) / float(at["dt"]))
    except (KeyError, ValueError, ZeroDivisionError):
        return 0.0


def longest_first(cases: List[dict]) -> List[dict]:
    """`cases` in the order to fly them: the longest first (more frames, then the more flexible
    level: a flexible level's trim is the coupled one, several JSBSim trims; cs25-gusts: 25 ms a
    rigid case, 60-120 ms a dynamic one), so that a campaign does not end with one worker flying
    a long case while the others wait for it (the LPT rule). The order changes no number: a
    case's row is its own, and results.parquet is in the plan's order."""
    return sorted(cases, key=lambda c: (frames_of(c["script_text"], c.get("end_s")), LEVELS.get(c["level"], 0)),
                  reverse=True)


def _bar(total: int, initial: int, stream: TextIO):
    """A bar over the cases on a terminal (tqdm), None elsewhere."""
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    if not tty:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="case", file=stream, dynamic_ncols=True)


def _note(bar, stream: TextIO, text: str) -> None:
    if bar is not None:
        bar.write(text, file=stream)
    else:
        print(text, file=stream, flush=True)
