"""The optimisers on closed-form problems, where the answer is known (no simulation involved):
the SQP's local model and subproblem on traces exactly linear in the factors, the SQP on an
analytic F, and the global phase on a multi-modal and a constrained function."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from hingebody.identification.objective_l1 import OBJECTIVE_FACTOR
from hingebody.identification.optimisers import (Bound, DEOptions, Options, Point, ScreenOptions, SearchOptions,
                                                 SurrogateOptions, Traces, better, distinct, minimize, solve)
from hingebody.identification.optimisers import surrogate
from hingebody.identification.optimisers.sqp import Model, subproblem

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


RASTRIGIN_MIN = np.array([0.55, 1.45, 0.8])


def _rastrigin(x):
    """A bowl with cosine wells 0.5 apart (about 64 in the box): one global minimum, 0, at RASTRIGIN_MIN."""
    u = x - RASTRIGIN_MIN
    return float(np.sum(2.0 * u * u + 0.5 * (1.0 - np.cos(4.0 * np.pi * u))))


def test_local_sqp_ends_in_a_well_that_the_global_method_leaves():
    """From x₀ = 1 (0.45 off in two coordinates) the SQP ends in a neighbouring well. DE finds the
    global well for every seed tried; a 64-point screen can miss it (2 of 3 seeds find it)."""
    lo, hi = np.full(3, 0.1), np.full(3, 2.0)
    local = solve(_analytic(_rastrigin), np.ones(3), lo, hi, 1e-4, [], Options(tol_fun=1e-8))
    assert local.fun > 0.5
    found = {"screen": 0, "de": 0}
    for strategy in found:
        for seed in range(3):
            calls: list = []
            settings = ScreenOptions(points=64) if strategy == "screen" else DEOptions(generations=12)
            search = SearchOptions(strategy=settings, polish=3, seed=seed, box=1.0)
            phase, results = minimize(_analytic(_rastrigin, calls), np.ones(3), lo, hi, 1e-4, [], search,
                                      Options(tol_fun=1e-8))
            best = min(results, key=lambda r: r.fun)
            assert len(phase.candidates) == 4 and len(calls) < 2000  # x₀, then 3 distinct candidates
            if np.max(np.abs(best.x - RASTRIGIN_MIN)) < 1e-3:
                assert best.fun == pytest.approx(0.0, abs=1e-5)
                found[strategy] += 1
    assert found == {"screen": 2, "de": 3}


def test_global_method_finds_the_constrained_minimum_outside_the_starts_basin():
    """Two basins, F = min(|x − a|², |x − b|² + 0.5), a = (0.4, 0.4), b = (1.6, 1.2), under
    x₀ + x₁ ≥ 1.5: the constrained minimum is a's projection onto the line, (0.75, 0.75), F = 0.245
    — lower than b's 0.5, where a start near b stays."""
    a, b = np.array([0.4, 0.4]), np.array([1.6, 1.2])

    def fun(points, traces=False):
        return [Point(np.array(p), float(min(np.sum((p - a) ** 2), np.sum((p - b) ** 2) + 0.5)),
                      {"sum": float(p[0] + p[1])}) for p in points]
    bounds = [Bound("sum", lower=1.5)]
    lo, hi, x0 = np.full(2, 0.1), np.full(2, 2.0), np.array([1.7, 1.3])
    local = solve(fun, x0, lo, hi, 1e-4, bounds, Options(tol_fun=1e-9))
    assert local.x == pytest.approx(b, abs=1e-3)
    search = SearchOptions(strategy=DEOptions(generations=12), polish=3, box=1.0)
    _, results = minimize(fun, x0, lo, hi, 1e-4, bounds, search, Options(tol_fun=1e-9))
    best = min(results, key=lambda r: (r.maxcv > 1e-6, r.fun))
    assert best.x == pytest.approx([0.75, 0.75], abs=1e-3)
    assert best.fun == pytest.approx(0.245, abs=1e-5) and best.maxcv <= 1e-6


def test_candidates_are_distinct_and_basins_within_the_band():
    xs = [np.array([1.0, 1.0]), np.array([1.05, 1.0]), np.array([1.5, 1.0]), np.array([1.52, 1.1])]
    assert distinct(xs, np.zeros(2), np.full(2, 2.0), 3, 0.1) == [0, 2]  # 0.05/2 and 0.02/2 are within 0.1
    assert better((1.0, 0.0), (0.5, 0.1), 1e-6)  # feasible first, then F
    assert not better((1.0, 0.0), (0.5, 0.0), 1e-6)


def test_a_further_round_retraces_the_first_and_finds_the_well_that_the_first_missed():
    """A DE of 12 members over 3 generations misses the global well for seeds 2 and 3 (the polish
    ends 0.476 up, in a neighbouring well); rounds of 6 and 12 generations find it. The rounds
    retrace the first DE (every point of it is asked again: an evaluator's cache answers them), and a
    search that fits in its first round (seeds 0 and 1) does exactly what one round does."""
    lo, hi = np.full(3, 0.1), np.full(3, 2.0)

    def run(seed: int, rounds: int):
        calls: list = []
        search = SearchOptions(strategy=DEOptions(population=12, generations=3), polish=1, seed=seed, rounds=rounds,
                               box=1.0)
        _, results = minimize(_analytic(_rastrigin, calls), np.ones(3), lo, hi, 1e-4, [], search,
                              Options(tol_fun=1e-8), enough=lambda r: r.fun < 1e-6)
        return min(results, key=lambda r: r.fun), calls
    for seed in (2, 3):
        one, first = run(seed, 1)
        three, calls = run(seed, 3)
        assert one.fun > 0.4
        assert np.max(np.abs(three.x - RASTRIGIN_MIN)) < 1e-3 and three.fun == pytest.approx(0.0, abs=1e-6)
        asked = Counter(calls)  # the first DE's 12 × (1 + 3) points, asked again in rounds 2 and 3
        assert sum(asked[p] >= 3 for p in set(first)) >= 12 * (1 + 3)
    for seed in (0, 1):
        assert run(seed, 1)[1] == run(seed, 3)[1]


def test_the_first_fit_is_polished_on_to_a_finer_tolfun():
    """With TolFun 0.3 the polish that first gets F under 0.5 stops at F 0.068 in the global well;
    the refinement (TolFun 1e-3) goes on from there to 2.5e-4, at the well's floor."""
    lo, hi = np.full(3, 0.1), np.full(3, 2.0)
    search = SearchOptions(strategy=DEOptions(population=12, generations=3), polish=1, seed=0, box=1.0)
    phase, results = minimize(_analytic(_rastrigin), np.ones(3), lo, hi, 1e-4, [], search, Options(tol_fun=0.3),
                              enough=lambda r: r.fun < 0.5)
    fit, refined = results[-2:]
    assert refined.label == f"{fit.label}, refined" and phase["refined"] == 1
    assert fit.fun > 0.05 and refined.fun < 1e-3 and refined.x == pytest.approx(RASTRIGIN_MIN, abs=0.01)
    assert refined.iterations[0]["x"] == pytest.approx(fit.x)  # it starts where the fit ended
    unrefined = minimize(_analytic(_rastrigin), np.ones(3), lo, hi, 1e-4, [], replace(search, refine=None),
                         Options(tol_fun=0.3), enough=lambda r: r.fun < 0.5)[1]
    assert [r.label for r in unrefined] == [r.label for r in results[:-1]]


def test_the_surrogate_finds_the_global_well_from_a_hundred_points():
    """The radial-basis phase (96 points: 9 to start, then batches of 4) brings its best point into
    the global well of the Rastrigin-like bowl for 5 of 6 seeds (seed 1 ends in a neighbouring one,
    0.48 up), and the polish finds the well's floor, F 0; a longer run retraces a shorter one."""
    lo, hi = np.full(3, 0.1), np.full(3, 2.0)
    found = []
    for seed in range(6):
        calls: list = []
        search = SearchOptions(strategy=SurrogateOptions(points=96), polish=3, seed=seed, box=1.0)
        _, results = minimize(_analytic(_rastrigin, calls), np.ones(3), lo, hi, 1e-4, [], search,
                              Options(tol_fun=1e-8))
        best = min(results, key=lambda r: r.fun)
        assert len(calls) < 500
        if np.max(np.abs(best.x - RASTRIGIN_MIN)) < 1e-3:
            assert best.fun == pytest.approx(0.0, abs=1e-5)
            found.append(seed)
    assert found == [0, 2, 3, 4, 5]
    short, long = [], []
    for n, calls in ((40, short), (80, long)):
        surrogate.msrs(lambda ps, c=calls: [(c.append(tuple(p)) or _rastrigin(np.asarray(p)), 0.0) for p in ps],
                         lo, hi, n, seed=0, x0=np.ones(3))
    assert len(short) == 40 and long[:40] == short


def test_options_take_seed_001s_names_and_scipys():
    """Issue 32 §5: Table 2's names (TolFun, MaxIter, …) and scipy's spellings (ftol, maxiter, …) set
    the same fields; an unknown one is refused, listing both."""
    from hingebody.errors import InputError
    from hingebody.identification.optimisers.sqp import Options
    a = Options().with_names({"TolFun": 1e-3, "TolX": 0.2, "TolCon": 1e-5, "MaxIter": 7, "MaxFunEvals": 30})
    b = Options().with_names({"ftol": 1e-3, "xtol": 0.2, "ctol": 1e-5, "maxiter": 7, "maxfev": 30})
    assert a == b == Options(tol_fun=1e-3, tol_x=0.2, tol_con=1e-5, max_iter=7, max_fev=30)
    with pytest.raises(InputError, match="unknown option 'maxiters'; allowed: TolFun.*maxiter"):
        Options().with_names({"maxiters": 3})


# ---------------------------------------------------------------- every registered strategy (issue 31 §3)
BUILT_IN = ("screen", "de", "surrogate")
A12, B12 = np.linspace(0.4, 0.7, 12), np.full(12, 1.1)  # the 12-dimensional two-basin function's minima


def _two_basins_12(x):
    """12 variables: a narrow basin around x₀'s neighbour B12 (F 0.5) and the global one around A12 (F 0)."""
    return float(min(np.sum((x - A12) ** 2), 4.0 * np.sum((x - B12) ** 2) + 0.5))


def _global(strategy, f, n, x0, seed=0, calls=None, bounds=(), values=None, enough=None):
    lo, hi = np.full(n, 0.1), np.full(n, 2.0)

    def fun(points, traces=False):
        if calls is not None:
            calls.extend(tuple(p) for p in points)
        return [Point(np.array(p), f(np.asarray(p)), values(p) if values else {}) for p in points]
    return minimize(fun, x0, lo, hi, 1e-4, list(bounds), SearchOptions(strategy=strategy, polish=3, seed=seed, box=1.0),
                    Options(tol_fun=1e-9), enough=enough)


@pytest.mark.parametrize("strategy", BUILT_IN)
def test_every_strategy_finds_the_constrained_minimum_and_the_12_dimensional_basin(strategy):
    """Each registered strategy with its default settings, under the global method: the constrained
    two-basin function's minimum (0.75, 0.75), F 0.245, from a start in the other basin; and in 12
    dimensions the global basin around A12 from x₀ = 1 in B12's (where the SQP alone stays, F 0.5)."""
    a, b = np.array([0.4, 0.4]), np.array([1.6, 1.2])
    _, results = _global(strategy, lambda p: float(min(np.sum((p - a) ** 2), np.sum((p - b) ** 2) + 0.5)), 2,
                         np.array([1.7, 1.3]), bounds=[Bound("sum", lower=1.5)],
                         values=lambda p: {"sum": float(p[0] + p[1])})
    best = min(results, key=lambda r: (r.maxcv > 1e-6, r.fun))
    assert best.x == pytest.approx([0.75, 0.75], abs=1e-3) and best.fun == pytest.approx(0.245, abs=1e-5)
    local = solve(_analytic(_two_basins_12), np.ones(12), np.full(12, 0.1), np.full(12, 2.0), 1e-4, [],
                  Options(tol_fun=1e-9))
    assert local.fun == pytest.approx(0.5, abs=1e-4)
    calls: list = []
    _, results = _global(strategy, _two_basins_12, 12, np.ones(12), calls=calls)
    best = min(results, key=lambda r: r.fun)
    assert best.x == pytest.approx(A12, abs=2e-3) and best.fun < 1e-5
    assert len(calls) < 20_000


@pytest.mark.parametrize("strategy", BUILT_IN)
def test_every_strategy_finds_the_bowls_global_well(strategy):
    """The 64-well bowl from x₀ = 1 (the SQP alone ends a well away, F > 0.5): the global method with
    each strategy's defaults finds the global well, F 0, for at least 2 of 3 seeds."""
    found = 0
    for seed in range(3):
        _, results = _global(strategy, _rastrigin, 3, np.ones(3), seed=seed)
        best = min(results, key=lambda r: r.fun)
        found += bool(np.max(np.abs(best.x - RASTRIGIN_MIN)) < 1e-3 and best.fun < 1e-5)
    assert found >= 2


@pytest.mark.parametrize("strategy", BUILT_IN)
def test_every_strategy_retraces_its_path_after_a_kill(strategy):
    """What ``--resume`` relies on: a run killed halfway (its batch callable dies) and run again with
    the finished points answered from a cache asks for the uninterrupted run's points in its order
    and ends with its x, bit for bit."""
    def run(fun):
        return _global(strategy, fun, 3, np.ones(3), enough=lambda r: r.fun < 1e-6)
    full: list = []
    _, whole = run(_counting(_rastrigin, full))
    cache: dict = {}

    def dying(f, after):
        def g(x):
            if len(cache) >= after:
                raise KeyboardInterrupt
            return cache.setdefault(tuple(x), f(x))
        return g
    with pytest.raises(KeyboardInterrupt):
        run(_counting(dying(_rastrigin, len(set(full)) // 2), []))
    resumed: list = []
    _, again = run(_counting(lambda x: cache[tuple(x)] if tuple(x) in cache else _rastrigin(x), resumed))
    assert resumed == full
    assert [r.x.tolist() for r in again] == [r.x.tolist() for r in whole]


def _counting(f, calls: list):
    def g(x):
        calls.append(tuple(x))
        return f(x)
    return lambda x: g(np.asarray(x))


def test_a_strategy_registered_here_is_selectable_by_name(toy_strategy):
    """A strategy registered outside the package (conftest's toy) is a name like the built-in ones:
    SearchOptions by name or by its options, the schema's [search] keys, a clear error otherwise."""
    from hingebody.errors import InputError
    from hingebody.identification.spec_rules import SEARCH, Table, validate
    options_cls, calls = toy_strategy
    phase, _ = _global("toy", _rastrigin, 3, np.ones(3))
    assert phase.message == "toy" and calls == [4]
    _global(options_cls(points=7), _rastrigin, 3, np.ones(3))
    assert calls[-1] == 8
    checked = validate({"search": {"strategy": "toy", "points": 5}}, Table({"search": SEARCH}))
    assert checked["search"] == {"strategy": "toy", "points": 5}
    with pytest.raises(InputError, match="strategy 'toy' takes points") as e:
        validate({"search": {"strategy": "toy", "population": 5}}, Table({"search": SEARCH}))
    assert e.value.key == "search.population"
    with pytest.raises(InputError, match="points 0: at least 1"):
        validate({"search": {"strategy": "toy", "points": 0}}, Table({"search": SEARCH}))
    with pytest.raises(ValueError, match="'nope' is not registered; allowed: .*toy"):
        SearchOptions(strategy="nope").check()
