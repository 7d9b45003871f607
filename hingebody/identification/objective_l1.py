"""Error measures of one run against the targets, the objective (Eq. 3.1) and the constraints.

Measures are seed 001 Eq. 2.1 sums Σₜ |ref − model| over the common window in SI
units (acceleration m/s², velocity m/s, displacement m), plus the CFC60 peak
acceleration [g] and dynamic crush [m] of each accelerometer's pulse.

The optimiser minimises Eq. 3.1 with each |r| rounded within ε of the kink (Huber:
r²/2ε + ε/2 there, |r| beyond), ε = 2 % of the reference's RMS acceleration (``Target.smoothing``,
:func:`smoothed`). |r| has a kink at r = 0 in every
sample; where the model can match the reference (a recovery, a near fit), the minimum
sits on thousands of kinks at once, and SLSQP's quasi-Newton model, built from
finite-difference gradients across them, stalls short of it. Residuals larger than ε
(every real-test fit) see Eq. 3.1 unchanged; every F that is reported is Eq. 3.1 itself.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from ..units import G0
from .optimisers.base import rounded
from .targets import Constraint, Target, model_acceleration

OBJECTIVE_FACTOR = 1e-4  # Eq. 3.1
PENALTY = 10.0  # a failed run counts as this many times the error of a model standing still
FIT_TOLERANCE = 0.005  # a mean |r| within this fraction of the reference's RMS acceleration (beyond its noise) is a fit


def residuals(result, target: Target) -> dict[str, np.ndarray]:
    """Model minus reference of one accelerometer on the common window (SI)."""
    a = target.accelerometer
    i = target.index
    return {"acceleration": model_acceleration(result, target) - target.acc,
            "velocity": np.asarray(result[f"{a}: velocity x [m/s]"])[i] - target.vel,
            "displacement": np.asarray(result[f"{a}: displacement x [m]"])[i] - target.disp}


def measures(result, targets: dict[str, Target]) -> dict[str, float]:
    """Every measure of a run, keyed ``"<measure>: <accelerometer>"``."""
    out = {}
    for a, t in targets.items():
        r = residuals(result, t)
        out[f"acceleration error: {a}"] = float(np.sum(np.abs(r["acceleration"])))
        out[f"smoothed acceleration error: {a}"] = smoothed(r["acceleration"], t.smoothing)
        out[f"velocity error: {a}"] = float(np.sum(np.abs(r["velocity"])))
        out[f"displacement error: {a}"] = float(np.sum(np.abs(r["displacement"])))
        out[f"peak acceleration [g]: {a}"] = float(abs(result.pulse[a]["peak [g]"]))
        out[f"dynamic crush [m]: {a}"] = float(result.pulse[a]["dynamic crush [m]"])
    return out


def penalty_measures(targets: dict[str, Target]) -> dict[str, float]:
    """What a failed (diverged) run is charged: ten times the errors of a car that does not move,
    ten times the reference's peak and crush."""
    out = {}
    for a, t in targets.items():
        out[f"acceleration error: {a}"] = PENALTY * float(np.sum(np.abs(t.acc)))
        out[f"smoothed acceleration error: {a}"] = smoothed(PENALTY * t.acc, t.smoothing)
        out[f"velocity error: {a}"] = PENALTY * float(np.sum(np.abs(t.vel)))
        out[f"displacement error: {a}"] = PENALTY * float(np.sum(np.abs(t.disp)))
        out[f"peak acceleration [g]: {a}"] = PENALTY * float(np.max(np.abs(t.acc))) / G0
        out[f"dynamic crush [m]: {a}"] = PENALTY * float(np.max(np.abs(t.disp)))
    return out


def smoothed(r: np.ndarray, eps: float) -> float:
    """Σ |r| rounded at the kink (:func:`rounded`)."""
    return rounded(r, eps)[0]


class Criterion(Protocol):
    """F of a problem from a run's measures: Eq. 3.1 (:class:`L1Acceleration`), a seed 000
    objective (:mod:`.objective_normalised`) or an array's (:mod:`hingebody.calibration.variants`)."""

    @property
    def kind(self) -> str:
        """``"l1-acceleration"`` (Eq. 3.1), ``"normalised"``, ``"hybrid"`` or ``"array"``."""
        ...

    def value(self, m: dict[str, float], smooth: bool = False) -> float:
        """F; ``smooth``: the optimiser's version with rounded kinks, where the criterion has one."""
        ...

    def measures(self, result) -> dict[str, float]:
        """The criterion's own measures of a run, beside Eq. 2.1's (:func:`measures`)."""
        ...

    def penalty(self) -> dict[str, float]:
        """What a failed run is charged for each of :meth:`measures`."""
        ...

    def explained(self) -> float | None:
        """The F that the reference's noise explains, where it is known."""
        ...

    def describe(self) -> dict:
        """The criterion for ``problem.json`` (empty for the default, Eq. 3.1)."""
        ...

    @property
    def traced(self) -> bool:
        """F is a weighted sum of |acceleration residuals| (the SQP's Gauss–Newton model applies)."""
        ...

    @property
    def fine(self) -> bool:
        """F is of order one or below, so TolFun must be finer than Table 2's (FINE_TOL_FUN)."""
        ...


@dataclass(frozen=True, eq=False)
class L1Acceleration:
    """Seed 001 Eq. 3.1: F = Σ wᵢ f_i,acc · 1e-4, f in m/s² summed over the common window."""

    targets: dict[str, Target]
    weights: dict[str, float]
    kind: str = "l1-acceleration"
    traced: bool = True
    fine: bool = False

    def value(self, m: dict[str, float], smooth: bool = False) -> float:
        """F = 1e-4 · Σ wᵢ f_i,acc from the measures ``m`` (:func:`measures`); ``smooth``: with the Huber-
        rounded acceleration errors instead."""
        key = "smoothed acceleration error" if smooth else "acceleration error"
        return OBJECTIVE_FACTOR * sum(w * m[f"{key}: {a}"] for a, w in self.weights.items())

    def measures(self, result) -> dict[str, float]:
        """None of its own (empty): Eq. 3.1 needs only Eq. 2.1's measures (:func:`measures`)."""
        return {}

    def penalty(self) -> dict[str, float]:
        """Empty: a failed run's Eq. 2.1 measures are charged by :func:`penalty_measures`."""
        return {}

    def explained(self) -> float:
        """Eq. 3.1 of residuals as large as the reference's noise (E|N(0, σ²)| = σ·√(2/π)) plus
        ``FIT_TOLERANCE`` of its RMS acceleration in every sample."""
        return OBJECTIVE_FACTOR * sum(
            self.weights[a] * t.acc.size
            * (np.sqrt(2.0 / np.pi) * noise_level(t.acc) + FIT_TOLERANCE * np.sqrt(np.mean(t.acc ** 2)))
            for a, t in self.targets.items())

    def describe(self) -> dict:
        """Empty: the default criterion needs no entry in ``problem.json``."""
        return {}


class Judged(Protocol):
    """What the measures of a run are judged by: a criterion and the targets (a Problem is one)."""

    criterion: Criterion
    targets: dict[str, Target]


def objective(problem: Judged, m: dict[str, float], smooth: bool = False) -> float:
    """F of the problem's criterion (Eq. 3.1 unless it has another); ``smooth``: the optimiser's
    version with rounded kinks."""
    return problem.criterion.value(m, smooth)


def noise_level(acc: np.ndarray) -> float:
    """σ of white noise on a smooth signal, from the median absolute second difference
    (Δ²n has variance 6σ²; 0.6745 turns a median of |N(0, 1)| into σ)."""
    d2 = np.diff(np.asarray(acc, dtype=float), 2)
    return float(np.median(np.abs(d2)) / (0.6745 * np.sqrt(6.0))) if d2.size else 0.0


def explained(problem: Judged) -> float | None:
    """The F that the reference's noise explains (:meth:`L1Acceleration.explained`); None where
    the criterion cannot say."""
    return problem.criterion.explained()


def resolve(constraints: list[Constraint], raw: dict[str, float]) -> list[Constraint]:
    """Constraints with every "raw" bound replaced by the raw model's own value."""
    def value(c: Constraint, b):
        return raw[c.name] if b == "raw" else b
    return [replace(c, lower=value(c, c.lower), upper=value(c, c.upper)) for c in constraints]


def error_table(problem: Judged, m: dict[str, float]) -> dict[str, dict[str, float]]:
    """Seed 001 Tables 1/4/6 per accelerometer: f_acc, f_vel, f_disp (Eq. 2.1, SI units)."""
    return {a: {"f_acc [m/s^2]": m[f"acceleration error: {a}"], "f_vel [m/s]": m[f"velocity error: {a}"],
                "f_disp [m]": m[f"displacement error: {a}"], "peak [g]": m[f"peak acceleration [g]: {a}"],
                "dynamic crush [m]": m[f"dynamic crush [m]: {a}"]} for a in problem.targets}
