"""NHTSA EV5 ASCII tests: the ``|``-separated header ``vNNNNN.EV5`` and the channel files
``vNNNNN.CCC`` (two columns: time [s], value) beside it, as the NHTSA vehicle database exports them.

Record layouts by position, after NHTSA Test Reference Guide v5, vol. I (Vehicle Tests): the TEST
record (closing speed at position 14), VEHICLE records (vehicle number first, test mass at 10, the
vehicle's own speed VEHSPD at 41) and INSTRUMENTATION records (:data:`EV5_FIELDS`). Unit codes are
those of :data:`hingebody.units.CODES`.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from ..errors import InputError
from ..trace import SAE_J211, Trace, TraceSet, check_samples, make_trace, number, unit_info
from ..units import unit_factor
from .common import Files, Skipper, lines, parent, test_folder

# INSTRUMENTATION record fields, by position
EV5_FIELDS = ("vehicle number", "channel number", "sensor type", "sensor location", "sensor attachment",
              "axis", "time unit", "unit", "pre-filter [Hz]", "instrument", "calibration date",
              "sensor range", "field 13", "initial velocity [km/h]", "first point", "last point",
              "time step [us]", "data status", "channel status", "description")
_VEHICLE_SPEED, _VEHICLE_MASS = 41, 10  # VEHSPD [km/h], VEHTWT [kg] in a VEHICLE record
_NO_VALID = re.compile(r"no valid data(?:\s+after\s+([0-9.]+)\s*(ms|s)\b)?", re.IGNORECASE)


def _ev5_files(folder_or_file: Path) -> tuple[Files, str]:
    """The test's files (a folder or a zip) and the name of its ``.EV5`` header among them."""
    p = Path(folder_or_file)
    if p.is_file() and p.suffix.lower() != ".ev5" and zipfile.is_zipfile(p):
        files = Files(p)
    elif p.is_file():
        return Files(p.parent), p.name
    elif p.is_dir():
        files = Files(test_folder(p, ".ev5"))
    else:
        raise InputError("no such EV5 file or folder", file=str(p))
    found = [n for n in files.with_suffix(".ev5") if "/" not in n or p.is_file()]
    if len(found) != 1:
        raise InputError(f"expected one vNNNNN.EV5 header file, found {len(found)}", file=str(p))
    return files, found[0]


_SPEED_MAX = 300.0  # [km/h]: a VEHSPD above it is a field of another layout, not a speed


def _float(cell: str) -> float | None:
    try:
        v = float(cell)
    except ValueError:
        return None
    return v if np.isfinite(v) else None


def ev5_channels(folder_or_ev5_file: str | Path) -> dict[str, dict]:
    """INSTRUMENTATION records of an EV5 header (folder, ``.EV5`` file or zip), keyed by the 3-digit
    channel number (``"093"``); each record also holds its ``test`` (title, date, impact speed) and
    ``vehicle`` (speed, mass)."""
    return _records(*_ev5_files(Path(folder_or_ev5_file)))


def _records(files: Files, name: str) -> dict[str, dict]:
    """INSTRUMENTATION records of the header ``name``, keyed by 3-digit channel number, with their test and vehicle."""
    header = files.where(name)
    section, records = None, {}
    test: dict = {}
    vehicles: dict[int, dict] = {}
    text = files.text(name)
    for row, line in enumerate(lines(text), start=1):
        m = re.match(r"^-+\s*(\w+)\s*-+$", line.strip())
        if m:
            section = m.group(1).upper()
            continue
        if not line.strip() or line.startswith("#"):
            continue
        cells = line.split("|")
        if section == "TEST" and not test:
            test = _test_record(cells)
        if section == "VEHICLE" and cells[0].strip().isdigit():
            vehicles[int(cells[0])] = _vehicle_record(cells)
        if section == "INSTRUMENTATION":
            rec = _instrumentation_record(cells, header, row)
            records[f"{rec['channel number']:03d}"] = rec
    if not records:
        raise InputError("no INSTRUMENTATION records", file=header)
    for rec in records.values():
        rec["test"] = test
        rec["header"] = header
        vehicle = int(rec["vehicle number"]) if rec["vehicle number"].isdigit() else None
        rec["vehicle"] = vehicles.get(vehicle, {}) if vehicle else {}
        rec["vehicles in test"] = len(vehicles)
    return records


def _test_record(cells: list[str]) -> dict:
    """Title, date and closing speed of the TEST record."""
    return {"title": cells[1] if len(cells) > 1 else "",
            "date": cells[3] if len(cells) > 3 else "",
            "impact speed [km/h]": cells[14] if len(cells) > 14 else ""}


def _vehicle_record(cells: list[str]) -> dict:
    """Speed (None unless plausible) and test mass of a VEHICLE record."""
    speed = _float(cells[_VEHICLE_SPEED]) if len(cells) > _VEHICLE_SPEED else None
    return {"speed [km/h]": speed if speed is not None and 0 <= speed <= _SPEED_MAX else None,
            "test mass [kg]": _float(cells[_VEHICLE_MASS]) if len(cells) > _VEHICLE_MASS else None}


def _instrumentation_record(cells: list[str], header: str, row: int) -> dict[str, Any]:
    """The fields of an INSTRUMENTATION record (:data:`EV5_FIELDS`), its row and its channel number as an int."""
    if len(cells) < len(EV5_FIELDS):
        raise InputError(f"INSTRUMENTATION record has {len(cells)} fields, expected {len(EV5_FIELDS)} "
                         "(truncated file?)", file=header, row=row)
    rec: dict[str, Any] = dict(zip(EV5_FIELDS, (c.strip() for c in cells[: len(EV5_FIELDS) - 1])))
    rec["description"] = "|".join(cells[len(EV5_FIELDS) - 1:]).strip()
    rec["row"] = row
    try:
        rec["channel number"] = int(rec["channel number"])
    except ValueError:
        raise InputError(f"channel number {rec['channel number']!r} is not a number",
                         file=header, row=row, key="channel number") from None
    return rec


def read_ev5(folder_or_ev5_file: str | Path, channels: list[str] | None = None, *,
             strict: bool = False) -> TraceSet:
    """Channels of an NHTSA EV5 ASCII test, keyed by 3-digit channel number (``"093"``).

    Parameters
    ----------
    folder_or_ev5_file : str or Path
        The test's folder, its ``.EV5`` header file, or a zip holding the test.
    channels : list of str, optional
        Channel numbers to read; each must read. Default: every listed channel, and one whose file
        is missing, whose unit code is unknown or whose file is damaged is skipped with a
        :class:`~hingebody.errors.ReaderWarning`.
    strict : bool
        Fail on such a channel instead of skipping it.

    Returns
    -------
    TraceSet
        A dict of Traces with ``skipped`` (channel → reason). A description "no valid data after
        67 ms" sets the trace's ``valid_until``. ``source["impact speed [m/s]"]`` is the speed of
        the channel's own vehicle (its VEHICLE record), so a channel of a struck, standing vehicle 2
        carries 0; the test's closing speed is used only when the header has no VEHICLE speed and
        at most one vehicle.

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(action="ignore"):
    ...     test = read_ev5("tests/data/ev5_v99001")
    >>> sorted(test), sorted(test.skipped)
    (['001', '002', '003', '004', '005', '006'], ['007', '008'])
    >>> test["001"].quantity, test["001"].unit, test["001"].sample_rate
    ('acceleration', 'g', 10000.0)
    """
    files, name = _ev5_files(Path(folder_or_ev5_file))
    records = _records(files, name)
    stem, folder = PurePosixPath(name).stem.lower(), parent(name).lower()
    channel_files = {}
    for key, real in files.names.items():
        p = PurePosixPath(key)
        if parent(key) == folder and p.stem == stem and p.suffix[1:].isdigit():
            channel_files[f"{int(p.suffix[1:]):03d}"] = real
    header, where = files.where(name), files.where(parent(name))
    stem = PurePosixPath(name).stem
    if channels is not None:
        out = {}
        for c in (str(c).zfill(3) for c in channels):
            if c not in records:
                raise InputError(f"channel {c} is not in the INSTRUMENTATION records; present: "
                                 f"{', '.join(sorted(channel_files))}", file=header, key=c)
            if c not in channel_files:
                raise InputError(f"channel file {stem}.{c} is missing", file=where, key=c)
            out[c] = _ev5_channel(files, channel_files[c], records[c])
        return TraceSet(out)
    skip = Skipper(header, strict)
    out = {}
    for c, rec in records.items():
        if c not in channel_files:
            skip.skip(c, InputError(f"channel file {stem}.{c} is missing", file=where, key=c), missing_file=True)
            continue
        try:
            out[c] = _ev5_channel(files, channel_files[c], rec)
        except InputError as e:
            skip.skip(c, e)
    return skip.result(out, len(records))


def _speed(rec: dict) -> float | None:
    """The channel's vehicle speed [m/s] (see :func:`read_ev5`)."""
    v = rec["vehicle"].get("speed [km/h]")
    if v is None and rec["vehicles in test"] <= 1:
        v = _float(rec["test"].get("impact speed [km/h]") or "")
    return None if v is None else v / 3.6


def _columns(text: str, file: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """Time and value columns of a channel file: numpy reads a clean file at once; a file it
    refuses is read line by line, to name the row and what is wrong in it."""
    try:
        data = np.loadtxt(io.StringIO(text.replace(",", " ")), dtype=float, ndmin=2)
        if data.shape[1] == 2 and data.shape[0] >= 2:
            return data[:, 0].copy(), data[:, 1].copy()
    except ValueError:
        pass
    t, y = [], []
    for row, line in enumerate(lines(text), start=1):
        cells = line.replace(",", " ").split()
        if not cells:
            continue
        if len(cells) != 2:
            raise InputError(f"expected 2 columns (time, value), got {len(cells)} (truncated line?)",
                             file=file, row=row, key=key)
        t.append(number(cells[0], file, row, key))
        y.append(number(cells[1], file, row, key))
    if len(t) < 2:
        raise InputError(f"{len(t)} samples: the file is empty or truncated", file=file, key=key)
    return np.array(t), np.array(y)


def _ev5_channel(files: Files, name: str, rec: dict) -> Trace:
    file, key = files.where(name), f"channel {rec['channel number']:03d}"
    unit = rec["unit"]
    try:
        unit_info(unit)
    except ValueError as e:
        raise InputError(str(e), file=rec["header"], row=rec["row"], key="unit") from None
    t, y = _columns(files.text(name), file, key)
    if rec["time unit"].upper() not in ("", "NA", "SEC"):  # NA: not given; the EV5 export writes seconds
        try:
            t = t * unit_factor(rec["time unit"], "time")
        except ValueError as e:
            raise InputError(str(e), file=rec["header"], row=rec["row"], key="time unit") from None
    try:
        expected = int(rec["last point"]) - int(rec["first point"]) + 1
    except ValueError:
        expected = None
    if expected is not None and len(t) < expected:
        raise InputError(f"truncated: {len(t)} samples, the header (row {rec['row']}) announces {expected}",
                         file=file, key=key)
    dt_header = _float(rec["time step [us]"])
    check_samples(t, y, file=file, channel=key)
    if dt_header and abs(np.median(np.diff(t)) - dt_header * 1e-6) > 0.01 * dt_header * 1e-6:
        raise InputError(f"mixed sample rates: time step {np.median(np.diff(t)):g} s, the header announces "
                         f"{dt_header * 1e-6:g} s", file=file, key=key)
    valid_until = None
    m = _NO_VALID.search(rec["description"])
    if m:
        valid_until = (float(m.group(1)) * (1e-3 if m.group(2).lower() == "ms" else 1.0)) if m.group(1) \
            else float(t[0])
    source = {k: rec[k] for k in EV5_FIELDS if k != "description"}
    axis = rec["axis"][:1].upper()
    source.update(format="NHTSA EV5", header=rec["header"], **{"header row": rec["row"]}, frame=SAE_J211,
                  direction=axis if axis in ("X", "Y", "Z") else None,
                  test=rec["test"].get("title", ""), **{"test date": rec["test"].get("date", "")})
    speed = _speed(rec)
    if speed is not None:
        source["impact speed [m/s]"] = speed
    return make_trace(f"{rec['channel number']:03d}", unit, t, y, file=file, source=source,
                      valid_until=valid_until, description=rec["description"])
