"""Identification (issue 8): recovery of known factors, noise, an active constraint, failures,
resume after SIGKILL, Dask against the process pool, and the spec's error messages.

The heavy proofs run on the KRASH model 4 car (lumped masses, rails, firewall; 0.4 s CPU a crash):
references made by the model itself at known factors, so the factors to recover are known
independently of the identification code.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import hingebody as hb
from hingebody.errors import InputError, SimulationError
from hingebody.identification import (DEOptions, Options, ScreenOptions, SearchOptions, SurrogateOptions, evaluate,
                                      identify, load_spec, make_problem, problem_from_spec, split_groups)
from hingebody.identification.evaluate import SerialExecutor
from hingebody.identification.objective_l1 import measures, objective
from hingebody.identification.problem import coarsened
from hingebody.identification.ratings import attainable, ratings
from hingebody.readers import traces_from_result
from hingebody.run_writer import write_run

from .conftest import ROOT, kill_after_lines, needs_10146, readable

sys.path.insert(0, str(ROOT / "scripts" / "fe_reference"))
from derive import CONDITION_1  # noqa: E402  the stored FE trace the tube's crush curve comes from

KRASH5 = ROOT / "vehicles" / "krash" / "model4.toml"
TRUE = {"firewall": 1.1, "frame": 0.9}  # inside the bounds, neither 1 nor a bound


@pytest.fixture(scope="module")
def krash5_file(tmp_path_factory) -> Path:
    """KRASH model 4 crashed for 100 ms instead of 150 (it rebounds at 83 ms): two thirds of the CPU."""
    path = tmp_path_factory.mktemp("vehicle") / "krash5.toml"
    path.write_text(KRASH5.read_text().replace('duration = "150 ms"', 'duration = "100 ms"'))
    return path


@pytest.fixture(scope="module")
def krash5(krash5_file):
    return hb.load_vehicle(krash5_file)


def _crashed(vehicle, factors: dict, folder: Path):
    """The vehicle crashed at ``factors``, written to ``folder`` as `hingebody simulate --out` writes it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = hb.CrashModel(vehicle).run(factors)
    write_run(result, vehicle, folder, pictures=False)
    return folder, result


@pytest.fixture(scope="module")
def reference_run(krash5, tmp_path_factory):
    """The car crashed at TRUE."""
    return _crashed(krash5, TRUE, tmp_path_factory.mktemp("reference"))


@pytest.fixture(scope="module")
def recovery(krash5, reference_run, tmp_path_factory):
    problem = make_problem(krash5, hb.read_run(reference_run[0]), groups=list(TRUE))
    out = tmp_path_factory.mktemp("recovery")
    return problem, identify(problem, out=out, workers=2), out


def test_recovers_known_factors_from_the_raw_model(recovery):
    _, res, out = recovery
    for g, v in TRUE.items():
        assert res.x_dict[g] == pytest.approx(v, rel=0.02), (g, res.x)
    assert res.fun < 0.05 * res.fun0
    assert res.success and res.maxcv <= 1e-6
    assert res.x0_dict == {"firewall": 1.0, "frame": 1.0}
    # scipy's convention: x an array in the problem's variable order, names beside it
    assert isinstance(res.x, np.ndarray) and res.names == list(TRUE) and res.x.shape == (2,)
    assert res.x_dict == dict(zip(res.names, res.x.tolist())) and res.x0.tolist() == [1.0, 1.0]
    written = json.loads((out / "result.json").read_text())
    for key in ("x", "fun", "fun0", "success", "message", "nit", "nfev", "maxcv", "x0", "errors", "wall_time"):
        assert key in written
    assert written["x"] == res.x_dict and written["x0"] == res.x0_dict and "names" not in written  # scripts read it
    se = res.identifiability["acceleration"]["standard error"]
    for g, p in written["params"].items():  # lmfit's shape: the value, its start, bounds and standard error
        assert (p["value"], p["init value"], p["min"], p["max"], p["stderr"]) == (res.x_dict[g], 1.0, 0.1, 2.0, se[g])
    assert f"| frame | force | 1 | {res.x_dict['frame']:.5g} | 0.1 | 2 | {se['frame']:.3g} |" in \
        (out / "tables.md").read_text()
    with open(out / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == res.simulations["simulated"]
    assert all(r["status"] == "ok" for r in rows)
    for f in ("iterations.csv", "tables.md", "objective_history.png", "hinge_curves.png",
              "model_vs_reference_cg.png", "best/traces.csv"):
        assert (out / f).is_file(), f
    # the identified model's run reproduces the reference it was identified against
    best = hb.read_run(out / "best")["cg: velocity x"].values
    ref = hb.read_run(out.parent / next(p.name for p in out.parent.iterdir() if p.name.startswith("reference")))
    assert np.max(np.abs(best - ref["cg: velocity x"].values)) < 0.05


def test_identifiability_sees_both_groups(recovery):
    _, res, _ = recovery
    ident = res.identifiability
    sv = ident["velocity"]["singular values"]
    assert len(sv) == 2 and sv[-1] > 0.01 * sv[0]
    assert ident["undeterminable groups"] == []


def test_noisy_reference_within_five_percent(krash5, reference_run, tmp_path):
    """1 % Gaussian noise (of each channel's peak) on the reference's acceleration, velocity and displacement."""
    _, result = reference_run
    rng = np.random.default_rng(1)
    traces = traces_from_result(result)
    for name in ("cg: acceleration x CFC60", "cg: velocity x", "cg: displacement x"):
        tr = traces[name]
        tr.values = tr.values + rng.normal(0.0, 0.01 * np.max(np.abs(tr.values)), tr.values.size)
    problem = make_problem(krash5, traces, groups=list(TRUE))
    res = identify(problem, workers=2)
    for g, v in TRUE.items():
        assert res.x_dict[g] == pytest.approx(v, rel=0.05), (g, res.x)


def test_active_velocity_constraint_ends_on_it(krash5, reference_run):
    """The reference's acceleration is the car at TRUE, its velocity and displacement the car at
    frame 1.0: no factor matches both. With only `frame` free, a scan gives the acceleration optimum
    s_F and its velocity error V_F > min V; bounding V halfway between makes s_F infeasible, and
    the constrained optimum (started at s_F) must end on the constraint."""
    ref = dict(hb.read_run(reference_run[0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other = traces_from_result(hb.CrashModel(krash5).run({"firewall": TRUE["firewall"], "frame": 1.0}))
    ref["cg: velocity x"], ref["cg: displacement x"] = other["cg: velocity x"], other["cg: displacement x"]
    problem = make_problem(krash5, ref, groups=["frame"], velocity=False)
    model = hb.CrashModel(problem.vehicle, problem.scenario)
    scan = []
    for s in np.linspace(0.75, 1.15, 9):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = measures(model.run({"frame": s}), problem.targets)
        scan.append((objective(problem, m), m["velocity error: cg"], s))
    f_min, v_at_f, s_f = min(scan)
    v_min = min(v for _, v, _ in scan)
    assert v_min < 0.9 * v_at_f
    bound = 0.5 * (v_at_f + v_min)
    constrained = make_problem(krash5, ref, groups=["frame"], velocity={"cg": bound})
    res = identify(constrained, x0=s_f, workers=2)
    assert res.maxcv <= 1e-6
    assert res.errors["optimal"]["cg"]["f_vel [m/s]"] == pytest.approx(bound, rel=0.02)
    assert res.fun > f_min


def test_diverging_simulation_is_penalised_and_the_run_goes_on(krash5, reference_run, tmp_path, monkeypatch):
    problem = make_problem(krash5, hb.read_run(reference_run[0]), groups=list(TRUE))
    real = evaluate._model

    class Diverging:
        def __init__(self, model):
            self.model = model

        def run(self, scales):
            if scales["frame"] < 0.95:  # on the way to the optimum
                raise SimulationError("diverged (test)")
            return self.model.run(scales)

    monkeypatch.setattr(evaluate, "_model", lambda p: Diverging(real(p)))
    res = identify(problem, executor=SerialExecutor(), out=tmp_path, options=Options(max_fev=40))
    with open(tmp_path / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    failed = [r for r in rows if r["status"].startswith("failed")]
    assert failed and len(rows) > len(failed)
    penalty = 10 * 1e-4 * np.sum(np.abs(problem.targets["cg"].acc))  # ten times a car that does not move
    assert all(float(r["f"]) == pytest.approx(penalty) for r in failed)
    assert penalty > 3 * res.fun0
    assert res.x_dict["frame"] >= 0.95 and res.fun < res.fun0  # it went on, around the failures


def _cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "hingebody.cli", "identify", *map(str, args)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_resume_after_sigkill_ends_with_the_uninterrupted_x(krash5_file, reference_run, tmp_path, recovery):
    ref, _ = reference_run
    out = tmp_path / "killed"
    args = [krash5_file, "--reference", ref, "--groups", "firewall,frame", "--workers", "2", "--out", out]
    proc = _cli(*args, start_new_session=True)
    history = out / "history.csv"
    kill_after_lines(proc, history, 12)
    done = history.read_text().count("\n") - 1
    resumed = _cli(*args, "--resume")
    _, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr
    res = json.loads((out / "result.json").read_text())
    _, uninterrupted, _ = recovery
    assert res["x"] == uninterrupted.x_dict  # bit for bit: the replayed path is the same path
    assert res["simulations"]["replayed"] >= done - 2  # finished simulations were not recomputed
    sims = res["simulations"]
    assert sims["simulated"] + sims["replayed"] == sims["total (with the identifiability Jacobian)"]


def test_dask_local_cluster_gives_the_process_pool_x(recovery):
    distributed = pytest.importorskip("distributed")
    problem, pool, _ = recovery
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        res = identify(problem, scheduler=c.scheduler_address, report=False)
    assert np.array_equal(res.x, pool.x)


SCREEN_COARSE = SearchOptions(strategy=ScreenOptions(points=12), polish=2, coarse=2)  # the phase at 0.2 ms
FAR = {"firewall": 0.7, "frame": 1.35}  # from x0 = 1 the SQP ends in another valley (firewall 0.29)


@pytest.fixture(scope="module")
def far(krash5, tmp_path_factory):
    """The car crashed at FAR (a reference folder), the local and the global identification of it."""
    ref, _ = _crashed(krash5, FAR, tmp_path_factory.mktemp("far_reference"))
    problem = make_problem(krash5, hb.read_run(ref), groups=list(FAR))
    local = identify(problem, workers=2, report=False)
    out = tmp_path_factory.mktemp("far_global")
    search = SearchOptions(strategy=ScreenOptions(points=12), polish=2)
    glob = identify(problem, method="global", search=search, workers=2, out=out)
    return ref, problem, local, glob, out


def test_global_finds_the_far_car_that_the_local_sqp_misses_and_says_so(far):
    _, problem, local, glob, out = far
    assert abs(local.x_dict["firewall"] / FAR["firewall"] - 1) > 0.3  # the other valley, 0.29
    assert "local minimum" in local.message and "--global" in local.message
    assert local.fun > local.fun_explained
    for g, v in FAR.items():
        assert glob.x_dict[g] == pytest.approx(v, rel=0.01)
    assert glob.success and glob.fun <= glob.fun_explained
    assert glob.fun0 == pytest.approx(local.fun0)  # F at x0 = 1, where both start
    saved = json.loads((out / "result.json").read_text())
    assert saved["x"] == glob.x_dict and saved["method"] == "global"
    assert saved["global"]["strategy"] == "screen" and len(saved["global"]["candidates"]) == 3  # x0 and 2
    assert saved["basins"][0]["x"] == glob.x_dict
    with open(out / "history.csv") as fh:
        assert sum(1 for _ in fh) - 1 == glob.simulations["simulated"]  # one row per finished simulation
    assert (out / "candidates.png").is_file() and "Basins" in (out / "tables.md").read_text()


def test_a_second_round_runs_its_whole_phase_after_the_first_rounds_polishes(far):
    """A 2-point screen (seed 1) whose one candidate does not fit leaves the second round a whole
    phase: it is not cut short by the first round's polish budget, its own candidate fits."""
    _, problem, local, _, _ = far
    search = SearchOptions(strategy=ScreenOptions(points=2), polish=1, rounds=2, seed=1)
    res = identify(problem, method="global", search=search, workers=2, report=False)
    assert [s["start"] for s in res.starts] == ["x0", "basin 1", "basin 2", "basin 2, refined"]
    assert res.starts[1]["fun"] > res.fun_explained and res.success  # basin 2: the second round's


def test_when_nothing_fits_the_best_paused_polish_goes_on_from_where_it_stopped(far):
    """Over the whole bounds (seed 0) the x₀ polish stalls in the other valley and is paused, and
    neither round's candidate fits: the best paused polish goes on without the pause, retracing its
    first iterations from the cache (no simulation twice), and the run is no success."""
    _, problem, local, _, _ = far
    search = SearchOptions(strategy=ScreenOptions(points=2), polish=1, rounds=2, box=1.0)
    res = identify(problem, method="global", search=search, workers=2, report=False)
    starts = {s["start"]: s for s in res.starts}
    assert list(starts) == ["x0", "basin 1", "basin 2", "x0, continued"]
    assert starts["x0"]["message"].startswith("stopped: stalled") and starts["x0, continued"]["x0"] == local.x0_dict
    assert starts["x0, continued"]["x"] == local.x_dict  # plain identify's end: its path, continued
    assert not res.success and res.simulations["simulated"] == res.simulations["optimiser"]


def test_a_coarse_phase_keeps_the_references_samples_and_ranks_by_the_same_physics(far, krash5):
    """At twice the step, the coarse problem's reference is the fine one's on every other sample:
    what make_problem builds at the coarse scenario from the reference itself. Its raw F is half the
    fine one (half the samples) within 2 %, and at the truth it is 5 % of that, where the fine F is 0."""
    ref, problem, _, _, _ = far
    coarse = coarsened(problem, 2)
    direct = make_problem(krash5, hb.read_run(ref), groups=list(FAR),
                          scenario=replace(problem.scenario, step=2e-4, sample_rate=5000.0))
    for a, t in coarse.targets.items():
        np.testing.assert_array_equal(t.index, direct.targets[a].index)
        np.testing.assert_allclose(t.acc, direct.targets[a].acc, rtol=0, atol=1e-9)
        assert t.index.size == (problem.targets[a].index.size + 1) // 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = {name: [objective(p, measures(hb.CrashModel(krash5, p.scenario).run(x), p.targets)) for x in ({}, FAR)]
             for name, p in (("fine", problem), ("coarse", coarse))}
    assert f["coarse"][0] == pytest.approx(f["fine"][0] / 2, rel=0.02)
    assert f["fine"][1] < 1e-6 and f["coarse"][1] < 0.06 * f["coarse"][0]


def test_global_with_a_coarse_phase_finds_the_far_car(far, tmp_path):
    """The screen at a 0.2 ms step, the polishes at 0.1 ms: the same far car, the phase's runs in
    phase/history.csv and only the polishes' in history.csv."""
    _, problem, _, _, _ = far
    out = tmp_path / "coarse"
    res = identify(problem, method="global", search=SCREEN_COARSE,
                   workers=2, out=out, report=False)
    for g, v in FAR.items():
        assert res.x_dict[g] == pytest.approx(v, rel=0.01)
    assert res.success and res["global"]["coarse step [s]"] == pytest.approx(2e-4)
    assert res["global"]["coarse simulations"] == 13 == res.simulations["phase at the coarse step"]
    with open(out / "phase" / "history.csv") as fh:
        assert sum(1 for _ in fh) - 1 == 13  # x₀ = 1 (the raw model too) and 12 screen points
    with open(out / "history.csv") as fh:
        assert sum(1 for _ in fh) - 1 == res.simulations["simulated"]
    again = identify(problem, method="global", search=SCREEN_COARSE,
                     workers=2, out=out, resume=True, report=False)  # both histories replay: nothing is run again
    assert np.array_equal(again.x, res.x) and again.simulations["simulated"] == 0
    with open(out / "phase" / "history.csv") as fh:
        assert sum(1 for _ in fh) - 1 == 13


def test_a_coarse_phase_of_another_objective_is_refused_before_anything_is_written(far, krash5, tmp_path):
    ref, _, _, _, _ = far
    problem = make_problem(krash5, hb.read_run(ref), groups=list(FAR), objective="normalised")
    with pytest.raises(InputError, match="Eq. 3.1") as e:
        identify(problem, method="global", search=SearchOptions(coarse=2), out=tmp_path / "o", report=False)
    assert e.value.key == "search.coarse" and not (tmp_path / "o").exists()


def test_global_from_a_near_start_is_the_local_identification(recovery):
    """The global method polishes x₀ first, as the local method does: from a near start that
    polish ends where plain identify does, bit for bit, and fits, so nothing else is polished; the
    fit goes on to the finer TolFun from there and can only end lower."""
    problem, local, _ = recovery
    glob = identify(problem, method="global", search=SearchOptions(strategy=ScreenOptions(points=12), polish=2),
                    workers=2, report=False)
    assert [s["start"] for s in glob.starts] == ["x0", "x0, refined"] and glob.success
    assert glob.starts[0]["x"] == local.x_dict and glob.starts[1]["x0"] == local.x_dict
    assert glob.fun <= local.fun


STRATEGY_KEYS = {"screen": "points = 12", "de": "population = 6\ngenerations = 2", "surrogate": "points = 12"}


def _search(strategy: str) -> SearchOptions:
    """Each built-in strategy at a size the far car affords in a test (the spec's STRATEGY_KEYS)."""
    settings = {"screen": ScreenOptions(points=12), "de": DEOptions(population=6, generations=2),
                "surrogate": SurrogateOptions(points=12)}[strategy]
    return SearchOptions(strategy=settings, polish=2)


@pytest.fixture(scope="module")
def pool_runs(far):
    """The far car identified with each built-in strategy on the process pool (the screen's is ``far``'s)."""
    _, problem, _, glob, _ = far
    return {"screen": glob} | {k: identify(problem, method="global", search=_search(k), workers=2, report=False)
                               for k in ("de", "surrogate")}


@pytest.mark.parametrize("strategy, rows", [("screen", 5), ("screen", 25), ("de", 9), ("surrogate", 9)])
def test_global_resume_after_sigkill_ends_with_the_uninterrupted_x(krash5_file, far, pool_runs, tmp_path, strategy,
                                                                   rows):
    """Killed in the phase (the screen also in a polish) and resumed: every strategy's x bit for bit."""
    ref = far[0]
    spec = tmp_path / "spec.toml"
    spec.write_text(f'vehicle = "{krash5_file}"\nreference = "{ref}"\ngroups = ["firewall", "frame"]\n'
                    f'[search]\nglobal = true\nstrategy = "{strategy}"\n{STRATEGY_KEYS[strategy]}\npolish = 2\n')
    out = tmp_path / "killed"
    proc = _cli(spec, "--workers", "2", "--out", out, start_new_session=True)
    history = out / "history.csv"
    kill_after_lines(proc, history, rows)
    done = history.read_text().count("\n") - 1
    resumed = _cli(spec, "--workers", "2", "--out", out, "--resume")
    _, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr
    res = json.loads((out / "result.json").read_text())
    assert res["x"] == pool_runs[strategy].x_dict  # bit for bit
    assert res["global"]["strategy"] == strategy and res["simulations"]["replayed"] >= done - 2


def test_dask_gives_the_pools_global_x_for_every_strategy(far, pool_runs):
    distributed = pytest.importorskip("distributed")
    _, problem, _, _, _ = far
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        for strategy, pool in pool_runs.items():
            res = identify(problem, method="global", search=_search(strategy), scheduler=c.scheduler_address,
                           report=False)
            assert np.array_equal(res.x, pool.x), strategy


def test_split_group_at_equal_factors_is_the_same_car(krash5):
    split = split_groups(krash5, {"front_rails": ["front_longitudinal_L", "front_longitudinal_R"]})
    assert "front_rails" in split.groups and "frame" in split.groups
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = hb.CrashModel(krash5).run({"frame": 0.8})
        b = hb.CrashModel(split).run({"frame": 0.8, "front_rails": 0.8})
        c = hb.CrashModel(split).run({"frame": 0.8, "front_rails": 1.2})
    v = "cg: velocity x [m/s]"
    np.testing.assert_array_equal(a[v], b[v])
    assert np.max(np.abs(a[v] - c[v])) > 0.05


def test_spec_mistakes_are_one_line_errors(tmp_path, reference_run, krash5):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'vehicle = "{KRASH5}"\nreference = "{reference_run[0]}"\ngroups = ["frame", "nosuch"]\n')
    proc = _cli(spec, "--out", tmp_path / "o")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert err.strip().count("\n") == 0 and "nosuch" in err and "frame" in err
    spec.write_text(f'vehicle = "{KRASH5}"\nreference = "{reference_run[0]}"\ntolfun = 1\n')
    with pytest.raises(InputError, match="unknown key"):
        from hingebody.identification import load_spec
        load_spec(spec)
    problem = make_problem(krash5, hb.read_run(reference_run[0]), groups=["frame"])
    with pytest.raises(InputError, match="outside the bounds"):
        problem.vector(3.0)


@pytest.mark.parametrize("x0", [0.72, 1.3])
def test_tube_crush_factor_returns_to_its_fe_derived_curve(x0):
    """The CalculiX tube-crush vehicle started from a wrong curve scale (0.72: not a sum of trust
    steps away from 1; and 1.3) comes back to the curve derived from the stored FE trace (factor 1)
    against that trace, and fits it at least as well as that curve does. The stored CSV's acceleration
    is deceleration-positive, so it is turned to hingebody's sign (x forward) here."""
    from dataclasses import replace

    from hingebody.identification.evaluate import run_point
    from hingebody.identification.objective_l1 import objective
    tube = hb.load_vehicle(ROOT / "vehicles" / "tube_crush")
    fe = hb.read_csv(ROOT / "vehicles" / "tube_crush" / "reference" / f"{CONDITION_1}.csv")
    acc = fe["mass acceleration CFC60"]
    reference = {"mass: acceleration x CFC60": replace(acc, name="mass: acceleration x CFC60", values=-acc.values),
                 "mass: velocity x": replace(fe["mass velocity"], name="mass: velocity x"),
                 "mass: displacement x": replace(fe["mass displacement"], name="mass: displacement x")}
    problem = make_problem(tube, reference, scenario="500kg_15ms")
    res = identify(problem, x0=x0, workers=1)
    assert res.x_dict["tube"] == pytest.approx(1.0, abs=0.02)
    assert res.maxcv <= 1e-6 and "tube" in repr(res)
    assert res.fun <= 1.01 * objective(problem, run_point(problem, (1.0,))["measures"])


def test_gcm_five_groups_come_back_from_the_raw_model(tmp_path):
    """Issue 8's proof on the GCM itself: its ECE R33 crash at known factors (inside the bounds,
    none 1) is the reference, and the five design groups are identified from x₀ = 1 against seed
    001's five accelerometers: every factor within 2 %, F down by more than 95 %, no violation."""
    truth = {"body": 0.9, "frame": 0.85, "bumper": 1.15, "subframe": 0.9, "bumper_subframe": 1.1}
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write_run(hb.CrashModel(gcm, "ece_r33").run(truth), gcm, tmp_path / "reference", pictures=False)
    problem = make_problem(gcm, hb.read_run(tmp_path / "reference"), scenario="ece_r33")
    assert problem.groups == list(truth) and list(problem.targets) == [
        "A_pillar", "FW_center", "front_sill", "B_pillar_mid", "B_pillar_bot"]
    res = identify(problem, workers=2, report=False)
    for g, v in truth.items():
        assert res.x_dict[g] == pytest.approx(v, rel=0.02), (g, res.x)
    assert res.fun < 0.05 * res.fun0
    assert res.success and res.maxcv <= 1e-6


def test_a_new_identification_over_an_earlier_one_leaves_the_old_or_the_new_never_a_mix(tmp_path):
    """Issue 20: without --resume a new identification works beside the earlier one and replaces it
    as a whole when it ends; killed at random points (seeded), the folder is the old complete result
    or the new complete one, and --resume continues the killed run where it worked."""
    import os
    import random
    import signal
    import time
    car = hb.load_vehicle(ROOT / "vehicles" / "one_element")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = hb.CrashModel(car).run({"front_structure": 0.8})
    write_run(result, car, tmp_path / "ref", pictures=False)
    specs = {}
    for name, bounds in (("old", "[0.5, 1.5]"), ("new", "[0.4, 1.6]")):
        specs[name] = tmp_path / f"{name}.toml"
        specs[name].write_text(f'vehicle = "{ROOT / "vehicles" / "one_element"}"\nreference = "{tmp_path / "ref"}"\n'
                               f"bounds = {bounds}\nworkers = 1\n")
    out = tmp_path / "out"
    t0 = time.perf_counter()
    first = _cli(specs["old"], "--out", out)
    assert first.wait(timeout=300) == 0, first.stderr.read()
    whole = time.perf_counter() - t0
    old = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def state() -> str:
        res = json.loads((out / "result.json").read_text())
        saved = json.loads((out / "problem.json").read_text())
        saved.pop("input files")  # problem.json also holds the checksums its resume compares
        assert res["problem"] == saved  # one run's files, not two
        assert not list(out.rglob(".*hingebody-*")) and (out / "best" / "traces.csv").is_file()
        if res["problem"]["bounds"]["front_structure"] == [0.5, 1.5]:
            assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == old
            return "old"
        return "new"
    shutil.copytree(out, tmp_path / "keep")
    rnd = random.Random(20)
    for delay in [rnd.uniform(0.2, 1.2) for _ in range(3)] + [None]:  # the last one kills it mid-run
        proc = _cli(specs["new"], "--out", out, start_new_session=True)
        if delay is None:  # mid-run: once its first simulation is in the history beside the folder
            deadline = time.time() + 120
            while proc.poll() is None and time.time() < deadline and not any(
                    h.read_text().count("\n") > 1 for h in tmp_path.glob(".out.hingebody-new-*/history.csv")):
                time.sleep(0.02)
        else:
            time.sleep(delay * whole)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if state() == "new":  # it had finished: the next one replaces the old result again
            shutil.rmtree(out)
            shutil.copytree(tmp_path / "keep", out)
    assert state() == "old" and len(list(tmp_path.glob(".out.hingebody-new-*"))) == 1
    resumed = _cli(specs["new"], "--out", out, "--resume")
    assert resumed.wait(timeout=300) == 0, resumed.stderr.read()
    res = json.loads((out / "result.json").read_text())
    assert state() == "new" and not list(tmp_path.glob(".out.hingebody-*"))
    assert res["simulations"]["replayed"] > 0  # the killed run's simulations, found beside the folder


@pytest.mark.parametrize("kinds, truth", [
    (["force", "onset"], {"frame": 0.95, "frame.onset": 0.005}),  # the frame's curves 5 mm later
    (["force", "stretch"], {"frame": 0.95, "frame.stretch": 1.1}),  # on a 10 % longer axis
])
def test_variables_beyond_the_force_scale_are_recovered(krash5, tmp_path, kinds, truth):
    """A reference made with the frame's laws varied (laws.Variation, independent of the problem's
    mapping) comes back within 0.5 % (the onset within 0.1 mm); history.csv holds the onset in metres,
    and a resume replays every row (the metres convert back to the optimiser's number exactly)."""
    kw = {k.partition(".")[2] or "force": v for k, v in truth.items()}
    ref, _ = _crashed(krash5, {"frame": hb.laws.Variation(**kw)}, tmp_path / "ref")
    problem = make_problem(krash5, hb.read_run(ref), variables={"frame": kinds})
    assert problem.groups == list(truth)
    res = identify(problem, workers=2, out=tmp_path / "out", report=False)
    for label, v in truth.items():
        assert res.x_dict[label] == pytest.approx(v, rel=5e-3, abs=1e-4)
    with open(tmp_path / "out" / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r[f"x:{label}"]) for r in rows[:1] for label in truth] == [1.0, 0.0] if "frame.onset" in truth \
        else [1.0, 1.0]
    again = identify(problem, workers=2, out=tmp_path / "out", resume=True, report=False)
    assert np.array_equal(again.x, res.x) and again.simulations["simulated"] == 0


def test_variables_and_their_bounds_are_checked_before_anything_runs(krash5, tmp_path):
    ref, _ = _crashed(krash5, {}, tmp_path / "ref")
    reference = hb.read_run(ref)
    with pytest.raises(InputError, match=r"variables.frame\[0\]: 'shift' is not allowed; allowed: 'force', 'onset'"):
        make_problem(krash5, reference, variables={"frame": ["shift"]})
    # the firewall's k is its curve's steepest slope, but a free-negative law unloads softer as a rebound law
    assert make_problem(krash5, reference, variables={"firewall": ["unloading"]}).lower[0] == 0.5
    with pytest.raises(InputError, match="dead space") as e:  # no clearance to take away
        make_problem(krash5, reference, variables={"frame": ["onset"]}, bounds={"frame.onset": [-0.01, 0.02]})
    assert e.value.key == "bounds" and "frame.onset = -0.01" in e.value.message
    p = make_problem(krash5, reference, variables={"firewall": ["onset"]}, bounds={"firewall.onset": [-0.02, 0.02]})
    assert p.scales(p.vector({"firewall.onset": -0.015})) == {"firewall.onset": -0.015}  # 125 mm of clearance
    assert p.describe()["bounds"] == {"firewall.onset": [-0.02, 0.02]} and p.describe()["variables"] == {
        "firewall.onset": "onset"}


def test_an_objective_at_cfc20_filters_model_and_reference_alike(krash5, tmp_path):
    """filter = "CFC20": the reference acceleration is the J211 2-pole Butterworth at 2.0775·20 Hz,
    forward and backward over an inverted-mirror padding of 3 cutoff periods (scipy's butter and
    filtfilt, the padding J211's implementations use, signals.cfc_filter's docstring), F at the truth is 0 as
    at CFC60, and the ratings stay on CFC60: the truth rates 1, the raw model below."""
    from scipy.signal import butter, filtfilt
    truth = {"frame": hb.laws.Variation(force=0.95, onset=0.005)}
    ref, true_run = _crashed(krash5, truth, tmp_path / "ref")
    reference = hb.read_run(ref)
    problem = make_problem(krash5, reference, variables={"frame": ["force", "onset"]}, filter="CFC20")
    target = problem.targets["cg"]
    raw = reference["cg: acceleration x"].to_si()
    b, a = butter(2, 2.0775 * 20, fs=1 / raw.dt)
    pad = min(int(np.ceil(3 / (20 * raw.dt))), raw.values.size - 1)
    expected = np.interp(true_run.time[target.index], raw.time, filtfilt(b, a, raw.values, padtype="odd", padlen=pad))
    np.testing.assert_allclose(target.acc, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    assert objective(problem, measures(true_run, problem.targets)) < 1e-6
    assert problem.describe()["filter"] == "CFC20"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw_run = hb.CrashModel(krash5).run({})
    assert ratings(problem, true_run)["cg"]["overall R"] == pytest.approx(1.0, abs=1e-3)
    assert ratings(problem, raw_run)["cg"]["overall R"] < 0.9
    fit = attainable(problem, true_run, ratings(problem, true_run))["cg"]
    assert fit["class"] == "CFC20" and fit["ceiling"]["overall R"] < 0.95  # the lumped car's sharp pulse
    assert fit["share above the class"] > 1e3  # the truth's CFC60 error is ~0: all of it is above the class


def test_the_report_rates_every_accelerometer_initial_and_identified(krash5, tmp_path):
    ref, _ = _crashed(krash5, {"frame": hb.laws.Variation(force=0.95, onset=0.005)}, tmp_path / "ref")
    problem = make_problem(krash5, hb.read_run(ref), variables={"frame": ["force", "onset"]})
    res = identify(problem, workers=2, out=tmp_path / "out")
    r = json.loads((tmp_path / "out" / "result.json").read_text())
    assert r["ratings"]["initial"]["cg"]["overall R"] < 0.9 < r["ratings"]["identified"]["cg"]["overall R"]
    assert r["attainable"]["cg"]["ceiling"]["overall R"] == 1.0 and r["attainable"]["cg"]["class"] == "CFC60"
    assert res["attainable"]["cg"]["of the ceiling"] == pytest.approx(r["ratings"]["identified"]["cg"]["overall R"])
    assert "## ISO/TS 18571 ratings" in (tmp_path / "out" / "tables.md").read_text()


@needs_10146
def test_the_worked_case_against_test_10146_reads_as_its_comments_say():
    """vehicles/gcm/identify_10146.toml: the three fitted channels, CFC20, the split groups with
    their onsets and the rebound-capable unloading, the crossmembers' velocity bounds only."""
    from hingebody.identification.spec_reader import load_spec, problem_from_spec
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem, run, _ = problem_from_spec(load_spec(ROOT / "vehicles" / "gcm" / "identify_10146.toml"))
    assert {a: t.reference for a, t in problem.targets.items()} == {
        "crossmember_left": "093", "crossmember_right": "094", "engine_top": "095"}
    assert {t.cfc for t in problem.targets.values()} == {20} and run["method"] == "global"
    assert run["search"].name == "de" and run["search"].rounds == 1
    kinds = {v.label: v.kind for v in problem.variables}
    assert kinds["rails.unloading"] == "unloading" and kinds["firewall.onset"] == "onset" and len(kinds) == 12
    assert problem.scales(problem.lower)["firewall.onset"] == -0.03125  # 150 mm of clearance to take from
    assert [c.accelerometer for c in problem.constraints] == ["crossmember_left", "crossmember_right"]


def test_a_strategy_registered_in_a_test_identifies_from_the_spec_and_the_api(far, krash5_file, tmp_path,
                                                                             toy_strategy):
    """Issue 31 §3: a strategy registered outside the package is a name in a spec's [search] (its
    settings as [search] keys) and an options object in the API; the phase it runs is reported."""
    options_cls, calls = toy_strategy
    ref, problem, _, _, _ = far
    spec = tmp_path / "spec.toml"
    spec.write_text(f'vehicle = "{krash5_file}"\nreference = "{ref}"\ngroups = ["firewall", "frame"]\n'
                    '[search]\nglobal = true\nstrategy = "toy"\npoints = 5\npolish = 1\nrounds = 1\n')
    _, run, _ = problem_from_spec(load_spec(spec))
    assert run["method"] == "global" and run["search"].strategy == options_cls(points=5)
    res = identify(problem, method="global", search=SearchOptions(strategy=options_cls(points=5), polish=1, rounds=1),
                   workers=2, report=False)
    assert res["global"]["strategy"] == "toy" and res["global"]["message"] == "toy" and calls == [6]


def test_the_identifications_pictures_are_readable_and_show_its_phases(far, krash5, drawn, tmp_path):
    """The global run's pictures redrawn from its folder: within A4 at 150 dpi, axes with units,
    legend entries that draw something; the history shows every simulation of history.csv with the
    screen phase and the polishes shaded; candidates.png has no entry for basins it does not draw;
    the reference (a run folder) has a barrier force, so the identification has barrier_force.png."""
    from hingebody.identification import plots
    _, problem, _, glob, out = far
    plots.plot_history(glob, tmp_path / "objective_history.png", problem, out / "history.csv")
    plots.plot_candidates(glob, problem, out / "history.csv", tmp_path / "candidates.png")
    model = hb.CrashModel(krash5)
    initial, identified = model.run(glob.x0_dict), model.run(glob.x_dict)
    for a, t in problem.targets.items():
        plots.plot_accelerometer(a, t, initial, identified, problem, tmp_path / f"model_vs_reference_{a}.png",
                                 glob.get("ratings"))
    plots.accelerometer_sheet(problem, initial, identified, tmp_path / "model_vs_reference.png", glob.get("ratings"))
    plots.plot_curves(problem, glob.x_dict, tmp_path / "hinge_curves.png")
    for name, (fig, png) in drawn.items():
        readable(fig, png, name)
    history = drawn["objective_history.png"][0]
    with open(out / "history.csv") as fh:
        rows = sum(1 for _ in fh) - 1
    assert len(history.axes[0].lines[0].get_xdata()) == rows
    legend = [t.get_text() for t in history.legends[0].get_texts()]
    assert "global phase (screen)" in legend and "SQP polish" in legend
    candidates = [t.get_text() for t in drawn["candidates.png"][0].legends[0].get_texts()]
    assert any(t.startswith("basins") for t in candidates) == (len(glob.basins) > 1)
    if "ratings" in glob:
        r = glob["ratings"]["identified"]["cg"]["overall R"]
        assert f"{r:.3f}" in drawn["model_vs_reference_cg.png"][0].axes[0].get_title()
    assert (out / "barrier_force.png").is_file() and (out / "model_vs_reference.png").is_file()
