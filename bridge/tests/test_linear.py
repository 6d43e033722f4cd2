"""The linear-model files of `flexsim linearize --out` load in one line each, and mean the same."""

import json
import re
import subprocess
import tomllib

import numpy as np

from conftest import ROOT


def test_the_json_and_matlab_files_hold_the_same_model(flexsim_bin, tmp_path):
    subprocess.run([flexsim_bin, "linearize", "--conf", "conf1", "--out", str(tmp_path)], cwd=ROOT, check=True,
                   capture_output=True)
    d = json.load(open(tmp_path / "conf1_linear.json"))  # python-control: control.ss(d["A"], d["B"], d["C"], d["D"])
    A = np.array(d["A"])
    assert A.shape == (42, 42) and len(d["states"]) == 42 and d["states"][1] == {"name": "alpha", "unit": "rad"}
    text = open(tmp_path / "conf1_linear.m").read()
    body = re.search(r"A = \[\n(.*?)\n\];", text, re.S).group(1)
    A_m = np.array([[float(v) for v in row.split()] for row in body.split(";\n")])
    assert np.array_equal(A, A_m)
    assert "sys = ss(A, B, C, D, 'StateName', {'V', 'alpha'," in text


def test_numpy_finds_the_papers_oscillatory_poles_in_the_exported_model(flexsim_bin, tmp_path):
    # An independent eigen-solver on the exported A, against Table 11 as the data file holds it.
    subprocess.run([flexsim_bin, "linearize", "--conf", "conf1", "--out", str(tmp_path)], cwd=ROOT, check=True,
                   capture_output=True)
    A = np.array(json.load(open(tmp_path / "conf1_linear.json"))["A"])
    poles = np.linalg.eigvals(A)
    paper = tomllib.load(open(f"{ROOT}/aircraft/conf1/flex-model.toml", "rb"))["paper"]["poles_stable"]["poles"]
    for p in paper:
        if p["im"] == 0:
            continue
        target = complex(p["re"], p["im"])
        nearest = poles[np.argmin(abs(poles - target))]
        assert abs(nearest - target) < 0.01 * abs(target), (p, nearest)
