"""Variables chosen by the measurement (``--variables auto``): a forward selection over the candidate
kinds of every design group.

The candidates are each group's ``force``, ``onset``, ``stretch`` and ``unloading`` (those of
:class:`SelectOptions` ``kinds`` that make a valid variable of the group: an onset only on a group
of one nature, crush or rotation; bounds that keep every law valid). From the raw model, each round

1. **screens** every candidate not yet kept at the current point: two probes, ``probe`` of its
   bound range either side, give F along it (the least of the parabola through the three points
   predicts what it can buy alone) and its secant sensitivity, the column J_k of the weighted
   acceleration residuals; a column that lies within ``distinct`` of the kept ones' span (the
   relative norm of its part outside it) cannot be told apart from them and is passed over;
2. **fits** the best-predicting candidate with the kept ones (the SQP of :mod:`.optimisers.sqp`,
   from the current point) and keeps it when F falls by at least ``gain`` of its value;

until no candidate predicts that gain, F is down to what the reference's noise explains, or the
``budget`` of simulations is spent. The report lists every round: the candidates' predicted F,
the one tried, F before and after, kept or not, and the simulations it took.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from ..vehicle import Vehicle
from .optimisers.base import BudgetExhausted
from .optimisers.sqp import Options, solve
from .problem import Problem, _bounds
from .variables import make_variables

KINDS = ("force", "onset", "stretch", "unloading")


@dataclass
class SelectOptions:
    """The forward selection's settings (spec ``[select]``)."""

    kinds: tuple[str, ...] = KINDS
    budget: int = 400  # simulations of the whole selection, screens and fits
    gain: float = 0.05  # the relative fall of F a kept variable must buy
    distinct: float = 0.1  # a sensitivity less than this outside the kept ones' span is not determinable
    probe: float = 0.1  # the screen's probes either side, a fraction of each candidate's bound range
    fit_fev: int | None = None  # simulations of one round's fit (default 30 per variable)

    def check(self) -> None:
        """Raise InputError for an unknown or empty ``kinds``, or a budget, gain, distinct or probe out of range."""
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise InputError(f"select.kinds: {bad or 'none'}; allowed: {', '.join(KINDS)}", key="select.kinds")
        if not (self.budget >= 2 and 0 < self.gain < 1 and 0 < self.distinct < 1 and 0 < self.probe <= 0.5):
            raise InputError("select: budget >= 2, 0 < gain < 1, 0 < distinct < 1 and 0 < probe <= 0.5", key="select")


def candidates(vehicle: Vehicle, groups: list[str], kinds: tuple[str, ...], bounds=None) -> dict[str, list[str]]:
    """Per group, the ``kinds`` that make valid variables of it together (in ``KINDS`` order)."""
    out = {}
    for g in groups:
        chosen: list[str] = []
        for k in (k for k in KINDS if k in kinds):
            trial = chosen + [k]
            try:
                variables = make_variables(vehicle, [g], {g: trial})
                _bounds(vehicle, variables, {v.label: b for v, b in ((v, (bounds or {}).get(v.label))
                                                                     for v in variables) if b} or None)
            except InputError:
                continue
            chosen = trial
        if chosen:
            out[g] = chosen
    return out


@dataclass
class Subspace:
    """The problem's batch callable on the variables ``keep``, the others held at ``base``."""

    fun: object
    keep: list[int]
    base: np.ndarray

    def embed(self, p) -> np.ndarray:
        """The full point: ``base`` with the kept variables set to ``p``."""
        x = self.base.copy()
        x[self.keep] = p
        return x

    def __call__(self, points, traces: bool = False):
        out = self.fun([self.embed(p) for p in points], traces)  # type: ignore[operator]
        for q, p in zip(out, points):
            q.x = np.asarray(p, dtype=float)
        return out


def select(problem: Problem, fun, ev, options: Options, sel: SelectOptions, level: float | None,
           record) -> tuple[list[str], np.ndarray, list[dict]]:
    """The forward selection on ``problem`` (every candidate a variable of it): the labels kept, the
    point reached (all candidates; the others at their raw value) and the rounds' report."""
    n = problem.n
    x = np.ones(n)  # the raw model: every factor 1, every onset 0 (u = 1)
    kept: list[int] = []
    passed: set[int] = set()
    rounds: list[dict] = []
    start = len(ev.used)
    ev.max_fev = start + sel.budget
    centre = fun([x], traces=True)[0]
    f = centre.f
    try:
        while len(kept) + len(passed) < n and (level is None or f > level):
            screen = _screen(problem, fun, x, centre, kept, passed, sel)
            if not screen:
                break
            k = min(screen, key=lambda i: screen[i]["predicted F"])
            predicted = screen[k]["predicted F"]
            entry = {"round": len(rounds) + 1, "F before": f, "tried": problem.groups[k],
                     "screen": {problem.groups[i]: {"predicted F": s["predicted F"], "distinct": s["distinct"],
                                                    "at": problem.variables[i].outer(s["at"])}
                                for i, s in screen.items()}}
            if predicted > f * (1 - sel.gain):
                rounds.append(entry | {"kept": False, "why": f"no candidate predicts {100 * sel.gain:g} % less F"})
                break
            trial = kept + [k]
            sub = Subspace(fun, trial, x)
            begin = x.copy()
            begin[k] = screen[k]["at"]  # from the screen's best point along it
            fit_fev = sel.fit_fev or 30 * len(trial)
            used = len(ev.used)
            ev.max_fev = min(start + sel.budget, used + fit_fev)
            res = solve(sub, begin[trial], problem.lower[trial], problem.upper[trial], problem.steps[trial],
                        fun.constraints, replace(options, max_fev=fit_fev), f"select {len(rounds) + 1}", record)
            ev.max_fev = start + sel.budget
            better = res.maxcv <= options.tol_con and res.fun <= f * (1 - sel.gain)
            rounds.append(entry | {"F after": res.fun, "kept": better, "simulations": len(ev.used) - used,
                                   "fit": res.message})
            if better:
                kept, x = trial, sub.embed(res.x)
                centre = fun([x], traces=True)[0]
                f = centre.f
            else:
                passed.add(k)
    except BudgetExhausted:
        rounds.append({"round": len(rounds) + 1, "why": f"the selection's budget of {sel.budget} simulations is spent"})
    return [problem.groups[i] for i in kept], x, rounds


def _probes(problem: Problem, x: np.ndarray, order: list[int], probe: float) -> tuple[dict[int, list[float]], list]:
    """Per variable of ``order``: the probes ``probe`` of its bound range either side of ``x`` (those inside
    the bounds, else the one clipped to them), and the points of all of them in that order."""
    probes: dict[int, list[float]] = {}
    pts = []
    for i in order:
        span = probe * (problem.upper[i] - problem.lower[i])
        probes[i] = [u for u in (x[i] - span, x[i] + span) if problem.lower[i] <= u <= problem.upper[i]] or \
            [float(np.clip(x[i] + span, problem.lower[i], problem.upper[i]))]
        for u in probes[i]:
            p = x.copy()
            p[i] = u
            pts.append(p)
    return probes, pts


def _secants(x: np.ndarray, centre, order: list[int], probes: dict[int, list[float]],
             evaluated) -> tuple[dict[int, np.ndarray], dict[int, tuple[float, float]]]:
    """Per variable of ``order`` with a probe that ran: its secant sensitivity (the column J_k of the
    residuals) and the parabola's least (F, where) along it."""
    r0 = centre.traces.r
    J: dict[int, np.ndarray] = {}
    best: dict[int, tuple[float, float]] = {}
    for i in order:
        pairs = [(u, next(evaluated)) for u in probes[i]]
        ok = [(u, q) for u, q in pairs if not q.failed and q.traces is not None]
        if not ok:
            continue
        (u1, q1), (u2, q2) = ok[0], ok[-1]
        J[i] = (q2.traces.r - q1.traces.r) / (u2 - u1) if len(ok) > 1 else (q1.traces.r - r0) / (u1 - x[i])
        best[i] = _parabola_min([x[i], *(u for u, _ in ok)], [centre.f, *(q.f for _, q in ok)])
    return J, best


def _predictions(todo: list[int], kept: list[int], J: dict[int, np.ndarray], best: dict[int, tuple[float, float]],
                 size: int, distinct: float) -> dict[int, dict]:
    """Per candidate of ``todo``: its predicted F (infinite where its column lies within ``distinct`` of
    the kept ones' span), where, and how distinct it is; those with a finite prediction."""
    base = np.column_stack([J[i] for i in kept if i in J]) if kept else np.zeros((size, 0))
    out: dict[int, dict[str, float]] = {}
    for i in todo:
        if i not in J or not np.any(J[i]):
            continue
        outside = J[i] - base @ np.linalg.lstsq(base, J[i], rcond=None)[0] if base.shape[1] else J[i]
        share = float(np.linalg.norm(outside) / np.linalg.norm(J[i]))
        low, at = best[i]
        out[i] = {"predicted F": low if share >= distinct else float("inf"), "at": at, "distinct": share}
    return {i: v for i, v in out.items() if np.isfinite(float(v["predicted F"]))}


def _screen(problem: Problem, fun, x: np.ndarray, centre, kept: list[int], passed: set[int],
            sel: SelectOptions) -> dict[int, dict]:
    """Per candidate not kept nor passed over: the lowest F of a parabola through F at the point and
    at two probes ``probe`` of its bound range either side (one where a bound is near), and how far
    its secant sensitivity lies outside the kept ones' span."""
    todo = [i for i in range(problem.n) if i not in kept and i not in passed]
    probes, pts = _probes(problem, x, kept + todo, sel.probe)
    J, best = _secants(x, centre, kept + todo, probes, iter(fun(pts, traces=True)))
    return _predictions(todo, kept, J, best, centre.traces.r.size, sel.distinct)


def _parabola_min(u: list[float], f: list[float]) -> tuple[float, float]:
    """(F, where): the least sample, or the parabola's least value through (u, f) between the
    probes where it is convex and lower still."""
    i = int(np.argmin(f))
    out = (float(f[i]), float(u[i]))
    if len(u) == 3:  # no further than the probes: a parabola says nothing beyond them
        a, b, c = np.polyfit(u, f, 2)
        v = float(np.clip(-b / (2 * a), min(u), max(u))) if a > 0 else u[i]
        if a > 0 and a * v * v + b * v + c < out[0]:
            out = (float(a * v * v + b * v + c), v)
    return out


def restricted(problem: Problem, labels: list[str], x: np.ndarray) -> tuple[Problem, np.ndarray]:
    """The problem of the kept variables only (the others at their raw value), and ``x`` on them."""
    idx = [problem.groups.index(g) for g in labels]
    kinds = {v.kind for i, v in enumerate(problem.variables) if i in idx}
    sub = replace(problem, parameters=problem.parameters.subset(list(labels)),
                  fd_kinds={k: s for k, s in problem.fd_kinds.items() if k in kinds})
    return sub, x[idx]
