"""hingebody's own runs as references: a folder written by ``hingebody simulate --out``, or a
:class:`~hingebody.result.CrashResult` in memory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError, expect
from ..trace import Trace, TraceSet, make_trace, split_name
from .csv import read_csv


def read_run(folder: str | Path) -> TraceSet:
    """The traces of a folder written by ``hingebody simulate --out``.

    Parameters
    ----------
    folder : str or Path
        Holds ``traces.csv`` and, usually, ``summary.json``.

    Returns
    -------
    TraceSet
        :func:`read_csv` of ``traces.csv`` (a dict of Traces by name; ``.to_pandas()`` a DataFrame),
        with the impact speed of ``summary.json`` in each trace's ``source["impact speed [m/s]"]``.

    Examples
    --------
    >>> ref = read_run("out/gcm")  # doctest: +SKIP
    >>> ref["B_pillar_bot: acceleration x CFC60"].filter_class  # doctest: +SKIP
    'CFC60'
    """
    expect(folder, (str, Path), "folder")
    folder = Path(folder)
    traces = TraceSet(read_csv(folder / "traces.csv"))
    summary = folder / "summary.json"
    if summary.is_file():
        try:
            info = json.loads(summary.read_text())
        except json.JSONDecodeError as e:
            raise InputError(f"not valid JSON: {e}", file=str(summary)) from None
        speed = info.get("impact speed [km/h]")
        for tr in traces.values():
            tr.source.update(vehicle=info.get("vehicle"), scenario=info.get("scenario"))
            if speed:
                tr.source["impact speed [m/s]"] = float(speed) / 3.6
    return traces


def from_result(result, channel: str) -> Trace:
    """One channel of a crash result as a Trace with the run's provenance.

    Parameters
    ----------
    result : CrashResult
    channel : str
        ``"B_pillar_bot: acceleration x CFC60 [g]"``; the unit may be left off where it is unique.

    Returns
    -------
    Trace

    Examples
    --------
    >>> tr = from_result(simulate(load_vehicle("vehicles/gcm")), "B_pillar_bot: acceleration x CFC60")  # doctest: +SKIP
    """
    key = channel if channel in result.channels else None
    if key is None:
        matches = [k for k in result.channels if split_name(k)[0] == channel]
        if len(matches) != 1:
            raise InputError(f"no channel {channel!r} in the result of {result.vehicle}; e.g. "
                             f"{', '.join(list(result.channels)[:4])}", key=channel)
        key = matches[0]
    name, unit = split_name(key)
    speed = result.scenario.get("speed [m/s]")
    return make_trace(name, unit, np.asarray(result.time, dtype=float), np.asarray(result.channels[key], dtype=float),
                 file=f"{result.vehicle} (simulated)",
                 source={"format": "CrashResult", "vehicle": result.vehicle,
                         "scenario": result.scenario.get("name"), "scales": dict(result.scales),
                         **({"impact speed [m/s]": speed} if speed else {})})


def traces_from_result(result, channels: list[str] | None = None) -> dict[str, Trace]:
    """Several (default: all) CrashResult channels as Traces keyed by name without unit."""
    keys = channels if channels is not None else list(result.channels)
    return {tr.name: tr for tr in (from_result(result, k) for k in keys)}
