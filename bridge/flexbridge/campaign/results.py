"""A campaign's results on disk, in its folder DIR: one Parquet file a case (cases/<id>.parquet,
written whole by a rename as the case ends, so a stopped campaign keeps every finished case),
the kept histories (histories/<id>.parquet), and results.parquet, every row of the plan's cases
in plan order (pandas and polars read both the folder and the file)."""

import contextlib
import hashlib
import json
import os
import signal
import threading
from typing import Dict, Iterator, List, Optional, Union

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .case import Row


def case_hash(case: dict) -> str:
    """What identifies a case's numbers: its plan entry, every field (the script's text
    included), so that --resume reuses a row only for the very same case."""
    return hashlib.sha256(json.dumps(case, sort_keys=True).encode()).hexdigest()


def _write(frame: Union[pd.DataFrame, pa.Table], path: str) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".part"
    if isinstance(frame, pa.Table):
        pq.write_table(frame, tmp)
    else:
        frame.to_parquet(tmp, index=False)
    os.replace(tmp, path)


@contextlib.contextmanager
def _ctrl_c_held() -> Iterator[None]:
    """Ctrl-C waits until the block is done, then raises. pyarrow takes SIGINT over during its
    I/O while Python's default handler is in place: a Ctrl-C there either came out half way
    through a write (a .part left, a finished case lost) or, when its work ended first, was
    dropped (the campaign flew on). With a handler of our own installed it leaves SIGINT alone."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed and previous is signal.default_int_handler:
        raise KeyboardInterrupt


def write_case(out_dir: str, row: Row, history: Optional[pd.DataFrame]) -> None:
    """The case's history first, then its row: a row on disk means the case is whole."""
    with _ctrl_c_held():
        if history is not None:
            _write(history, os.path.join(out_dir, "histories", f"{row['id']}.parquet"))
        # A table of one row straight from pyarrow, the same file as pandas' but a third of the
        # time: the campaign writes one as each case ends, beside its workers on the same cores.
        _write(pa.Table.from_pylist([row]), os.path.join(out_dir, "cases", f"{row['id']}.parquet"))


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
            row = pd.read_parquet(os.path.join(folder, name), columns=["id", "case_hash"])
        except Exception:
            continue
        if len(row):
            done[str(row["id"].iloc[0])] = str(row["case_hash"].iloc[0])
    return done


def gather(out_dir: str, cases: List[dict]) -> pd.DataFrame:
    """Every row of `cases` that DIR holds, in plan order, as results.parquet (written)."""
    frames = []
    for case in cases:
        path = os.path.join(out_dir, "cases", f"{case['id']}.parquet")
        if os.path.exists(path):
            frames.append(pd.read_parquet(path))
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    _write(table, os.path.join(out_dir, "results.parquet"))
    return table


def history(out_dir: str, case_id: str) -> Optional[pd.DataFrame]:
    """A kept history, or None."""
    path = os.path.join(out_dir, "histories", f"{case_id}.parquet")
    return pd.read_parquet(path) if os.path.exists(path) else None
