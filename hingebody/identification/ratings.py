"""ISO/TS 18571 ratings of an identification, and the fit a smooth model can attain at all.

Every rating compares CFC60 accelerations over the problem's common window (the reference as
:mod:`.targets` holds it, the model's CFC60 channel), whatever class the objective used.

**Attainable fit:** a model that carries nothing above the objective's class c (a rigid-body
model does not carry a real structure's ringing) can at best reproduce the reference
low-passed to c. Per accelerometer:

- ``ceiling R``: the rating of the reference at class c against the reference at CFC60;
- ``share above the class``: Σ|a_ref,60 − a_ref,c| over Σ|a_ref,60 − a_model,60| at the
  identified point — the part of the CFC60 error (Eq. 2.1) that no such model can remove;
- ``of the ceiling``: the identified R over the ceiling R.

At c = CFC60 nothing is removed: the ceiling is 1.
"""

from __future__ import annotations

import numpy as np

from ..metrics import iso18571, uniform_grid
from .problem import Problem, model_time
from .targets import model_acceleration


def _rate(t: np.ndarray, reference: np.ndarray, model: np.ndarray) -> dict[str, float]:
    """ISO 18571 on the 10 kHz grid over ``t`` (the samples interpolated when the model's grid is another)."""
    grid = uniform_grid(t[0], t[-1])
    return iso18571(grid, np.interp(grid, t, reference), np.interp(grid, t, model))


def ratings(problem: Problem, result) -> dict[str, dict[str, float]]:
    """Per accelerometer the ISO/TS 18571 rating (corridor, phase, magnitude, slope, overall R)
    of the run's CFC60 acceleration against the reference's."""
    t = model_time(problem.scenario)
    return {a: _rate(t[tg.index], tg.standard, model_acceleration(result, tg, 60)) for a, tg in problem.targets.items()}


def attainable(problem: Problem, result, identified: dict[str, dict[str, float]]) -> dict[str, dict]:
    """Per accelerometer: the objective's class, the ceiling R (and its components), the share of the
    CFC60 error above the class at ``result`` (the identified run) and ``identified`` R over the ceiling."""
    t = model_time(problem.scenario)
    out = {}
    for a, tg in problem.targets.items():
        ceiling = ({"corridor": 1.0, "phase": 1.0, "magnitude": 1.0, "slope": 1.0, "overall R": 1.0}
                   if tg.acc60 is None else _rate(t[tg.index], tg.standard, tg.acc))
        error = float(np.sum(np.abs(tg.standard - model_acceleration(result, tg, 60))))
        above = float(np.sum(np.abs(tg.standard - tg.acc)))
        out[a] = {"class": f"CFC{tg.cfc}", "ceiling": ceiling,
                  "share above the class": above / error if error > 0 else 0.0,
                  "of the ceiling": identified[a]["overall R"] / ceiling["overall R"]}
    return out
