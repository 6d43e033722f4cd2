"""`python -m flexbridge plot`: the time histories of one or more bridge CSVs (record.csv_header)
overlaid in one figure, rigid-body states beside the flexible modal amplitudes.

This file owns reading and checking those CSVs for plotting and the figure's layout. It uses
matplotlib's object API on the Agg canvas only: no pyplot, no global backend, no display, no LaTeX.
"""

import csv
import math
import os
import re
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

DEFAULT_LABELS = ["rigid", "quasi-static", "dynamic"]

# (CSV column, axis label with its unit, factor from the CSV's SI unit, smallest y span shown).
# The smallest span keeps a panel that barely moves (a cruise, a rigid run) from being autoscaled
# until rounding noise fills it.
DEG = 180.0 / math.pi
STATES = [
    ("alpha_rad", "angle of attack α (deg)", DEG, 0.05),
    ("q_rad_s", "pitch rate q (deg/s)", DEG, 0.1),
    ("nz_g", "load factor n_z (g)", 1.0, 0.01),
    ("theta_rad", "pitch attitude θ (deg)", DEG, 0.05),
    ("h_m", "altitude h (m)", 1.0, 1.0),
]
# Drawn below STATES when a run moved any of them (an aileron or rudder input, a side gust); a
# CSV written before ny was may lack ny_g.
LATERAL_STATES = [
    ("beta_rad", "sideslip β (deg)", DEG, 0.05),
    ("p_rad_s", "roll rate p (deg/s)", DEG, 0.1),
    ("r_rad_s", "yaw rate r (deg/s)", DEG, 0.1),
    ("phi_rad", "bank angle φ (deg)", DEG, 0.05),
    ("ny_g", "load factor n_y (g)", 1.0, 0.01),
]
# A lateral state moved when it left its first value by more than this (SI; a symmetric
# manoeuvre leaves them at rounding, some 1e-10): the summary's rule, flexsim::study::replay::STILL.
LATERAL_STILL = 1e-6
TIME = "time_s"
# The modal amplitudes are scaled so that 1 is 1 m of peak deflection: a millimetre is the
# smallest span worth seeing; the antisymmetric modes of a symmetric manoeuvre sit at 1e-16.
ETA_MIN_SPAN = 1e-3
ETA = re.compile(r"eta(\d+)$")

# Distinct colour and dash for each run, in order; solid lines under the broken ones, so two runs
# that coincide (quasi-static and dynamic, mostly) both stay visible.
STYLES = [
    ("black", "-"), ("tab:blue", "--"), ("tab:red", "-"), ("tab:green", "-."),
    ("tab:purple", ":"), ("tab:orange", "--"), ("tab:brown", "-."), ("tab:cyan", ":"),
]
LINE_WIDTH = 1.0
DPI = 100
SIZE_WITH_MODES_IN = (16.0, 18.0)  # 1600 x 1800 px at DPI
SIZE_STATES_ONLY_IN = (10.0, 14.0)


# Fixed here so a user's matplotlibrc cannot turn on LaTeX or change the look of the figure.
RC = {"text.usetex": False, "font.size": 11, "axes.titlesize": "large", "legend.fontsize": "large",
      "savefig.bbox": None, "savefig.transparent": False, "savefig.facecolor": "white"}


class PlotError(Exception):
    """A CSV or an output that cannot be plotted; the message names the file and what is wrong."""


@dataclass
class Run:
    """One CSV's time history, in the CSV's units (SI, rad)."""
    path: str
    label: str
    time_s: np.ndarray
    states: Dict[str, np.ndarray]
    eta: List[np.ndarray] = field(default_factory=list)  # eta[i] is mode i+1; empty without a daemon

    @property
    def n_modes(self) -> int:
        return len(self.eta)

    @property
    def flexible(self) -> bool:
        """A run at the rigid level writes eta columns of exact zeros: nothing to show."""
        return any(np.any(e != 0.0) for e in self.eta)


def read_run(path: str, label: Optional[str] = None) -> Run:
    """Reads a CSV written by `flexsim fly --out` (or `python -m flexbridge run --out`)."""
    label = label if label is not None else os.path.splitext(os.path.basename(path))[0]
    try:
        f = open(path, newline="")
    except FileNotFoundError:
        raise PlotError(f"{path}: no such file (make one with `flexsim fly SCRIPT --out {path}`)")
    except OSError as e:
        raise PlotError(f"{path}: cannot read it: {e.strerror}")
    with f:
        reader = csv.reader(f)
        try:
            header = next(reader, None)
            if not header:
                raise PlotError(f"{path}: the file is empty (no header line)")
            header = [h.strip() for h in header]
            index = {name: i for i, name in enumerate(header)}
            wanted = [TIME] + [s[0] for s in STATES]
            for name in wanted:
                if name not in index:
                    raise PlotError(f"{path}: no column {name!r} in the header; expected a CSV "
                                    f"written by `flexsim fly --out` (columns time_s, alpha_rad, ...)")
            state_columns = wanted[1:] + [s[0] for s in LATERAL_STATES if s[0] in index]
            wanted = [TIME] + state_columns
            modes = sorted(int(m.group(1)) for m in map(ETA.match, header) if m)
            if modes != list(range(1, len(modes) + 1)):
                raise PlotError(f"{path}: the eta columns are {', '.join(f'eta{i}' for i in modes)};"
                                f" expected eta1..etaN without gaps")
            wanted += [f"eta{i}" for i in modes]
            columns = [index[name] for name in wanted]
            rows = []
            for row in reader:
                if not row:
                    continue
                if len(row) != len(header):
                    raise PlotError(f"{path}, line {reader.line_num}: {len(row)} fields, the header "
                                    f"has {len(header)} (a truncated or mixed file?)")
                try:
                    rows.append([float(row[i]) for i in columns])
                except ValueError:
                    bad = next(n for n, i in zip(wanted, columns) if not _is_float(row[i]))
                    raise PlotError(f"{path}, line {reader.line_num}: column {bad!r} is "
                                    f"{row[index[bad]]!r}, not a number")
        except csv.Error as e:
            raise PlotError(f"{path}, line {reader.line_num}: not a CSV file: {e}")
        except UnicodeDecodeError:
            raise PlotError(f"{path}: not a text CSV file")
    if not rows:
        raise PlotError(f"{path}: a header but no rows of data")
    data = np.array(rows, dtype=float).T
    n_states = len(state_columns)
    return Run(path=path, label=label, time_s=data[0],
               states={name: data[1 + k] for k, name in enumerate(state_columns)},
               eta=[data[1 + n_states + i] for i in range(len(modes))])


def shown_states(runs: Sequence[Run]) -> list:
    """The state panels of a figure of `runs`: STATES, and LATERAL_STATES (those some run has)
    when a run moved any of them."""
    lateral = [s for s in LATERAL_STATES if any(s[0] in r.states for r in runs)]
    moved = any(np.nanmax(np.abs(r.states[c] - r.states[c][0])) > LATERAL_STILL
                for r in runs for c, *_ in lateral if c in r.states)
    return STATES + (lateral if moved else [])


def _is_float(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def default_title(runs: Sequence[Run]) -> str:
    """The run name that `flexsim fly` put in the file names (runs/<script>-<level>.csv): the
    names' common part up to a separator, else all of them."""
    stems = [os.path.splitext(os.path.basename(r.path))[0] for r in runs]
    names = list(dict.fromkeys(re.sub(r"[-_.](rigid|quasi-static|quasi_static|dynamic)$", "", s)
                               for s in stems))
    name = names[0]
    if len(names) > 1:
        prefix = os.path.commonprefix(names)
        whole = all(len(n) == len(prefix) or n[len(prefix)] in "-_." for n in names)
        name = prefix if whole else re.sub(r"[^-_.]*$", "", prefix)
        name = name.rstrip("-_. ") or ", ".join(names)
    n_modes = max((r.n_modes for r in runs if r.flexible), default=0)
    return f"{name} ({n_modes} flexible mode{'s' if n_modes > 1 else ''})" if n_modes else name


def _limit(ax, values: Sequence[np.ndarray], min_span: float, unit: str = "") -> bool:
    """Autoscaled y-limits, but never narrower than `min_span` around the data's middle; a panel
    held at the minimum says so, with how much a run varies at most, so a flat line (or two runs
    flat at different levels) is not misread."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return False
    lo = min(float(v.min()) for v in finite)
    hi = max(float(v.max()) for v in finite)
    if hi - lo >= min_span:
        return False
    mid = 0.5 * (lo + hi)
    ax.set_ylim(mid - 0.5 * min_span, mid + 0.5 * min_span)
    varies = max(float(v.max() - v.min()) for v in finite)
    ax.text(0.99, 0.92, f"flat: varies by {varies:.1g}{unit}", transform=ax.transAxes, ha="right",
            va="top", fontsize="medium", color="0.35")
    return True


def build_figure(runs: Sequence[Run], title: Optional[str] = None) -> Figure:
    """The figure, unsaved: left column the rigid-body states of every run, right column eta_1..eta_N
    of the runs with flexible motion (none: the left column alone). Axes share the time axis."""
    with matplotlib.rc_context(RC):
        return _build(runs, title)


def _build(runs: Sequence[Run], title: Optional[str]) -> Figure:
    if not runs:
        raise PlotError("no runs to plot")
    flexible = [r for r in runs if r.flexible]
    n_modes = max((r.n_modes for r in flexible), default=0)
    states = shown_states(runs)
    size = SIZE_WITH_MODES_IN if n_modes else SIZE_STATES_ONLY_IN
    if len(states) > len(STATES):  # more panels, as tall each
        size = (size[0], size[1] * max(1.0, len(states) / max(len(STATES), n_modes)))
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    fig.get_layout_engine().set(h_pad=0.04, w_pad=0.08, hspace=0.0, wspace=0.04)
    styles = {id(r): STYLES[k % len(STYLES)] for k, r in enumerate(runs)}

    def draw(ax: Axes, run: Run, y: np.ndarray) -> Line2D:
        colour, dash = styles[id(run)]
        # Broken lines above solid ones (see STYLES).
        return ax.plot(run.time_s, y, color=colour, linestyle=dash, linewidth=LINE_WIDTH,
                       label=run.label, zorder=2.5 if dash != "-" else 2.0)[0]

    def dress(ax: Axes, ylabel: str, bottom: bool) -> None:
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.4, alpha=0.6)
        # Plain numbers: an altitude of 10015.3 m should not read "+1.0015e4".
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.tick_params(labelbottom=bottom)
        if bottom:
            ax.set_xlabel("time (s)")

    outer = fig.add_gridspec(1, 2 if n_modes else 1)
    left = outer[0, 0].subgridspec(len(states), 1)
    share = None
    handles = []
    for k, (column, ylabel, factor, min_span) in enumerate(states):
        ax = fig.add_subplot(left[k, 0], sharex=share)
        share = share or ax
        having = [r for r in runs if column in r.states]
        ys = [r.states[column] * factor for r in having]
        lines = [draw(ax, r, y) for r, y in zip(having, ys)]
        if k == 0:
            handles = lines
            # Two lines when the modal column's title has two, so the top panels line up.
            two = n_modes and any(not r.flexible for r in runs)
            ax.set_title("rigid-body states" + ("\nall runs" if two else ""))
        _limit(ax, ys, min_span, " " + ylabel[ylabel.rindex("(") + 1:-1])
        dress(ax, ylabel, bottom=k == len(states) - 1)

    if n_modes:
        right = outer[0, 1].subgridspec(n_modes, 1)
        for i in range(n_modes):
            ax = fig.add_subplot(right[i, 0], sharex=share)
            shown = [r for r in flexible if r.n_modes > i]
            ys = [r.eta[i] for r in shown]
            for r, y in zip(shown, ys):
                draw(ax, r, y)
            if i == 0:
                hidden = [r.label for r in runs if not r.flexible]
                # On a line of its own: the labels can be long ("JSBSim alone, rigid").
                note = f"\n{', '.join(hidden)}: η ≡ 0, not drawn" if hidden else ""
                ax.set_title(f"modal amplitudes, 1 = 1 m peak deflection{note}")
            _limit(ax, ys, ETA_MIN_SPAN)
            dress(ax, f"η{i + 1} (–)", bottom=i == n_modes - 1)

    t0 = min(float(r.time_s[0]) for r in runs)
    t1 = max(float(r.time_s[-1]) for r in runs)
    if t1 > t0:
        share.set_xlim(t0, t1)
    # Per column: each column's labels in one line (all together would pull them across).
    fig.align_ylabels(fig.axes[:len(states)])
    fig.align_ylabels(fig.axes[len(states):])
    # The title is the legend's: constrained layout stacks a suptitle and an outside legend on
    # top of each other, and one block at the top reads as "what is this, which line is which".
    fig.legend(handles=handles, loc="outside upper center", ncols=min(len(runs), 5),
               frameon=False, handlelength=3.0,
               title=title if title is not None else default_title(runs), title_fontsize="x-large")
    return fig


def plot(csvs: Sequence[str], out: str, labels: Optional[Sequence[str]] = None,
         title: Optional[str] = None) -> dict:
    """Reads the CSVs, builds the figure and writes it to `out` (PNG; .pdf and .svg also work).
    `labels`: one per CSV; by default rigid, quasi-static, dynamic for three CSVs, else the stems."""
    if not csvs:
        raise PlotError("give at least one CSV")
    if labels is None:
        labels = DEFAULT_LABELS if len(csvs) == len(DEFAULT_LABELS) else [None] * len(csvs)
    elif len(labels) != len(csvs):
        raise PlotError(f"{len(labels)} labels in --labels but {len(csvs)} CSV(s) to plot: give "
                        f"one label per CSV")
    runs = [read_run(path, label) for path, label in zip(csvs, labels)]
    fig = build_figure(runs, title)
    parent = os.path.dirname(out)
    try:
        if parent:
            os.makedirs(parent, exist_ok=True)
        with matplotlib.rc_context(RC):
            fig.savefig(out, dpi=DPI)
    except OSError as e:
        raise PlotError(f"{out}: cannot write the figure: {e.strerror or e}")
    except ValueError as e:  # an extension matplotlib has no writer for
        raise PlotError(f"{out}: {e}")
    return {"figure": out, "runs": len(runs), "axes": len(fig.axes),
            "flexible_modes": max((r.n_modes for r in runs if r.flexible), default=0)}
