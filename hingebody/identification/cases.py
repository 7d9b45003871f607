"""Several tests in one identification: cases (a scenario, a reference, their map, weights and
constraints, the car brought to the test's mass and speed) that share one set of design variables.

F is Σ_c W_c · F_c(x) / N_c: each case's Eq. 3.1 over its own accelerometers, divided by N_c, the
Eq. 3.1 of a model that carries nothing (N_c = Σᵢ wᵢ Σₜ |a_ref,i|·1e-4, the reference's own L1
size), so that a case counts by how well it is fitted, not by its length (samples), its
accelerometers' count or its pulse's magnitude; W_c is the case's ``weight`` (default 1). The
constraints hold per case (each against its own raw model). A point of an n-case problem is n
crashes, run in one batch on the shared executor (:class:`.arrays.ArrayEvaluator`), each case's
simulations checkpointed in ``cases/NAME/history.csv``.
"""

from __future__ import annotations

import time
from functools import cached_property
from concurrent.futures import Executor
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, expect
from ..files import work_folder
from ..provenance import provenance, vehicle_files
from ..vehicle import Vehicle
from .arrays import ArrayEvaluator, array_constraints, array_problem, model_evaluators, raw_constraints, split
from .evaluate import ProblemFunction, executor_for
from .named import NamedResult
from .objective_l1 import OBJECTIVE_FACTOR, error_table, objective
from .optimisers.global_method import SearchOptions
from .optimisers.sqp import Options, solve
from .problem import Problem
from .ratings import attainable, ratings
from .procedure import _global, check_arguments, default_options, enough_for_a_gradient, session
from .variables import outer

MARKER = "cases"  # every several-case identification folder holds it from the start


@dataclass
class Cases:
    """The cases of one identification: a :class:`.problem.Problem` each (same design variables),
    their weights W_c and the car the design variables belong to (``vehicle``, for ``vehicle/``)."""

    problems: dict[str, Problem]
    vehicle: Vehicle
    weights: dict[str, float] = field(default_factory=dict)
    source: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.problems:
            raise InputError("no case; allowed: one or more [[case]] tables", key="case")
        first = self.first
        for name, p in self.problems.items():
            if p.groups != first.groups or not (np.array_equal(p.lower, first.lower)
                                                and np.array_equal(p.upper, first.upper)):
                raise InputError(f"case {name!r} has other design variables or bounds than the first "
                                 f"({', '.join(p.groups)} against {', '.join(first.groups)})", key="case")
            if p.criterion.kind != "l1-acceleration":
                raise InputError(f"case {name!r}: several cases share seed 001's Eq. 3.1; its objective is "
                                 f"{p.criterion.kind!r}", key="objective")
        self.weights = {n: float(self.weights.get(n, 1.0)) for n in self.problems}

    @property
    def first(self) -> Problem:
        """The first case's problem; its design variables and bounds are every case's."""
        return next(iter(self.problems.values()))

    @cached_property
    def norms(self) -> dict[str, float]:
        """N_c: Eq. 3.1 of a model that carries nothing, per case."""
        return {n: OBJECTIVE_FACTOR * sum(p.weights[a] * float(np.abs(t.acc).sum()) for a, t in p.targets.items())
                for n, p in self.problems.items()}

    @property
    def coefficients(self) -> dict[str, float]:
        """W_c / N_c, what multiplies each case's F."""
        return {n: self.weights[n] / norm for n, norm in self.norms.items()}

    def describe(self) -> dict:
        """The cases for ``problem.json``: each problem's description with its weight W_c and normaliser
        N_c, and where it came from (``source``: the vehicle's and the spec's paths)."""
        return {"cases": {n: {**p.describe(), "weight": self.weights[n], "normaliser N": self.norms[n]}
                          for n, p in self.problems.items()}, **{k: str(v) for k, v in self.source.items()}}


def identify_cases(cases: Cases, *, method: str = "local", search: SearchOptions | None = None, x0=None,
                   options: Options | None = None, executor: Executor | None = None, workers: int | None = None,
                   scheduler: str | None = None, out: str | Path | None = None, resume: bool = False,
                   progress: bool = False, report: bool = True) -> NamedResult:
    """Identify one set of design variables against every case at once (:func:`hingebody.identify`'s
    parameters; ``method`` "local" is the SQP from x₀, "global" its phase then the polishes).

    Returns
    -------
    NamedResult
        ``x``, ``fun`` (Σ_c W_c F_c/N_c), ``fun0``, ``success``, ``message``, ``nit``, ``nfev``,
        ``maxcv``, ``cases`` (per case: F_c initial and identified, its normalised share, the error
        tables and, with ``out`` and ``report``, the ISO/TS 18571 ratings and the attainable fit),
        ``simulations``, ``wall_time``, ``problem``, ``provenance``.
    """
    expect(cases, Cases, "cases")
    check_arguments(x0=x0, workers=workers, out=out, resume=resume, progress=progress, report=report)
    if method not in ("local", "global"):
        raise ValueError(f"method must be one of local, global, got {method!r}")
    prob = array_problem(cases.problems, coefficients=cases.coefficients)
    options = options or default_options(cases)
    search = search or SearchOptions()
    enough_for_a_gradient(options.budget(prob.n), prob.n, "options.MaxFunEvals")
    if method == "global":
        search.check()
    t_start = time.perf_counter()
    start = prob.vector(1.0 if x0 is None else x0, "x0")
    description = cases.describe() | {"method": method}
    with work_folder(out, marker=MARKER, resume=resume) if out is not None else nullcontext() as folder:
        histories: dict = {}
        try:
            planned = (options.budget(prob.n) + 1) * len(cases.problems) if method == "local" else None
            with session(folder, prob.groups, description, resume, progress,
                         lambda x: outer(prob.variables, x), planned, files=_inputs(cases)) as (record, bar):
                with executor_for(workers, scheduler, executor) as ex:
                    evaluators = model_evaluators(cases.problems, ex, histories,
                                                  folder / MARKER if folder is not None else None, resume,
                                                  bar.simulation)
                    arr = ArrayEvaluator(evaluators)
                    cons = array_constraints(raw_constraints(cases.problems, arr))
                    fun = ProblemFunction(prob, cons, arr)

                    def recorded(label: str, row: dict) -> None:
                        record(label, row | {"simulations": len(arr.used)})
                    if method == "global":
                        phase, results, _ = _global(prob, fun, arr, start, search, options, recorded, None)
                    else:
                        arr.max_fev = len(arr.used) + options.budget(prob.n)
                        phase, results = None, [solve(fun, start, prob.lower, prob.upper, prob.steps, cons, options,
                                                      "x0", recorded)]
                    best = min(results, key=lambda r: (r.maxcv > options.tol_con, r.fun))
                    nfev = len(arr.used)
                    at = dict(zip(("initial", "identified"), arr([start, best.x])))
                    details = ({n: ev.detail([start, best.x], "result") for n, ev in evaluators.items()}
                               if report and folder else None)
        finally:
            for h in histories.values():
                h.close()
        res = NamedResult.fitted(
            prob.parameters.fitted(best.x, start), fun=best.fun, fun0=objective(prob, at["initial"].measures),
            success=best.success, message=f"{method} ({len(cases.problems)} cases): {best.message}", nit=best.nit,
            nfev=nfev, maxcv=best.maxcv, method=method, start=best.label,
            cases=_per_case(cases, at, details),
            iterations=[{**row, "x": prob.scales(row["x"])} for row in best.iterations],
            simulations={"optimiser": nfev, "simulated": sum(ev.simulations for ev in evaluators.values()),
                         "crashes a point": len(cases.problems)},
            wall_time=time.perf_counter() - t_start, problem=description)
        if phase is not None:
            res["global"] = phase
        res["provenance"] = provenance(_inputs(cases))
        if folder is not None:
            _write(res, cases, prob, folder, details)
        return res


def _per_case(cases: Cases, at: dict, details: dict | None) -> dict:
    out: dict[str, dict] = {}
    coefficients = cases.coefficients
    for n, p in cases.problems.items():
        m = {k: split(e.measures, n) for k, e in at.items()}
        f = {k: objective(p, v) for k, v in m.items()}
        entry: dict = {"F initial": f["initial"], "F identified": f["identified"],
                 "share of F (W F / N)": coefficients[n] * f["identified"], "weight": cases.weights[n],
                 "normaliser N": cases.norms[n], "scenario": p.scenario.name,
                 "errors": {k: error_table(p, v) for k, v in m.items()}}
        if details:
            initial, identified = (d.get("result") for d in details[n])
            if initial is not None and identified is not None:
                entry["ratings"] = {"initial": ratings(p, initial), "identified": ratings(p, identified)}
                entry["attainable"] = attainable(p, identified, entry["ratings"]["identified"])
        out[n] = entry
    return out


def _inputs(cases: Cases) -> dict[str, object]:
    """The files the cases were made from: the vehicle, the spec and each case's reference."""
    return {"vehicle": cases.source.get("vehicle path") or vehicle_files(cases.vehicle),
            "spec": cases.source.get("spec"),
            **{f"reference {n}": p.source.get("reference path") for n, p in cases.problems.items()}}


def _write(res: NamedResult, cases: Cases, prob: Problem, folder: Path, details: dict | None) -> None:
    """result.json, tables.md, the identified car's vehicle/; with ``details``, the objective history
    and each case's best/ and model-vs-reference plots."""
    from ..run_writer import write_run
    from .plots import plot_accelerometer, plot_history
    from .report import write_result, write_vehicle, write_whole
    write_result(res, folder)
    lines = ["# Identification against several cases", "", f"{res.message}", "",
             "F = Σ_c W_c·F_c/N_c (N_c: Eq. 3.1 of a model that carries nothing)", "",
             "| variable | x0 | x |", "|---|---|---|"]
    lines += [f"| {k} | {res.x0_dict[k]:.6g} | {v:.6g} |" for k, v in res.x_dict.items()]
    lines += ["", "| case | scenario | F_c initial | F_c identified | W·F/N | R identified (per accelerometer) |",
              "|---|---|---|---|---|---|"]
    for n, c in res.cases.items():
        r = ", ".join(f"{a} {v['overall R']:.3f}" for a, v in c.get("ratings", {}).get("identified", {}).items())
        lines.append(f"| {n} | {c['scenario']} | {c['F initial']:.5g} | {c['F identified']:.5g} | "
                     f"{c['share of F (W F / N)']:.4g} | {r} |")
    write_whole(folder / "tables.md", "\n".join(lines) + "\n")
    if details:
        plot_history(res, folder / "objective_history.png")
        for n, p in cases.problems.items():
            initial, identified = (d.get("result") for d in details[n])
            if initial is None or identified is None:
                continue
            write_run(identified, p.vehicle, folder / MARKER / n / "best", pictures=True)
            for a, t in p.targets.items():
                plot_accelerometer(a, t, initial, identified, p, folder / MARKER / n / f"model_vs_reference_{a}.png")
    vehicle_problem = replace(cases.first, vehicle=cases.vehicle, source=dict(cases.source))
    write_vehicle(vehicle_problem, res, folder / "vehicle")
