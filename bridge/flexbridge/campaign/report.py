"""A campaign's summary (summary.md) and figures: for gusts, the peak load-factor excursions and
those of the mode the gust bends (eta1; a lateral gust's first anti-symmetric mode) against the
gradient, a line per configuration and level, and the dynamic response factor (a flexible level's
peak over the rigid one's); for turbulence, the RMS over the seeds beside the linear model's
prediction, and the exceedance curves of nz and eta1, ny and the first anti-symmetric mode. Reads
only the results table, the plan and the kept histories."""

import math
import os
from typing import Dict, List, Optional, Tuple

import numpy as np
import pandas as pd

from . import results
from .case import lateral_mode

LEVEL_ORDER = ["rigid", "quasi-static", "dynamic"]
LEVEL_STYLE = {"rigid": ("-", "o"), "quasi-static": (":", "s"), "dynamic": ("--", "^")}
COLOURS = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown"]
RC = {"text.usetex": False, "font.size": 10, "savefig.facecolor": "white"}
GROUP = ["conf", "level", "damping", "law"]


def write(out_dir: str, plan: dict, table: pd.DataFrame, summary: dict) -> Dict[str, object]:
    """summary.md and the figures in `out_dir`; their paths."""
    figures: List[str] = []
    lines = [f"# {plan.get('title') or 'Campaign'}", "",
             f"{summary['cases']} cases ({summary['flown']} flown now on {summary['where']}, "
             f"{summary['kept']} kept from before, {summary['failed']} failed now); transport "
             f"{summary['transport']}."]
    if summary.get("frames_per_s"):
        lines.append(f"Throughput: {summary['frames']} frames in {summary['wall_s']:.1f} s, "
                     f"{summary['frames_per_s']:.0f} frames/s over the whole campaign.")
    lines.append("")
    done = table[table["completed"]] if len(table) else table
    gusts = done[done["kind"] == "gust"] if len(done) else done
    if len(gusts):
        lines += gust_tables(gusts, plan.get("modes") or {})
        figures.append(gust_figure(gusts, plan.get("modes") or {}, os.path.join(out_dir, "gusts.png")))
    turbulence = done[done["kind"] == "turbulence"] if len(done) else done
    if len(turbulence):
        lines += turbulence_table(turbulence, plan.get("theory") or [])
        figures.append(exceedance_figure(out_dir, turbulence, plan.get("modes") or {},
                                         os.path.join(out_dir, "turbulence.png")))
    scripts = done[done["kind"] == "script"] if len(done) else done
    if len(scripts):
        lines += script_table(scripts)
    failed = table[~table["completed"]] if len(table) else table
    if len(failed):
        lines += ["## Failed cases", "", "| case | frames | error |", "|---|---:|---|"]
        lines += [f"| {r.id} | {r.frames} | {str(r.error).replace('|', '/')} |" for r in failed.itertuples()]
        lines.append("")
    lines += ["Every case's figures: results.parquet (pandas.read_parquet); `<signal>_peak` is the "
              "signed excursion of largest magnitude from the value at the disturbance's onset, "
              "`<signal>_rms` its RMS from the onset on.", ""]
    path = os.path.join(out_dir, "summary.md")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return {"summary": path, "figures": figures, "results": os.path.join(out_dir, "results.parquet")}


def _levels(frame: pd.DataFrame) -> List[str]:
    return [lv for lv in LEVEL_ORDER if lv in set(frame["level"])]


def load_factor(gusts: pd.DataFrame, direction: str) -> Tuple[str, str]:
    """The load factor a gust of `direction` is read by, (signal, symbol): ny for a lateral gust
    (nz hardly moves there), nz for a vertical one (and for rows written before ny was)."""
    if direction == "lateral" and "ny_g_peak" in gusts.columns:
        return "ny_g", "Δny"
    return "nz_g", "Δnz"


def gust_tables(gusts: pd.DataFrame, modes: Dict[str, list]) -> List[str]:
    """Per configuration and direction: U_ds and the peak load factor (|dnz|, |dny| for a lateral
    gust) and |deta1| of each level by gradient, with each flexible level's dynamic response
    factor over the rigid one; a lateral gust's table adds the first anti-symmetric mode, the
    one it bends (eta1 is symmetric)."""
    lines = ["## CS 25.341(a) discrete gusts", "",
             "Peak excursions from the trim: |Δnz| (g) for vertical gusts, |Δny| (g) for lateral ones, "
             "|Δη1|, and for lateral gusts the first anti-symmetric mode's |Δηk|; DRF = a flexible "
             "level's peak load factor over the rigid one's.", ""]
    levels = _levels(gusts)
    flexible = [lv for lv in levels if lv != "rigid"]
    for (conf, direction, damping, law), g in gusts.groupby(["conf", "direction", "damping", "law"], sort=False):
        signal, symbol = load_factor(gusts, direction)
        peak = f"{signal}_peak"
        head = ["H (ft)", "U_ds TAS (m/s)"] + [f"|{symbol}| {lv}" for lv in levels]
        if "rigid" in levels:
            head += [f"DRF {lv}" for lv in flexible]
        head += [f"|Δη1| {lv}" for lv in flexible]
        bent = bent_mode(modes, conf, direction)
        if bent != "eta1":
            head += [f"|Δη{bent[3:]}| {lv}" for lv in flexible]
        lines += [f"### {conf}, {direction} gust" + ("" if damping == "stable" else f", dampings {damping}")
                  + ("" if law == "none" else f", law {law}"), "",
                  "| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
        for h, at in g.groupby("gradient_ft"):
            by = {r.level: r for r in at.itertuples()}
            first = next(iter(by.values()))
            cells = [f"{h:g}", f"{first.u_ds_tas_m_s:.2f}"]
            cells += [f"{abs(getattr(by[lv], peak)):.4f}" if lv in by else "" for lv in levels]
            if "rigid" in levels:
                cells += [f"{abs(getattr(by[lv], peak)) / abs(getattr(by['rigid'], peak)):.3f}"
                          if lv in by and "rigid" in by and getattr(by["rigid"], peak) != 0 else ""
                          for lv in flexible]
            cells += [f"{abs(by[lv].eta1_peak):.4g}" if lv in by else "" for lv in flexible]
            if bent != "eta1":
                cells += [f"{abs(getattr(by[lv], f'{bent}_peak')):.4g}" if lv in by else "" for lv in flexible]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def monte_carlo_rms(rms: np.ndarray) -> Tuple[float, float]:
    """The RMS over a set of runs, sqrt of the mean of each run's mean square (what the theory's
    RMS estimates; the mean of the RMS values would be biased low), and its standard error."""
    squares = np.asarray(rms, dtype=float) ** 2
    value = float(np.sqrt(np.mean(squares)))
    if len(squares) < 2 or value == 0:
        return value, math.nan
    return value, float(np.std(squares, ddof=1) / math.sqrt(len(squares)) / (2 * value))


def turbulence_table(turbulence: pd.DataFrame, theory: List[dict]) -> List[str]:
    """The RMS of Δnz and Δη1 over the seeds with its standard error, beside the linear model's
    prediction for the same spectrum and window when the plan has it."""
    lines = ["## Turbulence", "",
             "RMS from the trim over each whole run, over the seeds (the root of the mean square) ± "
             "its standard error; the theory is the linear model driven by JSBSim's turbulence "
             "spectrum over the same window (docs/turbulence.md).", "",
             "| conf | level | dampings | law | script | seeds | RMS Δnz (g) | theory | ratio | RMS Δη1 | theory | ratio |",
             "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for (conf, level, damping, law, script), g in turbulence.groupby(GROUP + ["script"], sort=False):
        t = _theory(theory, conf, level, damping, script) if law == "none" else None
        cells = [conf, level, damping, law, script, str(len(g))]
        for name, key in (("nz_g", "nz_rms_g"), ("eta1", "eta1_rms")):
            if name == "eta1" and level == "rigid":
                cells += ["—", "", ""]  # the rigid aircraft has no eta
                continue
            mean, se = monte_carlo_rms(g[f"{name}_rms"].to_numpy(dtype=float))
            predicted = t.get(key) if t else None
            cells += [f"{mean:.4g} ± {se:.2g}" if math.isfinite(se) else f"{mean:.4g}",
                      f"{predicted:.4g}" if predicted else "",
                      f"{mean / predicted:.3f}" if predicted else ""]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def _theory(theory: List[dict], conf: str, level: str, damping: str, script: str) -> Optional[dict]:
    for t in theory:
        if (t.get("conf"), t.get("level"), t.get("damping"), t.get("script")) == (conf, level, damping, script):
            return t
    return None


def script_table(scripts: pd.DataFrame) -> List[str]:
    lines = ["## Scripts", "", "| case | |Δnz| peak (g) | Δnz RMS (g) | |Δη1| peak | Δη1 RMS |",
             "|---|---:|---:|---:|---:|"]
    lines += [f"| {r.id} | {abs(r.nz_g_peak):.4g} | {r.nz_g_rms:.4g} | {abs(r.eta1_peak):.4g} | {r.eta1_rms:.4g} |"
              for r in scripts.itertuples()]
    lines.append("")
    return lines


def _figure(rows: int, cols: int, size):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def bent_mode(modes: Dict[str, list], conf: str, direction: str) -> str:
    """The mode a gust of `direction` bends, as its row's signal: eta1 (the first wing bending,
    symmetric) for a vertical gust, the first anti-symmetric mode for a lateral one (eta1 where
    the plan does not say which that is)."""
    return (lateral_mode(modes, conf) if direction == "lateral" else None) or "eta1"


def gust_figure(gusts: pd.DataFrame, modes: Dict[str, list], path: str) -> str:
    """Peak |Δnz| (|Δny| for a lateral gust) and the peak |Δη| of the mode the gust bends
    (bent_mode: η1 for a vertical gust, the first anti-symmetric mode for a lateral one) against
    the gradient, a row per direction, a colour per configuration, a line style per level: the
    rigid and the flexible envelopes side by side."""
    import matplotlib
    directions = list(dict.fromkeys(gusts["direction"]))
    confs = list(dict.fromkeys(gusts["conf"]))
    with matplotlib.rc_context(RC):
        fig, axes = _figure(len(directions), 2, (12, 4 * len(directions) + 1))
        for i, direction in enumerate(directions):
            d = gusts[gusts["direction"] == direction]
            signal, symbol = load_factor(gusts, direction)
            bent = {conf: bent_mode(modes, conf, direction) for conf in confs}
            for c, conf in enumerate(confs):
                for level in _levels(d):
                    g = d[(d["conf"] == conf) & (d["level"] == level)].sort_values("gradient_ft")
                    if not len(g):
                        continue
                    style, marker = LEVEL_STYLE[level]
                    for j, name in enumerate((signal, bent[conf])):
                        if j == 1 and level == "rigid":
                            continue  # the rigid aircraft has no eta
                        label = f"{conf} {level}" + (f", η{name[3:]}" if j == 1 and name != "eta1" else "")
                        axes[i][j].plot(g["gradient_ft"], g[f"{name}_peak"].abs(), linestyle=style,
                                        marker=marker, color=COLOURS[c % len(COLOURS)], label=label)
            axes[i][0].set_ylabel(f"{direction} gust: peak |{symbol}| (g)")
            bends = "|Δη1|" if set(bent.values()) == {"eta1"} else "|Δη| of the first anti-symmetric mode"
            axes[i][1].set_ylabel(f"{direction} gust: peak {bends}")
            for ax in axes[i]:
                ax.set_xlabel("gust gradient H (ft)")
                ax.grid(True, alpha=0.3)
                ax.legend(fontsize="small")
        fig.suptitle("CS 25.341(a) discrete gusts: peak excursions from trim, rigid vs flexible")
        fig.tight_layout()
        fig.savefig(path)
    return path


def exceedances(x: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """How many times the signal crosses each level away from zero: upward for a level above
    zero, downward for one below (Rice's count, the loads engineer's exceedance)."""
    counts = np.zeros(len(levels))
    for k, y in enumerate(levels):
        if y >= 0:
            counts[k] = np.count_nonzero((x[:-1] < y) & (x[1:] >= y))
        else:
            counts[k] = np.count_nonzero((x[:-1] > y) & (x[1:] <= y))
    return counts


def exceedance_figure(out_dir: str, turbulence: pd.DataFrame, modes: Dict[str, list], path: str) -> str:
    """Exceedances per second against the level, a curve per configuration and level, every
    seed's history pooled: of Δnz and Δη1 (the vertical response), and of Δny and the first
    anti-symmetric mode's Δη (lateral_mode: the lateral one; histories kept before it was
    leave that row's curves out)."""
    import matplotlib
    with matplotlib.rc_context(RC):
        fig, axes = _figure(2, 2, (13, 10))
        for c, ((conf, level, damping, law), g) in enumerate(turbulence.groupby(GROUP, sort=False)):
            style, _ = LEVEL_STYLE[level]
            label = f"{conf} {level}" + ("" if law == "none" else f" {law}")
            anti = lateral_mode(modes, conf)
            for (i, j), name in zip(((0, 0), (0, 1), (1, 0), (1, 1)), ("nz_g", "eta1", "ny_g", anti)):
                if name is None or (j == 1 and level == "rigid"):
                    continue
                runs = []
                for case_id in g["id"]:
                    h = results.history(out_dir, case_id)
                    if h is not None and name in h.columns and len(h) > 1:
                        x = h[name].to_numpy(dtype=float)
                        runs.append((x - x[0], float(h["time_s"].iloc[-1] - h["time_s"].iloc[0])))
                if not runs:
                    continue
                top = max(float(np.max(np.abs(x))) for x, _ in runs)
                if top == 0:
                    continue
                levels = np.linspace(-top, top, 161)
                counts = sum(exceedances(x, levels) for x, _ in runs)
                seconds = sum(s for _, s in runs)
                rate = np.where(counts > 0, counts / seconds, np.nan)
                axes[i][j].semilogy(levels, rate, linestyle=style, color=COLOURS[c % len(COLOURS)],
                                    label=label + (f", η{name[3:]}" if (i, j) == (1, 1) else ""))
        axes[0][0].set_xlabel("Δnz from trim (g)")
        axes[0][1].set_xlabel("Δη1 from trim")
        axes[1][0].set_xlabel("Δny from trim (g)")
        axes[1][1].set_xlabel("Δη of the first anti-symmetric mode, from trim")
        for ax in (a for row in axes for a in row):
            ax.set_ylabel("exceedances per second")
            ax.grid(True, which="both", alpha=0.3)
            if ax.lines:
                ax.legend(fontsize="small")
        fig.suptitle("Turbulence: exceedance curves over every seed")
        fig.tight_layout()
        fig.savefig(path)
    return path
