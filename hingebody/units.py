"""Units of the input files, parsed and converted by pint: ``"56 km/h"``, a header ``"x [mm]"``,
a trace unit such as ``m/(s*s)``, ``N*m/deg``, ``µm`` or NHTSA's ``G'S``.

One registry for the package (:func:`registry`), built on first use from ``units.txt`` beside
this file, not from pint's default file: it holds the units crash data use, makes the radian a
base dimension (so ``deg`` is no ratio and ``N*m/rad`` no moment) and builds in about 15 ms.
pint itself is imported on first use too, so importing hingebody does not pay for it.
A unit is checked against a named dimension (:data:`DIMENSIONS`); errors are ``ValueError``
naming the unit, the dimension and the units allowed, which the readers turn into one-line
:class:`~hingebody.errors.InputError` messages with file, row and field.
"""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path

G0 = 9.80665  # standard gravity [m/s²]

# dimension -> (SI unit, units named in error messages); any unit pint derives is accepted
DIMENSIONS: dict[str, tuple[str, str]] = {
    "length": ("m", "m, mm, cm, um, inch"),
    "mass": ("kg", "kg, t, g"),
    "time": ("s", "s, ms"),
    "angle": ("rad", "rad, deg"),
    "force": ("N", "N, kN, MN, lbf"),
    "moment": ("N*m", "N*m, kN*m, N*mm, Nm, kNm"),
    "energy": ("J", "J, kJ, N*m"),
    "speed": ("m/s", "m/s, km/h, mph, mm/s"),
    "acceleration": ("m/s^2", "m/s^2, g, mm/s^2"),
    "angular velocity": ("rad/s", "rad/s, deg/s, rpm"),
    "angular acceleration": ("rad/s^2", "rad/s^2, deg/s^2"),
    "stiffness": ("N/m", "N/m, N/mm, kN/mm, kN/m, MN/m"),
    "rotational stiffness": ("N*m/rad", "N*m/rad, kN*m/rad, N*m/deg"),
    "damping": ("N*s/m", "N*s/m, kN*s/m"),
    "rotational damping": ("N*m*s/rad", "N*m*s/rad"),
    "inertia": ("kg*m^2", "kg*m^2, kg*mm^2, t*mm^2"),
    "frequency": ("Hz", "Hz, kHz, 1/s"),
    "density": ("kg/m^3", "kg/m^3, t/mm^3"),
    "pressure": ("Pa", "Pa, kPa, MPa, bar, psi"),
    "voltage": ("V", "V, mV"),
    "current": ("A", "A, mA"),
    "ratio": ("1", "1, -, %"),
}

# Upper-case codes and spellings of crash-test files -> the unit as hingebody writes it. Each maps onto
# a pint unit, so its dimension is checked like any other; a code not here is an unknown unit (the EV5
# reader skips that channel with a warning). Where they come from:
# - NHTSA EV5/ASCII unit codes as NHTSA's downloads write them: test 10146 (G'S, NWT, NWM, DPS, MM),
#   test 07292 (VOL, RP2), and MPS, KPH, DEG, SEC; MMS as hingebody read it before. NHTSA Test Reference
#   Guide v5, vol. I, INSTRUMENTATION "YUNITS", is the defining list; its code table could not be
#   retrieved to check further codes, so no other three-letter code is guessed here.
# - The long names NHTSA's vehicle database gives the same field (dataMeasurementUnits: G'S, NEWTONS,
#   NEWTON-METERS, DEGREES/SEC, RADIANS/SEC**2, VOLTS, SECONDS, ...), as catalogued from NHTSA's API in
#   the public repository yangduhi/nhtsa_metadata (data/schema/code_values_v1_5.csv), and the NHTSA UDS
#   file units of the NHTSA Tools (DeadParrot/NHTSA-Tools, doc/Units.txt: metric, SI and English tables).
#   Units of quantities hingebody has no trace for (mass, area, impulse, curvature, temperature, noise)
#   are left out, so such channels are skipped with a warning.
# - Upper-case spellings of ordinary symbols (MM, KN, M/S**2, ...) that old ISO-MME and NHTSA files use.
CODES: dict[str, str] = {
    # NHTSA codes
    "G'S": "g", "NWT": "N", "NWM": "N*m", "MM": "mm", "MMS": "mm", "MPS": "m/s", "KPH": "km/h", "DEG": "deg",
    "DPS": "deg/s", "RP2": "rad/s^2", "VOL": "V", "SEC": "s",
    # NHTSA database long names
    "NEWTON": "N", "NEWTONS": "N", "NEWTON-METERS": "N*m", "MILLIMETERS": "mm", "METERS": "m", "FEET": "ft",
    "METERS/SECOND": "m/s", "METERS/SEC": "m/s", "KILOMETERS/HOUR": "km/h", "MILES/HOUR": "mph",
    "METERS/SEC**2": "m/s^2", "DEGREES": "deg", "DEGREES/SEC": "deg/s", "DEGREES/SEC**2": "deg/s^2",
    "RADIANS/SEC": "rad/s", "RADIANS/SEC**2": "rad/s^2", "VOLTS": "V", "SECONDS": "s", "AMPERES": "A",
    "POUNDS": "lbf", "POUNDS/IN**2": "psi", "DIMENSIONLESS": "1", "PERCENT STRAIN": "%",
    "JOULES": "J", "KILOPASCALS": "kPa", "KILOPASCALS AB": "kPa", "KILOPASCALS GA": "kPa", "PASCALS AB": "Pa",
    "PASCALS GA": "Pa", "POUNDS/IN**2 AB": "psi", "POUNDS/IN**2 GA": "psi", "MICROMET/MET": "microstrain",
    "MICROIN/IN": "microstrain", "NONE": "1", "RADIANS": "rad", "INCHES": "inch", "FOOT-POUNDS": "ft*lbf",
    "POUND-FEET": "lbf*ft",
    # upper-case spellings of ordinary units
    "G": "g", "M": "m", "CM": "cm", "KM/H": "km/h", "M/S": "m/s", "MPH": "mph", "M/S2": "m/s^2",
    "M/S**2": "m/s^2", "M/S^2": "m/s^2", "M/(S*S)": "m/s^2", "M/(S**2)": "m/s^2", "N": "N", "KN": "kN",
    "NM": "N*m", "N*M": "N*m", "KNM": "kN*m", "RAD": "rad", "DEG/S": "deg/s", "DEG/SEC": "deg/s",
    "°/S": "deg/s", "RAD/S": "rad/s", "RAD/S2": "rad/s^2", "RAD/S**2": "rad/s^2", "1/S": "1/s", "S": "s",
    "MS": "ms", "V": "V", "MV": "mV", "A": "A", "J": "J", "KJ": "kJ", "KPA": "kPa", "PSI": "psi",
    "LBF": "lbf", "PERCENT": "%",
}
_CODE_KEYS = {k.replace(" ", ""): v for k, v in CODES.items()}  # looked up with the spaces taken out
_STANDARD_GRAVITY = {"g", "g's", "gs", "g'", "gn", "g0", "g_n"}
_POWER = re.compile(r"(?<=[A-Za-zµμ)])(\d+)")


@functools.cache
def registry():
    """The package's pint ``UnitRegistry`` (built once, on first use)."""
    import pint

    return pint.UnitRegistry(str(Path(__file__).with_name("units.txt")), autoconvert_offset_to_baseunit=False,
                             cache_folder=None)


def canonical(unit: str) -> str:
    """``unit`` as hingebody writes it: an upper-case code of :data:`CODES` replaced (``"G'S"`` -> ``"g"``,
    ``"DPS"`` -> ``"deg/s"``, ``"M/S**2"`` -> ``"m/s^2"``), spaces around ``/`` and ``*`` dropped and powers
    written ``^`` (``"m / s2"`` -> ``"m/s^2"``); an ``nm`` stays a nanometre while ``NM`` is a newton metre."""
    u = unit.strip()
    key = u.replace(" ", "")
    if key and key == key.upper() and key in _CODE_KEYS:
        return _CODE_KEYS[key]
    u = re.sub(r"\s*([/*·⋅])\s*", r"\1", u).replace("·", "*").replace("⋅", "*")
    u = u.replace("²", "^2").replace("³", "^3").replace("**", "^")
    return _POWER.sub(r"^\1", u)


def _pint_text(unit: str, *, gram: bool) -> str:
    u = canonical(unit)
    if not u:
        raise ValueError("empty unit")
    if u.lower() in _STANDARD_GRAVITY and not gram:
        return "gn"
    if u == "-":
        return "1"
    u = u.replace("×", "*").replace("°", "deg ").replace("^", "**")
    return re.sub(r"(?<![A-Za-z_µμ])g(?![A-Za-z_µμ])", "gram" if gram else "gn", u)


def shown(unit: str) -> str:
    """A unit as error messages quote it: one line, at most 40 characters."""
    return repr(unit if len(unit) <= 40 else unit[:37] + "...")


@functools.lru_cache(maxsize=4096)
def parse(unit: str, *, gram: bool = False) -> tuple[frozenset, float]:
    """``(dimensionality, factor to SI)`` of a unit; ``gram``: read ``g`` as gram (else as standard
    gravity, as crash data mean it). ValueError for a unit pint cannot read."""
    if len(unit) > 64 or not unit.isprintable():
        raise ValueError(f"unknown unit {shown(unit)}")
    text = _pint_text(unit, gram=gram)
    reg = registry()
    try:
        q = reg.Quantity(1.0, text).to_base_units()
    except Exception:  # pint raises several types for a bad expression (UndefinedUnitError, parse errors)
        raise ValueError(f"unknown unit {shown(unit)}") from None
    if not isinstance(q.magnitude, float) or not math.isfinite(q.magnitude) or q.magnitude == 0:
        raise ValueError(f"unknown unit {shown(unit)}")
    return frozenset(dict(q.dimensionality).items()), float(q.magnitude)


def _dimensionality(dimension: str) -> frozenset:
    return parse(DIMENSIONS[dimension][0])[0]


@functools.lru_cache(maxsize=4096)  # a table's column and cell units repeat row after row
def unit_factor(unit: str, dimension: str) -> float:
    """SI factor of ``unit`` for ``dimension``; ValueError naming the allowed units."""
    allowed = DIMENSIONS[dimension][1]
    try:
        dims, factor = parse(unit, gram=dimension == "mass")
    except ValueError:
        raise ValueError(f"unit {shown(unit)} is not a unit of {dimension}; allowed: {allowed}") from None
    if dims != _dimensionality(dimension):
        raise ValueError(f"unit {shown(unit)} is not a unit of {dimension}; allowed: {allowed}")
    return factor


def dimension_of(unit: str, candidates: tuple[str, ...]) -> tuple[str, float]:
    """``(dimension, factor to SI)`` of ``unit`` among ``candidates`` (the first that fits; ``J`` and
    NHTSA's FOOT-POUNDS are energy, other ``N*m`` and POUND-FEET a moment); ValueError naming the
    candidates' units."""
    try:
        dims, factor = parse(unit)
    except ValueError:
        raise ValueError(f"unknown unit {shown(unit)}; known units: {_examples(candidates)}") from None
    fits = [d for d in candidates if _dimensionality(d) == dims]
    if not fits:
        raise ValueError(f"unit {shown(unit)} is not a unit of {', '.join(candidates)}; known units: "
                         f"{_examples(candidates)}")
    if "energy" in fits and re.search(r"(?<![A-Za-z])k?J(?![A-Za-z])|joule|^ft\*lbf$", canonical(unit)):
        return "energy", factor
    return fits[0], factor


def _examples(candidates: tuple[str, ...]) -> str:
    return ", ".join(dict.fromkeys(u for d in candidates for u in DIMENSIONS[d][1].split(", ")))


_QUANTITY = re.compile(r"^\s*([-+0-9.eE]+)\s*(.*)$")


def quantity(value: object, dimension: str, *, unit_required: bool = False) -> float:
    """A number in SI from ``12.5`` (SI assumed) or ``"12.5 mm"``."""
    if isinstance(value, bool):
        raise ValueError(f"expected a {dimension}, got {value!r}")
    if isinstance(value, (int, float)):
        if unit_required:
            example = {"speed": "'56 km/h' or '15.65 m/s'", "time": "'150 ms' or '0.15 s'",
                       "frequency": "'10 kHz'"}.get(dimension, "a number with its unit")
            raise ValueError(f"{value!r} has no unit; a {dimension} needs one, e.g. {example}")
        return float(value)
    if isinstance(value, str):
        m = _QUANTITY.match(value)
        if m:
            try:
                number = float(m.group(1))
            except ValueError:
                number = None
            if number is not None:
                if not m.group(2):
                    return quantity(number, dimension, unit_required=unit_required)
                return number * unit_factor(m.group(2), dimension)
    raise ValueError(f"expected a {dimension} such as '12.5' or '12.5 <unit>', got {value!r}")


_HEADER = re.compile(r"^\s*([^\[]*?)\s*(?:\[(.*)\])?\s*$")


def split_header(header: str) -> tuple[str, str | None]:
    """``"x [mm]"`` -> ``("x", "mm")``; ``"x"`` -> ``("x", None)``.

    A header with stray brackets (``"x [mm"``, ``"x [mm] y"``) is returned whole as
    the name, so the reader reports it as an unknown column.
    """
    m = _HEADER.match(header)
    if m is None:
        return header.strip().lower(), None
    return m.group(1).strip().lower(), (m.group(2).strip() if m.group(2) else None)
