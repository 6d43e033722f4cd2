"""The bridge's codec and client against the real daemon, under every idle strategy (how the
client waits changes its CPU and latency, never what it sends, accepts or refuses)."""

import dataclasses
import math
import socket
import threading

import pytest

from flexbridge import wire
from flexbridge.client import IDLES, Client, ClientOptions, DaemonError

# spin-then-block twice: with a budget no reply beats (it then blocks) and one every reply does.
STRATEGIES = [("block", 0.0), ("spin", 0.0), ("spin-then-block", 0.0), ("spin-then-block", 1000.0)]


@pytest.fixture(params=STRATEGIES, ids=lambda s: f"{s[0]}-{s[1]:g}us")
def idle(request) -> ClientOptions:
    """The client options of one idle strategy, the other options their defaults."""
    name, spin_us = request.param
    return ClientOptions(idle=name, spin_us=spin_us)


def cruise(**changes):
    s = dict(v_m_s=224.6, rho_kg_m3=0.41271, alpha_rad=0.00828, beta_rad=0.0, p_rad_s=0.0,
             q_rad_s=0.0, r_rad_s=0.0, alpha_dot_rad_s=0.0, beta_dot_rad_s=0.0,
             surfaces_rad=[0.0229, 0.0229, 0, 0, 0, 0, 0, 0], dt_s=1 / 120)
    s.update(changes)
    return wire.FlightState(**s)


def test_a_step_has_the_documented_layout():
    b = wire.step(5, 7, cruise())
    assert len(b) == 4 + 2 + 4 + 8 + 8 + 18 * 8
    assert b[:4] == b"FLXS" and b[4:6] == b"\x03\x00" and b[6:10] == b"\x01\x00\x00\x00"


def test_a_session_steps_exactly_once(daemon, idle):
    c = Client("127.0.0.1", daemon, idle)
    welcome = c.open("conf1", "dynamic", [], True, cruise())
    assert welcome.n_modes == 8 and welcome.token != 0
    first = c.step(0, cruise())
    again = c.step(0, cruise())  # a resend: the cached reply, nothing advanced
    assert first == again
    assert abs(first.loads[0]) > 0 and len(first.eta) == 8
    with pytest.raises(DaemonError, match="error 6"):
        c.step(5, cruise())
    c.close()


def test_the_equilibrium_reply_is_the_static_solution(daemon, idle):
    c = Client("127.0.0.1", daemon, idle)
    c.open("conf1", "dynamic", [], False, cruise())
    eq = c.equilibrium(cruise())
    # At equilibrium, stepping does not move the modes (eta_dot = 0).
    step = c.step(0, cruise())
    assert step.eta == pytest.approx(eq.eta, abs=1e-12)
    assert all(v == 0 for v in step.eta_dot)
    c.close()


def test_errors_name_the_problem(daemon, idle):
    c = Client("127.0.0.1", daemon, idle)
    with pytest.raises(DaemonError, match="conf7"):
        c.open("conf7", "dynamic", [], False, cruise())
    c.open("conf2", "dynamic", [], False, cruise())
    with pytest.raises(DaemonError, match="error 5"):
        c.step(0, cruise(v_m_s=float("nan")))
    c.close()


def test_an_unreachable_daemon_is_a_clear_error(idle):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    c = Client("127.0.0.1", port, dataclasses.replace(idle, resend_s=0.05, timeout_s=0.15))
    with pytest.raises(DaemonError, match="not reachable.*flexsim serve"):
        c.open("conf1", "dynamic", [], False, cruise())


def drain(s):
    """How many datagrams wait on `s` (read and dropped)."""
    s.settimeout(0)
    n = 0
    while True:
        try:
            s.recv(2048)
        except BlockingIOError:
            return n
        n += 1


def test_a_silent_daemon_is_given_up_after_the_timeout(idle):
    """A bound port that never answers (no ICMP error): every strategy gives up, and says it
    was the timeout. (How many resends fit in the timeout is the machine's business; that the
    client resends is the next test's.)"""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        quick = dataclasses.replace(idle, resend_s=0.02, timeout_s=0.1)
        c = Client("127.0.0.1", s.getsockname()[1], quick)
        with pytest.raises(DaemonError, match=r"not reachable: no reply to the Hello in 0.1 s"):
            c.open("conf1", "dynamic", [], False, cruise())
        assert drain(s) >= 1
        with pytest.raises(DaemonError, match=r"no reply to Step 0 in 0.1 s"):
            c.step_datagram(0, wire.step(0, 0, cruise()))
        assert drain(s) >= 1
    finally:
        s.close()


class DeafDaemon:
    """Answers the Hello, then a Step only at its `copies`-th copy: the client must resend to get
    the reply. `received` counts the copies of each Step seq."""

    def __init__(self, copies: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.copies = copies
        self.received = {}
        self.running = True
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while self.running:
            try:
                data, addr = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            msg = wire.decode(data)
            if isinstance(msg, wire.Hello):
                self.sock.sendto(wire.welcome(msg.nonce, 7, 1, 60.0), addr)
            elif isinstance(msg, wire.Step):
                n = self.received[msg.seq] = self.received.get(msg.seq, 0) + 1
                if n >= self.copies:
                    self.sock.sendto(wire.step_reply(7, msg.seq, [1.0] * 5, [2.0] * 5, [0.5], [0.0]), addr)

    def stop(self) -> None:
        self.running = False
        self.thread.join()
        self.sock.close()


def test_a_lost_request_is_resent_and_the_waiting_work_done_once(idle):
    """A daemon that hears a Step only at its third copy: every strategy resends until it
    answers, and the work given to do while waiting is done once, not once a resend. The
    timeout is long, a guard only: the reply comes because the client resent, not in time."""
    deaf = DeafDaemon(copies=3)
    try:
        c = Client("127.0.0.1", deaf.port, dataclasses.replace(idle, resend_s=0.01, timeout_s=60))
        c.open("conf1", "dynamic", [], False, cruise())
        calls = []
        reply = c.step_datagram(0, wire.step(c.token, 0, cruise()), lambda: calls.append(0))
        assert calls == [0]
        assert reply[wire.REPLY_LOADS] == (1.0,) * 5 and reply[wire.REPLY_LOADS_NEXT] == (2.0,) * 5
        assert deaf.received[0] >= 3
        c.close()
    finally:
        deaf.stop()


def test_the_fast_step_reads_what_the_general_step_reads(daemon, idle):
    """step_datagram (one pack, one unpack) and step (dataclasses) agree on a live session,
    a repeated seq (the cached reply) and an Error."""
    c = Client("127.0.0.1", daemon, idle)
    c.open("conf1", "dynamic", [], True, cruise())
    flat = c.step_datagram(0, wire.step(c.token, 0, cruise()))
    general = c.step(0, cruise())  # a resend: the daemon's cached reply
    assert flat == wire.step_reply_tuple(general)
    assert (flat[wire.REPLY_TOKEN], flat[wire.REPLY_SEQ]) == (c.token, 0)
    assert flat[wire.REPLY_N_ETA] == c.n_modes == 8
    with pytest.raises(DaemonError, match="error 6"):
        c.step_datagram(5, wire.step(c.token, 5, cruise()))
    c.close()


@pytest.mark.parametrize("bad, message", [
    (dict(idle="busy"), "idle strategy 'busy': expected one of block, spin, spin-then-block"),
    (dict(spin_us=-1.0), "spin budget -1 us: give a finite time >= 0"),
    (dict(spin_us=math.nan), "spin budget nan us"),
    (dict(spin_us=math.inf), "spin budget inf us"),
    (dict(resend_s=0.0), "resend_s = 0.0 and timeout_s = 5.0 must be > 0"),
    (dict(timeout_s=-1.0), "resend_s = 0.1 and timeout_s = -1.0 must be > 0"),
])
def test_bad_client_options_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        ClientOptions(**bad)


def test_every_strategy_is_tested():
    assert {name for name, _ in STRATEGIES} == set(IDLES)
