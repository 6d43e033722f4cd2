"""The bridge's codec against the golden fixtures tests/fixtures/wire/NAME.{bin,json}, which
tests/wire.rs checks the Rust codec reproduces byte for byte: both sides agree on every kind."""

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
                          f["initial"] == 1, state(f["state"]))
    if kind == "Step":
        return wire.step(f["token"], f["seq"], state(f["state"]))
    if kind == "Equilibrium":
        return wire.equilibrium(f["token"], f["seq"], state(f["state"]))
    if kind == "Close":
        return wire.close(f["token"])
    if kind == "Welcome":
        return wire.welcome(f["nonce"], f["token"], f["n_modes"], f["idle_timeout_s"])
    if kind == "StepReply":
        return wire.step_reply(f["token"], f["seq"], f["loads"], f["eta"], f["eta_dot"])
    if kind == "Closed":
        return wire.closed(f["token"])
    if kind == "Error":
        return wire.error(f["token"], f["seq"], f["code"], f["message"])
    raise AssertionError(kind)


def expected(kind, f):
    """The fixture's message as the bridge's decoder returns it."""
    if kind == "Hello":
        return wire.Hello(f["nonce"], f["conf"], f["level"], f["damping"], f["initial"], state(f["state"]))
    if kind in ("Step", "Equilibrium"):
        return getattr(wire, kind)(f["token"], f["seq"], state(f["state"]))
    if kind == "Close":
        return wire.Close(f["token"])
    if kind == "Welcome":
        return wire.Welcome(f["nonce"], f["token"], f["n_modes"], f["idle_timeout_s"])
    if kind == "StepReply":
        return wire.StepReply(f["token"], f["seq"], f["loads"], f["eta"], f["eta_dot"])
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
