"""The identification run: raw model, starts (x₀, user designs, Latin hypercube), the best, the report."""

from __future__ import annotations

import time
from typing import Any
from collections.abc import Mapping
from concurrent.futures import Executor
from contextlib import contextmanager, nullcontext
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from ..errors import InputError, expect
from ..files import work_folder
from ..provenance import provenance, vehicle_files
from .checkpoint import History, Iterations, NoHistory, check_problem
from .evaluate import Evaluation, Evaluator, ProblemFunction, executor_for, raw_model
from .identifiability import identifiability
from .objective_l1 import error_table, explained, objective, resolve
from .optimisers.global_method import BASIN_BAND, SearchOptions, basins, minimize, stalled
from .optimisers.sqp import FINE_TOL_FUN, Options, StartResult, solve
from .problem import Problem, coarsened
from .spec_rules import IDENTIFY, OPTIONS, validate
from .selection import SelectOptions
from .named import NamedResult
from .ratings import attainable, ratings
from .variables import outer


HISTORY = "history.csv"  # every identification folder holds it from its first simulation on


def default_options(problem) -> Options:
    """Table 2's settings; TolFun is in F's units, so a seed 000 objective, and several cases' F
    (each case's relative to its reference's size), get a finer one."""
    fine = problem.criterion.fine if hasattr(problem, "criterion") else True
    return Options(tol_fun=FINE_TOL_FUN) if fine else Options()


def enough_for_a_gradient(budget: int, n: int, key: str) -> None:
    """A start's budget pays at least for its centre and forward differences (n + 1 simulations)."""
    if budget < n + 1:
        raise InputError(f"{budget} simulations cannot pay for one forward-difference gradient of {n} groups; "
                         f"allowed: at least {n + 1} (n + 1)", key=key)


def check_arguments(**given) -> None:
    """The keywords of identify, identify_cases and calibrate checked as the spec checks the keys of
    the same names (:data:`.spec_rules.IDENTIFY`; an array as its list); the flags must be True or False."""
    flags = {k: given.pop(k) for k in ("resume", "progress", "report", "polish") if k in given}
    for k, v in flags.items():
        if not isinstance(v, bool):
            raise InputError(f"{v!r} is not True or False", key=k)
    plain = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in given.items() if v is not None}
    if isinstance(plain.get("designs"), list):
        plain["designs"] = [d.tolist() if isinstance(d, np.ndarray) else d for d in plain["designs"]]
    validate(plain, IDENTIFY)


def starts_for(problem: Problem, x0, designs, starts: int, seed: int) -> list[tuple[str, np.ndarray]]:
    """x₀ (default the raw model, 1), the user's designs, and ``starts`` Latin-hypercube points."""
    out = [("x0", problem.vector(1.0 if x0 is None else x0, "x0"))]
    out += [(f"design {i + 1}", problem.vector(d, "designs")) for i, d in enumerate(designs or [])]
    if starts:
        u = qmc.LatinHypercube(d=problem.n, seed=seed).random(int(starts))
        out += [(f"LHS {i + 1}", problem.lower + p * (problem.upper - problem.lower)) for i, p in enumerate(u)]
    return out


class Progress:
    """Progress of a run: on a terminal a tqdm line (start, iteration, F, max violation, best F,
    simulations, elapsed); elsewhere (a batch log) a line at most every ``LOG_EVERY`` seconds and at
    each phase change: phase, simulations done (of ``planned``), best F, elapsed and an estimate."""

    LOG_EVERY = 30.0  # [s]

    def __init__(self, enabled: bool, planned: int | None = None, what: str = "identify") -> None:
        import sys
        self.bar, self.what = None, what
        self.log = enabled and not sys.stderr.isatty()
        if enabled and not self.log:
            from tqdm import tqdm
            self.bar = tqdm(bar_format=what + " {postfix} [{elapsed}]", postfix="starting")
        self.state: dict[str, Any] = {"start": "", "it": 0, "f": float("nan"), "maxcv": 0.0, "best": float("inf")}
        self.sims, self.planned = 0, planned
        self.t0 = self.last = time.perf_counter()

    def iteration(self, label: str, row: dict) -> None:
        """An optimiser's iteration ``row`` (iteration, f, max violation) of start or stage ``label``."""
        phase = label != self.state["start"]  # a start, a polish, a round of the selection, the phase
        self.state.update(start=label, it=row["iteration"], f=row["f"], maxcv=row["max violation"])
        if row["max violation"] <= 1e-6:
            self.state["best"] = min(self.state["best"], row["f"])
        self._show(force=phase)

    def simulation(self, ev) -> None:
        """One more finished simulation ``ev``."""
        self.sims += 1
        self._show()

    def _show(self, force: bool = False) -> None:
        s = self.state
        if self.bar is not None:
            self.bar.set_postfix_str(f"{s['start']} it {s['it']} f {s['f']:.5g} max violation {s['maxcv']:.2g} "
                                     f"best F {s['best']:.5g} simulations {self.sims}")
        elif self.log and (force or time.perf_counter() - self.last >= self.LOG_EVERY):
            import sys
            self.last = now = time.perf_counter()
            elapsed = now - self.t0
            done = f"{self.sims} of at most {self.planned}" if self.planned else f"{self.sims}"
            left = (f", about {elapsed / self.sims * (self.planned - self.sims) / 60:.0f} min left at most"
                    if self.planned and self.sims and self.planned > self.sims else "")
            print(f"{self.what}: {s['start'] or 'starting'}, iteration {s['it']}, simulations {done}, best F "
                  f"{s['best']:.5g}, {elapsed / 60:.1f} min{left}", file=sys.stderr, flush=True)

    def close(self) -> None:
        """End the bar (a terminal's)."""
        if self.bar is not None:
            self.bar.close()


@contextmanager
def session(folder: Path | None, groups: list[str], description: dict, resume: bool, progress: bool,
            convert=None, planned: int | None = None, what: str = "identify", files: dict | None = None):
    """``(record(label, row), progress bar)`` of a run: with ``folder``, its problem.json with the
    checksums of the input ``files`` ({role: path}; refused on resume when it or they differ) and
    iterations.csv (x through ``convert``, into the user's units); closed at the end."""
    if folder is not None:
        check_problem(folder / "problem.json", description, resume, files)
    iterations = Iterations(folder / "iterations.csv", groups, convert) if folder else None
    bar = Progress(progress, planned, what)

    def record(label: str, row: dict) -> None:
        bar.iteration(label, row)
        if iterations:
            iterations.append(label, row)
    try:
        yield record, bar
    finally:
        bar.close()
        if iterations:
            iterations.close()


@contextmanager
def checkpointed(problem: Problem, folder: Path | None, description: dict, resume: bool, progress: bool,
                 planned: int | None = None):
    """``(history, record(label, row), progress bar)``: a :func:`session` and its history.csv."""
    with session(folder, problem.groups, description, resume, progress,
                 lambda x: outer(problem.variables, x), planned, files=inputs(problem)) as (record, bar):
        history = History(folder / HISTORY, problem, resume) if folder else NoHistory()
        try:
            yield history, record, bar
        finally:
            history.close()


METHODS = ("local", "global")


def identify(problem: Problem, *, method: str = "local", search: SearchOptions | None = None, x0=None,
             designs=None, starts: int = 0, seed: int = 0, options: Options | None = None,
             executor: Executor | None = None, workers: int | None = None, scheduler: str | None = None,
             out: str | Path | None = None, resume: bool = False, progress: bool = False,
             report: bool = True, select: SelectOptions | None = None) -> NamedResult:
    """Identify the hinge-group scale factors of ``problem`` (seed 001 §3).

    Parameters
    ----------
    problem : Problem
        What :func:`~hingebody.identification.make_problem` returns.
    method : {"local", "global"}
        "local": the SQP from x₀ and the further starts. "global": first explore the bounds
        (``search``, :mod:`.optimisers.global_method`), then polish the best distinct candidates.
    search : SearchOptions, optional
        The global method: its strategy (a registered name or its options, :mod:`.optimisers.strategies`),
        polishes, their budget.
    x0 : float, sequence or dict, optional
        The start: one factor for every group, one per group, or {group: factor}; default 1.
    designs : list, optional
        Further starts (local).
    starts : int
        Latin-hypercube starts beside x₀ (local; scipy.stats.qmc, ``seed``).
    options : Options or dict, optional
        Seed 001's Table 2 criteria (TolFun, TolX, TolCon, MaxIter, MaxFunEvals) and the
        subproblem solver; or a dict of them, by those names or scipy's (``ftol``, ``xtol``,
        ``ctol``, ``maxiter``, ``maxfev``).
    executor, workers, scheduler
        Where the simulations run: any ``concurrent.futures.Executor``, else a Dask cluster at
        ``scheduler``, else a local process pool of ``workers`` (default one per core; 1: serial).
    out : path, optional
        Every finished simulation and iteration is written there as it happens (history.csv,
        iterations.csv, traces/), then result.json, tables.md, best/ and the plots (``report``).
    resume : bool
        Replay ``out``'s finished simulations instead of running them again.
    progress : bool
        A progress bar with the start, iteration, F, the best F and the simulations.
    select : SelectOptions, optional
        Let the measurement choose the variables (:mod:`.selection`): ``problem``'s variables are the
        candidates, a forward selection keeps those that buy F, and the identification (local, or
        global over the kept variables' bounds) runs on them from where the selection ended (its
        simulations in ``out/selection/history.csv``).

    Returns
    -------
    NamedResult
        scipy's OptimizeResult: ``x`` the identified variables, an array in the order of ``names``
        (``x_dict`` {name: value}); ``params`` the same as :class:`.parameters.Parameters` (value,
        bounds, start, the standard error from the acceleration residuals); ``fun`` F at x (Eq. 3.1,
        or the problem's criterion); ``fun0`` F at
        x₀; ``success`` and ``message`` (the verdict: local minimum, or global with its basins);
        ``nit`` iterations of the best start; ``nfev`` simulations the optimiser asked for;
        ``maxcv`` the largest relative constraint violation; ``x0`` (an array, ``x0_dict``); ``start`` (the best start's
        label); ``method``; ``fun_explained`` (the F the reference's noise explains, None for a
        criterion); ``basins`` (distinct minima within 20 % of the best F, best first: start, x,
        fun, maxcv); ``global`` (method "global": the phase's strategy, best point, simulations,
        wall time and polish starts); ``errors`` (Eq. 2.1 per accelerometer, initial and optimal);
        ``raw`` (F and errors of the raw model); ``constraints`` (bounds and values at x);
        ``starts`` (Table 7: one summary per start); ``iterations`` (Table 3 of the best start);
        ``identifiability`` (singular values, standard errors, undeterminable groups);
        ``fd_step``, ``noise``, ``fd_source``; ``subproblem``; ``options``; ``simulations``
        (asked for, with the Jacobian, simulated, replayed); ``wall_time`` [s]; ``problem``; with
        ``out`` and ``report``: ``ratings`` (ISO/TS 18571 per accelerometer, initial and identified,
        CFC60) and ``attainable`` (the ceiling a model smooth at the objective's class can reach,
        :mod:`.ratings`).

    Examples
    --------
    >>> res = identify(problem, method="global", out="out/global")  # doctest: +SKIP
    >>> res.x, res.names, res.x_dict["frame"], res.fun0, res.fun  # doctest: +SKIP
    """
    expect(problem, Problem, "problem")
    options, search, coarse = _settings(problem, method, search, options, executor, select, x0=x0, designs=designs,
                                        starts=starts, seed=seed, workers=workers, out=out, resume=resume,
                                        progress=progress, report=report)
    t_start = time.perf_counter()
    points = starts_for(problem, x0, designs, starts, seed)
    description = problem.describe() | ({"search": _search_summary(search)} if method == "global" else {}) | (
        {"select": vars(select) | {"kinds": list(select.kinds)}} if select else {})
    with work_folder(out, marker=HISTORY, resume=resume) if out is not None else nullcontext() as folder:
        chosen = None
        if select is not None:
            chosen = _select(problem, folder, resume, options, select, workers, scheduler, executor, progress)
            full, problem = problem, chosen["problem"]
            points = [("selection", chosen["x"])]
        run = _Run(problem, method, points, options, search, coarse)
        run.solve(folder, description, resume, progress, (workers, scheduler, executor), report, chosen is not None)
        res = _result(problem, run, method, options, t_start)
        if run.phase is not None:
            res["global"] = run.phase
        res["provenance"] = provenance(inputs(problem))
        if chosen is not None:
            res["selection"] = {"candidates": list(full.groups), "kept": list(problem.groups),
                                "rounds": chosen["rounds"], "simulations": chosen["simulations"]}
        if run.details and all("result" in d for d in run.details):
            res["ratings"] = {"initial": ratings(problem, run.details[0]["result"]),
                              "identified": ratings(problem, run.details[1]["result"])}
            res["attainable"] = attainable(problem, run.details[1]["result"], res["ratings"]["identified"])
        if folder is not None:
            from .report import write_report
            write_report(res, problem, folder, run.details, figures=report)  # then the folder takes its place
        return res


def _settings(problem: Problem, method: str, search: SearchOptions | None, options, executor, select, **given
              ) -> tuple[Options, SearchOptions, Problem | None]:
    """:func:`identify`'s arguments checked, in the order a user meets them: the options, the search and,
    for a global run, its coarse problem (refused before anything runs)."""
    check_arguments(**given)
    expect(options, (Options, Mapping), "options", none=True)
    if isinstance(options, Mapping):  # {TolFun: …} or scipy's {ftol: …, maxiter: …}
        options = default_options(problem).with_names(validate(dict(options), OPTIONS, section="options"))
    expect(search, SearchOptions, "search", none=True)
    expect(executor, Executor, "executor", none=True)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    options = options or default_options(problem)
    search = search or SearchOptions()
    enough_for_a_gradient(options.budget(problem.n), problem.n, "options.MaxFunEvals")
    coarse = None
    if method == "global":
        search.check()
        enough_for_a_gradient(search.budget(problem.n), problem.n, "search.MaxFunEvals")
        if search.coarse > 1:
            coarse = coarsened(problem, search.coarse)
        if given["starts"] or given["designs"]:
            raise InputError("starts and designs are further starts of the local method; the global one explores "
                             "the bounds itself ([search] points, polish): give one or the other", key="starts")
    if select is not None:
        select.check()
        if given["x0"] is not None or given["designs"] or given["starts"]:
            raise InputError("a selection of the variables starts from the raw model; allowed: no x0, designs or "
                             "starts with it (--global explores the kept variables' bounds from where it ends)",
                             key="variables")
    return options, search, coarse


class _Run:
    """One identification's simulations: the raw model, the starts or the global method, the basins, the
    identifiability at the best point and, for the report, the initial and best runs."""

    def __init__(self, problem: Problem, method: str, points: list[tuple[str, np.ndarray]], options: Options,
                 search: SearchOptions, coarse: Problem | None) -> None:
        self.problem, self.method, self.points, self.options, self.search, self.coarse = \
            problem, method, points, options, search, coarse
        self.phase: dict | None = None
        self.details: list[dict] | None = None

    def solve(self, folder: Path | None, description: dict, resume: bool, progress: bool, where: tuple,
              report: bool, selected: bool) -> None:
        """Run it in ``folder`` (the history as it happens) on ``where`` (workers, scheduler, executor)."""
        problem, options, points = self.problem, self.options, self.points
        planned = options.budget(problem.n) * len(points) + 1 if self.method == "local" else None
        with checkpointed(problem, folder, description, resume, progress, planned) as (history, on_iteration, bar):
            with executor_for(*where) as ex:
                ev = self.ev = Evaluator(problem, ex, history, max_fev=10 ** 9, on_simulation=bar.simulation)
                self.raw = raw_model(ev, problem.n)
                self.constraints = resolve(problem.constraints, self.raw.measures)
                fun = ProblemFunction(problem, self.constraints, ev)

                def recorded(label: str, row: dict) -> None:
                    on_iteration(label, row | {"simulations": len(ev.used)})
                self.level, first = explained(problem), points[0][1]
                if self.method == "global":
                    with phase_model(self.coarse, folder, resume, ev) as phase_fun:
                        self.phase, self.results, self.candidates = _global(
                            problem, fun, ev, first, self.search, options, recorded, self.level, phase_fun)
                else:
                    self.results = _local(problem, fun, ev, points, self.constraints, options, recorded)
                    self.candidates = len(points)
                self.found = basins(self.results, problem.lower, problem.upper, self.search.distance,
                                    options.tol_con)
                self.best = best = self.found[0]
                # the global phase started from the user's x0, a selection from the raw model
                self.initial = np.ones(problem.n) if selected else best.x0 if self.method == "local" else first
                self.nfev = len(ev.used)
                ev.max_fev = 10 ** 9  # the Jacobian at the optimum is not the optimiser's budget
                self.ident = identifiability(problem, ev, best.x)
                self.details = ev.detail([self.initial, best.x], "result") if report and folder else None
                replayed = sum(e.replayed for e in ev.cache.values() if Evaluator.key(e.x) in ev.used)
                self.simulations = {"optimiser": self.nfev, "total (with the identifiability Jacobian)": len(ev.used),
                                    "simulated": ev.simulations, "replayed": replayed}
        if self.phase and "coarse simulations" in self.phase:
            self.simulations["phase at the coarse step"] = self.phase["coarse simulations"]


def inputs(problem: Problem) -> dict[str, object]:
    """The files a problem was made from, for its provenance: vehicle, reference, spec."""
    src = problem.source
    return {"vehicle": src.get("vehicle path") or vehicle_files(problem.vehicle),
            "reference": src.get("reference path"), "spec": src.get("spec")}


def _select(problem: Problem, folder: Path | None, resume: bool, options: Options, select: SelectOptions,
            workers, scheduler, executor, progress: bool) -> dict:
    """The forward selection of :mod:`.selection` on ``problem``'s candidates, its simulations in
    ``folder/selection/history.csv``: the restricted problem, its start, the rounds."""
    from .selection import restricted
    from .selection import select as forward
    if folder is not None:
        (folder / "selection").mkdir(exist_ok=True)
    history = History(folder / "selection" / HISTORY, problem, resume) if folder is not None else NoHistory()
    bar = Progress(progress, select.budget + 1)
    try:
        with executor_for(workers, scheduler, executor) as ex:
            ev = Evaluator(problem, ex, history, max_fev=10 ** 9, on_simulation=bar.simulation)
            raw = raw_model(ev, problem.n)
            fun = ProblemFunction(problem, resolve(problem.constraints, raw.measures), ev)
            kept, x, rounds = forward(problem, fun, ev, options, select, explained(problem), bar.iteration)
            simulations = len(ev.used)
    finally:
        history.close()
        bar.close()
    if not kept:  # nothing buys the gain: the force factors, from the raw model
        kept = [v.label for v in problem.variables if v.kind == "force"] or [problem.groups[0]]
        rounds.append({"why": f"no candidate bought {100 * select.gain:g} % of F: the force factors are identified"})
    sub, start = restricted(problem, kept, x)
    return {"problem": sub, "x": start, "rounds": rounds, "simulations": simulations}


def _local(problem: Problem, fun: ProblemFunction, ev: Evaluator, points: list[tuple[str, np.ndarray]],
           constraints: list, options: Options, recorded) -> list[StartResult]:
    """The SQP from each start, each with its own budget of MaxFunEvals."""
    results = []
    for label, p in points:
        ev.max_fev = len(ev.used) + options.budget(problem.n)
        results.append(solve(fun, p, problem.lower, problem.upper, problem.steps, constraints, options, label,
                             recorded))
    return results


def _result(problem: Problem, run: _Run, method: str, options: Options, t_start: float) -> NamedResult:
    """The identification's result of its finished ``run``."""
    ev, best, initial, raw, ident = run.ev, run.best, run.initial, run.raw, run.ident
    verdict = _verdict(method, best, run.found[1:], run.level, len(run.results), run.candidates)
    x_ev, x0_ev = history_lookup(ev, best.x), history_lookup(ev, initial)
    se = ident["acceleration"]["standard error"] if "acceleration" in ident else None
    return NamedResult.fitted(
        problem.parameters.fitted(best.x, initial, se), fun=best.fun, fun0=objective(problem, x0_ev.measures),
        success=verdict[0], message=verdict[1], nit=best.nit, nfev=run.nfev, maxcv=best.maxcv,
        start=best.label, method=method, fun_explained=run.level,
        basins=[{"start": r.label, "x": problem.scales(r.x), "fun": r.fun, "maxcv": r.maxcv} for r in run.found],
        errors={"initial": error_table(problem, x0_ev.measures), "optimal": error_table(problem, x_ev.measures)},
        raw={"fun": objective(problem, raw.measures), "errors": error_table(problem, raw.measures)},
        constraints=[{"name": c.name, "lower": c.lower, "upper": c.upper,
                      "value": x_ev.measures[c.name]} for c in run.constraints],
        starts=[_start_summary(problem, r, ev) for r in run.results],
        iterations=[{**row, "x": problem.scales(row["x"])} for row in best.iterations],
        identifiability=ident, fd_step=problem.fd_step, noise=problem.noise, fd_source=problem.fd_source,
        subproblem=options.method, options=vars(options) | {"max_fev": options.budget(problem.n)},
        simulations=run.simulations, wall_time=time.perf_counter() - t_start, problem=problem.describe())


def _search_summary(search: SearchOptions) -> dict:
    entry, settings = search.phase()
    return vars(search) | {"strategy": entry.name, "options": vars(settings)}


@contextmanager
def phase_model(coarse: Problem | None, folder: Path | None, resume: bool, ev: Evaluator):
    """The global phase's batch callable on the ``coarse`` problem (:func:`.problem.coarsened`), with
    its own history in ``phase/``; None when the phase runs on the problem's own model."""
    if coarse is None:
        yield None
        return
    if folder is not None:
        (folder / "phase").mkdir(exist_ok=True)
    history = History(folder / "phase" / HISTORY, coarse, resume) if folder is not None else NoHistory()
    try:
        cev = Evaluator(coarse, ev.executor, history, max_fev=10 ** 9, on_simulation=ev.on_simulation)
        cev.keep_traces = False  # the phase ranks candidates by F
        raw = raw_model(cev, coarse.n, f"the raw model at a {coarse.scenario.step:g} s step")
        yield ProblemFunction(coarse, resolve(coarse.constraints, raw.measures), cev)
    finally:
        history.close()


def _global(problem: Problem, fun: ProblemFunction, ev: Evaluator | Any, x0: np.ndarray, search: SearchOptions,
            options: Options, on_iteration, level: float | None,
            phase_fun: ProblemFunction | None = None) -> tuple[dict, list[StartResult], int]:
    """The global method on the problem: its phase summary, the polishes and how many
    candidates there were. The polishes stop at the first car that fits the reference to its noise.
    ``phase_fun``: the phase on a cheaper model (:func:`phase_model`)."""
    cost = {"simulations": 0, "wall [s]": 0.0}  # of the phases (every round's)
    started: dict = {}
    stages: list[dict] = []  # where each phase and polish began, for the objective's history

    def before_phase() -> None:
        stages.append({"stage": search.name, "from simulation": len(ev.used)})
        started.update(simulations=len(ev.used), wall=time.perf_counter())
        ev.keep_traces = False  # the phase needs F only; a polish start's traces are run again
        ev.max_fev = 10 ** 9  # a phase is bounded by its own size, not by the polish before it

    def before_polish() -> None:
        stages.append({"stage": "polish", "from simulation": len(ev.used)})
        if started:  # the first polish after a phase
            cost["simulations"] += len(ev.used) - started.pop("simulations")
            cost["wall [s]"] += time.perf_counter() - started.pop("wall")
        ev.keep_traces = True
        ev.max_fev = len(ev.used) + search.budget(problem.n)
    try:
        phase, results = minimize(fun, x0, problem.lower, problem.upper, problem.steps, fun.constraints, search,
                                  options, on_iteration, before_polish, lambda r: _fits(r, level, options.tol_con),
                                  before_phase, phase_fun, stalled(level, search.patience)
                                  if level is not None and search.patience else None)
    finally:
        ev.keep_traces = True
    summary = {"strategy": search.name, "x": problem.scales(phase.x), "fun": phase.fun, "maxcv": phase.maxcv,
               "generations": phase.nit, "message": phase.message, **cost,
               "candidates": [{"x": problem.scales(x), "fun": f} for x, f in phase.candidates],
               "stages": _named(stages, results)}
    if phase_fun is not None:
        summary |= {"coarse step [s]": phase_fun.problem.scenario.step,
                    "coarse simulations": len(phase_fun.evaluator.used)}
    return summary, results, len(phase.candidates) + phase.get("refined", 0) + phase.get("continued", 0)


def _named(stages: list[dict], results: list[StartResult]) -> list[dict]:
    """The stages with each polish named after its start (``polish x0``, ``polish basin 1``, …)."""
    labels = iter(r.label for r in results)
    return [s | {"stage": f"polish {next(labels, '')}".strip()} if s["stage"] == "polish" else s for s in stages]


def _fits(r: StartResult, level: float | None, tol_con: float) -> bool:
    """A converged, feasible start whose F is within what the reference's noise explains."""
    return level is not None and r.success and r.maxcv <= tol_con and r.fun <= level


def _verdict(method: str, best: StartResult, others: list[StartResult], level: float | None, polished: int,
             candidates: int) -> tuple[bool, str]:
    """(success, message): a fit above the F the reference's noise explains (``level``) is called
    local (plain SQP) or not certain (global); another basin almost as good is named."""
    above = level is not None and best.fun > level
    note = (f"F {best.fun:.4g} is {best.fun / level:.1f}× what the reference's noise explains ({level:.3g})"
            if level is not None and above else "")
    if method == "local":
        message = f"local minimum ({best.label}): {best.message}"
        if above:
            message += f"; {note}: a better car may lie elsewhere in the bounds, try --global"
        elif level is not None and best.success:
            message = (f"fits the reference to its noise (F {best.fun:.4g} <= {level:.4g}, what its noise explains); "
                       + message)
        return best.success, message
    message = f"global ({best.label}, {polished} of {candidates} candidates polished): {best.message}"
    if above:
        message += f"; {note}: the model cannot carry the reference, or its global minimum was not found"
    if others:
        message += (f"; {len(others)} other basin(s) fit within {100 * BASIN_BAND:.0f} % of the best F with other "
                    "factors (see basins): the reference does not single one car out")
    if polished < candidates:
        message += "; it fits the reference to its noise, so the other candidates were not polished"
    return bool(best.success and not above and not others), message


def history_lookup(ev: Evaluator, x) -> Evaluation:
    """The evaluation of point ``x`` that ``ev`` has run or replayed."""
    return ev.cache[Evaluator.key(x)]


def _start_summary(problem: Problem, r: StartResult, ev: Evaluator) -> dict:
    m = history_lookup(ev, r.x).measures
    return {"start": r.label, "x0": problem.scales(r.x0), "x": problem.scales(r.x), "fun0": r.fun0, "fun": r.fun,
            "nit": r.nit, "nfev": r.nfev, "maxcv": r.maxcv, "success": r.success, "message": r.message,
            "errors": error_table(problem, m)}
