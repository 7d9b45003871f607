"""The identified car leaves its identification (issue 30 §1): ``identify --out`` writes ``vehicle/``,
a vehicle folder with the identified variables in its laws, that ``simulate`` runs to the
identification's own best run (the calibrated substitute: tests/test_calibrate.py).

KRASH model 4 cut to 60 ms: every variable kind at once (the frame's force, stretch and unloading,
the firewall's force and onset into its 125 mm clearance), from a start away from the raw model so
that each kind holds a value other than its neutral one in the folder.
"""

from __future__ import annotations

import csv
import subprocess
import sys
import warnings

import numpy as np
import pytest

import hingebody as hb
from hingebody.identification import Options, identify, make_problem
from hingebody.laws import Variation
from hingebody.run_writer import write_run

from .conftest import ROOT, krash4

KINDS = {"frame": ["force", "stretch", "unloading"], "firewall": ["force", "onset"]}
START = {"frame": 0.93, "frame.stretch": 1.08, "frame.unloading": 1.4, "firewall": 1.06, "firewall.onset": 0.012}
TRUTH = {"frame": Variation(force=0.95, stretch=1.05, unloading=1.2), "firewall": Variation(force=1.1, onset=0.01)}


def _traces(folder) -> tuple[list[str], np.ndarray]:
    with open(folder / "traces.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _simulate(vehicle, out, engine: str):
    env = {"HINGEBODY_ENGINE": engine, "PATH": "", "PYTHONWARNINGS": "ignore"}
    run = subprocess.run([sys.executable, "-m", "hingebody.cli", "simulate", str(vehicle), "--out", str(out),
                          "--no-plots"], cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    return _traces(out)


def _same_traces(a: tuple[list[str], np.ndarray], b: tuple[list[str], np.ndarray]) -> float:
    """The largest difference of two traces.csv, relative to each channel's range (channels that are
    numerical zero, a symmetric car's lateral ones, against the largest of their quantity)."""
    assert a[0] == b[0]
    worst = 0.0
    for j, name in enumerate(a[0]):
        quantity = name.split(": ")[-1].split(" [")[0].split(" CFC")[0]
        family = [k for k, n in enumerate(a[0]) if n.split(": ")[-1].split(" [")[0].split(" CFC")[0] == quantity]
        scale = max(np.abs(a[1][:, family]).max(), 1e-300)
        worst = max(worst, float(np.abs(a[1][:, j] - b[1][:, j]).max() / scale))
    return worst


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    return krash4(tmp_path_factory.mktemp("vehicle"), "60 ms")


@pytest.mark.parametrize("engine", ["tree", "redundant"])
def test_simulate_on_the_identified_folder_is_the_best_run(car, tmp_path, monkeypatch, engine):
    """``simulate OUT/vehicle`` reproduces ``OUT/best/traces.csv``: within the file's 9 digits and
    1e-9 of each channel's range, on both engines; the folder holds each kind's value (curves
    scaled and stretched, the stiffness, the onset), not the raw car's; and one factor changed in it
    changes the traces."""
    monkeypatch.setenv("HINGEBODY_ENGINE", engine)
    vehicle = hb.load_vehicle(car)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        truth = hb.CrashModel(vehicle).run(TRUTH)
    write_run(truth, vehicle, tmp_path / "ref", pictures=False)
    problem = make_problem(vehicle, hb.read_run(tmp_path / "ref"), variables=KINDS)
    out = tmp_path / "out"
    res = identify(problem, x0=START, options=Options(max_iter=2), workers=2, out=out)
    assert all(res.x_dict[k] != {"onset": 0.0}.get(k.partition(".")[2], 1.0) for k in res.x_dict)  # every kind varied

    baked = hb.load_vehicle(out / "vehicle")
    note = baked.meta["identified"]
    assert note["x"] == pytest.approx(res.x_dict, rel=1e-12) and note["F"] == pytest.approx(res.fun, rel=1e-12)
    firewall = next(j for j in baked.joints if j.group == "firewall").laws[0]
    raw_firewall = next(j for j in vehicle.joints if j.group == "firewall").laws[0]
    assert firewall.onset == pytest.approx(res.x_dict["firewall.onset"], rel=1e-12)
    assert firewall.curve.f.max() == pytest.approx(raw_firewall.curve.f.max() * res.x_dict["firewall"], rel=1e-12)
    frame = next(j for j in baked.joints if j.group == "frame").laws[0]
    raw_frame = next(j for j in vehicle.joints if j.group == "frame").laws[0]
    lam, mu, s = res.x_dict["frame.stretch"], res.x_dict["frame.unloading"], res.x_dict["frame"]
    assert frame.curve.x.max() == pytest.approx(raw_frame.curve.x.max() * lam, rel=1e-12)
    assert frame.unloading_stiffness == pytest.approx(raw_frame.unloading_stiffness * mu * s / lam, rel=1e-12)

    best = _traces(out / "best")
    again = _simulate(out / "vehicle", tmp_path / "again", engine)
    assert _same_traces(best, again) < 1e-8  # 9 significant digits: the file's own resolution
    np.testing.assert_allclose(again[1], best[1], rtol=1e-8, atol=1e-9 * np.abs(best[1]).max())

    from hingebody.baked import bake
    x = problem.vector(res.x_dict)
    x[problem.groups.index("frame")] *= 1.01
    bake(problem.vehicle, problem.run_scales(x), tmp_path / "changed", {"x": {}, "F": 0.0})
    changed = _simulate(tmp_path / "changed", tmp_path / "changed_run", engine)
    assert _same_traces(best, changed) > 1e-4
