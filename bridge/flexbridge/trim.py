"""Trims: JSBSim's own, the coupled trim with the daemon (JSBSim trims with the loads, the daemon
answers the static aeroelastic equilibrium of the trimmed state, until the loads settle) and the
refinement of a level trim to the rounding floor; `trim_only`, the trim `flexsim trim --jsbsim`
prints."""

import math
import os
from typing import TYPE_CHECKING, List, Optional, Sequence

from .aircraft import Aircraft
from .client import ClientOptions, Session
from .errors import BridgeError
from .fdm import load_fdm
from .conversions import FT_M
from .transport import CoreOptions, connect

if TYPE_CHECKING:
    import jsbsim

TRIM_FULL, TRIM_NONE = 1, 6  # JSBSim's TrimMode: tFull, tNone


def coupled_trim(fdm: "jsbsim.FGFDMExec", plane: Aircraft, client: Session, mode: int = TRIM_FULL,
                 tolerance_n: float = 1e-3, max_iterations: int = 30) -> int:
    """JSBSim trims with the current loads (its trim never reads sockets); the daemon returns the
    static aeroelastic equilibrium of the trimmed state; repeat until the loads settle. Leaves the
    daemon's flexible state at that equilibrium, so the run starts with no transient. The
    iterations it took."""
    previous = None
    for i in range(1, max_iterations + 1):
        try:
            fdm.do_trim(mode)
        except Exception as e:  # jsbsim raises its own TrimFailureError
            raise BridgeError(f"JSBSim's trim failed at coupled-trim iteration {i}: {e}") from e
        reply = client.equilibrium(plane.flight_state())
        plane.set_loads(reply.loads)
        change = math.inf if previous is None else max(abs(a - b) for a, b in zip(reply.loads, previous))
        previous = reply.loads
        if change < tolerance_n:
            fdm.do_trim(mode)
            plane.trim_completed.set_double_value(0)
            return i
    raise BridgeError(f"the coupled trim did not settle in {max_iterations} iterations "
                      f"(last load change {change:.3g})")


def trim_jsbsim(fdm: "jsbsim.FGFDMExec", plane: Aircraft, client: Optional[Session], mode: int) -> int:
    """The coupled trim, or JSBSim's own when there are no loads (no daemon, or the rigid level,
    whose loads are zero: the same steps as JSBSim alone, so that the rigid level stays JSBSim
    alone bit for bit); a full trim (straight and level) is then refined to the last bit
    (refine_level_trim). The iterations it took."""
    flexible = client if client is not None and client.level != "rigid" else None
    if flexible:
        iterations = coupled_trim(fdm, plane, flexible, mode)
    else:
        fdm.do_trim(mode)
        iterations = 1
    if mode == TRIM_FULL:
        iterations += refine_level_trim(fdm, plane, flexible)
    return iterations


# What refine_level_trim moves: alpha (theta with it, the flight path kept), throttle and the
# pitch trim, as JSBSim's own full trim does for the longitudinal axes.
LEVEL_TRIM_CONTROLS = ("ic/alpha-rad", "fcs/throttle-cmd-norm", "fcs/pitch-trim-cmd-norm")
# The residual: udot, wdot (m/s^2) and qdot times 10 m, so that the three weigh alike.
_QDOT_LENGTH_M = 10.0


def refine_level_trim(fdm: "jsbsim.FGFDMExec", plane: Aircraft, client: Optional[Session],
                      max_iterations: int = 12, step: float = 1e-6) -> int:
    """Newton's method on alpha, throttle and pitch trim until udot, wdot and qdot stop falling.

    JSBSim's trim stops at its tolerance, 1e-3 ft/s^2 on udot and wdot: it leaves up to 2e-4 m/s^2
    in wdot (conf3, dynamic level), a drift of centimetres in 20 s hands-off, and its altitude
    never follows so slow a descent (on the aircraft's 1e10 m planet a frame's climb below half a
    position ulp, 0.6 um, is lost): replays against the reference model then see millimetres of
    altitude that are nobody's dynamics. Each evaluation sets the state through JSBSim's initial
    condition, as its trim does, and with a daemon first puts the loads at the static aeroelastic
    equilibrium of that state (the coupled trim's fixed point); central differences give the
    Jacobian. It ends at the best point found, with the loads and the daemon's flexible state at
    its equilibrium: residuals of 1e-14 m/s^2, rounding. The iterations it took."""
    z = [fdm[n] for n in LEVEL_TRIM_CONTROLS]
    z[0] = plane.alpha.get_double_value()  # ic/alpha-rad is the initial condition's, not the trimmed

    def residual(values: Sequence[float]) -> List[float]:
        for name, v in zip(LEVEL_TRIM_CONTROLS, values):
            fdm[name] = v
        fdm.run_ic()
        if client is not None:
            plane.set_loads(client.equilibrium(plane.flight_state()).loads)
            fdm.run_ic()
        return [fdm["accelerations/udot-ft_sec2"] * FT_M, fdm["accelerations/wdot-ft_sec2"] * FT_M,
                fdm["accelerations/qdot-rad_sec2"] * _QDOT_LENGTH_M]

    def norm(r: Sequence[float]) -> float:
        return math.sqrt(sum(v * v for v in r))

    r = residual(z)
    best, best_norm = list(z), norm(r)
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        jac = [[0.0] * 3 for _ in range(3)]
        for j in range(3):
            up, down = list(z), list(z)
            up[j] += step
            down[j] -= step
            ru, rd = residual(up), residual(down)
            for i in range(3):
                jac[i][j] = (ru[i] - rd[i]) / (2 * step)
        try:
            dz = _solve3(jac, [-v for v in r])
        except ZeroDivisionError:
            break
        z = [a + b for a, b in zip(z, dz)]
        r = residual(z)
        if norm(r) < best_norm:
            best, best_norm = list(z), norm(r)
        elif iterations > 2:
            break  # at the rounding floor: the residual no longer falls
    residual(best)
    return iterations


def _solve3(a: List[List[float]], b: List[float]) -> List[float]:
    """x with a x = b, 3 x 3, by Cramer's rule (ZeroDivisionError when singular)."""
    def det(m: List[List[float]]) -> float:
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))

    d = det(a)
    if d == 0 or not math.isfinite(d):
        raise ZeroDivisionError("singular trim Jacobian")
    out = []
    for k in range(3):
        m = [row[:] for row in a]
        for i in range(3):
            m[i][k] = b[i]
        out.append(det(m) / d)
    return out


def trim_only(root: str, *, port: Optional[int], host: str = "127.0.0.1", aircraft: str,
              level: str = "dynamic", damping: Sequence[float] = (),
              options: ClientOptions = ClientOptions(), transport: str = "udp",
              core: CoreOptions = CoreOptions()) -> dict:
    """The coupled trim of `aircraft` at its generated initial condition (the paper's flight
    condition), with the daemon at host:port (or in this process: `transport`), in the JSON of
    `flexsim trim`."""
    fdm = load_fdm(root, None, aircraft)
    plane = Aircraft(fdm)
    client = connect(transport, os.path.join(root, "aircraft"), port=port, host=host, options=options,
                     core=core)
    if client is None:
        raise BridgeError("the coupled trim needs a daemon: give --port, or --transport inprocess")
    try:
        client.open(aircraft, level, damping, True, plane.flight_state())
        trim_jsbsim(fdm, plane, client, TRIM_FULL)
        state = plane.flight_state()
        reply = client.equilibrium(state)
        return {
            "alpha_deg": math.degrees(state.alpha_rad),
            "theta_deg": math.degrees(plane.theta.get_double_value()),
            "throttle": plane.throttle.get_double_value(),
            "dei_deg": math.degrees(state.surfaces_rad[0]),
            "deo_deg": math.degrees(state.surfaces_rad[1]),
            "eta": list(reply.eta),
        }
    finally:
        client.close()
