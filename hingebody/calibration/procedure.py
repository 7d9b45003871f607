"""The calibration run: references, the multi-model and the single-model calibration, validation, report."""

from __future__ import annotations

import time
from concurrent.futures import Executor
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from ..errors import expect
from ..files import work_folder
from ..provenance import provenance, vehicle_files
from ..identification.evaluate import executor_for
from ..identification.evaluate import ProblemFunction
from ..identification.named import NamedResult
from ..identification.optimisers import Options, SearchOptions, better, solve
from ..identification.optimisers.sqp import FINE_TOL_FUN
from ..identification.procedure import Progress, check_arguments, enough_for_a_gradient, session
from ..identification.spec_rules import CALIBRATION_STRATEGY
from ..identification.arrays import (ArrayEvaluator, array_constraints, array_problem, batch_for, model_evaluators,
                                    raw_constraints)
from .variants import Calibration, references

LABELS = ("uncalibrated", "single", "multi")
MARKER = "variants"  # every calibration folder holds it from the start


def _calibrate_set(label: str, problems: dict, evaluators: dict, constraints: dict, search: SearchOptions,
                   polish: bool, options: Options, record) -> dict:
    """The strategy (seed 000: DE) on one set of variants, then the SQP polish from its best; the better of the two."""
    arr = ArrayEvaluator(evaluators)
    prob, cons = array_problem(problems), array_constraints(constraints)
    batch = batch_for(prob, arr, cons)
    x0 = np.clip(np.ones(prob.n), prob.lower, prob.upper)
    fun0 = batch([x0])[0][0]
    sims0 = arr.simulations
    t0 = time.perf_counter()
    entry, settings = search.phase()
    asked = [0]

    def counted(points):
        asked[0] += len(points)
        return batch(points)
    res = entry.run(counted, prob.lower, prob.upper, x0, settings, seed=search.seed, round=0,
                    on_generation=lambda row: record(f"{label} {entry.name}",
                                                     row | {"simulations": arr.simulations - sims0}))
    out = {"variants": list(problems), "fun0": fun0,
           "phase": {"strategy": entry.name, "x": prob.scales(res.x), "fun": res.fun, "maxcv": res.maxcv,
                     "generations": res.nit, "points": asked[0], "message": res.message,
                     "simulations": arr.simulations - sims0, "wall [s]": time.perf_counter() - t0}}
    x, fun, maxcv, message = res.x, res.fun, res.maxcv, res.message
    success = bool(res.get("success", True))
    if polish:  # on Φ*², which is smooth where Φ* has a cone (a perfect fit)
        arr.max_fev = len(arr.used) + options.budget(prob.n)
        t1, s1 = time.perf_counter(), arr.simulations
        squared = array_problem(problems, squared=True)
        sq = solve(ProblemFunction(squared, cons, arr), res.x, prob.lower, prob.upper, prob.fd_step, cons, options,
                   f"{label} polish",
                   lambda lab, row: record(lab, row | {"f": float(np.sqrt(row["f"])),
                                                      "simulations": arr.simulations - sims0}))
        sq.fun = batch([sq.x])[0][0]
        out["polish"] = {"x": prob.scales(sq.x), "fun": sq.fun, "maxcv": sq.maxcv, "nit": sq.nit,
                         "message": sq.message, "simulations": arr.simulations - s1,
                         "wall [s]": time.perf_counter() - t1}
        if better((sq.fun, sq.maxcv), (fun, maxcv), options.tol_con):
            x, fun, maxcv = sq.x, sq.fun, sq.maxcv
        message += f"; SQP polish: {sq.message}"
        success = success or sq.success
    out.update(x=np.asarray(x, dtype=float), fun=fun, maxcv=maxcv, message=message, success=bool(success),
               simulations=arr.simulations - sims0, wall=time.perf_counter() - t0)
    return out


def calibrate(cal: Calibration, *, strategy: str | object = CALIBRATION_STRATEGY, polish: bool = True,
              options: Options | None = None,
              executor: Executor | None = None, workers: int | None = None, scheduler: str | None = None,
              out: str | Path | None = None, resume: bool = False, progress: bool = False,
              report: bool = True) -> NamedResult:
    """Calibrate a substitute on many variants and on one, and predict every variant with both.

    Seed 000 §4.6–4.7 and Fig. 15: differential evolution (or another registered strategy) then
    the SQP polish, on the calibration variants at once (multi-model) and on ``cal.single`` alone
    (single-model).

    Parameters
    ----------
    cal : Calibration
        The first of what :func:`hingebody.calibration.load_calibration` reads from a spec.
    strategy : str or a strategy's options
        The global phase (:mod:`hingebody.identification.optimisers.strategies`): "de" (seed 000's
        population, CR, F; ``DEOptions(generations=12)`` to set them), or another registered name.
    polish : bool
        The SQP from the phase's best point (seed 000 §4.5).
    options : Options, optional
        The polish's SQP settings; default Table 2's with TolFun 1e-8.
    executor, workers, scheduler, out, resume, progress, report
        As :func:`hingebody.identify`.

    Returns
    -------
    NamedResult
        ``x`` the multi-model factors, ``fun`` its Φ* over the calibration set, ``fun0`` that of
        the uncalibrated substitute, ``single`` the single-model calibration (x, fun), ``errors``
        per variant, ``predictions`` (target values per variant and calibration), ``r2`` on the
        validation set.

    Examples
    --------
    >>> cal, strategy, options, run = load_calibration("vehicles/gcm_lumped/calibrate.toml")  # doctest: +SKIP
    >>> res = calibrate(cal, strategy=strategy, options=options, out="out/cal", **run)  # doctest: +SKIP
    >>> {target: r2["multi"]["R2"] for target, r2 in res.r2.items()}  # doctest: +SKIP
    """
    from .report import predictions, r2_table, variant_errors, write_calibration
    search, options = _settings(cal, strategy, polish, options, executor, workers=workers, out=out, resume=resume,
                                progress=progress, report=report)
    t_start = time.perf_counter()
    entry, settings = search.phase()
    description = {**cal.describe(), "strategy": entry.name, entry.name: vars(settings), "polish": polish,
                   "sqp": vars(options)}
    with work_folder(out, marker=MARKER, resume=resume) if out is not None else nullcontext() as folder:
        if folder is not None:
            (folder / MARKER).mkdir(exist_ok=True)  # first: it marks the folder as a calibration's
        log: dict[str, list] = {}
        histories: dict = {}
        try:
            with session(folder, cal.groups, description, resume, progress, what="calibrate",
                         files=_inputs(cal)) as (on_iteration, bar):
                def record(label: str, row: dict) -> None:
                    log.setdefault(label, []).append({k: row[k] for k in ("iteration", "x", "f", "max violation",
                                                                          "simulations")})
                    on_iteration(label, row)
                with executor_for(workers, scheduler, executor) as ex:
                    problems, evaluators = _variants(cal, folder, ex, histories, resume, bar)
                    runs = _both_sets(cal, problems, evaluators, search, polish, options, record)
                    ones = np.ones(len(cal.groups))
                    at = dict(zip(LABELS, ArrayEvaluator(evaluators)([ones, runs["single"]["x"], runs["multi"]["x"]])))
                    details = (evaluators[cal.single].detail([ones, runs["multi"]["x"]], "result")
                               if report and folder else None)
        finally:
            for h in histories.values():
                h.close()
        measures = {k: e.measures for k, e in at.items()}
        pred = predictions(cal, problems, measures)
        res = _result(cal, problems[cal.single], runs, search, options, log,
                      errors=variant_errors(cal, problems, measures),
                      predictions=pred, r2=r2_table(pred), simulations=_simulations(evaluators, runs),
                      wall_time=time.perf_counter() - t_start)
        res["provenance"] = provenance(_inputs(cal))
        if folder is not None:
            write_calibration(res, cal, problems, folder, details, figures=report)
        return res


def _settings(cal: Calibration, strategy, polish: bool, options: Options | None, executor, **given
              ) -> tuple[SearchOptions, Options]:
    """:func:`calibrate`'s arguments checked: the strategy and the polish's options (default TolFun 1e-8)."""
    expect(cal, Calibration, "cal")
    check_arguments(**given, polish=polish)
    search = _search(strategy)
    expect(options, Options, "options", none=True)
    expect(executor, Executor, "executor", none=True)
    options = options or Options(tol_fun=FINE_TOL_FUN)
    if polish:
        enough_for_a_gradient(options.budget(len(cal.groups)), len(cal.groups), "options.MaxFunEvals")
    return search, options


def _simulations(evaluators: dict, runs: dict) -> dict[str, int]:
    """What the calibration simulated and replayed, and what each set's optimiser asked for."""
    return {"simulated": sum(ev.simulations for ev in evaluators.values()),
            "replayed": sum(sum(e.replayed for e in ev.cache.values()) for ev in evaluators.values()),
            "multi": runs["multi"]["simulations"], "single": runs["single"]["simulations"]}


def _variants(cal: Calibration, folder: Path | None, ex, histories: dict, resume: bool,
              bar: Progress) -> tuple[dict, dict]:
    """Each variant's problem (on its simulated or read reference) and evaluator, its history in
    ``folder/variants/NAME`` (added to ``histories``, which the caller closes)."""
    refs = references(cal, folder / "references", ex) if folder else _references_in_memory(cal, ex)
    problems = {v.name: cal.variant_problem(v, *refs[v.name]) for v in cal.variants}
    return problems, model_evaluators(problems, ex, histories, folder / MARKER if folder else None, resume,
                                      bar.simulation)


def _both_sets(cal: Calibration, problems: dict, evaluators: dict, search: SearchOptions, polish: bool,
               options: Options, record) -> dict[str, dict]:
    """The multi-model calibration on the calibration variants, the single-model one on ``cal.single``."""
    constraints = raw_constraints(problems, ArrayEvaluator(evaluators), "the uncalibrated substitute")
    sets = {"multi": [v.name for v in cal.of("calibration")], "single": [cal.single]}
    return {label: _calibrate_set(label, {n: problems[n] for n in names}, {n: evaluators[n] for n in names},
                                  {n: constraints[n] for n in names}, search, polish, options, record)
            for label, names in sets.items()}


def _inputs(cal: Calibration) -> dict[str, object]:
    """The files a calibration was made from: the substitute, the spec, the reference vehicle and references."""
    return {"substitute": vehicle_files(cal.substitute), "spec": cal.source.get("spec"),
            **({"reference vehicle": vehicle_files(cal.reference_vehicle)} if cal.reference_vehicle else {}),
            **{f"reference {v.name}": v.reference for v in cal.variants if v.reference}}


def _result(cal: Calibration, nominal, runs: dict, search: SearchOptions, options: Options, log: dict, *, errors: dict,
            predictions: list, r2: dict, simulations: dict, wall_time: float) -> NamedResult:
    multi, single = runs["multi"], runs["single"]
    ones = np.ones(len(cal.groups))
    return NamedResult.fitted(
        nominal.parameters.fitted(multi["x"], ones), fun=multi["fun"], fun0=multi["fun0"],
        success=multi["success"], message=multi["message"], nit=multi["phase"]["generations"],
        nfev=multi["phase"]["points"], maxcv=multi["maxcv"], phase=multi["phase"], polish=multi.get("polish"),
        single={"x": nominal.scales(single["x"]), "fun": single["fun"], "fun0": single["fun0"],
                "maxcv": single["maxcv"], "message": single["message"], "phase": single["phase"],
                "polish": single.get("polish"), "variant": cal.single},
        errors=errors, predictions=predictions, r2=r2,
        iterations={k: [{**r, "x": nominal.scales(r["x"])} for r in v] for k, v in log.items()},
        strategy={"name": search.name, "options": vars(search.phase()[1])}, options=vars(options),
        simulations=simulations, wall_time=wall_time,
        problem=cal.describe())


def _search(strategy: str | object) -> SearchOptions:
    """The calibration's strategy, by name or by its options; a clear error for anything else."""
    from ..errors import InputError
    try:
        search = SearchOptions(strategy=strategy)
        search.check()
    except ValueError as e:
        raise InputError(str(e), key="strategy") from None
    return search


def _references_in_memory(cal: Calibration, ex) -> dict:
    """Without an output folder the references are simulated into a temporary one."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        return references(cal, Path(tmp), ex)
