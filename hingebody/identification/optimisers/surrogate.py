"""A surrogate-assisted global phase: a cheap model of F fitted to the simulations so far.

Regis & Shoemaker's metric stochastic response surface (MSRS, INFORMS J. Computing 19, 2007),
in batches: a cubic radial-basis interpolant with a linear tail (``scipy.interpolate.RBFInterpolator``)
of log(F + P·violation) over the points simulated so far; each batch takes, from random
candidates (perturbations of the best point and uniform points), the ones that minimise
w·(predicted merit) + (1 − w)·(nearness to the points already simulated), for w in
``WEIGHTS``: the low weights go where the model is uncertain (far from every simulation),
the high ones where it predicts the minimum. The perturbation radius halves after
``patience`` batches without progress and doubles after three that improve.

The start is a Latin hypercube of 2(n + 1) points and x₀. Every step depends only on the
values returned, so a run with more ``evaluations`` retraces a shorter one from the cache.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import RBFInterpolator
from scipy.optimize import OptimizeResult
from scipy.spatial.distance import cdist
from scipy.stats import qmc

from .strategies import register

WEIGHTS = (0.95, 0.8, 0.5, 0.3)  # one batch: exploit, …, explore (Regis & Shoemaker's cycle)
CANDIDATES = 300  # random candidates per dimension and kind (perturbed, uniform) each batch
RADIUS = (0.2, 0.2 / 2 ** 5)  # the perturbation σ (fraction of the bound range): first and smallest


@dataclass
class SurrogateOptions:
    """``points`` simulations a round, in batches of four."""

    points: int = field(default=160, metadata={"range": (1, 100_000)})

    def check(self) -> None:
        """Raise ValueError when ``points`` is below 1."""
        if self.points < 1:
            raise ValueError(f"points {self.points}: at least 1")


@register("surrogate", SurrogateOptions)
def phase(batch, lower, upper, x0, options: SurrogateOptions, *, seed: int = 0, round: int = 0,
          on_generation=None) -> OptimizeResult:
    """Regis & Shoemaker's radial-basis search of F; a round to ``2**round`` times the points."""
    return msrs(batch, lower, upper, options.points * 2 ** round, seed, x0, on_generation)


def msrs(batch, lower, upper, evaluations: int, seed: int = 0, x0=None, on_generation=None) -> OptimizeResult:
    """Minimise with the surrogate. ``batch(points) -> [(f, max violation), …]``; ``evaluations``
    points in all. Returns x, fun, maxcv of the best point, nit (batches) and message."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    n, span = len(lower), upper - lower
    start = np.clip(np.ones(n) if x0 is None else np.asarray(x0, dtype=float), lower, upper)
    u = [(start - lower) / span] + list(qmc.LatinHypercube(d=n, seed=seed).random(2 * (n + 1)))
    u = u[:max(evaluations, 1)]
    values = batch([lower + p * span for p in u])
    weight = 10.0 * abs(values[0][0])  # the penalty of a violation, as DE's (:mod:`.de`)
    rng = np.random.default_rng(seed)
    sigma, good, bad, nit, t0 = RADIUS[0], 0, 0, 0, time.perf_counter()
    patience = max(int(np.ceil(n / len(WEIGHTS))), 2)
    while len(u) < evaluations:
        merit = np.array([f + weight * cv for f, cv in values])
        best = int(np.argmin(merit))
        chosen = _batch(np.array(u), merit, best, sigma, rng, min(len(WEIGHTS), evaluations - len(u)))
        new = batch([lower + p * span for p in chosen])
        u += list(chosen)
        values += new
        nit += 1
        if min(f + weight * cv for f, cv in new) < merit[best] - 1e-3 * abs(merit[best]):
            good, bad = good + 1, 0
        else:
            good, bad = 0, bad + 1
        if good >= 3:
            sigma, good = min(2 * sigma, RADIUS[0]), 0
        if bad >= patience:
            sigma, bad = max(sigma / 2, RADIUS[1]), 0
        if on_generation:
            i = int(np.argmin([f + weight * cv for f, cv in values]))
            on_generation({"iteration": nit, "x": lower + u[i] * span, "f": values[i][0], "max violation": values[i][1],
                           "elapsed [s]": time.perf_counter() - t0})
    i = int(np.argmin([f + weight * cv for f, cv in values]))
    return OptimizeResult(x=lower + u[i] * span, fun=values[i][0], maxcv=values[i][1], nit=nit,
                          message=f"surrogate: {len(u)} points, {nit} batches, radius {sigma:.3g}")


def _batch(u: np.ndarray, merit: np.ndarray, best: int, sigma: float, rng: np.random.Generator,
           k: int) -> list[np.ndarray]:
    """The next ``k`` points in the unit cube, one per weight of ``WEIGHTS``."""
    n = u.shape[1]
    y = np.log(np.maximum(merit, 1e-300))
    model = RBFInterpolator(u, y, kernel="cubic", degree=1)
    m = CANDIDATES * n
    mask = rng.random((m, n)) < min(1.0, 20.0 / n)  # DYCORS: perturb some coordinates only
    mask[np.arange(m), rng.integers(0, n, m)] = True
    local = np.clip(u[best] + mask * rng.normal(0.0, sigma, (m, n)), 0.0, 1.0)
    cands = np.vstack([local, rng.random((m, n))])
    s = model(cands)
    d = cdist(cands, u).min(axis=1)
    out: list[np.ndarray] = []
    for w in WEIGHTS[:k]:
        vs = (s - s.min()) / (np.ptp(s) or 1.0)
        ds = (d.max() - d) / (np.ptp(d) or 1.0)
        score = np.where(d > 1e-6, w * vs + (1 - w) * ds, np.inf)
        j = int(np.argmin(score))
        out.append(cands[j])
        d = np.minimum(d, np.linalg.norm(cands - cands[j], axis=1))  # the batch's points apart
    return out
