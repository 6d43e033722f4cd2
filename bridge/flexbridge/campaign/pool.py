"""Where a campaign's cases run: a pool of local worker processes (`--workers N`), or the workers
of an existing dask.distributed scheduler (`--dask ADDRESS`). Both take the same cases, write
each case's files into the campaign's folder as it ends (results.write_case) and give back its
(case, row), in the order they end: a case's numbers depend on the case alone, never on where
or beside what it ran."""

import multiprocessing
import os
import signal
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Dict, Iterator, List, Optional, Tuple

from ..errors import BridgeError
from .case import Row, factors, run_case

if TYPE_CHECKING:  # a worker imports this module: pandas only where a history is kept
    from multiprocessing.sharedctypes import Synchronized

    import pandas as pd

Result = Tuple[dict, Row]

# How many times a local pool is rebuilt after a worker process died (JSBSim crashed) before
# the cases still to run are recorded as failed.
POOL_REBUILDS = 2


def failed_row(case: dict, error: str) -> Row:
    """The row of a case that never returned: its factors and the error."""
    row = factors(case)
    row.update(completed=False, error=error, frames=0, sim_s=0.0, wall_s=0.0)
    return row


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


# How a UDP case's two ends wait for each other unless the campaign is told (--idle): they block.
# A case is a lockstep pair, the bridge and its `flexsim serve`. Spinning, each end keeps a core
# busy while the other works, so with more ends than cores every round trip waits for the
# scheduler to run the other end (cs25-gusts on 2 cores with 2 workers: 3,473-3,855 frames/s
# spinning, 12,997-19,834 blocking); and a blocking pair on one core of its own (LocalPool pins it)
# flies one worker as fast as a spinning pair on two (docs/campaigns.md).
UDP_IDLE = "block"


# How long a stopped worker has to unwind its case before it is killed.
STOP_GRACE_S = 2.0


def _worker_init(pin_to: Optional[List[int]], started: "Synchronized[int]") -> None:
    # Ctrl-C reaches the whole process group: the campaign itself stops the workers, after
    # keeping every finished case.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Stopped (LocalPool.stop), a worker unwinds its case: a UDP case's `flexsim serve` stops
    # with it instead of living on.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    if pin_to:
        # The next core of the list for each worker that starts: one core each, which the UDP
        # daemon a case starts from here inherits.
        with started.get_lock():
            mine = pin_to[started.value % len(pin_to)]
            started.value += 1
        os.sched_setaffinity(0, {mine})


def _exit_on_sigterm(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def keep(out_dir: str, case_hash: str, row: Row, history: Optional["pd.DataFrame"]) -> Row:
    """The case's files written into the campaign's folder, its row marked with the hash of the
    case it is (results.finished)."""
    from . import results  # pyarrow: only in a worker that writes
    row["case_hash"] = case_hash
    results.write_case(out_dir, row, history)
    return row


def _fly(case: dict, settings: dict, out_dir: Optional[str], case_hash: str) -> Tuple[Row, Optional["pd.DataFrame"]]:
    """A local worker's case, flown: its row and history, or with `out_dir` its files written
    there by the worker itself (and no history sent back)."""
    try:
        row, history = run_case(case, settings)
        return (row, history) if out_dir is None else (keep(out_dir, case_hash, row, history), None)
    except SystemExit as stop:
        # LocalPool.stop's SIGTERM, the case unwound (its `flexsim serve` stopped): the worker
        # ends here, instead of going on to the next case queued for it.
        os._exit(stop.code if isinstance(stop.code, int) else 1)


class LocalPool:
    """`workers` processes of this machine (spawned: each its own JSBSim and core)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        # Who writes a case's files as it ends (a row 0.12 ms, a turbulence history 2.4 ms more).
        # With a core to spare, the campaign's process, beside the workers; else each worker its
        # own: the campaign's process writing them would be a serial step on the workers' cores
        # (when rows were Parquet, cs25-gusts on 2 workers and 2 cores: 10 % of its time; a pool
        # of some 20 workers would wait for it). Either way the same files.
        self.workers_write = workers >= cores()
        self.pinned = False
        self._executor: Optional[ProcessPoolExecutor] = None

    def _start(self) -> ProcessPoolExecutor:
        context = multiprocessing.get_context("spawn")
        pin_to = sorted(os.sched_getaffinity(0)) if self.pinned else None
        return ProcessPoolExecutor(self.workers, mp_context=context, initializer=_worker_init,
                                   initargs=(pin_to, context.Value("i", 0)))

    def run(self, cases: List[dict], settings: dict, out_dir: str, hashes: Dict[str, str]) -> Iterator[Result]:
        # A blocking UDP pair pinned to one core of its own: its two wake-ups a frame stay on that
        # core (cs25-gusts on 1 worker here: 9,072-12,017 frames/s, against 4,951-6,165 with the
        # ends on two cores; on 2 workers the same either way). Not spinning ends: pinned to one
        # core, each waits out the other's polling (1,800 frames/s).
        self.pinned = (settings.get("transport") == "udp" and (settings.get("idle") or {}).get("strategy") == "block"
                       and self.workers <= cores() and hasattr(os, "sched_setaffinity"))
        self._executor = self._start()
        todo = list(cases)
        rebuilds = 0
        folder = out_dir if self.workers_write else None
        while todo:
            running: Dict[Future, dict] = {
                self._executor.submit(_fly, c, settings, folder, hashes[c["id"]]): c for c in todo}
            broken = False
            while running:
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for f in finished:
                    case = running.pop(f)
                    try:
                        row, history = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    todo.remove(case)
                    yield case, row if self.workers_write else keep(out_dir, hashes[case["id"]], row, history)
            if broken:
                self._executor.shutdown(wait=False, cancel_futures=True)
                if rebuilds == POOL_REBUILDS:
                    for case in todo:
                        row = failed_row(case, "a worker process died running this case or one beside it "
                                               f"({POOL_REBUILDS + 1} times): run it alone with --workers 1 to see which")
                        yield case, keep(out_dir, hashes[case["id"]], row, None)
                    return
                rebuilds += 1
                self._executor = self._start()

    def stop(self) -> None:
        """Stops at once: nothing waits for the cases still running. A worker that outlives its
        SIGTERM (seen under load: one blocked where Python could not run its handler) is killed,
        else the exit would wait for it for good."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
        children = multiprocessing.active_children()
        for child in children:
            child.terminate()
        # One grace for them all, not one each: they unwind side by side.
        deadline = time.monotonic() + STOP_GRACE_S
        for child in children:
            child.join(max(0.0, deadline - time.monotonic()))
            if child.is_alive():
                child.kill()
                child.join()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)

    def describe(self) -> str:
        return f"{self.workers} local worker{'s' if self.workers != 1 else ''}"


class DaskPool:
    """The workers of the dask.distributed scheduler at `address`. A worker that dies takes its
    cases with it; the scheduler runs them again on another (a case that kills three workers is
    recorded as failed, Dask's KilledWorker)."""

    # A cluster's workers need not see the campaign's folder: the campaign writes what they send.
    workers_write = False
    pinned = False

    def __init__(self, address: str, timeout_s: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError as e:
            raise BridgeError(f"--dask needs dask.distributed in this Python ({e}): `make venv` "
                              f"installs it (bridge/requirements.txt)") from e
        self.address = address
        self._futures: List = []
        try:
            self.client = Client(address, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError, ValueError) as e:
            raise BridgeError(f"--dask {address}: no Dask scheduler answers there ({e}): start one "
                              f"(`dask scheduler`, README Campaigns) and give the address it prints, or "
                              f"drop --dask to run on this machine's cores") from e

    def run(self, cases: List[dict], settings: dict, out_dir: str, hashes: Dict[str, str]) -> Iterator[Result]:
        from distributed import as_completed
        futures = {self.client.submit(run_case, c, settings, pure=False): c for c in cases}
        self._futures = list(futures)
        for f in as_completed(futures):
            case = futures[f]
            try:
                row, history = f.result()
            except Exception as e:  # KilledWorker, a worker without flexbridge: the case's error
                row, history = failed_row(case, f"on the Dask cluster: {type(e).__name__}: {e}"), None
            f.release()
            yield case, keep(out_dir, hashes[case["id"]], row, history)

    def stop(self) -> None:
        self.client.cancel(self._futures)
        self.client.close()

    def close(self) -> None:
        self.client.close()

    def describe(self) -> str:
        workers = len(self.client.scheduler_info().get("workers", {}))
        return f"the Dask scheduler at {self.address} ({workers} worker{'s' if workers != 1 else ''})"
