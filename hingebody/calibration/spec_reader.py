"""The calibration spec (TOML) that ``hingebody calibrate SPEC.toml`` reads. Paths are relative to it::

    substitute = "vehicles/gcm_lumped"      # the cheap model that is calibrated
    reference_vehicle = "vehicles/gcm"      # simulated in each variant as its reference
    scenario = "us_ncap"                     # of both
    groups = ["bumper", "frame"]             # calibration parameters (substitute groups)
    bounds = [0.5, 2.0]                      # or {group = [lo, hi]}
    accelerometers = ["B_pillar_bot", "FW_center"]
    single = "nominal"                       # the variant of the single-model calibration
    fd_step = 1e-3                           # the SQP polish's relative forward-difference step
    reference_intrusion = {wheel = "wheel_pillar_L"}  # the reference vehicle's hinge where its name differs
    workers = 2
    out = "out/calibrate"
    [objective]                              # kind "hybrid" or "normalised"
    kind = "hybrid"
    beta = 0.5
    peak = "B_pillar_bot"
    intrusion = {firewall = "dash"}
    [[variant]]                              # explicit variants ...
    name = "nominal"
    set = "calibration"                      # or "validation"
    factors = {frame = 1.0}
    mass = 1719.0                            # test mass [kg] (default the vehicle's)
    reference = "runs/nominal"               # a trace file/folder instead of simulating
    scenario = "ece_r33"                     # this variant's load case (default: the top-level one)
    map = {crossmember_left = "093"}         # accelerometer = reference channel (a crash test)
    [latin_hypercube]                        # ... and/or drawn ones
    n = 14
    calibration = 6                          # the first 6 calibrate, the rest validate
    seed = 1
    factors = {frame = [0.8, 1.25], subframe = [0.8, 1.25], bumper = [0.8, 1.25]}
    mass = [1500.0, 1900.0]
    scenarios = ["us_ncap", "ece_r33"]       # load cases in turn (default: the top-level scenario)
    strategy = "de"                          # the global phase (identification.optimisers.strategies)
    polish = true                            # the SQP from the phase's best point
    [de]                                     # the strategy's settings, in its table (DEOptions)
    population = 48
    CR = 0.9
    F = 0.8
    generations = 30
    strategy = "best1bin"
    tol = 0.01
    seed = 0
    penalty = 10.0                           # default 10·f(x₀)
    [options]                                # the SQP polish: seed 001 Table 2 names
    TolFun = 1e-8                            # default here, on Φ*² (0.01 and below; Eq. 3.1: O(10))
    MaxFunEvals = 60
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import InputError
from ..identification.optimisers import Options, strategies
from ..identification.optimisers.sqp import FINE_TOL_FUN
from ..identification.spec_rules import CALIBRATE, CALIBRATION_STRATEGY, validate
from .variants import Calibration, Variant, latin_hypercube



def load_calibration(path: str | Path) -> tuple[Calibration, object, Options, dict]:
    """(Calibration, the strategy's options, SQP options, run keywords: polish, workers, scheduler,
    out) from a spec."""
    from ..vehicle_reader import load_vehicle
    path = Path(path)
    where = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror}", file=where) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"not valid TOML: {e}", file=where) from None
    data = validate(data, CALIBRATE, file=where)
    lhs = data.get("latin_hypercube")
    if lhs and not lhs.get("calibration", 0) <= lhs.setdefault("n", 12):
        raise InputError(f"calibration = {lhs['calibration']}: between 0 and n = {lhs['n']}", file=where,
                         key="latin_hypercube.calibration")
    if not data.get("variant") and not lhs:
        raise InputError("no variants: give [[variant]] entries or a [latin_hypercube]", file=where)
    base = path.parent
    substitute = load_vehicle(base / data["substitute"])
    reference = load_vehicle(base / data["reference_vehicle"]) if data.get("reference_vehicle") else None
    variants = [Variant(v["name"], v.get("factors", {}), v.get("mass"), v.get("set", "calibration"),
                        base / v["reference"] if v.get("reference") else None, v.get("scenario"), v.get("map") or None)
                for v in data.get("variant", [])]
    if lhs:
        variants += latin_hypercube(lhs["n"], {g: tuple(r) for g, r in lhs.get("factors", {}).items()},
                                    lhs.get("mass"), lhs.get("calibration", 0), lhs.get("seed", 0),
                                    lhs.get("scenarios"))
    groups = data.get("groups") or list(substitute.meta.get("design_groups") or substitute.groups)
    _check_names(substitute, reference, data, groups, where)
    chosen = data.get("strategy", CALIBRATION_STRATEGY)
    strategy = strategies.options_from(chosen, data["strategy_options"])
    options = Options(tol_fun=FINE_TOL_FUN).with_names(data.get("options", {}))
    try:
        cal = Calibration(substitute, reference, data.get("scenario"), variants, list(groups), data.get("bounds"),
                          data.get("accelerometers"), data.get("objective", "hybrid"), data.get("velocity", False),
                          str(data.get("single", variants[0].name)),
                          source={"spec": where, "substitute path": base / data["substitute"]},
                          fd_step=float(data.get("fd_step", 1e-3)),
                          reference_intrusion=dict(data.get("reference_intrusion") or {}))
    except InputError as e:
        raise InputError(str(e), file=where) from None
    run = {k: data[k] for k in ("polish", "workers", "scheduler") if data.get(k) is not None}
    run["out"] = base / data["out"] if data.get("out") else None
    return cal, strategy, options, run


def _check_names(substitute, reference, data: dict, groups: list[str], where: str) -> None:
    """The scenarios and groups the spec names exist in the vehicles, before any reference is simulated:
    in the substitute, and in the reference vehicle where it is simulated (no reference file)."""
    def cars(simulated: bool) -> list:
        return [substitute] + ([reference] if reference is not None and simulated else [])
    variants = data.get("variant", [])
    lhs = data.get("latin_hypercube", {})
    any_simulated = bool(lhs) or any(not v.get("reference") for v in variants)
    named = [("scenario", data.get("scenario"), cars(any_simulated))]
    named += [(f"variant[{i}].scenario", v.get("scenario"), cars(not v.get("reference")))
              for i, v in enumerate(variants)]
    named += [(f"latin_hypercube.scenarios[{i}]", sc, cars(True)) for i, sc in enumerate(lhs.get("scenarios") or [])]
    for key, sc, among in named:
        for car in among:
            try:
                car.scenario(sc)
            except KeyError as e:
                raise InputError(e.args[0], file=where, key=key) from None
    factors = [("groups", groups, [substitute]), ("latin_hypercube.factors", lhs.get("factors", {}), cars(True))]
    factors += [(f"variant[{i}].factors", v.get("factors", {}), cars(not v.get("reference")))
                for i, v in enumerate(variants)]
    for key, names, among in factors:
        for car in among:
            bad = sorted(set(names) - set(car.groups))
            if bad:
                raise InputError(f"unknown group(s) {', '.join(bad)}; vehicle {car.name!r} has: "
                                 f"{', '.join(car.groups)}", file=where, key=key)
