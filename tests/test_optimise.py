"""The optimisers on closed-form problems, where the answer is known (no simulation involved):
the SQP's local model and subproblem on traces exactly linear in the factors, the SQP on an
analytic F, and the global phase on a multi-modal and a constrained function."""

from __future__ import annotations

import numpy as np
import pytest

from hingebody.identify.objective import OBJECTIVE_FACTOR
from hingebody.identify.optimisers import Bound, Options, Point, Traces, solve
from hingebody.identify.optimisers.sqp import Model, subproblem

T = np.linspace(0.0, 0.1, 200)
SHAPES = np.stack([np.sin(40 * T), np.cos(25 * T) * T * 30, 1 - np.exp(-30 * T)])  # three groups' traces


REF_ACC = 200.0 * np.sin(30 * T)  # the reference whose RMS sets ε
EPS = 0.02 * np.sqrt(np.mean(np.square(REF_ACC)))  # 2 % of the reference's RMS, as Eq. 3.1's rounding
VEL_EPS = 1e-3 * np.sqrt(np.mean(np.square(10.0 - 100 * T)))


def _linear_case(x_true, v_true, x):
    """Acceleration residuals A·(x − x_true) and velocity residuals B·(x − v_true), exactly linear."""
    A = 100.0 * SHAPES.T
    B = np.zeros((T.size, len(x)))
    B[:, 0] = 2.0 * SHAPES[0]

    def run(p):
        r = {"acceleration": A @ (p - x_true), "velocity": B @ (p - v_true)}
        m = {"velocity error: cg": float(np.abs(r["velocity"]).sum())}
        traces = Traces(r["acceleration"], np.full(T.size, EPS), OBJECTIVE_FACTOR,
                        {"velocity error: cg": (r["velocity"], np.full(T.size, VEL_EPS))})
        return Point(np.array(p), OBJECTIVE_FACTOR * float(np.abs(r["acceleration"]).sum()), m, traces=traces), \
            {"cg": r}

    h = 1e-3
    points = [x] + [x + h * e for e in np.eye(len(x))]
    pts = [run(p)[0] for p in points]
    return pts, np.full(len(x), h), run


def test_one_step_lands_on_the_zero_residual_factors():
    x_true = np.array([0.9, 1.15, 0.85])
    pts, steps, _ = _linear_case(x_true, x_true, np.ones(3))
    model = Model([], pts, steps)
    st = subproblem(model, np.full(3, -0.5), np.full(3, 0.5), "slsqp")
    assert 1 + st.d == pytest.approx(x_true, abs=1e-4)
    # at r = 0 every sample sits inside the rounding: r²/2ε + ε/2 = ε/2, ε = 2 % of the reference's RMS
    eps = 0.02 * np.sqrt(np.mean(np.square(REF_ACC)))
    assert st.f == pytest.approx(OBJECTIVE_FACTOR * T.size * eps / 2, rel=1e-3)


def test_trust_region_bounds_the_step():
    x_true = np.array([0.9, 1.15, 0.85])
    pts, steps, _ = _linear_case(x_true, x_true, np.ones(3))
    st = subproblem(Model([], pts, steps), np.full(3, -0.05), np.full(3, 0.05), "slsqp")
    assert np.max(np.abs(st.d)) <= 0.05 + 1e-12
    assert np.sign(st.d) == pytest.approx(np.sign(x_true - 1))


@pytest.mark.parametrize("method", ["slsqp", "trust-constr"])
def test_velocity_constraint_holds_the_step_where_the_closed_form_says(method):
    """Acceleration wants the first factor at 1.2; its velocity error |x₁ − 0.8|·Σ|b| (the velocity
    residual depends on x₁ only) is bounded by f*, so the optimum is x₁ = 0.8 + f*/Σ|b|."""
    x_true, v_true = np.array([1.2, 1.0, 1.0]), np.array([0.8, 1.0, 1.0])
    x = np.array([0.9, 1.0, 1.0])  # feasible: the velocity error is 0.1·Σ|b| here
    pts, steps, run = _linear_case(x_true, v_true, x)
    b = np.abs(2.0 * SHAPES[0]).sum()
    f_star = 0.25 * b  # x₁ ≤ 1.05
    model = Model([Bound("velocity error: cg", upper=f_star)], pts, steps)
    st = subproblem(model, np.full(3, -0.5), np.full(3, 0.5), method)
    assert (x + st.d)[0] == pytest.approx(0.8 + f_star / b, abs=2e-3)
    _, actual = run(x + st.d)
    assert np.abs(actual["cg"]["velocity"]).sum() == pytest.approx(f_star, rel=0.01)


def _analytic(f, calls: list | None = None):
    """The batch callable of an analytic F (no traces: the SQP builds its quasi-Newton model)."""
    def fun(points, traces=False):
        if calls is not None:
            calls.extend(tuple(p) for p in points)
        return [Point(np.array(p), f(np.asarray(p))) for p in points]
    return fun


def test_quasi_newton_model_finds_a_known_minimum_without_traces():
    """Rotated valley with its minimum at (1.3, 0.7): the objective's-values model (damped BFGS)."""
    def f(x):
        u, v = x[0] - 1.3, x[1] - 0.7
        return 1.0 + u * u + 10.0 * v * v + 5.0 * u * v
    res = solve(_analytic(f), np.ones(2), np.full(2, 0.1), np.full(2, 2.0), 1e-4, [], Options(tol_fun=1e-8))
    assert res.x == pytest.approx([1.3, 0.7], abs=2e-3)
    assert res.fun == pytest.approx(1.0, abs=1e-5)
