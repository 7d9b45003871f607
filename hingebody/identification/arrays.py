"""Several models as one (seed 000 §4.6–4.7's multi-model calibration, and an identification
against several tests): each model's :class:`~.evaluate.Evaluator` runs a point in one batch on the
shared executor (:class:`ArrayEvaluator`, measures merged as "model | measure"), and the objective
over the models (:class:`ArrayCriterion`) is Σⱼ cⱼ·Fⱼ for seed 001's Eq. 3.1 and √(Σⱼ vⱼ²) for the
seed 000 objectives (Eq. 28).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .checkpoint import History, NoHistory
from .evaluate import Evaluation, Evaluator, raw_model
from .objective_l1 import objective, resolve
from .optimisers.base import BudgetExhausted, max_violation
from .problem import Constraint, Problem

SEP = " | "  # model | measure, in the merged measures of the array


class ArrayEvaluator:
    """Several variants' Evaluators as one: a point runs on each (one batch on the shared executor);
    the Evaluation's measures are theirs merged, keyed "variant | measure"."""

    def __init__(self, evaluators: dict[str, Evaluator], max_fev: int = 10 ** 9) -> None:
        self.evaluators, self.max_fev = evaluators, max_fev
        self.used: set[tuple[float, ...]] = set()

    def __call__(self, points) -> list[Evaluation]:
        keys = [Evaluator.key(p) for p in points]
        new = [k for k in dict.fromkeys(keys) if k not in self.used]
        if len(self.used) + len(new) > self.max_fev:
            raise BudgetExhausted
        self.used.update(new)
        pending = {name: ev.submit(points) for name, ev in self.evaluators.items()}
        done = {name: self.evaluators[name].finish(p) for name, p in pending.items()}
        out = []
        for i, k in enumerate(keys):
            evs = {name: d[i] for name, d in done.items()}
            bad = [f"{n}: {e.status}" for n, e in evs.items() if e.failed]
            merged = {f"{n}{SEP}{m}": v for n, e in evs.items() for m, v in e.measures.items()}
            out.append(Evaluation(-1, k, "; ".join(bad) if bad else "ok", sum(e.wall for e in evs.values()), merged,
                                  all(e.replayed for e in evs.values())))
        return out

    def residual_traces(self, points) -> tuple[list[Evaluation], list[dict | None]]:
        """The merged evaluations of ``points`` and their residual traces, keyed "model | accelerometer"
        (None where a model's run failed): what the SQP's Gauss–Newton model of Σ cⱼ·Fⱼ is built from."""
        evs = self(points)
        per = {name: ev.residual_traces(points)[1] for name, ev in self.evaluators.items()}
        merged: list[dict | None] = []
        for i in range(len(points)):
            parts = {name: tr[i] for name, tr in per.items()}
            merged.append({f"{name}{SEP}{a}": v for name, t in parts.items() for a, v in (t or {}).items()}
                          if all(t is not None for t in parts.values()) else None)
        return evs, merged

    @property
    def simulations(self) -> int:
        """The simulations its evaluators have run, all models together (replayed ones not counted)."""
        return sum(ev.simulations for ev in self.evaluators.values())


@dataclass(frozen=True, eq=False)
class ArrayCriterion:
    """The objective over several models: √(Σⱼ vⱼ²) (seed 000, Eq. 28) or Σⱼ cⱼ·Fⱼ (Eq. 3.1, cⱼ from
    ``coefficients``, default 1); ``squared``: Σⱼ vⱼ², smooth where the root is a cone at a perfect
    fit (the SQP polishes that)."""

    problems: dict[str, Problem]
    squared: bool = False
    coefficients: dict[str, float] = field(default_factory=dict)
    kind = "array"
    fine = True

    @property
    def traced(self) -> bool:
        """Eq. 3.1 over weighted cases: the SQP models F from the residual traces, as for one model."""
        return bool(self.coefficients) and next(iter(self.problems.values())).criterion.kind == "l1-acceleration"

    def parts(self, m: dict[str, float]) -> dict[str, float]:
        """Each model's own F from the merged measures ``m``, by model name."""
        return {n: objective(p, split(m, n)) for n, p in self.problems.items()}

    def value(self, m: dict[str, float], smooth: bool = False) -> float:
        """F over the models from the merged measures ``m``: Σⱼ cⱼ·Fⱼ for Eq. 3.1 models, else √(Σⱼ Fⱼ²)
        (Σⱼ Fⱼ² when ``squared``); ``smooth`` is ignored, the models' own F are taken as they are."""
        parts = self.parts(m)
        v = list(parts.values())
        if next(iter(self.problems.values())).criterion.kind == "l1-acceleration":
            return float(sum(self.coefficients.get(n, 1.0) * f for n, f in parts.items()))
        s = float(sum(x * x for x in v))
        return s if self.squared else float(np.sqrt(s))

    def measures(self, result) -> dict[str, float]:
        """None of its own (empty): an array's runs are its models', whose measures :class:`ArrayEvaluator` merges."""
        return {}  # an array's runs are its variants' (ArrayEvaluator merges their measures)

    def penalty(self) -> dict[str, float]:
        """Empty: each model's evaluator charges its own failed runs."""
        return {}

    def explained(self) -> None:
        """None: no F that the references' noise explains is known for an array."""
        return None

    def describe(self) -> dict:
        """The criterion for ``problem.json``: the model names, ``squared`` and any coefficients."""
        return {"models": list(self.problems), "squared": self.squared,
                **({"coefficients": dict(self.coefficients)} if self.coefficients else {})}


def split(m: dict[str, float], name: str) -> dict[str, float]:
    """One variant's measures out of an array's merged ones."""
    pre = f"{name}{SEP}"
    return {k[len(pre):]: v for k, v in m.items() if k.startswith(pre)}


def array_problem(problems: dict[str, Problem], squared: bool = False,
                  coefficients: dict[str, float] | None = None) -> Problem:
    """A Problem standing for the array (what optimise.solve needs: groups, bounds, fd step, objective)."""
    first = next(iter(problems.values()))
    c = dict(coefficients or {})
    out = replace(first, criterion=ArrayCriterion(problems, squared, c), constraints=[], design={})
    if c:  # the residual layout of the traced model: every model's accelerometers, weighted by cⱼ·wᵢ
        out.targets = {f"{n}{SEP}{a}": t for n, p in problems.items() for a, t in p.targets.items()}
        out.weights = {f"{n}{SEP}{a}": c[n] * w for n, p in problems.items() for a, w in p.weights.items()}
    return out


def array_constraints(constraints: dict[str, list[Constraint]]) -> list[Constraint]:
    """Each variant's resolved constraints, renamed onto the merged measures."""
    return [replace(c, kind=f"{n}{SEP}{c.kind}") for n, cs in constraints.items() for c in cs]


def model_evaluators(problems: dict[str, Problem], executor, histories: dict, folder: Path | None, resume: bool,
                     on_simulation=None) -> dict[str, Evaluator]:
    """One Evaluator a model on the shared ``executor``, its history in ``folder/NAME/history.csv``
    (added to ``histories``, which the caller closes)."""
    out = {}
    for n, p in problems.items():
        if folder is not None:
            (folder / n).mkdir(parents=True, exist_ok=True)
        histories[n] = History(folder / n / "history.csv", p, resume) if folder is not None else NoHistory()
        out[n] = Evaluator(p, executor, histories[n], 10 ** 9, on_simulation=on_simulation)
    return out


def raw_constraints(problems: dict[str, Problem], evaluator: ArrayEvaluator,
                    what: str = "the raw model (all factors 1)") -> dict[str, list[Constraint]]:
    """Each model's constraints with "raw" bounds replaced by its own raw model's values (run through
    ``evaluator``, which counts it)."""
    raw = raw_model(evaluator, next(iter(problems.values())).n, what)
    return {n: resolve(p.constraints, split(raw.measures, n)) for n, p in problems.items()}


def batch_for(problem: Problem, evaluator, constraints: list[Constraint]):
    """``points -> [(f, max violation)]`` through ``evaluator`` (one parallel batch)."""
    def batch(points):
        return [(objective(problem, e.measures), max_violation(constraints, e.measures)) for e in evaluator(points)]
    return batch
