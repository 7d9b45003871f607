"""The identification spec (TOML) that ``hingebody identify SPEC.toml`` reads; flags use the same keys.

Paths are relative to the spec file. Keys (only ``vehicle`` and ``reference`` required)::

    vehicle = "vehicles/gcm"             # folder or TOML file
    reference = "out/ref"                # simulate --out folder, CSV, EV5 folder, ISO-MME
    scenario = "ece_r33"
    groups = ["body", "frame"]           # default: the vehicle's meta.design_groups, else all
    accelerometers = ["B_pillar_bot"]    # default: mapped, else all the reference covers
    x0 = 1                               # number, list in group order, or {group = factor}
    designs = [[0.1, 0.2, 0.35, 0.45, 0.65]]
    starts = 0                           # Latin-hypercube starts
    seed = 0
    subproblem = "slsqp"                 # the SQP's subproblem solver, or "trust-constr"
    workers = 2                          # default one per core; 1 = serial
    scheduler = "tcp://127.0.0.1:8786"   # Dask distributed
    fd_step = 0.01                       # or a noise-study JSON (see problem.fd_settings)
    bounds = [0.1, 2.0]                  # of every force factor, or {variable = [lo, hi]} ("frame.onset" in m)
    fd_steps = {onset = 0.01}            # relative FD step per kind of variable (default fd_step)
    filter = "CFC60"                     # the objective's accelerations; "CFC20" for a real test's ringing
    out = "out/identify"
    [variables]                          # per group its kinds (default ["force"]): force, onset, stretch, unloading
    frame = ["force", "onset"]           # labels: frame (the force factor), frame.onset [m or rad]
    # auto = true                        # or: the measurement chooses (identification.selection), alone
    [select]                             # with auto: the forward selection's settings
    budget = 400                         # simulations of the selection
    gain = 0.05                          # the relative fall of F a kept variable must buy
    distinct = 0.1                       # a sensitivity this close to the kept ones' span is passed over
    probe = 0.1                          # the screen's probes, of each candidate's bound range
    MaxFunEvals = 60                     # one round's fit (default 30 per variable)
    [split]                              # new group = named hinges or contacts taken out of theirs
    crash_boxes = ["crash_box_L", "crash_box_R"]
    [map]                                # model accelerometer = reference channel
    crossmember_left = "093"
    [weights]
    B_pillar_bot = 2.0
    [constraints]
    velocity = "raw"                     # f*: "raw" (the raw model's value), number, {acc = f*}, false
    displacement = {B_pillar_bot = 0.5}  # upper bounds of displacement errors (or "raw")
    peak_acceleration = {B_pillar_bot = [30, 45]}   # [g], [lower, upper]
    dynamic_crush = {B_pillar_bot = [0.5, 0.7]}     # [m]
    [objective]                          # default seed 001's Eq. 3.1 (kind = "l1-acceleration")
    kind = "hybrid"                      # or "normalised" (seed 000 Eq. 24/26/27); see docs/identification.md
    beta = 0.5
    peak = "B_pillar_bot"                # Eq. 30: peak CFC60 at this accelerometer
    intrusion = {firewall = "dash"}      # Eq. 31: final deformation of these hinges
    gamma = {peak = 1.0, firewall = 1.0}
    reference = {"intrusion [m]: firewall" = 0.017}   # target values a file reference lacks
    [search]                             # the global method (identify --global; optimisers.global_method)
    global = true                        # x0 first, then a phase and the SQP from its best candidates (default false)
    strategy = "de"                      # a registered strategy: "de", "screen", "surrogate" (optimisers.strategies)
    population = 24                      # the strategy's settings as further keys: de's population, generations,
    generations = 6                      # CR, F, tol, penalty; the screen's and the surrogate's points
    box = 0.25                           # the phase explores x0 +- this fraction of the bound range
    polish = 3                           # distinct candidates the SQP polishes a round
    distance = 0.1                       # closer candidates (fraction of the bound range) are one basin
    MaxFunEvals = 200                    # per polish (default 40 per group)
    patience = 3                         # a polish stalled this many iterations is paused (0: never)
    seed = 0
    rounds = 2                           # while no polish fits: a phase of twice the budget, its new candidates
    refine = 1e-3                        # TolFun of a last SQP from the first fit
    coarse = 1                           # the phase at this multiple of the solver step (low fidelity)
    [[case]]                             # several tests at once (identification.cases); then no top-level reference
    name = "offset"
    reference = "tests/offset"           # required
    scenario = "offset_rigid_40_left"    # also map, accelerometers, weights, constraints (default the spec's)
    weight = 1.0                         # W_c in F = sum W_c F_c / N_c
    mass = 1650                          # [kg] the car at the test's mass (derive's ballast), mass_on = [BODY, ...]
    speed = "50 km/h"                    # the scenario at the test's speed
    [options]                            # seed 001 Table 2 (or scipy: ftol, xtol, ctol, maxiter, maxfev)
    TolFun = 0.01
    TolX = 0.1
    TolCon = 1e-6
    MaxIter = 400
    MaxFunEvals = 500
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

from ..errors import InputError
from ..units import quantity
from .optimisers import Options, SearchOptions, strategies
from .cases import Cases
from .selection import SelectOptions, candidates
from .problem import Constraint, Problem, make_problem, split_groups
from .procedure import default_options
from .spec_rules import IDENTIFY, validate

CONSTRAINT_KEYS = {"velocity": "velocity error", "displacement": "displacement error",
                   "peak_acceleration": "peak acceleration [g]", "dynamic_crush": "dynamic crush [m]"}
SEARCH_KEYS = {"polish": "polish", "distance": "distance", "MaxFunEvals": "polish_fev", "seed": "seed",
               "rounds": "rounds", "refine": "refine", "coarse": "coarse",
               "patience": "patience", "box": "box"}  # [search] keys onto SearchOptions
RUN_KEYS = ("x0", "designs", "starts", "seed", "workers", "scheduler", "out")


def is_spec(path: Path) -> bool:
    """A TOML identification spec (``vehicle = "path"``) rather than a vehicle file ([vehicle] table)."""
    if path.suffix.lower() != ".toml" or not path.is_file():
        return False
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return "[vehicle]" not in path.read_text(errors="replace")  # load_spec says what is wrong
    return isinstance(data.get("vehicle"), str) or "reference" in data


def load_spec(path: str | Path) -> dict:
    """The spec as a dict with paths made absolute; InputError naming the key on a mistake."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror}", file=str(path)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"not valid TOML: {e}", file=str(path)) from None
    data = validate(data, IDENTIFY, file=str(path))
    for key in ("vehicle", "reference", "out"):
        if key in data:
            data[key] = path.parent / str(data[key])
    for case in data.get("case") or []:
        case["reference"] = path.parent / str(case["reference"])
    if isinstance(data.get("fd_step"), str):
        data["fd_step"] = path.parent / data["fd_step"]
    data["_file"] = str(path)
    return data


def _constraints(data: dict) -> tuple[object, list[Constraint]]:
    """The velocity bound and the other constraints of a (validated) [constraints] table."""
    out = [Constraint("displacement error", a, upper=v) for a, v in (data.get("displacement") or {}).items()]
    for key in ("peak_acceleration", "dynamic_crush"):
        out += [Constraint(CONSTRAINT_KEYS[key], a, lower=lo, upper=hi)
                for a, (lo, hi) in (data.get(key) or {}).items()]
    return data.get("velocity", "raw"), out


def problem_from_spec(spec: dict) -> tuple[Problem | Cases, dict, Options]:
    """(Problem, or :class:`.cases.Cases` for a spec with ``[[case]]``, keyword arguments of
    :func:`identify`, Options) from a spec dict (``load_spec`` or flags)."""
    from ..vehicle_reader import load_vehicle
    where = spec.get("_file")
    spec = validate(spec, IDENTIFY, file=where)
    for key in ("vehicle",) if spec.get("case") else ("vehicle", "reference"):
        if not spec.get(key):
            raise InputError(f"the spec needs '{key}'", file=where, key=key)
    if spec.get("case") and spec.get("reference"):
        raise InputError("a spec with [[case]] tables gives each case its reference; allowed: reference in the "
                         "cases, not beside them", file=where, key="reference")
    vehicle = load_vehicle(spec["vehicle"])
    source = {"vehicle path": spec["vehicle"], **({"spec": where} if where else {})}
    problem: Problem | Cases
    split = split_groups(vehicle, spec["split"]) if spec.get("split") else vehicle  # the groups the variables know
    select = _selection(spec, split, where)
    if spec.get("case"):
        if select is not None:
            raise InputError("variables auto selects on one case; allowed: kinds per group with [[case]] tables",
                             file=where, key="variables.auto")
        problem = _cases(spec, vehicle, split, source, where)
    else:
        problem = _problem(spec, vehicle, spec, {**source, "reference path": spec["reference"]}, where)
    opts = spec.get("options") or {}
    options = replace(default_options(problem), method=spec.get("subproblem", "slsqp")).with_names(opts)
    run = {k: spec[k] for k in RUN_KEYS if spec.get(k) is not None}
    run.update(_search(dict(spec.get("search") or {})))
    if select is not None:
        run["select"] = select
    return problem, run, options


def _selection(spec: dict, split, where: str | None) -> SelectOptions | None:
    """``[variables] auto``: the candidates (every design group's valid kinds among those named) of
    the vehicle with its split groups (``split``) put into ``spec["variables"]``, and the selection's
    options from ``[select]``; None without auto."""
    from .problem import _groups
    auto = (spec.get("variables") or {}).get("auto")
    if auto is None:
        if spec.get("select"):
            raise InputError("[select] sets the selection of --variables auto; allowed: with variables auto",
                             file=where, key="select")
        return None
    data = dict(spec.get("select") or {})
    fit = data.pop("MaxFunEvals", None)
    select = SelectOptions(kinds=tuple(auto), fit_fev=fit, **data)
    try:
        groups = _groups(split, spec.get("groups"), spec.get("split") or {})
    except InputError as e:
        raise InputError(e.message, file=where, key=e.key) from None
    bounds = spec.get("bounds") if isinstance(spec.get("bounds"), dict) else None
    spec["variables"] = candidates(split, groups, select.kinds, bounds)
    if not spec["variables"]:
        raise InputError(f"no group has a valid variable of kind {', '.join(auto)}", file=where, key="variables.auto")
    return select


def _problem(spec: dict, vehicle, case: dict, source: dict, where: str | None, scenario=None) -> Problem:
    """The problem of the spec's design variables against one reference (``case``: its keys)."""
    from ..readers import read_reference
    reference = read_reference(case["reference"])
    velocity, extra = _constraints(case.get("constraints") or {})
    try:
        return make_problem(
            vehicle, reference, scenario=scenario or case.get("scenario"), groups=spec.get("groups"),
            splits=spec.get("split"), mapping=case.get("map"), accelerometers=case.get("accelerometers"),
            weights=case.get("weights"), bounds=spec.get("bounds"), velocity=velocity, constraints=extra,
            fd_step=spec.get("fd_step"), objective=spec.get("objective"), variables=spec.get("variables"),
            fd_steps=spec.get("fd_steps"), filter=spec.get("filter"), source=source)
    except InputError as e:
        if e.file is not None or where is None:
            raise
        raise InputError(e.message, file=where, key=e.key) from None


def _cases(spec: dict, vehicle, split, source: dict, where: str | None) -> Cases:
    """Each [[case]]: the spec's scenario, map, accelerometers, weights and constraints unless the
    case gives its own; the car at the case's mass (:func:`hingebody.derive.at_mass`) and speed;
    ``split``, the vehicle with its split groups, is the identified car."""
    from ..derive import at_mass
    problems, weights = {}, {}
    for i, case in enumerate(spec["case"]):
        key = f"case[{i}]"
        name = case["name"]
        if name in problems:
            raise InputError(f"case {name!r} is named twice; allowed: a name per case", file=where, key=f"{key}.name")
        merged = {k: spec[k] for k in ("scenario", "map", "accelerometers", "weights", "constraints")
                  if spec.get(k) is not None} | case
        try:
            car = at_mass(vehicle, case["mass"], case.get("mass_on")) if "mass" in case else vehicle
            scenario = car.scenario(merged.get("scenario"))
        except KeyError as e:
            raise InputError(e.args[0], file=where, key=f"{key}.scenario") from None
        except InputError as e:
            raise InputError(e.message, file=where, key=f"{key}.{str(e.key).removeprefix('--').replace('-', '_')}")
        if "speed" in case:
            scenario = replace(scenario, speed=quantity(case["speed"], "speed"))
        try:
            problems[name] = _problem(spec, car, merged, {**source, "reference path": case["reference"],
                                                          "case": name}, where, scenario)
        except InputError as e:
            raise InputError(f"case {name!r}: {e.message}", file=e.file, key=e.key) from None
        weights[name] = case.get("weight", 1.0)
    return Cases(problems, split, weights, source)


def _search(data: dict) -> dict:
    """``identify``'s method and search keyword arguments from the (validated) [search] table."""
    glob = data.pop("global", False)
    default = SearchOptions()
    chosen = data.pop("strategy", default.name)
    settings = strategies.options_from(chosen, {k: v for k, v in data.items() if k not in SEARCH_KEYS},
                                       base=default.phase()[1] if chosen == default.name else None)
    search = SearchOptions(strategy=settings, **{SEARCH_KEYS[k]: v for k, v in data.items() if k in SEARCH_KEYS})
    return {"method": "global" if glob else "local", "search": search}
