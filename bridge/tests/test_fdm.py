"""An aircraft flown without a script starts at its generated initial condition
(aircraft/NAME/cruise.xml), read with its units converted exactly."""

import math
import os

import pytest

from conftest import ROOT
from flexbridge.errors import BridgeError
from flexbridge.fdm import InitialCondition, load_fdm, read_initial_condition
from flexbridge.conversions import FT_M, NMI_M


def write_ic(tmp_path, body):
    path = tmp_path / "ic.xml"
    path.write_text(f'<?xml version="1.0"?>\n<initialize name="test">\n{body}\n</initialize>\n')
    return str(path)


@pytest.mark.parametrize("conf", ["conf1", "conf2-rt"])
def test_the_generated_condition_is_the_papers(conf):
    c = read_initial_condition(os.path.join(ROOT, "aircraft", conf, "cruise.xml"))
    # 10000 m geopotential is 10015.756 m geometric in JSBSim's atmosphere; 224.6 m/s; level.
    assert c.h_sl_ft * FT_M == pytest.approx(10015.756055918873, abs=1e-9)
    assert c.vt_fps * FT_M == pytest.approx(224.6, abs=1e-12)
    assert c.gamma_deg == 0.0


def test_an_aircraft_flown_alone_starts_there():
    fdm = load_fdm(ROOT, None, "conf1")
    c = read_initial_condition(os.path.join(ROOT, "aircraft", "conf1", "cruise.xml"))
    # JSBSim keeps positions from the centre of its 1e10 m planet: an altitude to some 1e-6 ft.
    assert fdm["position/h-sl-ft"] == pytest.approx(c.h_sl_ft, abs=1e-5)
    assert fdm["velocities/vt-fps"] == pytest.approx(c.vt_fps, rel=1e-12)
    assert fdm["ic/gamma-deg"] == pytest.approx(0.0, abs=1e-12)
    assert fdm.get_ic().trim_requested() == 6  # the file's <trim> is not taken: --trim asks for it


def test_units_are_converted_exactly(tmp_path):
    path = write_ic(tmp_path, '<altitudeMSL unit="M">10000</altitudeMSL>\n<vt unit="KTS">450</vt>\n'
                              '<gamma unit="RAD">0.01</gamma>')
    assert read_initial_condition(path) == InitialCondition(
        h_sl_ft=10000 / FT_M, vt_fps=450 * NMI_M / 3600.0 / FT_M, gamma_deg=math.degrees(0.01))
    path = write_ic(tmp_path, '<altitudeMSL>30000</altitudeMSL>\n<vt unit="M/SEC">200</vt>')
    assert read_initial_condition(path) == InitialCondition(30000.0, 200 / FT_M, 0.0)


@pytest.mark.parametrize("body, message", [
    ('<vt unit="FT/SEC">700</vt>', "has no <altitudeMSL>"),
    ('<altitudeMSL unit="FT">30000</altitudeMSL>\n<vt unit="MPH">400</vt>',
     "in unit 'MPH', which the bridge does not convert"),
    ('<altitudeMSL unit="FT">high</altitudeMSL>\n<vt>700</vt>', "<altitudeMSL> 'high' is not a number"),
])
def test_a_condition_the_bridge_cannot_read_is_a_clear_error(tmp_path, body, message):
    with pytest.raises(BridgeError, match=message):
        read_initial_condition(write_ic(tmp_path, body))
    with pytest.raises(BridgeError, match="cannot read the initial condition .*flexsim gen-aircraft"):
        read_initial_condition(str(tmp_path / "missing.xml"))
