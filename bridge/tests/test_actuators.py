"""The control-law actuators of the generated aircraft (aircraft/actuators.toml) in the real
JSBSim: a zero command leaves every surface exactly the pilot's, and a command moves through the
lag that the design model holds (the bilinear form at the frame time), the rate limit and the
position limit."""

import math
import os
import tomllib

from conftest import ROOT
from flexbridge.aircraft import SURFACES
from flexbridge.fdm import load_fdm

ACTUATORS = tomllib.load(open(os.path.join(ROOT, "aircraft", "actuators.toml"), "rb"))["surfaces"]


def test_a_zero_command_leaves_every_surface_the_pilot_s():
    fdm = load_fdm(ROOT, os.path.join(ROOT, "scripts", "conf1_aileron_pulse.xml"), None)
    moved = False
    for _ in range(400):  # the pulse is at 1-2 s
        fdm.run()
        for s in SURFACES:
            assert fdm[f"fcs/{s}-act-rad"] == 0.0
        moved |= fdm["fcs/daai-rad"] != 0.0
    assert moved, "the script moves the ailerons: the pilot path is still there"


def test_a_command_goes_through_the_lag_the_rate_limit_and_the_position_limit():
    fdm = load_fdm(ROOT, None, "conf1")
    dt = fdm.get_delta_t()
    for _ in range(3):
        fdm.run()
    # dasi: a small step (the lag alone), dei: a large one (the rate limit, then the position limit).
    small, large = math.radians(0.5), math.radians(40.0)
    fdm["fcs/dasi-cmd-rad"], fdm["fcs/dei-cmd-rad"] = small, large
    lag = ACTUATORS["dasi"]["lag_rad_s"]
    ca, cb = dt * lag / (2 + dt * lag), (2 - dt * lag) / (2 + dt * lag)
    out, previous_in = 0.0, 0.0
    rate = math.radians(ACTUATORS["dei"]["rate_limit_deg_s"]) * dt
    limit = math.radians(ACTUATORS["dei"]["limit_deg"])
    last_dei = 0.0
    for k in range(240):
        fdm.run()
        out = ca * (small + previous_in) + cb * out
        previous_in = small
        assert abs(fdm["fcs/dasi-act-rad"] - out) < 1e-12 * small, f"frame {k}"
        dei = fdm["fcs/dei-act-rad"]
        assert abs(dei - last_dei) <= rate * (1 + 1e-9) and abs(dei) <= limit + 1e-15, f"frame {k}"
        last_dei = dei
    assert abs(fdm["fcs/dasi-act-rad"] - small) < 1e-12
    assert fdm["fcs/dei-act-rad"] == limit
    # The actuator's output is what the surface gets, on top of the pilot's.
    assert fdm["fcs/dasi-rad"] == fdm["fcs/dasi-act-rad"]
