"""The global phase of an identification: explore the bounds, then let the SQP polish the best basins.

``strategy``:

- ``"screen"``: one batch of ``points`` Latin-hypercube points over the bounds (and the start);
- ``"de"``: differential evolution over the bounds (seed 000 §4.5, :mod:`.de`; the start
  is the first member of the population);
- ``"surrogate"``: ``points`` simulations chosen on a radial-basis model of F fitted to the
  ones before (:mod:`.surrogate`).

The phase may run on a cheaper model than the polish (``coarse``: the identification's
low-fidelity phase at a multiple of the solver step; ``minimize(phase_fun=…)``).

Every point of the phase is a simulation like any other: cached, appended to ``history.csv``
and replayed on ``--resume``. The phase's points, in order of merit (feasible first, then F),
are the candidates. The SQP (:func:`.sqp.solve`, ``polish_fev`` simulations at most each)
starts first from x₀, as the local method would, then from the best ``polish`` candidates that
lie at least ``distance`` apart from x₀ and from each other (∞-norm, as a fraction of each
group's bound range), until one fits (``enough``). When none does, a further round
(``rounds``) runs the phase again with twice its budget — DE twice the generations, the
surrogate twice the points, both retracing the first ones from the cache; the screen a further
Latin hypercube — and polishes its best candidates
that lie apart from every start and end already polished. The first polish that fits goes on
to a finer TolFun (``refine``, 1e-3 against seed 001's 0.01: a fit at the noise level can
still lie in a long shallow valley where 0.01 stops short). The polished minima that end apart
and fit almost as well as the best (F within ``BASIN_BAND``) are the other basins, reported
beside the answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import OptimizeResult
from scipy.stats import qmc

from .base import key, max_violation, rank
from .de import DEOptions, evolve
from .sqp import Options, StartResult, solve
from .surrogate import search as surrogate_search

STRATEGIES = ("screen", "de", "surrogate")
BASIN_BAND = 0.2  # another basin is reported when its F is within this fraction of the best F


@dataclass
class SearchOptions:
    """The global phase's settings (spec ``[search]``)."""

    strategy: str = "de"  # chosen by scripts/bench_global.py: DE recovered more far truths than the screen
    points: int = 64  # screen: Latin-hypercube points; surrogate: simulations of the phase
    polish: int = 2  # distinct candidates the SQP polishes
    distance: float = 0.1  # closer candidates (∞-norm, fraction of the bound range) are one basin
    polish_fev: int | None = None  # MaxFunEvals of each polish; default 40·n
    rounds: int = 2  # phases, each with twice the budget of the one before, while no polish fits
    refine: float | None = 1e-3  # TolFun of a last SQP from the first fit (None: none)
    seed: int = 0
    coarse: int = 1  # the phase's model runs at this multiple of the solver step (1: the polish's model)
    de: DEOptions = field(default_factory=lambda: DEOptions(generations=12))

    def check(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy {self.strategy!r}; allowed: {', '.join(STRATEGIES)}")
        if self.points < 1 or self.polish < 1 or self.rounds < 1:
            raise ValueError(f"points {self.points}, polish {self.polish} and rounds {self.rounds}: at least 1 each")
        if not 0 < self.distance < 1:
            raise ValueError(f"distance {self.distance}: a fraction of the bound range in (0, 1)")
        if not 1 <= self.coarse <= 16:
            raise ValueError(f"coarse {self.coarse}: a whole multiple of the solver step, 1 to 16")
        if self.refine is not None and not self.refine > 0:
            raise ValueError(f"refine {self.refine}: a TolFun > 0, or None")
        if self.strategy == "de":
            self.de.check()

    def budget(self, n: int) -> int:
        return self.polish_fev if self.polish_fev is not None else 40 * n


def explore(fun, lower: np.ndarray, upper: np.ndarray, bounds: list, options: SearchOptions, x0: np.ndarray,
            on_generation=None, round: int = 0) -> OptimizeResult:
    """The global phase on the batch callable ``fun`` (:mod:`.base`) under ``bounds``, its ``round``
    (0 first): DE to ``2**round`` times the generations, the surrogate to ``2**round`` times the
    points, the screen over ``round + 1`` Latin hypercubes. Returns x, fun, maxcv of the best point,
    nit (generations or batches; 0 for a screen) and message."""
    options.check()

    def batch(points):
        return [(p.f, max_violation(bounds, p.values)) for p in fun(points)]
    if options.strategy == "de":
        de = DEOptions(**{**vars(options.de), "seed": options.seed, "polish": False,
                          "generations": options.de.generations * 2 ** round})
        res = evolve(batch, lower, upper, de, x0=x0, on_generation=on_generation)
        return OptimizeResult(x=res.x, fun=res.fun, maxcv=res.maxcv, nit=res.nit, message=f"DE: {res.message}")
    if options.strategy == "surrogate":
        return surrogate_search(batch, lower, upper, options.points * 2 ** round, options.seed, x0, on_generation)
    u = np.vstack([qmc.LatinHypercube(d=len(lower), seed=options.seed + r).random(options.points)
                   for r in range(round + 1)])  # the rounds before: cached
    points = [np.asarray(x0, dtype=float)] + list(lower + u * (upper - lower))
    values = batch(points)
    i = min(range(len(points)), key=lambda k: rank(values[k][0], values[k][1], 0.0))
    if on_generation:
        on_generation({"iteration": 1, "x": points[i], "f": values[i][0], "max violation": values[i][1],
                       "elapsed [s]": 0.0})
    return OptimizeResult(x=points[i], fun=values[i][0], maxcv=values[i][1], nit=0,
                          message=f"screen of {len(points)} points")


def minimize(fun, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, fd_step: float | np.ndarray, bounds: list,
             search: SearchOptions, options: Options, on_iteration=None, before_polish=None,
             enough=None, before_phase=None, phase_fun=None) -> tuple[OptimizeResult, list[StartResult]]:
    """The global method on the batch callable ``fun``: :func:`explore` from ``x0``, then the SQP
    (:func:`.sqp.solve`) from the best distinct candidates in order, until ``enough(result)``;
    then, while none is enough, for ``search.rounds`` rounds in all, a longer phase and its new
    candidates. The first result that is enough is polished on to TolFun ``search.refine``
    (``phase["refined"]`` 1). ``phase_fun`` (default ``fun``) is the batch callable of the phase:
    a cheaper model of the same problem, whose F only ranks the candidates.
    ``before_phase()`` and ``before_polish()`` are called before each phase and each polish (to
    set their budgets); ``on_iteration(label,
    row)`` gets the phase's rows and the polishes' iterations. Returns the phase (x, fun, maxcv,
    nit, message, ``candidates``: the polish starts as (x, F)) and the polishes' StartResults."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    seen: dict = {}

    def recording(points, traces=False):
        out = (phase_fun or fun)(points, traces)
        for p in out:
            seen.setdefault(key(p.x), p)
        return out
    results: list[StartResult] = []
    candidates: list = []  # chosen for a polish, round by round
    options = replace(options, max_fev=search.budget(len(lower)))  # each polish's MaxFunEvals
    for r in range(search.rounds if enough else 1):  # without a test of fit, nothing calls for another
        if before_phase:
            before_phase()
        phase = explore(recording, lower, upper, bounds, search, x0,
                        on_iteration and (lambda row: on_iteration(search.strategy, row)), r)
        done = sorted(seen.values(), key=lambda p: (*rank(p.f, max_violation(bounds, p.values), options.tol_con),
                                                    key(p.x)))
        start = seen[key(np.clip(x0, lower, upper))]  # the local method's start is polished first
        tried = [p.x for p in candidates] + [res.x for res in results]  # starts and ends of the rounds before
        span = upper - lower
        chosen: list = []
        for p in ([start] if r == 0 else []) + done:
            if all(np.max(np.abs(p.x - t) / span) >= search.distance for t in tried + [c.x for c in chosen]):
                chosen.append(p)
                if len(chosen) == search.polish + (r == 0):
                    break
        candidates += chosen
        phase["candidates"] = [(q.x, q.f) for q in candidates]
        for p in chosen:
            if before_polish:
                before_polish()
            label = "x0" if not results else f"basin {len(results)}"
            results.append(solve(fun, p.x, lower, upper, fd_step, bounds, options, label, on_iteration))
            if enough and enough(results[-1]):
                if search.refine is not None:  # the fit, on to a finer TolFun than the search's
                    if before_polish:
                        before_polish()
                    results.append(solve(fun, results[-1].x, lower, upper, fd_step, bounds,
                                         replace(options, tol_fun=search.refine), f"{label}, refined", on_iteration))
                    phase["refined"] = 1
                return phase, results
    return phase, results


def better(a: tuple[float, float], b: tuple[float, float], tol_con: float) -> bool:
    """Whether (f, max violation) ``a`` ranks before ``b`` (:func:`.base.rank`)."""
    return rank(*a, tol_con) < rank(*b, tol_con)


def distinct(xs: list[np.ndarray], lower: np.ndarray, upper: np.ndarray, k: int, distance: float) -> list[int]:
    """Indices of the first ``k`` of ``xs`` (ordered best first) that lie at least ``distance``
    apart from every one chosen before (∞-norm, as a fraction of the bound range)."""
    span = upper - lower
    chosen: list[int] = []
    for i, x in enumerate(xs):
        if all(np.max(np.abs(x - xs[j]) / span) >= distance for j in chosen):
            chosen.append(i)
            if len(chosen) == k:
                break
    return chosen


def basins(results: list, lower: np.ndarray, upper: np.ndarray, distance: float, tol_con: float) -> list:
    """The polished minima that end apart from a better one and fit within ``BASIN_BAND`` of the
    best F: ``results`` are StartResults, the best first in the answer."""
    order = sorted(results, key=lambda r: rank(r.fun, r.maxcv, tol_con))
    keep = [order[i] for i in distinct([r.x for r in order], lower, upper, len(order), distance)]
    best = keep[0].fun
    return [r for r in keep if r.fun <= best + BASIN_BAND * abs(best)]
