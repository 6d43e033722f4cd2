"""The in-process transport and `Flexible`, the API for a user's own JSBSim loop: the same numbers
as `flexsim fly` over UDP, byte for byte, at every level, with dampings and with a control law;
clear errors, with the FDM untouched, on bad input."""

import math
import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import HANG_S, ROOT, start_serve
from flexbridge import BridgeError, ClientOptions, DaemonError, Flexible, wire
from flexbridge.aircraft import LOAD_PROPERTIES, Aircraft
from flexbridge.client import Session
from flexbridge.fdm import jsbsim
from flexbridge.inprocess import CORE_DONE, CORE_NO_REPLY, CORE_UNCHECKED
from flexbridge.lockstep import Lockstep, set_up
from flexbridge.transport import connect
from flexbridge.watch import EtaWatch

SCRIPT = "scripts/conf1_elevator_doublet.xml"


def fly_udp(flexsim_bin, script, out, *args, check=True):
    """`flexsim fly` over UDP (the daemon in the flexsim process, the bridge a child); its stderr."""
    done = subprocess.run([flexsim_bin, "fly", script, "--transport", "udp", "--out", str(out), *args],
                          cwd=ROOT, check=check, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          timeout=HANG_S)
    return done.stderr


def loaded(script=SCRIPT, root=ROOT):
    """A JSBSim executive as a user makes one: the script loaded, the initial condition run."""
    fdm = jsbsim.FGFDMExec(str(root))
    fdm.set_debug_level(0)
    assert fdm.load_script(script)
    fdm.run_ic()
    return fdm


def fly_own_loop(out, script=SCRIPT, **kwargs):
    """The script flown by a user's loop: `while flex.run()`, the CSV recorder on."""
    with Flexible(loaded(script), record=out, **kwargs) as flex:
        while flex.run():
            pass
        return flex.result


@pytest.mark.parametrize("level", ["rigid", "quasi-static", "dynamic"])
def test_your_own_loop_in_process_flies_what_flexsim_fly_flies_over_udp(flexsim_bin, tmp_path, level):
    fly_udp(flexsim_bin, SCRIPT, tmp_path / "udp.csv", "--level", level)
    result = fly_own_loop(str(tmp_path / "own.csv"), level=level)
    assert result["frames"] == 2401
    assert (tmp_path / "own.csv").read_bytes() == (tmp_path / "udp.csv").read_bytes()


def test_with_dampings_a_diverging_run_stops_at_the_same_frame_with_the_same_csv(flexsim_bin, tmp_path, capsys):
    # conf1's flutter dampings (Table 12, all 0.02): the run diverges until JSBSim's alpha leaves
    # the model's range, and the daemon refuses that frame; every frame before is in the CSV. On
    # the way, the same frame is flagged for passing the eta bound.
    damping = [0.02] * 8
    stderr = fly_udp(flexsim_bin, SCRIPT, tmp_path / "udp.csv", "--damping", ",".join(map(str, damping)),
                     check=False)
    refused = re.search(r"flexbridge: error: (flexsim daemon: .*\(error 5\))", stderr).group(1)
    flagged = re.search(r"flexbridge: warning: .*passed --eta-bound.*", stderr).group(0)
    for name, kwargs in [("in.csv", {}), ("spawned.csv", dict(transport="udp", flexsim_bin=flexsim_bin))]:
        with pytest.raises(DaemonError) as e:
            fly_own_loop(str(tmp_path / name), damping=damping, **kwargs)
        assert str(e.value) == refused
        assert (tmp_path / name).read_bytes() == (tmp_path / "udp.csv").read_bytes()
        assert flagged in capsys.readouterr().err.splitlines()


def test_a_control_law_flies_the_same_in_process(flexsim_bin, tmp_path):
    law = tmp_path / "gust.json"
    subprocess.run([flexsim_bin, "control", "design", "--conf", "conf3", "--objective", "gust-alleviation",
                    "--out", str(law)], cwd=ROOT, check=True, stdout=subprocess.DEVNULL, timeout=HANG_S)
    script = "scripts/conf3_aileron_pulse.xml"
    fly_udp(flexsim_bin, script, tmp_path / "udp.csv", "--control", str(law))
    result = fly_own_loop(str(tmp_path / "in.csv"), script=script, control=str(law))
    assert result["control"] is True
    udp = (tmp_path / "udp.csv").read_bytes()
    assert b"dei_cmd_rad" in udp.split(b"\r\n", 1)[0]
    assert (tmp_path / "in.csv").read_bytes() == udp
    # A running `flexsim serve --control LAW`'s own law: control=True.
    serve, port = start_serve(flexsim_bin, "--control", str(law))
    try:
        fly_own_loop(str(tmp_path / "served.csv"), script=script, transport="udp", daemon=("127.0.0.1", port),
                     control=True)
    finally:
        serve.terminate()
        serve.wait(timeout=HANG_S)
    assert (tmp_path / "served.csv").read_bytes() == udp


def test_flexsim_fly_in_process_writes_the_same_csv_as_over_udp(flexsim_bin, tmp_path):
    script = "scripts/conf3_turbulence.xml"
    fly_udp(flexsim_bin, script, tmp_path / "udp.csv", "--trim")
    subprocess.run([flexsim_bin, "fly", script, "--transport", "inprocess", "--trim", "--out",
                    str(tmp_path / "in.csv")], cwd=ROOT, check=True, stdout=subprocess.DEVNULL, timeout=HANG_S)
    assert (tmp_path / "in.csv").read_bytes() == (tmp_path / "udp.csv").read_bytes()


def test_the_api_gives_the_frame_s_modes_loads_and_the_coupled_trim(tmp_path):
    with Flexible(loaded("scripts/conf3_elevator_doublet.xml"), conf="conf3") as flex:
        assert flex.n_modes == 9 and flex.eta == () and flex.frames == 0
        iterations = flex.trim()
        assert iterations >= 2
        assert flex.run()
        assert flex.frames == 1 and len(flex.eta) == 9 and len(flex.eta_dot) == 9
        # At the paper's trim: eta1 near -3.76, and a nose-down pitching moment of about 1.4e5 N m.
        assert -4.0 < flex.eta[0] < -3.5
        assert -1.6e5 < flex.loads.dM < -1.2e5
        assert flex.loads_applied.dM == pytest.approx(flex.loads.dM, rel=1e-3)
        assert flex.commands == {}
    assert "closed" in repr(flex)


def snapshot(fdm):
    """Every property's value: what "the FDM untouched" is held to."""
    values = {}
    for line in fdm.get_property_catalog():
        name = line.split(" ")[0]
        try:
            values[name] = fdm[name]
        except Exception:  # a string property or a node without a value
            continue
    return values


def same(a, b):
    return a.keys() == b.keys() and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in
                                        ((a[k], b[k]) for k in a))


def refused_untouched(fdm, errors, match, **kwargs):
    """Flexible(fdm, **kwargs) raises one of `errors` matching `match`, every property as it was."""
    before = snapshot(fdm)
    with pytest.raises(errors, match=match):
        Flexible(fdm, **kwargs)
    assert same(snapshot(fdm), before)


def model_at(root, name, vt_fps, h_ft=None):
    """JSBSim at `root` with aircraft `name` loaded at this airspeed (and altitude), initialized."""
    fdm = jsbsim.FGFDMExec(root)
    fdm.set_debug_level(0)
    assert fdm.load_model(name)
    fdm["ic/vt-fps"] = vt_fps
    if h_ft is not None:
        fdm["ic/h-sl-ft"] = h_ft
    fdm.run_ic()
    return fdm


@pytest.mark.parametrize("kwargs, message", [
    (dict(level="elastic"), "level 'elastic'"),
    (dict(conf="conf3"), "conf='conf3', but the FDM flies 'conf1'"),
    (dict(damping=[0.02, 0.02]), "damping"),
    (dict(damping=[math.nan] * 8), "finite"),
    (dict(transport="tcp"), "transport 'tcp'"),
    (dict(daemon=("127.0.0.1", 5490)), "give transport=\"udp\""),
    (dict(control="/nonexistent/law.json"), "no control law at /nonexistent/law.json"),
    (dict(cache_tolerance=0.5), "--cache-tolerance 0.5"),
])
def test_bad_arguments_raise_a_clear_error_and_leave_the_fdm_untouched(kwargs, message):
    refused_untouched(loaded(), (BridgeError, DaemonError), re.escape(message), **kwargs)


def test_a_damping_count_that_does_not_fit_the_model_is_the_daemon_s_error(flexsim_bin):
    fdm = loaded()
    refused_untouched(fdm, DaemonError, "flexsim daemon: 3 dampings given for 8 modes", damping=[0.02] * 3)
    refused_untouched(fdm, DaemonError, "flexsim daemon: 3 dampings given for 8 modes", damping=[0.02] * 3,
                      transport="udp", flexsim_bin=flexsim_bin)


def test_an_aircraft_that_is_not_flexsim_s_is_refused_untouched(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where the c172x's own <output> file goes
    fdm = model_at(None, "c172x", 150)  # JSBSim's own aircraft
    refused_untouched(fdm, BridgeError, "'c172x' has no property .*is it a flexsim aircraft")


def test_an_aircraft_without_the_external_reactions_is_refused_untouched(tmp_path):
    root = tmp_path / "root"
    shutil.copytree(os.path.join(ROOT, "aircraft", "conf1"), root / "aircraft" / "conf1")
    xml = root / "aircraft" / "conf1" / "conf1.xml"
    text = xml.read_text()
    start, end = text.index("<external_reactions>"), text.index("</external_reactions>")
    xml.write_text(text[:start] + text[end + len("</external_reactions>"):])
    fdm = model_at(str(root), "conf1", 750, 32808)
    refused_untouched(fdm, BridgeError, "no property external_reactions/flex-lift/magnitude")


def test_an_fdm_not_initialized_is_refused():
    fdm = jsbsim.FGFDMExec(str(ROOT))
    fdm.set_debug_level(0)
    assert fdm.load_script(SCRIPT)
    with pytest.raises(BridgeError, match="call fdm.run_ic"):
        Flexible(fdm)


def test_an_unreachable_daemon_is_a_clear_error_and_the_fdm_is_untouched():
    refused_untouched(loaded(), DaemonError, "not reachable.*flexsim serve", transport="udp",
                      daemon=("127.0.0.1", 9), options=ClientOptions(timeout_s=0.3))


def test_a_closed_flexible_refuses_and_leaves_the_fdm_as_it_was(tmp_path):
    fdm = loaded()
    flex = Flexible(fdm, record=str(tmp_path / "run.csv"))
    for _ in range(10):
        flex.run()
    flex.close()
    flex.close()  # idempotent
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert len(lines) == 11  # the header and every frame flown, the last one included
    before = snapshot(fdm)
    with pytest.raises(BridgeError, match="closed"):
        flex.run()
    with pytest.raises(BridgeError, match="closed"):
        flex.trim()
    assert same(snapshot(fdm), before)


def loop_of(fdm, client):
    """The frame function of a lockstep loop over `client`, its session opened (and trimmed, as
    the script asks) by set_up at the dynamic level, a FakeCoreSession's by hand."""
    plane = Aircraft(fdm)
    result = {"conf": fdm.get_model_name(), "trim_iterations": 0}
    if isinstance(client, FakeCoreSession):
        client.token = 7
    else:
        set_up(fdm, plane, client, result, "dynamic", (), False)
    frame, _ = Lockstep(fdm, plane, client, result).frame_function(None, EtaWatch(None))
    return plane, frame


def test_the_core_s_frame_reads_and_writes_what_the_loop_would_and_a_closed_session_refuses():
    fdm = loaded()
    client = connect("inprocess", os.path.join(ROOT, "aircraft"), port=None)
    plane, frame = loop_of(fdm, client)
    core = client.core_frame(plane, math.inf, False)
    assert frame(0) and frame(1)
    assert core.advance(2) == CORE_DONE
    assert core.state() == plane.state_values()
    reply = core.reply()
    assert reply[wire.REPLY_SEQ] == 2 and len(wire.reply_eta(reply)) == 8
    for (name, factor), load in zip(LOAD_PROPERTIES, reply[wire.REPLY_LOADS_NEXT]):
        assert fdm[name] == load * factor, name
    client.close()
    before = snapshot(fdm)
    with pytest.raises(BridgeError, match="this session is closed: open a new one"):
        frame(3)
    assert same(snapshot(fdm), before)


class FakeCore:
    """A core's frame that answers every advance with `status`; `refused` its reply not taken."""

    def __init__(self, status, refused=None):
        self.status, self.refused = status, refused

    def advance(self, seq):
        return self.status

    def refusal(self):
        return self.refused

    state = reply = lambda self: None


class FakeCoreSession(Session):
    def __init__(self, core):
        super().__init__()
        self.core = core

    def core_frame(self, plane, eta_bound, control):
        return self.core

    def close(self):
        pass


@pytest.mark.parametrize("core, error, message", [
    # A non-finite load: nothing set, and the loop's own setter names it.
    (FakeCore(CORE_UNCHECKED, wire.step_reply(7, 0, [0.0] * 5, [1.0, 2.0, 3.0, math.nan, 5.0], [0.1] * 8,
                                              [0.0] * 8)),
     BridgeError, "the daemon sent a non-finite load dM = nan; it is not passed to JSBSim"),
    (FakeCore(CORE_NO_REPLY), DaemonError, "flexsim daemon: no reply to Step 0"),
])
def test_what_the_core_s_frame_does_not_take_is_the_loop_s_error_with_nothing_set(core, error, message):
    fdm = loaded()
    _, frame = loop_of(fdm, FakeCoreSession(core))
    before = snapshot(fdm)
    with pytest.raises(error, match=re.escape(message)):
        frame(0)
    assert same(snapshot(fdm), before)


def test_the_example_in_examples_runs(tmp_path):
    out = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "own_loop.py"), "--seconds", "5",
                          "--out", str(tmp_path)], cwd=tmp_path, check=True, capture_output=True, text=True,
                         timeout=HANG_S)
    assert "eta1 RMS" in out.stdout
    assert (tmp_path / "own_loop.csv").exists()
