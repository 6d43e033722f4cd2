"""The lockstep run in the real JSBSim: trims a script asks for mid-run are coupled trims too."""

import csv

from conftest import ROOT
from flexbridge.lockstep import run

SCRIPT = """<?xml version="1.0"?>
<runscript name="an elevator step, then a trim event">
  <use aircraft="conf1" initialize="cruise"/>
  <run start="0" end="6" dt="0.008333333333">
    <event name="step"><condition> simulation/sim-time-sec ge 0.5 </condition>
      <set name="fcs/elevator-cmd-norm" value="0.02"/></event>
    <event name="trim"><condition> simulation/sim-time-sec ge 2 </condition>
      <set name="simulation/do_simple_trim" value="1"/></event>
  </run>
</runscript>
"""


def test_a_trim_event_mid_run_becomes_a_coupled_trim(daemon, tmp_path):
    script = tmp_path / "trim_event.xml"
    script.write_text(SCRIPT)
    out = tmp_path / "run.csv"
    result = run(str(ROOT), port=daemon, script=str(script), out_csv=str(out))
    assert result["trim_iterations"] >= 4  # the initial condition's trim and the event's, each iterated
    rows = list(csv.DictReader(open(out)))
    after = [r for r in rows if float(r["time_s"]) > 2.05]
    alpha = [float(r["alpha_rad"]) for r in after]
    moved = [float(r["alpha_rad"]) for r in rows if 0.5 < float(r["time_s"]) < 2.0]
    assert max(moved) - min(moved) > 1e-4  # the step did disturb the flight
    # After the coupled trim the flight is steady again: the loads are those of the trimmed state.
    assert max(alpha) - min(alpha) < 2e-6, (min(alpha), max(alpha))
