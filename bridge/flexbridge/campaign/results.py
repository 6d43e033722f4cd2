"""A campaign's results on disk, in its folder DIR: one Parquet file a case (cases/<id>.parquet,
written whole by a rename as the case ends, so a stopped campaign keeps every finished case),
the kept histories (histories/<id>.parquet), and results.parquet, every row of the plan's cases
in plan order (pandas and polars read both the folder and the file). A local worker with no core
to spare writes its cases' files itself (pool.py): pandas is imported only where a table is read."""

import contextlib
import hashlib
import json
import os
import signal
import threading
from typing import TYPE_CHECKING, Any, Dict, Iterator, List, Optional

import pyarrow as pa
import pyarrow.parquet as pq

from .case import Row

if TYPE_CHECKING:
    import pandas as pd


def case_hash(case: dict) -> str:
    """What identifies a case's numbers: its plan entry, every field (the script's text
    included), so that --resume reuses a row only for the very same case."""
    return hashlib.sha256(json.dumps(case, sort_keys=True).encode()).hexdigest()


def _write(table: pa.Table, path: str, **options: Any) -> None:
    """`table` as Parquet at `path`, whole or not at all (written beside it, then renamed). The
    file is made in memory and written in one call: pyarrow's own file stream writes each column
    on its own, which for a case's row took as long as the rest of the write."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".part"
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **options)
    with open(tmp, "wb") as f:
        f.write(sink.getvalue())
    os.replace(tmp, path)


# How a case's own files are written: the campaign writes them as each case ends, on the cores
# its workers fly on. Dictionaries and statistics do not pay for one row or one run's history
# (a history's floats are nearly all distinct: trying a dictionary made it larger). A row takes
# 1.2 ms so against 2.2 ms, a turbulence history 2.4 ms against 5.1 ms; the schema is kept, so
# each reads back as before, dtypes included.
CASE_FILE = {"use_dictionary": False, "write_statistics": False}


# What a write holds off until it is done: Ctrl-C (the campaign's, or a terminal's in a worker,
# which ignores it) and SIGTERM (how LocalPool.stop stops a worker writing its case).
_HELD = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the block is done, then reach the handler they would have
    reached. pyarrow takes SIGINT over during its I/O while Python's default handler is in place:
    a Ctrl-C there either came out half way through a write (a .part left, a finished case lost)
    or, when its work ended first, was dropped (the campaign flew on). With a handler of our own
    installed it leaves SIGINT alone. Only the main thread has signals (a Dask worker's tasks run
    on others, and write nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: List[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: arrived.append(signum)) for s in _HELD}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    for s in dict.fromkeys(arrived):
        signal.raise_signal(s)


def write_case(out_dir: str, row: Row, history: Optional["pd.DataFrame"]) -> None:
    """The case's history first, then its row: a row on disk means the case is whole."""
    with _signals_held():
        if history is not None:
            _write(pa.Table.from_pandas(history, preserve_index=False),
                   os.path.join(out_dir, "histories", f"{row['id']}.parquet"), **CASE_FILE)
        # A table of one row straight from pyarrow: the same file as pandas', in a third of the time.
        _write(pa.Table.from_pylist([row]), os.path.join(out_dir, "cases", f"{row['id']}.parquet"), **CASE_FILE)


def finished(out_dir: str) -> Dict[str, str]:
    """The cases in DIR already: id -> the hash of the case it was. A file that does not read
    (a copy cut short by hand) is not a finished case."""
    folder = os.path.join(out_dir, "cases")
    done: Dict[str, str] = {}
    if not os.path.isdir(folder):
        return done
    for name in sorted(os.listdir(folder)):
        if not name.endswith(".parquet"):
            continue
        try:
            row = pq.read_table(os.path.join(folder, name), columns=["id", "case_hash"]).to_pylist()
        except Exception:
            continue
        if row:
            done[str(row[0]["id"])] = str(row[0]["case_hash"])
    return done


def gather(out_dir: str, cases: List[dict]) -> "pd.DataFrame":
    """Every row of `cases` that DIR holds, in plan order, as results.parquet (written)."""
    import pandas as pd
    frames = []
    for case in cases:
        path = os.path.join(out_dir, "cases", f"{case['id']}.parquet")
        if os.path.exists(path):
            frames.append(pd.read_parquet(path))
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    _write(pa.Table.from_pandas(table, preserve_index=False), os.path.join(out_dir, "results.parquet"))
    return table


def history(out_dir: str, case_id: str) -> Optional["pd.DataFrame"]:
    """A kept history, or None."""
    import pandas as pd
    path = os.path.join(out_dir, "histories", f"{case_id}.parquet")
    return pd.read_parquet(path) if os.path.exists(path) else None
