"""The Latin-hypercube screen: one batch of points over the bounds and the start."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import OptimizeResult
from scipy.stats import qmc

from .base import rank
from .strategies import register


@dataclass
class ScreenOptions:
    """``points`` Latin-hypercube points (scipy.stats.qmc) a round."""

    points: int = field(default=64, metadata={"range": (1, 100_000)})

    def check(self) -> None:
        """Raise ValueError when ``points`` is below 1."""
        if self.points < 1:
            raise ValueError(f"points {self.points}: at least 1")


@register("screen", ScreenOptions)
def screen(batch, lower, upper, x0, options: ScreenOptions, *, seed: int = 0, round: int = 0,
           on_generation=None) -> OptimizeResult:
    """One batch: x₀ and ``points`` Latin-hypercube points a round (the rounds before: cached)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    u = np.vstack([qmc.LatinHypercube(d=len(lower), seed=seed + r).random(options.points) for r in range(round + 1)])
    points = [np.clip(np.asarray(x0, dtype=float), lower, upper)] + list(lower + u * (upper - lower))
    values = batch(points)
    i = min(range(len(points)), key=lambda k: rank(values[k][0], values[k][1], 0.0))
    if on_generation:
        on_generation({"iteration": 1, "x": points[i], "f": values[i][0], "max violation": values[i][1],
                       "elapsed [s]": 0.0})
    return OptimizeResult(x=points[i], fun=values[i][0], maxcv=values[i][1], nit=0,
                          message=f"screen of {len(points)} points")
