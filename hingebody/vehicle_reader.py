"""Read a vehicle: a TOML file (or a folder holding ``vehicle.toml``) plus CSV tables.

Every mistake raises :class:`~hingebody.errors.InputError` naming file, row or
key, what is wrong and what is allowed. The file format is documented in
``docs/vehicles.md``.
"""

from __future__ import annotations

import csv
import math
import tomllib
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import shapes
from .errors import InputError, InputWarning, expect
from .files import leaves_folder
from .barriers import TYPE_KEYS, TYPES, Barrier, barrier_of, place
from .laws import NEGATIVE_MODES, Curve, HingeLaw
from .units import quantity, split_header, unit_factor
from .vehicle import (
    GUIDES,
    JOINT_KINDS,
    RANGES,
    Accelerometer,
    Body,
    Contact,
    Joint,
    Scenario,
    ScenarioError,
    Vehicle,
)

TEST_MASS_TOLERANCE = 0.01  # a vehicle further than this from its meta.test_mass is warned about
TOP_KEYS = {"vehicle", "scenario", "body", "curve", "hinge", "contact", "accelerometer"}
VEHICLE_KEYS = {"name", "description", "hinges", "contacts", "meta"}
BODY_KEYS = {"name", "mass", "cog", "inertia", "density", "shape", "shapes", "guide"}
SCENARIO_KEYS = {"speed", "duration", "sample_rate", "gravity", "gap", "cells", "cell_size",
                 "cell_origin", "step", "barrier"}
# a barrier key's dimension ("text": a word of its own list, "path": the other vehicle)
BARRIER_DIMS = {"type": "text", "angle": "angle", "overlap": "ratio", "side": "text", "y": "length",
                "friction": "ratio", "mass": "mass", "speed": "speed", "vehicle": "path", "edge_radius": "length",
                "diameter": "length", "face": "text", "height": "length", "clearance": "length"}
LAW_FIELDS = {"curve", "curve_neg", "curve2", "unloading_stiffness", "densification",
              "densification_stiffness", "break_force", "break_deformation", "clearance",
              "damping_ratio", "damping", "structural_damping", "rebound_stiffness", "onset"}
HINGE_FIELDS = {"name", "group", "kind", "parent", "child", "x", "y", "z", "ax", "ay", "az",
                "upx", "upy", "upz"} | LAW_FIELDS
CONTACT_FIELDS = {"name", "body", "x", "y", "z", "radius", "group", "width", "height"} | \
    (LAW_FIELDS - {"curve_neg", "curve2"})
ACCEL_FIELDS = {"name", "body", "x", "y", "z"}

# dimension of each law field, for translational and rotational DOFs
_LAW_DIMS = {
    "unloading_stiffness": ("stiffness", "rotational stiffness"),
    "rebound_stiffness": ("stiffness", "rotational stiffness"),
    "densification": ("length", "angle"),
    "densification_stiffness": ("stiffness", "rotational stiffness"),
    "break_force": ("force", "moment"),
    "break_deformation": ("length", "angle"),
    "clearance": ("length", "angle"),
    "damping": ("damping", "rotational damping"),
    "damping_ratio": ("ratio", "ratio"),
    "structural_damping": ("ratio", "ratio"),
}
_LAW_KEYS = (*_LAW_DIMS, "curve_neg", "onset")
_CURVE_X = {"deformation": "length", "crush": "length", "displacement": "length",
            "rotation": "angle", "angle": "angle"}
_CURVE_Y = {"force": "force", "moment": "moment"}


@dataclass
class _Where:
    file: str
    row: int | None = None

    def error(self, key: str | None, message: str) -> InputError:
        return InputError(message, file=self.file, row=self.row, key=key)


def _known(where: _Where, data: dict, allowed: set[str], what: str) -> None:
    for key in data:
        if key not in allowed:
            raise where.error(key, f"unknown key in {what}; allowed: {', '.join(sorted(allowed))}")


def _num(where: _Where, key: str, value: object, dim: str, *, positive: bool = False,
         nonneg: bool = False, unit_required: bool = False) -> float:
    try:
        v = quantity(value, dim, unit_required=unit_required)
    except ValueError as e:
        raise where.error(key, str(e)) from None
    if not math.isfinite(v):
        raise where.error(key, f"{value!r} is not a finite number")
    if positive and v <= 0:
        raise where.error(key, f"must be positive, got {value!r}")
    if nonneg and v < 0:
        raise where.error(key, f"must not be negative, got {value!r}")
    return v


def _vec(where: _Where, key: str, value: object, dim: str = "length", n: int = 3) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise where.error(key, f"expected a list of {n} numbers, got {value!r}")
    v = np.array([_num(where, f"{key}[{i}]", v, dim) for i, v in enumerate(value)])
    if dim == "length":
        _coordinates(where, key, v)
    return v


def _coordinates(where: _Where, key: str, v) -> None:
    """Lengths and positions within ±100 m: beyond, a unit mistake (and rounding ruins the solve)."""
    lo, hi, allowed = RANGES["coordinate"]
    for c in v:
        if not lo <= c <= hi:
            raise where.error(key, f"{c:g} m is out of range; allowed: {allowed}")


def _name(where: _Where, key: str, value: object) -> str:
    if not isinstance(value, str) or not value.strip():
        raise where.error(key, f"expected a non-empty name, got {value!r}")
    bad = sorted(set(value) & set(':[]"\n\r\t'))
    if bad:
        raise where.error(key, f"name {value.strip()!r} holds {' '.join(map(repr, bad))}, which channel names use "
                               "(name: quantity [unit]); allowed: letters, digits, spaces, _ - . and the like")
    if leaves_folder(value):
        raise where.error(key, f"name {value.strip()!r} would name a file outside its folder (curves and groups "
                               "name the identified car's curve files); allowed: letters, digits, spaces, _ - . "
                               "and the like, without '/' or '\\', and not '.' or '..'")
    return value.strip()


# ---------------------------------------------------------------- CSV tables
Row = tuple[int, dict[str, str], dict[str, str | None]]


def read_table(path: Path, allowed: set[str]) -> list[Row]:
    """Rows of a CSV as ``(row number, {column: cell}, {column: header unit})``; blank cells dropped."""
    return list(iter_table(path, allowed))


def iter_table(path: Path, allowed: set[str]) -> Iterator[Row]:
    """:func:`read_table`'s rows one at a time, so that the first bad row of a big table is reported
    before the rest is parsed; the check for a cut-off end runs before the last row is handed out."""
    where = _Where(str(path))
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            text = fh.read()
    except OSError as e:
        raise where.error(None, f"cannot read table: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise where.error(None, f"not a UTF-8 text file (byte {e.start}); save it as UTF-8") from None
    if "\x00" in text:
        raise where.error(None, "not a text table (it holds NUL bytes)")
    records: list[tuple[int, list[str]]] = []  # (line number in the file, cells)
    reader = csv.reader(text.splitlines(keepends=True))
    names: list[str] = []
    units: dict[str, str | None] = {}
    last, held = 0, None
    try:
        for cells in reader:
            first, last = last + 1, reader.line_num  # the header is on line 1 unless comments precede it
            if not any(c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
                continue
            records.append((first, cells))
            if len(records) == 1:
                names, units = _header(path, cells, first, allowed)
            elif len(cells) > len(names):
                raise InputError(f"{len(cells)} cells but the header has {len(names)} columns", file=str(path),
                                 row=first)
            else:
                if held:
                    yield held
                held = first, {n: v for n, c in zip(names, cells) if (v := c.strip())}, units
    except csv.Error as e:
        raise InputError(f"not a readable CSV table: {e}", file=str(path), row=last + 1) from None
    if not records:
        raise where.error(None, "empty table: expected a header row")
    _warn_if_cut(path, text, records)
    if held:
        yield held


def _header(path: Path, header: list[str], row: int, allowed: set[str]) -> tuple[list[str], dict[str, str | None]]:
    """Column names and units of a table's header row."""
    where = _Where(str(path))
    if len(header) == 1 and any(sep in header[0] for sep in ";\t"):
        raise InputError(f"the header {header[0]!r} is one column: fields separated by ';' or tabs; allowed: "
                         "comma-separated values with '.' as the decimal point", file=str(path), row=row)
    cols = [split_header(h) for h in header]
    names = [c[0] for c in cols]
    for name in names:
        if name not in allowed:
            raise where.error(name, f"unknown column; allowed: {', '.join(sorted(allowed))}")
    if len(set(names)) != len(names):
        raise where.error(None, "a column name appears twice in the header")
    return names, dict(cols)


def _warn_if_cut(path: Path, text: str, records: list[tuple[int, list[str]]]) -> None:
    """Refuse a table cut mid-row (it ends without a newline in a row shorter than all the others, or
    than the header); warn when it looks cut off otherwise: its last row is shorter than all the
    others, or the file ends without a newline in a value shorter than any other in its column."""
    header, body = records[0][1], records[1:]
    if not body:
        return
    row, last = body[-1]
    unended = not text.endswith(("\n", "\r"))
    width = min((len(c) for _, c in body[:-1]), default=len(header) if unended else 0)
    msg = None
    if len(last) < width and unended:  # a short last row and no newline: the file was cut mid-row
        raise InputError(f"the file ends without a newline in a row of {len(last)} cells where "
                         f"{'every other row has' if len(body) > 1 else 'the header has'} at least {width}: it was "
                         "cut off mid-row; allowed: complete rows (restore the file)", file=str(path), row=row)
    if len(last) < width:
        msg = (f"last row has {len(last)} cells, every other row at least {width}: was the file cut off?"
               if len(body) > 1 else f"last row has {len(last)} cells, the header {len(header)}, and the file "
               "ends without a newline: was the file cut off?")
    elif unended:
        col = len(last) - 1
        others = [len(c[col].strip()) for _, c in body[:-1] if len(c) > col and c[col].strip()]
        if others and 0 < len(last[col].strip()) < min(others):
            msg = (f"the file ends without a newline in '{last[col].strip()}', shorter than every other value in "
                   "its column: was the file cut off mid-number?")
    if msg:
        warnings.warn(str(InputError(msg, file=str(path), row=row)), InputWarning, stacklevel=3)


def _cell(where: _Where, row: dict, units: dict, key: str, dim: str, *, positive: bool = False,
          nonneg: bool = False) -> float:
    value: object = row[key]
    unit = units.get(key)
    try:
        factor = unit_factor(unit, dim) if unit else 1.0
    except ValueError as e:
        raise where.error(key, f"column unit does not fit this row: {e}") from None
    try:
        number = float(value)  # type: ignore[arg-type]
    except ValueError:  # the cell carries its own unit
        return _num(where, key, value, dim, positive=positive, nonneg=nonneg)
    v = number * factor
    if math.isfinite(v) and (v > 0 if positive else v >= 0 if nonneg else True):
        return v
    _num(where, key, number, dim, positive=positive, nonneg=nonneg)  # says what is wrong, if it is the number
    raise where.error(key, f"{value} {unit} is out of range")


# ---------------------------------------------------------------- curves
def _read_curve_file(path: Path, name: str) -> tuple[Curve, str]:
    where = _Where(str(path))
    rows = read_table(path, set(_CURVE_X) | set(_CURVE_Y))
    if not rows:
        raise where.error(None, "curve table has no points")
    xcol = next((c for c in _CURVE_X if c in rows[0][2]), None)
    ycol = next((c for c in _CURVE_Y if c in rows[0][2]), None)
    if xcol is None or ycol is None:
        raise where.error(None, "a curve table needs a deformation (or rotation) column and a "
                                "force (or moment) column")
    xdim, ydim = _CURVE_X[xcol], _CURVE_Y[ycol]
    xs, fs = [], []
    for i, row, units in rows:
        w = _Where(str(path), i)
        for col in (xcol, ycol):
            if col not in row:
                raise w.error(col, "empty cell")
        xs.append(_cell(w, row, units, xcol, xdim))
        fs.append(_cell(w, row, units, ycol, ydim))
    unit = rows[0][2].get(xcol) or ("rad" if xdim == "angle" else "m")
    return _checked_curve(where, name, xs, fs, unit=unit), "rotational" if xdim == "angle" else "translational"


def _checked_curve(where: _Where, name: str, xs: list[float], fs: list[float], key: str | None = None, *,
                   unit: str = "") -> Curve:
    """The curve ``name`` (its deformation given in ``unit``); errors name ``key`` (default: the curve name)."""
    x, f = np.asarray(xs, dtype=float), np.asarray(fs, dtype=float)
    key = key or name
    if len(x) < 1:
        raise where.error(key, "curve has no points")
    if x[0] != 0:
        raise where.error(key, f"curve must start at deformation 0, starts at {x[0]:g}")
    bad = np.flatnonzero(np.diff(x) <= 0)
    if bad.size:
        raise where.error(key, f"non-monotonic abscissa: point {bad[0] + 2} ({x[bad[0] + 1]:g}) does not "
                                f"exceed point {bad[0] + 1} ({x[bad[0]]:g}); deformations must increase")
    if np.any(f < 0):
        raise where.error(key, "negative force in a loading curve; give magnitudes, "
                                "the negative direction has its own curve (curve_neg)")
    if f.max(initial=0.0) > RANGES["force"][1]:
        raise where.error(key, f"force {f.max():g} is out of range; allowed: {RANGES['force'][2]}")
    return Curve(name, x, f, unit)


def _curves(where: _Where, data: dict, base: Path) -> dict[str, tuple[Curve, str]]:
    """The ``[curve.NAME]`` tables, each read from its file or its points, with its kind."""
    curves = {}
    for name, spec in data.items():
        w = _Where(where.file)
        key = f"curve.{name}"
        _name(w, key, name)  # it names the identified car's curve file
        if not isinstance(spec, dict):
            raise w.error(key, "expected a table with 'file' or 'points'")
        _known(w, spec, {"file", "points", "units"}, key)
        if "file" in spec and ("points" in spec or "units" in spec):
            raise w.error(key, "give 'file' or 'points' (with 'units'), not both")
        if "file" in spec:
            path = base / str(spec["file"])
            if not path.is_file():
                raise w.error(f"{key}.file", f"no such file: {path}")
            curves[name] = _read_curve_file(path, name)
        else:
            curves[name] = _points_curve(w, key, name, spec)
    return curves


def _points_curve(w: _Where, key: str, name: str, spec: dict) -> tuple[Curve, str]:
    """A curve given by its ``points`` in its ``units`` (default m and N), with its kind."""
    pts, units = spec.get("points"), spec.get("units", ["m", "N"])
    if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) == 2 for p in pts):
        raise w.error(f"{key}.points", "expected a list of [deformation, force] pairs")
    if not (isinstance(units, list) and len(units) == 2 and all(isinstance(u, str) for u in units)):
        raise w.error(f"{key}.units", "expected two unit names, e.g. ['mm', 'kN'] or ['deg', 'N*m']")
    xdim = "angle" if units[0] in ("rad", "deg") else "length"
    ydim = "moment" if xdim == "angle" else "force"
    try:
        fx, fy = unit_factor(units[0], xdim), unit_factor(units[1], ydim)
    except ValueError as e:
        raise w.error(f"{key}.units", str(e)) from None
    xs = [_num(w, f"{key}.points", p[0], xdim) * fx for p in pts]
    fs = [_num(w, f"{key}.points", p[1], ydim) * fy for p in pts]
    kind = "rotational" if xdim == "angle" else "translational"
    return _checked_curve(w, name, xs, fs, key, unit=units[0]), kind


# ---------------------------------------------------------------- hinge laws
def _law(where: _Where, row: dict, units: dict, curves: dict, rotational: bool, *, curve_key: str = "curve",
         default_negative: str, memo: dict | None = None) -> HingeLaw:
    """The hinge law of a row; rows that spell the same law share one (``memo``: a big table repeats a few)."""
    if memo is not None:
        spelt = (row.get(curve_key), rotational, default_negative, *((row.get(k), units.get(k)) for k in _LAW_KEYS))
        law = memo.get(spelt)
        if law is None:
            law = memo[spelt] = _law(where, row, units, curves, rotational, curve_key=curve_key,
                                   default_negative=default_negative)
        return law
    name, curve = _law_curve(where, row, curves, rotational, curve_key)
    vals = _law_values(where, row, units, rotational)
    _check_law_ranges(where, vals, rotational)
    k = _unloading_stiffness(where, vals, curve, name)
    negative = _negative_side(where, row, curves, rotational, default_negative, k)
    _check_law_pairs(where, vals, negative)
    dens = (vals["densification"], vals["densification_stiffness"]) if "densification" in vals else None
    return HingeLaw(curve=curve, unloading_stiffness=k, negative=negative, densification=dens,
                    break_force=vals.get("break_force") or None,
                    break_deformation=vals.get("break_deformation") or None,
                    clearance=vals.get("clearance", 0.0), onset=vals.get("onset", 0.0),
                    damping=vals.get("damping", 0.0),
                    damping_ratio=vals.get("damping_ratio", 0.0),
                    structural_damping=vals.get("structural_damping", 0.0),
                    rebound_stiffness=vals.get("rebound_stiffness"))


def _law_curve(where: _Where, row: dict, curves: dict, rotational: bool, curve_key: str) -> tuple[str, Curve]:
    """The name and curve of the row's ``curve_key``: a known curve of the DOF's kind."""
    nature = "rotational" if rotational else "translational"
    name = row.get(curve_key)
    if not name:
        raise where.error(curve_key, "missing hinge law for a free DOF: give a curve name "
                                     f"(known curves: {', '.join(sorted(curves)) or 'none'})")
    if name not in curves:
        raise where.error(curve_key, f"unknown curve '{name}'; known: {', '.join(sorted(curves)) or 'none'}")
    curve, curve_nature = curves[name]
    if curve_nature != nature:
        want = "moment–rotation" if rotational else "force–deformation"
        raise where.error(curve_key, f"curve '{name}' is {curve_nature} but this DOF needs a {want} curve")
    return name, curve


def _law_values(where: _Where, row: dict, units: dict, rotational: bool) -> dict[str, float]:
    """The law's numbers the row gives, in the DOF's dimensions; an onset within the clearance's dead space."""
    vals = {}
    for key, dims in _LAW_DIMS.items():
        if key in row:
            vals[key] = _cell(where, row, units, key, dims[rotational], nonneg=True)
    if "onset" in row:  # an identified car's shift of the positive side: more (or, on a clearance, less) dead space
        vals["onset"] = onset = _cell(where, row, units, "onset", "angle" if rotational else "length")
        _coordinates(where, "onset", [onset])
        if vals.get("clearance", 0.0) + onset < 0:
            raise where.error("onset", f"{onset:g} takes more dead space than the clearance "
                                       f"{vals.get('clearance', 0.0):g} leaves; allowed: onset >= -clearance")
    return vals


def _check_law_ranges(where: _Where, vals: dict[str, float], rotational: bool) -> None:
    """Stiffnesses, travels, break force and damping ratio within :data:`~hingebody.vehicle.RANGES`."""
    for key in ("unloading_stiffness", "densification_stiffness", "rebound_stiffness"):
        if vals.get(key, 0.0) > RANGES["stiffness"][1]:
            raise where.error(key, f"{vals[key]:g} is out of range; allowed: {RANGES['stiffness'][2]}")
    for key in ("clearance", "densification", "break_deformation"):
        if vals.get(key, 0.0) > RANGES["travel"][1]:
            raise where.error(key, f"{vals[key]:g} {'rad' if rotational else 'm'} is out of range; allowed: "
                                   f"{RANGES['travel'][2]}")
    if vals.get("break_force", 0.0) > RANGES["force"][1]:
        raise where.error("break_force", f"{vals['break_force']:g} is out of range; allowed: {RANGES['force'][2]}")
    lo, hi, allowed = RANGES["damping_ratio"]
    if not lo <= vals.get("damping_ratio", 0.0) <= hi:
        raise where.error("damping_ratio", f"{vals['damping_ratio']:g} is out of range; allowed: {allowed}")


def _unloading_stiffness(where: _Where, vals: dict[str, float], curve: Curve, name: str) -> float:
    """The unloading stiffness: given, positive and at least the steepest slope of the curve ``name``."""
    k = vals.get("unloading_stiffness")
    if k is None or k <= 0:
        raise where.error("unloading_stiffness", "required and positive for every hinge law")
    steepest = curve.steepest
    if k < steepest * (1 - 1e-9):
        raise where.error("unloading_stiffness", f"{k:g} is below the steepest slope of curve '{name}' "
                                                 f"({steepest:g}); it must be at least that")
    return k


def _negative_side(where: _Where, row: dict, curves: dict, rotational: bool, default_negative: str,
                   k: float) -> str | Curve:
    """The row's ``curve_neg``: a mode of :data:`~hingebody.laws.NEGATIVE_MODES` or a known curve of the DOF's kind
    no steeper than ``k``."""
    nature = "rotational" if rotational else "translational"
    negative: str | Curve = row.get("curve_neg", default_negative)
    if negative not in NEGATIVE_MODES:
        if negative not in curves:
            raise where.error("curve_neg", f"'{negative}' is neither {', '.join(NEGATIVE_MODES)} nor a known curve")
        neg_curve, neg_nature = curves[negative]
        if neg_nature != nature:
            raise where.error("curve_neg", f"curve '{negative}' is {neg_nature}, this DOF is {nature}")
        if k < neg_curve.steepest * (1 - 1e-9):
            raise where.error("unloading_stiffness", f"below the steepest slope of curve '{negative}'")
        negative = neg_curve
    return negative


def _check_law_pairs(where: _Where, vals: dict[str, float], negative: str | Curve) -> None:
    """Keys that go together: a rebound with a free or elastic negative side, densification with its stiffness,
    damping or its ratio but not both."""
    if "rebound_stiffness" in vals and (not vals["rebound_stiffness"] > 0 or negative not in ("free", "elastic")):
        raise where.error("rebound_stiffness", f"{vals['rebound_stiffness']:g} with a negative side "
                                               f"{getattr(negative, 'name', negative)!r}; allowed: a stiffness > 0, "
                                               "with curve_neg free or elastic (a rebound law yields on one side)")
    if ("densification" in vals) != ("densification_stiffness" in vals):
        raise where.error("densification", "give both densification and densification_stiffness")
    if "damping" in vals and "damping_ratio" in vals:
        raise where.error("damping", "give damping or damping_ratio, not both")


def _direction(v) -> tuple[float, float, float] | None:
    """Unit vector along ``v`` (overflow-safe), None for the zero vector."""
    x, y, z = v
    m = max(abs(x), abs(y), abs(z))
    if not m > 0:
        return None
    x, y, z = x / m, y / m, z / m
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n


def _frame(where: _Where, axis, up) -> np.ndarray:
    """Columns e1 (the axis), e2 (towards ``up``, default z, else y) and e3 = e1 × e2, in plain
    floats (a table of 100,000 hinges spends its time here otherwise)."""
    e1 = _direction(axis)
    if e1 is None:
        raise where.error("ax", "axis (ax, ay, az) must not be the zero vector")
    if up is not None:
        up = _direction(up)
        if up is None:
            raise where.error("upx", "up vector (upx, upy, upz) must not be the zero vector")
    x, y, z = e1
    r = up if up is not None else (0.0, 0.0, 1.0)
    if abs(r[0] * x + r[1] * y + r[2] * z) > 0.99:
        if up is not None:
            raise where.error("upx", "up vector (upx, upy, upz) must not be parallel to the axis")
        r = (0.0, 1.0, 0.0)
    d = r[0] * x + r[1] * y + r[2] * z
    a, b, c = r[0] - d * x, r[1] - d * y, r[2] - d * z
    n = math.sqrt(a * a + b * b + c * c)
    a, b, c = a / n, b / n, c / n
    return np.array([[x, a, y * c - z * b], [y, b, z * a - x * c], [z, c, x * b - y * a]])


def _point(where: _Where, row: dict, units: dict, keys=("x", "y", "z")) -> np.ndarray:
    for k in keys:
        if k not in row:
            raise where.error(k, "missing coordinate")
    p = [_cell(where, row, units, k, "length") for k in keys]
    for k, c in zip(keys, p):
        _coordinates(where, k, [c])
    return np.array(p)


def _joint(where: _Where, row: dict, units: dict, curves: dict, bodies: set[str], memo: dict) -> Joint:
    name = _name(where, "name", row.get("name"))
    kind = row.get("kind", "")
    if kind not in JOINT_KINDS:
        raise where.error("kind", f"unknown joint kind {kind!r}; allowed: {', '.join(JOINT_KINDS)}")
    group = _name(where, "group", row.get("group"))
    for key in ("parent", "child"):
        b = row.get(key)
        if b not in bodies:
            raise where.error(key, f"unknown body {b!r}; bodies: {', '.join(sorted(bodies))}")
    if row["parent"] == row["child"]:
        raise where.error("child", "parent and child are the same body")
    location = _point(where, row, units)
    axis = [_cell(where, row, units, k, "ratio") if k in row else 0.0 for k in ("ax", "ay", "az")]
    up = None
    if any(k in row for k in ("upx", "upy", "upz")):
        up = [_cell(where, row, units, k, "ratio") if k in row else 0.0 for k in ("upx", "upy", "upz")]
    frame = _frame(where, axis, up)
    if kind == "rigid":
        stray = sorted(set(row) & (LAW_FIELDS - {"curve_neg"}))
        if stray:
            raise where.error(stray[0], "a rigid joint has no free DOF and takes no hinge law")
        laws: tuple[HingeLaw, ...] = ()
    else:
        rotational = kind in ("revolute", "torsion", "universal")
        neg = "mirror" if rotational else "elastic"
        laws = (_law(where, row, units, curves, rotational, default_negative=neg, memo=memo),)
        if kind == "universal":
            second = dict(row, curve=row.get("curve2", row.get("curve")))
            laws += (_law(where, second, units, curves, rotational, default_negative=neg, memo=memo),)
        elif "curve2" in row:
            raise where.error("curve2", "only a universal joint has a second bending DOF")
    return Joint(name=name, group=group, kind=kind, parent=row["parent"], child=row["child"],
                 location=location, frame=frame, laws=laws, row=where.row)


# ---------------------------------------------------------------- bodies & scenarios
def _body(where: _Where, data: dict, base: Path) -> Body:
    """A ``[[body]]`` table: its shapes, mass, centre of gravity, inertia and guide."""
    _known(where, data, BODY_KEYS, "[[body]]")
    name = _name(where, "name", data.get("name"))
    w = _Where(where.file, where.row)
    key = f"body '{name}'"
    solids = _solids(w, key, data, base)
    mass, cog, inertia = _mass_properties(w, key, data, solids)
    lo, hi, allowed = RANGES["mass"]
    if not lo <= mass <= hi:
        raise w.error(f"{key}.mass", f"{mass:g} kg is out of range; allowed: {allowed}")
    guide = data.get("guide", "free")
    if guide not in GUIDES:
        raise w.error(f"{key}.guide", f"{guide!r} not allowed; allowed: {', '.join(GUIDES)}")
    return Body(name=name, mass=float(mass), cog=cog, inertia=inertia, guide=guide, shapes=solids)


def _solids(w: _Where, key: str, data: dict, base: Path) -> shapes.Shapes | None:
    """The body's ``shapes`` (or its one ``shape``), each checked; None without any."""
    specs = data.get("shapes", [data["shape"]] if "shape" in data else [])
    if not isinstance(specs, list):
        raise w.error(f"{key}.shapes", "expected a list of shape tables, e.g. [{type = 'box', size = [...]}]")
    solids = shapes.Shapes(tuple(_shape(w, f"{key}.shape[{i}]", spec, base) for i, spec in enumerate(specs)),
                           base) if specs else None
    for i, spec in enumerate(solids.specs if solids else ()):
        if solids is not None and spec["type"] not in shapes.CLOSED_FORM:
            _check_solid(w, f"{key}.shape[{i}]", solids, i)
    return solids


def _mass_properties(w: _Where, key: str, data: dict,
                     solids: shapes.Shapes | None) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of gravity and inertia of a body: as given, the rest from its shapes."""
    mass = _num(w, f"{key}.mass", data["mass"], "mass", positive=True) if "mass" in data else None
    density = _num(w, f"{key}.density", data["density"], "density", positive=True) if "density" in data else None
    if mass is None:
        if density is None or solids is None:
            raise w.error(f"{key}.mass", "give a mass, or a shape with a density")
        mass = solids.mass_properties(mass=None, density=density)[0]
    if "cog" in data and "inertia" in data or solids is None:
        if "cog" not in data:
            raise w.error(f"{key}.cog", "required when no shape gives it")
        cog = _vec(w, f"{key}.cog", data["cog"])
        inertia = _inertia(w, f"{key}.inertia", data.get("inertia"), mass)
        return mass, cog, inertia
    mass, cog, inertia = solids.mass_properties(mass=mass, density=density)
    if "cog" in data:
        cog = _vec(w, f"{key}.cog", data["cog"])
    if "inertia" in data:
        inertia = _inertia(w, f"{key}.inertia", data["inertia"], mass)
    return mass, cog, inertia


def _inertia(where: _Where, key: str, value: object, mass: float | None) -> np.ndarray:
    if value is None:  # a point mass: a small sphere of 0.1 m radius keeps the rotation well posed
        return np.eye(3) * 0.4 * (mass or 1.0) * 0.1**2
    if isinstance(value, list) and len(value) == 3 and all(not isinstance(v, list) for v in value):
        j = np.diag(_vec(where, key, value, "inertia"))
    elif isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
        j = np.array([_vec(where, key, r, "inertia") for r in value])
    else:
        raise where.error(key, "expected [Ixx, Iyy, Izz] or a 3x3 list")
    if not np.allclose(j, j.T) or np.any(np.linalg.eigvalsh(0.5 * (j + j.T)) <= 0):
        raise where.error(key, "inertia tensor must be symmetric positive definite")
    p = np.linalg.eigvalsh(0.5 * (j + j.T))  # principal moments, ascending
    if p[2] > (p[0] + p[1]) * (1 + 1e-9):
        raise where.error(key, f"principal moments {p[0]:g}, {p[1]:g}, {p[2]:g} kg*m^2 break the triangle inequality "
                               "(no body has one moment larger than the sum of the other two); allowed: "
                               "I1 <= I2 + I3 for every ordering")
    return j


def _shape(where: _Where, key: str, spec: object, base: Path):
    if not isinstance(spec, dict) or spec.get("type") not in shapes.PRIMITIVES:
        raise where.error(key, f"expected a table with type one of {', '.join(shapes.PRIMITIVES)}")
    need = {"box": ["size"], "sphere": ["radius"], "cylinder": ["radius", "length"],
            "tube": ["radius", "inner_radius", "length"], "mesh": ["file"]}[spec["type"]]
    clean: dict = {"type": spec["type"]}
    for k, v in spec.items():
        if k in ("type", "file"):
            clean[k] = v
        elif k in ("size", "center", "axis"):
            clean[k] = _vec(where, f"{key}.{k}", v, "ratio" if k == "axis" else "length")
            if k == "axis" and not np.any(clean[k]):
                raise where.error(f"{key}.axis", "must not be the zero vector")
            if k == "size" and not np.all(clean[k] > 0):
                raise where.error(f"{key}.size", f"{clean[k].tolist()} m: a box has three positive edge lengths")
        elif k in ("radius", "inner_radius", "length"):
            clean[k] = _num(where, f"{key}.{k}", v, "length", positive=True)
            _coordinates(where, f"{key}.{k}", [clean[k]])
        elif k == "scale":
            if spec["type"] != "mesh":
                raise where.error(f"{key}.scale", "only a mesh file takes a scale; give the size of a primitive")
            clean[k] = _num(where, f"{key}.{k}", v, "ratio", positive=True)
        else:
            raise where.error(f"{key}.{k}", "unknown shape key")
    for k in need:
        if k not in clean:
            raise where.error(f"{key}.{k}", f"a {spec['type']} needs {', '.join(need)}")
    if spec["type"] == "tube" and clean["inner_radius"] >= clean["radius"]:
        raise where.error(f"{key}.inner_radius", "must be smaller than radius")
    if spec["type"] == "mesh" and not (base / str(clean["file"])).is_file():
        raise where.error(f"{key}.file", f"no such mesh file: {base / str(clean['file'])}")
    return clean


def _check_solid(where: _Where, key: str, solids: shapes.Shapes, i: int) -> None:
    """A sphere or mesh file builds and is a closed volume (its mesh is kept for the mass properties)."""
    try:
        mesh = solids.part(i)
    except Exception as e:  # a corrupt mesh file
        raise where.error(key, f"cannot build the shape: {e}") from None
    if not mesh.is_volume:
        raise where.error(key, "shape is not a closed volume; mass properties need a watertight mesh")


def _scenario(where: _Where, name: str, data: object) -> Scenario:
    key = f"scenario.{name}"
    if not isinstance(data, dict):
        raise where.error(key, "expected a table")
    _known(where, data, SCENARIO_KEYS, f"[{key}]")
    for req in ("speed", "duration"):
        if req not in data:
            raise where.error(f"{key}.{req}", "required")
    kw: dict = {
        "speed": _num(where, f"{key}.speed", data["speed"], "speed", nonneg=True, unit_required=True),
        "duration": _num(where, f"{key}.duration", data["duration"], "time", positive=True, unit_required=True),
    }
    if "sample_rate" in data:
        kw["sample_rate"] = _num(where, f"{key}.sample_rate", data["sample_rate"], "frequency",
                                 positive=True, unit_required=True)
    if "step" in data:
        kw["step"] = _num(where, f"{key}.step", data["step"], "time", positive=True, unit_required=True)
    if "gravity" in data:
        if not isinstance(data["gravity"], bool):
            raise where.error(f"{key}.gravity", "expected true or false")
        kw["gravity"] = data["gravity"]
    if "gap" in data:
        kw["gap"] = _num(where, f"{key}.gap", data["gap"], "length", nonneg=True)
    if "cells" in data:
        c = data["cells"]
        if not (isinstance(c, list) and len(c) == 2 and all(isinstance(n, int) and n > 0 for n in c)):
            raise where.error(f"{key}.cells", "expected [rows, columns] of positive integers")
        kw["cells"] = (c[0], c[1])
    for k in ("cell_size", "cell_origin"):
        if k in data:
            kw[k] = tuple(_vec(where, f"{key}.{k}", data[k], "length", n=2))
    if "barrier" in data:
        kw["barrier"] = _barrier(where, f"{key}.barrier", data["barrier"])
    try:
        return Scenario(name=name, **kw)
    except ScenarioError as e:
        raise where.error(f"{key}.{e.field}", e.message) from None


def _barrier(where: _Where, key: str, data: object) -> Barrier:
    """``barrier = {type = "...", ...}``: every key checked for its type's keys, its unit and its range."""
    if not isinstance(data, dict):
        raise where.error(key, "expected an inline table such as {type = \"rigid_wall\", angle = \"30 deg\"}")
    kind = data.get("type", "rigid_wall")
    if kind not in TYPES:
        raise where.error(f"{key}.type", f"unknown barrier {kind!r}; allowed: {', '.join(TYPES)}")
    allowed = {"type"} | TYPE_KEYS[kind]
    _known(where, data, allowed, f"a barrier of type {kind!r}")
    kw: dict = {"type": kind}
    for k, value in data.items():
        if k == "type":
            continue
        dim = BARRIER_DIMS[k]
        if dim in ("text", "path"):
            if not isinstance(value, str) or not value.strip():
                raise where.error(f"{key}.{k}", f"expected a word in quotes, got {value!r}")
            kw[k] = value.strip()
        else:
            need = dim in ("angle", "speed", "mass", "length") and not (k == "y" and value == 0)
            kw[k] = _num(where, f"{key}.{k}", value, dim, unit_required=need)
    if "speed" in kw and kw["speed"] < 0:
        raise where.error(f"{key}.speed", "must not be negative (the speed towards the car)")
    try:
        return Barrier(**kw)
    except ScenarioError as e:
        raise where.error(f"{key}.{e.field.removeprefix('barrier.')}", e.message) from None


# ---------------------------------------------------------------- the vehicle
def _entries(where: _Where, data: dict, key: str, allowed: set[str], base: Path,
             table_key: str | None) -> Iterator[tuple[_Where, dict, dict]]:
    """Rows from inline ``[[key]]`` tables and from a CSV named in ``[vehicle]``, as they are read."""
    inline = data.get(key, [])
    if not isinstance(inline, list):
        raise where.error(key, f"expected [[{key}]] entries")
    for i, entry in enumerate(inline, start=1):
        if not isinstance(entry, dict):
            raise where.error(key, f"entry {i} is not a table")
        _known(_Where(where.file), entry, allowed, f"[[{key}]] entry {i}")
        row = {k: (v if isinstance(v, str) else str(v)) if not isinstance(v, bool) else str(v).lower()
               for k, v in entry.items()}
        yield _Where(f"{where.file} [[{key}]] entry {i}"), row, {}
    csv_name = data.get("vehicle", {}).get(table_key) if table_key else None
    if csv_name:
        path = base / str(csv_name)
        if not path.is_file():
            raise where.error(f"vehicle.{table_key}", f"no such table: {path}")
        empty = True
        for i, row, units in iter_table(path, allowed):
            empty = False
            yield _Where(str(path), i), row, units
        if empty:
            raise where.error(f"vehicle.{table_key}", f"{path} has a header but no rows; allowed: at least one "
                                                       f"row (or no {table_key} table)")


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate a vehicle.

    Parameters
    ----------
    path : str or Path
        A vehicle TOML file, or a folder holding ``vehicle.toml`` and its CSV tables (the format:
        docs/vehicles.md).

    Returns
    -------
    Vehicle
        Bodies, joints with their hinge laws, wall contacts, accelerometers and scenarios.

    Raises
    ------
    InputError
        One line naming the file, row and key, what is wrong and what is allowed.

    Examples
    --------
    >>> car = load_vehicle("vehicles/gcm")  # doctest: +SKIP
    >>> car.mass, [s.name for s in car.scenarios]  # doctest: +SKIP
    """
    expect(path, (str, Path), "path")
    return _load(Path(path), ())


def _load(path: Path, seen: tuple[str, ...]) -> Vehicle:
    """:func:`load_vehicle`; ``seen`` the vehicles that name this one as their second car."""
    path, data = _toml(path)
    where, base = _Where(str(path)), path.parent
    _known(where, data, TOP_KEYS, "the vehicle file")
    head = data.get("vehicle", {})
    if not isinstance(head, dict):
        raise where.error("vehicle", "expected a [vehicle] table")
    _known(where, head, VEHICLE_KEYS, "[vehicle]")
    bodies = _bodies(path, data, base)
    names = {b.name for b in bodies}
    curves_raw = data.get("curve", {})
    if not isinstance(curves_raw, dict):
        raise where.error("curve", "expected [curve.NAME] tables with 'points' or 'file'")
    curves = _curves(where, curves_raw, base)
    joints, hinge_names, memo = [], _Names("hinge or contact"), dict[tuple, HingeLaw]()
    for w, row, units in _entries(where, data, "hinge", HINGE_FIELDS, base, "hinges"):
        hinge_names.add(w, _name(w, "name", row.get("name")))
        joints.append(_joint(w, row, units, curves, names, memo))
    contacts = _contacts(where, data, base, curves, names, hinge_names, memo)
    accels = _accelerometers(where, data, base, names)
    scenarios = _scenarios(where, data, contacts)
    meta = head.get("meta", {})
    if not isinstance(meta, dict):
        raise where.error("vehicle.meta", "expected a table of free-form entries")
    v = Vehicle(name=str(head.get("name", path.parent.name)), bodies=tuple(bodies), joints=tuple(joints),
                contacts=tuple(contacts), accelerometers=tuple(accels), scenarios=scenarios,
                source=str(path), description=str(head.get("description", "")), meta=dict(meta))
    test_mass = meta.get("test_mass")
    if isinstance(test_mass, (int, float)) and not isinstance(test_mass, bool) and test_mass > 0 \
            and abs(v.mass - test_mass) > TEST_MASS_TOLERANCE * test_mass:
        off = where.error("vehicle.meta.test_mass", f"the bodies weigh {v.mass:.1f} kg, "
                          f"{100 * (v.mass / test_mass - 1):+.1f} % from the test mass {test_mass:g} kg; bring the "
                          "car to it with 'hingebody derive --mass'")
        warnings.warn(str(off), InputWarning, stacklevel=2)
    return _placed_barriers(where, v, base, (*seen, str(path.resolve())))


def _toml(path: Path) -> tuple[Path, dict]:
    """The vehicle file (``vehicle.toml`` of a folder) and its parsed TOML."""
    if path.is_dir():
        path = path / "vehicle.toml"
    where = _Where(str(path))
    if not path.is_file():
        raise where.error(None, "no such vehicle file (give a .toml file or a folder with vehicle.toml)")
    try:
        return path, tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise where.error(None, f"not valid TOML: {e}") from None


def _bodies(path: Path, data: dict, base: Path) -> list[Body]:
    bodies_raw = data.get("body", [])
    if not isinstance(bodies_raw, list) or not bodies_raw:
        raise _Where(str(path)).error("body", "a vehicle needs at least one [[body]]")
    bodies, body_names = [], _Names("body")
    for i, b in enumerate(bodies_raw, start=1):
        if not isinstance(b, dict):
            raise _Where(str(path)).error("body", f"entry {i} is not a table")
        w = _Where(f"{path} [[body]] entry {i}")
        bodies.append(_body(w, b, base))
        body_names.add(w, bodies[-1].name)
    return bodies


def _contacts(where: _Where, data: dict, base: Path, curves: dict, bodies: set[str], hinge_names: _Names,
              memo: dict) -> list[Contact]:
    contacts = []
    for w, row, units in _entries(where, data, "contact", CONTACT_FIELDS, base, "contacts"):
        name = _name(w, "name", row.get("name"))
        hinge_names.add(w, name)
        if row.get("body") not in bodies:
            raise w.error("body", f"unknown body {row.get('body')!r}; bodies: {', '.join(sorted(bodies))}")
        radius = _cell(w, row, units, "radius", "length", nonneg=True) if "radius" in row else 0.0
        _coordinates(w, "radius", [radius])
        patch = {k: _cell(w, row, units, k, "length", positive=True) if row.get(k) else None
                 for k in ("width", "height")}
        for k, size in patch.items():
            if size is not None:
                _coordinates(w, k, [size])
        law = _law(w, row, units, curves, False, default_negative="free", memo=memo)
        contacts.append(Contact(name=name, body=row["body"], point=_point(w, row, units), law=law,
                                radius=radius, group=row.get("group", "contact"), **patch))
    return contacts


def _accelerometers(where: _Where, data: dict, base: Path, bodies: set[str]) -> list[Accelerometer]:
    accels, accel_names = [], _Names("accelerometer")
    for w, row, units in _entries(where, data, "accelerometer", ACCEL_FIELDS, base, None):
        name = _name(w, "name", row.get("name"))
        accel_names.add(w, name)
        if row.get("body") not in bodies:
            raise w.error("body", f"unknown body {row.get('body')!r}; bodies: {', '.join(sorted(bodies))}")
        accels.append(Accelerometer(name=name, body=row["body"], point=_point(w, row, units)))
    return accels


def _scenarios(where: _Where, data: dict, contacts: list[Contact]) -> dict[str, Scenario]:
    scen_raw = data.get("scenario", {})
    if not isinstance(scen_raw, dict) or not scen_raw:
        raise where.error("scenario", "a vehicle needs at least one [scenario.NAME] table")
    scenarios = {n: _scenario(where, n, s) for n, s in scen_raw.items()}
    if not contacts:
        raise where.error("contact", "a vehicle needs at least one wall contact")
    for n, sc in scenarios.items():  # a grid the user placed should see the vehicle
        if isinstance(scen_raw[n], dict) and {"cells", "cell_size", "cell_origin"} & set(scen_raw[n]):
            _warn_if_no_cell_is_hit(where, sc, contacts)
    return scenarios


def _placed_barriers(where: _Where, v: Vehicle, base: Path, seen: tuple[str, ...]) -> Vehicle:
    """``v`` with every scenario's second car loaded (relative to ``base``) and every barrier set in front
    of it once, so that one that cannot be met is an input error naming its key before anything runs."""
    scenarios = dict(v.scenarios)
    for n, sc in v.scenarios.items():
        if sc.barrier is None:
            continue
        b = barrier_of(sc)
        key = f"scenario.{n}.barrier"
        if b.type == "vehicle" and b.other is None:
            if b.vehicle == "self":
                other = replace(v, scenarios={})
            else:
                path = (base / str(b.vehicle)).resolve()
                if not path.exists():
                    raise where.error(f"{key}.vehicle", f"no such vehicle: {path}; allowed: a vehicle folder or TOML "
                                                        "relative to this file, or \"self\"")
                if str(path) in seen:
                    raise where.error(f"{key}.vehicle", f"{path} is the vehicle that names it; use \"self\"")
                other = _load(path, (*seen, str(path)))
            b = replace(b, other=other)
            scenarios[n] = replace(sc, barrier=b)
        try:
            place(b, v, sc.gap)
        except ScenarioError as e:
            raise where.error(f"{key}.{e.field.removeprefix('barrier.')}", e.message) from None
    return replace(v, scenarios=scenarios)


def _warn_if_no_cell_is_hit(where: _Where, sc: Scenario, contacts: list[Contact]) -> None:
    (rows, cols), (h, w), (y0, z0) = sc.cells, sc.cell_size, sc.cell_origin
    inside = [abs(c.point[1] - y0) <= cols * w / 2 and z0 <= c.point[2] <= z0 + rows * h for c in contacts]
    if not any(inside):
        warnings.warn(str(where.error(f"scenario.{sc.name}.cells", f"no wall contact lies on the {rows} x {cols} load-"
                                      f"cell grid (y {y0 - cols * w / 2:g} to {y0 + cols * w / 2:g} m, z {z0:g} to "
                                      f"{z0 + rows * h:g} m): every cell force will be zero; move the grid with "
                                      "cell_origin and cell_size")), InputWarning, stacklevel=3)


class _Names:
    """Names seen so far: ``add`` raises at the second of two entries with the same name, naming the
    first (as rows are read, so a big table's duplicate is reported at once)."""

    def __init__(self, what: str) -> None:
        self.what, self.seen = what, dict[str, _Where]()

    def add(self, w: _Where, n: str) -> None:
        first = self.seen.setdefault(n, w)
        if first is not w:
            row = f"row {first.row}" if first.row is not None else ""
            at = (row or "an earlier entry") if first.file == w.file else f"{first.file} {row}".strip()
            raise w.error("name", f"duplicate {self.what} name '{n}' (also at {at}); names must be unique")
