"""Write a run to disk: traces as CSV (units in the headers), a JSON summary, PNG plots.

The folder is written all or nothing (:func:`hingebody.files.atomic_folder`): an
interrupted run leaves the earlier results as they were, never a mix of two runs.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .provenance import provenance, vehicle_files
from .files import atomic_folder, check_out, json_ready
from .plot_run import Painters
from .result import CrashResult
from .vehicle import Vehicle

MARKER = "summary.json"  # every run folder holds it; a folder without it is not replaced


def _csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns.values()])
    row = ",".join(["%.9g"] * data.shape[1]) + "\r\n"  # csv.writer's line end, as in the header
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerow(columns)
        fh.writelines(row % tuple(r) for r in data.tolist())


BALANCE_INVALID = 5.0  # [% of E_kin,0]: a run whose energy balance error exceeds it is invalid


def invalid_because(result: CrashResult) -> str | None:
    """Why the run is not to be trusted, or None: its energy balance error exceeds 5 % of E_kin,0."""
    err = result.summary.get("energy balance error [% of initial kinetic energy]")
    if err is None or not err <= BALANCE_INVALID:
        return (f"energy balance error {err:.3g} % of the initial kinetic energy exceeds {BALANCE_INVALID:g} %: the "
                "solver step is too large for the stiffest hinge or contact (or a scale factor makes one too "
                "stiff); halve the step or undo the scaling")
    return None


def summary_dict(result: CrashResult) -> dict:
    """The run's ``summary.json`` less its provenance, JSON-ready: ``valid`` (and ``invalid because``,
    see :func:`invalid_because`), the result's summary, its ``scales``, ``variations`` when any, and ``pulse``."""
    problem = invalid_because(result)
    return json_ready({"valid": problem is None, **({"invalid because": problem} if problem else {}),
                        **result.summary, "scales": result.scales,
                        **({"variations": result.variations} if result.variations else {}), "pulse": result.pulse})


def write_run(result: CrashResult, vehicle: Vehicle, out: str | Path, *, pictures: bool = True,
              frames_ms: list[float] | None = None, gif: bool = False, painters: Painters | None = None) -> list[Path]:
    """Write ``traces.csv``, ``hinges.csv``, ``cells.csv``, ``summary.json`` and plots into ``out``;
    with ``frames_ms`` a deformation-sequence sheet, with ``gif`` an animation. ``out`` is replaced as
    a whole (see :func:`check_run_folder`). ``painters``, made before the crash, draw the plots
    (their ``frames_ms`` and ``gif`` hold); without them they are forked now."""
    out = Path(out)
    if pictures and painters is None:
        with Painters(vehicle, frames_ms, gif) as own:
            return write_run(result, vehicle, out, painters=own)
    with atomic_folder(out, marker=MARKER) as tmp:
        if painters is not None:
            painters.start(result, tmp)  # they draw while the tables are written
        try:
            _csv(tmp / "traces.csv", {"time [s]": result.time, **result.channels})
            hinge_cols = {"time [s]": result.time}
            for name, traces in result.hinges.items():
                hinge_cols.update({f"{name}: {k}": np.asarray(v, dtype=float) for k, v in traces.items()})
            _csv(tmp / "hinges.csv", hinge_cols)
            rows, cols = result.cells.shape[1:]
            _csv(tmp / "cells.csv", {"time [s]": result.time, **{
                f"cell r{r + 1}c{c + 1} force [N]": result.cells[:, r, c] for r in range(rows) for c in range(cols)}})
            summary = summary_dict(result) | {"provenance": provenance({"vehicle": vehicle_files(vehicle)},
                                                                     result.summary.get("engine"))}
            (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        finally:
            if painters is not None:
                painters.finish()  # before the folder is kept, or removed on an error
        names = sorted(f.name for f in tmp.iterdir())
    return [out / n for n in names]


def check_run_folder(out: str | Path | None) -> Path:
    """InputError now, before a crash is run, if ``out`` cannot take a run: empty name, a file, below a
    file, not writable, or a non-empty folder that is not an earlier run (no summary.json)."""
    return check_out(out, marker=MARKER)
