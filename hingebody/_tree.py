"""Compiled (numba) kinematics of a kinematic tree on its joint coordinates, no exudyn.

The tree engine (:mod:`hingebody.engine`, ``engine="tree"``) solves the crash on minimal
coordinates: exudyn's ``ObjectKinematicTree`` with one joint coordinate per hinge DOF. This
module evaluates, from the tree's coordinates ``q`` (and rates, accelerations), what the engine
needs and exudyn's tree does not give cheaply:

- the link frames (rotation ``R``, origin ``o``), angular and origin velocities and
  accelerations, by the forward recursion of exudyn's convention: a link's frame is its
  parent's frame, then its joint transformation ``(RJ, pJ)``, then the joint's motion (rotation
  about, or translation along, local axis x, y or z of the joint frame);
- the deformation and rate of a spring between two link points along an axis fixed in the
  first link (what exudyn's ``MarkerBodiesRelativeTranslationCoordinate`` gives for rigid
  bodies), and its generalized force ``-f·∂x/∂q`` on the tree coordinates (exact gradient, so
  the spring's work equals the generalized force's);
- the recorded states as body poses in exudyn's Euler-parameter coordinates (position, e0..e3,
  and their rates), so that :func:`hingebody._kinematics.history` gives every trace with the
  same formulas as on the redundant engine.

Joint types: 0, 1, 2 revolute about local x, y, z; 3, 4, 5 prismatic along local x, y, z.
A link's parent has a smaller index (-1: ground).
"""

from __future__ import annotations

import numpy as np
from numba import njit

PRISMATIC = 3  # joint types from 3 on slide


@njit(cache=True)
def frames(q, qt, qtt, jtype, parent, RJ, pJ, R, o, w, v, al, a, u):
    """Link frames, velocities and accelerations (``qtt`` of size 0: none) into ``R`` (links, 3,
    3), ``o``, ``w``, ``v``, ``al``, ``a`` (links, 3) and the global joint axes into ``u``."""
    n = q.size
    acc = qtt.size > 0
    B = np.empty((3, 3))
    Rp = np.empty((3, 3))
    op, wp, vp, alp, ap = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    r = np.empty(3)
    for i in range(n):
        p = parent[i]
        if p >= 0:
            Rp[:, :] = R[p]
            op[:], wp[:], vp[:] = o[p], w[p], v[p]
            if acc:
                alp[:], ap[:] = al[p], a[p]
        else:
            Rp[:, :] = 0.0
            Rp[0, 0] = Rp[1, 1] = Rp[2, 2] = 1.0
            op[:], wp[:], vp[:], alp[:], ap[:] = 0.0, 0.0, 0.0, 0.0, 0.0
        for x in range(3):
            for y in range(3):
                B[x, y] = Rp[x, 0] * RJ[i, 0, y] + Rp[x, 1] * RJ[i, 1, y] + Rp[x, 2] * RJ[i, 2, y]
        k = jtype[i] % 3
        prism = jtype[i] >= PRISMATIC
        for x in range(3):
            u[i, x] = B[x, k]
            o[i, x] = op[x] + Rp[x, 0] * pJ[i, 0] + Rp[x, 1] * pJ[i, 1] + Rp[x, 2] * pJ[i, 2]
        if prism:
            for x in range(3):
                o[i, x] += u[i, x] * q[i]
            R[i] = B
        else:
            c, s = np.cos(q[i]), np.sin(q[i])
            k1, k2 = (k + 1) % 3, (k + 2) % 3
            for x in range(3):
                R[i, x, k] = B[x, k]
                R[i, x, k1] = c * B[x, k1] + s * B[x, k2]
                R[i, x, k2] = -s * B[x, k1] + c * B[x, k2]
        for x in range(3):
            r[x] = o[i, x] - op[x]
        wr = _cross(wp, r)
        for x in range(3):
            w[i, x] = wp[x] + (0.0 if prism else u[i, x] * qt[i])
            v[i, x] = vp[x] + wr[x] + (u[i, x] * qt[i] if prism else 0.0)
        if acc:
            wu = _cross(wp, (u[i, 0], u[i, 1], u[i, 2]))
            alr = _cross(alp, r)
            wwr = _cross(wp, wr)
            for x in range(3):
                if prism:
                    al[i, x] = alp[x]
                    a[i, x] = ap[x] + alr[x] + wwr[x] + u[i, x] * qtt[i] + 2.0 * wu[x] * qt[i]
                else:
                    al[i, x] = alp[x] + u[i, x] * qtt[i] + wu[x] * qt[i]
                    a[i, x] = ap[x] + alr[x] + wwr[x]


@njit(cache=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def _point(R, o, w, v, link, r):
    """Global position and velocity of the point ``r`` (local to ``link``; -1: ground, where
    ``r`` is global)."""
    if link < 0:
        return (r[0], r[1], r[2]), (0.0, 0.0, 0.0)
    rg = (R[link, 0, 0] * r[0] + R[link, 0, 1] * r[1] + R[link, 0, 2] * r[2],
          R[link, 1, 0] * r[0] + R[link, 1, 1] * r[1] + R[link, 1, 2] * r[2],
          R[link, 2, 0] * r[0] + R[link, 2, 1] * r[1] + R[link, 2, 2] * r[2])
    wr = _cross(w[link], rg)
    return ((o[link, 0] + rg[0], o[link, 1] + rg[1], o[link, 2] + rg[2]),
            (v[link, 0] + wr[0], v[link, 1] + wr[1], v[link, 2] + wr[2]))


@njit(cache=True)
def _axis(R, w, link, ax):
    """The axis ``ax`` (local to ``link``) in global coordinates and its rate."""
    if link < 0:
        return (ax[0], ax[1], ax[2]), (0.0, 0.0, 0.0)
    g = (R[link, 0, 0] * ax[0] + R[link, 0, 1] * ax[1] + R[link, 0, 2] * ax[2],
         R[link, 1, 0] * ax[0] + R[link, 1, 1] * ax[1] + R[link, 1, 2] * ax[2],
         R[link, 2, 0] * ax[0] + R[link, 2, 1] * ax[1] + R[link, 2, 2] * ax[2])
    return g, _cross(w[link], g)


@njit(cache=True)
def spring_state(R, o, w, v, link, local, axis, sign, s):
    """Deformation and rate of spring ``s``: ``sign·a0·(p1 - p0)`` with ``a0`` the axis of link 0."""
    p0, v0 = _point(R, o, w, v, link[s, 0], local[s, 0])
    p1, v1 = _point(R, o, w, v, link[s, 1], local[s, 1])
    a0, a0t = _axis(R, w, link[s, 0], axis[s])
    d = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
    dv = (v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2])
    x = a0[0] * d[0] + a0[1] * d[1] + a0[2] * d[2]
    xt = a0[0] * dv[0] + a0[1] * dv[1] + a0[2] * dv[2] + a0t[0] * d[0] + a0t[1] * d[1] + a0t[2] * d[2]
    return sign[s] * x, sign[s] * xt, p0, p1, a0, d


@njit(cache=True)
def read(q, qt, tree, springs, coord, csign, spring_of, work):
    """Deformation and rate of every DOF: ``csign[d]·q[coord[d]]`` for a tree coordinate, the spring
    ``spring_of[d]`` otherwise."""
    jtype, parent, RJ, pJ = tree
    link, local, axis, sign = springs
    R, o, w, v, al, a, u = work
    frames(q, qt, np.empty(0), jtype, parent, RJ, pJ, R, o, w, v, al, a, u)
    n = coord.size
    x, xt = np.empty(n), np.empty(n)
    for d in range(n):
        if coord[d] >= 0:
            x[d], xt[d] = csign[d] * q[coord[d]], csign[d] * qt[coord[d]]
        else:
            x[d], xt[d], _, _, _, _ = spring_state(R, o, w, v, link, local, axis, sign, spring_of[d])
    return x, xt


@njit(cache=True)
def forces(q, qt, b, a_, c, tree, springs, coord, csign, spring_of, work, out):
    """The generalized forces ``-f·∂x/∂q`` of every DOF's linear piece ``f = b·x + a + c·ẋ``."""
    jtype, parent, RJ, pJ = tree
    link, local, axis, sign = springs
    R, o, w, v, al, a, u = work
    frames(q, qt, np.empty(0), jtype, parent, RJ, pJ, R, o, w, v, al, a, u)
    out[:] = 0.0
    for d in range(coord.size):
        j = coord[d]
        if j >= 0:
            x, xt = csign[d] * q[j], csign[d] * qt[j]
            out[j] -= csign[d] * (b[d] * x + a_[d] + c[d] * xt)
            continue
        s = spring_of[d]
        x, xt, p0, p1, a0, dd = spring_state(R, o, w, v, link, local, axis, sign, s)
        f = sign[s] * (b[d] * x + a_[d] + c[d] * xt)
        # ∂x/∂q_j = sign·(a0·(J1_j - J0_j) + (Jw0_j × a0)·d)
        k = link[s, 1]
        while k >= 0:
            if jtype[k] >= PRISMATIC:
                g = u[k, 0] * a0[0] + u[k, 1] * a0[1] + u[k, 2] * a0[2]
            else:
                m = _cross((u[k, 0], u[k, 1], u[k, 2]), (p1[0] - o[k, 0], p1[1] - o[k, 1], p1[2] - o[k, 2]))
                g = m[0] * a0[0] + m[1] * a0[1] + m[2] * a0[2]
            out[k] -= f * g
            k = parent[k]
        k = link[s, 0]
        while k >= 0:
            if jtype[k] >= PRISMATIC:
                g = -(u[k, 0] * a0[0] + u[k, 1] * a0[1] + u[k, 2] * a0[2])
            else:
                uk = (u[k, 0], u[k, 1], u[k, 2])
                m = _cross(uk, (p0[0] - o[k, 0], p0[1] - o[k, 1], p0[2] - o[k, 2]))
                ua = _cross(uk, a0)
                g = -(m[0] * a0[0] + m[1] * a0[1] + m[2] * a0[2]) + ua[0] * dd[0] + ua[1] * dd[1] + ua[2] * dd[2]
            out[k] -= f * g
            k = parent[k]
    return out


@njit(cache=True)
def _euler_parameters(M):
    """Unit Euler parameters (e0 ≥ 0) of the rotation matrix ``M`` (Shepperd's method)."""
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    e = np.empty(4)
    if tr >= M[0, 0] and tr >= M[1, 1] and tr >= M[2, 2]:
        e[0] = 0.5 * np.sqrt(1.0 + tr)
        s = 0.25 / e[0]
        e[1], e[2], e[3] = (M[2, 1] - M[1, 2]) * s, (M[0, 2] - M[2, 0]) * s, (M[1, 0] - M[0, 1]) * s
    else:
        i = 0
        if M[1, 1] > M[i, i]:
            i = 1
        if M[2, 2] > M[i, i]:
            i = 2
        j, k = (i + 1) % 3, (i + 2) % 3
        e[i + 1] = 0.5 * np.sqrt(1.0 + M[i, i] - M[j, j] - M[k, k])
        s = 0.25 / e[i + 1]
        e[0] = (M[k, j] - M[j, k]) * s
        e[j + 1] = (M[j, i] + M[i, j]) * s
        e[k + 1] = (M[k, i] + M[i, k]) * s
        if e[0] < 0.0:
            e[:] = -e
    return e


@njit(cache=True)
def _gt(e, x):
    """``Gᵀ·x / 4`` with exudyn's global G of the unit Euler parameters ``e``: the parameter rate of
    the global angular velocity ``x`` (or the acceleration part of the angular acceleration)."""
    e0, e1, e2, e3 = e[0], e[1], e[2], e[3]
    return (0.5 * (-e1 * x[0] - e2 * x[1] - e3 * x[2]),
            0.5 * (e0 * x[0] + e3 * x[1] - e2 * x[2]),
            0.5 * (-e3 * x[0] + e0 * x[1] + e1 * x[2]),
            0.5 * (e2 * x[0] - e1 * x[1] + e0 * x[2]))


@njit(cache=True)
def body_coordinates(q, qt, qtt, tree, body_link, body_rot, body_pos, work):
    """The recorded tree states as exudyn Euler-parameter body coordinates: per sample, 7 per body
    (CoG position, e0..e3) and their first and second time derivatives. A body sits on link
    ``body_link[k]`` with its frame ``body_rot[k]`` and CoG ``body_pos[k]`` in the link frame."""
    jtype, parent, RJ, pJ = tree
    R, o, w, v, al, a, u = work
    n, nb = q.shape[0], body_link.size
    X, Xt, Xtt = np.zeros((n, 7 * nb)), np.zeros((n, 7 * nb)), np.zeros((n, 7 * nb))
    M = np.empty((3, 3))
    for t in range(n):
        frames(q[t], qt[t], qtt[t], jtype, parent, RJ, pJ, R, o, w, v, al, a, u)
        for k in range(nb):
            lk = body_link[k]
            for x in range(3):
                for y in range(3):
                    M[x, y] = (R[lk, x, 0] * body_rot[k, 0, y] + R[lk, x, 1] * body_rot[k, 1, y]
                               + R[lk, x, 2] * body_rot[k, 2, y])
            rg = (R[lk, 0, 0] * body_pos[k, 0] + R[lk, 0, 1] * body_pos[k, 1] + R[lk, 0, 2] * body_pos[k, 2],
                  R[lk, 1, 0] * body_pos[k, 0] + R[lk, 1, 1] * body_pos[k, 1] + R[lk, 1, 2] * body_pos[k, 2],
                  R[lk, 2, 0] * body_pos[k, 0] + R[lk, 2, 1] * body_pos[k, 1] + R[lk, 2, 2] * body_pos[k, 2])
            wl, all_ = w[lk], al[lk]
            wr = _cross(wl, rg)
            ar = _cross(all_, rg)
            wwr = _cross(wl, wr)
            e = _euler_parameters(M)
            et = _gt(e, wl)
            ett = _gt(e, all_)
            i = 7 * k
            for x in range(3):
                X[t, i + x] = o[lk, x] + rg[x]
                Xt[t, i + x] = v[lk, x] + wr[x]
                Xtt[t, i + x] = a[lk, x] + ar[x] + wwr[x]
            for x in range(4):
                X[t, i + 3 + x], Xt[t, i + 3 + x], Xtt[t, i + 3 + x] = e[x], et[x], ett[x]
    return X, Xt, Xtt


@njit(cache=True)
def _frame_of(R, link, rot, out):
    """``R[link]·rot`` into ``out``."""
    for x in range(3):
        for y in range(3):
            out[x, y] = R[link, x, 0] * rot[0, y] + R[link, x, 1] * rot[1, y] + R[link, x, 2] * rot[2, y]


_PAIRS = ((1, 2), (2, 0), (0, 1))  # the orientation equations: column i of frame 0 · column k of frame 1


@njit(cache=True)
def closure(q, tree, link, pos, rot, work, jacobian):
    """A loop closure locking the frame ``rot[0]`` at ``pos[0]`` of link ``link[0]`` to the frame
    ``rot[1]`` at ``pos[1]`` of ``link[1]``: the 6 equations (position difference, then
    ``f0[:, 1]·f1[:, 2]``, ``f0[:, 2]·f1[:, 0]``, ``f0[:, 0]·f1[:, 1]``) or, with ``jacobian``,
    their exact derivative (6, coordinates)."""
    jtype, parent, RJ, pJ = tree
    R, o, w, v, al, a, u = work
    n = q.size
    frames(q, np.zeros(n), np.empty(0), jtype, parent, RJ, pJ, R, o, w, v, al, a, u)
    F0, F1 = np.empty((3, 3)), np.empty((3, 3))
    _frame_of(R, link[0], rot[0], F0)
    _frame_of(R, link[1], rot[1], F1)
    p0, _ = _point(R, o, w, v, link[0], pos[0])
    p1, _ = _point(R, o, w, v, link[1], pos[1])
    if not jacobian:
        c = np.empty((6, 1))
        for x in range(3):
            c[x, 0] = p0[x] - p1[x]
        for e in range(3):
            i, k = _PAIRS[e]
            c[3 + e, 0] = F0[0, i] * F1[0, k] + F0[1, i] * F1[1, k] + F0[2, i] * F1[2, k]
        return c
    J = np.zeros((6, n))
    ab = np.empty((3, 3))
    for e in range(3):
        i, k = _PAIRS[e]
        m = _cross((F0[0, i], F0[1, i], F0[2, i]), (F1[0, k], F1[1, k], F1[2, k]))
        ab[e, 0], ab[e, 1], ab[e, 2] = m[0], m[1], m[2]
    for side in range(2):
        s = 1.0 if side == 0 else -1.0
        p = p0 if side == 0 else p1
        k = link[side]
        while k >= 0:
            uk = (u[k, 0], u[k, 1], u[k, 2])
            if jtype[k] >= PRISMATIC:
                for x in range(3):
                    J[x, k] += s * uk[x]
            else:
                m = _cross(uk, (p[0] - o[k, 0], p[1] - o[k, 1], p[2] - o[k, 2]))
                for x in range(3):
                    J[x, k] += s * m[x]
                for e in range(3):
                    J[3 + e, k] += s * (ab[e, 0] * uk[0] + ab[e, 1] * uk[1] + ab[e, 2] * uk[2])
            k = parent[k]
    return J
