"""Several tests in one identification (issue 30 §3): a spec with ``[[case]]`` tables, the car brought
to each case's mass and speed, one set of design variables for all.

KRASH model 4 (100 ms) at TRUE in two tests: its own 35 mph crash, and the car ballasted to
1,200 kg at 40 km/h; the second reference is written by ``derive`` (the TOML path, not the
in-memory one the identification uses) and simulated at TRUE, so the factors to recover are known
independently of the identification code.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import hingebody as hb
from hingebody.derive import derive
from hingebody.run_writer import write_run

from .conftest import cli_run, krash4

TRUE = {"firewall": 1.1, "frame": 0.9}
SPEC = """
vehicle = "krash.toml"
groups = ["firewall", "frame"]
workers = 2
[[case]]
name = "35mph"
reference = "ref_35mph"
[[case]]
name = "heavy_40kmh"
reference = "ref_heavy"
mass = 1200
speed = "40 km/h"
weight = 2.0
"""


def _run(vehicle, folder, scales=TRUE):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = hb.CrashModel(vehicle).run(scales)
    write_run(result, vehicle, folder, pictures=False)
    return result


@pytest.fixture(scope="module")
def two_tests(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cases")
    krash4(folder)
    _run(hb.load_vehicle(folder / "krash.toml"), folder / "ref_35mph")
    heavy = derive(folder / "krash.toml", folder / "heavy", mass=1200.0, speed=40 / 3.6)
    _run(hb.load_vehicle(heavy), folder / "ref_heavy")
    (folder / "spec.toml").write_text(SPEC)
    run = cli_run("identify", folder / "spec.toml", "--out", folder / "out")
    assert run.returncode == 0, run.stderr
    # off a terminal (a pipe, as in a batch log) progress is a line at each phase and every 30 s (issue 32 §2)
    lines = [ln for ln in run.stderr.splitlines() if ln.startswith("identify: ")]
    assert lines and lines[0].startswith("identify: x0, iteration 0, simulations") and "of at most" in lines[0]
    assert all("best F" in ln and " min" in ln for ln in lines)
    return folder, json.loads((folder / "out" / "result.json").read_text())


def test_two_tests_at_their_own_mass_and_speed_give_back_the_factors(two_tests):
    folder, res = two_tests
    assert res["x"] == pytest.approx(TRUE, rel=1e-3)
    assert set(res["cases"]) == {"35mph", "heavy_40kmh"}
    for name, case in res["cases"].items():
        assert case["F identified"] < 1e-2 * case["F initial"], name
        for a, r in case["ratings"]["identified"].items():
            assert r["overall R"] > 0.97 > case["ratings"]["initial"][a]["overall R"], (name, a)
        assert (folder / "out" / "cases" / name / "history.csv").is_file()
        assert (folder / "out" / "cases" / name / "best" / "traces.csv").is_file()
        assert (folder / "out" / "cases" / name / "model_vs_reference_cg.png").is_file()
        assert case["attainable"]["cg"]["ceiling"]["overall R"] == 1.0  # a model's own traces: nothing above CFC60
    # the heavier car at 40 km/h: its best run is a 1,200 kg car at 11.11 m/s
    summary = json.loads((folder / "out" / "cases" / "heavy_40kmh" / "best" / "summary.json").read_text())
    assert summary["impact speed [km/h]"] == pytest.approx(40, rel=1e-9)
    assert summary["mass [kg]"] == pytest.approx(1200, rel=1e-9)
    import hashlib
    prov = res["provenance"]["files"]  # what made it (issue 32 §3): the spec and each case's reference
    assert prov["spec"]["sha256"] == hashlib.sha256(b"spec.toml\0" + (folder / "spec.toml").read_bytes()).hexdigest()
    assert prov["reference heavy_40kmh"]["path"] == str((folder / "ref_heavy").resolve())
    base = hb.load_vehicle(folder / "krash.toml").mass
    assert hb.load_vehicle(folder / "out" / "vehicle").mass == pytest.approx(base)


def test_each_case_counts_by_its_fit_not_its_size(two_tests):
    """F = Σ W_c F_c / N_c, N_c the Eq. 3.1 of a model that carries nothing: 1e-4 Σₜ |a_ref| over the
    case's samples, from the reference file (m/s², on the model's 10 kHz grid)."""
    folder, res = two_tests
    for name, ref, weight in (("35mph", "ref_35mph", 1.0), ("heavy_40kmh", "ref_heavy", 2.0)):
        case = res["cases"][name]
        traces = hb.read_run(folder / ref)
        acc = traces["cg: acceleration x CFC60"].to_si().values
        assert case["normaliser N"] == pytest.approx(1e-4 * np.abs(acc).sum(), rel=2e-3)
        assert case["share of F (W F / N)"] == pytest.approx(weight * case["F identified"] / case["normaliser N"])
    assert res["fun"] == pytest.approx(sum(c["share of F (W F / N)"] for c in res["cases"].values()))


def test_a_resume_replays_every_case(two_tests):
    folder, res = two_tests
    run = cli_run("identify", folder / "spec.toml", "--out", folder / "out", "--resume")
    assert run.returncode == 0, run.stderr
    again = json.loads((folder / "out" / "result.json").read_text())
    assert again["x"] == res["x"] and again["simulations"]["simulated"] == 0


def _cases(folder):
    from hingebody.identification.spec_reader import load_spec, problem_from_spec
    cases, run, options = problem_from_spec(load_spec(folder / "spec.toml"))
    return cases, options


def test_global_and_dask_work_for_several_cases_as_for_one(two_tests):
    """--global (a 9-point screen, one polish) finds the factors too; on a Dask cluster the local
    identification ends at the process pool's x, bit for bit."""
    from hingebody.identification import ScreenOptions, SearchOptions
    from hingebody.identification.cases import identify_cases
    folder, res = two_tests
    cases, options = _cases(folder)
    glob = identify_cases(cases, method="global", search=SearchOptions(strategy=ScreenOptions(points=8), polish=1),
                          options=options, workers=2, report=False)
    assert glob.x_dict == pytest.approx(TRUE, rel=1e-3) and glob["global"]["strategy"] == "screen"
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        on_dask = identify_cases(cases, options=options, scheduler=c.scheduler_address, report=False)
    assert on_dask.x_dict == res["x"]


@pytest.mark.parametrize("case, message", [
    ('[[case]]\nname = "a"\nreference = "ref_35mph"\nspeed = 40', "has no unit"),
    ('[[case]]\nname = "a"\nreference = "ref_35mph"\nmass = 0', "out of range"),
    ('[[case]]\nname = "a"\nreference = "ref_35mph"\n[[case]]\nname = "a"\nreference = "ref_35mph"',
     "named twice"),
    ('[[case]]\nname = "a"\nreference = "ref_35mph"\nscenario = "nope"', "no scenario 'nope'"),
    ('[[case]]\nname = "a"\nreference = "ref_35mph"\nmass_on = ["wing"]\nmass = 1100', "unknown body 'wing'"),
    ('reference = "ref_35mph"\n[[case]]\nname = "a"\nreference = "ref_35mph"', "reference in the cases"),
    ('[[case]]\nname = "a"', "required"),
])
def test_case_mistakes_are_one_line_errors(two_tests, tmp_path, capsys, case, message):
    from hingebody.cli import main
    folder, _ = two_tests
    head = 'vehicle = "krash.toml"\ngroups = ["firewall", "frame"]\n'
    spec = folder / f"bad_{abs(hash(case))}.toml"
    spec.write_text(head + case + "\n")
    code = main(["identify", str(spec), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "\n" not in err, err
    assert not (tmp_path / "out").exists()
