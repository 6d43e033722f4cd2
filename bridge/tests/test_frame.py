"""The bridge's per-frame path in the real JSBSim against the general one it replaced: the Step
datagram packed in one call is wire.step's bytes, the CSV line is csv.writer's, and the loads go
into JSBSim all or none, exactly as before."""

import csv
import io
import math
import os

import pytest

from conftest import ROOT
from flexbridge import wire
from flexbridge.aircraft import Aircraft
from flexbridge.errors import BridgeError
from flexbridge.fdm import load_fdm
from flexbridge.lockstep import NO_REPLY
from flexbridge.record import row_text
from flexbridge.trim import trim_jsbsim
from flexbridge.conversions import FT_M, G0_FT_S2, LBF_N

DOUBLET = os.path.join("scripts", "conf1_elevator_doublet.xml")


@pytest.fixture()
def plane():
    fdm = load_fdm(ROOT, DOUBLET, None)
    p = Aircraft(fdm)
    trim_jsbsim(fdm, p, None, fdm.get_ic().trim_requested())
    return p


def golden_reply():
    with open(os.path.join(ROOT, "tests", "fixtures", "wire", "step_reply.bin"), "rb") as f:
        return wire.step_reply_tuple(wire.decode_reply(f.read()))


def test_the_step_datagram_is_wire_step_byte_for_byte(plane):
    tokens = [1, 0x1234_5678_9ABC_DEF0, (1 << 64) - 1]
    for k in range(600):  # through the doublet's first step, every state field moving
        token, seq = tokens[k % 3], [k, (1 << 63) - 1][k % 2]
        assert plane.step_datagram(token, seq) == wire.step(token, seq, plane.flight_state()), k
        if k % 7 == 0:
            plane.set_loads([1000.0 * math.sin(k), -20.0, 3e3, -4e4, 5.0])
        plane.fdm.run()


def old_row(plane, state, reply):
    """The CSV row as the bridge built it before its fast path (state: a FlightState, reply: a
    StepReply)."""
    g = lambda n: n.get_double_value()
    return ([g(plane.time), state.v_m_s, state.alpha_rad, state.beta_rad, g(plane.p),
             g(plane.q), g(plane.r), g(plane.phi), g(plane.theta), g(plane.psi),
             g(plane.h) * FT_M, -g(plane.fz) / (g(plane.mass) * G0_FT_S2),
             g(plane.fy) / (g(plane.mass) * G0_FT_S2)] + list(state.surfaces_rad)
            + [g(plane.throttle)]
            + list(reply.eta) + list(reply.eta_dot) + list(reply.loads))


def written_by_csv(row):
    out = io.StringIO(newline="")
    csv.writer(out).writerow(row)
    return out.getvalue()


def test_the_csv_line_is_what_csv_writer_wrote(plane):
    reply = golden_reply()  # -0.0, 1e-09, -1e-12, -3000000.0: every repr form
    for k in range(300):
        sent = plane.step_datagram(7, k)
        state = wire.FlightState.unpack(wire.step_state(sent))
        for flat in (reply, NO_REPLY):
            general = wire.step_reply_from_tuple(flat)
            assert wire.step_reply_tuple(general) == flat
            line = row_text(wire.step_state(sent), plane.row_reads(), flat)
            assert line == written_by_csv(old_row(plane, state, general))
        plane.fdm.run()


def test_loads_go_in_all_or_none(plane):
    lift = plane.loads[0][0]
    plane.set_loads([1.0, 2.0, 3.0, 4.0, 5.0])
    before = [n.get_double_value() for n, _ in plane.loads]
    for bad, name in [([1.0, 2.0, 3.0, math.inf, 5.0], "dM = inf"), ([math.nan, 0, 0, 0, 0], "dL = nan"),
                      ([0.0, 0.0, 0.0, 0.0, -math.inf], "dN = -inf"), ([math.inf, -math.inf, 0, 0, 0], "dL = inf")]:
        with pytest.raises(BridgeError, match=f"non-finite load {name}; it is not passed to JSBSim"):
            plane.set_loads(bad)
        assert [n.get_double_value() for n, _ in plane.loads] == before
    # Finite loads whose sum overflows are loads like any other.
    plane.set_loads([1e308, 1e308, 0.0, 0.0, 0.0])
    assert lift.get_double_value() == pytest.approx(1e308 / LBF_N)
