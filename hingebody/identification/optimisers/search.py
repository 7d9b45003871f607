"""The global phase of an identification: explore the bounds, then let the SQP polish the best basins.

``strategy``:

- ``"screen"``: one batch of ``points`` Latin-hypercube points over the bounds (and the start);
- ``"de"``: differential evolution over the bounds (seed 000 §4.5, :mod:`.de`; the start
  is the first member of the population).

Every point of the phase is a simulation like any other: cached, appended to ``history.csv``
and replayed on ``--resume``. The phase's points, in order of merit (feasible first, then F),
are the candidates. The SQP (:func:`.sqp.solve`, ``polish_fev`` simulations at most each)
starts first from x₀, as the local method would, then from the best ``polish`` candidates that
lie at least ``distance`` apart from x₀ and from each other (∞-norm, as a fraction of each
group's bound range), until one fits (``enough``). The polished minima that end apart and fit almost as well
as the best (F within ``BASIN_BAND``) are the other basins, reported beside the answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import OptimizeResult
from scipy.stats import qmc

from .base import key, max_violation, rank
from .de import DEOptions, evolve
from .sqp import Options, StartResult, solve

STRATEGIES = ("screen", "de")
BASIN_BAND = 0.2  # another basin is reported when its F is within this fraction of the best F


@dataclass
class SearchOptions:
    """The global phase's settings (spec ``[search]``)."""

    strategy: str = "de"  # chosen by scripts/bench_global.py: DE recovered more far truths than the screen
    points: int = 64  # screen: Latin-hypercube points
    polish: int = 2  # distinct candidates the SQP polishes
    distance: float = 0.1  # closer candidates (∞-norm, fraction of the bound range) are one basin
    polish_fev: int | None = None  # MaxFunEvals of each polish; default 40·n
    seed: int = 0
    de: DEOptions = field(default_factory=lambda: DEOptions(generations=12))

    def check(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy {self.strategy!r}; allowed: {', '.join(STRATEGIES)}")
        if self.points < 1 or self.polish < 1:
            raise ValueError(f"points {self.points} and polish {self.polish}: at least 1 each")
        if not 0 < self.distance < 1:
            raise ValueError(f"distance {self.distance}: a fraction of the bound range in (0, 1)")
        if self.strategy == "de":
            self.de.check()

    def budget(self, n: int) -> int:
        return self.polish_fev if self.polish_fev is not None else 40 * n


def explore(fun, lower: np.ndarray, upper: np.ndarray, bounds: list, options: SearchOptions, x0: np.ndarray,
            on_generation=None) -> OptimizeResult:
    """The global phase on the batch callable ``fun`` (:mod:`.base`) under ``bounds``. Returns x,
    fun, maxcv of the best point, nit (generations; 0 for a screen) and message."""
    options.check()

    def batch(points):
        return [(p.f, max_violation(bounds, p.values)) for p in fun(points)]
    if options.strategy == "de":
        de = DEOptions(**{**vars(options.de), "seed": options.seed, "polish": False})
        res = evolve(batch, lower, upper, de, x0=x0, on_generation=on_generation)
        return OptimizeResult(x=res.x, fun=res.fun, maxcv=res.maxcv, nit=res.nit, message=f"DE: {res.message}")
    u = qmc.LatinHypercube(d=len(lower), seed=options.seed).random(options.points)
    points = [np.asarray(x0, dtype=float)] + list(lower + u * (upper - lower))
    values = batch(points)
    i = min(range(len(points)), key=lambda k: rank(values[k][0], values[k][1], 0.0))
    if on_generation:
        on_generation({"iteration": 1, "x": points[i], "f": values[i][0], "max violation": values[i][1],
                       "elapsed [s]": 0.0})
    return OptimizeResult(x=points[i], fun=values[i][0], maxcv=values[i][1], nit=0,
                          message=f"screen of {len(points)} points")


def minimize(fun, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, fd_step: float, bounds: list,
             search: SearchOptions, options: Options, on_iteration=None, before_polish=None,
             enough=None) -> tuple[OptimizeResult, list[StartResult]]:
    """The global method on the batch callable ``fun``: :func:`explore` from ``x0``, then the SQP
    (:func:`.sqp.solve`) from the best distinct candidates in order, until ``enough(result)``.
    ``before_polish()`` is called before each polish (to set its budget); ``on_iteration(label,
    row)`` gets the phase's rows and the polishes' iterations. Returns the phase (x, fun, maxcv,
    nit, message, ``candidates``: the polish starts as (x, F)) and the polishes' StartResults."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    seen: dict = {}

    def recording(points, traces=False):
        out = fun(points, traces)
        for p in out:
            seen.setdefault(key(p.x), p)
        return out
    phase = explore(recording, lower, upper, bounds, search, x0,
                    on_iteration and (lambda row: on_iteration(search.strategy, row)))
    done = sorted(seen.values(), key=lambda p: (*rank(p.f, max_violation(bounds, p.values), options.tol_con),
                                                key(p.x)))
    start = seen[key(np.clip(x0, lower, upper))]  # the local method's start is polished first
    order = [start] + done
    chosen = [order[i] for i in distinct([p.x for p in order], lower, upper, search.polish + 1, search.distance)]
    phase["candidates"] = [(p.x, p.f) for p in chosen]
    results: list[StartResult] = []
    options = replace(options, max_fev=search.budget(len(lower)))  # each polish's MaxFunEvals
    for j, p in enumerate(chosen):
        if before_polish:
            before_polish()
        label = "x0" if j == 0 else f"basin {j}"
        results.append(solve(fun, p.x, lower, upper, fd_step, bounds, options, label, on_iteration))
        if enough and enough(results[-1]):
            break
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
