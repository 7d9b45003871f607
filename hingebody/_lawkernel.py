"""Compiled (numba) element loops of :class:`hingebody.laws.LawBank`: one hinge DOF at a time.

``S`` holds the bank's scalar parameters, one row each (see the ``K_``.. row numbers below),
``R`` its loading curves as ramps (positive x_i, dk_i; negative x_i, dk_i); ``law[j]`` is the
DOF whose law applies to element ``j`` of the flat inputs. The engine calls these a few thousand times per
crash on some fifty DOFs, where numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TIE_TOL = 1e-9  # relative force difference below which a state counts as on the envelope
# rows of S
K, F0P, F0N, FREE, ELASTIC, MDENS, XD, KD, FB, XB, C, WIDTH, RP, RN, CP, KR, WY = range(17)  # C, CP: dead space −, +
# KR: a rebound law's unloading stiffness (0: the law unloads with K). Its state is not a plastic offset
# but the knee: the deformation where the hinge last left its loading curve (0 while virgin). WY: the
# virgin path's work up to x less the curve's area ∫₀ˣU (the elastic ramp's corner; constant past it).


@njit(cache=True)
def _env(u, f0, xs, dk):
    u = max(u, 0.0)
    f = f0
    for j in range(xs.size):
        if u > xs[j]:
            f += dk[j] * (u - xs[j])
    return f


@njit(cache=True)
def _env_slope(u, side, xs, dk):
    if not (u > 0.0 or (u == 0.0 and side > 0.0)):
        return 0.0
    s = 0.0
    for j in range(xs.size):
        if (u >= xs[j]) if side > 0.0 else (u > xs[j]):
            s += dk[j]
    return s


@njit(cache=True)
def _cap(u, side, env, env_slope, reach, fb, width):
    """Envelope capped at the break force ``fb``, fading to zero over ``width`` past ``reach``."""
    if not np.isfinite(fb):
        return env, env_slope
    fading = u > reach or (u == reach and side > 0.0)
    gone = u > reach + width or (u == reach + width and side > 0.0)
    cap = fb if u <= reach else fb * min(max(1.0 - (u - reach) / width, 0.0), 1.0)
    cap_slope = -fb / width if (fading and not gone) else 0.0
    if env < cap:
        return env, env_slope
    return cap, cap_slope


@njit(cache=True)
def _geometry(S, R, i, x):
    """(x_eff, lower, upper, trial deformation) of DOF ``i`` at ``x``."""
    c, cp, fb, width = S[C, i], S[CP, i], S[FB, i], S[WIDTH, i]
    xe = x - min(max(x, -c), cp)
    xt = x - cp if S[FREE, i] else xe
    upper = _cap(xe, 0.0, _env(xe, S[F0P, i], R[0, i], R[1, i]), 0.0, S[RP, i], fb, width)[0]
    if S[FREE, i]:
        lower = 0.0
    elif S[ELASTIC, i]:
        lower = -np.inf
    else:
        lower = -_cap(-xe, 0.0, _env(-xe, S[F0N, i], R[2, i], R[3, i]), 0.0, S[RN, i], fb, width)[0]
    return xe, lower, upper, xt


@njit(cache=True)
def _area(u, f0, xs, dk):
    """∫₀ᵘ of the curve (its ramps)."""
    a = f0 * u
    for j in range(xs.size):
        if u > xs[j]:
            a += 0.5 * dk[j] * (u - xs[j]) ** 2
    return a


@njit(cache=True)
def _knee(S, R, i, xp):
    """A rebound law's knee: its force on the curve and the unloading slope, KR but no softer than the
    secant to the origin (a crushed member springs back at most to where it was uncrushed) and than
    F²/2W (it gives back at most the work W that took it to the knee along its curve)."""
    fk = _cap(xp, 0.0, _env(xp, S[F0P, i], R[0, i], R[1, i]), 0.0, S[RP, i], S[FB, i], S[WIDTH, i])[0]
    work = _area(xp, S[F0P, i], R[0, i], R[1, i]) + S[WY, i]
    return fk, max(S[KR, i], fk / xp, fk * fk / (2.0 * max(work, 1e-300)))


@njit(cache=True)
def _trial(S, R, i, xt, xp, over, side):
    """(trial force, capped by the loading curve?, the elastic line's slope). The present law:
    K·(xt − xp). A rebound law past its knee xp: from the knee's force on the curve, the knee's slope
    back towards the origin (uncapped: an unloaded hinge may carry more than the virgin curve at that
    deformation), K beyond."""
    k = S[K, i]
    if S[KR, i] == 0.0 or xp <= 0.0:
        return k * (xt - xp) + over, True, k
    fk, kr = _knee(S, R, i, xp)
    if xt < xp or (xt == xp and side < 0.0):
        return fk + kr * (xt - xp) + over, False, kr
    return fk + k * (xt - xp) + over, True, k


@njit(cache=True)
def _engaged(S, i, x):
    """Outside the dead space (−C to CP)."""
    return x > S[CP, i] or x < -S[C, i]


@njit(cache=True)
def _damped(S, i, x, broken):
    """Does the structural damper act? Outside the dead space, or everywhere for free-negative
    laws, whose trial force stays negative in the gap."""
    return not broken and (S[FREE, i] != 0.0 or _engaged(S, i, x))


@njit(cache=True)
def _over(S, i, x, v, broken, scale, cs):
    """Structural damper's force (unscaled)."""
    return cs * v / scale if _damped(S, i, x, broken) else 0.0


@njit(cache=True)
def _spring(S, R, i, x, xp, broken, over):
    if broken:
        return 0.0
    xe, lower, upper, xt = _geometry(S, R, i, x)
    trial, capped, _ = _trial(S, R, i, xt, xp, over, 1.0)
    f = max(trial, lower)
    if capped:
        f = min(f, upper)
    f += S[KD, i] * max(xe - S[XD, i], 0.0)
    if S[MDENS, i]:
        f -= S[KD, i] * max(-xe - S[XD, i], 0.0)
    return f


@njit(cache=True)
def _total(S, R, i, x, v, xp, broken, scale, damping, cs):
    fs = scale * _spring(S, R, i, x, xp, broken, _over(S, i, x, v, broken, scale, cs))
    fd = damping * v if (_engaged(S, i, x) and not broken) else 0.0
    if S[FREE, i]:
        return max(fs + fd, 0.0) if fs > 0.0 else 0.0
    return fs + fd


@njit(cache=True)
def _outside(S: np.ndarray, i: int, x: float, side: float, free: bool) -> bool:
    """Is ``x`` outside the dead space on the side that counts (that of ``x``, at 0 that of ``side``)?"""
    forward = x > 0.0 or (x == 0.0 and side > 0.0)
    d = S[CP, i] if forward else S[C, i]
    u = x if forward else -x
    return u > d or (u == d and d > 0.0 and (side > 0.0 if forward else side < 0.0)) or d == 0.0 or free


@njit(cache=True)
def _envelope_slopes(S: np.ndarray, R: np.ndarray, i: int, xe: float, side: float, free: bool,
                     elastic: bool) -> tuple[float, float]:
    """Slopes of the capped upper and lower envelopes at ``xe`` on side ``side`` (0 for no lower one)."""
    fb, width = S[FB, i], S[WIDTH, i]
    du = _cap(xe, side, _env(xe, S[F0P, i], R[0, i], R[1, i]), _env_slope(xe, side, R[0, i], R[1, i]),
              S[RP, i], fb, width)[1]
    dl = 0.0
    if not (free or elastic):
        dl = _cap(-xe, -side, _env(-xe, S[F0N, i], R[2, i], R[3, i]), _env_slope(-xe, -side, R[2, i], R[3, i]),
                  S[RN, i], fb, width)[1]
    return du, dl


@njit(cache=True)
def _on_envelope(trial: float, capped: bool, line: float, upper: float, lower: float, du: float, dl: float,
                 side: float, elastic: bool) -> tuple[bool, bool]:
    """Does the piece on side ``side`` follow the upper envelope, the lower one? ``line``: the elastic
    line's slope, ``du``, ``dl``: the envelopes'."""
    tie = TIE_TOL * (abs(trial) + 1.0)  # a state committed onto the envelope sits on it to round-off
    on_upper = capped and (trial > upper + tie or (abs(trial - upper) <= tie and side * (line - du) > 0.0))
    on_lower = (not on_upper and not elastic
                and (trial < lower - tie or (abs(trial - lower) <= tie and side * (line - dl) < 0.0)))
    return on_upper, on_lower


@njit(cache=True)
def _densified(S: np.ndarray, i: int, xe: float, side: float, slope: float) -> float:
    """``slope`` plus the densification's stiffness where it acts at ``xe`` on side ``side`` (and where
    it is mirrored on the negative side)."""
    xd = S[XD, i]
    if (xe >= xd) if side > 0.0 else (xe > xd):
        slope += S[KD, i]
    if S[MDENS, i] and ((-xe > xd) if side > 0.0 else (-xe >= xd)):
        slope += S[KD, i]
    return slope


@njit(cache=True)
def _piece(S, R, i, x, xp, broken, side, over):
    """Slope of the spring force's piece at ``x`` on side ``side``; is it the elastic line?"""
    free, elastic = S[FREE, i] != 0.0, S[ELASTIC, i] != 0.0
    outside = _outside(S, i, x, side, free)
    xe, lower, upper, xt = _geometry(S, R, i, x)
    trial, capped, line = _trial(S, R, i, xt, xp, over, side)  # line: the elastic line's slope on this side
    du, dl = _envelope_slopes(S, R, i, xe, side, free, elastic)
    on_upper, on_lower = _on_envelope(trial, capped, line, upper, lower, du, dl, side, elastic)
    slope = _densified(S, i, xe, side, du if on_upper else (dl if on_lower else line))
    active = not broken and outside
    return (slope if active else 0.0), (active and not on_upper and not on_lower)


@njit(cache=True)
def spring_force(S, R, law, x, xp, broken, over):
    out = np.empty(x.size)
    for j in range(x.size):
        out[j] = _spring(S, R, law[j], x[j], xp[j], broken[j], over[j])
    return out


@njit(cache=True)
def structural(S, R, law, x, v, broken, scale, cs):
    out = np.empty(x.size)
    for j in range(x.size):
        out[j] = _over(S, law[j], x[j], v[j], broken[j], scale[j], cs[j])
    return out


@njit(cache=True)
def force(S, R, law, x, v, xp, broken, scale, damping, cs):
    out = np.empty(x.size)
    for j in range(x.size):
        out[j] = _total(S, R, law[j], x[j], v[j], xp[j], broken[j], scale[j], damping[j], cs[j])
    return out


@njit(cache=True)
def linearize(S, R, law, x, v, xp, broken, scale, damping, side, cs):
    b, a, c = np.empty(x.size), np.empty(x.size), np.empty(x.size)
    for j in range(x.size):
        i = law[j]
        over = _over(S, i, x[j], v[j], broken[j], scale[j], cs[j])
        f0 = _spring(S, R, i, x[j], xp[j], broken[j], over)
        bj, elastic = _piece(S, R, i, x[j], xp[j], broken[j], side[j], over)
        engaged = _engaged(S, i, x[j]) and not broken[j]
        total = scale[j] * f0 + (damping[j] * v[j] if engaged else 0.0)
        off = S[FREE, i] != 0.0 and (f0 <= 0.0 or total < 0.0)
        csj = cs[j] if (elastic and _damped(S, i, x[j], broken[j]) and not off) else 0.0  # acts on this piece
        if off:
            b[j], a[j] = 0.0, 0.0
        else:
            b[j] = scale[j] * bj
            a[j] = scale[j] * f0 - b[j] * x[j] - csj * v[j]
        c[j] = (damping[j] if (engaged and not off) else 0.0) + csj
    return b, a, c


@njit(cache=True)
def commit(S, R, law, x, xp, broken, over):
    new_xp, new_broken = np.empty(x.size), np.empty(x.size, dtype=np.bool_)
    for j in range(x.size):
        i = law[j]
        k = S[K, i]
        xe, lower, upper, xt = _geometry(S, R, i, x[j])
        trial, capped, _ = _trial(S, R, i, xt, xp[j], over[j], 1.0)
        n = xp[j]
        if S[KR, i] > 0.0:  # a rebound law: the knee follows the hinge along its curve
            if capped and trial > upper:
                n = xt
        else:
            if trial > upper:
                n = xt - (upper - over[j]) / k
            if trial < lower and not S[FREE, i] and not S[ELASTIC, i]:
                n = xt - (lower - over[j]) / k
        new_xp[j] = xp[j] if broken[j] else n
        let_go = xe >= S[RP, i] + S[WIDTH, i] or -xe >= S[RN, i] + S[WIDTH, i]
        new_broken[j] = broken[j] or let_go or abs(xe) >= S[XB, i]
    return new_xp, new_broken


@njit(cache=True)
def elastic_energy(S, R, law, x, xp, broken):
    out = np.empty(x.size)
    for j in range(x.size):
        i = law[j]
        if broken[j]:
            out[j] = 0.0
            continue
        xe, lower, upper, xt = _geometry(S, R, i, x[j])
        k, xd, kd = S[K, i], S[XD, i], S[KD, i]
        trial, capped, line = _trial(S, R, i, xt, xp[j], 0.0, -1.0)  # at the knee: its own line's side
        f = max(trial, lower)
        if capped:
            f = min(f, upper)
        if capped and S[KR, i] > 0.0 and xp[j] > 0.0:  # beyond the knee: its line up to it, the stiff one on
            fk, kr = _knee(S, R, i, xp[j])
            e = fk * fk / (2.0 * kr) + (f * f - fk * fk) / (2.0 * k)
        else:
            e = f * f / (2.0 * line)
        e += 0.5 * kd * max(xe - xd, 0.0) ** 2
        if S[MDENS, i]:
            e += 0.5 * kd * max(-xe - xd, 0.0) ** 2
        out[j] = e
    return out


@njit(cache=True)
def step_start(S, R, law, x, v, x_prev, xp, broken, scale, damping, cs, step):
    """The stepper's start of a step, fused: commit the state at ``x`` (as :func:`commit` with the
    structural force of :func:`structural`), the rate since ``x_prev``, the side of motion (the
    sign of the change, else of ``v``) and the linear piece at the deformation ``x + v·step``
    the rate predicts (:func:`linearize`). Returns (finite, xp, broken, rate, b, a, c); where
    ``x`` or ``v`` is not finite, (False, xp, broken, x, x, x, x) and nothing committed."""
    m = x.size
    for j in range(m):
        if not (np.isfinite(x[j]) and np.isfinite(v[j])):
            return False, xp, broken, x, x, x, x
    over = np.empty(m)
    for j in range(m):
        over[j] = _over(S, law[j], x[j], v[j], broken[j], scale[j], cs[j])
    new_xp, new_broken = commit(S, R, law, x, xp, broken, over)
    rate, side = np.empty(m), np.empty(m)
    for j in range(m):
        rate[j] = (x[j] - x_prev[j]) / step
        d = np.sign(x[j] - x_prev[j])
        side[j] = d if d != 0.0 else (-1.0 if v[j] < 0.0 else 1.0)
    ahead = np.empty(m)
    for j in range(m):
        ahead[j] = x[j] + v[j] * step
    b, a, c = linearize(S, R, law, ahead, v, new_xp, new_broken, scale, damping, side, cs)
    return True, new_xp, new_broken, rate, b, a, c


@njit(cache=True)
def mismatch(S, R, law, x, v, xp, broken, scale, damping, cs, b, a, c, rel_tol, force_scale):
    """The law's force at ``(x, v)``, where the linear piece ``b·x + a + c·v`` misses it by more
    than ``rel_tol·(|force| + force_scale) + 1e-9``, and how many miss (-1: ``x`` is not finite)."""
    f = force(S, R, law, x, v, xp, broken, scale, damping, cs)
    wrong = np.empty(x.size, dtype=np.bool_)
    count = 0
    for j in range(x.size):
        if not np.isfinite(x[j]):
            count = -1
        wrong[j] = abs(b[j] * x[j] + a[j] + c[j] * v[j] - f[j]) > rel_tol * (abs(f[j]) + force_scale[j]) + 1e-9
        if wrong[j] and count >= 0:
            count += 1
    return f, wrong, count


@njit(cache=True)
def changed(new, old, roundoff):
    """Flat indices where ``new`` differs from ``old`` by more than ``roundoff`` relative; elsewhere
    ``new`` takes the old value (in place)."""
    out = np.empty(new.size, dtype=np.int64)
    n = 0
    fn, fo = new.reshape(new.size), old.reshape(old.size)  # views
    for i in range(fn.size):
        if abs(fn[i] - fo[i]) <= roundoff * abs(fn[i]):
            fn[i] = fo[i]
        else:
            out[n] = i
            n += 1
    return out[:n]
