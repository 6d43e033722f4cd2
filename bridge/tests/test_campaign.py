"""`flexsim campaign`: the CS-25 gust JSBSim flies against the rule frame by frame, the smoke
campaign's rows against its own histories and against `flexsim fly` of the same script, the same
numbers on one and two workers, resume, a failing case, Ctrl-C, and bad specs refused before any
case runs."""

import json
import math
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time

import jsbsim
import numpy as np
import pandas as pd
import pytest

from conftest import FLEXSIM, HANG_S, ROOT

sys.path.insert(0, os.path.join(ROOT, "bridge"))
from flexbridge.campaign import report  # noqa: E402
from flexbridge.campaign.case import signal_names  # noqa: E402
from flexbridge.campaign.pool import UDP_IDLE, LocalPool, cores  # noqa: E402

SMOKE = os.path.join(ROOT, "campaigns", "smoke.toml")
FT = 0.3048
# What a row holds beside the figures that depends on the machine, not on the case.
TIMING = ["wall_s"]


def campaign(flexsim_bin, *args, check=True):
    """`flexsim campaign ARGS`: the finished process (stdout and stderr as text)."""
    p = subprocess.run([flexsim_bin, "campaign", *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=HANG_S)
    if check and p.returncode != 0:
        pytest.fail(f"flexsim campaign {' '.join(args)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return p


def write_spec(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def finished_rows(out):
    """The case files a campaign folder holds so far."""
    return sorted((out / "cases").glob("*.json")) if (out / "cases").is_dir() else []


def figures(table):
    return table.drop(columns=[c for c in TIMING if c in table.columns]).reset_index(drop=True)


@pytest.fixture(scope="module")
def smoke(flexsim_bin, tmp_path_factory):
    """campaigns/smoke.toml flown on two workers: its folder."""
    out = tmp_path_factory.mktemp("smoke")
    campaign(flexsim_bin, SMOKE, "--out", str(out), "--workers", "2")
    return out


def rule_u_ds_eas(gradient_ft, altitude_ft, f_g):
    """CS 25.341(a)(5): U_ref 17.07 m/s EAS at sea level, 13.41 at 15,000 ft, 6.36 at 60,000 ft,
    linear between; U_ds = U_ref F_g (H / 350)^(1/6). Written here again, from the rule."""
    u_ref = np.interp(altitude_ft, [0.0, 15000.0, 60000.0], [17.07, 13.41, 6.36])
    return u_ref * f_g * (gradient_ft / 350.0) ** (1.0 / 6.0)


def test_the_gust_jsbsim_applies_is_the_rule_frame_by_frame(flexsim_bin, tmp_path):
    spec = write_spec(tmp_path, 'confs = ["conf1", "conf3"]\nlevels = ["rigid"]\n[gusts]\n'
                                'gradients_ft = [30, 120, 350]\ndirections = ["up", "down", "lateral"]\n'
                                'alleviation_factor = 0.8\nonset_s = 0.5\nafter_s = 1.5\n')
    out = tmp_path / "plan"
    campaign(flexsim_bin, spec, "--out", str(out), "--plan-only")
    cases = json.loads((out / "plan.json").read_text())["cases"]
    assert len(cases) == 2 * 3 * 3
    for case in cases:
        script = tmp_path / f"{case['id']}.xml"
        script.write_text(case["script_text"])
        fdm = jsbsim.FGFDMExec(ROOT)
        fdm.set_debug_level(0)
        assert fdm.load_script(str(script))
        fdm.run_ic()
        rho, rho_sl = fdm["atmosphere/rho-slugs_ft3"], fdm["atmosphere/rho-sl-slugs_ft3"]
        v = fdm["velocities/vt-fps"] * FT
        h_ft = 10000.0 / FT  # the paper's geopotential altitude, the standard atmosphere's pressure altitude
        u_ds = rule_u_ds_eas(case["gradient_ft"], h_ft, 0.8) * math.sqrt(rho_sl / rho)
        gradient_m = case["gradient_ft"] * FT
        axis = {"up": ("down", -1.0), "down": ("down", 1.0), "lateral": ("east", 1.0)}[case["direction"]]
        seen = 0
        while True:
            t = fdm["simulation/sim-time-sec"]  # the state this frame's forces are computed at
            if not fdm.run():
                break
            s = v * (t - case["onset_s"])
            u = u_ds / 2 * (1 - math.cos(math.pi * s / gradient_m)) if 0 <= s <= 2 * gradient_m else 0.0
            wind = {a: fdm[f"atmosphere/total-wind-{a}-fps"] * FT for a in ("north", "east", "down")}
            assert wind[axis[0]] == pytest.approx(axis[1] * u, abs=1e-6 * u_ds), (case["id"], t)
            assert all(abs(w) < 1e-12 for a, w in wind.items() if a != axis[0]), (case["id"], t, wind)
            seen += u > 0
        # Every frame of the gust flown: 2H / V of it.
        assert abs(seen - 2 * gradient_m / v * 120) <= 1.0, (case["id"], seen)


def test_every_figure_of_a_row_is_its_history_s_and_the_case_is_flexsim_fly_of_its_script(smoke, flexsim_bin, tmp_path):
    table = pd.read_parquet(smoke / "results.parquet")
    plan = json.loads((smoke / "plan.json").read_text())
    assert list(table["id"]) == [c["id"] for c in plan["cases"]]
    assert table["completed"].all() and (table["error"] == "").all()
    assert set(table["kind"]) == {"gust", "turbulence"}
    for row in table.itertuples():
        history = pd.read_parquet(smoke / "histories" / f"{row.id}.parquet")
        assert row.frames == len(history)
        start = int(np.searchsorted(history["time_s"].to_numpy(), row.onset_s - 1e-6))
        for name in signal_names():
            peak, rms = getattr(row, f"{name}_peak"), getattr(row, f"{name}_rms")
            if name not in history.columns:
                assert math.isnan(peak) and math.isnan(rms) and row.conf == "conf1" and name == "eta9"
                continue
            d = history[name].to_numpy()[start:] - history[name].to_numpy()[start]
            assert peak == d[np.argmax(np.abs(d))] and rms == pytest.approx(np.sqrt(np.mean(d * d)), rel=1e-12)
        if row.level == "rigid":
            assert row.eta1_peak == 0 and row.dL_N_peak == 0
        else:
            assert abs(row.eta1_peak) > 0 and abs(row.dL_N_peak) > 0
    gusts = table[table["kind"] == "gust"]
    # An up gust lifts while it blows (the rebound after it may go further down); the flexible
    # aircraft's peak exceeds the rigid one's at the long gradient (conf3 is the most flexible).
    for row in gusts.itertuples():
        h = pd.read_parquet(smoke / "histories" / f"{row.id}.parquet")
        during = h[(h["time_s"] >= row.onset_s) & (h["time_s"] <= row.onset_s + 2 * row.gradient_ft * FT / 224.6)]
        assert during["nz_g"].max() - during["nz_g"].iloc[0] > 0.5, row.id
    long = gusts[gusts["gradient_ft"] == 350].set_index(["conf", "level"])["nz_g_peak"].abs()
    assert long["conf3", "dynamic"] > long["conf3", "rigid"]
    # One case flown by `flexsim fly` from its script: the same history, every column, every frame.
    case = next(c for c in plan["cases"] if c["kind"] == "gust" and c["level"] == "dynamic")
    script = tmp_path / "case.xml"
    script.write_text(case["script_text"])
    csv = tmp_path / "fly.csv"
    subprocess.run([flexsim_bin, "fly", str(script), "--level", "dynamic", "--out", str(csv)], cwd=ROOT,
                   check=True, capture_output=True, timeout=HANG_S)
    flown = pd.read_csv(csv)
    kept = pd.read_parquet(smoke / "histories" / f"{case['id']}.parquet")
    pd.testing.assert_frame_equal(flown, kept, check_exact=True)


def test_the_summary_and_the_figures_are_written(smoke):
    summary = (smoke / "summary.md").read_text()
    assert "## CS 25.341(a) discrete gusts" in summary and "DRF dynamic" in summary
    assert "## Turbulence" in summary and "| conf3 | dynamic |" in summary
    for png in ("gusts.png", "turbulence.png"):
        assert (smoke / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    result = json.loads((smoke / "campaign.json").read_text())
    assert (result["cases"], result["flown"], result["failed"]) == (16, 16, 0)
    assert result["frames"] == int(pd.read_parquet(smoke / "results.parquet")["frames"].sum())


def test_a_lateral_gust_is_read_by_ny(flexsim_bin, tmp_path):
    spec = write_spec(tmp_path, 'confs = ["conf3"]\nlevels = ["rigid", "dynamic"]\nhistories = true\n'
                                '[gusts]\ngradients_ft = [120]\ndirections = ["lateral"]\nafter_s = 1.0\n')
    out = tmp_path / "out"
    campaign(flexsim_bin, spec, "--out", str(out))
    table = pd.read_parquet(out / "results.parquet").set_index("level")
    for level, row in table.iterrows():
        history = pd.read_parquet(out / "histories" / f"{row['id']}.parquet")
        # A side gust moves the lateral load factor, hardly the normal one.
        assert abs(row["ny_g_peak"]) > 10 * abs(row["nz_g_peak"]) > 0, (level, row["ny_g_peak"], row["nz_g_peak"])
        assert history["ny_g"].abs().max() > 0.01, level
    summary = (out / "summary.md").read_text()
    drf = abs(table.loc["dynamic", "ny_g_peak"]) / abs(table.loc["rigid", "ny_g_peak"])
    assert "|Δny| rigid" in summary and "|Δnz| rigid" not in summary and f"{drf:.3f}" in summary, summary
    # The mode a side gust bends: conf3's first anti-symmetric one is eta2 (Table 9: S, A, A, ...),
    # which moves far more than the symmetric eta1.
    plan_modes = json.loads((out / "plan.json").read_text())["modes"]
    modes = plan_modes["conf3"]
    assert [m["symmetric"] for m in modes[:3]] == [True, False, False]
    # ... and the one the figure's lateral row draws; a vertical gust's is eta1.
    assert [report.bent_mode(plan_modes, "conf3", d) for d in ("lateral", "up")] == ["eta2", "eta1"]
    dynamic = table.loc["dynamic"]
    assert abs(dynamic["eta2_peak"]) > 3 * abs(dynamic["eta1_peak"]), (dynamic["eta2_peak"], dynamic["eta1_peak"])
    row = next(line for line in summary.splitlines() if line.startswith("| 120 |"))
    assert "|Δη2| dynamic" in summary and row.endswith(f"| {abs(dynamic['eta2_peak']):.4g} |"), (row, summary)


@pytest.mark.parametrize("on_cores, written_by", [(None, "campaign"), (1, "workers")])
def test_one_worker_gives_the_numbers_of_two(smoke, flexsim_bin, tmp_path, on_cores, written_by):
    # One worker with a core to spare leaves the case files to the campaign's process; held to
    # one core, it writes them itself. The same files either way.
    out = tmp_path / "one"
    first = sorted(os.sched_getaffinity(0))[:on_cores or None]
    if on_cores is None and len(first) < 2:
        pytest.skip("one core: a single worker has none to spare")
    p = subprocess.run([flexsim_bin, "campaign", SMOKE, "--out", str(out), "--workers", "1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=HANG_S,
                       preexec_fn=lambda: os.sched_setaffinity(0, first))
    assert p.returncode == 0, p.stderr
    assert json.loads((out / "campaign.json").read_text())["case_files_written_by"] == written_by
    pd.testing.assert_frame_equal(figures(pd.read_parquet(out / "results.parquet")),
                                  figures(pd.read_parquet(smoke / "results.parquet")), check_exact=True)


def test_resume_keeps_the_finished_cases_and_flies_the_rest(smoke, flexsim_bin, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(smoke, out)
    cases = sorted((out / "cases").iterdir())
    for gone in cases[::3]:
        gone.unlink()
    os.unlink(out / "results.parquet")
    refused = campaign(flexsim_bin, SMOKE, "--out", str(out), check=False)
    assert refused.returncode == 1 and "give --resume" in refused.stderr, refused.stderr
    p = campaign(flexsim_bin, SMOKE, "--out", str(out), "--resume")
    assert f"{len(cases) - len(cases[::3])} kept from before, {len(cases[::3])} to fly" in p.stderr, p.stderr
    pd.testing.assert_frame_equal(figures(pd.read_parquet(out / "results.parquet")),
                                  figures(pd.read_parquet(smoke / "results.parquet")), check_exact=True)


def test_a_case_that_fails_is_recorded_and_the_campaign_goes_on(flexsim_bin, tmp_path):
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    # A script JSBSim loads but cannot fly: an event writes a property that does not exist.
    bad = (open(os.path.join(ROOT, "scripts", "conf1_cruise.xml")).read()
           .replace("</run>", "<event name=\"bad\"><condition> simulation/sim-time-sec ge 0.1 </condition>"
                              "<set name=\"no/such-property\" value=\"1\"/></event></run>"))
    (scripts / "conf1_bad.xml").write_text(bad)
    spec = write_spec(tmp_path, f'confs = ["conf1"]\nlevels = ["dynamic"]\ndampings = ["stable", "flutter"]\n'
                                f'[scripts]\nfiles = ["{scripts}/{{conf}}_bad.xml", "scripts/{{conf}}_elevator_doublet.xml"]\n')
    out = tmp_path / "out"
    p = campaign(flexsim_bin, spec, "--out", str(out), "--workers", "2")
    table = pd.read_parquet(out / "results.parquet").set_index("id")
    assert len(table) == 4
    bad_ids = [i for i in table.index if "conf1_bad" in i]
    assert all("no/such-property" in table.loc[i, "error"] for i in bad_ids), table["error"]
    # conf1's flutter dampings diverge: the daemon refuses the frame, the run stops there, its
    # figures are those of the frames it flew.
    flutter = table.loc["conf1-dynamic-flutter-open-script-conf1_elevator_doublet"]
    assert not flutter["completed"] and flutter["error"], flutter
    assert flutter["frames"] == 2379 and math.isfinite(flutter["nz_g_peak"])
    stable = table.loc["conf1-dynamic-stable-open-script-conf1_elevator_doublet"]
    assert stable["completed"] and stable["frames"] == 2401
    assert "3 failed now" in p.stdout and "## Failed cases" in (out / "summary.md").read_text()


@pytest.mark.parametrize("transport", ["inprocess", "udp"])
def test_ctrl_c_stops_at_once_and_keeps_every_finished_case(flexsim_bin, tmp_path, transport):
    import psutil
    spec = write_spec(tmp_path, 'confs = ["conf1", "conf2", "conf3"]\nlevels = ["rigid", "dynamic"]\n'
                                '[gusts]\ngradients_ft = [30, 100, 200, 350]\ndirections = ["up", "lateral"]\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([flexsim_bin, "campaign", spec, "--out", str(out), "--workers", "2",
                             "--transport", transport], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + HANG_S
        while len(finished_rows(out)) < 3 and proc.poll() is None:
            assert time.monotonic() < deadline, "no case finished"
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=HANG_S)
    finally:
        if proc.poll() is None:  # the test failed: nothing of the campaign may outlive it
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, (proc.returncode, stdout, stderr)
    kept = finished_rows(out)
    assert 3 <= len(kept) < 48 and "--resume` runs the rest" in stderr, stderr
    assert f"{len(kept)} of 48 cases are kept" in stderr, stderr
    for f in kept:
        assert json.loads(f.read_text())["completed"]
    assert not list((out / "cases").glob("*.part")), "a row half written"
    # Nothing of the campaign lives on: no worker, no case's `flexsim serve`.
    time.sleep(0.5)
    left = [p.info for p in psutil.process_iter(["pid", "cmdline"])
            if p.info["cmdline"] and (str(out) in " ".join(p.info["cmdline"])
                                      or "flexsim-case-" in " ".join(p.info["cmdline"])
                                      or ("serve" in p.info["cmdline"] and p.ppid() == 1))]
    assert not left, left
    p = campaign(flexsim_bin, spec, "--out", str(out), "--resume")
    assert f"{len(kept)} kept from before, {48 - len(kept)} to fly" in p.stderr
    assert len(pd.read_parquet(out / "results.parquet")) == 48


@pytest.mark.parametrize("text, expected", [
    ('confs = ["conf1"]\nlevels = ["rigid"]\nseeds = [1]\n[gusts]\ngradients_ft = [30]\ndirections = ["up"]\n',
     "unknown field `seeds`"),
    ('confs = ["conf1"]\nlevels = []\n[gusts]\ngradients_ft = [30]\ndirections = ["up"]\n',
     "`levels` is empty, so the product of the factors has no case"),
    ('confs = ["conf1"]\nlevels = ["rigid"]\n[gusts]\ngradients_ft = [30, 400]\ndirections = ["up"]\n',
     "400 ft: CS 25.341(a) covers gradients from 30 to 350 ft"),
    ('confs = ["conf1"]\nlevels = ["rigid"]\n[scripts]\nfiles = ["scripts/{conf}_no_such.xml"]\n',
     "`scripts.files` \"scripts/{conf}_no_such.xml\" is"),
    ('confs = ["conf7"]\nlevels = ["rigid"]\n[gusts]\ngradients_ft = [30]\ndirections = ["up"]\n',
     "the configurations are conf1, conf2, conf3"),
    ('confs = ["conf1"]\nlevels = ["rigid"]\n[scripts]\nfiles = ["scripts/conf3_cruise.xml"]\n',
     "but that script flies conf3"),
])
def test_a_bad_spec_is_refused_by_entry_before_any_case_runs(flexsim_bin, tmp_path, text, expected):
    out = tmp_path / "out"
    p = campaign(flexsim_bin, write_spec(tmp_path, text), "--out", str(out), check=False)
    assert p.returncode == 1 and expected in p.stderr, p.stderr
    assert "spec.toml" in p.stderr
    assert not out.exists()


def test_a_dask_address_nobody_answers_at_is_refused_before_any_case_runs(flexsim_bin, tmp_path):
    import socket
    with socket.socket() as s:  # a port nobody listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        out = tmp_path / "out"
        p = campaign(flexsim_bin, SMOKE, "--out", str(out), "--dask", f"tcp://127.0.0.1:{port}", check=False)
    assert p.returncode == 1 and f"--dask tcp://127.0.0.1:{port}: nobody answers there" in p.stderr, p.stderr
    assert "drop --dask" in p.stderr and not out.exists()
    assert "not an address" in campaign(flexsim_bin, SMOKE, "--out", str(out), "--dask", "tcp://no-port",
                                        check=False).stderr


def _start(args, log):
    return subprocess.Popen(args, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def test_a_dask_cluster_flies_every_case_as_here_though_a_worker_dies(smoke, flexsim_bin, tmp_path):
    """A real scheduler and two workers on loopback (each its own process, no nanny to revive
    it); one is killed once the first case is back; every case is there, equal to the local run."""
    dask = os.path.join(os.path.dirname(sys.executable), "dask")
    scheduler_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    procs = [_start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(scheduler_file)], log)]
    try:
        deadline = time.monotonic() + HANG_S
        while not scheduler_file.exists():
            assert time.monotonic() < deadline and procs[0].poll() is None, (tmp_path / "dask.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)  # written, then filled
        address = json.loads(scheduler_file.read_text())["address"]
        workers = [_start([dask, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                           "--name", f"w{i}"], log) for i in range(2)]
        procs += workers
        from distributed import Client
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=HANG_S)
        out = tmp_path / "dask"
        run = subprocess.Popen([FLEXSIM, "campaign", SMOKE, "--out", str(out), "--dask", address], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while not finished_rows(out):
            assert time.monotonic() < deadline and run.poll() is None, run.communicate()
            time.sleep(0.01)
        workers[0].kill()
        killed_with = len(finished_rows(out))
        stdout, stderr = run.communicate(timeout=HANG_S)
        assert run.returncode == 0, (stdout, stderr)
        assert killed_with < 16, "the worker died after the campaign: nothing was tested"
        assert "the Dask scheduler at" in stderr and "2 workers" in stderr, stderr
        pd.testing.assert_frame_equal(figures(pd.read_parquet(out / "results.parquet")),
                                      figures(pd.read_parquet(smoke / "results.parquet")), check_exact=True)
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=HANG_S)
        log.close()


def test_the_turbulence_monte_carlo_agrees_with_the_linear_model_within_ten_percent(flexsim_bin, tmp_path):
    """campaigns/turbulence-mc.toml at the dynamic level (its rigid cases agree as well, README):
    16 seeds of 60 s for conf1 and conf3. The RMS of nz and eta1 over the seeds against the
    frequency-domain prediction for JSBSim's own spectrum (its standard error is 1.5-6 %);
    `flexsim campaign` prints both."""
    shipped = open(os.path.join(ROOT, "campaigns", "turbulence-mc.toml")).read()
    assert 'levels = ["rigid", "dynamic"]' in shipped
    spec = write_spec(tmp_path, shipped.replace('levels = ["rigid", "dynamic"]', 'levels = ["dynamic"]'))
    out = tmp_path / "mc"
    p = campaign(flexsim_bin, spec, "--out", str(out))
    from flexbridge.campaign.report import monte_carlo_rms
    table = pd.read_parquet(out / "results.parquet")
    theory = json.loads((out / "plan.json").read_text())["theory"]
    assert {(t["conf"], t["level"]) for t in theory} == {("conf1", "dynamic"), ("conf3", "dynamic")}
    for t in theory:
        runs = table[(table["conf"] == t["conf"]) & (table["level"] == t["level"])]
        assert len(runs) == 16 and runs["completed"].all() and (runs["frames"] == 7201).all()
        for name, key in (("nz_g", "nz_rms_g"), ("eta1", "eta1_rms")):
            measured, se = monte_carlo_rms(runs[f"{name}_rms"].to_numpy())
            assert abs(measured / t[key] - 1) < 0.10, (t["conf"], t["level"], name, measured, se, t[key])
            assert f"{t[key]:.4g}" in p.stdout and f"{measured:.4g} ± {se:.2g}" in p.stdout, p.stdout
    # Without `histories`, a turbulence case keeps what the exceedance curves draw: the vertical
    # response and the lateral one, its configuration's first anti-symmetric mode (eta2 in both).
    for conf, case_id in table.groupby("conf")["id"].first().items():
        kept = pd.read_parquet(out / "histories" / f"{case_id}.parquet")
        assert list(kept.columns) == ["time_s", "nz_g", "eta1", "ny_g", "eta2"], (conf, list(kept.columns))
        assert kept["ny_g"].abs().max() > 0 and kept["eta2"].abs().max() > 0, conf


def test_bench_campaign_flies_every_count_and_transport_afresh(flexsim_bin, tmp_path):
    spec = write_spec(tmp_path, 'confs = ["conf1"]\nlevels = ["dynamic"]\n[gusts]\ngradients_ft = [30, 350]\n'
                                'directions = ["up"]\nafter_s = 0.5\n')
    out = tmp_path / "bench"
    p = subprocess.run([flexsim_bin, "bench-campaign", spec, "--workers", "1,2", "--transports", "inprocess,udp",
                        "--repeat", "1", "--out", str(out), "--json"], cwd=ROOT, capture_output=True, text=True,
                       timeout=HANG_S)
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    assert report == json.loads((out / "bench.json").read_text())
    assert [(r["transport"], r["workers"]) for r in report["runs"]] == [
        ("inprocess", 1), ("inprocess", 2), ("udp", 1), ("udp", 2)]
    for r in report["runs"]:
        # Every case of every round flown: 2 gusts of 1.5 s at 120 Hz, 181 frames each; no speed asserted.
        assert (r["cases"], r["failed"], r["frames"], len(r["frames_per_s_rounds"])) == (2, 0, 362, 1)
        # No --idle given: the runner's choice for this machine; in-process has no ends that wait.
        assert r["idle"] == (UDP_IDLE if r["transport"] == "udp" else None), r
    refused = subprocess.run([flexsim_bin, "bench-campaign", spec, "--workers", "0,1"], cwd=ROOT,
                             capture_output=True, text=True, timeout=HANG_S)
    assert refused.returncode == 1 and "--workers has 0" in refused.stderr


def where_i_run(meet) -> tuple:
    """A pool task: this worker's pid, its cores and a child process's, once `meet` (a barrier
    of every worker) says that each worker has taken one."""
    meet.wait(timeout=HANG_S)
    child = subprocess.run([sys.executable, "-c", "import os; print(sorted(os.sched_getaffinity(0)))"],
                           capture_output=True, text=True, check=True)
    return os.getpid(), sorted(os.sched_getaffinity(0)), json.loads(child.stdout)


def test_a_pinned_pool_gives_each_worker_a_core_of_its_own_which_its_children_share():
    # A blocking UDP case's daemon is a child of its worker (`flexsim serve`): it shares the core.
    workers = min(2, cores())
    pool = LocalPool(workers)
    pool.pinned = True
    executor = pool._start()
    try:
        meet = multiprocessing.get_context("spawn").Manager().Barrier(workers)
        seen = [f.result(timeout=HANG_S) for f in [executor.submit(where_i_run, meet) for _ in range(workers)]]
    finally:
        executor.shutdown()
    assert len({pid for pid, _, _ in seen}) == workers, seen
    assert sorted(core for _, mine, _ in seen for core in mine) == sorted(os.sched_getaffinity(0))[:workers], seen
    assert all(len(mine) == 1 and child == mine for _, mine, child in seen), seen


def test_cases_are_flown_longest_first_and_only_the_order_changes():
    from flexbridge.campaign.run import frames_of, longest_first

    def script(end, dt="0.008333333333333333"):
        return f'<runscript name="x">\n  <use aircraft="conf1" initialize="cruise"/>\n  <run start="0" end="{end}" dt="{dt}">\n'

    assert frames_of(script(6)) == pytest.approx(720)
    assert frames_of(script(60, "0.01")) == pytest.approx(6000)
    assert frames_of(script(60, "0.01"), end_s=30.0) == pytest.approx(3000)
    assert frames_of("<runscript/>") == frames_of(script(6, "0")) == frames_of(script("six")) == 0
    plan = [{"id": i, "level": level, "script_text": script(end)}
            for i, (level, end) in enumerate([("rigid", 6), ("dynamic", 6), ("rigid", 60), ("quasi-static", 6),
                                              ("dynamic", 6), ("rigid", 6)])]
    order = longest_first(plan)
    assert [c["id"] for c in order] == [2, 1, 4, 3, 0, 5]  # ties keep the plan's order
    assert sorted(order, key=lambda c: c["id"]) == plan


@pytest.mark.parametrize("signum, raised", [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, SystemExit)])
def test_a_signal_during_a_case_s_write_waits_for_the_write(tmp_path, signum, raised):
    # A worker is stopped with SIGTERM, the campaign with Ctrl-C: either, arriving while a
    # case's files are written, reaches its handler once the row is whole, not half way.
    from flexbridge.campaign import results

    def stop(sig, frame):
        raise SystemExit(128 + sig)

    # The handlers a campaign and its workers have (a test run in the background may have been
    # started with SIGINT ignored, and then has no KeyboardInterrupt to raise).
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, stop),
                signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler)}
    real_write = results._write_file
    seen = []

    def write_then_signal(path, data):
        os.kill(os.getpid(), signum)
        real_write(path, data)
        seen.append(path)

    results._write_file = write_then_signal
    try:
        with pytest.raises(raised):
            results.write_case(str(tmp_path), {"id": "a", "frames": 3}, pd.DataFrame({"time_s": [0.0, 1.0]}))
    finally:
        results._write_file = real_write
        for signum_, handler in previous.items():
            signal.signal(signum_, handler)
    assert len(seen) == 2  # the history and the row, both written before the signal was taken
    assert json.loads((tmp_path / "cases" / "a.json").read_text()) == {"id": "a", "frames": 3}
    assert pd.read_parquet(tmp_path / "histories" / "a.parquet")["time_s"].tolist() == [0.0, 1.0]
    assert not list(tmp_path.rglob("*.part"))


def test_a_case_row_keeps_every_value_exactly_and_a_row_cut_short_is_not_finished(tmp_path):
    from flexbridge.campaign import results
    rows = [{"id": "a", "case_hash": "h1", "seed": None, "frames": 721, "completed": True, "error": "",
             "nz_g_peak": 0.1 + 0.2, "eta9_peak": math.nan, "q_rad_s_peak": -math.inf, "tiny": 5e-324},
            {"id": "b", "case_hash": "h2", "seed": 7, "frames": 3, "completed": False, "error": "diverged: 1e300",
             "nz_g_peak": -1 / 3, "eta9_peak": 1.0, "q_rad_s_peak": math.inf, "tiny": -0.0}]
    # A case that never returned: its factors and error, no figures.
    lost = {"id": "d", "seed": None, "frames": 0, "completed": False, "error": "a worker died", "case_hash": "h4"}
    for row in rows + [lost]:
        results.write_case(str(tmp_path), row, None)
    (tmp_path / "cases" / "c.json").write_text('{"id": "c", "case_hash": "h3", "fra')
    assert results.finished(str(tmp_path)) == {"a": "h1", "b": "h2", "d": "h4"}
    table = results.gather(str(tmp_path), [{"id": i} for i in ("d", "b", "c", "a")])  # plan order, c missing
    assert table["id"].tolist() == ["d", "b", "a"] and list(table.columns) == list(rows[0])
    assert table.iloc[0][["nz_g_peak", "eta9_peak", "tiny"]].isna().all()
    back = pd.read_parquet(tmp_path / "results.parquet")
    pd.testing.assert_frame_equal(back, table, check_exact=True)
    for got, row in zip(back.to_dict("records")[1:], [rows[1], rows[0]]):
        for key, value in row.items():
            if isinstance(value, float):
                assert got[key] == value or (math.isnan(got[key]) and math.isnan(value)), key
                assert math.copysign(1, got[key]) == math.copysign(1, value), key
            elif value is None:
                assert got[key] is None or math.isnan(got[key]), key
            else:
                assert got[key] == value, key
    assert back["frames"].dtype.kind == "i" and back["completed"].dtype == bool


def test_a_worker_writing_rows_imports_neither_pyarrow_nor_pandas(tmp_path):
    # pyarrow imports pandas on its first conversion of Python values: 0.5 s a worker, a tenth of
    # a short campaign on two workers (README, Performance).
    code = ("import sys\nfrom flexbridge.campaign.pool import keep\n"
            f"keep({str(tmp_path)!r}, 'h', {{'id': 'a', 'frames': 3}}, None)\n"
            "print(sorted(m for m in ('pyarrow', 'pandas') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], cwd=os.path.join(ROOT, "bridge"), capture_output=True,
                       text=True, timeout=HANG_S, check=True)
    assert p.stdout.strip() == "[]", p.stdout
    assert json.loads((tmp_path / "cases" / "a.json").read_text()) == {"id": "a", "frames": 3, "case_hash": "h"}


def test_an_idle_strategy_given_is_the_campaign_s(flexsim_bin, tmp_path):
    # Not given, a UDP campaign blocks, each worker pinned with its daemon to a core of its own;
    # spinning ends are never pinned (each would wait out the other's polling).
    spec = write_spec(tmp_path, 'confs = ["conf1"]\nlevels = ["rigid"]\n[gusts]\ngradients_ft = [30]\n'
                                'directions = ["up"]\nafter_s = 0.2\n')
    for idle, expected in ((["--idle", "spin", "--workers", "2"], ("spin", False)), ([], (UDP_IDLE, True))):
        out = tmp_path / f"out-{len(idle)}"
        campaign(flexsim_bin, spec, "--transport", "udp", "--out", str(out), *idle)
        done = json.loads((out / "campaign.json").read_text())
        assert (done["idle"], done["workers_pinned"]) == expected, done


def test_a_flexible_takes_a_csv_or_rows_not_both(tmp_path):
    from flexbridge import Flexible
    from flexbridge.errors import BridgeError
    from flexbridge.fdm import load_fdm
    fdm = load_fdm(ROOT, "scripts/conf1_cruise.xml", None)
    with pytest.raises(BridgeError, match="not both"):
        Flexible(fdm, record=tmp_path / "x.csv", rows=[].append)
    assert not (tmp_path / "x.csv").exists()
