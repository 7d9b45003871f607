"""Multi-model calibration (seed 000 §4.6–4.7): one set of factors fitted to several variants at once.

A :class:`Variant` is a vehicle in a design variant: group factors (``frame = 1.2``) and a
test mass, applied alike to its reference and to the substitute. The calibration
parameters multiply on top of the design factors (``Problem.design``). Each variant is an
identification :class:`~.problem.Problem` of the substitute against its reference, with its
own :class:`~.evaluate.Evaluator` and ``variants/NAME/history.csv``; a point of the
calibration runs on every variant of the set in one batch on the shared executor
(:class:`ArrayEvaluator`), and the objective over the models is √(Σⱼ vⱼ²) for the seed 000
objectives (Eq. 28) and Σⱼ Fⱼ for seed 001's Eq. 3.1. Differential evolution
(:mod:`.evolve`) searches, the SQP of :mod:`.optimise` polishes. The single-model
calibration (on the nominal variant) runs alongside for the comparison of §4.6.
"""

from __future__ import annotations

import hashlib
import json
from concurrent.futures import as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from ..errors import InputError, SimulationError
from ..vehicle import Vehicle
from ..identification.objective_normalised import INTRUSION
from ..identification.problem import Problem, make_problem

SETS = ("calibration", "validation")


@dataclass(frozen=True)
class Variant:
    """A design variant: group factors, a test mass [kg] (None: the vehicle's), its set, and a
    reference (a trace file or folder; None: simulate the reference vehicle in this variant).
    ``scenario`` (default the calibration's) and ``map`` (accelerometer = reference channel, as
    ``identify --map``) let variants be different tests or load cases of one car."""

    name: str
    factors: dict[str, float] = field(default_factory=dict)
    mass: float | None = None
    set: str = "calibration"
    reference: Path | None = None
    scenario: str | None = None
    map: dict[str, str] | None = None

    def describe(self) -> dict:
        """The variant as JSON-ready data: factors, ``mass [kg]``, set, reference, and scenario and map when given."""
        out = {"factors": dict(self.factors), "mass [kg]": self.mass, "set": self.set,
               "reference": None if self.reference is None else str(self.reference)}
        return out | {k: v for k, v in (("scenario", self.scenario), ("map", self.map)) if v}


def with_mass(vehicle: Vehicle, mass: float | None) -> Vehicle:
    """The vehicle at test mass ``mass`` [kg]: the difference goes to the rear body
    (``meta.rear_body``, default "rear_body"), its inertia scaled with it."""
    if mass is None or abs(mass - vehicle.mass) < 1e-9:
        return vehicle
    name = vehicle.meta.get("rear_body", "rear_body")
    try:
        body = vehicle.body(name)
    except StopIteration:
        raise InputError(f"vehicle {vehicle.name!r} has no body {name!r} to take a test mass; name one in "
                         "[vehicle.meta] rear_body", key="mass") from None
    m = body.mass + mass - vehicle.mass
    if m <= 0:
        raise InputError(f"test mass {mass:g} kg leaves the rear body {m:g} kg", key="mass")
    new = replace(body, mass=m, inertia=body.inertia * (m / body.mass))
    return replace(vehicle, bodies=tuple(new if b.name == name else b for b in vehicle.bodies))


def latin_hypercube(n: int, factors: dict[str, tuple[float, float]], mass: tuple[float, float] | None,
                    calibration: int, seed: int = 0, scenarios: list[str] | None = None) -> list[Variant]:
    """``n`` variants drawn by Latin hypercube; the first ``calibration`` calibrate, the rest validate.
    ``scenarios``: load cases taken in turn (variant i gets scenarios[i mod k]), so each set has them all."""
    names = list(factors) + (["mass"] if mass else [])
    u = qmc.LatinHypercube(d=len(names), seed=seed).random(n)
    out = []
    for i, p in enumerate(u):
        f = {g: float(lo + p[k] * (hi - lo)) for k, (g, (lo, hi)) in enumerate(factors.items())}
        m = float(mass[0] + p[-1] * (mass[1] - mass[0])) if mass else None
        sc = scenarios[(i if i < calibration else i - calibration) % len(scenarios)] if scenarios else None
        out.append(Variant(f"lhs{i + 1:02d}", f, m, "calibration" if i < calibration else "validation", scenario=sc))
    return out


@dataclass
class Calibration:
    """Substitute, reference vehicle, variants, calibration groups and bounds, objective."""

    substitute: Vehicle
    reference_vehicle: Vehicle | None
    scenario: str | None
    variants: list[Variant]
    groups: list[str]
    bounds: tuple | dict | None = None
    accelerometers: list[str] | None = None
    objective: dict | str | None = None
    velocity: object = False
    single: str = "nominal"
    source: dict = field(default_factory=dict)
    fd_step: float = 1e-3  # the polish's relative forward-difference step (a lumped substitute is smooth)
    reference_intrusion: dict[str, str] = field(default_factory=dict)  # point -> the reference vehicle's hinge

    def __post_init__(self) -> None:
        spec = self._objective_spec()
        self.objective = spec
        self._check_start()
        self._check_variants()
        self._check_reference_intrusion(spec)
        names = [v.name for v in self.variants]
        if self.single not in names:
            raise InputError(f"single-model variant {self.single!r} is not a variant ({', '.join(names)})",
                             key="single")

    def _objective_spec(self) -> dict:
        """The objective as a table: a seed 000 kind, its peak the B-pillar's unless named."""
        spec = {"kind": self.objective} if isinstance(self.objective, str) else dict(self.objective or {})
        if spec.get("kind", "l1-acceleration") not in ("normalised", "hybrid"):
            raise InputError("a calibration reports predicted target values: objective kind \"normalised\" or "
                             "\"hybrid\"", key="objective.kind")
        if "peak" not in spec:  # the GCM's B-pillar, where the substitute has one
            have = [a.name for a in self.substitute.accelerometers]
            if "B_pillar_bot" not in have:
                raise InputError(f"objective {spec.get('kind')!r} needs peak, the accelerometer whose CFC60 peak it "
                                 f"matches; allowed: one of the substitute's: {', '.join(have) or 'none'}",
                                 key="objective.peak")
            spec["peak"] = "B_pillar_bot"
        return spec

    def _check_variants(self) -> None:
        """Unique names, a known set and a reference (a file, or a vehicle to simulate) for each; a calibration set."""
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise InputError("variant names must be unique", key="variants")
        for v in self.variants:
            if v.set not in SETS:
                raise InputError(f"variant {v.name!r}: set {v.set!r}; allowed: {', '.join(SETS)}", key="variants")
            if v.reference is None and self.reference_vehicle is None:
                raise InputError(f"variant {v.name!r} has no reference file and no reference vehicle is given "
                                 "to simulate", key="reference_vehicle")
        if not [v for v in self.variants if v.set == "calibration"]:
            raise InputError("no variant in the calibration set", key="variants")

    def _check_reference_intrusion(self, spec: dict) -> None:
        """Every point of ``reference_intrusion`` one of the objective's (``spec``) intrusion points."""
        intrusion = spec.get("intrusion") or {}
        extra = sorted(set(self.reference_intrusion) - set(intrusion))
        if extra:
            raise InputError(f"reference_intrusion names {', '.join(extra)}, which objective.intrusion does not "
                             f"({', '.join(intrusion) or 'none'})", key="reference_intrusion")

    def _check_start(self) -> None:
        """The uncalibrated substitute (every factor 1), where the search is measured from, inside the bounds."""
        b = self.bounds
        pairs = b.items() if isinstance(b, dict) else [("every factor", b)] if b is not None else []
        for label, (lo, hi) in pairs:
            start = 0.0 if str(label).endswith(".onset") else 1.0
            if not lo <= start <= hi:
                raise InputError(f"bounds of {label} {lo:g} .. {hi:g} leave out {start:g}, the uncalibrated "
                                 "substitute that the calibration starts from and is measured against; allowed: "
                                 f"bounds that hold {start:g}", key="bounds")

    def of(self, kind: str) -> list[Variant]:
        """The variants of set ``kind`` (``"calibration"`` or ``"validation"``), in their order."""
        return [v for v in self.variants if v.set == kind]

    def describe(self) -> dict:
        """The calibration as plain data (vehicles by name, every setting, each variant's
        :meth:`Variant.describe`): what a calibration's ``problem.json`` and result record of it."""
        return {"substitute": self.substitute.name, "reference vehicle": getattr(self.reference_vehicle, "name", None),
                "scenario": self.scenario, "groups": list(self.groups), "bounds": self.bounds,
                "accelerometers": self.accelerometers, "objective": self.objective, "velocity": self.velocity,
                "single": self.single, "fd step (relative)": self.fd_step,
                "reference intrusion hinges": dict(self.reference_intrusion),
                "variants": {v.name: v.describe() for v in self.variants},
                **{k: str(v) for k, v in self.source.items()}}

    def variant_problem(self, v: Variant, reference: dict, intrusion: dict[str, float]) -> Problem:
        """The identification problem of the substitute in variant ``v`` (its test mass, scenario, map
        and design factors) against ``reference``.

        Parameters
        ----------
        v : Variant
        reference : dict
            The variant's reference traces (as :func:`hingebody.read_reference` reads them).
        intrusion : dict of str to float
            Reference intrusion values [m] by objective key (from a simulated reference), which the
            objective's own ``reference`` entries override.

        Returns
        -------
        Problem
            On InputError, the error is raised again naming the variant.
        """
        spec = self.objective
        if intrusion and spec is not None and not isinstance(spec, str):
            spec = {**spec, "reference": {**intrusion, **dict(spec.get("reference") or {})}}
        try:
            return make_problem(with_mass(self.substitute, v.mass), reference, scenario=v.scenario or self.scenario,
                                mapping=v.map,
                                groups=self.groups, accelerometers=self.accelerometers, bounds=self.bounds,
                                velocity=self.velocity, objective=spec, design=v.factors, fd_step=self.fd_step,
                                source={"variant": v.name})
        except InputError as e:
            raise InputError(f"variant {v.name}: {e}") from None


def _run_reference(vehicle: Vehicle, scenario: str | None, factors: dict[str, float]):
    """A worker task: the reference vehicle in one variant (its CrashResult)."""
    import warnings

    from ..engine import CrashModel
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return CrashModel(vehicle, scenario).run(factors)


def fingerprint(vehicle: Vehicle) -> str:
    """SHA-256 of a vehicle's files (its TOML; for a folder vehicle also its CSV tables and curves)."""
    src = Path(vehicle.source)
    files = [src]
    if src.name == "vehicle.toml":
        files += sorted(src.parent.glob("*.csv")) + sorted(src.parent.glob("curves/*.csv"))
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def references(cal: Calibration, folder: Path, executor, progress=None) -> dict[str, tuple[dict, dict[str, float]]]:
    """Per variant (traces, intrusion reference values): read from a file, or simulated in parallel
    and cached in ``folder/NAME`` (``hingebody simulate --out`` layout plus ``variant.json``); a
    cached run is reused when its variant, scenario and the reference vehicle's files are unchanged."""
    from ..readers import read_reference, read_run
    from ..run_writer import write_run
    spec = cal.objective if isinstance(cal.objective, dict) else {}
    hinges = dict(spec.get("intrusion") or {}) | cal.reference_intrusion  # the reference vehicle's names
    out: dict[str, tuple[dict, dict[str, float]]] = {}
    todo = []
    stamp = ({"vehicle": fingerprint(cal.reference_vehicle), "scenario": cal.scenario, "intrusion hinges": hinges}
             if cal.reference_vehicle else {})
    for v in cal.variants:
        if v.reference is not None:
            out[v.name] = (read_reference(v.reference), {})
            continue
        meta = folder / v.name / "variant.json"
        if meta.is_file() and json.loads(meta.read_text()).get("variant") == {**v.describe(), **stamp}:
            out[v.name] = (read_run(folder / v.name), json.loads(meta.read_text())["intrusion"])
        else:
            todo.append(v)
    vehicle = cal.reference_vehicle
    if not todo:
        return out
    assert vehicle is not None, "Calibration refuses a simulated variant without a reference vehicle"
    futures = {executor.submit(_run_reference, with_mass(vehicle, v.mass), v.scenario or cal.scenario,
                               v.factors): v for v in todo}
    for f in as_completed(futures):
        v = futures[f]
        try:
            result = f.result()
        except SimulationError as e:
            raise SimulationError(f"the reference of variant {v.name} fails: {e}") from None
        intrusion = {}
        for name, hinge in hinges.items():
            h = result.hinges.get(hinge)
            if h is None:
                raise InputError(f"intrusion point {name!r}: the reference vehicle has no hinge {hinge!r}",
                                 key="objective.intrusion")
            intrusion[f"{INTRUSION}: {name}"] = float(np.asarray(h["deformation [m]"])[-1])
        write_run(result, vehicle, folder / v.name, pictures=False)
        meta = folder / v.name / "variant.json"
        meta.write_text(json.dumps({"variant": {**v.describe(), **stamp}, "intrusion": intrusion,
                                    "CPU time [s]": result.summary["CPU time [s]"]}, indent=2) + "\n")
        out[v.name] = (read_run(folder / v.name), intrusion)
        if progress:
            progress(v.name)
    return out
