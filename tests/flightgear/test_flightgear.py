"""FlightGear flies the flexible aircraft: `make test-flightgear` (docs/flightgear.md).

Two headless flights of 60 s each through `flexsim flightgear`: one with the listener's loads
(live), one with the loads held at the coupled trim's (held, FlightGear's own trim drift). Read
from the listener's record and FlightGear's property server, they must show: the loads applied
in FlightGear are the listener's replies, real time held, the aircraft at its trimmed pitch and
altitude and drifting no more than the held flight, the wing animation property following eta,
and a screenshot of the aircraft.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FLEXSIM = ROOT / "target" / "release" / "flexsim"
CONF = os.environ.get("FLEXSIM_FG_CONF", "conf3")
FLIGHT_S = 60.0
# Up to here FlightGear starts (scenery, the first navigation cache) and trims.
START_TIMEOUT_S = 240.0
LOADS = [
    "external_reactions/flex-lift/magnitude",
    "external_reactions/flex-side/magnitude",
    "external_reactions/flex-roll/magnitude-lbsft",
    "external_reactions/flex-pitch/magnitude-lbsft",
    "external_reactions/flex-yaw/magnitude-lbsft",
]
# The record's loads, SI, in the order of LOADS.
RECORD_LOADS = ["dL_N", "dY_N", "dRoll_N_m", "dM_N_m", "dN_N_m"]
N_PER_LBF = 4.4482216152605
N_M_PER_LBF_FT = N_PER_LBF * 0.3048
TO_SI = [N_PER_LBF, N_PER_LBF, N_M_PER_LBF_FT, N_M_PER_LBF_FT, N_M_PER_LBF_FT]
# FlightGear's JSBSim prints its state lines with 7 significant digits (it ignores precision="12").
PRINTED_REL = 6e-7


class Props:
    """FlightGear's property server (--telnet) in its data mode: one value per `get`."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        self.file = self.sock.makefile("rwb")
        self.send("data")

    def send(self, line: str) -> None:
        self.file.write(f"{line}\r\n".encode())
        self.file.flush()

    def get(self, *paths: str) -> list[str]:
        """Every path read in one request, so FlightGear answers them between the same two frames."""
        self.file.write(b"".join(f"get {p}\r\n".encode() for p in paths))
        self.file.flush()
        return [self.file.readline().decode().strip() for _ in paths]

    def close(self) -> None:
        self.sock.close()


@dataclass
class Flight:
    out: Path
    run: dict
    samples: list[dict] = field(default_factory=list)
    record: list[dict] = field(default_factory=list)
    screenshot: Path | None = None


def n_modes() -> int:
    text = (ROOT / "aircraft" / CONF / "flex-model.toml").read_text()
    return int(next(line for line in text.splitlines() if line.startswith("n_modes")).split("=")[1])


def bending_modes() -> tuple[int, int]:
    """The first symmetric and anti-symmetric modes (from 1), as the real-time aircraft takes them."""
    text = (ROOT / "aircraft" / CONF / "flex-model.toml").read_text()
    line = next(l for l in text.splitlines() if l.strip().startswith("type"))
    types = [t.strip().strip('"') for t in line.split("[")[1].split("]")[0].split(",")]
    return types.index("S") + 1, types.index("A") + 1


def fly(tmp: Path, fg_home: Path, loads: str, screenshot: bool, name: str | None = None,
        options: tuple[str, ...] = (), flight_s: float = FLIGHT_S, every_s: float = 0.5) -> Flight:
    out = tmp / (name or loads)
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    telnet = probe.getsockname()[1]
    probe.close()
    cmd = [
        str(FLEXSIM), "flightgear", "--conf", CONF, "--headless", "--loads", loads,
        "--out", str(out), "--fg-home", str(fg_home), "--telnet", str(telnet), *options,
        "--", f"--prop:/sim/paths/screenshot-dir={out}",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        props = connect(telnet, proc, out)
        flight = Flight(out=out, run=json.loads((out / "flightgear.json").read_text()))
        sample_flight(props, flight, screenshot, flight_s, every_s)
        props.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            log, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            log, _ = proc.communicate()
    assert proc.returncode == 0, f"flexsim flightgear exited {proc.returncode}:\n{log.decode()}"
    (out / "samples.json").write_text(json.dumps(flight.samples))
    if loads == "live":
        with open(out / "listener.csv", newline="") as f:
            flight.record = list(csv.DictReader(f))
    return flight


def connect(port: int, proc: subprocess.Popen, out: Path) -> Props:
    """The property server, once FlightGear's JSBSim has trimmed and flies (the flight's: the
    trim pass before it uses the same port, and flightgear.json comes when the flight starts)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if not (out / "flightgear.json").exists():
            if proc.poll() is not None:
                pytest.fail(f"flexsim flightgear stopped in its trim pass:\n{proc.stdout.read().decode()}")
            time.sleep(1)
            continue
        if proc.poll() is not None:
            pytest.fail(f"flexsim flightgear stopped before flying:\n{proc.stdout.read().decode()}\n"
                        f"{(out / 'fgfs.log').read_text()[-3000:]}")
        try:
            props = Props(port)
        except OSError:
            time.sleep(1)
            continue
        try:
            while time.monotonic() < deadline:
                t = props.get("/fdm/jsbsim/simulation/sim-time-sec")[0]
                if t and float(t) > 0.5:
                    return props
                time.sleep(0.5)
        except (OSError, ValueError):
            props.close()
            time.sleep(1)
    pytest.fail(f"FlightGear did not fly within {START_TIMEOUT_S} s: {(out / 'fgfs.log').read_text()[-3000:]}")


def sample_flight(props: Props, flight: Flight, screenshot: bool, flight_s: float, every_s: float) -> None:
    """Every `every_s` for `flight_s` of simulation time: time, attitude, altitude, loads, eta,
    tips, the echo, the elevator command."""
    nm = n_modes()
    names = (["/fdm/jsbsim/simulation/sim-time-sec", "/orientation/pitch-deg", "/position/altitude-ft",
              "/orientation/roll-deg", "/fdm/jsbsim/velocities/vt-fps"]
             + [f"/fdm/jsbsim/{p}" for p in LOADS]
             + [f"/fdm/jsbsim/flexsim/eta-{i}" for i in range(1, nm + 1)]
             + ["/fdm/jsbsim/flexsim/wing-tip-up-right-m", "/fdm/jsbsim/flexsim/wing-tip-up-left-m",
                "/fdm/jsbsim/flexsim/loads-time-sec", "/fdm/jsbsim/fcs/elevator-cmd-norm"])
    t0 = None
    while True:
        wall = time.monotonic()
        values = [float(v) for v in props.get(*names)]
        s = {"wall": wall, "t": values[0], "pitch": values[1], "alt": values[2], "roll": values[3],
             "vt": values[4], "loads": values[5:10], "eta": values[10:10 + nm],
             "tip_right": values[10 + nm], "tip_left": values[11 + nm], "echo": values[12 + nm],
             "elevator": values[13 + nm]}
        flight.samples.append(s)
        t0 = s["t"] if t0 is None else t0
        if screenshot and flight.screenshot is None and s["t"] - t0 > flight_s / 2:
            flight.screenshot = take_screenshot(props, flight.out)
        if s["t"] - t0 >= flight_s:
            return
        time.sleep(every_s)


def take_screenshot(props: Props, out: Path) -> Path:
    """The aircraft from outside, ahead and to the right, a little above, the sun behind the
    camera: FlightGear's screen capture."""
    for line in ["set /sim/menubar/visibility false", "set /sim/current-view/view-number 1",
                 "set /sim/current-view/heading-offset-deg 150", "set /sim/current-view/pitch-offset-deg 8",
                 "set /sim/current-view/field-of-view 24"]:
        props.send(line)
    time.sleep(3)
    before = set(out.glob("*.png"))
    props.send("run screen-capture")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        new = set(out.glob("*.png")) - before
        if new:
            shot = new.pop()
            time.sleep(1)
            return shot
        time.sleep(0.5)
    pytest.fail(f"no screenshot appeared in {out}")


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Flight]:
    if not FLEXSIM.is_file():
        pytest.fail(f"{FLEXSIM} is missing: run `make build`")
    tmp = Path(os.environ.get("FLEXSIM_FG_OUT", tmp_path_factory.mktemp("flightgear")))
    fg_home = tmp / "fg-home"  # shared: the second flight starts without rebuilding the caches
    return {
        "live": fly(tmp, fg_home, "live", screenshot=True),
        "held": fly(tmp, fg_home, "held", screenshot=False),
        # The real-time doublet on FlightGear's controls; its trim needs no passes to show the wings.
        "doublet": fly(tmp, fg_home, "live", screenshot=False, name="doublet", flight_s=DOUBLET_S, every_s=0.05,
                       options=("--script", str(DOUBLET), "--trim-passes", "0")),
    }


DOUBLET = ROOT / "scripts" / f"{CONF}-rt_elevator_doublet.xml"
DOUBLET_S = 8.0


def ramps(script: Path) -> list[tuple[float, float, float]]:
    """The doublet's events: (fire time, target, ramp time), in order."""
    import xml.etree.ElementTree as ET

    out = []
    for event in ET.parse(script).getroot().iter("event"):
        fire = float(event.find("condition").text.split()[-1])
        for s in event.iter("set"):
            assert s.get("name") == "fcs/elevator-cmd-norm" and s.get("action") == "FG_RAMP", ET.tostring(s)
            out.append((fire, float(s.get("value")), float(s.get("tc"))))
    out.sort()
    assert all(b[0] >= a[0] + a[2] for a, b in zip(out, out[1:])), "each ramp ends before the next starts"
    return out


RAMPS = ramps(DOUBLET)


def test_a_script_s_doublet_flies_on_flightgear_s_controls_and_bends_the_wings(flights: dict[str, Flight]) -> None:
    doublet, live = flights["doublet"], flights["live"]
    # JSBSim's elevator command follows the script's ramps (read here on their own), a FlightGear
    # frame late at most: the command writes FlightGear's control once a picture.
    def command(t: float) -> float:
        value = 0.0
        for fire, target, tc in RAMPS:
            if t >= fire:
                value = value + (target - value) * min(1.0, (t - fire) / tc) if t < fire + tc else target
        return value
    for s in doublet.samples:
        recent = [command(s["t"] - LATE_S * k / 10) for k in range(11)]
        assert min(recent) - 1e-9 <= s["elevator"] <= max(recent) + 1e-9, (s["t"], s["elevator"], recent)
    assert min(s["elevator"] for s in doublet.samples) <= -0.049 and max(s["elevator"] for s in doublet.samples) >= 0.049
    # The wings answer: eta_1 moves many times more than in the same seconds of cruise.
    def swing(f: Flight) -> float:
        eta = [s["eta"][0] for s in f.samples if s["t"] - f.samples[0]["t"] <= DOUBLET_S]
        return max(eta) - min(eta)
    assert swing(doublet) > 5 * swing(live), (swing(doublet), swing(live))
    print(f"eta_1 swing: doublet {swing(doublet):.3f} m, cruise {swing(live):.4f} m")


# How late FlightGear may apply a command: its frames here are 50-80 ms, a slow one 250 ms.
LATE_S = 0.3


def test_the_loads_flightgear_applies_are_the_listeners_replies(flights: dict[str, Flight]) -> None:
    live = flights["live"]
    rows = [r for r in live.record if r["event"] in ("step", "start")]
    assert len(rows) > 0.9 * FLIGHT_S * 120, f"only {len(rows)} frames reached the listener"
    replies = {r["time_s"]: r for r in rows if r["replied"] == "1"}
    # From the record: every frame applies the loads of the reply its echo names (FlightGear runs
    # JSBSim a burst of frames per picture, so that is often not the last frame's), to the 7
    # digits the host prints.
    lags = []
    for row in rows:
        reply = replies.get(row["loads_time_s"])
        if reply is None:
            continue
        for name in RECORD_LOADS:
            sent, applied = float(reply[f"next_{name}"]), float(row[f"host_{name}"])
            assert abs(applied - sent) <= PRINTED_REL * abs(sent) + 1e-6, (row["time_s"], name, sent, applied)
        lags.append(float(row["time_s"]) - float(reply["time_s"]))
    assert len(lags) > 0.99 * len(rows), f"only {len(lags)} of {len(rows)} frames applied a reply the listener sent"
    lags.sort()
    print(f"reply age: median {lags[len(lags) // 2] * 120:.0f} frames, 99th percentile "
          f"{lags[int(0.99 * len(lags))] * 120:.0f}")
    # From the property server, at full precision: the magnitudes in FlightGear's property tree
    # are the reply FlightGear's JSBSim last took (its echo, read in the same request).
    matched = 0
    for s in live.samples:
        reply = replies.get(f"{s['echo']:.9f}".rstrip("0")) or next(
            (r for t, r in replies.items() if abs(float(t) - s["echo"]) < 1e-6), None)
        if reply is None:
            continue
        for k, name in enumerate(RECORD_LOADS):
            sent = float(reply[f"next_{name}"]) / TO_SI[k]
            assert abs(s["loads"][k] - sent) <= 1e-8 * abs(sent) + 1e-6, (s["t"], name, sent, s["loads"][k])
        matched += 1
    assert matched > 0.95 * len(live.samples), f"only {matched} of {len(live.samples)} samples matched a reply"
    # The held flight keeps the coupled trim's loads throughout.
    trim = flights["held"].run["trim_loads"]
    for s in flights["held"].samples:
        assert [round(v, 3) for v in s["loads"]] == [round(trim[p], 3) for p in LOADS], s


def test_real_time_is_held(flights: dict[str, Flight]) -> None:
    for name, f in flights.items():
        s0, s1 = f.samples[0], f.samples[-1]
        ratio = (s1["t"] - s0["t"]) / (s1["wall"] - s0["wall"])
        assert abs(ratio - 1) < 0.01, f"{name}: FlightGear's JSBSim ran {ratio:.4f} times real time"
    rows = [r for r in flights["live"].record if r["event"] == "step"]
    host = float(rows[-1]["time_s"]) - float(rows[0]["time_s"])
    wall = float(rows[-1]["wall_s"]) - float(rows[0]["wall_s"])
    assert abs(host / wall - 1) < 0.01, f"the listener saw host time run {host / wall:.4f} times wall time"


def excursions(f: Flight) -> tuple[float, float]:
    p0, h0 = f.samples[0]["pitch"], f.samples[0]["alt"]
    return max(abs(s["pitch"] - p0) for s in f.samples), max(abs(s["alt"] - h0) for s in f.samples)


def test_the_aircraft_holds_its_trim_and_drifts_no_more_than_with_the_loads_held(flights: dict[str, Flight]) -> None:
    live_pitch, live_alt = excursions(flights["live"])
    held_pitch, held_alt = excursions(flights["held"])
    print(f"pitch excursion {live_pitch:.3f} deg (held {held_pitch:.3f}), altitude {live_alt:.1f} ft (held {held_alt:.1f})")
    assert live_pitch <= 0.2, f"pitch left its trim by {live_pitch:.3f} deg"
    assert live_alt <= 300, f"altitude left its trim by {live_alt:.1f} ft"
    # FlightGear's own trim leaves the held flight drifting. Live, the flexible loads follow that
    # drift (the dynamic pressure falls as the aircraft climbs): the flexible aircraft's own answer
    # to it, measured at 3-5 % of the drift (docs/flightgear.md). A flight whose first loads
    # differ from those FlightGear trimmed with (--trim-passes 0: 0.75 % in pitching moment)
    # drifts 20 % more, and fails.
    assert live_alt <= (1 + DRIFT_RESPONSE) * held_alt + ALT_SAMPLING_FT, (live_alt, held_alt)
    assert live_pitch <= (1 + DRIFT_RESPONSE) * held_pitch + PITCH_SAMPLING_DEG, (live_pitch, held_pitch)
    # The trim passes: the listener's first loads are those FlightGear trimmed with.
    first = next(r for r in flights["live"].record if r["event"] == "start")
    q_s = 0.5 * float(first["rho_kg_m3"]) * float(first["V_m_s"]) ** 2 * WING_AREA_M2
    mismatch = abs(float(first["host_dM_N_m"]) - float(first["dM_N_m"])) / (q_s * MAC_M)
    assert mismatch < 3e-5, f"the first frame's pitching moment differs from the trim's by {mismatch:.1e} in Cm"


# The flexible aircraft's own response to the held flight's drift, as a fraction of it (above).
DRIFT_RESPONSE = 0.10
# A sample every 0.5 s of an aircraft climbing at most about 2 ft/s, its pitch changing at most
# about 0.005 deg/s: what the largest excursion can be off by.
ALT_SAMPLING_FT = 1.0
PITCH_SAMPLING_DEG = 0.003


def wing_geometry() -> tuple[float, float]:
    text = (ROOT / "aircraft" / CONF / "flex-model.toml").read_text()
    value = lambda key: float(next(l for l in text.splitlines() if l.startswith(key)).split("=")[1].split("#")[0])
    return value("sw_m2"), value("cw_m")


WING_AREA_M2, MAC_M = wing_geometry()


def test_the_wing_animation_follows_eta(flights: dict[str, Flight]) -> None:
    s_mode, a_mode = bending_modes()
    for name, f in flights.items():
        for s in f.samples:
            eta_s, eta_a = s["eta"][s_mode - 1], s["eta"][a_mode - 1]
            assert math.isclose(s["tip_right"], -(eta_s + eta_a), rel_tol=1e-9, abs_tol=1e-12), (name, s)
            assert math.isclose(s["tip_left"], -(eta_s - eta_a), rel_tol=1e-9, abs_tol=1e-12), (name, s)
    live = [s["tip_right"] for s in flights["live"].samples]
    held = [s["tip_right"] for s in flights["held"].samples]
    # Live, the wing bends up by the first mode's trim deflection (the paper's Table 10 eta_1);
    # with no listener nothing sets eta and the wing stays straight.
    text = (ROOT / "aircraft" / CONF / "flex-model.toml").read_text()
    trim_eta = [l for l in text.splitlines() if l.startswith("eta =")][0]
    eta1 = float(trim_eta.split("[")[1].split(",")[0])
    assert all(abs(t + eta1) < 0.05 * abs(eta1) for t in live), (min(live), max(live), eta1)
    assert max(live) - min(live) > 0, "the tip never moved"
    assert all(t == 0 for t in held)


def test_a_screenshot_of_the_aircraft_is_written(flights: dict[str, Flight]) -> None:
    from PIL import Image, ImageStat

    shot = flights["live"].screenshot
    assert shot is not None and shot.stat().st_size > 10_000
    image = Image.open(shot).convert("RGB")
    assert image.size[0] >= 640
    # Not a blank frame: the aircraft, the sky and the ground differ.
    assert max(ImageStat.Stat(image).stddev) > 10
    # Kept where people look (the README's picture is one of these).
    keep = ROOT / "runs" / "flightgear" / f"screenshot-{CONF}.png"
    keep.parent.mkdir(parents=True, exist_ok=True)
    image.save(keep)
