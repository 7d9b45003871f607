"""The design variables as objects: bounds and steps in both units, and the standard errors landing on them."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

import hingebody as hb
from hingebody.identification import make_problem
from hingebody.identification.identifiability import identifiability
from hingebody.identification.parameters import Parameters
from hingebody.identification.variables import Variable

from .conftest import ROOT

KRASH4 = ROOT / "vehicles" / "krash" / "model4.toml"


def test_bounds_and_values_in_the_users_units_and_the_optimisers():
    """An onset δ is u = 1 + δ/0.0625 to the optimiser (docs/identification.md): −31.25 mm is 0.5, 50 mm is 1.8."""
    p = Parameters.of([Variable("frame"), Variable("frame", "onset")], [0.1, -0.03125], [2.0, 0.05], [0.01, 0.02])
    assert p["frame.onset"].min == -0.03125 and p["frame.onset"].value == 0.0 and p["frame"].value == 1.0
    assert p.lower.tolist() == [0.1, 0.5] and p.upper.tolist() == [2.0, 1.8] and p.steps.tolist() == [0.01, 0.02]
    fit = p.fitted([1.25, 1.4], [1.0, 1.0], {"frame": 0.01, "frame.onset": 0.002})
    assert fit["frame"].value == 1.25 and fit["frame.onset"].value == pytest.approx(0.025)  # 0.4 · 62.5 mm
    assert fit["frame.onset"].init_value == 0.0 and fit["frame.onset"].stderr == 0.002
    assert list(p.subset(["frame.onset", "frame"])) == ["frame.onset", "frame"]
    assert json.loads(json.dumps(fit.to_json()))["frame.onset"]["stderr"] == 0.002
    assert "frame.onset  0.025" in fit.pretty()


def test_a_problems_parameters_are_the_bounds_and_steps_it_was_made_with(tmp_path):
    car = hb.load_vehicle(KRASH4)
    folder = tmp_path / "ref"
    from hingebody.run_writer import write_run
    write_run(hb.CrashModel(car).run(), car, folder, pictures=False)
    problem = make_problem(car, folder, groups=["frame"], variables={"frame": ["force", "onset"]},
                           bounds={"frame": [0.5, 1.5], "frame.onset": [0.005, 0.02]}, fd_step=0.01,
                           fd_steps={"onset": 0.03})
    p = problem.parameters
    assert list(p) == problem.groups == ["frame", "frame.onset"]
    assert (p["frame"].min, p["frame"].max, p["frame.onset"].min, p["frame.onset"].max) == (0.5, 1.5, 0.005, 0.02)
    assert problem.lower.tolist() == [0.5, 1 + 0.005 / 0.0625] and problem.upper.tolist() == [1.5, 1 + 0.02 / 0.0625]
    assert problem.steps.tolist() == [0.01, 0.03] and [p["frame"].kind, p["frame.onset"].kind] == ["force", "onset"]
    assert problem.describe()["bounds"] == {"frame": [0.5, 1.5], "frame.onset": [0.005, 0.02]}


def test_the_standard_errors_are_those_of_a_straight_line_fit():
    """Residuals linear in the two variables (r = a·t + b − y, y a noisy line): at the least-squares
    optimum the Gauss–Newton standard errors are the textbook ones of a fitted line's slope and intercept,
    s/√Σ(t − t̄)² and s·√(1/m + t̄²/Σ(t − t̄)²) with s² = RSS/(m − 2)."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 400)
    y = 1.2 * t + 0.9 + rng.normal(0.0, 0.05, t.size)
    (a, b), *_ = np.linalg.lstsq(np.column_stack([t, np.ones_like(t)]), y, rcond=None)
    s = np.sqrt(np.sum((a * t + b - y) ** 2) / (t.size - 2))
    sxx = np.sum((t - t.mean()) ** 2)
    expected = {"slope": s / np.sqrt(sxx), "intercept": s * np.sqrt(1 / t.size + t.mean() ** 2 / sxx)}

    params = Parameters.of([Variable("slope"), Variable("intercept")], [0.1, 0.1], [3.0, 3.0], [1e-3, 1e-3])
    problem = SimpleNamespace(parameters=params, steps=params.steps, lower=params.lower, upper=params.upper,
                              n=2, groups=list(params), targets={"cg": None}, fd_step=1e-3, noise=None,
                              deltas=lambda d: dict(zip(params, map(float, d))))

    class Linear:
        def residual_traces(self, points):
            r = [{"cg": {q: x[0] * t + x[1] - y for q in ("acceleration", "velocity", "displacement")}}
                 for x in points]
            return [SimpleNamespace(failed=False, status="ok")] * len(points), r
    x = np.array([a, b])
    out = identifiability(problem, Linear(), x)
    se = out["acceleration"]["standard error"]
    assert se["slope"] == pytest.approx(expected["slope"], rel=1e-4)
    assert se["intercept"] == pytest.approx(expected["intercept"], rel=1e-4)
    fit = params.fitted(x, np.ones(2), se)
    assert fit["slope"].stderr == se["slope"] and fit["slope"].value == a
