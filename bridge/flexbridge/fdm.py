"""JSBSim's executive made ready to fly: a script, or an aircraft at its generated initial
condition (aircraft/NAME/cruise.xml, the paper's flight condition), loaded and initialized; and
the end time of a script's run. The one module that imports jsbsim."""

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Callable, Mapping, Optional

# JSBSim prints a banner when an executive is built, before any set_debug_level can stop it.
os.environ.setdefault("JSBSIM_DEBUG", "0")
# jsbsim imports numpy, whose OpenBLAS starts a worker thread per core that wakes now and then
# (some 2,000 instructions a frame under callgrind) for work a run never gives it: one thread.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import jsbsim  # noqa: E402

from .errors import BridgeError  # noqa: E402
from .conversions import FT_M, NMI_M  # noqa: E402

# The initial condition `flexsim gen-aircraft` writes beside each aircraft (src/jsbsim/aircraft.rs).
CRUISE_IC = "cruise"


@dataclass(frozen=True)
class InitialCondition:
    """The flight condition of an initialization file, in the units JSBSim's ic/ properties take."""

    h_sl_ft: float
    vt_fps: float
    gamma_deg: float


def _to_ft(value: float, unit: str) -> Optional[float]:
    return {"FT": value, "M": value / FT_M}.get(unit)


def _to_fps(value: float, unit: str) -> Optional[float]:
    return {"FT/SEC": value, "M/SEC": value / FT_M, "KTS": value * NMI_M / 3600.0 / FT_M}.get(unit)


def _to_deg(value: float, unit: str) -> Optional[float]:
    return {"DEG": value, "RAD": math.degrees(value)}.get(unit)


def read_initial_condition(path: str) -> InitialCondition:
    """The altitude, speed and flight path angle of the initialization file at `path` (JSBSim's
    <initialize>: altitudeMSL, vt, gamma), converted from the units its attributes give; JSBSim's
    defaults (FT, FT/SEC, DEG) where none is given, a missing gamma is level flight."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise BridgeError(f"cannot read the initial condition {path}: {e}; `flexsim gen-aircraft` "
                          f"writes it") from e

    def value(tag: str, default_unit: str, convert: Callable[[float, str], Optional[float]],
              default: Optional[float] = None) -> float:
        element = root.find(tag)
        if element is None or not (element.text or "").strip():
            if default is not None:
                return default
            raise BridgeError(f"{path} has no <{tag}>")
        unit = element.get("unit", default_unit)
        try:
            number = float(element.text)
        except ValueError:
            raise BridgeError(f"{path}: <{tag}> {element.text.strip()!r} is not a number") from None
        converted = convert(number, unit)
        if converted is None:
            raise BridgeError(f"{path}: <{tag}> in unit {unit!r}, which the bridge does not convert")
        return converted

    return InitialCondition(h_sl_ft=value("altitudeMSL", "FT", _to_ft),
                            vt_fps=value("vt", "FT/SEC", _to_fps),
                            gamma_deg=value("gamma", "DEG", _to_deg, 0.0))


def aircraft_condition(fdm: "jsbsim.FGFDMExec") -> InitialCondition:
    """The generated initial condition of the aircraft `fdm` has loaded: the paper's condition."""
    return read_initial_condition(os.path.join(fdm.get_full_aircraft_path(), f"{CRUISE_IC}.xml"))


def load_fdm(root: str, script: Optional[str], aircraft: Optional[str],
             dt_s: Optional[float] = None,
             properties: Mapping[str, float] = {}) -> "jsbsim.FGFDMExec":
    """JSBSim with the script (or the aircraft at its generated initial condition's altitude,
    speed and flight path, no trim requested) loaded and initialized; `dt_s` replaces the
    script's time step (its events are in time, they fire at the same times); `properties` are
    set after the script's own and before the initialization (a campaign's seed:
    simulation/randomseed then seeds the turbulence the script turns on)."""
    if dt_s is not None and not (math.isfinite(dt_s) and 0 < dt_s <= 0.1):
        raise BridgeError(f"--dt {dt_s}: give a frame time step in seconds, above 0 and at most 0.1 "
                          f"(JSBSim's 120 Hz is 0.008333...)")
    fdm = jsbsim.FGFDMExec(root)
    fdm.set_debug_level(0)
    fdm.disable_output()
    if script:
        if not fdm.load_script(script):
            raise BridgeError(f"JSBSim could not load the script {script}")
    else:
        if not fdm.load_model(aircraft):
            raise BridgeError(f"JSBSim could not load aircraft {aircraft!r} from {root}/aircraft")
        condition = aircraft_condition(fdm)
        fdm["ic/h-sl-ft"] = condition.h_sl_ft
        fdm["ic/vt-fps"] = condition.vt_fps
        fdm["ic/gamma-deg"] = condition.gamma_deg
    if dt_s is not None:
        fdm.set_dt(dt_s)
    for name, value in properties.items():
        fdm[name] = value
    fdm.run_ic()
    return fdm


def script_end_s(root: str, script: str) -> Optional[float]:
    """The `end` of the script's `<run>`, or None when it cannot be read (JSBSim has loaded the
    script already, so only the progress bar loses its percentage). A relative path is under the
    JSBSim root, as JSBSim resolves it."""
    path = script if os.path.isabs(script) else os.path.join(root, script)
    try:
        element = ET.parse(path).getroot().find("run")
        return float(element.get("end")) if element is not None else None
    except (OSError, ET.ParseError, TypeError, ValueError):
        return None
