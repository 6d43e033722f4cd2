"""The bridge's codec and client against the real daemon."""

import socket

import pytest

from flexbridge import wire
from flexbridge.client import Client, DaemonError


def cruise(**changes):
    s = dict(v_m_s=224.6, rho_kg_m3=0.41271, alpha_rad=0.00828, beta_rad=0.0, p_rad_s=0.0,
             q_rad_s=0.0, r_rad_s=0.0, alpha_dot_rad_s=0.0, beta_dot_rad_s=0.0,
             surfaces_rad=[0.0229, 0.0229, 0, 0, 0, 0, 0, 0], dt_s=1 / 120)
    s.update(changes)
    return wire.FlightState(**s)


def test_a_step_has_the_documented_layout():
    b = wire.step(5, 7, cruise())
    assert len(b) == 4 + 2 + 4 + 8 + 8 + 18 * 8
    assert b[:4] == b"FLXS" and b[4:6] == b"\x01\x00" and b[6:10] == b"\x01\x00\x00\x00"


def test_a_session_steps_exactly_once(daemon):
    c = Client("127.0.0.1", daemon)
    welcome = c.open("conf1", "dynamic", [], True, cruise())
    assert welcome.n_modes == 8 and welcome.token != 0
    first = c.step(0, cruise())
    again = c.step(0, cruise())  # a resend: the cached reply, nothing advanced
    assert first == again
    assert abs(first.loads[0]) > 0 and len(first.eta) == 8
    with pytest.raises(DaemonError, match="error 6"):
        c.step(5, cruise())
    c.close()


def test_the_equilibrium_reply_is_the_static_solution(daemon):
    c = Client("127.0.0.1", daemon)
    c.open("conf1", "dynamic", [], False, cruise())
    eq = c.equilibrium(cruise())
    # At equilibrium, stepping does not move the modes (eta_dot = 0).
    step = c.step(0, cruise())
    assert step.eta == pytest.approx(eq.eta, abs=1e-12)
    assert all(v == 0 for v in step.eta_dot)
    c.close()


def test_errors_name_the_problem(daemon):
    c = Client("127.0.0.1", daemon)
    with pytest.raises(DaemonError, match="conf7"):
        c.open("conf7", "dynamic", [], False, cruise())
    c.open("conf2", "dynamic", [], False, cruise())
    with pytest.raises(DaemonError, match="error 5"):
        c.step(0, cruise(v_m_s=float("nan")))
    c.close()


def test_an_unreachable_daemon_is_a_clear_error():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    c = Client("127.0.0.1", port, resend_s=0.05, timeout_s=0.15)
    with pytest.raises(DaemonError, match="not reachable.*flexsim serve"):
        c.open("conf1", "dynamic", [], False, cruise())
