"""Differential evolution (seed 000 §4.5: Storn & Price, CR 0.9, F 0.8, NP 48) on a batch callable.

scipy's ``differential_evolution`` drives it; its ``workers`` map is handed a function
that submits the whole population at once (to the identification executor, process pool
or Dask, when the batch is a simulation), so every simulation is cached and appended to
the history as it finishes and ``--resume`` replays them: with the same seed the run
retraces its path. scipy's ``popsize`` multiplies the number of parameters, so the
population is passed as ``init``: exactly ``population`` Latin-hypercube points
(scipy.stats.qmc, ``seed``), the first replaced by x₀ when one is given.

Constraints enter as a penalty: f + P·(max relative violation), P = ``penalty`` or, by
default, 10·f(x₀) — a point 10 % over a bound costs as much as the start's objective.
(scipy's NonlinearConstraint would evaluate the constraints one point at a time,
outside the parallel map.)
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np
from scipy.optimize import OptimizeResult, differential_evolution
from scipy.stats import qmc

from .strategies import register

STRATEGIES = ("best1bin", "rand1bin", "currenttobest1bin", "best2bin", "rand2bin", "randtobest1bin")


@dataclass
class DEOptions:
    """Seed 000 §4.5's settings by default; every one overridable (spec ``[de]``)."""

    SPEC_NAMES: ClassVar[dict[str, str]] = {"CR": "cr", "F": "f"}  # the spec's names of fields
    population: int = field(default=48, metadata={"range": (5, 100_000)})  # NP
    cr: float = field(default=0.9, metadata={"range": (0, 1)})  # crossover ratio (scipy: recombination)
    f: float = field(default=0.8, metadata={"range": (0, 2), "above": True})  # weighting factor (scipy: mutation)
    generations: int = field(default=30, metadata={"range": (1, 100_000)})  # scipy: maxiter
    strategy: str = "best1bin"  # seed 000 names none; scipy's default
    tol: float = field(default=0.01, metadata={"range": (0, math.inf), "above": True})  # scipy's convergence
    seed: int = field(default=0, metadata={"range": (0, 2 ** 32 - 1)})
    penalty: float | None = field(default=None, metadata={"range": (0, math.inf), "above": True})  # None: 10·f(x₀)

    def check(self) -> None:
        """Raise ValueError naming the first setting out of range (population, CR, F, strategy, generations,
        penalty)."""
        if self.population < 5:
            raise ValueError(f"population {self.population}: at least 5")
        if not 0 <= self.cr <= 1 or not 0 < self.f <= 2:
            raise ValueError(f"CR {self.cr} must be in [0, 1] and F {self.f} in (0, 2]")
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy {self.strategy!r}; allowed: {', '.join(STRATEGIES)}")
        if self.generations < 1:
            raise ValueError(f"generations {self.generations}: at least 1")
        if self.penalty is not None and not self.penalty > 0:
            raise ValueError(f"penalty {self.penalty}: > 0, or none for 10·f(x₀)")


@register("de", DEOptions)
def phase(batch, lower, upper, x0, options: DEOptions, *, seed: int = 0, round: int = 0,
          on_generation=None) -> OptimizeResult:
    """Differential evolution, its population holding x₀; a round to ``2**round`` times the generations."""
    res = evolve(batch, lower, upper, replace(options, seed=seed, generations=options.generations * 2 ** round),
                 x0=x0, on_generation=on_generation)
    res.message = f"DE: {res.message}"
    return res


def initial_population(lower: np.ndarray, upper: np.ndarray, options: DEOptions, x0=None) -> np.ndarray:
    """DE's first generation: ``options.population`` Latin-hypercube points (seeded with ``options.seed``)
    in the box ``[lower, upper]``, the first replaced by ``x0`` clipped to the box when given.

    Returns
    -------
    ndarray, shape (population, n)
    """
    u = qmc.LatinHypercube(d=len(lower), seed=options.seed).random(options.population)
    pop = lower + u * (upper - lower)
    if x0 is not None:
        pop[0] = np.clip(x0, lower, upper)
    return pop


def evolve(batch, lower, upper, options: DEOptions, x0=None, on_generation=None) -> OptimizeResult:
    """Minimise with DE. ``batch(points) -> [(f, max violation), …]`` evaluates a population in
    parallel; ``on_generation(row)`` gets {"iteration", "x", "f", "max violation", "elapsed [s]"}
    of the best point after each generation. Returns x, fun (unpenalised), maxcv, nit, the
    number of points evaluated (nfev), message and success."""
    options.check()
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    init = initial_population(lower, upper, options, x0)
    start = np.ones(len(lower)) if x0 is None else np.asarray(x0, dtype=float)
    f_start, _ = batch([np.clip(start, lower, upper)])[0]
    weight = options.penalty if options.penalty is not None else 10.0 * abs(f_start)
    t0 = time.perf_counter()
    count = [0]

    def penalised(points) -> list[float]:
        vals = batch(points)
        count[0] += len(points)
        return [f + weight * cv for f, cv in vals]

    def mapper(func, iterable):  # scipy's workers= interface: map(func, population)
        return penalised([np.asarray(p, dtype=float) for p in iterable])

    generation = [0]

    def callback(xk, convergence=None):
        generation[0] += 1
        if on_generation:
            f, cv = batch([xk])[0]
            on_generation({"iteration": generation[0], "x": np.array(xk), "f": f, "max violation": cv,
                           "elapsed [s]": time.perf_counter() - t0})

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*differential_evolution: the 'workers' keyword.*")
        res = differential_evolution(
            _never, list(zip(lower, upper)), strategy=options.strategy, maxiter=options.generations,
            init=init, mutation=options.f, recombination=options.cr, tol=options.tol, seed=options.seed,
            polish=False, workers=mapper, updating="deferred", callback=callback)
    f, cv = batch([res.x])[0]
    return OptimizeResult(x=np.asarray(res.x, dtype=float), fun=f, maxcv=cv, nit=int(res.nit), nfev=count[0],
                          message=str(res.message), success=bool(res.success), penalty=weight,
                          wall=time.perf_counter() - t0)


def _never(x):  # scipy wants the objective; the population always goes through the map
    raise RuntimeError("differential evolution evaluates through its workers map only")
