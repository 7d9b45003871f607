"""The global method of an identification: the SQP from x₀, a phase that explores, the SQP from its best candidates.

1. **x₀ first.** The SQP (:func:`.sqp.solve`) starts from x₀ on plain identify's path; a fit
   (``enough``: F within what the reference's noise explains) ends the run there, at plain
   identify's cost plus the refinement.
2. **The phase** explores x₀ ± ``box`` of the bound range (within the bounds) with a registered
   strategy (:mod:`.strategies`; default DE with NP 24 for 6 generations). It may run on a
   cheaper model (``coarse``: the low-fidelity phase; ``minimize(phase_fun=…)``). Every point is
   a simulation like any other: cached, appended to ``history.csv``, replayed on ``--resume``.
3. **The candidates:** the phase's points in order of merit (feasible first, then F), the first
   ``polish`` that lie ``distance`` apart (∞-norm, fraction of the bound range) from x₀, from
   each other and from every iterate of the polishes before (a start near another's path would
   follow it into the same valley). Each starts the SQP; the first that fits ends the run.
4. **Paused polishes.** A polish of steps 1 and 3 that stalls (:func:`stalled`: its F fell by
   less than a fifth in ``patience`` iterations while its trust region did not grow, F still
   above twice the noise level) is paused: it lies in another valley or crawls, and the
   simulations go to the next candidate instead.
5. **Rounds.** While nothing fits, a further round (``rounds``) runs the phase with twice its
   budget (retracing the first from the cache) and polishes its new candidates. Then the best
   paused polish goes on to its end, its path replayed from the cache at no cost.
6. **The answer.** The first fit goes on to a finer TolFun (``refine``, 1e-3: a fit at the
   noise level can still lie in a long shallow valley where seed 001's 0.01 stops short). The
   polished minima that end apart and fit almost as well as the best (F within ``BASIN_BAND``)
   are the other basins, reported beside the answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult

from . import strategies
from .base import key, max_violation, rank
from .de import DEOptions
from .sqp import Options, StartResult, solve

BASIN_BAND = 0.2  # another basin is reported when its F is within this fraction of the best F
STALL_FALL = 0.2  # a polish whose best F fell by less than this fraction over ``patience`` iterations stalls ...
STALL_ABOVE = 2.0  # ... while it is above this multiple of what the reference's noise explains


@dataclass
class SearchOptions:
    """The global method's settings (spec ``[search]``). ``strategy``: a registered strategy's
    options, e.g. ``ScreenOptions(points=12)``, or its name (:mod:`.strategies`: the strategy's own
    defaults; the global method's default is DE with NP 24 for 6 generations)."""

    strategy: str | object = field(default_factory=lambda: DEOptions(population=24, generations=6))
    polish: int = 3  # distinct candidates the SQP polishes a round
    distance: float = 0.1  # closer candidates (∞-norm, fraction of the bound range) are one basin
    polish_fev: int | None = None  # MaxFunEvals of each polish; default 40·n
    rounds: int = 2  # phases, each with twice the budget of the one before, while no polish fits
    refine: float | None = 1e-3  # TolFun of a last SQP from the first fit (None: none)
    seed: int = 0
    coarse: int = 1  # the phase's model runs at this multiple of the solver step (1: the polish's model)
    patience: int = 3  # a polish stalled this many iterations is paused (:func:`stalled`); 0: never
    box: float = 0.25  # the phase explores x₀ ± this fraction of the bound range, within the bounds (1: all)

    def phase(self) -> tuple[strategies.Strategy, Any]:
        """The strategy and its options."""
        if isinstance(self.strategy, str):
            entry = strategies.strategy(self.strategy)
            return entry, entry.options()
        return strategies.of(self.strategy), self.strategy

    @property
    def name(self) -> str:
        """The registered name of its strategy (e.g. ``"de"``)."""
        return self.phase()[0].name

    def check(self) -> None:
        """Raise ValueError naming the first setting out of range, the strategy's own settings first."""
        _, settings = self.phase()
        settings.check()
        if self.polish < 1 or self.rounds < 1:
            raise ValueError(f"polish {self.polish} and rounds {self.rounds}: at least 1 each")
        if not 0 < self.distance < 1:
            raise ValueError(f"distance {self.distance}: a fraction of the bound range in (0, 1)")
        if not 1 <= self.coarse <= 16:
            raise ValueError(f"coarse {self.coarse}: a whole multiple of the solver step, 1 to 16")
        if not 0 < self.box <= 1:
            raise ValueError(f"box {self.box}: a fraction of the bound range in (0, 1]")
        if self.patience < 0:
            raise ValueError(f"patience {self.patience}: iterations >= 0 (0: a polish is never paused)")
        if self.refine is not None and not self.refine > 0:
            raise ValueError(f"refine {self.refine}: a TolFun > 0, or None")

    def budget(self, n: int) -> int:
        """MaxFunEvals of each polish for ``n`` design variables: ``polish_fev``, default 40·n."""
        return self.polish_fev if self.polish_fev is not None else 40 * n


def explore(fun, lower: np.ndarray, upper: np.ndarray, bounds: list, options: SearchOptions, x0: np.ndarray,
            on_generation=None, round: int = 0) -> OptimizeResult:
    """The global phase on the batch callable ``fun`` (:mod:`.base`) under ``bounds``, its ``round``
    (0 first): the strategy's run (:mod:`.strategies`) with ``2**round`` times its budget. Returns
    x, fun, maxcv of the best point, nit and message."""
    options.check()
    entry, settings = options.phase()
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    reach = options.box * (upper - lower)
    x0 = np.clip(np.asarray(x0, dtype=float), lower, upper)

    def batch(points):
        return [(p.f, max_violation(bounds, p.values)) for p in fun(points)]
    return entry.run(batch, np.maximum(lower, x0 - reach), np.minimum(upper, x0 + reach), x0, settings,
                     seed=options.seed, round=round, on_generation=on_generation)


def stalled(level: float, patience: int):
    """``stop(rows)`` for :func:`.sqp.solve`: a polish has stalled when, over its last ``patience``
    iterations, its best F fell by less than ``STALL_FALL`` while its trust region did not grow
    (the model keeps it short, not the region's size) and F is still above ``STALL_ABOVE`` times
    ``level`` (what the reference's noise explains): it lies in another valley, or crawls."""
    def stop(rows: list[dict]) -> str | None:
        if len(rows) <= patience:
            return None
        f = [r["f"] for r in rows]  # each row is the centre after an iteration
        now, then = min(f), min(f[:-patience])
        growing = rows[-1]["trust radius"] > rows[-1 - patience]["trust radius"]
        if now > STALL_ABOVE * level and now > (1.0 - STALL_FALL) * then and not growing:
            return (f"stalled: F {then:.4g} -> {now:.4g} in {patience} iterations, {now / level:.1f}x what the "
                    "reference's noise explains")
        return None
    return stop


def minimize(fun, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, fd_step: float | np.ndarray, bounds: list,
             search: SearchOptions, options: Options, on_iteration=None, before_polish=None,
             enough=None, before_phase=None, phase_fun=None, stop=None) -> tuple[OptimizeResult, list[StartResult]]:
    """The global method on the batch callable ``fun``:

    1. the SQP (:func:`.sqp.solve`) from ``x0``, on plain identify's path; ``enough(result)`` (a
       fit) ends the run there;
    2. then, round by round (``search.rounds``): :func:`explore`, and the SQP from its best
       ``search.polish`` candidates that lie apart from every polish's path, in order, until one
       is enough;
    3. when none is, the best of the polishes that ``stop(rows)`` ended early goes on without it
       (its path replayed from the cache).

    ``stop`` (:func:`stalled`) ends a polish of steps 1–2 early (``phase["continued"]`` 1 when step
    3 ran). The first result that is enough is polished on to TolFun ``search.refine``
    (``phase["refined"]`` 1). ``phase_fun`` (default
    ``fun``) is the batch callable of the phase: a cheaper model of the same problem, whose F only
    ranks the candidates. ``before_phase()`` and ``before_polish()`` are called before each phase
    and each polish (to set their budgets); ``on_iteration(label, row)`` gets the phase's rows and
    the polishes' iterations. Returns the phase (x, fun, maxcv, nit, message, ``candidates``: the
    polish starts as (x, F)) and the polishes' StartResults."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    span = upper - lower
    seen: dict = {}

    def recording(points, traces=False):
        out = (phase_fun or fun)(points, traces)
        for p in out:
            seen.setdefault(key(p.x), p)
        return out
    results: list[StartResult] = []
    options = replace(options, max_fev=search.budget(len(lower)))  # each polish's MaxFunEvals

    def polish(x: np.ndarray, label: str, early=stop) -> bool:
        if before_polish:
            before_polish()
        results.append(solve(fun, x, lower, upper, fd_step, bounds, options, label, on_iteration, early))
        return bool(enough and enough(results[-1]))

    def refined() -> tuple[OptimizeResult, list[StartResult]]:
        if search.refine is not None:  # the fit, on to a finer TolFun than the search's
            if before_polish:
                before_polish()
            fit = results[-1]
            results.append(solve(fun, fit.x, lower, upper, fd_step, bounds, replace(options, tol_fun=search.refine),
                                 f"{fit.label}, refined", on_iteration))
            phase["refined"] = 1
        return phase, results
    start = np.clip(np.asarray(x0, dtype=float), lower, upper)
    phase = OptimizeResult(x=start, fun=np.nan, maxcv=np.nan, nit=0, message="not run: the polish from x0 fits")
    candidates: list = [(start, np.nan)]
    phase["candidates"] = candidates
    fits = polish(start, "x0")
    candidates[0] = (start, results[0].fun0)
    if fits:
        return refined()
    for r in range(search.rounds if enough else 1):  # without a test of fit, nothing calls for another
        if before_phase:
            before_phase()
        phase = explore(recording, lower, upper, bounds, search, start,
                        on_iteration and (lambda row: on_iteration(search.name, row)), r)
        phase["candidates"] = candidates
        tried = [x for x, _ in candidates] + [row["x"] for res in results for row in res.iterations]  # every path
        chosen = _apart(list(seen.values()), tried, span, bounds, search, options.tol_con)
        candidates += [(p.x, p.f) for p in chosen]
        for p in chosen:
            if polish(p.x, f"basin {len(results)}"):
                return refined()
    paused = [res for res in results if res.message.startswith("stopped")]
    if paused:
        best = min(paused, key=lambda res: rank(res.fun, res.maxcv, options.tol_con))
        phase["continued"] = 1
        if polish(best.x0, f"{best.label}, continued", early=None):
            return refined()
    return phase, results


def _apart(seen: list, tried: list[np.ndarray], span: np.ndarray, bounds: list, search: SearchOptions,
           tol_con: float) -> list:
    """The best ``search.polish`` of the points ``seen`` (by rank) that lie ``search.distance`` of the
    bound range apart from every path ``tried`` and from each other."""
    done = sorted(seen, key=lambda p: (*rank(p.f, max_violation(bounds, p.values), tol_con), key(p.x)))
    chosen: list = []
    for p in done:
        if all(np.max(np.abs(p.x - t) / span) >= search.distance for t in tried + [c.x for c in chosen]):
            chosen.append(p)
            if len(chosen) == search.polish:
                break
    return chosen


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
