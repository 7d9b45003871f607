"""SQP from one start (:func:`solve`): each iteration solves a local model of the objective with
SLSQP (default) or trust-constr inside a trust region, built from the residual traces of
parallel forward differences. It takes a batch callable (:mod:`.base`) and an FD step, so it
runs on an analytic function as well as on a crash.

Why a model of the traces: a forward-difference gradient costs n + 1 simulations, and
those runs give not just ∇F but every residual trace r(x + hᵢeᵢ). So each iteration
linearises the traces, r(x + d) ≈ r + J·d, and the subproblem is Eq. 3.1 (its |r|
rounded, :func:`.base.rounded`) of the linearised traces, with the velocity
(displacement) error constraints of the linearised traces and linearised scalar
constraints (peak, crush). That model keeps the L1 sum's sign changes, sample by
sample, where a quadratic model built from gradients of F alone (plain SLSQP on F)
stalled: on the 5-group GCM recovery it stopped 8 % short of the truth (see the README).
A function that gives no traces (a seed 000 objective, an array of models, any F) gets a
quasi-Newton model (:class:`QuasiNewton`) in the same trust region.

Why SLSQP for the subproblem: it is fmincon's SQP of seed 001 (BFGS, an active-set QP per
step, bounds and inequality constraints); on the model it costs milliseconds.
trust-constr is the alternative. The trust region (|d|∞ ≤ R) replaces fmincon's line
search: a step is simulated together with its n forward-difference neighbours (n + 1
runs in parallel); it is taken when it lowers the exact-penalty merit F + μ·Σ violations
(μ at least twice the subproblems' largest multiplier, so the merit's minimum is the
constrained one); R doubles when the model predicted well (ρ > 0.75) on the region's edge
and halves when it did not (ρ < 0.25, or the step is refused). From an infeasible start the linearised
constraints are relaxed to a fraction of the present violation, so a step always exists.
A step that lowers F but crosses a constraint the model thought met corrects the model's
constraints by the error seen (a second-order correction) and is solved again. When a
step within 4 FD steps of the centre is refused or poorly predicted (ρ < 0.25), the
forward differences' O(h) error is what the model gets wrong, so from there on the traces
are differenced centrally (2n + 1 runs per iteration). An accepted step never shrinks the
region below the FD resolution; a refused step there ends the run, and so do three
accepted steps in a row there that the model predicted poorly (ρ < 0.25: a valley
crawled at the resolution).

fmincon's Table 2 criteria, mapped:
- TolFun (0.01, in F's units): the run converges when the model predicts a decrease of F
  below TolFun from a feasible point.
- TolX (0.1): the first trust region R; the run also ends when R falls below the
  forward-difference step (a quarter of it with central differences): the traces are
  no better resolved than that.
- TolCon (1e-6): the largest relative violation a success may have.
- MaxIter (400): iterations. MaxFunEvals (100·n): simulations, finite-difference ones included.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from collections.abc import Mapping
from typing import Any
from dataclasses import dataclass, replace, field

import numpy as np
from scipy.optimize import BFGS, LinearConstraint, NonlinearConstraint, minimize

from ..checks import Bad, integer, number
from .base import (BudgetExhausted, Point, constraint_rows, constraint_values, fd_points, fd_steps, key, max_violation,
                   rank, rounded)

METHODS = ("slsqp", "trust-constr")
POOR_AT_RESOLUTION = 3  # accepted steps in a row at the FD resolution with rho < 0.25 end the run
MAX_CORRECTIONS = 2  # second-order corrections of the constraints per centre
CENTRAL_BELOW = 4.0  # a refused step inside this many FD steps switches to central differences
RELAXATIONS = (0.0, 0.5, 0.9, 1.0)  # fractions of the present violation the linearised constraints may keep
FINE_TOL_FUN = 1e-8  # TolFun for an objective of order 0.1 (seed 000's Φ*², an array's); Eq. 3.1's F is of order 10


@dataclass
class Options:
    """Optimiser settings; the tolerances are seed 001's Table 2 (fmincon names in comments)."""

    method: str = "slsqp"
    tol_fun: float = 0.01  # TolFun
    tol_x: float = 0.1  # TolX
    tol_con: float = 1e-6  # TolCon
    max_iter: int = 400  # MaxIter
    max_fev: int | None = None  # MaxFunEvals, default 100·n

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """InputError naming the option (in Table 2's name) that is out of its range (:data:`RULES`)."""
        from ...errors import InputError
        if self.method not in METHODS:
            raise InputError(f"{self.method!r} is not a subproblem solver; allowed: {', '.join(METHODS)}",
                             key="options.method")
        for name, (field_, rule) in RULES.items():
            v = getattr(self, field_)
            if v is None and field_ == "max_fev":
                continue
            try:
                rule(v)
            except Bad as e:
                raise InputError(e.message, key=f"options.{name}") from None

    def budget(self, n: int) -> int:
        """MaxFunEvals for ``n`` design variables: ``max_fev``, default 100·n."""
        return self.max_fev if self.max_fev is not None else 100 * n

    def with_names(self, options: Mapping[str, object]) -> Options:
        """These options with ``{name: value}`` in seed 001's Table 2 names (TolFun, TolX, TolCon,
        MaxIter, MaxFunEvals) or scipy's (ftol, xtol, ctol, maxiter, maxfev; ``method``)."""
        from ...errors import InputError
        fields: dict[str, Any] = {}
        for k, v in options.items():
            if k not in OPTION_NAMES:
                raise InputError(f"unknown option {k!r}; allowed: {', '.join(OPTION_NAMES)}", key="options")
            fields[OPTION_NAMES[k]] = v
        return replace(self, **fields)


# each option by its seed 001 (Table 2, fmincon) name: its field and its range, for Options and the specs alike
RULES = {"TolFun": ("tol_fun", number(0, above=True)), "TolX": ("tol_x", number(0, above=True)),
         "TolCon": ("tol_con", number(0)), "MaxIter": ("max_iter", integer(1)),
         "MaxFunEvals": ("max_fev", integer(1))}
# an option's seed 001 (fmincon) name and its scipy spelling, onto Options' fields
OPTION_NAMES = {"TolFun": "tol_fun", "TolX": "tol_x", "TolCon": "tol_con", "MaxIter": "max_iter",
                "MaxFunEvals": "max_fev", "ftol": "tol_fun", "xtol": "tol_x", "ctol": "tol_con", "maxiter": "max_iter",
                "maxfev": "max_fev", "method": "method"}


@dataclass
class StartResult:
    """One SQP run (:func:`solve`) from one start.

    Attributes
    ----------
    label : str
        The start's name (``"x0"``, or a candidate's label).
    x0, x : ndarray
        Where it started and where it ended.
    fun, fun0 : float
        F at ``x`` and at the start (its first iterate).
    maxcv : float
        The largest constraint violation at ``x``.
    nit : int
        Iterations, the start not counted.
    nfev : int
        Distinct points it asked for (finite-difference neighbours included, cached ones too).
    success : bool
        Converged, within TolCon, and the run at ``x`` did not fail.
    message : str
        Why it ended.
    iterations : list of dict
        The rows that ``on_iteration`` got, one per iterate.
    """

    label: str
    x0: np.ndarray
    x: np.ndarray
    fun: float
    fun0: float
    maxcv: float
    nit: int
    nfev: int
    success: bool
    message: str
    iterations: list[dict] = field(default_factory=list)


def _column(v: list, i: int, n: int, steps: np.ndarray, central: bool):
    """The i-th finite-difference column of the values ``v`` (centre, forward, [backward])."""
    if central:
        return (v[1 + i] - v[1 + n + i]) / (2.0 * steps[i])
    return (v[1 + i] - v[0]) / steps[i]


class Model:
    """The objective (rounded) and the scaled constraints g ≥ 0 of the traces linearised at x.

    ``points``: the centre, then per variable its forward neighbour x + hᵢeᵢ and, for
    central differences, its backward one x − hᵢeᵢ (``central``); each with its traces."""

    def __init__(self, bounds: list, points: list[Point], steps: np.ndarray, central: bool = False) -> None:
        self.x = np.array(points[0].x)
        self.constraints = bounds
        n = len(steps)
        traces = [p.traces for p in points if p.traces is not None]  # every point has them (linearise)

        def stack(vs: list) -> tuple[np.ndarray, np.ndarray]:
            r = [np.asarray(v, dtype=float) for v in vs]
            return r[0], np.column_stack([_column(r, i, n, steps, central) for i in range(n)])

        self.r, self.J = stack([t.r for t in traces])
        self.eps, self.factor = traces[0].eps, traces[0].factor
        self.shift = 0.0  # a second-order correction: the constraints' error seen at a refused step
        self.parts: list[tuple[float, object]] = []  # per constraint: (value at x, trace model or linear gradient)
        for c in bounds:
            v0 = points[0].values[c.name]
            if c.name in traces[0].values:
                r, J = stack([t.values[c.name][0] for t in traces])
                eps = traces[0].values[c.name][1]
                self.parts.append((v0, (r, J, eps, rounded(r, eps)[0])))
            else:
                m = [p.values[c.name] for p in points]
                self.parts.append((v0, np.array([_column(m, i, n, steps, central) for i in range(n)])))

    def f(self, d: np.ndarray) -> tuple[float, np.ndarray]:
        """The model's rounded F at x + d (the linearised residuals through :func:`.base.rounded`) and its gradient."""
        s, ds = rounded(self.r + self.J @ d, self.eps)
        return self.factor * s, self.factor * (self.J.T @ ds)

    def values(self, d: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
        """The constrained measures at x + d and their gradients (rows)."""
        out, grads = {}, []
        for c, (v0, m) in zip(self.constraints, self.parts):
            if isinstance(m, tuple):
                r, J, eps, s0 = m
                s, ds = rounded(r + J @ d, eps)
                out[c.name], g = v0 + s - s0, J.T @ ds
            else:
                out[c.name], g = v0 + float(m @ d), m
            grads.append(g)
        return out, np.array(grads).reshape(len(self.constraints), len(d))

    def g(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled constraints (:func:`.base.constraint_values`) and their Jacobian."""
        v, grads = self.values(d)
        grad = {c.name: g for c, g in zip(self.constraints, grads)}
        rows = constraint_rows(self.constraints)
        return (constraint_values(self.constraints, v) + self.shift,
                np.array([sign * grad[name] / scale for name, _, sign, scale in rows]).reshape(len(rows), len(d)))


class QuasiNewton:
    """The model when the points carry no traces: F's finite-difference gradient with a
    damped-BFGS Hessian carried from the previous centre, and linearised constraints. Same
    interface as :class:`Model`."""

    def __init__(self, bounds: list, points: list[Point], steps: np.ndarray, central: bool = False,
                 previous: "Model | QuasiNewton | None" = None) -> None:
        n = len(steps)
        self.x = np.array(points[0].x)
        self.constraints = bounds
        self.shift = 0.0
        f = [p.merit for p in points]
        g = [constraint_values(bounds, p.values) for p in points]
        self.f0 = f[0]
        self.grad = np.array([_column(f, i, n, steps, central) for i in range(n)])
        self.g0 = g[0]
        self.gjac = np.array([_column(g, i, n, steps, central) for i in range(n)]).T.reshape(len(g[0]), n)
        self.B = np.eye(n) * max(abs(self.f0), 1e-12)  # F changes by about itself over a unit change
        if isinstance(previous, QuasiNewton):
            self.B = _damped_bfgs(previous.B, self.x - previous.x, self.grad - previous.grad)

    def f(self, d: np.ndarray) -> tuple[float, np.ndarray]:
        """The quadratic model of the merit at x + d, f₀ + ∇f·d + ½ dᵀBd, and its gradient."""
        return self.f0 + float(self.grad @ d + 0.5 * d @ self.B @ d), self.grad + self.B @ d

    def g(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The linearised scaled constraints at x + d (g ≥ 0 when met) and their Jacobian."""
        return self.g0 + self.gjac @ d + self.shift, self.gjac


def _damped_bfgs(B: np.ndarray, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Powell's damped BFGS update (stays positive definite)."""
    Bs = B @ s
    sBs = float(s @ Bs)
    if sBs <= 0.0:
        return B
    sy = float(s @ y)
    theta = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
    r = theta * y + (1.0 - theta) * Bs
    return B - np.outer(Bs, Bs) / sBs + np.outer(r, r) / float(s @ r)


@dataclass
class Step:
    """A subproblem's answer: the step, the model's F and scaled constraints there, and the
    largest constraint multiplier (in F's units)."""

    d: np.ndarray
    f: float
    g: np.ndarray
    multiplier: float


def subproblem(model: Model | QuasiNewton, lo: np.ndarray, hi: np.ndarray, method: str, margin: float = 0.0) -> Step:
    """The model's minimum within lo ≤ d ≤ hi, its linearised constraints (aiming ``margin``
    inside) relaxed to the smallest fraction of the present violation that the region can meet."""
    n = len(lo)
    g0 = model.g(np.zeros(n))[0] - margin
    f0 = model.f(np.zeros(n))[0]
    scale = 1.0 / max(f0, 1e-300)
    d, lam = np.zeros(n), 0.0
    for theta in RELAXATIONS if g0.size else (0.0,):
        floor = theta * np.minimum(g0, 0.0) + margin
        d, lam = _solve(model, lo, hi, floor, scale, method)
        if not g0.size or np.all(model.g(d)[0] >= floor - 1e-9):
            break
    return Step(d, model.f(d)[0], model.g(d)[0], lam / scale)


def _solve(model: Model | QuasiNewton, lo, hi, floor, scale: float, method: str) -> tuple[np.ndarray, float]:
    """(d, the largest multiplier of the model's constraints, in the scaled objective's units)."""
    n = len(lo)

    def fun(d):
        f, g = model.f(d)
        return scale * f, scale * g

    x0 = np.clip(np.zeros(n), lo, hi)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if method == "slsqp":
            cons = ([{"type": "ineq", "fun": lambda d: model.g(d)[0] - floor, "jac": lambda d: model.g(d)[1]}]
                    if floor.size else [])
            res = minimize(fun, x0, jac=True, method="SLSQP", bounds=list(zip(lo, hi)), constraints=cons,
                           options={"ftol": 1e-10, "maxiter": 200})
            lam = np.asarray(res.get("multipliers", []), dtype=float)
        else:
            cons = [LinearConstraint(np.eye(n), lo, hi)]
            if floor.size:
                cons.append(NonlinearConstraint(lambda d: model.g(d)[0], floor, np.inf,
                                                jac=lambda d: model.g(d)[1], hess=BFGS()))
            res = minimize(fun, x0, jac=True, hess=BFGS(), method="trust-constr", constraints=cons,
                           options={"gtol": 1e-8, "xtol": 1e-10, "maxiter": 500})
            lam = np.asarray(res.v[-1], dtype=float) if floor.size else np.zeros(0)
    lam = lam[: floor.size] if floor.size else lam[:0]
    return np.clip(res.x, lo, hi), float(np.max(np.abs(lam))) if lam.size else 0.0


class _Counted:
    """The batch callable, counting the distinct points this start asked for."""

    def __init__(self, fun) -> None:
        self.fun, self.keys = fun, set[tuple[float, ...]]()

    def __call__(self, points, traces: bool = False) -> list[Point]:
        self.keys.update(key(p) for p in points)
        return self.fun(points, traces)


class _Stopped(Exception):
    """The caller's ``stop`` ended the run early (its reason)."""


def solve(fun, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, fd_step: float | np.ndarray, bounds: list,
          options: Options, label: str = "x0", on_iteration=None, stop=None) -> StartResult:
    """Minimise ``fun`` from ``x0`` within ``lower`` ≤ x ≤ ``upper`` and the ``bounds`` on its
    measures (:class:`.base.Bound`), with relative FD step ``fd_step`` (one, or one per variable).
    ``on_iteration(label, row)`` gets each iteration's {"iteration", "x", "f", "max violation",
    "simulations", "elapsed [s]", "status", "trust radius"}; ``stop(rows)``, called after each,
    may end the run early with a reason (a string; the run is not a success). The path depends
    only on the values returned, so a run with a larger budget, or without ``stop``, retraces a
    shorter one."""
    if options.method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {options.method!r}")
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    fun = _Counted(fun)
    t0 = time.perf_counter()
    iterations: list[dict] = []

    def record(p: Point, status: str, radius: float) -> None:
        row = {"iteration": len(iterations), "x": np.array(p.x), "f": p.f,
               "max violation": max_violation(bounds, p.values), "simulations": len(fun.keys),
               "elapsed [s]": time.perf_counter() - t0, "status": status, "trust radius": radius}
        iterations.append(row)
        if on_iteration:
            on_iteration(label, row)
        why = stop(iterations) if stop else None
        if why:
            raise _Stopped(why)

    box = _Box(fun, bounds, lower, upper, fd_step)
    x = np.clip(np.array(x0, dtype=float), lower, upper)
    radius = options.tol_x
    try:
        centre, model = box.linearise(x)
        record(centre, centre.status, radius)
        fun0 = iterations[0]["f"]
        x, ok, message = _trust_region(box, centre, model, options, record, iterations)
    except (BudgetExhausted, _Stopped) as e:
        if not iterations:
            raise
        fun0 = iterations[0]["f"]
        ok, message = False, (f"stopped: {e}" if isinstance(e, _Stopped) else
                              f"MaxFunEvals ({options.budget(len(x))} simulations) reached")
        x = min((r for r in iterations if not r["status"].startswith("failed")),
                key=lambda r: rank(r["f"], r["max violation"], options.tol_con), default=iterations[0])["x"]
    p = fun([x])[0]  # finished: answered from the cache
    if max_violation(bounds, p.values) > options.tol_con:  # the merit may end over a constraint
        ok_rows = [r for r in iterations if r["max violation"] <= options.tol_con and r["status"].startswith("ok")]
        if ok_rows:
            x = min(ok_rows, key=lambda r: r["f"])["x"]
            p = fun([x])[0]
    maxcv = max_violation(bounds, p.values)
    success = bool(ok and maxcv <= options.tol_con and not p.failed)
    if ok and maxcv > options.tol_con:
        message += f"; but the constraint violation {maxcv:.3g} exceeds TolCon {options.tol_con:g}"
    return StartResult(label, np.array(x0, dtype=float), np.array(x), p.f, fun0, maxcv, len(iterations) - 1,
                       len(fun.keys), success, message, iterations)


@dataclass
class _Box:
    """The function with its bounds and FD step: linearisations and the exact-penalty merit."""

    fun: Callable[..., list[Point]]
    bounds: list
    lower: np.ndarray
    upper: np.ndarray
    fd_step: float | np.ndarray

    def merit_parts(self, p: Point) -> tuple[float, float]:
        """(the smoothed F, Σ of the scaled constraints' violations)."""
        return p.merit, _violation(constraint_values(self.bounds, p.values))

    def linearise(self, x: np.ndarray, central: bool = False,
                  previous: Model | QuasiNewton | None = None) -> tuple[Point, Model | QuasiNewton | None]:
        """Evaluate x with its finite-difference neighbours (together) and build the model; None
        when x or a neighbour fails (a forward neighbour is retried once on the other side)."""
        n = len(x)
        steps = fd_steps(self.fd_step, self.lower, self.upper, x)
        if central:
            central = bool(np.all((x - np.abs(steps) >= self.lower) & (x + np.abs(steps) <= self.upper)))
            steps = np.abs(steps) if central else steps
        pts = list(self.fun(fd_points(x, steps, central), True))
        if pts[0].failed or (central and any(p.failed for p in pts)):
            return pts[0], None
        for i in range(n):
            if pts[i + 1].failed:
                steps[i] = -steps[i]
                p = self.fun([x + steps[i] * np.eye(n)[i]], True)[0]
                if p.failed:
                    return pts[0], None
                pts[i + 1] = p
        if all(p.traces is not None for p in pts):
            return pts[0], Model(self.bounds, pts, steps, central)
        return pts[0], QuasiNewton(self.bounds, pts, steps, central, previous)


def _new_radius(rho: float, step: float, radius: float, width: float, floor: float) -> float:
    """The trust radius after an accepted step: doubled after a good long one, halved after a poor one."""
    if rho > 0.75 and step > 0.9 * radius:
        return min(2.0 * radius, width)
    if rho < 0.25:
        return max(0.5 * step, floor)
    return radius


def _violation(g: np.ndarray) -> float:
    """Σ of the scaled constraints' violations (the exact penalty's measure)."""
    return float(np.sum(np.maximum(-g, 0.0)))


@dataclass
class _Region:
    """The trust region between iterations: its centre and model, radius, the penalty weight μ,
    whether the traces are differenced centrally, the model corrections at this centre and the
    poorly predicted steps in a row at the resolution."""

    centre: Point
    model: Model | QuasiNewton
    radius: float
    mu: float
    central: bool = False
    corrections: int = 0
    poor: int = 0

    def merit(self, box: _Box, p: Point) -> float:
        """The exact-penalty merit φ = F + μ·Σ violations of ``p``."""
        f, v = box.merit_parts(p)
        return f + self.mu * v


def _solve_model(box: _Box, s: _Region, options: Options) -> tuple[Step, float, np.ndarray]:
    """The model's step within the region and the bounds, μ raised to twice its multiplier; (the step,
    the model's F and constraints at the centre)."""
    lower, upper, n = box.lower, box.upper, len(box.lower)
    x = s.model.x
    lo = np.maximum(lower, x - s.radius) - x
    hi = np.minimum(upper, x + s.radius) - x
    st = subproblem(s.model, lo, hi, options.method, options.tol_con)
    s.mu = max(s.mu, 2.0 * st.multiplier)
    return st, s.model.f(np.zeros(n))[0], s.model.g(np.zeros(n))[0]


def _stop_before_step(x: np.ndarray, f_now: float, st: Step, feasible: bool, radius: float, options: Options,
                      iterations: list[dict]) -> tuple[np.ndarray, bool, str] | None:
    """(x, converged, message) where the model predicts less than TolFun from a feasible centre or the
    iterations are spent; None to go on."""
    if feasible and f_now - st.f < options.tol_fun:
        return x, True, (f"the model predicts F to fall by {f_now - st.f:.3g} < TolFun {options.tol_fun:g} "
                         f"(trust radius {radius:.3g})")
    if len(iterations) - 1 >= options.max_iter:
        return x, False, f"MaxIter ({options.max_iter}) reached"
    return None


def _ratio(box: _Box, s: _Region, st: Step, f_now: float, g_now: np.ndarray, trial: Point) -> tuple[float, float]:
    """(the actual decrease of the merit, rho: its ratio to the model's prediction)."""
    pred = f_now - st.f + s.mu * (_violation(g_now) - _violation(st.g))
    actual = s.merit(box, s.centre) - s.merit(box, trial)
    rho = actual / pred if pred > 0 else -np.inf
    return actual, rho


def _accept(s: _Region, trial: Point, better: Model | QuasiNewton, rho: float, step: float, width: float,
            floor: float) -> str:
    """Move the centre to the trial point and resize the region; the new centre's status."""
    s.centre, s.model, s.corrections = trial, better, 0
    s.radius = _new_radius(rho, step, s.radius, width, floor)
    s.poor = s.poor + 1 if rho < 0.25 and s.radius <= floor else 0
    return s.centre.status


def _correctable(s: _Region, trial: Point, trial_model: Model | QuasiNewton | None, trial_violation: float,
                 feasible: bool, options: Options) -> bool:
    """Whether a refused step lowered F but crossed a constraint the model thought met, from a feasible
    centre with corrections left."""
    return (feasible and trial_violation > options.tol_con and trial_model is not None
            and s.corrections < MAX_CORRECTIONS and trial.merit < s.centre.merit)


def _correct(box: _Box, s: _Region, trial: Point, st: Step, trial_violation: float,
             record: Callable[..., Any]) -> None:
    """Lower F but over a constraint the model thought met: correct the model's constraints by the error
    seen, to retry."""
    s.model.shift = s.model.shift + constraint_values(box.bounds, trial.values) - s.model.g(st.d)[0]
    s.corrections += 1
    record(s.centre, f"step refused (violation {trial_violation:.2g}; model constraints corrected)", s.radius)


def _refused(trial: Point, trial_model: Model | QuasiNewton | None, rho: float, trial_violation: float) -> str:
    """The status of a refused step, saying why."""
    why = "failed" if trial.failed else "a neighbour failed" if trial_model is None else \
        f"rho {rho:.2g}, violation {trial_violation:.2g}"
    return f"step refused ({why})"


def _go_central(box: _Box, s: _Region) -> str:
    """The end game: the forward differences' O(h) error is what the model gets wrong, so the centre is
    linearised again with central differences; the note for its status."""
    s.central = True
    _, better_model = box.linearise(s.model.x, s.central, s.model)
    s.model = better_model or s.model
    return "; central differences from here"


def _stop_after_step(s: _Region, accepted: bool, r_min: float) -> tuple[np.ndarray, bool, str] | None:
    """(x, converged, message) where a refused step leaves the region below the finite-difference
    resolution or steps at it keep being predicted poorly; None to go on."""
    if not accepted and s.radius < (r_min / CENTRAL_BELOW if s.central else r_min):
        return s.model.x, True, (f"trust radius {s.radius:.3g} below the finite-difference resolution: converged "
                                 "to it")
    if s.poor >= POOR_AT_RESOLUTION:
        return s.model.x, True, (f"{s.poor} steps at the finite-difference resolution ({s.radius:.3g}) predicted "
                                 "poorly (rho < 0.25): converged to it")
    return None


def _trust_region(box: _Box, centre: Point, model: Model | QuasiNewton | None, options: Options, record,
                  iterations: list[dict]) -> tuple[np.ndarray, bool, str]:
    """The iterations from a linearised start; (x, converged, message). Steps are taken on the
    exact-penalty merit φ = F + μ·Σ violations, μ at least twice the largest multiplier seen."""
    if model is None:
        return np.array(centre.x), False, f"the start cannot be linearised: {centre.status}"
    r_min = float(np.max(box.fd_step * np.maximum(np.abs(model.x), box.lower)))
    width = float(np.max(box.upper - box.lower))
    s = _Region(centre, model, options.tol_x, centre.merit)  # a 100 % violation costs the start's F
    while True:
        x = s.model.x
        st, f_now, g_now = _solve_model(box, s, options)
        feasible = max_violation(box.bounds, s.centre.values) <= options.tol_con
        stop = _stop_before_step(x, f_now, st, feasible, s.radius, options, iterations)
        if stop is not None:
            return stop
        step = float(np.max(np.abs(st.d)))
        trial, trial_model = box.linearise(np.clip(x + st.d, box.lower, box.upper), s.central, s.model)
        actual, rho = _ratio(box, s, st, f_now, g_now, trial)
        trial_violation = max_violation(box.bounds, trial.values)
        floor = r_min / CENTRAL_BELOW if s.central else r_min
        better = trial_model if actual > 1e-6 * abs(s.merit(box, s.centre)) else None
        accepted = better is not None
        if better is not None:
            status = _accept(s, trial, better, rho, step, width, floor)
        elif _correctable(s, trial, trial_model, trial_violation, feasible, options):
            _correct(box, s, trial, st, trial_violation, record)
            continue
        else:
            s.radius = 0.5 * step
            status = _refused(trial, trial_model, rho, trial_violation)
        if rho < 0.25 and not s.central and s.radius < CENTRAL_BELOW * r_min:
            status += _go_central(box, s)
        record(s.centre, status, s.radius)
        stop = _stop_after_step(s, accepted, r_min)
        if stop is not None:
            return stop
