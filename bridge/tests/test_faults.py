"""Real `flexbridge run`s of JSBSim scripts under faults: a lossy network (loss, duplication,
reordering) changes nothing in the CSV; a killed daemon stops the run by its timeout with a
clear message and a CSV complete up to the last frame; a diverging (flutter) run is flagged and
goes on; a non-finite load never reaches JSBSim.

Every outcome is decided by what happened (frames written, messages, bytes), never by how long it
took: a busy machine makes a run slower, not different. Timeouts are long enough that no stall of
a live daemon passes for a dead one."""

import csv
import heapq
import io
import json
import math
import os
import random
import select
import socket
import subprocess
import sys
import threading
import time
import tomllib

import pytest

from conftest import HANG_S, ROOT, start_serve
from flexbridge import wire
from flexbridge.client import ClientOptions
from flexbridge.errors import RunStopped
from flexbridge.lockstep import run
from flexbridge.watch import EtaWatch

DOUBLET = os.path.join("scripts", "conf1_elevator_doublet.xml")


class Netem:
    """A UDP relay between one client and the daemon that, in both directions, drops `drop` of
    the datagrams, sends `duplicate` twice (the copy late) and holds back `reorder` for a random
    time up to `max_delay_s` (so that later datagrams overtake them), all decided by a seeded
    random generator."""

    def __init__(self, daemon_port, seed, drop=0.10, duplicate=0.05, reorder=0.10, max_delay_s=0.03):
        self.rng = random.Random(seed)
        self.drop, self.duplicate, self.reorder, self.max_delay_s = drop, duplicate, reorder, max_delay_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.daemon = ("127.0.0.1", daemon_port)
        self.client = None
        self.held = []  # (release time, order, datagram, destination)
        self.counts = {"relayed": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self.running = True
        self.thread = threading.Thread(target=self._relay, daemon=True)
        self.thread.start()

    def _hold(self, data, dest):
        release = time.monotonic() + self.rng.uniform(0, self.max_delay_s)
        heapq.heappush(self.held, (release, sum(self.counts.values()), data, dest))

    def _release_due(self):
        now = time.monotonic()
        while self.held and self.held[0][0] <= now:
            _, _, data, dest = heapq.heappop(self.held)
            self.sock.sendto(data, dest)

    def _relay(self):
        while self.running:
            wait = 0.02 if not self.held else max(self.held[0][0] - time.monotonic(), 0)
            ready, _, _ = select.select([self.sock], [], [], min(wait, 0.02))
            self._release_due()
            if not ready:
                continue
            data, addr = self.sock.recvfrom(2048)
            if addr == self.daemon:
                dest = self.client
            else:
                self.client, dest = addr, self.daemon
            if dest is None:
                continue
            r = self.rng.random()
            if r < self.drop:
                self.counts["dropped"] += 1
            elif r < self.drop + self.duplicate:
                self.counts["duplicated"] += 1
                self.sock.sendto(data, dest)
                self._hold(data, dest)
            elif r < self.drop + self.duplicate + self.reorder:
                self.counts["reordered"] += 1
                self._hold(data, dest)
            else:
                self.counts["relayed"] += 1
                self.sock.sendto(data, dest)

    def stop(self):
        self.running = False
        self.thread.join()
        self.sock.close()


def bridge(port, *args, timeout=HANG_S, **popen):
    """`python -m flexbridge --port PORT ARGS...` as `flexsim fly` starts it."""
    cmd = [sys.executable, "-m", "flexbridge", "--port", str(port), *map(str, args)]
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "bridge"))
    if popen:
        return subprocess.Popen(cmd, cwd=ROOT, env=env, text=True, **popen)
    return subprocess.run(cmd, cwd=ROOT, env=env, text=True, capture_output=True, timeout=timeout)


def result_json(stdout):
    return json.loads(stdout.strip().splitlines()[-1])


def read_csv(path):
    """Every row, checked complete: as many fields as the header, each a finite number."""
    with open(path, newline="") as f:
        text = f.read()
    assert text.endswith("\r\n"), "the last line is cut"
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    for i, row in enumerate(body):
        assert len(row) == len(header), f"row {i} has {len(row)} of {len(header)} fields"
        assert all(math.isfinite(float(v)) for v in row), f"row {i}: {row}"
    return header, body


IDLES = ["block", "spin", "spin-then-block"]


@pytest.mark.parametrize("idle", IDLES)
def test_a_lossy_network_changes_nothing_in_the_csv(daemon, tmp_path, idle):
    # Resent often, so that the lost datagrams cost little; given up only after a minute, so that
    # no stall of a busy machine passes for a lost daemon.
    fast = ["--idle", idle, "--resend-s", 0.01, "--timeout-s", 60]
    lossless = bridge(daemon, *fast, "run", DOUBLET, "--out", tmp_path / "lossless.csv")
    assert lossless.returncode == 0, lossless.stderr
    net = Netem(daemon, seed=20240611)
    try:
        lossy = bridge(net.port, *fast, "run", DOUBLET, "--out", tmp_path / "lossy.csv")
    finally:
        net.stop()
    assert lossy.returncode == 0, lossy.stderr
    print(f"netem: {net.counts}")
    frames = result_json(lossless.stdout)["frames"]
    assert frames == 2401 and result_json(lossy.stdout)["frames"] == frames
    # Every fault really happened, many times over. Not luck: the relay draws its decisions from
    # a seeded sequence, one per datagram in arrival order, and a frame is at least two datagrams,
    # so the first 4802 decisions are always the same (at least 230 of each kind); more datagrams
    # (resends) only add to the counts.
    assert min(net.counts.values()) > 100, net.counts
    assert (tmp_path / "lossy.csv").read_bytes() == (tmp_path / "lossless.csv").read_bytes()


@pytest.fixture()
def killable_daemon(flexsim_bin):
    proc, port = start_serve(flexsim_bin)
    yield proc, port
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=HANG_S)


def data_lines(path) -> int:
    """The frames the CSV at `path` holds so far: its complete lines (each ends in CR LF) less the
    header; 0 before the header is written."""
    if not path.exists():
        return 0
    return max(path.read_bytes().count(b"\r\n") - 1, 0)


@pytest.mark.parametrize("idle", IDLES)
def test_a_killed_daemon_stops_the_run_in_its_timeout_with_a_complete_csv(killable_daemon, tmp_path, idle):
    """The aircraft flown open-ended (no script, no duration: only the daemon's death ends the
    run), the daemon killed once more than 500 frames are written; the run gives up on it after
    its timeout, says so, and the CSV holds every frame it flew, each line complete."""
    proc, port = killable_daemon
    out = tmp_path / "cut.csv"
    run_ = bridge(port, "--idle", idle, "--resend-s", 0.05, "run", "--aircraft", "conf1", "--trim",
                  "--out", out, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + HANG_S
        while data_lines(out) <= 500:
            assert run_.poll() is None, "the run ended before the kill"
            assert time.monotonic() < deadline, "hung: 500 frames never came"
            time.sleep(0.002)
        proc.kill()  # SIGKILL: no goodbye
        stdout, stderr = run_.communicate(timeout=HANG_S)
    finally:
        if run_.poll() is None:
            run_.kill()
    assert run_.returncode == 1, stderr
    partial = result_json(stdout)
    assert partial["completed"] is False and "stopped answering" in partial["error"]
    k = partial["frames"]
    # Given up by the timeout (the default, 5 s), at the frame whose reply never came.
    assert f"stopped answering: no reply to Step {k} in 5 s (resent every 0.05 s)" in stderr, stderr
    assert "was it stopped or killed" in stderr, stderr
    assert f"stopped at frame {k}" in stderr and f"holds frames 0-{k - 1}, every line complete" in stderr
    header, rows = read_csv(out)
    assert len(rows) == k > 500
    dt = 1 / 120  # JSBSim's own step: an aircraft flown without a script
    assert float(rows[-1][0]) == pytest.approx((k - 1) * dt, abs=1e-6)


def flutter_zetas():
    with open(os.path.join(ROOT, "aircraft", "conf1", "flex-model.toml"), "rb") as f:
        return ",".join(str(z) for z in tomllib.load(f)["damping"]["flutter"])


def test_a_diverging_run_is_flagged_once_and_goes_on(daemon, tmp_path):
    out = tmp_path / "flutter.csv"
    done = bridge(daemon, "--damping", flutter_zetas(), "run", DOUBLET, "--duration", 14, "--out", out)
    assert done.returncode == 0, done.stderr
    result = result_json(done.stdout)
    passed = result["eta_bound_passed"]
    assert result["completed"] and result["eta_bound"] == 10 and passed is not None
    assert 8 < passed["time_s"] < 14 and abs(passed["eta"]) > 10, passed
    assert done.stderr.count("warning:") == 1 and "passed --eta-bound 10" in done.stderr
    header, rows = read_csv(out)
    eta = [[abs(float(r[header.index(f"eta{i}")])) for i in range(1, 9)] for r in rows]
    first = next(k for k, e in enumerate(eta) if max(e) > 10)
    assert first == passed["frame"] and max(eta[-1]) > max(eta[first])  # it went on diverging

    # The whole script: flagged, then stopped where JSBSim's state leaves the daemon's range,
    # the CSV complete and every load in it finite.
    whole = bridge(daemon, "--damping", flutter_zetas(), "run", DOUBLET, "--out", out)
    assert whole.returncode == 1
    assert "passed --eta-bound" in whole.stderr and "is outside its physical range" in whole.stderr
    partial = result_json(whole.stdout)
    assert partial["eta_bound_passed"] == passed and not partial["completed"]
    header, rows = read_csv(out)
    assert len(rows) == partial["frames"]


def test_the_eta_watch_warns_once():
    stream = io.StringIO()
    w = EtaWatch(2.0, stream)
    for k, eta in enumerate([[0.1, -1.9], [0.1, -2.5], [3.0, 0.0]]):
        w.check(k, k / 120, eta)
    assert w.passed == {"frame": 1, "time_s": 1 / 120, "mode": 2, "eta": -2.5}
    assert stream.getvalue().count("warning") == 1
    never = EtaWatch(None, stream)
    never.check(0, 0.0, [1e9])
    assert never.passed is None


class FakeDaemon:
    """Answers like a daemon, with zero loads, until frame `bad_frame`, whose dM is infinite;
    `steps` lists the seq of every Step it got."""

    def __init__(self, bad_frame=math.inf):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.bad_frame = bad_frame
        self.steps = []
        self.running = True
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        zero = [0.0] * 8
        while self.running:
            try:
                data, addr = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            msg = wire.decode(data)
            if isinstance(msg, wire.Hello):
                reply = wire.welcome(msg.nonce, 99, 8, 60.0)
            elif isinstance(msg, (wire.Step, wire.Equilibrium)):
                if isinstance(msg, wire.Step):
                    self.steps.append(msg.seq)
                bad = isinstance(msg, wire.Step) and msg.seq >= self.bad_frame
                loads = [0.0, 0.0, 0.0, math.inf if bad else 0.0, 0.0]
                reply = wire.step_reply(99, msg.seq, loads, loads, zero, zero)
            else:
                reply = wire.closed(99)
            self.sock.sendto(reply, addr)

    def stop(self) -> None:
        self.running = False
        self.thread.join()
        self.sock.close()


def test_a_non_finite_load_stops_the_run_before_jsbsim_sees_it(tmp_path):
    fake = FakeDaemon(bad_frame=30)
    out = tmp_path / "inf.csv"
    try:
        with pytest.raises(RunStopped, match=r"non-finite load dM = inf; it is not passed to JSBSim; "
                                             r"the run stopped at frame 30 .* holds frames 0-29") as e:
            run(ROOT, port=fake.port, script=DOUBLET, out_csv=str(out),
                options=ClientOptions(resend_s=0.05, timeout_s=60))
    finally:
        fake.stop()
    assert e.value.result["frames"] == 30 and e.value.result["completed"] is False
    header, rows = read_csv(out)
    assert len(rows) == 30


KILLED_BRIDGE = """
import sys, time
from flexbridge.fdm import load_fdm
from flexbridge.flexible import Flexible
flex = Flexible(load_fdm(sys.argv[1], sys.argv[2], None), conf="conf1", level="dynamic", transport="udp",
                flexsim_bin=sys.argv[3])
for _ in range(10):
    flex.run()
print(flex._serve.pid, flush=True)
time.sleep(HANG_S)
"""


def alive(proc) -> bool:
    """Whether a psutil.Process still runs (a zombie has stopped: only its parent's wait is missing)."""
    import psutil
    try:
        return proc.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_a_killed_bridge_takes_the_daemon_it_started_with_it(flexsim_bin):
    # SIGKILL runs none of the bridge's clean-up (a campaign worker that outlived its grace gets
    # one): the daemon it started must stop by itself, not serve nobody for good.
    import psutil
    code = KILLED_BRIDGE.replace("HANG_S", str(HANG_S))
    env = {**os.environ, "PYTHONPATH": os.path.join(ROOT, "bridge")}
    bridge_proc = subprocess.Popen([sys.executable, "-c", code, ROOT, DOUBLET, flexsim_bin], cwd=ROOT, env=env,
                                   stdout=subprocess.PIPE, text=True)
    try:
        serve = psutil.Process(int(bridge_proc.stdout.readline()))
        assert "serve" in serve.cmdline()
        bridge_proc.kill()
        bridge_proc.wait(timeout=HANG_S)
        deadline = time.monotonic() + HANG_S
        while alive(serve):
            assert time.monotonic() < deadline, f"flexsim serve {serve.pid} outlived the bridge that started it"
            time.sleep(0.02)
    finally:
        if bridge_proc.poll() is None:
            bridge_proc.kill()
        bridge_proc.stdout.close()
