"""What an optimiser sees of a problem: a batch callable from points to evaluated :class:`Point` s.

``fun(points, traces=False) -> [Point, …]`` evaluates a batch at once (in parallel, for a
simulation) and may raise :class:`BudgetExhausted`. A Point carries the objective F, the
constrained measures by name and, when ``traces`` is asked for and the objective is a sum
of rounded absolute residuals (Eq. 3.1), the residual traces that the SQP's trace model is
built from. Nothing here knows of vehicles or simulations: an analytic function is a problem
as good as a crash.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class BudgetExhausted(Exception):
    """MaxFunEvals would be exceeded."""


@dataclass(frozen=True)
class Bound:
    """``lower <= values[name] <= upper`` (either may be None)."""

    name: str
    lower: float | None = None
    upper: float | None = None


@dataclass
class Traces:
    """Residual traces of one point: the smoothed objective is ``factor · Σ rounded(r, eps)``;
    ``values[name] = (r, eps)`` where a constrained measure is ``Σ rounded(r, eps)`` (+ a constant)."""

    r: np.ndarray
    eps: np.ndarray
    factor: float = 1.0
    values: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


@dataclass
class Point:
    """One evaluated point: F (as reported), the measures the bounds constrain, and ``smooth``,
    the F the optimiser's merit uses (F itself when None)."""

    x: np.ndarray
    f: float
    values: dict[str, float] = field(default_factory=dict)
    smooth: float | None = None
    status: str = "ok"
    traces: Traces | None = None

    @property
    def failed(self) -> bool:
        """Whether its simulation failed (the status does not start with ``"ok"``)."""
        return not self.status.startswith("ok")

    @property
    def merit(self) -> float:
        """The F the optimiser compares points by: ``smooth`` where given, else ``f``."""
        return self.f if self.smooth is None else self.smooth


def rounded(r: np.ndarray, eps) -> tuple[float, np.ndarray]:
    """Σ |r| with the kink rounded (Huber): |r| where |r| ≥ ε, r²/2ε + ε/2 inside; and its
    derivative in r. Exact beyond ε, continuous in value and slope."""
    a = np.abs(r)
    inside = a < eps
    return (float(np.sum(np.where(inside, 0.5 * r * r / eps + 0.5 * eps, a))),
            np.where(inside, r / eps, np.sign(r)))


def constraint_rows(bounds) -> list[tuple[str, float, float, float]]:
    """Per scaled constraint row (measure, bound, sign, scale): g = sign·(v − bound)/scale ≥ 0 when
    met, i.e. (upper − v)/|upper| and (v − lower)/|lower|."""
    rows = []
    for c in bounds:
        if c.upper is not None:
            rows.append((c.name, c.upper, -1.0, max(abs(c.upper), 1e-300)))
        if c.lower is not None:
            rows.append((c.name, c.lower, 1.0, max(abs(c.lower), 1e-300)))
    return rows


def constraint_values(bounds, values: dict[str, float]) -> np.ndarray:
    """Scaled constraints g ≥ 0 when met (:func:`constraint_rows`)."""
    return np.array([sign * (values[name] - bound) / scale for name, bound, sign, scale in constraint_rows(bounds)],
                    dtype=float)


def max_violation(bounds, values: dict[str, float]) -> float:
    """The largest relative constraint violation (0 when every constraint holds)."""
    g = constraint_values(bounds, values)
    return float(max(0.0, -g.min())) if g.size else 0.0


def rank(f: float, maxcv: float, tol_con: float) -> tuple[bool, float]:
    """The order of results: feasible (max violation ≤ TolCon) first, then the lower F. The one rule
    by which an optimiser keeps the better of two points or results."""
    return maxcv > tol_con, f


def fd_steps(fd_step: float | np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Relative step h·max(|x|, lower bound) (h one, or one per variable); backward where a forward
    step leaves the bounds."""
    h = fd_step * np.maximum(np.abs(x), lower)
    return np.where(x + h > upper, -h, h)


def fd_points(x: np.ndarray, steps: np.ndarray, central: bool = False) -> list[np.ndarray]:
    """x, its forward neighbours x + hᵢeᵢ and, with ``central``, its backward ones x − hᵢeᵢ."""
    e = np.eye(len(x))
    return [x] + [x + steps[i] * e[i] for i in range(len(x))] + ([x - steps[i] * e[i] for i in range(len(x))]
                                                                  if central else [])


def key(x) -> tuple[float, ...]:
    """A point as a hashable key (the exact floats)."""
    return tuple(float(v) for v in x)
