"""Calibration (issue 9, seed 000): normalised error and hybrid objective against hand computations,
differential evolution on an analytic constrained problem, the lumped GCM substitute against the GCM's
own data, multi-model calibration recovering known factors, R², resume after SIGKILL.

The calibration proofs use the KRASH model 4 car (100 ms, 0.2 ms step): its "detailed" reference is the same car
with the rails' curve, unloading and densification stiffnesses ×1.15 and the firewall spring ×0.85
written into its file, so the calibration factors to find are (firewall 0.85, frame 1.15) whatever
the design factors of a variant.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import hingebody as hb
from hingebody.errors import InputError
from hingebody.files import json_ready
from hingebody.calibration import load_calibration
from hingebody.identification import DEOptions, evolve
from hingebody.calibration.report import r2_table
from hingebody.calibration.procedure import calibrate
from hingebody.identification.objective_normalised import make_criterion
from hingebody.identification.problem import Target
from hingebody.calibration.variants import with_mass
from hingebody.identification.arrays import ArrayCriterion
from hingebody.units import G0

from .conftest import ROOT, kill_after_lines, readable

KRASH4 = ROOT / "vehicles" / "krash" / "model4.toml"
TRUE = {"firewall": 0.85, "frame": 1.15}


# ---------------------------------------------------------------- objectives by hand
class _Result:
    def __init__(self, channels, hinges):
        self.channels, self.hinges = channels, hinges

    def __getitem__(self, key):
        return self.channels[key]


def _case():
    """Two accelerometers on a 1 kHz grid; the model's acceleration is the reference + 0.1 g,
    its velocity 1.1 times, its displacement 0.9 times the reference; a hinge 'dash' ends at 12 mm
    against a reference of 15 mm."""
    t = np.linspace(0.0, 0.1, 101)
    refs = {"A": (-300 * np.sin(np.pi * t / 0.1), 15 * np.cos(np.pi * t / 0.2), 0.5 * np.sin(np.pi * t / 0.2)),
            "B": (-200 * np.sin(np.pi * t / 0.1), 15 * np.cos(np.pi * t / 0.2), 0.8 * np.sin(np.pi * t / 0.2))}
    idx = np.arange(t.size)
    targets = {a: Target(a, a, idx, acc, vel, disp, False) for a, (acc, vel, disp) in refs.items()}
    ch = {}
    for a, (acc, vel, disp) in refs.items():
        ch[f"{a}: acceleration x CFC60 [g]"] = (acc + 0.1 * G0) / G0
        ch[f"{a}: velocity x [m/s]"] = 1.1 * vel
        ch[f"{a}: displacement x [m]"] = 0.9 * disp
    dash = np.full(t.size, 0.012)
    return t, refs, targets, _Result(ch, {"dash": {"deformation [m]": dash}})


def _rms_over_window(t, y):
    return np.sqrt(np.trapezoid(y ** 2, t) / (t[-1] - t[0]))


def test_normalised_error_and_hybrid_objective_by_hand():
    t, refs, targets, result = _case()
    spec = {"kind": "hybrid", "beta": 0.3, "peak": "A", "intrusion": {"firewall": "dash"},
            "gamma": {"peak": 2.0, "firewall": 0.5}, "reference": {"intrusion [m]: firewall": 0.015}}
    c = make_criterion(spec, targets, t, {"A": 1.0, "B": 1.0})
    m = c.measures(result)
    # Eq. 24 (RMS form): constant 0.1 g offset over the window, normalised by the peak |a|
    assert m["seed 000 error acceleration: A"] == pytest.approx(0.1 * G0 / 300.0, rel=1e-12)
    assert m["seed 000 error acceleration: B"] == pytest.approx(0.1 * G0 / 200.0, rel=1e-12)
    # velocity: 10 % of the reference's RMS over its peak (15 m/s)
    assert m["seed 000 error velocity: A"] == pytest.approx(0.1 * _rms_over_window(t, refs["A"][1]) / 15.0, rel=1e-12)
    # Eq. 27: displacement normalisers sqrt(0.5 * 0.8) for A, sqrt(0.8 * 0.8) for B
    for a, peak in (("A", 0.5), ("B", 0.8)):
        expected = 0.1 * _rms_over_window(t, refs[a][2]) / np.sqrt(peak * 0.8)
        assert m[f"seed 000 error displacement: {a}"] == pytest.approx(expected, rel=1e-12)
    # Eq. 26 with equal weights, Eq. 29-31, Eq. 28
    e = [m[f"seed 000 error {q}: {a}"] for a in "AB" for q in ("acceleration", "velocity", "displacement")]
    phi = np.sqrt(np.mean(np.square(e)))
    psi0 = (300.0 - (300.0 + 0.1 * G0)) / 300.0  # peak of |a| grows by the offset
    psi1 = (0.015 - 0.012) / 0.015
    psi = np.sqrt(2.0 * psi0 ** 2 + 0.5 * psi1 ** 2)
    assert c.phi(m) == pytest.approx(phi, rel=1e-12)
    assert c.psi(m) == pytest.approx(psi, rel=1e-9)
    assert c.value(m) == pytest.approx(np.sqrt(0.3 * phi ** 2 + 0.7 * psi ** 2), rel=1e-9)
    # §4.3: below 100 % deviation every e stays below 1
    assert max(e) < 1.0
    # several models: the L2 norm of the per-model values (Eq. 28)
    arr = ArrayCriterion({"one": _problem_with(c), "two": _problem_with(c)})
    merged = {f"{n} | {k}": v for n in ("one", "two") for k, v in m.items()}
    assert arr.value(merged) == pytest.approx(np.sqrt(2.0) * c.value(m), rel=1e-12)


def test_intrusion_floor_keeps_a_small_intrusion_from_dominating():
    # the model ends at 12 mm; a reference of 4.5 mm gives Eq. 31 as printed (4.5 - 12) / 4.5 = -1.67,
    # with a 50 mm floor (4.5 - 12) / 50 = -0.15; a reference of 0 is refused without the floor and
    # rates -12 / 50 with it; a reference above the floor is Eq. 31 unchanged
    t, _, targets, result = _case()
    for ref, floor, expected in ((0.0045, None, (0.0045 - 0.012) / 0.0045), (0.0045, "50 mm", -0.0075 / 0.05),
                                 (0.0, 0.05, -0.012 / 0.05), (0.08, "50 mm", (0.08 - 0.012) / 0.08)):
        spec = {"kind": "hybrid", "peak": "A", "intrusion": {"firewall": "dash"},
                "reference": {"intrusion [m]: firewall": ref}} | ({"intrusion_floor": floor} if floor else {})
        c = make_criterion(spec, targets, t, {})
        assert c.psi_terms(c.measures(result))["firewall"] == pytest.approx(expected, rel=1e-12)
    with pytest.raises(InputError, match="intrusion_floor"):
        make_criterion({"kind": "hybrid", "peak": "A", "intrusion": {"firewall": "dash"},
                        "reference": {"intrusion [m]: firewall": 0.0}}, targets, t, {})
    with pytest.raises(InputError, match="length"):
        make_criterion({"kind": "hybrid", "intrusion_floor": "50 kg"}, targets, t, {})


def test_r2_bootstrap_intervals_by_construction():
    # 20 variants: the multi-model predictions are exact, the single-model ones off by ±3 in turn;
    # R² by hand, the exact one's interval is [1, 1], and multi beats single in every draw
    y = np.linspace(20.0, 60.0, 20)
    rows = [{"variant": f"v{i}", "set": "validation", "calibration": lab, "target": "peak", "reference": y[i],
             "predicted": y[i] + {"multi": 0.0, "single": 3.0 * (-1) ** i, "uncalibrated": 5.0}[lab]}
            for i in range(20) for lab in ("uncalibrated", "single", "multi")]
    r2 = r2_table(rows)["peak"]
    expected = 1.0 - 20 * 9.0 / np.sum((y - y.mean()) ** 2)
    assert r2["single"]["R2"] == pytest.approx(expected, rel=1e-12) and r2["multi"]["R2"] == 1.0
    assert r2["multi"]["R2 95 % interval"] == [1.0, 1.0]
    lo, hi = r2["single"]["R2 95 % interval"]
    assert lo < expected < hi < 1.0
    diff = r2["multi - single"]
    assert diff["R2 difference"] == pytest.approx(1.0 - expected) and diff["95 % interval"][0] > 0
    assert diff["share of draws multi > single"] == 1.0


def _problem_with(criterion):
    class P:
        pass
    p = P()
    p.criterion = criterion
    return p


def test_objective_spec_mistakes_are_one_line_errors():
    t, _, targets, _ = _case()
    for spec, match in (({"kind": "hybrid", "beta": 1.5}, "beta"), ({"kind": "l3"}, "allowed"),
                        ({"kind": "hybrid", "peak": "C"}, "peak accelerometer"),
                        ({"kind": "hybrid", "intrusion": {"fw": "dash"}}, "no reference intrusion"),
                        ({"kind": "hybrid", "gamma": {"nope": 1}}, "gamma")):
        with pytest.raises(InputError, match=match) as e:
            make_criterion(spec, targets, t, {})
        assert "\n" not in str(e.value)
    eq31 = make_criterion("l1-acceleration", targets, t, {"A": 2.0, "B": 1.0})  # seed 001 Eq. 3.1, the default
    assert eq31.value({"acceleration error: A": 3e4, "acceleration error: B": 1e4}) == pytest.approx(1e-4 * 7e4)
    assert eq31.describe() == {} and make_criterion(None, targets, t, {}).kind == "l1-acceleration"


# ---------------------------------------------------------------- differential evolution
def test_de_population_is_np_and_the_penalty_finds_the_constrained_minimum():
    """min (x−2)² + (y−1)² subject to x + y ≤ 2: the analytic optimum is (1.5, 0.5)."""
    sizes = []

    def batch(points):
        sizes.append(len(points))
        out = []
        for x, y in points:
            out.append(((x - 2) ** 2 + (y - 1) ** 2, max(0.0, (x + y - 2) / 2)))
        return out
    opts = DEOptions(generations=60, seed=3, penalty=100.0, tol=1e-8)
    res = evolve(batch, np.array([-3.0, -3.0]), np.array([3.0, 3.0]), opts)
    assert 48 in sizes  # the initial population: NP points, whatever the dimension
    assert res.x == pytest.approx([1.5, 0.5], abs=0.03)
    assert res.maxcv < 0.01
    again = evolve(batch, np.array([-3.0, -3.0]), np.array([3.0, 3.0]), opts)
    np.testing.assert_array_equal(again.x, res.x)  # the seed makes it reproducible


# ---------------------------------------------------------------- the shipped substitute
def test_lumped_gcm_is_built_from_the_gcm_data():
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    sub = hb.load_vehicle(ROOT / "vehicles" / "gcm_lumped")
    assert sub.mass == pytest.approx(gcm.mass)  # 1,719 kg
    assert sub.body("engine").mass == gcm.body("engine").mass
    assert sub.body("rear_body").mass > 0.75 * gcm.mass
    gcurve = {law.curve.name: law.curve for j in gcm.joints for law in j.laws} | \
             {c.law.curve.name: c.law.curve for c in gcm.contacts}
    scurve = {law.curve.name: law.curve for j in sub.joints for law in j.laws} | \
             {c.law.curve.name: c.law.curve for c in sub.contacts}
    for element, (source, members) in {"rails": ("rail_crush", 2), "crash_boxes": ("crash_box", 2),
                                       "bumper_local": ("bumper_local", 5), "engine_front": ("engine_front", 4),
                                       "subframe": ("subframe_crush", 1), "dash": ("dash", 1)}.items():
        np.testing.assert_allclose(scurve[element].f, members * gcurve[source].f, rtol=1e-12)
        np.testing.assert_allclose(scurve[element].x, gcurve[source].x, rtol=1e-12)


def test_component_substitute_has_the_mean_crush_forces_not_the_shapes():
    # vehicles/gcm_lumped_component: each crush element a plateau at the GCM-sum curve's mean force
    # over its stroke (trapezoidal energy / stroke, computed here), the rise no steeper than its
    # unloading stiffness; the same nodes, masses and tables as gcm_lumped
    summed = hb.load_vehicle(ROOT / "vehicles" / "gcm_lumped")
    comp = hb.load_vehicle(ROOT / "vehicles" / "gcm_lumped_component")
    assert [(b.name, b.mass) for b in comp.bodies] == [(b.name, b.mass) for b in summed.bodies]
    laws = {j.name: j.laws[0] for j in comp.joints} | {c.name: c.law for c in comp.contacts}
    for name, law in ({j.name: j.laws[0] for j in summed.joints} | {c.name: c.law for c in summed.contacts}).items():
        mine = laws[name]
        if name in ("lower_front", "tyres", "engine_mounts_rails", "engine_mount_subframe"):
            np.testing.assert_array_equal(mine.curve.f, law.curve.f)  # stiffnesses and break forces kept
            continue
        mean = np.trapezoid(law.curve.f, law.curve.x) / (law.curve.x[-1] - law.curve.x[0])
        assert mine.curve.f[-1] == pytest.approx(mean, abs=50.0)  # rounded to 0.1 kN
        assert mine.curve.f[-1] == mine.curve.f[1] and mine.curve.f[0] == 0.0 and mine.curve.x[-1] == law.curve.x[-1]
        assert mine.curve.f[1] / mine.curve.x[1] <= mine.unloading_stiffness * (1 + 1e-9)
        if name in ("rails", "crash_boxes"):
            assert max(law.curve.f) > 1.3 * mean  # the first peak is what the plateau leaves out


def test_test_mass_goes_to_the_rear_body():
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    heavy = with_mass(gcm, 1900.0)
    assert heavy.mass == pytest.approx(1900.0)
    assert heavy.body("rear_body").mass == pytest.approx(gcm.body("rear_body").mass + 181.0)
    assert heavy.body("engine").mass == gcm.body("engine").mass
    with pytest.raises(InputError, match="rear body"):
        with_mass(gcm, 100.0)


# ---------------------------------------------------------------- multi-model calibration on KRASH
SPEC = """
substitute = "krash.toml"
reference_vehicle = "krash_ref.toml"
groups = ["firewall", "frame"]
bounds = [0.5, 2.0]
accelerometers = ["cg"]
single = "nominal"
workers = 2
[objective]
kind = "hybrid"
beta = 0.5
peak = "cg"
intrusion = {firewall = "engine_firewall"}
[[variant]]
name = "nominal"
[[variant]]
name = "stiff"
factors = {frame = 1.2}
mass = 1100
[latin_hypercube]
n = 3
calibration = 0
seed = 2
factors = {frame = [0.8, 1.25], firewall = [0.8, 1.25]}
mass = [900.0, 1100.0]
[de]
population = 8
generations = 5
[options]
MaxFunEvals = 20
"""


def _vehicles(folder: Path) -> Path:
    src = KRASH4.read_text().replace('duration = "150 ms"', 'duration = "100 ms"\nstep = "0.2 ms"')
    src = src.replace('sample_rate = "10 kHz"', 'sample_rate = "5 kHz"')
    src = src.replace("\n[scenario.35mph]", '\n[vehicle.meta]\nrear_body = "car"\n\n[scenario.35mph]', 1)
    (folder / "krash.toml").write_text(src)
    parts = src.split("\n[[")
    for i, p in enumerate(parts):
        if p.startswith("hinge]]") and 'group = "frame"' in p:
            parts[i] = p.replace('"5e7 N/m"', '"5.75e7 N/m"').replace('"2e7 N/m"', '"2.3e7 N/m"')
    ref = "\n[[".join(parts)
    for a, b in (("[[0.0, 81603.0], [1.0, 81603.0]]", "[[0.0, 93843.45], [1.0, 93843.45]]"),
                 ("[[0.0, 0.0], [1.0, 175000.0]]", "[[0.0, 0.0], [1.0, 148750.0]]"),
                 ('unloading_stiffness = "175000 N/m"', 'unloading_stiffness = "148750 N/m"')):
        assert a in ref
        ref = ref.replace(a, b)
    (folder / "krash_ref.toml").write_text(ref)
    (folder / "spec.toml").write_text(SPEC)
    return folder / "spec.toml"


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("calibrate")
    spec = _vehicles(folder)
    cal, strategy, options, run = load_calibration(spec)
    out = folder / "out"
    return spec, cal, calibrate(cal, strategy=strategy, options=options, workers=2, out=out), out


def test_the_reference_is_the_substitute_at_the_true_factors(tmp_path):
    """The premise of the recovery: the reference file is the car scaled by TRUE."""
    _vehicles(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = hb.CrashModel(hb.load_vehicle(tmp_path / "krash_ref.toml")).run({"frame": 1.2})
        b = hb.CrashModel(hb.load_vehicle(tmp_path / "krash.toml")).run({"frame": 1.2 * 1.15, "firewall": 0.85})
    np.testing.assert_allclose(a["cg: velocity x [m/s]"], b["cg: velocity x [m/s]"], atol=1e-9)


def test_multi_model_calibration_recovers_the_true_factors(calibrated):
    _, cal, res, out = calibrated
    assert res.fun < 0.05 * res.fun0
    assert res.x_dict["frame"] == pytest.approx(TRUE["frame"], rel=0.01), res.x
    assert res.x_dict["firewall"] == pytest.approx(TRUE["firewall"], rel=0.05), res.x
    assert res.phase["x"]["frame"] == pytest.approx(TRUE["frame"], rel=0.05)  # DE alone, before the polish
    # the design variants were simulated as references and cached in the output folder
    for v in cal.variants:
        assert (out / "references" / v.name / "traces.csv").is_file()
        assert (out / "variants" / v.name / "history.csv").is_file()
    for f in ("result.json", "r2.json", "validation.csv", "tables.md", "iterations.csv",
              "predicted_vs_reference.png", "objective_history.png", "hinge_curves.png", "best/traces.csv"):
        assert (out / f).is_file(), f


def test_the_calibrated_substitute_is_a_vehicle_folder_with_the_reference_cars_laws(calibrated):
    """``vehicle/`` (multi-model) holds the substitute with its calibrated factors in its laws: the rails'
    curve and stiffnesses as the reference car's file has them (×1.15), the firewall spring ×0.85,
    within the recovery's 1 % and 5 %; ``vehicle_single/`` the single-model factors."""
    spec, cal, res, out = calibrated
    ref = hb.load_vehicle(spec.parent / "krash_ref.toml")
    car = hb.load_vehicle(out / "vehicle")
    assert car.meta["identified"]["x"] == pytest.approx(res.x_dict, rel=1e-12)
    for j, r in zip(car.joints, ref.joints):
        tol = 0.01 if j.group == "frame" else 0.05
        for law, ref_law in zip(j.laws, r.laws):
            np.testing.assert_allclose(law.curve(np.linspace(0, 1, 11)), ref_law.curve(np.linspace(0, 1, 11)),
                                       rtol=tol)
            assert law.unloading_stiffness == pytest.approx(ref_law.unloading_stiffness, rel=tol), j.name
    single = hb.load_vehicle(out / "vehicle_single")
    frame = next(j for j in single.joints if j.group == "frame").laws[0]
    raw = next(j for j in cal.substitute.joints if j.group == "frame").laws[0]
    assert frame.curve.f.max() == pytest.approx(raw.curve.f.max() * res.single["x"]["frame"], rel=1e-12)


def test_validation_predictions_and_r2(calibrated):
    """R² from validation.csv by an independent formula (numpy), equal to r2.json; with the true
    factors representable, the multi-model predictions of unseen variants are within 1 %."""
    _, cal, res, out = calibrated
    with open(out / "validation.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["set"] == "validation"]
    assert {r["variant"] for r in rows} == {v.name for v in cal.of("validation")}
    r2 = json.loads((out / "r2.json").read_text())["validation"]
    for target in {r["target"] for r in rows}:
        for label in ("multi", "single"):
            sel = [r for r in rows if r["target"] == target and r["calibration"] == label]
            y = np.array([float(r["reference"]) for r in sel])
            f = np.array([float(r["predicted"]) for r in sel])
            expected = 1 - np.sum((y - f) ** 2) / np.sum((y - y.mean()) ** 2)
            assert r2[target][label]["R2"] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    multi = [r for r in rows if r["calibration"] == "multi"]
    assert max(abs(float(r["error [%]"])) for r in multi) < 1.0
    uncal = [r for r in rows if r["calibration"] == "uncalibrated"]
    assert max(abs(float(r["error [%]"])) for r in uncal) > 3.0  # the calibration had something to do


def test_the_calibrations_pictures_are_readable(calibrated, drawn, tmp_path):
    """The scatter of predicted against reference (seed 000 Fig. 15) and the objective's history,
    redrawn from the result: within A4 at 150 dpi, axes with units or counts, legends that draw."""
    from hingebody.calibration.report import plot_generations, plot_scatter
    _, _, res, out = calibrated
    plot_scatter(res, tmp_path / "predicted_vs_reference.png")
    plot_generations(res, tmp_path / "objective_history.png")
    for name, (fig, png) in drawn.items():
        readable(fig, png, name)
    assert (out / "model_vs_reference.png").is_file() and (out / "predicted_vs_reference.png").is_file()


def test_a_seeded_calibration_gives_the_same_numbers_serial_and_on_the_pool(tmp_path):
    # what could leak into a result: the order in which the pool's runs finish, a budget counted
    # in completions; the same spec, one worker against two, must give every number bit for bit
    spec = _vehicles(tmp_path)
    small = SPEC.replace("population = 8\ngenerations = 5", "population = 6\ngenerations = 2")
    spec.write_text(small.replace("MaxFunEvals = 20", "MaxFunEvals = 8").replace("n = 3\n", "n = 2\n"))
    cal, strategy, options, _ = load_calibration(spec)
    runs = [calibrate(cal, strategy=strategy, options=options, workers=w, out=tmp_path / f"w{w}", report=False)
            for w in (1, 2)]
    for key in ("x", "fun", "nfev", "predictions", "r2", "errors"):
        assert json.dumps(json_ready(runs[0][key])) == json.dumps(json_ready(runs[1][key])), key
    assert runs[0].single["x"] == runs[1].single["x"] and not np.array_equal(runs[0].x, runs[0].x0)  # and it moved


def test_resume_after_sigkill_ends_with_the_uninterrupted_x(calibrated, tmp_path):
    spec, _, res, _ = calibrated
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "hingebody.cli", "calibrate", str(spec), "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    history = out / "variants" / "nominal" / "history.csv"
    kill_after_lines(proc, history, 25)
    resumed = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    again = json.loads((out / "result.json").read_text())
    assert again["x"] == res.x_dict and again["single"]["x"] == res.single["x"]  # bit for bit
    assert again["simulations"]["replayed"] > 20


def test_two_variants_histories_swapped_are_refused(calibrated, tmp_path):
    """Issue 33: each variant's history carries the checks of its own problem (its mass, factors,
    reference): swapped, a resume refuses them instead of replaying one variant's F as the other's."""
    import shutil
    _, cal, _, out = calibrated
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    a, b = [d for d in sorted((copy / "variants").iterdir()) if (d / "history.csv").is_file()][:2]
    ha, hb_ = (a / "history.csv").read_bytes(), (b / "history.csv").read_bytes()
    (a / "history.csv").write_bytes(hb_)
    (b / "history.csv").write_bytes(ha)
    strategy, options = load_calibration(calibrated[0])[1:3]
    with pytest.raises(InputError, match=r"history.csv:row 2: this row was not written for this problem"):
        calibrate(cal, strategy=strategy, options=options, workers=2, out=copy, resume=True)


def test_calibration_spec_mistakes_are_one_line_errors(tmp_path):
    spec = _vehicles(tmp_path)
    for old, new, match in (("single = \"nominal\"", "single = \"nosuch\"", "single-model variant"),
                            ("[de]", "[de]\nmutation = 0.5", "unknown key"),
                            ("kind = \"hybrid\"", "kind = \"l1-acceleration\"", "normalised"),
                            ("calibration = 0", "calibration = 9", "between 0 and n")):
        spec.write_text(SPEC.replace(old, new))
        with pytest.raises(InputError, match=match) as e:
            load_calibration(spec)
        assert "\n" not in str(e.value) and str(spec) in str(e.value)
    proc = subprocess.run([sys.executable, "-m", "hingebody.cli", "calibrate", str(spec), "--out",
                           str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0, proc.stderr


def _one_element_problem(kind):
    from dataclasses import replace

    from hingebody.identification import make_problem
    from hingebody.readers import traces_from_result
    car = hb.load_vehicle(ROOT / "vehicles" / "one_element")
    sc = replace(car.scenario(), step=2e-4, sample_rate=5e3)  # half the CPU; a stiff-free single mass
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = traces_from_result(hb.CrashModel(car, sc).run({"front_structure": 0.8}))
    return make_problem(car, ref, scenario=sc, objective={"kind": kind, "beta": 0.5}, velocity=False)


def test_identify_with_the_normalised_objective(tmp_path):
    """Any identification problem can take seed 000's objective: the one-element car of seed 000
    §3.1 against itself at a known factor comes back to it, the history holding Eq. 24's terms."""
    from hingebody.identification import identify
    res = identify(_one_element_problem("normalised"), workers=1, out=tmp_path, report=False)
    assert res.x_dict["front_structure"] == pytest.approx(0.8, rel=0.01)
    assert res.fun < 0.05 * res.fun0
    with open(tmp_path / "history.csv") as fh:
        header = next(csv.reader(fh))
    assert "seed 000 error acceleration: B_pillar" in header


def test_de_finds_the_hybrid_optimum_the_sqp_misses(tmp_path):
    """The hybrid objective of the same problem is not convex: the window's CFC60 peak falls from
    38.0 g at 0.8 to 29.0 g at 1.0 and rises again (a stronger front stops the car earlier, seed
    000 §5), so Φ* falls from 1.0 towards 1.1 and the SQP from x₀ = 1 walks away from 0.8. DE
    (population 8, 4 generations) finds 0.8; its polish lands on it."""
    from hingebody.identification import DEOptions, SearchOptions, identify
    problem = _one_element_problem("hybrid")
    sqp = identify(problem, workers=1, report=False)
    assert abs(sqp.x_dict["front_structure"] - 0.8) > 0.1
    res = identify(problem, method="global", workers=1, out=tmp_path,
                   search=SearchOptions(strategy=DEOptions(population=8, generations=4), polish=1, seed=1))
    assert res["global"]["x"]["front_structure"] == pytest.approx(0.8, rel=0.05)
    assert res.x_dict["front_structure"] == pytest.approx(0.8, rel=0.01)
    assert res.fun < 0.05 * res.fun0
    with open(tmp_path / "history.csv") as fh:
        header = next(csv.reader(fh))
    assert "peak CFC60 [g]: B_pillar" in header and "seed 000 error displacement: B_pillar" in header


MULTI_SCENARIO_SPEC = """
substitute = "krash.toml"
groups = ["firewall", "frame"]
bounds = [0.5, 2.0]
accelerometers = ["cg"]
single = "at35"
workers = 2
[objective]
kind = "normalised"
peak = "cg"
[[variant]]
name = "at35"
reference = "test35"
scenario = "35mph"
map = {cg = "cg: acceleration x CFC60"}
[[variant]]
name = "at25"
reference = "test25"
scenario = "25mph"
map = {cg = "cg: acceleration x CFC60"}
[[variant]]
name = "at30"
set = "validation"
reference = "test30"
scenario = "30mph"
map = {cg = "cg: acceleration x CFC60"}
[de]
population = 8
generations = 5
[options]
MaxFunEvals = 20
"""


def test_one_model_against_several_tests_in_their_own_scenarios(tmp_path):
    """Seed 000's machinery on real-test-like data: one substitute calibrated against two "crash
    tests" at 35 and 25 mph at once (each a file whose mapped acceleration channel is all that is
    used, its velocity integrated from the test's speed), validated on a third at 30 mph. The
    tests are the reference car, whose frame is 1.15 and firewall 0.85 times the substitute's."""
    _vehicles(tmp_path)
    extra = '\n[scenario.25mph]\nspeed = "11.18 m/s"\n\n[scenario.30mph]\nspeed = "13.41 m/s"\n'
    for name in ("krash.toml", "krash_ref.toml"):
        text = (tmp_path / name).read_text()
        head, rest = text.split("\n[scenario.35mph]", 1)
        (tmp_path / name).write_text(head + extra.replace("\n\n[", '\nduration = "100 ms"\nstep = "0.2 ms"\n'
                                                         'sample_rate = "5 kHz"\n\n[')
                                     + 'duration = "100 ms"\nstep = "0.2 ms"\nsample_rate = "5 kHz"\n'
                                     + "\n[scenario.35mph]" + rest)
    ref = hb.load_vehicle(tmp_path / "krash_ref.toml")
    for mph in (35, 25, 30):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from hingebody.run_writer import write_run
            write_run(hb.CrashModel(ref, f"{mph}mph").run(), ref, tmp_path / f"test{mph}", pictures=False)
    (tmp_path / "spec.toml").write_text(MULTI_SCENARIO_SPEC)
    cal, strategy, options, _ = load_calibration(tmp_path / "spec.toml")
    res = calibrate(cal, strategy=strategy, options=options, workers=2, out=tmp_path / "out")
    assert res.x_dict["frame"] == pytest.approx(TRUE["frame"], rel=0.02), res.x
    assert res.x_dict["firewall"] == pytest.approx(TRUE["firewall"], rel=0.05), res.x
    assert res.fun < 0.1 * res.fun0


def test_a_strategy_registered_in_a_test_calibrates_from_the_spec_and_the_api(tmp_path, toy_strategy):
    """Issue 31 §3: a strategy registered outside the package is chosen by name in a calibration spec
    (its settings in a table named after it) and by its options in the API, and runs the phase."""
    options_cls, calls = toy_strategy
    spec = _vehicles(tmp_path)
    small = SPEC.replace("[de]\npopulation = 8\ngenerations = 5", "[toy]\npoints = 2").replace("n = 3\n", "n = 1\n")
    spec.write_text(small.replace("workers = 2\n", 'workers = 2\nstrategy = "toy"\npolish = false\n'))
    cal, strategy, options, run = load_calibration(spec)
    assert strategy == options_cls(points=2) and run["polish"] is False
    res = calibrate(cal, strategy=strategy, options=options, report=False, **run)
    assert res.phase["strategy"] == "toy" and res.polish is None and calls == [3, 3]  # multi, single
    res = calibrate(cal, strategy="toy", options=options, polish=False, report=False, workers=2)
    assert res.strategy == {"name": "toy", "options": {"points": 3}} and calls[-1] == 4
    spec.write_text(small.replace("workers = 2\n", 'workers = 2\nstrategy = "de"\n'))
    with pytest.raises(InputError, match="the settings of strategy 'toy', but strategy is 'de'") as e:
        load_calibration(spec)
    assert e.value.key == "toy"
