"""Crash signal processing: SAE J211 CFC filtering, integration, pulse figures."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

G = 9.80665  # standard gravity [m/s^2]
CFC_CLASSES = (60, 180, 600, 1000)
LOW_PASS_CLASSES = (10, 20, 30)  # the same design below CFC60 (not J211 channel classes): an objective's smoothing
OLC_FREE_FLIGHT = 0.065  # [m]
OLC_TOTAL = 0.300  # free flight 65 mm + restraint phase 235 mm [m]


def _check_dt(dt: float) -> float:
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive finite time step, got {dt!r}")
    return float(dt)


def _finite(x: ArrayLike, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


def cfc_coefficients(cfc: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """SAE J211 2-pole Butterworth coefficients (b, a), scipy convention a = [1, -b1, -b2]."""
    if cfc not in CFC_CLASSES + LOW_PASS_CLASSES:
        raise ValueError(f"unknown channel frequency class {cfc!r}; allowed: {LOW_PASS_CLASSES + CFC_CLASSES}")
    dt = _check_dt(dt)
    half = 2.0 * np.pi * cfc * 2.0775 * dt / 2.0  # wd*T/2
    if half >= np.pi / 2:
        raise ValueError(
            f"CFC{cfc} design frequency {2.0775 * cfc:.1f} Hz is not below the "
            f"Nyquist frequency {0.5 / dt:.1f} Hz of dt={dt}; use a smaller dt"
        )
    wa = np.tan(half)
    d = 1.0 + np.sqrt(2.0) * wa + wa**2
    a0 = wa**2 / d
    b1 = -2.0 * (wa**2 - 1.0) / d
    b2 = (-1.0 + np.sqrt(2.0) * wa - wa**2) / d
    return np.array([a0, 2.0 * a0, a0]), np.array([1.0, -b1, -b2])


def cfc_filter(x: ArrayLike, dt: float, cfc: int) -> np.ndarray:
    """Zero-phase SAE J211 CFC filter along axis 0 (1-D signal or channels as columns).

    The signal is extended at both ends by a point-symmetric (inverted mirror) copy of
    max(100, 3 cutoff periods) samples (at most len(x)-1), filtered forward and then
    backward with steady-state initial conditions, and the padding is cut off. The recursion is
    scipy's ``lfilter`` (direct form II transposed) compiled here: ``scipy.signal`` costs 0.6 s to import.
    """
    b, a = cfc_coefficients(cfc, dt)
    x = _finite(x, "x")
    if x.ndim == 0 or x.shape[0] < 1:
        raise ValueError("x must have at least one sample along axis 0")
    n = x.shape[0]
    npad = min(max(100, int(np.ceil(3.0 / (cfc * dt)))), n - 1)
    pre = 2.0 * x[0] - x[1 : npad + 1][::-1]
    post = 2.0 * x[-1] - x[n - 1 - npad : n - 1][::-1]
    xp = np.concatenate([pre, x, post], axis=0)
    y = _forward_backward(b, a, _steady_state(b, a), np.ascontiguousarray(xp.reshape(xp.shape[0], -1).T))
    return y.T.reshape(xp.shape)[npad : npad + n]


def _steady_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Initial filter state for a unit step (scipy's ``lfilter_zi`` for two poles)."""
    i_minus_a = np.array([[1.0 + a[1], -1.0], [a[2], 1.0]])  # I - companion(a).T
    return np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0])


@njit(cache=True)
def _forward_backward(b, a, zi, rows):  # pragma: no cover  (compiled)
    out = np.empty_like(rows)
    for r in range(rows.shape[0]):
        x = rows[r]
        m = x.shape[0]
        fwd = np.empty(m)
        z0, z1 = zi[0] * x[0], zi[1] * x[0]
        for k in range(m):
            y = z0 + b[0] * x[k]
            z0 = z1 + x[k] * b[1] - y * a[1]
            z1 = x[k] * b[2] - y * a[2]
            fwd[k] = y
        z0, z1 = zi[0] * fwd[m - 1], zi[1] * fwd[m - 1]
        for k in range(m - 1, -1, -1):
            y = z0 + b[0] * fwd[k]
            z0 = z1 + fwd[k] * b[1] - y * a[1]
            z1 = fwd[k] * b[2] - y * a[2]
            out[r, k] = y
    return out


def _cumulative_trapezoid(y: np.ndarray, x: np.ndarray | None = None, dx: float = 1.0, axis: int = 0,
                         initial: float = 0.0) -> np.ndarray:
    """Cumulative trapezoidal integral along ``axis`` starting at ``initial`` (numpy only: scipy.integrate
    costs half a second to import)."""
    y = np.moveaxis(np.asarray(y, dtype=float), axis, 0)
    d = dx if x is None else np.diff(np.asarray(x, dtype=float)).reshape((-1,) + (1,) * (y.ndim - 1))
    res = np.cumsum(d * (y[1:] + y[:-1]) / 2.0, axis=0)
    res = np.concatenate([np.full((1,) + y.shape[1:], initial), res], axis=0)
    return np.moveaxis(res, 0, axis)


def integrate(a: ArrayLike, dt: float, v0: float = 0.0) -> np.ndarray:
    """Cumulative trapezoidal integral along axis 0, same length as a, starting at v0."""
    return v0 + _cumulative_trapezoid(_finite(a, "a"), dx=_check_dt(dt), axis=0, initial=0.0)


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float:
    """First time y reaches level (linear interpolation), NaN if never."""
    hit = y >= level if rising else y <= level
    if not hit.any():
        return np.nan
    i = int(np.argmax(hit))
    if i == 0:
        return float(t[0])
    frac = (level - y[i - 1]) / (y[i] - y[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def pulse_figures(t: ArrayLike, a: ArrayLike, v0: float, dt: float | None = None) -> dict:
    """Crash pulse figures of a frontal impact (a [m/s^2] in travel direction, t [s]).

    The vehicle moves at +v0 [m/s] toward the barrier at t[0]; deceleration is negative.
    t may start before the impact (t < 0, steady pre-impact motion); displacements are
    then measured from t = 0.
    Integration uses the time vector t, or the uniform step dt if given. a is not filtered.

    OLC (occupant load criterion, Kuebler et al.): a free occupant keeps v0 until its
    displacement relative to the vehicle, d(t) = integral of (v0 - v), reaches 65 mm at
    t1. It then decelerates at a constant OLC so that at t2 it has the vehicle velocity
    and a relative displacement of 300 mm. For a trial t2, OLC = (v0 - v(t2)) / (t2 - t1)
    and the relative displacement gained after t1 is d(t2) - d(t1) - (v0 - v(t2))(t2 - t1)/2.
    The first t2 at which that reaches 235 mm is found by scanning the samples for the
    sign change and refining with Brent's method on linearly interpolated v and d.
    OLC is NaN if 65 mm or 300 mm is not reached within the trace.

    ``v0 = 0``: a vehicle standing at t[0] (the struck vehicle of a two-vehicle test). Its peak,
    time of peak and delta-v (the largest speed it reaches, |v| max) are given; the figures that
    presuppose motion toward a barrier (time to zero velocity, dynamic crush, rebound, OLC) are NaN.
    """
    t = _finite(t, "t")
    a = _finite(a, "a")
    if t.ndim != 1 or t.shape != a.shape or t.size < 2:
        raise ValueError("t and a must be 1-D arrays of equal length >= 2")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    if not np.isfinite(v0) or v0 < 0:
        raise ValueError(f"v0 must be a positive initial velocity (or 0 for a standing vehicle), got {v0!r}")
    step = {"x": t} if dt is None else {"dx": _check_dt(dt)}

    def cum(y: np.ndarray) -> np.ndarray:
        return _cumulative_trapezoid(y, initial=0.0, **step)

    v = v0 + cum(a)
    x = cum(v)
    d = cum(v0 - v)
    if t[0] < 0:
        x, d = x - np.interp(0.0, t, x), d - np.interp(0.0, t, d)
    i_peak = int(np.argmin(a))
    if v0 == 0:
        nan = float("nan")
        return {"peak [g]": float(a[i_peak] / G), "time of peak [s]": float(t[i_peak]),
                "delta-v [m/s]": float(np.abs(v).max()), "time to zero velocity [s]": nan,
                "dynamic crush [m]": nan, "rebound velocity [m/s]": nan, "OLC [g]": nan}
    t0v = _first_crossing(t, v, 0.0, rising=False)
    rebound = 0.0 if np.isnan(t0v) else max(0.0, -float(v[t >= t0v].min()))
    return {
        "peak [g]": float(a[i_peak] / G),
        "time of peak [s]": float(t[i_peak]),
        "delta-v [m/s]": float(v0 - v.min()),
        "time to zero velocity [s]": t0v,
        "dynamic crush [m]": float(x.max()),
        "rebound velocity [m/s]": rebound,
        "OLC [g]": _olc(t, v, d, v0),
    }


def _olc(t: np.ndarray, v: np.ndarray, d: np.ndarray, v0: float) -> float:
    t1 = _first_crossing(t, d, OLC_FREE_FLIGHT, rising=True)
    if np.isnan(t1):
        return np.nan
    d1 = float(np.interp(t1, t, d))

    def gap(t2):
        dv = v0 - np.interp(t2, t, v)
        return np.interp(t2, t, d) - d1 - dv * (t2 - t1) / 2.0 - (OLC_TOTAL - OLC_FREE_FLIGHT)

    after = np.flatnonzero(t > t1)
    hit = after[gap(t[after]) >= 0.0]
    if hit.size == 0:
        return np.nan
    lo, hi = max(t1, float(t[hit[0] - 1])), float(t[hit[0]])
    while True:  # bisection to the last bit (gap(lo) < 0 <= gap(hi)); scipy.optimize costs 0.3 s to import
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        lo, hi = (lo, mid) if gap(mid) >= 0.0 else (mid, hi)
    t2 = hi
    return float((v0 - np.interp(t2, t, v)) / (t2 - t1) / G)


def resample(t: ArrayLike, x: ArrayLike, dt_new: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of x (along axis 0) onto a uniform grid from t[0] to t[-1]."""
    t = _finite(t, "t")
    x = _finite(x, "x")
    dt_new = _check_dt(dt_new)
    if t.ndim != 1 or x.shape[0] != t.size or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing, 1-D, matching x along axis 0")
    n = int(np.floor((t[-1] - t[0]) / dt_new * (1.0 + 1e-12))) + 1
    t_new = np.minimum(t[0] + dt_new * np.arange(n), t[-1])
    from scipy.interpolate import make_interp_spline
    return t_new, make_interp_spline(t, x, k=1, axis=0)(t_new)
