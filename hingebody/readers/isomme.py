"""ISO-MME (ISO/TS 13499) tests: ``<test>.mme`` and ``Channel/<test>.chn`` listing the channels
(``Name of channel 001 :CODE / description``), each in ``Channel/<test>.001`` … as ``Key :value``
header lines and then one value per line; as a folder or zipped.

Time: ``Reference channel :implicit`` channels carry ``Time of first sample`` and ``Sampling
interval``; ``explicit`` ones take their time values from the channel named in ``Reference
channel name`` (a time-reference channel: unit s, dimension ``TI``, e.g. ``11TIRS000000TIRP``,
itself read as a Trace of quantity time). Each file's encoding is detected (UTF-8, else cp1252,
else latin-1). The layout is the one the public pyisomme project reads and writes (pyisomme itself
pins numpy < 2 and matplotlib 3.7, so it cannot be installed beside hingebody).
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import InputError
from ..trace import SAE_J211, Trace, TraceSet, make_trace, number, unit_info
from ..units import unit_factor
from .common import Files, Skipper, lines, parent, test_folder

_LINE = re.compile(r"\s*([^:]*?[^:\s])\s*:(.*)")
_NONE = ("", "novalue", "none")


def _container(p: Path) -> tuple[Files, str]:
    """The test's files and the name of its ``.mme`` among them."""
    if p.is_file() and zipfile.is_zipfile(p):
        files = Files(p)
    elif p.is_file():
        files = Files(p.parent.parent if p.suffix.lower() == ".chn" else p.parent)
    else:
        files = Files(test_folder(p, ".mme"))
    mmes = files.with_suffix(".mme")
    if p.suffix.lower() == ".mme":
        mmes = [n for n in mmes if n.lower() == p.name.lower()] or mmes
    if len(mmes) != 1:
        raise InputError(f"expected one .mme file, found {len(mmes)}", file=str(p))
    return files, mmes[0]


def _info(text: str) -> tuple[dict[str, str], int]:
    """``Key :value`` lines up to the first line that is none (the data), and that line's index;
    ``info["row of <Key>"]`` is the file row of each key."""
    info: dict[str, str] = {}
    rows = lines(text)
    for i, line in enumerate(rows):
        m = _LINE.fullmatch(line)
        if m is None:
            if line.strip():
                return info, i
            continue
        key = m.group(1).strip()
        if key not in info:
            info[key], info[f"row of {key}"] = m.group(2).strip(), str(i + 1)
    return info, len(rows)


def _value(info: dict[str, str], key: str) -> str | None:
    v = info.get(key)
    return None if v is None or v.strip().lower() in _NONE else v.strip()


def read_isomme(path: str | Path, *, strict: bool = False) -> TraceSet:
    """Channels of an ISO-MME test, keyed by channel code.

    Parameters
    ----------
    path : str or Path
        The test folder, its ``.mme`` or ``.chn`` file, or a zip holding the test.
    strict : bool
        Fail on a channel that cannot be read (missing or damaged file, unknown unit, a ``Channel
        code`` that differs from the ``.chn`` list, a missing time reference) instead of skipping it
        with a :class:`~hingebody.errors.ReaderWarning`.

    Returns
    -------
    TraceSet
        A dict of Traces with ``skipped`` (channel → reason). The impact speed is not taken from
        the .mme file (it carries no unit there): give ``v0`` to :func:`hingebody.metrics.compare`,
        or the model's speed is used.

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(action="ignore"):
    ...     test = read_isomme("tests/data/isomme_utf-8")
    >>> test["10SILLLE0000ACXP"].description, sorted(test.skipped)
    ('Left sill X', ['10BPILLE0000ACXP', '11PELV0000H3ACXP'])
    """
    p = Path(path)
    if not p.exists():
        raise InputError("no such ISO-MME file or folder", file=str(p))
    files, mme = _container(p)
    stem, folder = PurePosixPath(mme).stem, parent(mme) + "Channel/"
    info, _ = _info(files.text(mme))
    chn_name, stem = _chn(files, folder, stem, p)
    listed = _listed(files, chn_name)
    source = _test_source(info)
    skip = Skipper(files.where(chn_name), strict)
    headers = _channel_headers(files, folder, stem, listed, skip)
    by_number = {num: code for code, (num, _) in listed.items()}
    out = {}
    for code, (ch_info, data, start, file) in headers.items():
        try:
            out[code] = _channel(file, code, ch_info, data, start, listed[code][1], headers, by_number, source)
        except InputError as e:
            skip.skip(code, e)
    return skip.result(out, len(listed))


def _chn(files: Files, folder: str, stem: str, p: Path) -> tuple[str, str]:
    """The name of the ``.chn`` channel list and the stem of the channel files it lists."""
    chn_name = folder + f"{stem}.chn"
    if not files.find(chn_name):  # a .chn of another name, if it is the only one, lists the channels
        others = [n for n in files.with_suffix(".chn") if parent(n).lower() == folder.lower()]
        if len(others) != 1:
            raise InputError(f"missing Channel/{stem}.chn channel list", file=str(p))
        chn_name, stem = others[0], PurePosixPath(others[0]).stem
    return chn_name, stem


def _listed(files: Files, chn_name: str) -> dict[str, tuple[str, str]]:
    """The channels of the ``.chn`` list: code (``"CODE #002"`` if it repeats) to (file number, text)."""
    listing, _ = _info(files.text(chn_name))
    listed: dict[str, tuple[str, str]] = {}
    for key, value in listing.items():
        m = re.fullmatch(r"Name of channel (\d+)", key)
        if m:
            code, _, text = value.partition("/")
            code = code.strip()
            listed[code if code not in listed else f"{code} #{m.group(1)}"] = (m.group(1), text.strip())
    if not listed:
        raise InputError("no 'Name of channel NNN' entries", file=files.where(chn_name))
    return listed


def _test_source(info: dict[str, str]) -> dict[str, str]:
    """The test's part of every channel's source: format, title, number and the speeds as the .mme gives them."""
    source = {"format": "ISO-MME", "test": _value(info, "Title") or _value(info, "Test type") or "",
              "test number": _value(info, "Laboratory test ref. number") or _value(info, "Test number") or ""}
    for k in ("Velocity test object 1", "Impact velocity"):
        if _value(info, k):  # no unit in the file: recorded, not used
            source[f"{k.lower()} (as in the .mme file)"] = info[k]
    return source


def _channel_headers(files: Files, folder: str, stem: str, listed: dict[str, tuple[str, str]],
                     skip: Skipper) -> dict[str, tuple[dict, list[str], int, str]]:
    """Each readable channel file's header, data lines, first data line and file, by code; the others skipped."""
    headers: dict[str, tuple[dict, list[str], int, str]] = {}
    for code, (num, _) in listed.items():
        name = folder + f"{stem}.{num}"
        if not files.find(name):
            skip.skip(code, InputError(f"channel file {stem}.{num} is missing", file=files.where(folder), key=code),
                      missing_file=True)
            continue
        try:
            text = files.text(name)
        except InputError as e:
            skip.skip(code, e)
            continue
        ch_info, start = _info(text)
        headers[code] = (ch_info, lines(text)[start:], start, files.where(name))
    return headers


def _samples(data: list[str], file: str, start: int, code: str) -> np.ndarray:
    """One value per line; numpy converts clean data at once, else each line is read to name its row."""
    try:
        return np.array([v for v in data if v.strip()], dtype=float)
    except ValueError:
        return np.array([number(v, file, start + 1 + i, code) for i, v in enumerate(data) if v.strip()])


def _channel(file: str, code: str, info: dict, data: list[str], start: int, text: str, headers: dict,
             by_number: dict[str, str], source: dict) -> Trace:
    """The Trace of one channel file, checked against its .chn entry and its header."""
    own, listed = _value(info, "Channel code"), code.partition(" #")[0]
    if own is not None and own.upper() != listed.upper():
        raise InputError(f"'Channel code' {own} differs from {listed}, the code the .chn list gives this file",
                         file=file, key=code)
    y = _samples(data, file, start, code)
    n = _value(info, "Number of samples")
    if n is not None and n.isdigit() and len(y) < int(n):
        raise InputError(f"truncated: {len(y)} samples, the header announces {n}", file=file, key=code)
    unit = _unit(info, file, code)
    t = _time(info, unit, y, file, code, headers, by_number)
    cfc = _value(info, "Channel frequency class") or ""
    direction = listed[14:15].upper()  # the code's 15th character: X, Y, Z (or 0 for none)
    source = {**source, "channel code": code, "frame": SAE_J211,
              "direction": direction if direction in ("X", "Y", "Z") else None}
    return make_trace(code, unit, t, y, file=file, source=source,
                      first_row=start + 1, description=_value(info, "Name of the channel") or text or code,
                      filter_class=f"CFC{cfc}" if cfc.isdigit() else None)


def _unit(info: dict, file: str, code: str) -> str | None:
    """The channel's ``Unit``, a known one."""
    unit = _value(info, "Unit")
    try:
        unit_info(unit or "")
    except ValueError as e:
        row = info.get("row of Unit")
        raise InputError(f"Unit: {e}" if unit else "no 'Unit' line", file=file, row=int(row) if row else None,
                         key=code) from None
    return unit


def _time(info: dict, unit: str | None, y: np.ndarray, file: str, code: str, headers: dict,
          by_number: dict[str, str]) -> np.ndarray:
    """The channel's time [s]: from its time reference, its own values (a time channel) or its sampling interval."""
    reference = (_value(info, "Reference channel") or "implicit").lower()
    dt = _value(info, "Sampling interval")
    if reference == "explicit":
        return _explicit_time(info, y, file, code, headers, by_number)
    if dt is None and _is_time(code, unit):
        return y * _time_factor(unit, file, code)
    try:
        step = float(dt or "")
        t0 = float(_value(info, "Time of first sample") or 0.0)
    except ValueError:
        raise InputError("needs a numeric 'Sampling interval' (and 'Time of first sample'), or "
                         "'Reference channel :explicit' with a time channel", file=file, key=code) from None
    return t0 + step * np.arange(len(y))


def _explicit_time(info: dict, y: np.ndarray, file: str, code: str, headers: dict,
                   by_number: dict[str, str]) -> np.ndarray:
    """The time [s] of the channel named in ``Reference channel name`` (by code or file number), as long as ``y``."""
    ref = _value(info, "Reference channel name")
    number_ref = (ref or "").rpartition(".")[2]  # a file number, "001" or "test.001", also names it
    ref = ref if ref in headers else by_number.get(number_ref, ref)
    if ref is None or ref not in headers:
        raise InputError(f"explicit time reference {ref!r} is not a channel of this test", file=file, key=code)
    r_info, r_data, r_start, r_file = headers[ref]
    t = _samples(r_data, r_file, r_start, ref) * _time_factor(_value(r_info, "Unit"), r_file, ref)
    if t.size != y.size:
        raise InputError(f"{y.size} samples but its time reference {ref} has {t.size}", file=file, key=code)
    return t


def _is_time(code: str, unit: str | None) -> bool:
    """A time-reference channel: dimension ``TI`` in the code (characters 13-14) or unit seconds."""
    return code[12:14].upper() == "TI" or (unit or "").strip().lower() in ("s", "sec")


def _time_factor(unit: str | None, file: str, code: str) -> float:
    try:
        return unit_factor(unit or "s", "time")
    except ValueError as e:
        raise InputError(f"time reference: {e}", file=file, key=code) from None
