"""CSV traces: wide (``time [s]`` and one ``name [unit]`` column per channel, the layout of
``traces.csv`` that ``hingebody simulate --out`` writes) or long (``name, time, value, unit``)."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..trace import Trace, make_trace, number, split_name
from ..units import unit_factor


def read_csv(path: str | Path) -> dict[str, Trace]:
    """Traces of a CSV file, keyed by name (the header without its unit).

    Parameters
    ----------
    path : str or Path
        Wide format: a time column ``time [s]`` (or ``[ms]``) and one column per channel,
        ``name [unit]`` (the layout of ``traces.csv`` written by ``hingebody simulate --out``).
        Long format: columns ``name, time, value, unit`` (time in s unless ``time [ms]``).
        Lines starting with ``#`` before the header are provenance ``key: value`` pairs.

    Returns
    -------
    dict of str to Trace

    Raises
    ------
    InputError
        Naming file, row and column: unknown unit, non-monotonic time, a cut-off row, NaNs.

    Examples
    --------
    >>> golden = read_csv("tests/golden/gcm_ece_r33.csv")
    >>> golden["B_pillar_bot: acceleration x CFC60"].unit
    'g'
    """
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise InputError("no such file", file=file)
    lines = io.StringIO(_text(path, file), newline="").readlines()
    provenance, body = _provenance(lines)
    first = len(lines) - len(body) + 1  # file row of the header
    header, data = _table(body, file, first)
    lower = [split_name(h)[0].lower() for h in header]
    source = {"format": "csv", **provenance}
    if lower[:4] == ["name", "time", "value", "unit"] and len(header) == 4:
        return _read_long(file, header, data, first, source)
    return _read_wide(file, header, data, first, source)


def _text(path: Path, file: str) -> str:
    """The file's text, decoded as UTF-8 (with or without a byte-order mark)."""
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset {e.start}); save the file "
                         "as UTF-8", file=file) from None
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror}", file=file) from None


def _provenance(lines: list[str]) -> tuple[dict[str, str], list[str]]:
    """The ``# key: value`` pairs before the header, and the lines from the header on."""
    provenance: dict[str, str] = {}
    body: list[str] = []
    for line in lines:
        if line.startswith("#") and not body:
            key, _, value = line[1:].partition(":")
            if key.strip():
                provenance[key.strip()] = value.strip()
        elif line.strip() or body:
            body.append(line)
    return provenance, body


def _table(body: list[str], file: str, first: int) -> tuple[list[str], list[list[str]]]:
    """The header (stripped) and the data rows, blank rows at the end dropped; every row as wide as the header."""
    rows = list(csv.reader(body))
    if not rows:
        raise InputError("empty file: expected a header row", file=file)
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    while data and not any(c.strip() for c in data[-1]):
        data.pop()
    if not data:
        raise InputError("no data rows after the header", file=file, row=first)
    for i, r in enumerate(data):
        if len(r) != len(header):
            what = "truncated row" if len(r) < len(header) else "too many cells"
            raise InputError(f"{what}: {len(r)} cells but the header has {len(header)} columns",
                             file=file, row=first + 1 + i)
    return header, data


def _read_wide(file: str, header: list[str], data: list[list[str]], first: int, source: dict) -> dict[str, Trace]:
    """Traces of the wide format: a time column, then one column per channel."""
    tname, tunit = split_name(header[0])
    if tname.lower() != "time":
        raise InputError(f"first column must be 'time [s]' (wide format) or the header 'name,time,value,unit' "
                         f"(long format), got {header[0]!r}", file=file, row=first, key=header[0])
    scale = _time_factor(tunit, file, first, header[0])
    try:  # numpy converts clean cells at once; otherwise each cell is read to name its row and column
        cols = np.array(data, dtype=float)
    except ValueError:
        cols = np.array([[number(c, file, first + 1 + i, header[j]) for j, c in enumerate(r)]
                         for i, r in enumerate(data)])
    t = cols[:, 0] * scale
    out = {}
    for j, h in enumerate(header[1:], start=1):
        name, unit = split_name(h)
        if name in out:
            raise InputError("duplicate column", file=file, row=first, key=h)
        out[name] = make_trace(name, unit, t, cols[:, j], file=file, source={**source, "column": h},
                               first_row=first + 1)
    if not out:
        raise InputError("no channel columns after the time column", file=file, row=first)
    return out


def _time_factor(unit: str | None, file: str, row: int, key: str) -> float:
    try:
        return unit_factor(unit or "s", "time")
    except ValueError as e:
        raise InputError(str(e), file=file, row=row, key=key) from None


def _read_long(file: str, header: list[str], data: list[list[str]], first: int, source: dict) -> dict[str, Trace]:
    scale = _time_factor(split_name(header[1])[1], file, first, header[1])
    groups: dict[str, tuple[str, list, list, list]] = {}
    for i, (name, t, v, unit) in enumerate(data):
        row = first + 1 + i
        g = groups.setdefault(name.strip(), (unit.strip(), [], [], []))
        if unit.strip() != g[0]:
            raise InputError(f"unit {unit.strip()!r} differs from {g[0]!r} of the channel's first row",
                             file=file, row=row, key=name.strip())
        g[1].append(row)
        g[2].append(number(t, file, row, "time") * scale)
        g[3].append(number(v, file, row, "value"))
    return {name: make_trace(name, unit, np.array(t), np.array(v), file=file, source=dict(source), rows=rows)
            for name, (unit, rows, t, v) in groups.items()}


def write_csv(traces: dict[str, Trace], path: str | Path, provenance: dict | None = None) -> Path:
    """Write traces atomically (temporary file, then rename) as wide CSV when they share one time
    vector, else in long format; ``provenance`` goes into ``# key: value`` lines on top."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    items = list(traces.values())
    if not items:
        raise InputError("no traces to write", file=str(path))
    same = all(tr.time.shape == items[0].time.shape and np.array_equal(tr.time, items[0].time) for tr in items)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            for k, v in (provenance or {}).items():
                fh.write(f"# {k}: {v}\n")
            w = csv.writer(fh)
            if same:
                w.writerow(["time [s]", *(f"{n} [{tr.unit}]" for n, tr in traces.items())])
                for row in zip(items[0].time, *(tr.values for tr in items)):
                    w.writerow([f"{v:.9g}" for v in row])
            else:
                w.writerow(["name", "time [s]", "value", "unit"])
                for n, tr in traces.items():
                    for t, v in zip(tr.time, tr.values):
                        w.writerow([n, f"{t:.9g}", f"{v:.9g}", tr.unit])
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
