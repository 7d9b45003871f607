"""One time history: the :class:`Trace` type, its units and sample checks. The readers of
:mod:`hingebody.readers` build Traces; this module knows no file format.

Sign convention: vehicle X points forward, so the deceleration of a frontal impact is negative;
time zero is first contact. A model (:class:`~hingebody.result.CrashResult`) has y left and z up;
NHTSA and ISO-MME data follow SAE J211 (y right, z down). The readers keep the recorded values and
mark their frame; :meth:`Trace.in_model_frame` turns a y or z channel into the model's frame, as
every comparison does.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

import numpy as np

from . import signals
from .errors import InputError
from .units import canonical, dimension_of, shown

# quantity -> (hingebody.units dimension, SI unit)
QUANTITIES = {
    "acceleration": ("acceleration", "m/s^2"), "velocity": ("speed", "m/s"),
    "displacement": ("length", "m"), "force": ("force", "N"), "moment": ("moment", "N*m"),
    "angle": ("angle", "rad"), "angular velocity": ("angular velocity", "rad/s"),
    "angular acceleration": ("angular acceleration", "rad/s^2"), "energy": ("energy", "J"),
    "pressure": ("pressure", "Pa"), "voltage": ("voltage", "V"), "current": ("current", "A"),
    "time": ("time", "s"), "ratio": ("ratio", "1"),
}
_BY_DIMENSION = {dim: q for q, (dim, _) in QUANTITIES.items()}
SAE_J211 = "SAE J211 (x forward, y right, z down)"  # ``source["frame"]`` of NHTSA and ISO-MME channels
MODEL_FRAME = "hingebody (x forward, y left, z up)"
_CFC = re.compile(r"\bCFC\s*(\d+)\b", re.IGNORECASE)


def canonical_unit(unit: str) -> str:
    """A unit as hingebody writes it (``"G'S"`` -> ``"g"``, ``"DPS"`` -> ``"deg/s"``, ``"M/S**2"`` -> ``"m/s^2"``)."""
    return canonical(unit)


def unit_info(unit: str) -> tuple[str, float]:
    """``(quantity, factor to SI)`` of a unit, parsed by pint; ValueError naming the known units."""
    dim, factor = dimension_of(unit, tuple(d for d, _ in QUANTITIES.values()))
    return _BY_DIMENSION[dim], factor


@dataclass
class Trace:
    """One time history: ``values`` in ``unit`` at ``time`` [s], with where it came from.

    ``valid_until`` [s]: the data after it are not valid (a broken sensor) and are not
    used in comparisons. ``filter_class`` is the CFC filter applied, e.g. ``"CFC60"``.
    """

    name: str
    quantity: str
    unit: str
    time: np.ndarray
    values: np.ndarray
    sample_rate: float = 0.0  # [Hz]; 0 = from the time vector
    source: dict = field(default_factory=dict)
    filter_class: str | None = None
    valid_until: float | None = None
    description: str = ""

    @property
    def cfc(self) -> int | None:
        """The class of :attr:`filter_class` as a number (``"CFC60"`` is 60), None when unfiltered or
        of no CFC class."""
        m = re.fullmatch(r"CFC(\d+)", self.filter_class or "")
        return int(m.group(1)) if m else None

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.values = np.asarray(self.values, dtype=float)
        where = self.source.get("file")
        if self.time.ndim != 1 or self.time.shape != self.values.shape or self.time.size < 2:
            raise InputError(f"time and values must be 1-D of equal length >= 2, got {self.time.shape} "
                             f"and {self.values.shape}", file=where, key=self.name)
        check_samples(self.time, self.values, file=where, channel=self.name, uniform=False)
        try:
            quantity, _ = unit_info(self.unit)
        except ValueError as e:
            raise InputError(str(e), file=where, key=self.name) from None
        if quantity != self.quantity:
            raise InputError(f"unit {self.unit} is a unit of {quantity}, not of {self.quantity}", file=where,
                             key=self.name)
        if not self.sample_rate:
            self.sample_rate = float(f"{1.0 / np.median(np.diff(self.time)):.10g}")

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return 1.0 / self.sample_rate

    @property
    def si_unit(self) -> str:
        """The SI unit of its quantity (``"m/s^2"`` for an acceleration); its own unit for an unknown quantity."""
        return QUANTITIES.get(self.quantity, ("", self.unit))[1]

    def to_unit(self, unit: str) -> Trace:
        """The same trace in another unit of its quantity (``"g"`` <-> ``"m/s^2"``, ``"mm"`` <-> ``"m"``)."""
        q_from, f_from = unit_info(self.unit)
        try:
            q_to, f_to = unit_info(unit)
        except ValueError as e:
            raise InputError(f"cannot convert {self.unit} ({q_from}) to {unit}: {e}", key=self.name) from None
        if q_to != q_from:
            raise InputError(f"cannot convert {self.unit} ({q_from}) to {unit} ({q_to})", key=self.name)
        return replace(self, unit=canonical_unit(unit), values=self.values * (f_from / f_to))

    def to_si(self) -> Trace:
        """The same trace in SI units (m/s^2, m/s, m, N, N*m, rad, rad/s, J, ...)."""
        return self.to_unit(self.si_unit)

    def filtered(self, cfc: int) -> Trace:
        """SAE J211 CFC filtered (:func:`hingebody.signals.cfc_filter`), of the valid part."""
        valid = self.valid()
        check_samples(valid.time, valid.values, file=self.source.get("file"), channel=self.name)  # uniform
        try:
            y = signals.cfc_filter(valid.values, valid.dt, cfc)
        except ValueError as e:
            raise InputError(str(e), file=self.source.get("file"), key=self.name) from None
        return replace(valid, values=y, filter_class=f"CFC{cfc}")

    def shifted(self, t0: float) -> Trace:
        """Time zero moved to ``t0`` of this trace (e.g. first contact): time becomes time - t0."""
        vu = None if self.valid_until is None else self.valid_until - t0
        return replace(self, time=self.time - t0, valid_until=vu)

    def cut(self, start: float | None = None, end: float | None = None) -> Trace:
        """The samples between ``start`` and ``end`` [s] (inclusive; no interpolation)."""
        eps = 1e-6 * self.dt
        keep = np.ones(self.time.size, dtype=bool)
        if start is not None:
            keep &= self.time >= start - eps
        if end is not None:
            keep &= self.time <= end + eps
        if keep.sum() < 2:
            raise InputError(f"fewer than 2 samples between {start} s and {end} s (trace spans "
                             f"{self.time[0]:g} to {self.time[-1]:g} s)", file=self.source.get("file"), key=self.name)
        return replace(self, time=self.time[keep], values=self.values[keep])

    def in_model_frame(self) -> Trace:
        """In the model's frame (x forward, y left, z up): a channel recorded in SAE J211 along (or
        about) y or z negated, as the two frames differ by half a turn about x; any other unchanged."""
        if self.source.get("frame") != SAE_J211 or self.source.get("direction") not in ("Y", "Z"):
            return self
        return replace(self, values=-self.values, source={**self.source, "frame": MODEL_FRAME})

    def valid(self) -> Trace:
        """The trace up to ``valid_until`` (all of it if that is None)."""
        if self.valid_until is None or self.valid_until >= self.time[-1]:
            return self
        if self.valid_until < self.time[1]:
            raise InputError("the channel has no valid data", file=self.source.get("file"), key=self.name)
        return self.cut(end=self.valid_until)


def check_samples(t: np.ndarray, y: np.ndarray, *, file: str | None, channel: str,
                  first_row: int = 1, uniform: bool = True, rows: list[int] | None = None) -> None:
    """InputError for NaN runs, non-monotonic time or (``uniform``) a time step that changes
    (mixed sample rates). Errors name the file row ``first_row + i``, or ``rows[i]`` if given."""
    if rows is not None:
        def row(i: int) -> int:
            return rows[i]
    else:
        def row(i: int) -> int:
            return first_row + i
    if t.size < 2 or t.shape != y.shape:
        raise InputError(f"{min(t.size, y.size)} sample(s): a trace needs at least 2, as many times as values",
                         file=file, key=channel)
    bad = ~np.isfinite(y)
    if bad.any():
        i = int(np.argmax(bad))
        n = int(np.argmax(~bad[i:])) if (~bad[i:]).any() else int(bad[i:].size)
        raise InputError(f"{n} NaN or missing value(s) from row {row(i)} on "
                         f"(time {t[i]:g} s); fill or cut the gap", file=file, row=row(i), key=channel)
    if not np.all(np.isfinite(t)):
        i = int(np.argmax(~np.isfinite(t)))
        raise InputError("time is NaN or missing", file=file, row=row(i), key=channel)
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(f"time is not increasing: {t[i]:g} s after {t[i - 1]:g} s", file=file,
                         row=row(i), key=channel)
    if not uniform:
        return
    step = float(np.median(d))
    off = np.abs(d - step) > 0.01 * step + 1e-12
    if off.any():
        i = int(np.argmax(off)) + 1
        raise InputError(f"mixed sample rates: time step {d[i - 1]:g} s at {t[i]:g} s differs from "
                         f"{step:g} s; resample to one rate", file=file, row=row(i), key=channel)


def split_name(header: str) -> tuple[str, str | None]:
    """``"B_pillar: acceleration x [g]"`` -> ``("B_pillar: acceleration x", "g")``."""
    m = re.match(r"^\s*(.*?)\s*\[([^\[\]]*)\]\s*$", header)
    return (m.group(1), m.group(2).strip()) if m else (header.strip(), None)


def make_trace(name: str, unit: str | None, t: np.ndarray, y: np.ndarray, *, file: str, source: dict,
               first_row: int = 1, rows: list[int] | None = None, **kw) -> Trace:
    """A Trace whose quantity follows from its unit, the samples checked with file rows in the errors;
    a ``CFC60`` in the name sets ``filter_class``."""
    if not unit:
        raise InputError("no unit; write the header as 'name [unit]', e.g. 'B_pillar: acceleration x [g]'",
                         file=file, key=name)
    try:
        quantity, _ = unit_info(unit)
    except ValueError as e:
        raise InputError(str(e), file=file, key=name) from None
    check_samples(t, y, file=file, channel=name, first_row=first_row, rows=rows)
    m = _CFC.search(name)
    kw.setdefault("filter_class", f"CFC{m.group(1)}" if m else None)
    return Trace(name=name, quantity=quantity, unit=canonical_unit(unit), time=t, values=y,
                 source={"file": file, **source}, **kw)


def number(cell: str, file: str, row: int, key: str) -> float:
    """A cell as a float (empty, ``nan`` and ``novalue`` are NaN); InputError naming file and row."""
    if cell.strip() == "" or cell.strip().lower() in ("nan", "novalue"):
        return math.nan
    try:
        return float(cell)
    except ValueError:
        hint = " (an unclosed quote?)" if "\n" in cell else ""
        raise InputError(f"not a number: {shown(cell)}{hint}", file=file, row=row, key=key) from None


class TraceSet(dict):
    """Traces keyed by channel name, as a reader returns them; ``skipped`` maps each channel that
    could not be read to the reason (one line, naming file and row)."""

    def __init__(self, *args, skipped: dict[str, str] | None = None, **kw) -> None:
        super().__init__(*args, **kw)
        self.skipped: dict[str, str] = dict(skipped or {})

    def to_pandas(self):
        """A :class:`pandas.DataFrame`: one column a trace (``"name [unit]"``) over the union of their
        times (index ``"time [s]"``; a trace has NaN where it has no sample). Needs pandas
        (``pip install 'hingebody[pandas]'``)."""
        pd = pandas()
        columns = [pd.Series(tr.values, index=pd.Index(tr.time, name="time [s]"), name=f"{name} [{tr.unit}]")
                   for name, tr in self.items()]
        return pd.concat(columns, axis=1) if columns else pd.DataFrame(index=pd.Index([], name="time [s]"))


def pandas():
    """The pandas module, or an ImportError that says how to install it."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("to_pandas() needs pandas, an optional dependency: pip install 'hingebody[pandas]'") \
            from None
    return pd
