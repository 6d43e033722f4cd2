"""A campaign's results on disk, in its folder DIR: one JSON file a case (cases/<id>.json,
written whole by a rename as the case ends, so a stopped campaign keeps every finished case),
the kept histories (histories/<id>.parquet), and results.parquet, every row of the plan's cases
in plan order (pandas and polars read it). A local worker with no core to spare writes its
cases' files itself (pool.py); pyarrow and pandas are imported only where a table is made or
read, so that a worker writing gust rows imports neither."""

import contextlib
import hashlib
import json
import os
import signal
import threading
from typing import TYPE_CHECKING, Any, Dict, Iterator, List, Optional

from .case import Row

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa


def case_hash(case: dict) -> str:
    """What identifies a case's numbers: its plan entry, every field (the script's text
    included), so that --resume reuses a row only for the very same case."""
    return hashlib.sha256(json.dumps(case, sort_keys=True).encode()).hexdigest()


def _write_file(path: str, data: bytes) -> None:
    """`data` at `path`, whole or not at all (written beside it, then renamed)."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".part"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _parquet(table: "pa.Table", **options: Any) -> bytes:
    """`table` as a Parquet file, made in memory: pyarrow's own file stream writes each column on
    its own, which for a small table takes as long as the rest of the write."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **options)
    return sink.getvalue().to_pybytes()


# How a kept history is written: dictionaries and statistics do not pay for one run's history
# (its floats are nearly all distinct: trying a dictionary made it larger). A turbulence history
# takes 2.4 ms so against 5.1 ms; the schema is kept, so it reads back as before, dtypes included.
HISTORY_FILE = {"use_dictionary": False, "write_statistics": False}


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
    """The case's history first, then its row: a row on disk means the case is whole. The row is
    JSON (exact for every float, NaN included): made from Python values, a Parquet row would
    have cost a worker pyarrow's and pandas' import (pyarrow imports pandas on its first
    conversion of Python values: 0.5 s a worker, a tenth of cs25-gusts on 2 workers) and 1.2 ms
    a row, against some 0.1 ms."""
    with _signals_held():
        if history is not None:
            import pyarrow as pa
            _write_file(os.path.join(out_dir, "histories", f"{row['id']}.parquet"),
                        _parquet(pa.Table.from_pandas(history, preserve_index=False), **HISTORY_FILE))
        _write_file(os.path.join(out_dir, "cases", f"{row['id']}.json"), json.dumps(row).encode())


def _rows(out_dir: str) -> Iterator[Row]:
    """The case rows DIR holds. A file that does not read (a copy cut short by hand) is not a
    finished case."""
    folder = os.path.join(out_dir, "cases")
    if not os.path.isdir(folder):
        return
    for name in sorted(os.listdir(folder)):
        if not name.endswith(".json"):
            continue
        try:
            with open(os.path.join(folder, name)) as f:
                row = json.load(f)
        except (OSError, ValueError):
            continue
        if isinstance(row, dict) and "id" in row and "case_hash" in row:
            yield row


def finished(out_dir: str) -> Dict[str, str]:
    """The cases in DIR already: id -> the hash of the case it was."""
    return {str(row["id"]): str(row["case_hash"]) for row in _rows(out_dir)}


def gather(out_dir: str, cases: List[dict]) -> "pd.DataFrame":
    """Every row of `cases` that DIR holds, in plan order, as results.parquet (written)."""
    import pyarrow as pa
    found = {str(row["id"]): row for row in _rows(out_dir)}
    rows = [found[c["id"]] for c in cases if c["id"] in found]
    # Every column any row has (a case that never returned has no figures), in a whole row's
    # order; a figure a case lacks, and a NaN one, is a null, as pandas writes it.
    names = dict.fromkeys(name for row in sorted(rows, key=len, reverse=True) for name in row)
    table = pa.table({name: pa.array([row.get(name) for row in rows], from_pandas=True) for name in names})
    _write_file(os.path.join(out_dir, "results.parquet"), _parquet(table))
    return table.to_pandas()


def history(out_dir: str, case_id: str) -> Optional["pd.DataFrame"]:
    """A kept history, or None."""
    import pandas as pd
    path = os.path.join(out_dir, "histories", f"{case_id}.parquet")
    return pd.read_parquet(path) if os.path.exists(path) else None
