"""One case of a campaign: its script flown in lockstep (flexbridge.Flexible, the same frame
loop as `flexsim fly`) from the case alone, and its figures: the peak and RMS excursion of each
signal from its value at the disturbance's onset. Runs in a worker process, local or Dask's; it
imports pandas only for a history it keeps (a worker's start-up is part of a campaign's time)."""

import math
import os
import tempfile
import time
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..client import DEFAULT_IDLE, DEFAULT_SPIN_US, ClientOptions, DaemonError
from ..errors import BridgeError
from ..fdm import load_fdm
from ..flexible import Flexible
from ..record import LOAD_COLUMNS

# The signals whose excursions a case reports, beside every eta_i (CSV columns, flexsim fly's).
SIGNALS = ["nz_g", "ny_g", "q_rad_s", "alpha_rad", "beta_rad", "p_rad_s", "r_rad_s"] + LOAD_COLUMNS
# What a turbulence case always returns of its history, for the exceedance curves: the vertical
# response (nz, eta1) and the lateral one (ny, and the first anti-symmetric mode: lateral_mode).
TURBULENCE_HISTORY = ["time_s", "nz_g", "eta1", "ny_g"]
# How many modes a case reports eta_i for, whatever its configuration has (absent ones are NaN).
MAX_MODES = 9

Row = Dict[str, Any]

if TYPE_CHECKING:
    import pandas as pd


def signal_names() -> List[str]:
    """Every signal a row has figures of: SIGNALS, then eta1..eta9."""
    return SIGNALS + [f"eta{i + 1}" for i in range(MAX_MODES)]


def first_antisymmetric(modes: Dict[str, list], conf: str) -> Optional[int]:
    """The number (1-based, eta_i) of `conf`'s first anti-symmetric mode in plan.json's "modes"
    (Table 9 with each mode's symmetry); None without one, or with a plan written before."""
    return next((i + 1 for i, m in enumerate(modes.get(conf, [])) if not m.get("symmetric", True)), None)


def lateral_mode(modes: Dict[str, list], conf: str) -> Optional[str]:
    """The signal of the mode a side gust or lateral turbulence bends most: `conf`'s first
    anti-symmetric one (eta1, the first wing bending, is symmetric); None if the plan does not
    say."""
    anti = first_antisymmetric(modes, conf)
    return None if anti is None else f"eta{anti}"


def factors(case: dict) -> Row:
    """The case's factors, as the row's first columns."""
    gust = case.get("gust") or {}
    return {"id": case["id"], "conf": case["conf"], "level": case["level"], "damping": case["damping"],
            "law": case["law"], "kind": case["kind"], "script": case["script"], "seed": case["seed"],
            "direction": case["direction"], "gradient_ft": case["gradient_ft"],
            "alleviation_factor": gust.get("alleviation_factor"),
            "u_ds_eas_m_s": gust.get("u_ds_eas_m_s"), "u_ds_tas_m_s": gust.get("u_ds_tas_m_s"),
            "onset_s": case["onset_s"]}


def excursions(columns: Sequence[str], history: np.ndarray, onset_s: float) -> Row:
    """For every signal of signal_names(): `<s>_peak`, the excursion from the value at the onset
    of largest magnitude (signed), and `<s>_rms`, the RMS of the excursion, over the frames from
    the onset on; NaN for a signal the history (a frame a row, `columns` its columns) lacks or a
    history with no frame past the onset."""
    at = {name: j for j, name in enumerate(columns)}
    t = history[:, at["time_s"]] if "time_s" in at else np.empty(0)
    # The frame at the onset: the disturbance is zero there (a one-minus-cosine starts at 0).
    start = int(np.searchsorted(t, onset_s - 1e-6))
    row: Row = {}
    for name in signal_names():
        peak = rms = math.nan
        if name in at and start < len(t):
            x = history[start:, at[name]]
            d = x - x[0]
            i = int(np.argmax(np.abs(d)))
            peak, rms = float(d[i]), float(np.sqrt(np.mean(d * d)))
        row[f"{name}_peak"], row[f"{name}_rms"] = peak, rms
    return row


def _options(settings: dict) -> ClientOptions:
    """The UDP client's (and its daemon's) idle strategy, as the plan gives it."""
    idle = settings.get("idle") or {}
    return ClientOptions(idle=idle.get("strategy", DEFAULT_IDLE),
                         spin_us=idle.get("spin_us") if idle.get("spin_us") is not None else DEFAULT_SPIN_US)


def run_case(case: dict, settings: dict) -> Tuple[Row, Optional["pd.DataFrame"]]:
    """Flies `case` (a plan.json case) with `settings` (the plan's root, transport, cache and
    histories) and returns its row and the history to keep (all columns with "histories";
    TURBULENCE_HISTORY and the lateral mode for a turbulence case; else None). A case that
    cannot finish (a refused frame, a script JSBSim cannot load) is a row with its error and the
    frames it flew: the campaign goes on."""
    root = os.environ.get("FLEXSIM_ROOT") or settings["root"]
    row = factors(case)
    row.update(completed=False, error="", frames=0, sim_s=0.0, wall_s=0.0)
    started = time.perf_counter()
    history = None
    with tempfile.TemporaryDirectory(prefix="flexsim-case-") as tmp:
        script = os.path.join(tmp, f"{case['id']}.xml")
        with open(script, "w") as f:
            f.write(case["script_text"])
        frames: List[tuple] = []
        columns: List[str] = []
        try:
            seed = {} if case["seed"] is None else {"simulation/randomseed": float(case["seed"])}
            fdm = load_fdm(root, script, None, properties=seed)
            law = case["law_file"]
            if law is not None and not os.path.isabs(law):
                law = os.path.join(root, law)
            with Flexible(fdm, conf=case["conf"], level=case["level"], damping=case["zeta"] or None,
                          transport=settings["transport"], control=law, rows=frames.append, eta_bound=None,
                          cache_tolerance=settings.get("cache_tolerance"),
                          cached_flows=settings.get("cached_flows"), options=_options(settings)) as flex:
                columns = flex.columns
                now_s = fdm.get_property_manager().get_node("simulation/sim-time-sec", False).get_double_value
                end_s = math.inf if case["end_s"] is None else case["end_s"] - 1e-9
                try:
                    while now_s() < end_s and flex.run():
                        pass
                finally:
                    row["frames"] = flex.frames
            row["completed"] = True
        except (BridgeError, DaemonError) as e:
            row["error"] = str(e)
        except Exception as e:  # JSBSim's own exceptions, a bad file: recorded, the campaign goes on
            row["error"] = f"{type(e).__name__}: {e}"
    history = np.array(frames, dtype=float).reshape(len(frames), len(columns))
    row["wall_s"] = time.perf_counter() - started
    if len(history):
        row["sim_s"] = float(history[-1, columns.index("time_s")])
    row.update(excursions(columns, history, case["onset_s"]))
    kept = []
    if settings.get("histories"):
        kept = columns
    elif case["kind"] == "turbulence":
        anti = lateral_mode(settings.get("modes") or {}, case["conf"])
        kept = TURBULENCE_HISTORY + ([anti] if anti else [])
    kept = [c for c in dict.fromkeys(kept) if c in columns]
    if not kept:
        return row, None
    import pandas as pd
    return row, pd.DataFrame(history[:, [columns.index(c) for c in kept]], columns=kept)
