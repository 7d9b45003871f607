"""The one place where the keys of identification and calibration specs are checked.

A spec section is a :class:`Table`: each key's check takes the value and returns it (made
plain: a float, an int, a list) or raises :class:`Bad` saying what is wrong and what is
allowed. :func:`validate` runs a section before anything is loaded or simulated and turns
the first mistake into an :class:`~hingebody.errors.InputError` naming the file (or the
flag) and the key, e.g. ``spec.toml: options.MaxIter: 1.5 is not an integer; allowed: an
integer >= 1``. Flags go through the same checks as the spec keys they set.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any
from pathlib import Path

from ..errors import InputError
from ..files import leaves_folder
from .checks import Bad, Check, _show, integer, number
from .optimisers import strategies
from .optimisers.global_method import SearchOptions
from .optimisers.sqp import METHODS, OPTION_NAMES, RULES
from ..laws import VARIABLES as VARIABLE_KINDS

_TABLE2 = {field_: name for name, (field_, _) in RULES.items()}  # an Options field's Table 2 name


def length(v: object) -> float:
    """A positive length [m]: ``0.05`` or ``"50 mm"``."""
    from ..units import quantity
    try:
        f = quantity(v, "length")
    except ValueError as e:
        raise Bad(f"{e}; allowed: a length such as \"50 mm\"") from None
    if not (math.isfinite(f) and f > 0):
        raise Bad(f"{_show(v)} is out of range; allowed: a length > 0 such as \"50 mm\"")
    return f


def speed(v: object) -> str:
    """A test's impact speed with its unit, ``"50 km/h"`` (checked, kept as written: read with
    :func:`hingebody.units.quantity`)."""
    from ..units import quantity
    try:
        f = quantity(v, "speed", unit_required=True)
    except ValueError as e:
        raise Bad(f"{e}; allowed: a speed such as \"50 km/h\"") from None
    if not (math.isfinite(f) and 0 < f <= 50):
        raise Bad(f"{_show(v)} is out of range; allowed: 0 < speed <= 180 km/h")
    return str(v)


def renamed(new: str) -> Check:
    """A key that is now called ``new``: refused, naming it."""
    def check(v: object) -> None:
        raise Bad(f"is now called {new!r} (the SQP's subproblem solver: slsqp or trust-constr; local or global is "
                  "[search] global / --global); allowed: " + new)
    return check


def flag(v: object) -> bool:
    """A boolean, ``true`` or ``false`` (no 0, 1 or strings)."""
    if not isinstance(v, bool):
        raise Bad(f"{_show(v)} is not true or false; allowed: true, false")
    return v


def text(v: object) -> str:
    """A non-empty string (a path, a scenario, a channel)."""
    if isinstance(v, Path):
        v = str(v)
    if not isinstance(v, str) or not v.strip():
        raise Bad(f"{_show(v)} is not a non-empty string; allowed: a name or path in quotes")
    return v


def name(v: object) -> str:
    """A group, accelerometer or hinge name: non-empty, no ':' (channel names use it)."""
    if not isinstance(v, str) or not v.strip() or ":" in v:
        raise Bad(f"{_show(v)} is not a name; allowed: a non-empty name without ':'")
    return v.strip()


def file_name(v: object) -> str:
    """A :func:`name` that also names a folder or file (a variant's, a case's): no path separator,
    not ``.`` or ``..``, no control character, so that it cannot leave the folder it is written in."""
    n = name(v)
    if leaves_folder(n):
        raise Bad(f"{_show(v)} is not a name; allowed: a non-empty name without ':', '/', '\\', control "
                  "characters, and not '.' or '..' (it names a folder)")
    return n


def choice(*options: object) -> Check:
    """A check accepting exactly one of ``options`` (same type and value: ``1`` is not ``1.0`` nor ``True``)."""
    allowed = ", ".join(map(_show, options))

    def check(v: object) -> object:
        if not any(type(v) is type(o) and v == o for o in options):
            raise Bad(f"{_show(v)} is not allowed; allowed: {allowed}")
        return v
    return check


def address(v: object) -> str:
    """A Dask scheduler address: [tcp|tls|ws|wss|ucx|inproc://]host:port."""
    if not isinstance(v, str) or not re.fullmatch(r"((tcp|tls|ws|wss|ucx|inproc)://)?[\w.\-\[\]]+:\d{1,5}", v.strip()):
        raise Bad(f"{_show(v)} is not a scheduler address; allowed: HOST:PORT or tcp://HOST:PORT such as "
                  "tcp://127.0.0.1:8786")
    return v.strip()


def either(*checks: Check) -> Check:
    """The first check that accepts the value; else every check's 'allowed'."""
    def check(v: object) -> object:
        errors = []
        for c in checks:
            try:
                return c(v)
            except Bad as e:
                if e.path:
                    raise
                errors.append(e.message.partition("; allowed: ")[2])
        raise Bad(f"{_show(v)} is not allowed; allowed: {' or '.join(errors)}")
    return check


def listof(item: Check, what: str, *, least: int = 1, most: int = 100_000, unique: bool = False) -> Check:
    """A list of ``least`` to ``most`` entries (``what``, e.g. "[NAME, ...]")."""
    def check(v: object) -> list:
        if not isinstance(v, (list, tuple)) or not least <= len(v) <= most:
            raise Bad(f"{_show(v)} is not a list of {least} to {most} entries; allowed: {what}")
        out = [_at(item, x, f"[{i}]") for i, x in enumerate(v)]
        if unique and len(set(map(str, out))) != len(out):
            raise Bad(f"{_show(v)} names an entry twice; allowed: each once")
        return out
    return check


def mapping(value: Check, what: str, key: Check = name, *, least: int = 0) -> Check:
    """A table {key: value} (``what``, e.g. "{GROUP = factor, ...}"); keys are names unless ``key`` says otherwise."""
    def check(v: object) -> dict:
        if not isinstance(v, Mapping) or len(v) < least:
            raise Bad(f"{_show(v)} is not a table{' of at least one entry' if least else ''}; allowed: {what}")
        out = {}
        for k, x in v.items():
            out[_at(key, k, str(k))] = _at(value, x, str(k))
        return out
    return check


def pair(item: Check) -> Check:
    """``[low, high]`` with low < high."""
    def check(v: object) -> list:
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise Bad(f"{_show(v)} is not [low, high]; allowed: two numbers, low < high")
        lo, hi = _at(item, v[0], "[0]"), _at(item, v[1], "[1]")
        if not lo < hi:
            raise Bad(f"{_show(v)}: low is not below high; allowed: low < high")
        return [lo, hi]
    return check


def limits(item: Check) -> Check:
    """``[lower, upper]``, either "" (none), not both, lower < upper."""
    def check(v: object) -> list:
        if not isinstance(v, (list, tuple)) or len(v) != 2 or v[0] == v[1] == "":
            raise Bad(f"{_show(v)} is not [lower, upper]; allowed: two numbers, either may be \"\" for none")
        lo, hi = (None if b == "" else _at(item, b, f"[{i}]") for i, b in enumerate(v))
        if lo is not None and hi is not None and not lo < hi:
            raise Bad(f"{_show(v)}: lower is not below upper; allowed: lower < upper")
        return [lo, hi]
    return check


def _at(check: Check, v: object, key: str) -> Any:
    try:
        return check(v)
    except Bad as e:
        raise Bad(e.message, (key, *e.path)) from None


class Table:
    """A spec section: its keys' checks and the required keys."""

    def __init__(self, keys: dict[str, Check], required: tuple[str, ...] = ()) -> None:
        self.keys, self.required = keys, required

    def __call__(self, v: object) -> dict:
        if not isinstance(v, Mapping):
            raise Bad(f"{_show(v)} is not a table; allowed: a table with keys {', '.join(self.keys)}")
        for k in self.required:
            if k not in v:
                raise Bad("required, but missing", (k,))
        unknown = [k for k in v if k not in self.keys]
        if unknown:
            raise Bad(f"unknown key; allowed: {', '.join(self.keys)}", (str(unknown[0]),))
        return {k: _at(self.keys[k], x, k) for k, x in v.items()}


def checked(value: object, check: Check, key: str) -> Any:
    """One value checked (None passes); InputError naming ``key``."""
    return None if value is None else validate({key: value}, Table({key: check}))[key]


def validate(data: dict, table: Table | Check, *, file: str | None = None, section: str | None = None,
             flags: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``data`` checked against ``table``; InputError naming ``file`` and the key (``section.key``;
    or the flag ``flags`` maps the key to) on the first mistake. Keys starting with '_' pass."""
    inner = {k: v for k, v in data.items() if not str(k).startswith("_")}
    try:
        checked = table(inner)
    except Bad as e:
        head, *rest = e.path or ("",)
        dotted = ".".join(p for p in (section, head) if p) + "".join(p if p.startswith("[") else f".{p}" for p in rest)
        raise InputError(e.message, file=file, key=flags.get(head, dotted) if flags else dotted or None) from None
    return checked | {k: v for k, v in data.items() if str(k).startswith("_")}


# ---------------------------------------------------------------- the sections
FACTOR = number(0, 1e3, above=True)  # a group scale factor
POSITIVE = number(0, above=True)
NONNEGATIVE = number(0)
DESIGN = either(FACTOR, listof(number(), "[value, ...] in variable order"),
                mapping(number(), "{VARIABLE = value, ...}", least=1))  # an onset may be negative
BOUNDS = either(pair(FACTOR), mapping(pair(number()), "{VARIABLE = [low, high], ...}", least=1))
KINDS = listof(choice(*VARIABLE_KINDS), "[KIND, ...]", unique=True, least=1)
PER_GROUP = mapping(KINDS, "{GROUP = [KIND, ...], ...}", least=1)


def VARIABLES(v: object) -> dict:  # noqa: N802 (a check, named as the other sections are)
    """Per group its kinds, or ``auto = true`` / ``auto = [KIND, ...]``: the measurement chooses
    (:mod:`.selection`) among every group's kinds (or those named)."""
    if isinstance(v, Mapping) and "auto" in v:
        if len(v) > 1:
            raise Bad("auto chooses every group's kinds; allowed: auto alone, or kinds per group", ("auto",))
        auto = v["auto"]
        if auto is True:
            return {"auto": list(VARIABLE_KINDS)}
        if auto is False:
            raise Bad("false is not allowed; allowed: true or [KIND, ...] (or no auto key)", ("auto",))
        return {"auto": _at(KINDS, auto, "auto")}
    return PER_GROUP(v)
CFC_CLASSES = (10, 20, 30, 60)  # the classes the objective's accelerations may be filtered at


def FILTER(v: object) -> int:  # noqa: N802 (a check, named as the other sections are)
    """The objective's class, ``"CFC20"`` as a spec or flag writes it, parsed once into 20 (a class
    already parsed passes as it is)."""
    names = {f"CFC{c}": c for c in CFC_CLASSES}
    if isinstance(v, int) and not isinstance(v, bool) and v in CFC_CLASSES:
        return v
    if not isinstance(v, str) or v not in names:
        raise Bad(f"{_show(v)} is not allowed; allowed: {', '.join(map(repr, names))}")
    return names[v]
FD_STEPS = mapping(number(1e-6, 0.5, below=True), "{KIND = relative step, ...}", choice(*VARIABLE_KINDS), least=1)
FD_STEP = number(1e-6, 0.5, below=True)  # relative forward-difference step
WORKERS = integer(1, 1024)
SEED = integer(0, 2 ** 32 - 1)
NAMES = listof(name, "[NAME, ...]", unique=True)
CHANNELS = mapping(text, '{ACCELEROMETER = "CHANNEL", ...}', least=1)
BOUND = either(choice("raw"), POSITIVE)  # an upper bound of an error (0 leaves no car): a number or the raw model's
LIMIT = either(choice("raw"), number())  # a constraint's bound in the API (a Constraint)
VELOCITY = either(choice(False, "raw"), POSITIVE, mapping(BOUND, '{ACCELEROMETER = bound, ...}', least=1))
LIMITS = mapping(limits(NONNEGATIVE), "{ACCELEROMETER = [lower, upper], ...}", least=1)

OPTIONS = Table({name: RULES[_TABLE2[field_]][1]  # Table 2's names and scipy's, as Options checks them
                 for name, field_ in OPTION_NAMES.items() if name != "method"})
CONSTRAINTS = Table({"velocity": VELOCITY, "displacement": mapping(BOUND, "{ACCELEROMETER = bound, ...}", least=1),
                     "peak_acceleration": LIMITS, "dynamic_crush": LIMITS})
OBJECTIVE_KINDS = ("l1-acceleration", "normalised", "hybrid")  # Eq. 3.1 of seed 001, Eq. 26 and 28 of seed 000
OBJECTIVE = either(choice(*OBJECTIVE_KINDS), Table({
    "kind": choice(*OBJECTIVE_KINDS), "beta": number(0, 1),
    "omega": mapping(NONNEGATIVE, "{QUANTITY = weight, ...}", choice("acceleration", "velocity", "displacement")),
    "peak": name, "intrusion": mapping(name, '{POINT = "HINGE", ...}'),
    "gamma": mapping(NONNEGATIVE, "{peak = weight, POINT = weight, ...}"), "intrusion_floor": length,
    "reference": mapping(number(), '{"MEASURE: NAME" = value, ...}', text)}))
def registered(v: object) -> str:
    """A strategy's name, among those registered when the spec is read (:mod:`.optimisers.strategies`)."""
    if not isinstance(v, str) or v not in strategies.names():
        raise Bad(f"{_show(v)} is not a registered strategy; allowed: {', '.join(map(repr, strategies.names()))}")
    return v


def _typed(default: object, meta: Mapping) -> Check:
    """A setting's check by its default's type and its field's ``range`` metadata (the options'
    own check() judges the rest)."""
    lo, hi = meta.get("range", (-math.inf, math.inf))
    if isinstance(default, bool):
        return flag
    if isinstance(default, int):
        return integer(int(max(lo, -2 ** 31)), int(min(hi, 2 ** 31 - 1)))
    if isinstance(default, str):
        return text
    return number(lo, hi, above=bool(meta.get("above")))  # a float, or None for "computed" (a penalty)


def strategy_settings(chosen: str, values: Mapping, *, where: tuple[str, ...] = (), also: tuple[str, ...] = ()) -> dict:
    """Strategy ``chosen``'s settings {spec name: value}: each a key of its options (``also``: the
    table's other keys, named in the message) of its default's type, then its options' check()."""
    defaults = strategies.fields(chosen)
    out = {}
    for k, x in values.items():
        if k not in defaults:
            allowed = ", ".join([*also, *defaults]) or "none"
            raise Bad(f"unknown key (strategy {chosen!r} takes {', '.join(defaults) or 'no settings'}); allowed: "
                      f"{allowed}", (*where, str(k)))
        try:
            out[k] = _at(_typed(*defaults[k]), x, k)
        except Bad as e:
            raise Bad(e.message, (*where, *e.path)) from None
    try:
        strategies.options_from(chosen, out)
    except (ValueError, TypeError) as e:
        first = str(e).split(" ")[0]
        path = (*where, first) if first in out else where
        raise Bad(f"{e}; allowed: the range strategy {chosen!r} takes", path) from None
    return out


SEARCH_OWN = {"global": flag, "strategy": registered, "polish": integer(1, 1000),
              "distance": number(0, 1, above=True, below=True), "MaxFunEvals": integer(1), "seed": SEED,
              "rounds": integer(1, 10), "refine": POSITIVE, "coarse": integer(1, 16), "patience": integer(0, 1000),
              "box": number(0, 1, above=True)}


def SEARCH(v: object) -> dict:  # noqa: N802 (a check, named as the other sections are)
    """The global method's keys (``SEARCH_OWN``), and the chosen strategy's settings as further keys."""
    if not isinstance(v, Mapping):
        raise Bad(f"{_show(v)} is not a table; allowed: a table with keys {', '.join(SEARCH_OWN)}")
    own = Table(SEARCH_OWN)({k: x for k, x in v.items() if k in SEARCH_OWN})
    chosen = own.get("strategy", SearchOptions().name)
    return own | strategy_settings(chosen, {k: x for k, x in v.items() if k not in SEARCH_OWN},
                                   also=tuple(SEARCH_OWN))


SELECT = Table({"budget": integer(2), "gain": number(0, 1, above=True, below=True),
                "distinct": number(0, 1, above=True, below=True), "probe": number(0, 0.5, above=True),
                "MaxFunEvals": integer(1)})
SPLIT = mapping(NAMES, "{NEW_GROUP = [HINGE, ...], ...}", least=1)
WEIGHTS = mapping(number(0, 1e6), "{ACCELEROMETER = weight, ...}", least=1)
PROBLEM = Table({"groups": NAMES, "splits": SPLIT, "mapping": CHANNELS, "accelerometers": NAMES, "weights": WEIGHTS,
                 "bounds": BOUNDS, "velocity": VELOCITY, "design": mapping(FACTOR, "{GROUP = factor, ...}"),
                 "variables": PER_GROUP, "fd_steps": FD_STEPS, "filter": FILTER})
CASE = Table({"name": file_name, "scenario": text, "reference": text, "map": CHANNELS, "accelerometers": NAMES,
              "weights": WEIGHTS, "constraints": CONSTRAINTS, "weight": POSITIVE, "mass": number(1, 1e6),
              "mass_on": NAMES, "speed": speed}, required=("name", "reference"))
IDENTIFY = Table({
    "vehicle": text, "reference": text, "scenario": text, "groups": NAMES, "accelerometers": NAMES, "x0": DESIGN,
    "designs": listof(DESIGN, "[x0-like design, ...]", least=0), "starts": integer(0, 10_000), "seed": SEED,
    "subproblem": choice(*METHODS), "method": renamed("subproblem"), "workers": WORKERS, "scheduler": address,
    "fd_step": either(FD_STEP, text), "bounds": BOUNDS, "out": text,
    "split": SPLIT, "map": CHANNELS, "weights": WEIGHTS, "constraints": CONSTRAINTS,
    "options": OPTIONS, "objective": OBJECTIVE, "search": SEARCH, "variables": VARIABLES, "fd_steps": FD_STEPS,
    "filter": FILTER, "case": listof(CASE, "[[case]] tables", least=1), "select": SELECT})

VARIANT = Table({"name": file_name, "set": choice("calibration", "validation"),
                 "factors": mapping(FACTOR, "{GROUP = factor, ...}"), "mass": number(1, 1e6), "reference": text,
                 "scenario": text, "map": CHANNELS}, required=("name",))
LATIN_HYPERCUBE = Table({"n": integer(1, 10_000), "calibration": integer(0, 10_000), "seed": SEED,
                         "factors": mapping(pair(FACTOR), "{GROUP = [low, high], ...}"),
                         "mass": pair(number(1, 1e6)),
                         "scenarios": listof(text, "[SCENARIO, ...]", unique=True, least=1)})
CALIBRATE_KEYS = Table({
    "substitute": text, "reference_vehicle": text, "scenario": text, "groups": NAMES, "bounds": BOUNDS,
    "accelerometers": NAMES, "objective": OBJECTIVE, "velocity": VELOCITY, "single": text, "fd_step": FD_STEP,
    "workers": WORKERS, "scheduler": address, "out": text, "variant": listof(VARIANT, "[[variant]] tables", least=0),
    "latin_hypercube": LATIN_HYPERCUBE, "strategy": registered, "polish": flag, "options": OPTIONS,
    "reference_intrusion": mapping(name, '{POINT = "HINGE", ...}', least=1)}, required=("substitute",))
CALIBRATION_STRATEGY = "de"  # seed 000 §4.6's


def CALIBRATE(v: object) -> dict:  # noqa: N802
    """A calibration spec: its keys, and the chosen strategy's settings in the table named after it
    (``[de]``), returned under ``strategy_options``."""
    if not isinstance(v, Mapping):
        raise Bad(f"{_show(v)} is not a table; allowed: a calibration spec")
    tables = [k for k in v if k in strategies.names()]
    out = CALIBRATE_KEYS({k: x for k, x in v.items() if k not in tables})
    chosen = out.get("strategy", CALIBRATION_STRATEGY)
    for k in tables:
        if k != chosen:
            raise Bad(f"the settings of strategy {k!r}, but strategy is {chosen!r}; allowed: a [{chosen}] table", (k,))
        if isinstance(v[k], Mapping) and "polish" in v[k]:
            raise Bad("is now the top-level key polish (the SQP after any strategy); allowed: polish = true or "
                      "false at the top", (k, "polish"))
        if not isinstance(v[k], Mapping):
            raise Bad(f"{_show(v[k])} is not a table; allowed: [{k}] with its settings", (k,))
    out["strategy_options"] = strategy_settings(chosen, v.get(chosen, {}), where=(chosen,))
    return out
