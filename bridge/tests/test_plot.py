"""`python -m flexbridge plot` on CSVs flown by the built binary (`flexsim fly --out`), its errors,
and the lockstep run's progress bar (silent off a terminal, drawn on one).
"""

import io
import json
import os
import re
import struct
import subprocess
import sys

import pandas as pd
import pytest

from conftest import HANG_S, ROOT
from flexbridge import plot
from flexbridge.__main__ import main
from flexbridge.fdm import script_end_s
from flexbridge.progress import Progress

LEVELS = ["rigid", "quasi-static", "dynamic"]
SCRIPT = "scripts/conf3_elevator_doublet.xml"  # conf3: nine modes, the most panels
ENV = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "bridge"))


@pytest.fixture(scope="module")
def flown(flexsim_bin, tmp_path_factory):
    """The conf3 doublet at the three levels: {level: (csv path, the fly's stderr)}."""
    d = tmp_path_factory.mktemp("fly")
    runs = {}
    for level in LEVELS:
        out = d / f"conf3_elevator_doublet-{level}.csv"
        p = subprocess.run([flexsim_bin, "fly", SCRIPT, "--level", level, "--out", str(out)],
                           cwd=ROOT, capture_output=True, text=True, timeout=HANG_S)
        assert p.returncode == 0, p.stderr
        runs[level] = (str(out), p.stderr)
    return runs


def bridge(*args, timeout=HANG_S):
    return subprocess.run([sys.executable, "-m", "flexbridge", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


UNIT = re.compile(r"\(.+\)$")


def test_the_figure_has_a_panel_per_state_and_per_mode(flown):
    runs = [plot.read_run(flown[level][0], level) for level in LEVELS]
    assert [r.n_modes for r in runs] == [9, 9, 9]
    assert [r.flexible for r in runs] == [False, True, True]
    fig = plot.build_figure(runs, title="conf3 doublet")
    axes = fig.axes
    assert len(axes) == len(plot.STATES) + 9
    for ax in axes:
        assert UNIT.search(ax.get_ylabel()), f"no unit in {ax.get_ylabel()!r}"
    states, modes = axes[:len(plot.STATES)], axes[len(plot.STATES):]
    assert [ax.get_ylabel() for ax in states] == [s[1] for s in plot.STATES]
    assert [ax.get_ylabel() for ax in modes] == [f"η{i} (–)" for i in range(1, 10)]
    assert states[-1].get_xlabel() == modes[-1].get_xlabel() == "time (s)"
    # One time axis for all.
    assert all(ax.get_shared_x_axes().joined(ax, axes[0]) for ax in axes)
    assert axes[0].get_xlim() == pytest.approx((0.0, 20.0), abs=0.01)
    # Every run in the rigid-state panels; the rigid run (eta all zero) not in the modal ones.
    assert all([line.get_label() for line in ax.get_lines()] == LEVELS for ax in states)
    assert all([line.get_label() for line in ax.get_lines()] == LEVELS[1:] for ax in modes)
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == LEVELS
    assert legend.get_title().get_text() == "conf3 doublet"
    # The antisymmetric mode 2 does not move in a doublet: held at the minimum span, not noise.
    lo, hi = modes[1].get_ylim()
    assert hi - lo == pytest.approx(plot.ETA_MIN_SPAN)
    lo, hi = modes[0].get_ylim()
    assert hi - lo > 0.5  # mode 1 moves by about 1


def test_the_command_writes_a_png_of_the_expected_size(flown, tmp_path):
    out = tmp_path / "figs" / "conf3.png"
    p = bridge("plot", "--out", str(out), "--title", "conf3: elevator doublet",
               *(flown[level][0] for level in LEVELS))
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout) == {"figure": str(out), "runs": 3, "axes": 14, "flexible_modes": 9}
    width, height = png_size(out)
    assert 1400 <= width <= 2000 and 1600 <= height <= 2200
    assert out.stat().st_size > 50_000  # drawn, not blank


def test_any_number_of_csvs_and_a_run_without_modes(flown, tmp_path, capsys):
    # One CSV: labelled by its file name.
    fig = plot.build_figure([plot.read_run(flown["dynamic"][0])])
    assert len(fig.axes) == 14
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["conf3_elevator_doublet-dynamic"]
    assert fig.legends[0].get_title().get_text() == "conf3_elevator_doublet (9 flexible modes)"
    # JSBSim alone (no daemon) writes no eta columns: the rigid states only.
    alone = tmp_path / "alone.csv"
    p = bridge("run", SCRIPT, "--duration", "0.9", "--out", str(alone))  # before the doublet
    assert p.returncode == 0, p.stderr
    runs = [plot.read_run(str(alone), "JSBSim alone"), plot.read_run(flown["rigid"][0], "rigid")]
    assert runs[0].n_modes == 0 and not runs[0].flexible
    fig = plot.build_figure(runs)
    assert len(fig.axes) == len(plot.STATES)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["JSBSim alone", "rigid"]
    # A flat rigid state (trimmed cruise) is not autoscaled to rounding noise either.
    assert abs(runs[0].states["q_rad_s"]).max() < 1e-6
    lo, hi = plot.build_figure(runs[:1]).axes[1].get_ylim()
    assert hi - lo == pytest.approx(0.1)
    # Four CSVs with their own labels.
    csvs = [flown[level][0] for level in LEVELS] + [str(alone)]
    assert main(["plot", "--out", str(tmp_path / "four.png"), "--labels", "r,q,d,alone", *csvs]) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 4
    assert png_size(tmp_path / "four.png") == (1600, 1800)


def test_a_lateral_manoeuvre_adds_the_lateral_panels(flexsim_bin, flown, tmp_path):
    out = tmp_path / "rudder.csv"
    p = subprocess.run([flexsim_bin, "fly", "scripts/conf3_rudder_doublet.xml", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=HANG_S)
    assert p.returncode == 0, p.stderr
    rudder, doublet = plot.read_run(str(out), "rudder"), plot.read_run(flown["dynamic"][0], "doublet")
    lateral = [s[1] for s in plot.LATERAL_STATES]
    fig = plot.build_figure([rudder])
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels[:len(plot.STATES) + len(lateral)] == [s[1] for s in plot.STATES] + lateral
    assert len(fig.axes) == len(plot.STATES) + len(lateral) + 9
    # Beside a symmetric run, whose lateral states sit at rounding, every run is drawn in them.
    fig = plot.build_figure([doublet, rudder])
    beta = fig.axes[len(plot.STATES)]
    assert beta.get_ylabel() == lateral[0] and [ln.get_label() for ln in beta.get_lines()] == ["doublet", "rudder"]
    # The doublet alone moves none: the longitudinal panels only.
    assert len(plot.build_figure([doublet]).axes) == len(plot.STATES) + 9
    # A CSV written before ny: the lateral panels it has.
    old = tmp_path / "old.csv"
    frame = pd.read_csv(out).drop(columns=["ny_g"])
    frame.to_csv(old, index=False)
    labels = [ax.get_ylabel() for ax in plot.build_figure([plot.read_run(str(old))]).axes]
    assert "load factor n_y (g)" not in labels and lateral[0] in labels


def test_a_missing_file_is_a_clear_error_not_a_traceback(tmp_path):
    missing = str(tmp_path / "nope.csv")
    p = bridge("plot", "--out", str(tmp_path / "f.png"), missing)
    assert p.returncode == 1 and p.stdout == ""
    assert p.stderr.startswith(f"flexbridge: error: {missing}: no such file"), p.stderr
    assert "Traceback" not in p.stderr


def test_bad_csvs_are_clear_errors(flown, tmp_path, capsys):
    out = str(tmp_path / "f.png")

    def error(*args):
        assert main(["plot", "--out", out, *args]) == 1
        captured = capsys.readouterr()
        assert captured.out == "" and captured.err.startswith("flexbridge: error: "), captured
        return captured.err

    # A CSV without nz_g: the message names the file and the column.
    with open(flown["dynamic"][0]) as f:
        lines = f.read().splitlines()
    k = lines[0].split(",").index("nz_g")
    cut = tmp_path / "no_nz.csv"
    cut.write_text("\n".join(",".join(v for i, v in enumerate(line.split(",")) if i != k)
                             for line in lines[:50]) + "\n")
    message = error(str(cut))
    assert str(cut) in message and "'nz_g'" in message
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    message = error(str(empty))
    assert str(empty) in message and "empty" in message
    only_header = tmp_path / "header.csv"
    only_header.write_text(lines[0] + "\n")
    message = error(str(only_header))
    assert str(only_header) in message and "no rows" in message
    garbled = tmp_path / "garbled.csv"
    fields = lines[1].split(",")
    fields[2] = "abc"  # alpha_rad
    garbled.write_text(lines[0] + "\n" + ",".join(fields) + "\n")
    message = error(str(garbled))
    assert "line 2" in message and "'alpha_rad'" in message and "'abc'" in message
    message = error("--labels", "a,b", flown["dynamic"][0])
    assert "2 labels in --labels but 1 CSV(s)" in message
    assert not os.path.exists(out)


def test_no_progress_bar_off_a_terminal(flown, tmp_path):
    # flexsim fly with its stderr piped (the fixture) and the bridge alone: not a character of it.
    for _, stderr in flown.values():
        assert "\r" not in stderr and "frames/s" not in stderr and "%" not in stderr
    p = bridge("run", SCRIPT, "--duration", "1", "--out", str(tmp_path / "a.csv"))
    assert p.returncode == 0 and p.stderr == ""
    assert Progress.for_stderr(20.0) is None  # pytest captures stderr: not a terminal


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_the_progress_bar_renders_when_drawn(monkeypatch):
    clock, stream = FakeClock(), io.StringIO()
    bar = Progress(20.0, stream, delay_s=0.5, interval_s=0.25, width=80, clock=clock)
    bar.update(16, 0.13)
    assert stream.getvalue() == ""  # within the delay: nothing yet
    clock.now += 1.0
    bar.update(1200, 10.0)
    text = stream.getvalue()
    assert text.startswith("\r[") and "\n" not in text
    assert " 50%  t = 10.0 / 20.0 s  1200 frames/s" in text
    full, empty = re.match(r"\r\[(#*)(\.*)\]", text).groups()
    assert len(full) == len(empty) > 10  # half the bar
    assert len(text) - 1 < 80  # never wraps
    clock.now += 0.1
    bar.update(1300, 10.8)
    assert stream.getvalue() == text  # at most every interval_s
    clock.now += 1.0
    bar.finish(2401, 20.0)
    final = stream.getvalue()[len(text):]
    assert final.startswith("\r[" + "#" * 10) and "100%  t = 20.0 / 20.0 s" in final
    assert final.endswith("\n") and final.count("\n") == 1
    bar.finish()
    assert stream.getvalue().count("\n") == 1  # finished once

    # A run shorter than the delay prints nothing at all, not even the newline.
    quiet = io.StringIO()
    short = Progress(20.0, quiet, clock=clock)
    short.update(100, 1.0)
    short.finish(200, 2.0)
    assert quiet.getvalue() == ""

    # No end time (an aircraft flown without --duration): time and rate, no percentage.
    open_ended = io.StringIO()
    bar = Progress(None, open_ended, delay_s=0.0, clock=clock)
    clock.now += 2.0
    bar.update(4800, 40.0)
    assert open_ended.getvalue() == "\rt = 40.0 s  2400 frames/s"

    # A narrow terminal: the bar shrinks, the line still fits.
    narrow = io.StringIO()
    bar = Progress(60.0, narrow, delay_s=0.0, width=50, clock=clock)
    bar.update(10, 30.0)
    assert len(narrow.getvalue()) - 1 < 50 and "50%" in narrow.getvalue()

    monkeypatch.setattr(sys, "stderr", FakeTerminal())
    assert isinstance(Progress.for_stderr(20.0), Progress)


def test_the_end_time_comes_from_the_script():
    assert script_end_s(ROOT, SCRIPT) == 20.0
    assert script_end_s(ROOT, os.path.join(ROOT, "scripts", "conf1_turbulence.xml")) == 60.0
    assert script_end_s(ROOT, "scripts/no_such_script.xml") is None
