"""Regression tests of crash models against stored (golden) or measured traces, for pytest.

    from hingebody.testing import assert_matches

    def test_frame3d(result):
        assert_matches(result, Path(__file__).parent / "golden/frame3d.csv",
                       channels=["cabin: acceleration x CFC60 [g]"], rating_min=0.95, peak_tol=0.05)

A failing check raises AssertionError with a table (channel, figure, model, reference,
difference, allowed) and writes the overlay PNG of each failing channel beside the test
file. With ``HINGEBODY_REGEN=1`` (or ``regen=True``) a golden CSV path is rewritten from
the result, atomically and with provenance, and the test is skipped with a message saying
so: a regenerated golden file never passes silently. Only CSV files that hingebody wrote
are rewritten; measured references (EV5, ISO-MME, other CSV) are never touched.
"""

from __future__ import annotations

import datetime as _dt
import inspect
import math
import os
from pathlib import Path
from typing import NoReturn

from . import metrics, plot_overlays
from .readers import read_reference, traces_from_result, write_csv
from .trace import Trace

REGEN_ENV = "HINGEBODY_REGEN"


def regen_requested() -> bool:
    """True when the environment variable HINGEBODY_REGEN is set to 1/true/yes."""
    return os.environ.get(REGEN_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def _caller_dir() -> Path:
    here = Path(__file__).resolve()
    for frame in inspect.stack()[2:]:
        p = Path(frame.filename).resolve()
        if p != here and p.suffix == ".py":
            return p.parent
    return Path.cwd()


def _skip(message: str):
    try:
        import pytest
    except ImportError:  # outside pytest: still never pass silently
        raise AssertionError(message) from None
    pytest.skip(message)


def _is_golden(path: Path) -> bool:
    """True if the CSV starts with the provenance lines that :func:`_regenerate` writes."""
    with open(path, encoding="utf-8-sig") as fh:
        for line in fh:
            if not line.startswith("#"):
                return False
            if line[1:].strip().startswith("written by: hingebody "):
                return True
    return False


def _regenerate(model: dict[str, Trace], mapping: dict[str, str], path: Path, result) -> None:
    from . import __version__

    if path.exists() and not _is_golden(path):
        raise AssertionError(f"refusing to regenerate {path}: it was not written by hingebody.testing (no "
                             "'# written by: hingebody ...' line), so it may be measured data")

    golden = {}
    for name, ref_name in mapping.items():
        tr = metrics.pick_channel(model, name, "model")
        golden[ref_name] = tr
    provenance = {"written by": f"hingebody {__version__} (hingebody.testing regen)",
                  "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                  "vehicle": getattr(result, "vehicle", "") or next(iter(model.values())).source.get("vehicle", ""),
                  "scenario": (getattr(result, "scenario", None) or {}).get("name", "")}
    write_csv(golden, path, provenance)
    _skip(f"regenerated golden traces {path} ({len(golden)} channels) because {REGEN_ENV} is set; "
          f"review and commit the file, then run again without {REGEN_ENV}")


def _row(channel: str, figure: str, model: float, reference: float, allowed: str) -> tuple:
    return channel, figure, f"{model:.4g}", f"{reference:.4g}", f"{model - reference:+.4g}", allowed


def _format(rows: list[tuple]) -> str:
    head = ("channel", "figure", "model", "reference", "difference", "allowed")
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)), *(fmt.format(*r) for r in rows)])


def assert_matches(result, reference, channels: dict[str, str] | list[str] | None = None, *,
                   rating_min: float | None = 0.9, peak_tol: float | None = 0.05,
                   delta_v_tol: float | None = 0.05, crush_tol: float | None = 0.05,
                   time_tol: float | None = 0.002, error_max: float | None = None,
                   v0: float | None = None, cfc: int | None = 60, plot_dir: str | Path | None = None,
                   regen: bool | None = None) -> dict[str, dict]:
    """Assert that model channels match the reference; returns the comparison when they do.

    Parameters
    ----------
    result : CrashResult or dict of str to Trace
    reference : dict of str to Trace, or path
        CSV, EV5 or ISO-MME; a golden CSV is regenerated from ``result`` on request (``regen``).
    channels : dict or list of str, optional
        Model → reference name, or names present in both; default every reference channel.
    rating_min : float or None
        ISO/TS 18571 overall R at least this.
    peak_tol, delta_v_tol, crush_tol : float or None
        Relative tolerances on the largest magnitude (and the pulse peak), Δv and dynamic crush.
    time_tol : float or None
        Absolute tolerance [s] on the time to zero velocity.
    error_max : float or None
        Largest seed 000 error (Eq. 24, SI units).
    v0, cfc
        As :func:`hingebody.compare`.
    plot_dir : path, optional
        Where a failing channel's overlay PNG goes; default beside the calling test file.
    regen : bool, optional
        Rewrite a golden CSV from ``result`` and skip the test; default ``HINGEBODY_REGEN=1``.

    Each check is skipped when its tolerance is None.

    Returns
    -------
    dict of str to dict
        :func:`hingebody.compare`'s comparison.

    Raises
    ------
    AssertionError
        With a table of every failing figure: channel, figure, model, reference, difference, allowed.

    Examples
    --------
    >>> golden = read_reference("tests/golden/gcm_ece_r33.csv")
    >>> _ = assert_matches(golden, "tests/golden/gcm_ece_r33.csv", ["FW_center: displacement x"])
    """
    model = result if isinstance(result, dict) else traces_from_result(result)
    if isinstance(reference, (str, Path)):
        reference = _reference_at(Path(reference), model, channels, regen, result)
    if channels is None:
        channels = list(reference)
    mapping = {c: metrics.pick_channel(reference, c, "reference").name for c in channels} \
        if isinstance(channels, list) else dict(channels)
    comparison = metrics.compare(model, reference, mapping, v0=v0, cfc=cfc)
    rows: list[tuple] = []
    failing = []
    for name, c in comparison.items():
        mine = _failing_rows(name, c, rating_min, peak_tol, delta_v_tol, crush_tol, time_tol, error_max)
        rows += mine
        if mine:
            failing.append(name)
    if failing:
        _fail(model, reference, mapping, comparison, failing, rows, plot_dir, cfc)
    return comparison


def _reference_at(path: Path, model: dict[str, Trace], channels: dict[str, str] | list[str] | None,
                  regen: bool | None, result) -> dict[str, Trace]:
    """The reference read from ``path``; a golden CSV regenerated from the model first when asked."""
    if isinstance(channels, list) or channels is None:
        names = channels if channels is not None else list(model)
        mapping_for_regen = {n: metrics.pick_channel(model, n, "model").name for n in names}
    else:
        mapping_for_regen = dict(channels)
    if (regen or (regen is None and regen_requested())) and path.suffix.lower() == ".csv":
        _regenerate(model, mapping_for_regen, path, result)
    if not path.exists():
        hint = f"; create it on purpose with {REGEN_ENV}=1 (or regen=True)" if path.suffix.lower() == ".csv" else ""
        raise AssertionError(f"reference {path} does not exist{hint}")
    return read_reference(path)


def _failing_rows(name: str, c: dict, rating_min: float | None, peak_tol: float | None,
                  delta_v_tol: float | None, crush_tol: float | None, time_tol: float | None,
                  error_max: float | None) -> list[tuple]:
    """The table rows of the figures of one channel's comparison ``c`` that miss their tolerance."""
    rows = []
    r = c["ISO 18571"]["overall R"]
    if rating_min is not None and r < rating_min:
        rows.append(_row(name, "ISO 18571 R", r, 1.0, f">= {rating_min:g}"))
    pk = c["peak"]
    if peak_tol is not None and "pulse" not in c and abs(pk["difference"]) > peak_tol * abs(pk["reference"]):
        rows.append(_row(name, f"peak [{c['unit']}]", pk["model"], pk["reference"], f"±{100 * peak_tol:g} %"))
    rows += _failing_pulse_rows(name, c.get("pulse", {}), peak_tol, delta_v_tol, crush_tol, time_tol)
    if error_max is not None and c["seed 000 error (Eq. 24)"] > error_max:
        rows.append(_row(name, f"seed 000 error [{c['unit']}]", c["seed 000 error (Eq. 24)"], 0.0,
                         f"<= {error_max:g}"))
    return rows


def _failing_pulse_rows(name: str, p: dict, peak_tol: float | None, delta_v_tol: float | None,
                        crush_tol: float | None, time_tol: float | None) -> list[tuple]:
    """The table rows of the pulse figures ``p`` (peak, Δv, crush, time to zero velocity) that miss their tolerance."""
    rows = []
    for key, tol, relative in (("peak [g]", peak_tol, True), ("delta-v [m/s]", delta_v_tol, True),
                               ("dynamic crush [m]", crush_tol, True),
                               ("time to zero velocity [s]", time_tol, False)):
        if tol is None or key not in p:
            continue
        fm, fr = p[key]["model"], p[key]["reference"]
        allowed = tol * abs(fr) if relative else tol
        if math.isnan(fm) != math.isnan(fr) or (not math.isnan(fr) and abs(fm - fr) > allowed):
            rows.append(_row(name, key, fm, fr, f"±{100 * tol:g} %" if relative else f"±{tol:g}"))
    return rows


def _fail(model: dict[str, Trace], reference: dict[str, Trace], mapping: dict[str, str], comparison: dict[str, dict],
          failing: list[str], rows: list[tuple], plot_dir: str | Path | None, cfc: int | None) -> NoReturn:
    """Draw the overlay of each failing channel and raise the AssertionError with the table of ``rows``."""
    out = Path(plot_dir) if plot_dir is not None else _caller_dir()
    plots = [plot_overlays.plot_overlay(metrics.pick_channel(model, n, "model"),
                                        metrics.pick_channel(reference, mapping[n], "reference"),
                                        out / f"mismatch_{metrics.slug(n)}.png", cfc=cfc,
                                        scores=comparison[n]["ISO 18571"]) for n in failing]
    raise AssertionError(f"{len(failing)} of {len(comparison)} channel(s) do not match the reference:\n"
                         + _format(rows) + "\noverlay plots: " + ", ".join(str(p) for p in plots))
