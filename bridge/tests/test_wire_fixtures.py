"""The bridge's codec against the golden fixtures tests/fixtures/wire/NAME.{bin,json}, which
tests/it/wire.rs checks the Rust codec reproduces byte for byte: both sides agree on every kind."""

import json
import os

import pytest

from conftest import ROOT
from flexbridge import wire

FIXTURES = os.path.join(ROOT, "tests", "fixtures", "wire")
NAMES = ["hello", "step", "equilibrium", "close", "welcome", "step_reply", "closed", "error"]
LEVEL_NAMES = {v: k for k, v in wire.LEVELS.items()}


def fixture(name):
    with open(os.path.join(FIXTURES, name + ".bin"), "rb") as f:
        data = f.read()
    with open(os.path.join(FIXTURES, name + ".json")) as f:
        d = json.load(f)
    assert d["magic"] == wire.MAGIC and d["version"] == wire.VERSION
    ((kind, fields),) = d["body"].items()
    return data, kind, fields


def state(fields):
    return wire.FlightState(**fields)


def encode(kind, f):
    """The fixture's message as the bridge's encoders write it."""
    if kind == "Hello":
        return wire.hello(f["nonce"], f["conf"], LEVEL_NAMES[f["level"]], f["damping"],
                          f["initial"] == 1, state(f["state"]), f["control"] == 1)
    if kind == "Step":
        return wire.step(f["token"], f["seq"], state(f["state"]))
    if kind == "Equilibrium":
        return wire.equilibrium(f["token"], f["seq"], state(f["state"]))
    if kind == "Close":
        return wire.close(f["token"])
    if kind == "Welcome":
        return wire.welcome(f["nonce"], f["token"], f["n_modes"], f["idle_timeout_s"])
    if kind == "StepReply":
        return wire.step_reply(f["token"], f["seq"], f["loads"], f["loads_next"], f["eta"], f["eta_dot"],
                               f["commands"])
    if kind == "Closed":
        return wire.closed(f["token"])
    if kind == "Error":
        return wire.error(f["token"], f["seq"], f["code"], f["message"])
    raise AssertionError(kind)


def expected(kind, f):
    """The fixture's message as the bridge's decoder returns it."""
    if kind == "Hello":
        return wire.Hello(f["nonce"], f["conf"], f["level"], f["damping"], f["initial"], state(f["state"]),
                          f["control"])
    if kind in ("Step", "Equilibrium"):
        return getattr(wire, kind)(f["token"], f["seq"], state(f["state"]))
    if kind == "Close":
        return wire.Close(f["token"])
    if kind == "Welcome":
        return wire.Welcome(f["nonce"], f["token"], f["n_modes"], f["idle_timeout_s"])
    if kind == "StepReply":
        return wire.StepReply(f["token"], f["seq"], f["loads"], f["loads_next"], f["eta"], f["eta_dot"],
                              f["commands"])
    if kind == "Closed":
        return wire.Closed(f["token"])
    return wire.Error(f["token"], f["seq"], f["code"], f["message"])


def bits(msg):
    """Every float as its bytes, so that -0.0 and 0.0 differ as they do on the wire."""
    import struct
    from dataclasses import astuple

    def walk(v):
        if isinstance(v, float):
            return struct.pack("<d", v)
        if isinstance(v, (list, tuple)):
            return tuple(walk(x) for x in v)
        return v
    return walk(astuple(msg))


@pytest.mark.parametrize("name", NAMES)
def test_the_bridge_encodes_the_fixture_byte_for_byte(name):
    data, kind, fields = fixture(name)
    assert encode(kind, fields) == data


@pytest.mark.parametrize("name", NAMES)
def test_the_bridge_decodes_the_fixture_exactly(name):
    data, kind, fields = fixture(name)
    msg = wire.decode(data)
    assert type(msg).__name__ == kind
    assert bits(msg) == bits(expected(kind, fields))


def test_every_kind_has_a_fixture_with_its_kind_number():
    for kind, name in enumerate(NAMES):
        data, _, _ = fixture(name)
        assert int.from_bytes(data[6:10], "little") == kind


def test_decode_reply_refuses_requests_and_every_cut_fixture_is_an_error():
    for name in NAMES:
        data, kind, _ = fixture(name)
        if kind in ("Hello", "Step", "Equilibrium", "Close"):
            with pytest.raises(wire.WireError, match="request"):
                wire.decode_reply(data)
        for n in range(len(data)):
            with pytest.raises(wire.WireError):
                wire.decode(data[:n])
        with pytest.raises(wire.WireError, match="trailing"):
            wire.decode(data + b"\0")


def flat_bits(values):
    """A flat tuple with every float as its bytes (-0.0 is not 0.0)."""
    import struct
    return tuple(struct.pack("<d", v) if isinstance(v, float) else v for v in values)


def test_the_fast_step_reply_read_equals_the_general_decode():
    data, _, f = fixture("step_reply")
    reader = wire.StepReplyReader(len(f["eta"]), len(f["commands"]))
    flat = reader.read(data, len(data), f["token"], f["seq"])
    assert flat is not None
    assert flat_bits(flat) == flat_bits(wire.step_reply_tuple(wire.decode_reply(data)))
    # As the client reads it: the datagram at the start of a larger buffer, its length given.
    buffer = bytearray(wire.MAX_DATAGRAM)
    buffer[:len(data)] = data
    assert flat_bits(reader.read(buffer, len(data), f["token"], f["seq"])) == flat_bits(flat)


def test_the_fast_read_takes_nothing_but_the_expected_step_reply():
    """Everything else goes the general way (decode_reply, then the client's accept), so the
    fast path never accepts what the general one would drop or refuse."""
    data, _, f = fixture("step_reply")
    n, token, seq, nc = len(f["eta"]), f["token"], f["seq"], len(f["commands"])
    reader = wire.StepReplyReader(n, nc)
    assert reader.read(data, len(data), token, seq + 1) is None  # a reply to another Step
    assert reader.read(data, len(data), token + 1, seq) is None  # another session's
    assert wire.StepReplyReader(n - 1, nc).read(data, len(data), token, seq) is None
    assert wire.StepReplyReader(n).read(data, len(data), token, seq) is None  # a session without a law
    for cut in range(len(data)):
        assert reader.read(data[:cut], cut, token, seq) is None
    assert reader.read(data + b"\0", len(data) + 1, token, seq) is None
    for i, field in [(0, "magic"), (4, "version"), (6, "kind")]:
        changed = bytearray(data)
        changed[i] ^= 1
        assert reader.read(changed, len(changed), token, seq) is None, field
    # StepReplies of the same length whose counts differ (eta and eta_dot 9 + 7 instead of 8 + 8;
    # 9 eta_dots and 7 commands instead of 8 + 8).
    f9 = dict(f, eta=f["eta"] + [0.5], eta_dot=f["eta_dot"][:-1])
    odd = wire.step_reply(token, seq, f9["loads"], f9["loads_next"], f9["eta"], f9["eta_dot"], f["commands"])
    assert len(odd) == len(data) and reader.read(odd, len(odd), token, seq) is None
    odd = wire.step_reply(token, seq, f["loads"], f["loads_next"], f["eta"], f["eta_dot"] + [0.5],
                          f["commands"][:-1])
    assert len(odd) == len(data) and reader.read(odd, len(odd), token, seq) is None
    for name in NAMES:
        other, kind, fields = fixture(name)
        if kind != "StepReply":
            assert reader.read(other, len(other), fields.get("token", 0), fields.get("seq", 0)) is None, name


def test_the_step_datagram_struct_is_the_step_layout():
    """What the bridge packs per frame in one call is the fixture's Step, byte for byte."""
    data, _, f = fixture("step")
    sent = wire.step_state(data)
    assert flat_bits(sent) == flat_bits(struct_values(wire.decode(data).state))
    assert wire.STEP_DATAGRAM.pack(wire.MAGIC, wire.VERSION, wire.STEP, f["token"], f["seq"], *sent) == data


def struct_values(s):
    """A FlightState's values in wire order."""
    return (s.v_m_s, s.rho_kg_m3, s.alpha_rad, s.beta_rad, s.p_rad_s, s.q_rad_s, s.r_rad_s,
            s.alpha_dot_rad_s, s.beta_dot_rad_s, *s.surfaces_rad, s.dt_s)
