"""`python -m flexbridge bench`: one JSON line, JSBSim alone (the floor) or the lockstep loop of a
run; a frame count past the script's end is flown. The speeds are printed, never asserted: they
depend on the machine and on what else runs on it."""

import json
import os
import subprocess
import sys

import pytest

from conftest import HANG_S, ROOT
from flexbridge.__main__ import main
from flexbridge.bench import bench
from flexbridge.client import ClientOptions
from flexbridge.lockstep import run
from test_faults import FakeDaemon

DOUBLET = os.path.join("scripts", "conf1_elevator_doublet.xml")
KEYS = {"what", "conf", "frames", "seconds", "fps", "transport", "idle", "spin_us"}
ENV = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "bridge"))
# The fake daemon answers at once; a long timeout, so that a busy machine is never taken for a
# daemon gone.
PATIENT = ClientOptions(resend_s=0.05, timeout_s=60)

SHORT = """<?xml version="1.0"?>
<runscript name="a quarter second of cruise">
  <use aircraft="conf1" initialize="cruise"/>
  <run start="0" end="0.25" dt="0.008333333333333333"/>
</runscript>
"""


def bench_cli(*args):
    p = subprocess.run([sys.executable, "-m", "flexbridge", *map(str, args)], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=HANG_S)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1, p.stdout
    result = json.loads(lines[0])
    print(result)
    return result


def check_shape(result, what, frames):
    assert set(result) == KEYS
    assert result["what"] == what and result["conf"] == "conf1" and result["frames"] == frames
    assert result["seconds"] > 0 and result["fps"] == pytest.approx(frames / result["seconds"])


def test_jsbsim_alone_is_the_floor():
    result = bench_cli("bench", DOUBLET, "--frames", 300)
    check_shape(result, "jsbsim alone", 300)
    assert result["idle"] is None and result["spin_us"] is None and result["transport"] is None


@pytest.mark.parametrize("level, idle", [("rigid", "block"), ("quasi-static", "spin"),
                                         ("dynamic", "spin-then-block")])
def test_the_lockstep_loop_with_a_daemon(daemon, level, idle):
    result = bench_cli("--port", daemon, "--level", level, "--idle", idle, "--spin-us", 250,
                       "bench", DOUBLET, "--frames", 300)
    check_shape(result, level, 300)
    assert result["idle"] == idle and result["transport"] == "udp"
    assert result["spin_us"] == (250 if idle == "spin-then-block" else None)


def test_a_bench_flies_past_the_script_end_where_a_run_stops(tmp_path):
    script = tmp_path / "short.xml"
    script.write_text(SHORT)
    fake = FakeDaemon()
    try:
        done = run(ROOT, port=fake.port, script=str(script), options=PATIENT)
        assert done["frames"] == 31  # 0.25 s at 120 Hz, both ends
        fake.steps.clear()
        result = bench(ROOT, port=fake.port, script=str(script), frames=100, options=PATIENT)
    finally:
        fake.stop()
    assert result["frames"] == 100
    assert sorted(set(fake.steps)) == list(range(100))
    assert bench(ROOT, port=None, script=str(script), frames=100)["frames"] == 100


@pytest.mark.parametrize("args, message", [
    (["--idle", "busy"], "invalid choice: 'busy'"),
    (["--spin-us", "-5"], "'-5': give a number >= 0"),
    (["--spin-us", "nan"], "'nan': give a number >= 0"),
    (["bench", DOUBLET, "--frames", "0"], "'0': give a whole number >= 1"),
])
def test_bad_options_are_clear_errors(args, message, capsys):
    argv = args if args[0] == "bench" else [*args, "bench", DOUBLET]
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_the_profile_names_each_part_of_a_frame(daemon):
    result = bench_cli("--port", daemon, "bench", DOUBLET, "--frames", 200, "--profile")
    profile = result.pop("profile_us")
    check_shape(result, "dynamic", 200)
    assert set(profile) == {"read_and_pack", "round_trip", "set_loads", "jsbsim_run"}
    assert all(us > 0 for us in profile.values()), profile


def test_the_in_process_loop_and_its_profile():
    result = bench_cli("--transport", "inprocess", "bench", DOUBLET, "--frames", 200, "--profile")
    profile = result.pop("profile_us")
    check_shape(result, "dynamic", 200)
    # No socket: no idle strategy, and the exchange is a call into the core.
    assert result["transport"] == "inprocess" and result["idle"] is None and result["spin_us"] is None
    assert set(profile) == {"read_and_pack", "round_trip", "set_loads", "jsbsim_run"}
    assert all(us > 0 for us in profile.values()), profile


def test_a_profile_needs_a_daemon():
    p = subprocess.run([sys.executable, "-m", "flexbridge", "bench", DOUBLET, "--profile"], cwd=ROOT,
                       env=ENV, capture_output=True, text=True, timeout=HANG_S)
    assert p.returncode == 2 and "give --port or --transport inprocess" in p.stderr
