"""Model versus reference: error measures, ISO/TS 18571 rating, pulse figures side by side.

Measures are computed in SI units on the common time window of the two traces (the
reference up to its ``valid_until``), both linearly resampled onto one 10 kHz grid
as ISO/TS 18571 prescribes. Accelerations are
compared CFC60 filtered: a trace not yet filtered is filtered first.
"""

from __future__ import annotations

import contextlib
import re
from typing import Any

import numpy as np

from . import signals
from .errors import InputError, expect
from .readers import traces_from_result
from .result import CrashResult
from .trace import Trace

ISO_DT = 1e-4  # ISO/TS 18571 sample interval [s] (10 kHz)
ISO_CORRIDORS = (0.05, 0.5)  # ISO/TS 18571 inner and outer corridor half-widths, of the reference's max |y|
PULSE_KEYS = ("peak [g]", "time of peak [s]", "delta-v [m/s]", "time to zero velocity [s]",
              "dynamic crush [m]", "rebound velocity [m/s]", "OLC [g]")


def error_sum_abs(reference: np.ndarray, model: np.ndarray) -> float:
    """Seed 001 (Carvalho & Ambrósio) Eq. 2.1: f = sum_i sqrt((R_ref(i) - R_n(i))^2) = sum |Δ|
    over the N common samples, in the traces' unit (so it grows with the sample count)."""
    r, m = np.asarray(reference, dtype=float), np.asarray(model, dtype=float)
    if r.shape != m.shape:
        raise ValueError(f"reference and model differ in shape: {r.shape} and {m.shape}")
    return float(np.sum(np.sqrt((r - m) ** 2)))


def normalised_l2(t: np.ndarray, reference: np.ndarray, model: np.ndarray, f_norm: float | None = None) -> float:
    """Seed 000 (Fender et al.) Eq. 24: e = ||Δy||_2 / (T f_norm) with ||Δy||_2 = ∫_0^T (y - ŷ)^2 dt
    as the paper defines it (trapezoidal rule), T the window length and f_norm = max |y| of the
    reference unless given (Eq. 27: :func:`f_norm_eq27`). The unit is the traces' unit."""
    t, r, m = (np.asarray(a, dtype=float) for a in (t, reference, model))
    if not (t.shape == r.shape == m.shape) or t.size < 2:
        raise ValueError("t, reference and model must be 1-D of equal length >= 2")
    f = float(np.max(np.abs(r))) if f_norm is None else float(f_norm)
    if not f > 0:
        raise ValueError(f"f_norm must be positive, got {f!r} (the reference is zero)")
    d2 = (r - m) ** 2
    integral = float(np.sum(0.5 * (d2[1:] + d2[:-1]) * np.diff(t)))
    return integral / ((t[-1] - t[0]) * f)


def f_norm_eq27(peak: float, peaks: list[float]) -> float:
    """Seed 000 Eq. 27 normaliser for forces and displacements: sqrt(max_t |y_i| · max_j max_t |y_j|)."""
    return float(np.sqrt(abs(peak) * max(abs(p) for p in peaks)))


_jit_cached = False


def _cache_dtw_kernels() -> None:
    """dtwalign (used by the ISO magnitude score) compiles its numba kernels on every start,
    about 10 s of CPU; let numba keep them on disk. Best effort: any failure leaves it as is."""
    global _jit_cached
    if _jit_cached:
        return
    _jit_cached = True
    with contextlib.suppress(Exception):  # an optimisation only
        from dtwalign import backtrack, cost
        for module in (cost, backtrack):
            for f in vars(module).values():
                if hasattr(f, "enable_caching"):
                    f.enable_caching()


def iso18571(t: np.ndarray, reference: np.ndarray, model: np.ndarray) -> dict[str, float]:
    """ISO/TS 18571 rating (PyPI ``objective-rating-metrics``) of two curves on one 10 kHz grid."""
    _cache_dtw_kernels()
    from objective_rating_metrics.rating import ISO18571

    t = np.asarray(t, dtype=float)
    if t.size < 10 or abs(np.median(np.diff(t)) - ISO_DT) > 1e-3 * ISO_DT:
        raise ValueError("ISO/TS 18571 needs >= 10 samples at 10 kHz; resample first")
    rating = ISO18571(reference_curve=np.column_stack([t, reference]),
                      comparison_curve=np.column_stack([t, model]), dt=ISO_DT)
    return {"corridor": float(rating.corridor_rating()), "phase": float(rating.phase_rating()),
            "magnitude": float(rating.magnitude_rating()), "slope": float(rating.slope_rating()),
            "overall R": float(rating.overall_rating())}


def _same_quantity(model: Trace, reference: Trace) -> None:
    if model.quantity != reference.quantity:
        raise InputError(f"model channel {model.name!r} ({model.quantity} [{model.unit}]) and reference channel "
                         f"{reference.name!r} ({reference.quantity} [{reference.unit}]) measure different "
                         "quantities", key=model.name)


def prepare(model: Trace, reference: Trace, cfc: int | None = 60) -> tuple[Trace, Trace]:
    """Both traces in SI and in the model's frame (:meth:`.Trace.in_model_frame`), cut to their valid
    parts, accelerations CFC filtered when not yet filtered."""
    _same_quantity(model, reference)
    out = []
    for tr in (model, reference):
        tr = tr.valid().to_si().in_model_frame()
        if cfc and tr.quantity == "acceleration" and tr.filter_class is None:
            tr = tr.filtered(cfc)
        out.append(tr)
    return out[0], out[1]


def uniform_grid(start: float, end: float, dt: float = ISO_DT) -> np.ndarray:
    """``start``, ``start + dt``, … up to ``end`` (to round-off)."""
    return start + dt * np.arange(int(np.floor((end - start) / dt * (1 + 1e-12))) + 1)


def on_common_grid(model: Trace, reference: Trace, dt: float = ISO_DT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, model, reference)`` on one uniform grid over the common window."""
    start = max(model.time[0], reference.time[0])
    end = min(model.time[-1], reference.time[-1])
    if end - start < 10 * dt:
        raise InputError(f"model ({model.time[0]:g} to {model.time[-1]:g} s) and reference "
                         f"({reference.time[0]:g} to {reference.time[-1]:g} s) overlap by less than "
                         f"{10 * dt:g} s", key=f"{model.name} = {reference.name}")
    t = uniform_grid(start, end, dt)
    return t, np.interp(t, model.time, model.values), np.interp(t, reference.time, reference.values)


def pulse_side_by_side(model: Trace, reference: Trace, v0_model: float,
                       v0_reference: float | None = None) -> dict[str, dict[str, float]]:
    """:func:`hingebody.signals.pulse_figures` of both (SI accelerations, each over its valid span
    and from its own impact speed [m/s]), per figure ``{"model", "reference", "difference"}``."""
    pm = signals.pulse_figures(model.time, model.values, v0_model)
    pr = signals.pulse_figures(reference.time, reference.values, v0_model if v0_reference is None else v0_reference)
    return {k: {"model": pm[k], "reference": pr[k], "difference": pm[k] - pr[k]} for k in PULSE_KEYS}


def compare_traces(model: Trace, reference: Trace, *, v0: float | None = None, cfc: int | None = 60,
                   f_norm: float | None = None) -> dict:
    """All measures of one model channel against one reference channel (see :func:`compare`)."""
    m, r = prepare(model, reference, cfc)
    t, ym, yr = on_common_grid(m, r)
    out: dict[str, Any] = {
        "model": model.name, "reference": reference.name, "quantity": m.quantity, "unit": m.unit,
        "filter": m.filter_class if m.filter_class == r.filter_class else f"{m.filter_class} / {r.filter_class}",
        "window [s]": (float(t[0]), float(t[-1])), "samples": int(t.size),
        "model span [s]": (float(m.time[0]), float(m.time[-1])),
        "reference span [s]": (float(r.time[0]), float(r.time[-1])),
        "ISO 18571": iso18571(t, yr, ym),
        "seed 001 error (Eq. 2.1)": error_sum_abs(yr, ym),
        "seed 000 error (Eq. 24)": normalised_l2(t, yr, ym, f_norm),
        "peak": {"model": _peak(ym), "reference": _peak(yr), "difference": _peak(ym) - _peak(yr)},
    }
    speed_m = _first(v0, _speed(model), _speed(reference))
    if m.quantity == "acceleration" and speed_m:
        speed_r = _first(v0, _speed(reference), speed_m) or 0.0  # never None: speed_m is not
        out["impact speed [m/s]"] = {"model": float(speed_m), "reference": float(speed_r)}
        out["pulse"] = pulse_side_by_side(m, r, float(speed_m), float(speed_r))
    if r.source.get("frame") != reference.source.get("frame"):
        out["reference sign"] = "negated from SAE J211 (y right, z down) into the model's frame (y left, z up)"
    if r.time[-1] < m.time[-1] - 1e-9:
        out["note"] = (f"reference ends at {r.time[-1] * 1e3:.1f} ms, before the model ({m.time[-1] * 1e3:.1f} ms): "
                       f"compared up to {t[-1] * 1e3:.1f} ms only")
    return out


def _speed(trace: Trace) -> float | None:
    """The trace's recorded impact speed [m/s] (0 for a standing vehicle), None if it has none."""
    v = trace.source.get("impact speed [m/s]")
    return None if v is None else float(v)


def _first(*values: float | None) -> float | None:
    return next((v for v in values if v is not None), None)


def _peak(y: np.ndarray) -> float:
    """The value of largest magnitude (keeps its sign)."""
    return float(y[int(np.argmax(np.abs(y)))])


def pick_channel(traces: dict[str, Trace], key: str, what: str = "") -> Trace:
    """``traces[key]``, else the one trace whose name matches ``key`` without its ``[unit]``,
    whose EV5 number matches (``"93"`` = ``"093"``) or whose description matches; InputError if none."""
    if key in traces:
        return traces[key]
    bare = re.sub(r"\s*\[[^\[\]]*\]\s*$", "", key).strip()
    hits = [tr for n, tr in traces.items() if bare in (n, n.lstrip("0")) or
            bare.lower() == tr.description.lower() or (bare.isdigit() and n == bare.zfill(3))]
    skipped = getattr(traces, "skipped", {})  # a reader's TraceSet: channels it could not read
    why = skipped.get(key) or (skipped.get(bare.zfill(3)) if bare.isdigit() else None)
    if not hits and why:
        raise InputError(f"{what} channel {key!r} could not be read: {why}", key=key)
    if len(hits) != 1:
        names = ", ".join(list(traces)[:8]) + (" …" if len(traces) > 8 else "")
        raise InputError(f"no {what} channel {key!r}" + (" (ambiguous)" if hits else "") + f"; have: {names}",
                         key=key)
    return hits[0]


def compare(model_traces, reference: dict[str, Trace], mapping: dict[str, str], *, v0: float | None = None,
            cfc: int | None = 60) -> dict[str, dict]:
    """Model channels against reference channels, each pair on its common window.

    Parameters
    ----------
    model_traces : dict of str to Trace, or CrashResult
    reference : dict of str to Trace
        What the readers return (:func:`hingebody.read_reference`).
    mapping : dict of str to str
        Model channel → reference channel (names, EV5 numbers or ISO-MME codes).
    v0 : float, optional
        Impact speed [m/s] for the pulse figures of both. Default: each trace's own recorded
        ``source["impact speed [m/s]"]``, else the other's; an NHTSA channel of a standing struck
        vehicle carries 0 and gets the figures of a standing vehicle (:func:`.signals.pulse_figures`).
    cfc : int or None
        SAE J211 class both sides are filtered to unless a trace carries one already; None: as recorded.

    Returns
    -------
    dict of str to dict
        Per model channel: ``"ISO 18571"`` (corridor, phase, magnitude, slope, overall R), the
        seed 001 error (Eq. 2.1) and seed 000 error (Eq. 24, SI units; force and displacement
        channels get the Eq. 27 normaliser over all mapped channels of their quantity), the peaks,
        and for accelerations ``"pulse"``: Δv, dynamic crush, time to zero velocity of both.

    Examples
    --------
    >>> golden = read_csv("tests/golden/gcm_ece_r33.csv")
    >>> a = "B_pillar_bot: acceleration x CFC60"
    >>> compare(golden, golden, {a: a})[a]["ISO 18571"]["overall R"]
    1.0
    """
    expect(model_traces, (dict, CrashResult), "model_traces")
    expect(reference, dict, "reference")
    expect(mapping, dict, "mapping")
    if not mapping:
        raise InputError("no channels to compare: give a mapping model_channel -> reference_channel")
    if not isinstance(model_traces, dict):
        model_traces = traces_from_result(model_traces)
    pairs = {m: (pick_channel(model_traces, m, "model"), pick_channel(reference, r, "reference"))
             for m, r in mapping.items()}
    for m, r in pairs.values():
        _same_quantity(m, r)
        _check_varies(r)
    peaks: dict[str, list[float]] = {}
    for _, r in pairs.values():
        if r.quantity in ("force", "displacement"):
            peaks.setdefault(r.quantity, []).append(float(np.max(np.abs(r.valid().to_si().values))))
    out = {}
    for name, (m, r) in pairs.items():
        f = None
        if r.quantity in peaks:
            f = f_norm_eq27(float(np.max(np.abs(r.valid().to_si().values))), peaks[r.quantity])
        out[name] = compare_traces(m, r, v0=v0, cfc=cfc, f_norm=f)
    return out


def _check_varies(reference: Trace) -> None:
    """InputError for a reference channel that is constant (all zero, or a dead sensor) over its valid part."""
    v = reference.valid().values
    if v.size and not np.all(np.isfinite(v)):
        raise InputError(f"reference channel {reference.name!r} holds NaN or infinite values", key=reference.name)
    if v.size and np.ptp(v) <= 1e-12 * max(float(np.max(np.abs(v))), 1e-300):
        what = "all zero" if not np.any(v) else f"constant ({v[0]:g} {reference.unit})"
        raise InputError(f"reference channel {reference.name!r} is {what} over its valid part: a dead or unplugged "
                         "channel gives nothing to compare with; allowed: a channel that varies", key=reference.name)


def format_table(comparison: dict[str, dict]) -> str:
    """The comparison as a text table: one row per channel, the compared window, ISO 18571 scores, the
    seed 001 (Eq. 2.1) and seed 000 (Eq. 24) errors in SI units, and model/reference pulse figures.
    A figure that is not defined prints as ``n/a`` and a note under the table says why."""
    w = max([13, *(len(n) for n in comparison)])
    wr = max([9, *(len(c["reference"]) for c in comparison.values())])
    head = (f"{'model channel':<{w}} {'reference':<{wr}} {'window [ms]':>13} {'R':>5} {'corr':>5} {'phase':>5}"
            f" {'magn':>5} {'slope':>5} {'Eq2.1':>9} {'Eq24':>9} {'peak m/r [g]':>13} {'t(v=0) m/r [ms]':>15}"
            f" {'crush m/r [m]':>13}")
    lines, notes = [head, "-" * len(head)], []
    for name, c in comparison.items():
        s = c["ISO 18571"]
        t0, t1 = c["window [s]"]
        short = "*" if c.get("note") else " "
        row = (f"{name:<{w}} {c['reference']:<{wr}} {f'{t0 * 1e3:.0f}-{t1 * 1e3:.0f}{short}':>13}"
               f" {_f(s['overall R'], '5.3f')} {_f(s['corridor'], '5.3f')} {_f(s['phase'], '5.3f')}"
               f" {_f(s['magnitude'], '5.3f')} {_f(s['slope'], '5.3f')} {_f(c['seed 001 error (Eq. 2.1)'], '9.3g')}"
               f" {_f(c['seed 000 error (Eq. 24)'], '9.3g')}")
        p = c.get("pulse")
        if p:
            row += (f" {_mr(p, 'peak [g]'):>13} {_mr(p, 'time to zero velocity [s]', 1e3):>15}"
                    f" {_mr(p, 'dynamic crush [m]', fmt='.3f'):>13}")
            for key, why in (("time to zero velocity [s]", "the velocity does not reach zero within the trace"),):
                for side in ("model", "reference"):
                    if not np.isfinite(p[key][side]):
                        notes.append(f"{name}: {side} t(v=0) n/a: {why}")
        if c.get("note"):
            notes.append(f"* {name}: {c['note']}")
        lines.append(row)
    return "\n".join(lines + notes)


def _f(v: float, fmt: str) -> str:
    """``v`` formatted, or ``n/a`` right-aligned in the same width when it is not a finite number."""
    width = int(fmt.split(".")[0] or 0)
    return f"{v:{fmt}}" if np.isfinite(v) else f"{'n/a':>{width}}"


def _mr(p: dict, key: str, f: float = 1.0, fmt: str = ".1f") -> str:
    m, r = (p[key][k] * f for k in ("model", "reference"))
    return f"{_f(m, fmt)}/{_f(r, fmt)}"


def slug(text: str) -> str:
    """``text`` as a file name: every run of characters other than letters, digits, ``.``, ``_`` and
    ``-`` one ``_``, none at the ends (``"channel"`` when nothing is left).

    Examples
    --------
    >>> slug("B_pillar_bot: acceleration x CFC60 [g]")
    'B_pillar_bot_acceleration_x_CFC60_g'
    """
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "channel"
