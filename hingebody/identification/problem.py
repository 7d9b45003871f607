"""What to identify: design groups, bounds, the reference on the model's grid (:mod:`.targets`),
weights, constraints and the criterion F (:mod:`.objective_l1`, :mod:`.objective_normalised`)."""

from __future__ import annotations

import json
import uuid
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, InputWarning, expect
from ..laws import Variation
from ..result import CrashResult
from ..trace import Trace
from ..vehicle import RANGES, Scenario, Vehicle
from .objective_normalised import make_criterion
from .objective_l1 import Criterion, L1Acceleration
from .parameters import Parameter, Parameters
from .spec_rules import FD_STEP, LIMIT, NONNEGATIVE, PROBLEM, checked, validate
from .targets import CONSTRAINT_KINDS, Constraint, Target, make_target, model_time
from .variables import (DEFAULT_BOUNDS, ONSET_UNIT, Variable, check_bounds, default_bounds, inner, make_variables,
                        outer, variations)

__all__ = ["Constraint", "Parameter", "Parameters", "Problem", "Target", "coarsened", "make_problem", "model_time",
           "split_groups"]

DEFAULT_FD_STEP = 1e-2  # relative forward-difference step when no noise study is given
NOISE_STUDY_FILE = "noise_study.json"  # looked up in the vehicle's folder (scripts/noise_study.py)


@dataclass
class Problem:
    """Seed 001 Eq. 3.1: min Σ wᵢ Σₜ |a_ref,i − a_i(x)|·1e-4 subject to bounds and constraints.

    Build it with :func:`make_problem`; ``vehicle`` already carries the split groups. The design
    variables are :attr:`parameters` (:class:`.parameters.Parameters`: name, the raw model's value,
    bounds, FD step); ``groups``, ``lower``, ``upper``, ``variables`` and ``steps`` are views of them.

    Examples
    --------
    >>> problem = make_problem("vehicles/gcm", "out/ref", scenario="ece_r33")  # doctest: +SKIP
    >>> problem.parameters["frame"].max, problem.groups  # doctest: +SKIP
    (2.0, ['body', 'bumper', 'bumper_subframe', 'frame', 'subframe'])
    """

    vehicle: Vehicle
    scenario: Scenario
    parameters: Parameters
    targets: dict[str, Target]
    weights: dict[str, float]
    constraints: list[Constraint]
    criterion: Criterion  # F: Eq. 3.1 (objective_l1.L1Acceleration), a seed 000 objective or an array's
    fd_step: float = DEFAULT_FD_STEP
    noise: float | None = None
    fd_source: str = "default"
    splits: dict[str, list[str]] = field(default_factory=dict)
    source: dict = field(default_factory=dict)  # vehicle, reference, scenario as the user named them
    key: str = field(default_factory=lambda: uuid.uuid4().hex)
    design: dict[str, float] = field(default_factory=dict)  # factors the run multiplies x by (a variant's)
    fd_kinds: dict[str, float] = field(default_factory=dict)  # the relative FD step of a kind, as the user gave it
    barrier: dict = field(default_factory=dict)  # the reference's barrier force and CoG travel, for the pictures

    @property
    def groups(self) -> list[str]:
        """The variables' names (labels: ``frame``, ``frame.onset``), in order."""
        return list(self.parameters)

    @property
    def variables(self) -> list[Variable]:
        """The variables' groups and kinds, in order."""
        return self.parameters.variables

    @property
    def lower(self) -> np.ndarray:
        """The lower bounds, in the optimiser's units."""
        return self.parameters.lower

    @property
    def upper(self) -> np.ndarray:
        """The upper bounds, in the optimiser's units."""
        return self.parameters.upper

    @property
    def n(self) -> int:
        """The number of design variables."""
        return len(self.parameters)

    @property
    def cfc(self) -> int:
        """The SAE J211 class of the objective's accelerations, model and reference alike (60 unless
        ``make_problem(filter=…)`` chose a lower one)."""
        return next(iter(self.targets.values())).cfc

    @property
    def steps(self) -> np.ndarray:
        """The relative FD step of every variable (in the optimiser's units)."""
        return self.parameters.steps

    def scales(self, x) -> dict[str, float]:
        """{label: value} of a point, in the user's units (factors, onsets in m or rad)."""
        return dict(zip(self.groups, outer(self.variables, x)))

    def deltas(self, d) -> dict[str, float]:
        """{label: difference} of a step or a standard error, in the user's units."""
        return {v.label: v.outer_step(float(u)) for v, u in zip(self.variables, d)}

    def run_scales(self, x) -> dict:
        """The {group: factor or Variation} a run gets: x, the force times the design factors (a
        variant's, seed 000 §4.7)."""
        return variations(self.variables, outer(self.variables, x), self.design)

    def vector(self, design, what: str = "x0") -> np.ndarray:
        """A design as an array: a number (every factor; onsets 0), a sequence in variable order or a
        {label: value}, in the user's units."""
        if isinstance(design, dict):
            unknown = sorted(set(design) - set(self.groups))
            if unknown:
                raise InputError(f"unknown group(s) {', '.join(unknown)}; design groups: {', '.join(self.groups)}",
                                 key=what)
            neutral = Variation()  # the raw model's value of every kind
            x = inner(self.variables, [float(design.get(v.label, getattr(neutral, v.kind))) for v in self.variables])
        else:
            allowed = (f"allowed: a number (every factor), a list of {self.n} in the order "
                       f"{', '.join(self.groups)}, or {{label: value}}")
            items = design if isinstance(design, (list, tuple, np.ndarray)) else None
            if isinstance(design, (bool, np.bool_)) or (items is not None and any(
                    isinstance(u, (bool, np.bool_)) for u in np.ravel(np.asarray(items, dtype=object)))):
                raise InputError(f"{design!r} is a truth value, not a factor; {allowed}", key=what)
            try:
                x = np.atleast_1d(np.asarray(design, dtype=float))
            except (TypeError, ValueError):
                raise InputError(f"{design!r} is not a number; {allowed}", key=what) from None
            if items is None and x.size == 1:  # one number: every factor (onsets 0)
                x = np.array([0.0 if v.kind == "onset" else float(x[0]) for v in self.variables])
            if x.ndim != 1 or x.size != self.n:
                raise InputError(f"{x.size} values for {self.n} variables; {allowed}", key=what)
            x = inner(self.variables, x)
        if not np.all(np.isfinite(x)) or np.any(x < self.lower) or np.any(x > self.upper):
            raise InputError(f"{outer(self.variables, x)} is outside the bounds {outer(self.variables, self.lower)} .. "
                             f"{outer(self.variables, self.upper)}", key=what)
        return x

    def describe(self) -> dict:
        """The problem as ``problem.json`` records it (and ``result.json``'s ``problem``)."""
        return {"vehicle": self.vehicle.name, "scenario": self.scenario.name, "groups": list(self.groups),
                "bounds": {g: [float(f"{lo:.12g}"), float(f"{hi:.12g}")] for g, lo, hi in  # an onset's round trip
                           zip(self.groups, outer(self.variables, self.lower), outer(self.variables, self.upper))},
                **({"variables": {v.label: v.kind for v in self.variables}}
                   if any(v.kind != "force" for v in self.variables) else {}),
                **({"fd step per kind (relative)": dict(self.fd_kinds)} if self.fd_kinds else {}),
                "accelerometers": {a: t.reference for a, t in self.targets.items()},
                "weights": dict(self.weights),
                **({"splits": {k: list(v) for k, v in self.splits.items()}} if self.splits else {}),
                "constraints": [{"kind": c.kind, "accelerometer": c.accelerometer, "lower": c.lower,
                                 "upper": c.upper} for c in self.constraints],
                "fd step (relative)": self.fd_step, "noise (relative)": self.noise, "fd step from": self.fd_source,
                **({"objective": d} if (d := self.criterion.describe()) else {}),
                **({"filter": f"CFC{self.cfc}"} if self.cfc != 60 else {}),
                **({"design factors": dict(self.design)} if self.design else {}),
                **{k: str(v) for k, v in self.source.items()}}


def coarsened(problem: Problem, factor: int) -> Problem:
    """The problem on a model run at ``factor`` times the solver step (a low-fidelity global phase):
    the reference samples that lie on the coarser output grid, Eq. 3.1 over them. The output
    grid is the solver's (or as fine as the problem's, when that is coarser still)."""
    if problem.criterion.kind != "l1-acceleration":
        raise InputError(f"a coarse phase ranks candidates by Eq. 3.1; the problem's objective is "
                         f"{problem.criterion.kind!r}; allowed: coarse = 1", key="search.coarse")
    sc = problem.scenario
    every = max(round(1.0 / (sc.sample_rate * sc.step)), 1)
    step = sc.step * factor
    spacing = step * max(every // factor, 1)
    try:
        coarse = replace(sc, step=step, sample_rate=1.0 / spacing)
    except ValueError as e:
        raise InputError(f"the scenario at {factor}× its step: {e}", key="search.coarse") from None
    n_grid, fine = model_time(coarse).size, model_time(sc)
    targets = {}
    for a, t in problem.targets.items():
        time = fine[t.index]
        k = np.round(time / spacing)
        on = (np.abs(time - k * spacing) < 1e-3 * sc.step) & (k < n_grid)
        if on.sum() < 10:
            raise InputError(f"at {factor}× the step, fewer than 10 samples of {a!r} remain", key="search.coarse")
        targets[a] = replace(t, index=k[on].astype(int), acc=t.acc[on], vel=t.vel[on], disp=t.disp[on],
                             acc60=None if t.acc60 is None else t.acc60[on])
    return replace(problem, scenario=coarse, targets=targets, criterion=L1Acceleration(targets, dict(problem.weights)),
                   key=uuid.uuid4().hex)


def split_groups(vehicle: Vehicle, splits: dict[str, list[str]]) -> Vehicle:
    """A copy of ``vehicle`` in which the named hinges (joints or wall contacts) form new groups."""
    owner: dict[str, str] = {}
    names = {j.name for j in vehicle.joints} | {c.name for c in vehicle.contacts}
    for group, hinges in splits.items():
        if group in vehicle.groups:
            raise InputError(f"split group {group!r} already exists; choose a new name", key="split")
        if not hinges:
            raise InputError(f"split group {group!r} names no hinges", key="split")
        for h in hinges:
            if h not in names:
                raise InputError(f"no hinge or contact {h!r} in vehicle {vehicle.name!r}", key=f"split.{group}")
            if h in owner:
                raise InputError(f"hinge {h!r} is in split groups {owner[h]!r} and {group!r}", key="split")
            owner[h] = group
    joints = tuple(replace(j, group=owner[j.name]) if j.name in owner else j for j in vehicle.joints)
    contacts = tuple(replace(c, group=owner[c.name]) if c.name in owner else c for c in vehicle.contacts)
    return replace(vehicle, joints=joints, contacts=contacts)


def fd_settings(fd_step, vehicle: Vehicle, scenario: str | None = None) -> tuple[float, float | None, str]:
    """``(relative FD step, relative noise level or None, where they came from)``.

    The one place where the noise study's figure is plugged in: ``fd_step`` is a number, or
    the path of a JSON file written by ``scripts/noise_study.py`` with keys ``"fd_step"``
    (relative step; a number or ``{group: step}``, the largest is used) and ``"noise"``.
    Without it, ``noise_study.json`` in the vehicle's folder is read when present, else
    the default relative step of 1e-2. A study made at another scenario than ``scenario`` is
    used, with a one-line warning.
    """
    expect(fd_step, (int, float, str, Path), "fd_step", none=True)
    if isinstance(fd_step, (int, float)):
        return checked(fd_step, FD_STEP, "fd_step"), None, "given"
    path = Path(fd_step) if fd_step else None
    if path is None and vehicle.source:
        path = Path(vehicle.source).parent / NOISE_STUDY_FILE
        if not path.is_file():
            return DEFAULT_FD_STEP, None, "default"
    if path is None:
        return DEFAULT_FD_STEP, None, "default"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read the noise study: {e}", file=str(path), key="fd_step") from None

    def largest(v):
        return max(float(u) for u in v.values()) if isinstance(v, dict) else (None if v is None else float(v))
    try:
        step, noise = largest(data["fd_step"]), largest(data.get("noise"))
    except (KeyError, TypeError, ValueError, AttributeError):
        raise InputError("expected a key 'fd_step' holding a number or {group: number}", file=str(path),
                         key="fd_step") from None
    made = data.get("scenario") if isinstance(data, dict) else None
    if scenario and isinstance(made, str) and made != scenario:
        warnings.warn(str(InputError(f"the noise study was made at scenario {made!r}, the problem runs {scenario!r}; "
                                     "its FD step is used as it is (scripts/noise_study.py makes one for this "
                                     "scenario)", file=str(path), key="scenario")), InputWarning, stacklevel=3)
    try:
        return checked(step, FD_STEP, "fd_step"), checked(noise, NONNEGATIVE, "noise"), str(path)
    except InputError as e:
        raise InputError(e.message, file=str(path), key=e.key) from None


def make_problem(vehicle: Vehicle | str | Path, reference: dict[str, Trace] | str | Path, *,
                 scenario: str | Scenario | None = None,
                 groups: list[str] | None = None, splits: dict[str, list[str]] | None = None,
                 mapping: dict[str, str] | None = None, accelerometers: list[str] | None = None,
                 weights: dict[str, float] | None = None, bounds: dict | tuple | None = None,
                 velocity: object = "raw", constraints: list[Constraint] | None = None,
                 fd_step=None, source: dict | None = None, objective=None,
                 design: dict[str, float] | None = None, variables: dict[str, list[str]] | None = None,
                 fd_steps: dict[str, float] | None = None, filter: str | None = None) -> Problem:
    """The identification problem of a vehicle against reference traces (seed 001 Eq. 3.1).

    Parameters
    ----------
    vehicle : Vehicle, str or Path
        What :func:`hingebody.load_vehicle` returns, or the path it reads.
    reference : dict of str to Trace, str, Path or CrashResult
        What :func:`hingebody.read_reference` returns (a run folder, CSV, EV5 or ISO-MME test), the
        path it reads, or a run of a model (:meth:`hingebody.CrashModel.run`).
    scenario : str or Scenario, optional
        The crash to simulate; default the vehicle's first.
    groups : list of str, optional
        Design groups, one scale factor each; default the vehicle's ``meta.design_groups``.
    splits : dict, optional
        New groups of named hinges or contacts taken out of theirs.
    mapping : dict, optional
        Model accelerometer → reference channel (EV5 number, ISO-MME code or name).
    accelerometers : list of str, optional
        Default the mapped ones, else every one the reference covers by name.
    weights : dict, optional
        Per accelerometer, its wᵢ in Eq. 3.1 (default 1).
    bounds : (lower, upper) or dict, optional
        Of every factor, or per group; default 0.1–2.
    velocity : "raw", float, dict or False
        The upper bound f*ᵢ of each velocity error: the raw model's own value, a number, per
        accelerometer, or no velocity constraints.
    constraints : list of Constraint, optional
        Further bounds: displacement errors, CFC60 peaks [g], dynamic crush [m].
    fd_step : float or path, optional
        Relative finite-difference step, or a noise-study JSON; default the vehicle's
        ``noise_study.json``, else 1e-2.
    objective : str or dict, optional
        "l1-acceleration" (Eq. 3.1, the default) or a seed 000 objective
        (:func:`.objective_normalised.make_criterion`).
    source : dict, optional
        Where the vehicle and reference came from, for the report.
    design : dict, optional
        Factors every run multiplies the design variables by (a calibration variant's).
    variables : dict of str to list of str, optional
        Per group, its kinds of variable: "force" (the default), "onset" [m or rad], "stretch",
        "unloading" (:mod:`.variables`); a group named here joins ``groups``. Labels: the group
        for its force, else ``group.kind``; ``bounds`` and ``x0`` take them.
    fd_steps : dict of str to float, optional
        Per kind, its relative FD step where it is not ``fd_step`` (an onset's is relative to
        62.5 mm or rad, :data:`.variables.ONSET_UNIT`).
    filter : str, optional
        The class of the objective's accelerations, model and reference alike: "CFC60" (seed
        001's, the default), or "CFC30", "CFC20", "CFC10" for a real test whose ringing no rigid-body
        model carries (the J211 filter design at a lower class). Ratings stay at CFC60.

    Returns
    -------
    Problem

    Examples
    --------
    >>> problem = make_problem(load_vehicle("vehicles/gcm"), read_run("out/ref"), scenario="ece_r33")  # doctest: +SKIP
    """
    vehicle, reference, paths = _loaded(vehicle, reference)
    source = {**paths, **(source or {})}
    expect(scenario, (str, Scenario), "scenario", none=True)
    _check_constraints(constraints)
    given = {"groups": groups, "splits": splits, "mapping": mapping, "accelerometers": accelerometers,
             "weights": weights, "bounds": bounds, "velocity": velocity, "design": design, "variables": variables,
             "fd_steps": fd_steps, "filter": filter}
    args = validate({k: v for k, v in given.items() if v is not None}, PROBLEM)
    splits = args.get("splits") or {}
    vehicle = split_groups(vehicle, splits) if splits else vehicle
    sc = _scenario(vehicle, scenario, args.get("design") or {})
    variables, fd_steps = args.get("variables"), args.get("fd_steps")
    chosen = _groups(vehicle, args.get("groups"), splits, variables)
    kinds = make_variables(vehicle, chosen, dict(variables or {}))
    lower, upper = _bounds(vehicle, kinds, args.get("bounds"))
    t_model = model_time(sc)
    mapping = dict(args.get("mapping") or {})
    names = _accelerometers(vehicle, reference, mapping, args.get("accelerometers"))
    cfc = args.get("filter", 60)  # parsed by the schema: "CFC20" is 20
    targets = {a: make_target(a, reference, mapping.get(a), t_model, sc.speed, cfc) for a in names}
    w = _weights(names, args.get("weights") or {})
    cons = _constraints(_velocity_constraints(args.get("velocity"), names) + list(constraints or []), targets)
    step, noise, origin = fd_settings(fd_step, vehicle, sc.name)
    _warn_if_made_elsewhere(reference, names, mapping, sc)
    criterion = make_criterion(objective, targets, t_model, w)
    unknown = sorted(set(fd_steps or {}) - {v.kind for v in kinds})
    if unknown:
        raise InputError(f"FD steps of kind(s) {', '.join(unknown)}, which no variable has", key="fd_steps")
    steps = [dict(fd_steps or {}).get(v.kind, step) for v in kinds]
    return Problem(vehicle, sc, Parameters.of(kinds, lower, upper, steps), targets, w, cons, criterion, step, noise,
                   origin, splits, dict(source or {}), design=dict(args.get("design") or {}),
                   fd_kinds=dict(fd_steps or {}), barrier=_barrier_traces(reference))


def _loaded(vehicle: Vehicle | str | Path, reference) -> tuple[Vehicle, dict[str, Trace], dict[str, str]]:
    """The vehicle and the reference traces, read where they are paths (the paths kept for the report)."""
    expect(vehicle, (Vehicle, str, Path), "vehicle")
    expect(reference, (dict, str, Path, CrashResult), "reference")
    paths = {}
    if not isinstance(vehicle, Vehicle):  # a path, as the CLI takes it
        from ..vehicle_reader import load_vehicle
        paths["vehicle path"], vehicle = str(vehicle), load_vehicle(vehicle)
    if isinstance(reference, CrashResult):
        from ..readers import traces_from_result
        reference = traces_from_result(reference)
    elif not isinstance(reference, dict):
        from ..readers import read_reference
        paths["reference path"], reference = str(reference), read_reference(reference)
    return vehicle, reference, paths


def _check_constraints(constraints) -> None:
    """Further constraints as given: Constraint objects with finite, plausible bounds."""
    expect(constraints, (list, tuple), "constraints", none=True)
    for i, c in enumerate(constraints or []):
        expect(c, Constraint, f"constraints[{i}]")
        checked(c.lower, LIMIT, f"constraints[{i}].lower")
        checked(c.upper, LIMIT, f"constraints[{i}].upper")


def _scenario(vehicle: Vehicle, scenario: str | Scenario | None, design: dict[str, float]) -> Scenario:
    """The crash the problem runs, and its design factors checked against the vehicle's groups."""
    try:
        sc = scenario if isinstance(scenario, Scenario) else vehicle.scenario(scenario)
    except KeyError as e:
        raise InputError(e.args[0], key="scenario") from None
    unknown_design = sorted(set(design) - set(vehicle.groups))
    if unknown_design:
        raise InputError(f"design factor(s) for {', '.join(unknown_design)}, which the vehicle has no group of; "
                         f"groups: {', '.join(vehicle.groups)}", key="design")
    return sc


def _barrier_traces(reference: dict[str, Trace]) -> dict[str, Trace]:
    """The reference's ``barrier force`` and ``CoG displacement x`` (a run folder's), where it has a force."""
    from ..result import CRUSH
    return {k: reference[k] for k in ("barrier force", CRUSH) if k in reference} if "barrier force" in reference \
        else {}


def _warn_if_made_elsewhere(reference: dict[str, Trace], names: list[str], mapping: dict[str, str],
                            sc: Scenario) -> None:
    """One line when a run-folder reference (its summary.json names the scenario) was made at another
    scenario than the problem's: a reference of another crash fits nothing."""
    made = {str(m) for a in names for k, tr in reference.items()
            if (k.startswith(f"{mapping.get(a, a)}: ") or k == mapping.get(a))
            and isinstance(m := tr.source.get("scenario"), str)}
    if made and sc.name not in made:
        warnings.warn(str(InputError(f"the reference was made at scenario {', '.join(sorted(made))}, the problem runs "
                                     f"{sc.name!r}; give --scenario {sorted(made)[0]} if that is the crash it "
                                     "recorded", key="scenario")), InputWarning, stacklevel=3)


def _groups(vehicle: Vehicle, groups: list[str] | None, splits: dict[str, list[str]],
            variables: dict[str, list[str]] | None = None) -> list[str]:
    """The design groups: as given, else the vehicle's ``meta.design_groups`` (else all) and the
    splits; then those that ``variables`` names."""
    known = vehicle.groups
    if groups is None and variables:
        groups = list(variables)
    elif groups is None:
        base = list(vehicle.meta.get("design_groups") or known)
        groups = base + [g for g in splits if g not in base]
    groups = list(dict.fromkeys([*groups, *(variables or {})]))
    unknown = [g for g in groups if g not in known]
    if unknown or not groups:
        raise InputError(f"unknown group(s) {', '.join(unknown) or '(none given)'}; the vehicle has: "
                         f"{', '.join(known)}", key="groups")
    return groups


def _accelerometers(vehicle: Vehicle, reference: dict[str, Trace], mapping: dict[str, str],
                    accelerometers: list[str] | None) -> list[str]:
    """As given, else the mapped ones, else those the reference covers by name (the vehicle's
    ``meta.identify_accelerometers`` first)."""
    names = [a.name for a in vehicle.accelerometers]
    for a in mapping:
        if a not in names:
            raise InputError(f"no accelerometer {a!r} in the model; it has: {', '.join(names)}", key="map")
    if accelerometers is None:
        if mapping:
            return list(mapping)
        covered = [a for a in names if f"{a}: acceleration x CFC60" in reference or f"{a}: acceleration x" in reference]
        preferred = vehicle.meta.get("identify_accelerometers") or []
        chosen = [a for a in preferred if a in covered] or covered
        if not chosen:
            raise InputError("the reference covers none of the model's accelerometers by name "
                             f"({', '.join(names)}); map them with --map ACCELEROMETER=CHANNEL", key="map")
        return chosen
    for a in accelerometers:
        if a not in names:
            raise InputError(f"no accelerometer {a!r} in the model; it has: {', '.join(names)}", key="accelerometers")
    return list(accelerometers)


def _weights(accelerometers: list[str], weights: dict[str, float]) -> dict[str, float]:
    extra = set(weights) - set(accelerometers)
    if extra:
        raise InputError(f"weights for accelerometer(s) not in the problem: {', '.join(sorted(extra))}", key="weights")
    out = {a: float(weights.get(a, 1.0)) for a in accelerometers}
    if not any(out.values()):
        raise InputError("every accelerometer's weight is 0, so F is 0 everywhere; allowed: at least one weight > 0",
                         key="weights")
    return out


def _constraints(cons: list[Constraint], targets: dict[str, Target]) -> list[Constraint]:
    for c in cons:
        if c.kind not in CONSTRAINT_KINDS:
            raise InputError(f"unknown constraint {c.kind!r}; allowed: {', '.join(CONSTRAINT_KINDS)}",
                             key="constraints")
        if c.accelerometer not in targets:
            raise InputError(f"constraint on {c.accelerometer!r}, which is not an accelerometer of the problem "
                             f"({', '.join(targets)})", key="constraints")
    return cons


def _bounds(vehicle: Vehicle, variables: list[Variable], bounds) -> tuple[list[float], list[float]]:
    """Per variable, in the user's units: the given (lower, upper) of every factor, or per
    label, else the kind's default (:func:`.variables.default_bounds`); checked for valid laws."""
    given = _given_bounds(variables, bounds)
    stretch = {v.group: given.get(v.label, DEFAULT_BOUNDS["stretch"])[0] for v in variables if v.kind == "stretch"}
    lo, hi = zip(*[given.get(v.label) or default_bounds(vehicle, v, stretch.get(v.group, 1.0)) for v in variables])
    for v, a, b in zip(variables, lo, hi):
        _check_bound(v, a, b)
    check_bounds(vehicle, variables, list(lo), list(hi))
    return list(lo), list(hi)


def _given_bounds(variables: list[Variable], bounds) -> dict[str, tuple[float, ...]]:
    """{label: (lower, upper)} as given: per label, or one pair for every force factor."""
    labels = [v.label for v in variables]
    given: dict = {}
    if isinstance(bounds, dict):
        for g, b in bounds.items():
            if g not in labels:
                raise InputError(f"bounds for {g!r}, which is not a design variable ({', '.join(labels)})",
                                 key="bounds")
            given[g] = tuple(map(float, b))
    elif bounds is not None:
        given = {v.label: tuple(map(float, bounds)) for v in variables if v.kind == "force"}
    return given


def _check_bound(v: Variable, a: float, b: float) -> None:
    """``a .. b`` of variable ``v``: ordered, positive for a factor, within what a run takes."""
    positive = v.kind != "onset"
    if not (np.isfinite(a) and np.isfinite(b) and b > a and (a > 0 or not positive)):
        raise InputError(f"bounds of {v.label} must satisfy {'0 < ' if positive else ''}lower < upper, "
                         f"got {a:g} .. {b:g}", key="bounds")
    if v.kind == "onset" and not -0.5 * ONSET_UNIT <= a < b <= ONSET_UNIT:
        raise InputError(f"bounds of {v.label}: {a:g} .. {b:g} m (or rad); allowed: within "
                         f"{-0.5 * ONSET_UNIT:g} .. {ONSET_UNIT:g}", key="bounds")
    low, high, allowed = RANGES["scale"]  # what a run takes of a force, stretch or unloading factor
    if v.kind != "onset" and not low <= a < b <= high:
        raise InputError(f"bounds of {v.label}: {a:g} .. {b:g}; allowed: within {allowed}", key="bounds")


def _velocity_constraints(velocity, accelerometers: list[str]) -> list[Constraint]:
    if velocity is False or velocity is None:
        return []
    if isinstance(velocity, dict):
        return [Constraint("velocity error", a, upper=_bound_value(v)) for a, v in velocity.items()]
    return [Constraint("velocity error", a, upper=_bound_value(velocity)) for a in accelerometers]


def _bound_value(v):
    if v == "raw" or v is None:
        return v
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"a constraint bound is a number or \"raw\", got {v!r}", key="constraints") from None
