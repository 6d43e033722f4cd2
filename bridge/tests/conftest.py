"""Shared fixtures: the repository root, the built flexsim binary, a running daemon."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "bridge"))
FLEXSIM = os.environ.get("FLEXSIM_BIN", os.path.join(ROOT, "target", "release", "flexsim"))
# `flexsim fly` starts the bridge with the interpreter running these tests (it has jsbsim), as
# the tests that start `python -m flexbridge` themselves do: a worktree without its own .venv
# (the default `flexsim fly` looks for) then tests the same way.
os.environ.setdefault("FLEXSIM_PYTHON", sys.executable)
# How long a child process (a run, a fly, a daemon stopping) may take before the test calls it
# hung: a guard against waiting for ever, never a measurement. A busy machine is slow, not wrong.
HANG_S = 600


@pytest.fixture(scope="session")
def flexsim_bin():
    if not os.path.exists(FLEXSIM):
        pytest.fail(f"{FLEXSIM} is missing: build it with `cargo build --release` (make test does)")
    return FLEXSIM


def start_serve(flexsim_bin, *args):
    """`flexsim serve ARGS` on a free loopback port: (the process, its port)."""
    proc = subprocess.Popen([flexsim_bin, "serve", "--bind", "127.0.0.1:0", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    if "listening on" not in line:
        proc.kill()
        pytest.fail(f"flexsim serve did not start: {line!r}")
    return proc, int(line.rsplit(":", 1)[1])


@pytest.fixture()
def daemon(flexsim_bin):
    """A `flexsim serve` on a free loopback port; yields the port."""
    proc, port = start_serve(flexsim_bin)
    yield port
    proc.terminate()
    proc.wait(timeout=HANG_S)
