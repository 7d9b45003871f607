"""The calibration spec (TOML) that ``hingebody calibrate SPEC.toml`` reads. Paths are relative to it::

    substitute = "vehicles/gcm_lumped"      # the cheap model that is calibrated
    reference_vehicle = "vehicles/gcm"      # simulated in each variant as its reference
    scenario = "us_ncap"                     # of both
    groups = ["bumper", "frame"]             # calibration parameters (substitute groups)
    bounds = [0.5, 2.0]                      # or {group = [lo, hi]}
    accelerometers = ["B_pillar_bot", "FW_center"]
    single = "nominal"                       # the variant of the single-model calibration
    fd_step = 1e-3                           # the SQP polish's relative forward-difference step
    workers = 2
    out = "out/calibrate"
    [objective]                              # identify.hybrid: kind "hybrid" or "normalised"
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
    [de]                                     # identify.optimisers.DEOptions
    population = 48
    CR = 0.9
    F = 0.8
    generations = 30
    strategy = "best1bin"
    tol = 0.01
    seed = 0
    penalty = 10.0                           # default 10·f(x₀)
    polish = true
    [options]                                # the SQP polish: seed 001 Table 2 names
    TolFun = 1e-8                            # default here, on Φ*² (0.01 and below; Eq. 3.1: O(10))
    MaxFunEvals = 60
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import InputError
from .variants import Calibration, Variant, latin_hypercube
from .optimisers import DEOptions, Options
from .optimisers.sqp import FINE_TOL_FUN
from .spec import OPTION_KEYS

KEYS = {"substitute", "reference_vehicle", "scenario", "groups", "bounds", "accelerometers", "objective", "velocity",
        "single", "fd_step", "workers", "scheduler", "out", "variant", "latin_hypercube", "de", "options"}
DE_KEYS = {"population": "population", "CR": "cr", "F": "f", "generations": "generations", "strategy": "strategy",
           "tol": "tol", "seed": "seed", "penalty": "penalty", "polish": "polish"}
VARIANT_KEYS = {"name", "set", "factors", "mass", "reference", "scenario", "map"}
LHS_KEYS = {"n", "calibration", "seed", "factors", "mass"}


def _unknown(data: dict, allowed: set, where: str, key: str | None = None) -> None:
    bad = sorted(set(data) - set(allowed))
    if bad:
        raise InputError(f"unknown key(s) {', '.join(bad)}; allowed: {', '.join(sorted(allowed))}", file=where, key=key)


def _range(v, key: str, where: str) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v) and v[0] < v[1]):
        raise InputError(f"expected [low, high] with low < high, got {v!r}", file=where, key=key)
    return float(v[0]), float(v[1])


def load_calibration(path: str | Path) -> tuple[Calibration, DEOptions, Options, dict]:
    """(Calibration, DE options, SQP options, run keywords: workers, scheduler, out) from a spec."""
    from ..table import load_vehicle
    path = Path(path)
    where = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror}", file=where) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML: {e}", file=where) from None
    _unknown(data, KEYS, where)
    if "substitute" not in data:
        raise InputError("the spec needs 'substitute' (the vehicle to calibrate)", file=where, key="substitute")
    base = path.parent
    substitute = load_vehicle(base / data["substitute"])
    reference = load_vehicle(base / data["reference_vehicle"]) if data.get("reference_vehicle") else None
    variants = []
    for i, v in enumerate(data.get("variant") or []):
        _unknown(v, VARIANT_KEYS, where, f"variant[{i}]")
        if "name" not in v:
            raise InputError("a variant needs a name", file=where, key=f"variant[{i}]")
        factors = {str(k): float(x) for k, x in dict(v.get("factors") or {}).items()}
        variants.append(Variant(str(v["name"]), factors, None if v.get("mass") is None else float(v["mass"]),
                                str(v.get("set", "calibration")),
                                base / v["reference"] if v.get("reference") else None,
                                v.get("scenario"), {str(a): str(c) for a, c in dict(v.get("map") or {}).items()} or None))
    lhs = data.get("latin_hypercube")
    if lhs:
        _unknown(lhs, LHS_KEYS, where, "latin_hypercube")
        n, k = int(lhs.get("n", 12)), int(lhs.get("calibration", 0))
        if not 0 <= k <= n:
            raise InputError(f"calibration = {k}: between 0 and n = {n}", file=where, key="latin_hypercube")
        factors = {g: _range(r, f"latin_hypercube.factors.{g}", where) for g, r in dict(lhs.get("factors") or {}).items()}
        mass = _range(lhs["mass"], "latin_hypercube.mass", where) if lhs.get("mass") else None
        variants += latin_hypercube(n, factors, mass, k, int(lhs.get("seed", 0)))
    if not variants:
        raise InputError("no variants: give [[variant]] entries or a [latin_hypercube]", file=where)
    groups = data.get("groups") or list(substitute.meta.get("design_groups") or substitute.groups)
    de_data = dict(data.get("de") or {})
    _unknown(de_data, set(DE_KEYS), where, "de")
    de = DEOptions(**{DE_KEYS[k]: v for k, v in de_data.items()})
    try:
        de.check()
    except ValueError as e:
        raise InputError(str(e), file=where, key="de") from None
    opts = dict(data.get("options") or {})
    _unknown(opts, set(OPTION_KEYS), where, "options")
    options = Options(**({"tol_fun": FINE_TOL_FUN} | {OPTION_KEYS[k]: v for k, v in opts.items()}))
    try:
        cal = Calibration(substitute, reference, data.get("scenario"), variants, list(groups), data.get("bounds"),
                          data.get("accelerometers"), data.get("objective", "hybrid"), data.get("velocity", False),
                          str(data.get("single", variants[0].name)),
                          source={"spec": where, "substitute path": base / data["substitute"]},
                          fd_step=float(data.get("fd_step", 1e-3)))
    except InputError as e:
        raise InputError(str(e), file=where) from None
    run = {k: data[k] for k in ("workers", "scheduler") if data.get(k) is not None}
    run["out"] = base / data["out"] if data.get("out") else None
    return cal, de, options, run
