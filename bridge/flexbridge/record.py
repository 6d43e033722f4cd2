"""The CSV time history of a run: its header (csv_header), one line per frame (row_text) and the
file itself (open_csv), every line reaching the file whole as it is written."""

import csv
from typing import Callable, List, Sequence, TextIO

from . import wire
from .aircraft import READ_RATES_TO_NY, READ_THROTTLE, READ_TIME, SURFACES

LOAD_COLUMNS = ["dL_N", "dY_N", "dRoll_N_m", "dM_N_m", "dN_N_m"]


def control_columns() -> List[str]:
    """What a run with a control law adds: each surface's command of the frame (rad, what the law
    wrote into fcs/<s>-cmd-rad; JSBSim's actuator takes it at its next step) and its actuator's
    output at the frame's time (fcs/<s>-act-rad, the part of <s>_rad the law moved)."""
    return [f"{s}_cmd_rad" for s in SURFACES] + [f"{s}_act_rad" for s in SURFACES]


def csv_header(n_modes: int, control: bool = False) -> List[str]:
    """The columns of a run's CSV with `n_modes` flexible modes (none: JSBSim alone), and with
    `control` a control law's (control_columns)."""
    return (["time_s", "V_m_s", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad",
             "theta_rad", "psi_rad", "h_m", "nz_g", "ny_g"] + [f"{s}_rad" for s in SURFACES] + ["throttle"]
            + [f"eta{i + 1}" for i in range(n_modes)] + [f"eta_dot{i + 1}_1_s" for i in range(n_modes)]
            + LOAD_COLUMNS + (control_columns() if control else []))


def open_csv(path: str, n_modes: int, control: bool = False) -> TextIO:
    """The CSV at `path`, its header written. Line-buffered: each row reaches the file whole, as
    it is written, so a run that stops leaves every line complete."""
    out = open(path, "w", newline="", buffering=1)
    csv.writer(out).writerow(csv_header(n_modes, control))
    return out


def _row_values() -> Callable[[Sequence[float], Sequence[float], tuple], tuple]:
    """row_values, with everything it uses a local of the closure: it runs once a frame."""
    at_time, rates_to_ny, at_throttle = READ_TIME, READ_RATES_TO_NY, READ_THROTTLE
    at_v, at_alpha, at_beta, surfaces = wire.STATE_V, wire.STATE_ALPHA, wire.STATE_BETA, wire.STATE_SURFACES
    loads_now, eta_of, eta_dot_of = wire.REPLY_LOADS, wire.reply_eta, wire.reply_eta_dot

    def row_values(state: Sequence[float], reads: Sequence[float], reply: tuple) -> tuple:
        """A frame's values in csv_header's columns: `state` as sent (wire order, STATE_*),
        `reads` from Aircraft.row_reads (aircraft.ROW_READS), `reply` flat (wire.REPLY_*): the
        modal state and the loads at the frame's time."""
        return (reads[at_time], state[at_v], state[at_alpha], state[at_beta], *reads[rates_to_ny],
                *state[surfaces], reads[at_throttle], *eta_of(reply), *eta_dot_of(reply), *reply[loads_now])

    return row_values


row_values = _row_values()


def row_text(state: Sequence[float], reads: Sequence[float], reply: tuple) -> str:
    """The CSV line of a frame: row_values, each its repr. Exactly the bytes csv.writer wrote for
    these floats (none needs quoting), without its per-field checks; the reprs still cost some
    45 us a line."""
    return ",".join(map(repr, row_values(state, reads, reply))) + "\r\n"


def control_values(reply: tuple, actuators: Sequence[float]) -> tuple:
    """What a frame's row gains with a control law, in control_columns' order."""
    return (*wire.reply_commands(reply), *actuators)


def control_text(reply: tuple, actuators: Sequence[float]) -> str:
    """What a frame's CSV line gains with a control law (control_columns), with its leading comma."""
    return "," + ",".join(map(repr, control_values(reply, actuators)))
