"""The generated JSBSim aircraft (aircraft/confN/confN.xml) in the real JSBSim (the jsbsim PyPI
package, and its command-line program): they load without warnings, their conventions (external
reaction directions, Ixz, surface signs, thrust) are what docs/conventions.md says, and their
rigid aerodynamics, thrust and dynamics equal the Rust reference model's (`flexsim rigid-forces`),
state by state; a JSBSim trim lands where `flexsim trim --level rigid` does.

Run from anywhere: `make test` (or `.venv/bin/pytest bridge/tests` after `cargo build --release`).
"""

import json
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import jsbsim
import pytest

from conftest import HANG_S
from flexbridge.fdm import read_initial_condition
from flexbridge.conversions import FT_M as FT
from flexbridge.conversions import G0_M_S2 as G0
from flexbridge.conversions import LBF_FT_N_M as LBF_FT
from flexbridge.conversions import LBF_N as LBF
from flexbridge.conversions import SLUG_FT3_KG_M3 as KG_M3_PER_SLUG_FT3

ROOT = Path(__file__).resolve().parents[2]
FLEXSIM = ROOT / "target" / "release" / "flexsim"
# The jsbsim package's command-line program, beside the interpreter running the tests (.venv/bin).
JSBSIM_CLI = Path(sys.executable).parent / "jsbsim"
CONFS = ["conf1", "conf2", "conf3"]
SURFACES = ["dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"]

# The paper's condition, as the generated initial condition has it (the same for every aircraft):
# 10000 m geopotential, 32860.09 ft geometric in JSBSim's atmosphere (rho = 0.41271 kg/m^3),
# V = 224.6 m/s. The aircraft's planet is flat and does not rotate, so the place is arbitrary.
CRUISE = read_initial_condition(str(ROOT / "aircraft" / "conf1" / "cruise.xml"))
H_FT = CRUISE.h_sl_ft
V_FPS = CRUISE.vt_fps
LATITUDE_DEG = 30.0

# The rates Eq 65's alpha_dot and beta_dot terms use (src/jsbsim/aircraft.rs, property::ALPHA_DOT_RAD_SEC):
# JSBSim's formula with the accelerations extrapolated to this frame; a named function's property
# reads the value cached when the aerodynamics ran.
ALPHA_DOT = "aero/flexsim/alphadot-rad_sec"
BETA_DOT = "aero/flexsim/betadot-rad_sec"

ELEVATOR_MAX = math.radians(20.0)
AILERON_MAX = math.radians(20.0)
RUDDER_MAX = math.radians(25.0)


class RecordingLogger(jsbsim.FGLogger):
    """Keeps every JSBSim log record with its level, so a test can demand that none is a warning."""

    def __init__(self):
        super().__init__()
        self.records = []
        self._current = None

    def set_level(self, level):
        self._current = [level, ""]

    def file_location(self, filename, line):
        if self._current is not None:
            self._current[1] += f"{filename}:{line}: "

    def message(self, message):
        if self._current is None:
            self._current = [jsbsim.LogLevel.INFO, ""]
        self._current[1] += message

    def format(self, log_format):
        pass

    def flush(self):
        if self._current is not None:
            self.records.append(tuple(self._current))
            self._current = None

    def problems(self):
        bad = (jsbsim.LogLevel.WARN, jsbsim.LogLevel.ERROR, jsbsim.LogLevel.FATAL)
        # JSBSim 1.3.3 opens one WARN record with no text when it loads a <planet>: nothing said.
        return [(jsbsim.LogLevel(level).name, text.strip()) for level, text in self.records
                if level in bad and text.strip()]


@pytest.fixture(autouse=True)
def logger():
    """Every test records JSBSim's log; any warning or error fails it."""
    log = RecordingLogger()
    jsbsim.set_logger(log)
    yield log
    jsbsim.set_logger(jsbsim.DefaultLogger())
    assert log.problems() == [], f"JSBSim warned: {log.problems()}"


def load(conf, debug_level=0):
    fdm = jsbsim.FGFDMExec(str(ROOT))
    fdm.set_debug_level(debug_level)
    assert fdm.load_model(conf), f"JSBSim could not load aircraft/{conf}/{conf}.xml"
    return fdm


def at_state(conf, *, alpha_deg=0.0, beta_deg=0.0, p=0.0, q=0.0, r=0.0, phi_deg=0.0, theta_deg=None,
             h_ft=H_FT, throttle=0.0, commands=None, direct=None, loads=None):
    """A JSBSim instance at one flight state (integration suspended: run_ic does not move it)."""
    fdm = load(conf)
    fdm["ic/lat-geod-deg"] = LATITUDE_DEG
    fdm["ic/h-sl-ft"] = h_ft
    fdm["ic/vt-fps"] = V_FPS
    fdm["ic/alpha-deg"] = alpha_deg
    fdm["ic/beta-deg"] = beta_deg
    fdm["ic/phi-deg"] = phi_deg
    fdm["ic/theta-deg"] = alpha_deg if theta_deg is None else theta_deg
    fdm["ic/p-rad_sec"] = p
    fdm["ic/q-rad_sec"] = q
    fdm["ic/r-rad_sec"] = r
    fdm["fcs/throttle-cmd-norm"] = throttle
    for name, value in (commands or {}).items():
        fdm[f"fcs/{name}"] = value
    for s, value in (direct or {}).items():
        fdm[f"fcs/{s}-cmd-rad"] = value
    for name, value in (loads or {}).items():
        fdm[f"external_reactions/{name}"] = value
    fdm.run_ic()
    return fdm


def rigid_forces(conf, state):
    assert FLEXSIM.exists(), f"{FLEXSIM} is missing: run `cargo build --release` (make test does)"
    out = subprocess.run([str(FLEXSIM), "rigid-forces", "--conf", conf, "--state-json", json.dumps(state)],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def jsbsim_state(fdm):
    """The state JSBSim's aerodynamics used this frame, in the reference model's SI layout."""
    return {
        "v_m_s": fdm["velocities/vt-fps"] * FT,
        "alpha_rad": fdm["aero/alpha-rad"],
        "beta_rad": fdm["aero/beta-rad"],
        "density_kg_m3": fdm["atmosphere/rho-slugs_ft3"] * KG_M3_PER_SLUG_FT3,
        "p_rad_s": fdm["velocities/p-aero-rad_sec"],
        "q_rad_s": fdm["velocities/q-aero-rad_sec"],
        "r_rad_s": fdm["velocities/r-aero-rad_sec"],
        "phi_rad": fdm["attitude/phi-rad"],
        "theta_rad": fdm["attitude/theta-rad"],
        "alpha_dot_rad_s": fdm[ALPHA_DOT],
        "beta_dot_rad_s": fdm[BETA_DOT],
        "throttle": fdm["fcs/throttle-cmd-norm"],
        "surfaces_rad": {s: fdm[f"fcs/{s}-rad"] for s in SURFACES},
    }


def model_json(conf):
    out = subprocess.run([str(FLEXSIM), "model", "--conf", conf, "--json"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def trimmed_rigid(conf):
    out = subprocess.run([str(FLEXSIM), "trim", "--conf", conf, "--level", "rigid", "--thrust", "body-axis", "--json"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


# --- loading -----------------------------------------------------------------------------------


@pytest.mark.parametrize("conf", CONFS)
def test_loads_in_the_python_module_without_warnings(conf, logger, capfd):
    fdm = load(conf, debug_level=1)
    fdm.load_ic("cruise", True)
    fdm.run_ic()
    fdm.run()
    printed = capfd.readouterr()
    assert logger.records, "the recording logger saw nothing: it is not installed"
    text = "\n".join(t for _, t in logger.records) + printed.out + printed.err
    for word in ["warning", "error", "could not", "not found", "ignored", "unknown", "invalid"]:
        assert word not in text.lower(), f"JSBSim printed {word!r} loading {conf}:\n{text}"


@pytest.mark.parametrize("conf", CONFS)
def test_loads_and_trims_in_the_command_line_program(conf, tmp_path):
    assert JSBSIM_CLI.exists(), f"{JSBSIM_CLI} is missing: run `make venv`"
    # With highlighting on, JSBSim colours errors and most warnings red (ESC[31m).
    # JSBSim's default verbosity: flexbridge.fdm (imported here and by other tests) sets
    # JSBSIM_DEBUG=0 in this process, which would silence the trim report the test reads.
    env = {k: v for k, v in os.environ.items() if k != "JSBSIM_DEBUG"}
    out = subprocess.run([str(JSBSIM_CLI), f"--root={ROOT}", f"--aircraft={conf}", "--initfile=cruise", "--end=1"],
                         capture_output=True, cwd=tmp_path, timeout=HANG_S, env=env)
    text = (out.stdout + out.stderr).replace(b"\0", b"").decode()
    assert out.returncode == 0, text
    assert "Trim successful" in text, text
    assert "\x1b[31m" not in text, f"JSBSim printed something in red:\n{text}"
    for word in ["warning", "error", "could not", "not found", "ignored", "unknown", "invalid", "failed"]:
        assert word not in text.lower(), f"JSBSim printed {word!r}:\n{text}"


def test_the_aircraft_declare_no_sockets():
    """JSBSim binds an <input> or <output> socket's port when it loads the aircraft: two runs of
    one aircraft side by side would clash on it. (The real-time variants, confN-rt, have them:
    JSBSim's own sockets are how they talk to `flexsim serve-native`.)"""
    for conf in CONFS:
        root = ET.parse(ROOT / "aircraft" / conf / f"{conf}.xml").getroot()
        assert root.tag == "fdm_config"
        assert [c.tag for c in root if c.tag in ("input", "output")] == [], conf


# --- conventions -------------------------------------------------------------------------------


@pytest.mark.parametrize("beta_deg", [0.0, 3.0])
def test_external_forces_act_along_the_wind_axes(beta_deg):
    alpha = math.radians(5.0)
    beta = math.radians(beta_deg)
    fdm = at_state("conf1", alpha_deg=5.0, beta_deg=beta_deg, loads={"flex-lift/magnitude": 1000.0})
    got = [fdm[f"forces/fb{a}-external-lbs"] for a in "xyz"]
    # Lift increment: minus the wind z axis, (sin a, 0, -cos a) in body axes whatever beta.
    assert got == pytest.approx([1000 * math.sin(alpha), 0.0, -1000 * math.cos(alpha)], abs=1e-9)
    assert [fdm[f"moments/{a}-external-lbsft"] for a in "lmn"] == pytest.approx([0, 0, 0], abs=1e-6)

    fdm = at_state("conf1", alpha_deg=5.0, beta_deg=beta_deg, loads={"flex-side/magnitude": 1000.0})
    got = [fdm[f"forces/fb{a}-external-lbs"] for a in "xyz"]
    # Side-force increment: the wind y axis (-cos a sin b, cos b, -sin a sin b) in body axes.
    want = [-1000 * math.cos(alpha) * math.sin(beta), 1000 * math.cos(beta), -1000 * math.sin(alpha) * math.sin(beta)]
    assert got == pytest.approx(want, abs=1e-9)


def test_external_moments_act_about_the_body_axes():
    loads = {"flex-roll/magnitude-lbsft": 100.0, "flex-pitch/magnitude-lbsft": -200.0, "flex-yaw/magnitude-lbsft": 300.0}
    fdm = at_state("conf1", alpha_deg=5.0, beta_deg=3.0, loads=loads)
    assert [fdm[f"moments/{a}-external-lbsft"] for a in "lmn"] == pytest.approx([100, -200, 300], abs=1e-9)
    assert [fdm[f"forces/fb{a}-external-lbs"] for a in "xyz"] == pytest.approx([0, 0, 0], abs=1e-9)


@pytest.mark.parametrize("conf", CONFS)
def test_ixz_has_the_papers_sign(conf):
    """A pure yawing moment N gives p_dot = Ixz N / (Ixx Izz - Ixz^2), r_dot = Ixx N / (...) with
    the paper's (Stevens-Lewis) Ixz, negative: the roll acceleration opposes the yaw."""
    inertia = model_json(conf)["inertia_kg_m2"]
    ixx, izz, ixz = inertia["ixx"], inertia["izz"], inertia["ixz"]
    assert ixz < 0
    n_lbf_ft = 1.0e5
    base = at_state(conf, alpha_deg=1.0)
    kicked = at_state(conf, alpha_deg=1.0, loads={"flex-yaw/magnitude-lbsft": n_lbf_ft})
    n = n_lbf_ft * LBF_FT
    gamma = ixx * izz - ixz * ixz
    p_dot = kicked["accelerations/pdot-rad_sec2"] - base["accelerations/pdot-rad_sec2"]
    r_dot = kicked["accelerations/rdot-rad_sec2"] - base["accelerations/rdot-rad_sec2"]
    assert p_dot == pytest.approx(ixz * n / gamma, rel=1e-9)
    assert r_dot == pytest.approx(ixx * n / gamma, rel=1e-9)


def test_surface_properties_map_jsbsim_commands_to_the_papers_signs():
    commands = {"elevator-cmd-norm": 0.3, "pitch-trim-cmd-norm": 0.1, "aileron-cmd-norm": 0.5, "rudder-cmd-norm": 0.4}
    direct = {s: 0.001 * (i + 1) for i, s in enumerate(SURFACES)}
    fdm = at_state("conf1", commands=commands, direct=direct)
    want = {
        "dei": 0.4 * ELEVATOR_MAX, "deo": 0.4 * ELEVATOR_MAX, "dasi": 0.0, "daso": 0.0,
        "daai": -0.5 * AILERON_MAX, "daao": -0.5 * AILERON_MAX, "drl": -0.4 * RUDDER_MAX, "dru": -0.4 * RUDDER_MAX,
    }
    for s in SURFACES:
        assert fdm[f"fcs/{s}-rad"] == pytest.approx(want[s] + direct[s], abs=1e-12), s
    # Full stick saturates the pilot part only; the direct command still adds.
    fdm = at_state("conf1", commands={"elevator-cmd-norm": 1.0, "pitch-trim-cmd-norm": 0.5}, direct={"dei": 0.01})
    assert fdm["fcs/dei-rad"] == pytest.approx(ELEVATOR_MAX + 0.01, abs=1e-12)


@pytest.mark.parametrize("command, moment, sign", [
    ("elevator-cmd-norm", "m", -1),   # stick forward: nose down
    ("aileron-cmd-norm", "l", +1),    # stick right: roll right
    ("rudder-cmd-norm", "n", -1),     # JSBSim's positive rudder: nose left
])
def test_jsbsim_pilot_commands_keep_jsbsims_conventions(command, moment, sign):
    base = at_state("conf1", alpha_deg=1.0)
    moved = at_state("conf1", alpha_deg=1.0, commands={command: 0.2})
    delta = moved[f"moments/{moment}-aero-lbsft"] - base[f"moments/{moment}-aero-lbsft"]
    assert sign * delta > 1000.0, f"{command}: {moment} moment changed by {delta} lbf ft"


@pytest.mark.parametrize("conf", CONFS)
@pytest.mark.parametrize("h_ft, throttle", [(H_FT, 0.3), (H_FT, 0.9), (20000.0, 0.3), (20000.0, 0.9)])
def test_thrust_is_linear_in_throttle_with_the_density_lapse(conf, h_ft, throttle):
    fdm = at_state(conf, h_ft=h_ft, throttle=throttle)
    rho = fdm["atmosphere/rho-slugs_ft3"] * KG_M3_PER_SLUG_FT3
    thrust_n = throttle * 70_000.0 * (rho / 0.41271) ** 0.75
    assert fdm["propulsion/engine/thrust-lbs"] * LBF == pytest.approx(thrust_n, rel=1e-12)
    assert fdm["forces/fbx-prop-lbs"] * LBF == pytest.approx(thrust_n, rel=1e-12)
    assert [fdm["forces/fby-prop-lbs"], fdm["forces/fbz-prop-lbs"]] == pytest.approx([0, 0], abs=1e-9)
    # On the thrust line 2 m below the fuselage axis, below the cg: nose up, as in the reference.
    ref = rigid_forces(conf, jsbsim_state(fdm))["thrust"]
    assert fdm["moments/m-prop-lbsft"] > 0
    assert fdm["moments/m-prop-lbsft"] * LBF_FT == pytest.approx(ref["pitch_n_m"], rel=RELATIVE)
    assert ref["force_n"] == pytest.approx(thrust_n, rel=1e-12)


# --- against the reference model ---------------------------------------------------------------

STATES = [
    dict(alpha_deg=2.0, beta_deg=1.5, p=0.05, q=0.02, r=-0.03, phi_deg=10.0, theta_deg=4.0, throttle=0.6,
         commands={"elevator-cmd-norm": 0.1, "pitch-trim-cmd-norm": 0.05, "aileron-cmd-norm": 0.2,
                   "rudder-cmd-norm": -0.15},
         direct={"dei": 0.01, "deo": -0.005, "dasi": 0.02, "daso": -0.01, "daai": 0.003, "daao": -0.004,
                 "drl": 0.006, "dru": -0.002}),
    dict(alpha_deg=-1.0, beta_deg=-2.5, p=-0.1, q=-0.05, r=0.04, phi_deg=-20.0, theta_deg=-3.0, throttle=0.2,
         commands={"elevator-cmd-norm": -0.2, "aileron-cmd-norm": -0.3, "rudder-cmd-norm": 0.25},
         direct={"dei": -0.004, "dasi": -0.015, "daso": 0.012, "daao": 0.02, "dru": 0.03}),
    dict(alpha_deg=0.5, beta_deg=0.2, p=0.01, q=0.005, r=0.002, throttle=0.38,
         commands={"pitch-trim-cmd-norm": 0.075}, direct={"drl": -0.01, "dru": 0.01}),
]


def advanced(conf, state):
    """The state after two frames, so that alpha_dot and beta_dot (extrapolated from the two
    frames before) are not zero."""
    fdm = at_state(conf, **state)
    fdm.run()
    fdm.run()
    return fdm


# JSBSim's unit table converts metres to feet by 3.2808399, 1.5e-9 short of exact: a force
# (area) or moment (area times length) carries up to 5e-9 of it.
RELATIVE = 1e-8


def relative_error(got, want):
    scale = max(math.sqrt(sum(w * w for w in want)), 1e-300)
    return max(abs(g - w) for g, w in zip(got, want)) / scale


@pytest.mark.parametrize("conf", CONFS)
@pytest.mark.parametrize("index", range(len(STATES)))
def test_rigid_aerodynamics_equal_the_reference_model(conf, index):
    fdm = advanced(conf, STATES[index])
    state = jsbsim_state(fdm)
    assert abs(state["alpha_dot_rad_s"]) > 1e-4 and abs(state["beta_dot_rad_s"]) > 1e-5, state
    if index < 2:
        assert all(abs(v) > 1e-4 for v in state["surfaces_rad"].values()), state["surfaces_rad"]
    ref = rigid_forces(conf, state)
    # JSBSim's LIFT is up, DRAG aft, SIDE along the wind y axis (right): the paper's L, D, Y.
    wind = [fdm["forces/fwz-aero-lbs"] * LBF, fdm["forces/fwx-aero-lbs"] * LBF, fdm["forces/fwy-aero-lbs"] * LBF]
    want = [ref["aero_wind_n"][k] for k in ("lift", "drag", "side")]
    assert relative_error(wind, want) < RELATIVE, (wind, want)
    body = [fdm[f"forces/fb{a}-aero-lbs"] * LBF for a in "xyz"]
    want = [ref["aero_body_n"][a] for a in "xyz"]
    assert relative_error(body, want) < RELATIVE, (body, want)
    moments = [fdm[f"moments/{a}-aero-lbsft"] * LBF_FT for a in "lmn"]
    want = [ref["aero_moments_n_m"][k] for k in ("roll", "pitch", "yaw")]
    assert relative_error(moments, want) < RELATIVE, (moments, want)


@pytest.mark.parametrize("conf", CONFS)
@pytest.mark.parametrize("index", range(len(STATES)))
def test_rigid_dynamics_equal_the_reference_model(conf, index):
    fdm = advanced(conf, STATES[index])
    state = jsbsim_state(fdm)
    d = rigid_forces(conf, state)["derivatives"]
    # Rotation: Eqs 25-27 against JSBSim's Euler equations.
    got = [fdm[f"accelerations/{a}dot-rad_sec2"] for a in "pqr"]
    want = [d["p_dot_rad_s2"], d["q_dot_rad_s2"], d["r_dot_rad_s2"]]
    assert got == pytest.approx(want, rel=1e-7, abs=1e-9), (got, want)
    # Translation: V_dot, alpha_dot, beta_dot from JSBSim's body accelerations, against Eqs 22-24
    # with thrust along body x in all three (the reference's body-axis form, as rigid-forces uses).
    u, v, w = (fdm[f"velocities/{a}-aero-fps"] * FT for a in "uvw")
    accel = [fdm[f"accelerations/{a}dot-ft_sec2"] * FT for a in "uvw"]
    # The planet's GM carries the centripetal relief of level flight at the paper's speed
    # (src/jsbsim/aircraft.rs, planet): JSBSim's gravity here is g0 + V0^2 / r0, 5e-6 m/s^2 more than
    # the flat-Earth reference's g0, and its sphere takes the relief back through the turning
    # local vertical, not in the body accelerations of one instant. Take the excess out along
    # the weight.
    excess = fdm["accelerations/gravity-ft_sec2"] * FT - G0
    assert 0 < excess < 1e-5, excess
    weight = [fdm[f"forces/fb{a}-weight-lbs"] / fdm["inertia/weight-lbs"] for a in "xyz"]
    accel = [a - excess * k for a, k in zip(accel, weight)]
    got = wind_rates([u, v, w], accel)
    want = [d["v_dot_m_s2"], d["alpha_dot_rad_s"], d["beta_dot_rad_s"]]
    assert got == pytest.approx(want, rel=1e-6, abs=1e-8), (got, want)


def wind_rates(uvw, accel):
    """(V_dot, alpha_dot, beta_dot) that a body-axis acceleration gives at body velocity uvw."""
    (u, v, w), (ud, vd, wd) = uvw, accel
    vt = math.sqrt(u * u + v * v + w * w)
    v_dot = (u * ud + v * vd + w * wd) / vt
    return [v_dot, (u * wd - w * ud) / (u * u + w * w), (vd * vt - v * v_dot) / (vt * math.sqrt(u * u + w * w))]


@pytest.mark.parametrize("conf", CONFS)
def test_jsbsim_trim_lands_on_the_reference_trim(conf):
    fdm = load(conf)
    fdm["ic/lat-geod-deg"] = LATITUDE_DEG
    fdm["ic/h-sl-ft"] = H_FT
    fdm["ic/vt-fps"] = V_FPS
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["simulation/do_simple_trim"] = 1
    ref = trimmed_rigid(conf)
    alpha = fdm["aero/alpha-deg"]
    dei, deo = (math.degrees(fdm[f"fcs/{s}-rad"]) for s in ("dei", "deo"))
    throttle = fdm["fcs/throttle-cmd-norm"]
    diffs = {"alpha_deg": alpha - ref["alpha_deg"], "dei_deg": dei - ref["dei_deg"], "throttle": throttle - ref["throttle"]}
    print(f"{conf}: JSBSim trim - flexsim trim = {diffs}")
    # The same equations (body-axis thrust, flat Earth, g0): only JSBSim's trim tolerance is left.
    assert dei == pytest.approx(deo, abs=1e-12)
    assert abs(diffs["alpha_deg"]) < 2e-4, diffs
    assert abs(diffs["dei_deg"]) < 5e-4, diffs
    assert abs(diffs["throttle"]) < 1e-5, diffs



# --- the generated scripts: integrators, alpha_dot and beta_dot, event timing ------------------

INTEGRATOR_PROPERTIES = ["simulation/integrator/rate/rotational", "simulation/integrator/rate/translational",
                         "simulation/integrator/position/rotational", "simulation/integrator/position/translational"]
FRAME_S = 1.0 / 120.0


def scripted(name, trim=True):
    """A generated script loaded, initialized and (as the bridge does) trimmed."""
    fdm = jsbsim.FGFDMExec(str(ROOT))
    fdm.set_debug_level(0)
    assert fdm.load_script(str(ROOT / "scripts" / f"{name}.xml")), name
    fdm.run_ic()
    if trim:
        fdm["simulation/do_simple_trim"] = 1
    return fdm


def flow_angle_rates(uvw, accel):
    """FGAuxiliary's alpha_dot and beta_dot from body velocities and accelerations (ft/s, ft/s^2)."""
    (u, v, w), (ud, vd, wd) = uvw, accel
    uw2 = u * u + w * w
    vt = math.sqrt(uw2 + v * v)
    vt_dot = (u * ud + v * vd + w * wd) / vt
    return (u * wd - w * ud) / uw2, (vd * vt - v * vt_dot) / (vt * math.sqrt(uw2))


@pytest.mark.parametrize("conf", CONFS)
def test_the_integrators_are_the_generators_choice_after_load_trim_and_reset(conf):
    # The values the aircraft file's <system file="flexsim_integrators"> element sets
    # (tests/it/aircraft_xml.rs ties them to src/jsbsim/aircraft.rs's INTEGRATORS table).
    root = ET.parse(ROOT / "aircraft" / conf / f"{conf}.xml").getroot()
    system = next(s for s in root.findall("system") if s.get("file") == "flexsim_integrators")
    table = {p.text.strip(): float(p.get("value")) for p in system.findall("property")}
    assert sorted(table) == sorted(INTEGRATOR_PROPERTIES)
    assert (ROOT / "aircraft" / conf / "Systems" / "flexsim_integrators.xml").is_file()
    # JSBSim's defaults, which the element must have overridden.
    assert [table[p] for p in INTEGRATOR_PROPERTIES] != [1.0, 3.0, 1.0, 4.0]
    fdm = scripted(f"{conf}_elevator_doublet", trim=False)
    assert {p: fdm[p] for p in INTEGRATOR_PROPERTIES} == table
    fdm["simulation/do_simple_trim"] = 1
    fdm.run()
    assert {p: fdm[p] for p in INTEGRATOR_PROPERTIES} == table
    # A reset re-initializes FGPropagate (its defaults), then the systems (the element's values).
    fdm.reset_to_initial_conditions(0)
    assert {p: fdm[p] for p in INTEGRATOR_PROPERTIES} == table


@pytest.mark.parametrize("script, rate", [("conf1_elevator_doublet", 0), ("conf2_rudder_doublet", 1)])
def test_alpha_dot_and_beta_dot_extrapolate_the_last_two_frames(script, rate):
    """Eq 65's rates are FGAuxiliary's formulas at this frame's velocities with the accelerations
    extrapolated from the two frames before, 2 a(k-1) - a(k-2), exactly; JSBSim's own apply them to
    a(k-1). Against the rates of this frame's own accelerations (read after the frame: JSBSim
    computes them last) the extrapolated ones are closer by far: second order against first."""
    fdm = scripted(script)
    history = []
    ours_error = jsbsim_error = 0.0
    for k in range(1, 481):
        fdm.run()
        uvw = [fdm[f"velocities/{a}-aero-fps"] for a in "uvw"]
        accel = [fdm[f"accelerations/{a}dot-ft_sec2"] for a in "uvw"]
        ours = (fdm[ALPHA_DOT], fdm[BETA_DOT])
        jsbsims = (fdm["aero/alphadot-rad_sec"], fdm["aero/betadot-rad_sec"])
        if len(history) >= 2:
            extrapolated = [2 * a1 - a2 for a1, a2 in zip(history[-1], history[-2])]
            assert ours == pytest.approx(flow_angle_rates(uvw, extrapolated), rel=1e-12, abs=1e-15), k
            assert jsbsims == pytest.approx(flow_angle_rates(uvw, history[-1]), rel=1e-12, abs=1e-15), k
        if k > 120:  # from the first ramp on
            exact = flow_angle_rates(uvw, accel)[rate]
            ours_error += abs(ours[rate] - exact)
            jsbsim_error += abs(jsbsims[rate] - exact)
        history.append(accel)
    assert jsbsim_error > 1e-3, "the manoeuvre did not move the rate"
    assert ours_error < 0.1 * jsbsim_error, (ours_error, jsbsim_error)


def test_an_event_at_one_second_fires_at_frame_120_and_ramps_over_whole_frames():
    """JSBSim's clock at frame 120 of a 1/120 s run is 0.9999999999999989: `ge 1` would fire at
    frame 121; the generated `ge 1 - 1e-6` fires at frame 120, and the 0.1 s ramp from there
    reaches the new value 12 frames later, sampled exactly at frames."""
    script = ET.parse(ROOT / "scripts" / "conf1_elevator_doublet.xml").getroot()
    event = script.find("run/event")
    prop, _, threshold = event.find("condition").text.split()
    assert prop == "simulation/sim-time-sec" and float(threshold) == pytest.approx(1 - 1e-6, abs=1e-15)
    setting = event.find("set")
    assert (setting.get("name"), setting.get("action"), float(setting.get("tc"))) == ("fcs/elevator-cmd-norm", "FG_RAMP", 0.1)
    target = float(setting.get("value"))
    fdm = scripted("conf1_elevator_doublet")
    commands, times = {}, {}
    for k in range(1, 136):
        fdm.run()
        commands[k], times[k] = fdm["fcs/elevator-cmd-norm"], fdm["simulation/sim-time-sec"]
    assert times[120] == pytest.approx(1.0, abs=1e-12) and times[120] < 1.0, times[120]
    assert all(commands[k] == 0.0 for k in range(1, 121)), "the ramp starts from the value at the event"
    for k in range(121, 136):
        fraction = min((times[k] - times[120]) / 0.1, 1.0)
        assert commands[k] == pytest.approx(target * fraction, abs=1e-12), k
    assert commands[121] == pytest.approx(target * FRAME_S / 0.1, abs=1e-12), "fired a frame late"
    assert commands[132] == pytest.approx(target, abs=1e-12)
