"""The generalized plastic hinge: numpy and compiled numba loops, no exudyn.

One hinge law acts on one scalar deformation ``x`` of a joint DOF (crush [m] or
rotation [rad]; positive = compression / right-hand rotation of the child).

With plastic offset ``xp`` (the deformation at which the spring carries no
force), unloading stiffness ``k``, positive envelope ``U`` and negative
envelope ``L`` (both functions of the total deformation, as crush curves are):

    trial = k·(x_eff − xp)                  elastic unloading / reloading line
    F     = clamp(trial, L(x_eff), U(x_eff)) + densification(x_eff)

``x_eff`` is ``x`` less the dead space: the clearance on either side, and on the positive
side a further ``onset`` (an identification's shift of the curves). At the end
of each step the state is committed: ``xp`` moves when the trial force left the
envelope (plastic flow), and the hinge breaks for good when its force or
deformation reaches the break limit. Everything is multiplied by the scale
factor ``s`` except the state itself, so ``xp`` evolves independently of ``s``.

Damping comes in two kinds: viscous ``c·v`` added to the spring force (a dashpot
beside the hinge), and structural damping ``c_s·v`` added to the trial force
inside the clamp (a dashpot beside the elastic spring): it damps elastic
ringing, never lifts the force above the loading curve and absorbs nothing
while the hinge crushes on it. Both keep the law continuous in ``x`` and ``v``.

**Rebound** (``rebound_stiffness`` k_r): real crushed structures give back more elastic energy than
an unloading line as steep as the curve's steepest slope. A rebound law loads as above, but its
state is the knee x_k, the deformation where it last left the loading curve (0 while virgin):
back from the knee it unloads and reloads along k_r from the knee's force U(x_k), uncapped by the
curve (an unloaded hinge may carry more than the virgin curve did at that deformation); beyond the
knee it reloads with k, which the curve caps, and the knee follows it. k_r may lie below the
curve's slopes, but no lower than the secant U(x_k)/x_k (a crushed member springs back at most to
where it was uncrushed) nor than U(x_k)²/2W (it gives back at most the work W that crushed it to
the knee); the elastic energy at x < x_k is F²/2k_r. The negative side must be
``"free"`` or ``"elastic"`` (no yield there, so one knee is the whole state).

The negative side is ``"mirror"`` (same curve), ``"free"`` (carries nothing:
the hinge opens a gap, e.g. a contact or a crushed tube pulled apart),
``"elastic"`` (unbounded unloading line) or a curve of its own.

:class:`LawBank` evaluates many laws at once (its element loops are compiled in
:mod:`hingebody._lawkernel`); the engine hands exudyn the linear pieces of
:meth:`LawBank.linearize`, and the per-step state update of a run is
:meth:`LawBank.commit`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

NEGATIVE_MODES = ("mirror", "free", "elastic")


@dataclass(frozen=True, eq=False)
class Curve:
    """Piecewise-linear loading curve: deformation ``x`` -> force ``f``, constant beyond the ends."""

    name: str
    x: np.ndarray
    f: np.ndarray
    unit: str = ""  # the input table's deformation unit ("mm", "deg"), for the pictures

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", np.asarray(self.x, dtype=float))
        object.__setattr__(self, "f", np.asarray(self.f, dtype=float))

    def __call__(self, u: np.ndarray | float) -> np.ndarray:
        return np.interp(np.maximum(u, 0.0), self.x, self.f)

    @property
    def slopes(self) -> np.ndarray:
        """The slope of each segment, ``diff(f) / diff(x)`` [N/m or N·m/rad]; one fewer than the points."""
        return np.diff(self.f) / np.diff(self.x)

    @functools.cached_property
    def steepest(self) -> float:
        """The largest slope (0 for a one-point curve); computed once, a table's hinges share curves."""
        return float(np.max(self.slopes, initial=0.0))

    def ramps(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``f(u) = f0 + Σ dk_i·max(u − x_i, 0)`` for ``u ≥ 0``: returns ``(f0, x_i, dk_i)``."""
        k = np.concatenate([self.slopes, [0.0]])
        dk = np.diff(np.concatenate([[0.0], k]))
        return float(self.f[0]), self.x.copy(), dk

    def scaled(self, xf: float, ff: float, name: str | None = None) -> Curve:
        """The curve with its deformations multiplied by ``xf`` and its forces by ``ff``.

        Parameters
        ----------
        xf, ff : float
            Factors of the deformation and the force (moment) axis.
        name : str, optional
            The new curve's name (default: this one's); the unit is kept.
        """
        return Curve(name or self.name, self.x * xf, self.f * ff, self.unit)


@dataclass(frozen=True, eq=False)
class HingeLaw:
    """Constitutive law of one hinge DOF (SI: N and m, or N·m and rad)."""

    curve: Curve
    unloading_stiffness: float
    negative: str | Curve = "mirror"
    densification: tuple[float, float] | None = None  # (deformation, stiffness)
    break_force: float | None = None
    break_deformation: float | None = None
    clearance: float = 0.0
    onset: float = 0.0  # further dead space on the positive side (clearance + onset ≥ 0)
    damping: float = 0.0  # viscous coefficient [N·s/m or N·m·s/rad]
    damping_ratio: float = 0.0  # of critical, with the unloading stiffness
    structural_damping: float = 0.0  # of critical, on the elastic response only (capped by the envelope)
    rebound_stiffness: float | None = None  # k_r of a rebound law (None: the law unloads with k)

    def __post_init__(self) -> None:
        if self.rebound_stiffness is not None and (self.rebound_stiffness <= 0 or self.negative not in ("free",
                                                                                                     "elastic")):
            raise ValueError(f"a rebound law needs rebound_stiffness > 0 (got {self.rebound_stiffness:g}) and a "
                             f"negative side 'free' or 'elastic' (got {self.negative!r})")

    @property
    def negative_curve(self) -> Curve | None:
        """The negative side's curve: its own, the loading curve when ``"mirror"``, None when free or elastic."""
        if isinstance(self.negative, Curve):
            return self.negative
        return self.curve if self.negative == "mirror" else None


def _padded(ramps: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    width = max((len(r[1]) for r in ramps), default=1)
    f0 = np.array([r[0] for r in ramps])
    xs = np.zeros((len(ramps), width))
    dk = np.zeros((len(ramps), width))
    for i, (_, x, d) in enumerate(ramps):
        xs[i, : len(x)] = x
        dk[i, : len(d)] = d
    return f0, xs, dk


def _ramp_corner(law: HingeLaw) -> float:
    """A rebound law's virgin path's work less the curve's area, past the point x* where the elastic
    line k·x first meets the curve: x*·U(x*)/2 − ∫₀^x* U (negative: the ramp cuts the corner). With
    k ≥ every slope, k·x − U(x) only grows, so x* is the first root, found segment by segment."""
    if law.rebound_stiffness is None:
        return 0.0
    c, k = law.curve, law.unloading_stiffness
    xs = float(c.f[-1]) / k  # past the last point the curve is constant
    for x0, x1, f0, f1 in zip(c.x[:-1], c.x[1:], c.f[:-1], c.f[1:]):
        if k * x1 >= f1:
            slope = (f1 - f0) / (x1 - x0)
            xs = float(max(x0, (f0 - slope * x0) / (k - slope))) if k > slope else float(x0)
            break
    f0, knots, dk = c.ramps()
    area = f0 * xs + float(np.sum(0.5 * dk * np.maximum(xs - knots, 0.0) ** 2))
    return 0.5 * xs * float(c(xs)) - area


def _first_reach(curve: Curve | None, fb: float, k: float) -> float:
    """Deformation at which virgin loading (elastic line, then ``curve``) first carries ``fb``."""
    if curve is None or not np.isfinite(fb):
        return np.inf
    above = np.flatnonzero(curve.f >= fb)
    if above.size == 0:
        return np.inf
    i = above[0]
    u = curve.x[0] if i == 0 else np.interp(fb, curve.f[i - 1:i + 1], curve.x[i - 1:i + 1])
    return max(float(u), fb / k)


def _curve_ramps(laws: list[HingeLaw]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per law the force at zero of its positive and of its negative curve (0 for none), and the
    curves' ramps (positive x_i, dk_i; negative x_i, dk_i), zero ramps padding the narrower side."""
    zero = (0.0, np.zeros(1), np.zeros(1))
    pos = _padded([w.curve.ramps() for w in laws])
    neg = _padded([w.negative_curve.ramps() if w.negative_curve else zero for w in laws])
    width = max(pos[1].shape[1], neg[1].shape[1])
    ramps = [np.pad(a, ((0, 0), (0, width - a.shape[1]))) for a in (*pos[1:], *neg[1:])]
    return pos[0], neg[0], np.ascontiguousarray(ramps)


def _break_reach(laws: list[HingeLaw], k: np.ndarray) -> tuple[np.ndarray, list[float], list[float]]:
    """Per law the break force (inf for none) and the deformations at which virgin loading first
    reaches it on the positive and on the negative side.

    A break force fades out over the elastic deformation it takes (f_b / k) once virgin loading
    reaches it, so the hinge lets go continuously and the time it does is not tied to the solver's
    steps."""
    f_break = np.array([w.break_force if w.break_force else np.inf for w in laws])
    reach_p = [_first_reach(w.curve, fb, kw) for w, fb, kw in zip(laws, f_break, k)]
    reach_n = [_first_reach(w.negative_curve, fb, kw) for w, fb, kw in zip(laws, f_break, k)]
    return f_break, reach_p, reach_n


def _option_rows(laws: list[HingeLaw]) -> tuple[list, ...]:
    """The kernel's rows of the laws' options: an elastic negative side, densification mirrored on the
    negative side, its deformation and stiffness, the break deformation, the rebound stiffness and
    the ramp's corner (:func:`_ramp_corner`)."""
    return ([w.negative == "elastic" for w in laws],
            [w.negative_curve is not None for w in laws],
            [w.densification[0] if w.densification else np.inf for w in laws],
            [w.densification[1] if w.densification else 0.0 for w in laws],
            [w.break_deformation if w.break_deformation else np.inf for w in laws],
            [w.rebound_stiffness or 0.0 for w in laws], [_ramp_corner(w) for w in laws])


@dataclass(eq=False)
class LawBank:
    """Many hinge laws evaluated together: the element loops are compiled (numba, in
    :mod:`hingebody._lawkernel`); inputs broadcast over the DOFs on their last axis."""

    laws: list[HingeLaw]

    def __post_init__(self) -> None:
        laws = self.laws
        self.k = np.array([w.unloading_stiffness for w in laws], dtype=float)
        self.free = np.array([w.negative == "free" for w in laws], dtype=bool)
        self.clearance = np.array([w.clearance for w in laws], dtype=float)
        ahead = np.array([w.clearance + w.onset for w in laws], dtype=float)  # dead space on the positive side
        self.dead = (self.clearance > 0) | (ahead > 0)
        f0p, f0n, ramps = _curve_ramps(laws)
        f_break, reach_p, reach_n = _break_reach(laws, self.k)
        elastic, mdens, xd, kd, xb, kr, wy = _option_rows(laws)
        # the compiled loops' parameters: scalar rows (in _lawkernel's order) and curve ramps
        self.params = (np.array([self.k, f0p, f0n, self.free, elastic, mdens, xd, kd, f_break, xb, self.clearance,
                                 f_break / self.k, reach_p, reach_n, ahead, kr, wy], dtype=float), ramps)
        self._dofs = np.arange(len(laws))

    def __len__(self) -> int:
        return len(self.laws)

    def _flat(self, x, *args) -> tuple:
        """The DOF of each element of ``x`` (its last axis), ``x`` and ``args`` (value, dtype)
        broadcast to its shape and flattened, for the compiled loops."""
        x = np.asarray(x, dtype=float)
        law = self._dofs if x.shape == self._dofs.shape else np.broadcast_to(self._dofs, x.shape).ravel()

        def flat(a, t):
            if isinstance(a, np.ndarray) and a.shape == x.shape and a.dtype == t:
                return a.ravel()
            return np.broadcast_to(np.asarray(a, dtype=t), x.shape).ravel()
        return (np.ascontiguousarray(law), x.ravel(), *(flat(a, t) for a, t in args)), x.shape

    def structural(self, x, v, broken, scale, coefficient) -> np.ndarray:
        """Unscaled force of the structural dampers, ``c_s·v / s``: a damper in parallel with the
        elastic (unloading) spring, capped with it by the envelope, so it damps elastic ringing
        and adds nothing while the hinge crushes on its curve. It acts outside the dead space, or
        for free-negative laws everywhere (their trial force stays negative in the gap)."""
        from . import _lawkernel
        flat, shape = self._flat(x, (v, float), (broken, bool), (scale, float), (coefficient, float))
        return _lawkernel.structural(*self.params, *flat).reshape(shape)

    def spring_force(self, x: np.ndarray, xp: np.ndarray, broken: np.ndarray, over=0.0) -> np.ndarray:
        """Unscaled spring force at deformation ``x`` with state ``(xp, broken)``; ``over`` is the
        structural damper's force (:meth:`structural`), which the envelope caps with the spring's."""
        from . import _lawkernel
        flat, shape = self._flat(x, (xp, float), (broken, bool), (over, float))
        return _lawkernel.spring_force(*self.params, *flat).reshape(shape)

    def force(self, x, v, xp, broken, scale, damping, structural=0.0) -> np.ndarray:
        """Total force ``s·F_spring + c·v`` with the contact rule of free-negative laws;
        ``structural`` is the structural damping coefficient (see :meth:`structural`)."""
        from . import _lawkernel
        flat, shape = self._flat(x, (v, float), (xp, float), (broken, bool), (scale, float), (damping, float),
                                 (structural, float))
        return _lawkernel.force(*self.params, *flat).reshape(shape)

    def linearize(self, x, v, xp, broken, scale, damping, side, structural=0.0) -> tuple[np.ndarray, ...]:
        """The linear piece ``F ≈ b·x + a + c·v`` of :meth:`force` at ``(x, v)`` for a fixed state,
        taken on the side ``side`` (+1 or -1: the direction of motion) of any kink.

        Within a solver step the hinge acts with this piece; the engine re-linearizes and
        repeats the step until the piece agrees with the law at the step's end.
        """
        from . import _lawkernel
        flat, shape = self._flat(x, (v, float), (xp, float), (broken, bool), (scale, float), (damping, float),
                                 (side, float), (structural, float))
        return tuple(p.reshape(shape) for p in _lawkernel.linearize(*self.params, *flat))

    def commit(self, x: np.ndarray, xp: np.ndarray, broken: np.ndarray, over=0.0) -> tuple[np.ndarray, np.ndarray]:
        """State after a converged step at deformation ``x`` (return mapping); ``over`` is the
        structural damper's force at the step's end."""
        from . import _lawkernel
        flat, shape = self._flat(x, (xp, float), (broken, bool), (over, float))
        new_xp, broken = _lawkernel.commit(*self.params, *flat)
        return new_xp.reshape(shape), broken.reshape(shape)

    def elastic_energy(self, x: np.ndarray, xp: np.ndarray, broken: np.ndarray) -> np.ndarray:
        """Recoverable energy stored at the current state (unscaled)."""
        from . import _lawkernel
        flat, shape = self._flat(x, (xp, float), (broken, bool))
        return _lawkernel.elastic_energy(*self.params, *flat).reshape(shape)


VARIABLES = ("force", "onset", "stretch", "unloading")


@dataclass(frozen=True)
class Variation:
    """How a run changes the laws of one hinge group (an identification's design variables):
    ``force`` multiplies the force (moment) axis, ``stretch`` the deformation axis (curves,
    clearances, densification and break deformation; the unloading line keeps its place on the
    stretched curve), ``onset`` [m or rad] moves the positive side of the stretched law along it
    (more dead space), ``unloading`` multiplies the unloading stiffness: a rebound law's k_r; below 1,
    a law whose negative side is free or elastic becomes a rebound law with k_r = k·unloading (the
    same law at 1, so the response is continuous in it), any other keeps k·unloading ≥ its slopes."""

    force: float = 1.0
    onset: float = 0.0
    stretch: float = 1.0
    unloading: float = 1.0

    @property
    def changes_laws(self) -> bool:
        """Whether onset, stretch or unloading differ from neutral (the force factor alone leaves the laws)."""
        return (self.onset, self.stretch, self.unloading) != (0.0, 1.0, 1.0)


def varied(law: HingeLaw, v: Variation) -> HingeLaw:
    """``law`` with ``v``'s onset, stretch and unloading (the force factor is the run's scale).
    Raises ValueError, saying why, when the result is not a valid law: a stretch or an unloading
    factor that is not positive, an unloading stiffness below a curve's steepest slope, or an
    onset that would take more dead space than the clearance leaves."""
    lam, mu = v.stretch, v.unloading
    if not (lam > 0 and mu > 0 and np.isfinite(v.onset)):
        raise ValueError(f"stretch {lam:g} and unloading {mu:g} must be positive and onset {v.onset:g} finite")
    if not v.changes_laws:
        return law
    curve = law.curve.scaled(lam, 1.0)
    negative = law.negative.scaled(lam, 1.0) if isinstance(law.negative, Curve) else law.negative
    kr = law.rebound_stiffness  # a rebound law's unloading, free of the curve's slopes
    if kr is None and mu < 1 and law.negative in ("free", "elastic"):
        kr = law.unloading_stiffness  # a softer unloading makes it a rebound law: loading keeps k
    k = law.unloading_stiffness * (1.0 if kr is not None else mu) / lam
    for c in (curve, negative if isinstance(negative, Curve) else None):
        if c is not None and k < c.steepest * (1 - 1e-9):
            raise ValueError(f"unloading stiffness {k:.4g} (×{mu:g}, stretch {lam:g}) is below the steepest slope "
                             f"{c.steepest:.4g} of curve {c.name!r}")
    clearance, onset = law.clearance * lam, law.onset * lam + v.onset
    if clearance + onset < 0:
        raise ValueError(f"onset {v.onset:g} takes more than the {clearance:g} of dead space the hinge has")
    dens = (law.densification[0] * lam, law.densification[1] / lam) if law.densification else None
    return replace(law, curve=curve, negative=negative, unloading_stiffness=k, densification=dens,
                   rebound_stiffness=None if kr is None else kr * mu / lam,
                   break_deformation=law.break_deformation * lam if law.break_deformation else None,
                   clearance=clearance, onset=onset)


@dataclass
class History:
    """Response of one law to a prescribed deformation history."""

    x: np.ndarray
    force: np.ndarray
    plastic_offset: np.ndarray
    broken: np.ndarray
    work: np.ndarray  # cumulative ∫F dx
    elastic_energy: np.ndarray

    @property
    def plastic_energy(self) -> np.ndarray:
        """Energy dissipated so far, work less elastic energy, per sample [J]."""
        return self.work - self.elastic_energy


def run_history(law: HingeLaw, x: np.ndarray, *, scale: float = 1.0) -> History:
    """Drive one law (no damping) through a prescribed deformation history.

    Parameters
    ----------
    law : HingeLaw
    x : array
        Deformations [m or rad], one per step; the state is committed after each.
    scale : float
        The group's scale factor (forces and energies scale with it, the state does not).

    Returns
    -------
    History
        Force, plastic offset, broken flag, cumulative work ∫F dx and elastic energy per sample.

    Examples
    --------
    >>> law = HingeLaw(Curve("flat", [0.0, 1.0], [100.0, 100.0]), unloading_stiffness=1e4)
    >>> h = run_history(law, [0.0, 0.05, 0.1, 0.095])
    >>> h.force.round(3).tolist(), round(float(h.plastic_offset[-1]), 4)
    ([0.0, 100.0, 100.0, 50.0], 0.09)
    """
    bank = LawBank([law])
    x = np.asarray(x, dtype=float)
    xp, broken = np.zeros(1), np.zeros(1, dtype=bool)
    force, xps, brk, eel = (np.zeros(len(x)) for _ in range(4))
    brk = brk.astype(bool)
    for i, xi in enumerate(x):
        xa = np.array([xi])
        force[i] = bank.force(xa, 0.0, xp, broken, scale, 0.0)[0]
        xp, broken = bank.commit(xa, xp, broken)
        xps[i], brk[i] = xp[0], broken[0]
        eel[i] = scale * bank.elastic_energy(xa, xp, broken)[0]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(x))])
    return History(x, force, xps, brk, work, eel)


def scaled_law(law: HingeLaw, s: float) -> HingeLaw:
    """``law`` with every force (moment) multiplied by ``s``: curves, stiffnesses and break force; the
    same as running it at scale factor ``s`` (which, as in the engine, leaves an absolute dashpot
    ``damping`` as it is; ratios of critical damping follow the scaled stiffness)."""
    if s == 1.0:
        return law
    dens = (law.densification[0], law.densification[1] * s) if law.densification else None
    neg = law.negative.scaled(1.0, s) if isinstance(law.negative, Curve) else law.negative
    return replace(law, curve=law.curve.scaled(1.0, s), negative=neg, unloading_stiffness=law.unloading_stiffness * s,
                   densification=dens, break_force=law.break_force * s if law.break_force else None,
                   rebound_stiffness=law.rebound_stiffness * s if law.rebound_stiffness else None)


def applied(law: HingeLaw, v: Variation | None) -> HingeLaw:
    """``law`` with a group's variation, its force factor too, in the law itself (what a run at that
    variation computes, as a law of its own)."""
    if v is None:
        return law
    return scaled_law(varied(law, v) if v.changes_laws else law, v.force)


def _virgin(law: HingeLaw) -> tuple[np.ndarray, np.ndarray, float]:
    """A contact law's virgin loading response ``min(k·x, U(x)) + densification`` as breakpoints
    (x, F) from x = 0, and its slope beyond the last."""
    c, k = law.curve, law.unloading_stiffness
    xs = [0.0, *c.x[c.x > 0]]
    for x0, x1, f0, f1 in zip(c.x[:-1], c.x[1:], c.f[:-1], c.f[1:]):  # where the elastic line meets the curve
        s = (f1 - f0) / (x1 - x0)
        if k != s:
            xc = (f0 - s * x0) / (k - s)
            if x0 < xc < x1:
                xs.append(float(xc))
    if k * c.x[-1] < c.f[-1]:
        xs.append(float(c.f[-1] / k))
    xd, kd = law.densification if law.densification else (np.inf, 0.0)
    if np.isfinite(xd):
        xs.append(float(xd))
    x = np.unique(np.maximum(np.array(xs) - law.clearance, 0.0) + law.clearance)
    x = np.unique(np.concatenate([[0.0], x, [x.max() + 1.0]]))
    xe = np.maximum(x - law.clearance, 0.0)
    f = np.minimum(k * xe, c(xe)) + kd * np.maximum(xe - xd, 0.0)
    return x, f, kd


def _deformation_at(x: np.ndarray, f: np.ndarray, tail: float, level: float, upper: bool) -> float:
    """The smallest (``upper``: largest) deformation at which a non-decreasing response carries ``level``."""
    if level > f[-1]:
        return x[-1] + (level - f[-1]) / tail if tail > 0 else np.inf
    if upper and level == f[-1] and tail == 0:
        return np.inf
    i = np.flatnonzero(f >= level)[0] if not upper else np.flatnonzero(f <= level)[-1]
    j = i - 1 if not upper else i + 1
    if not upper and (i == 0 or f[i] == f[j]):
        return float(x[i])
    if upper and (j >= len(f) or f[i] == f[j]):
        return float(x[i])
    return float(np.interp(level, f[min(i, j):max(i, j) + 1], x[min(i, j):max(i, j) + 1]))


def in_series(a: HingeLaw, b: HingeLaw | None = None, crush: tuple[tuple[float, float], ...] = ()) -> HingeLaw:
    """Two contact laws in series — the penetration shared so that both carry the same force (two
    cars' fronts meeting; MADYMO's combined characteristic) — and rigid-plastic crush elements
    ``(force, stroke)`` in series with them (a honeycomb that crushes at ``force`` over ``stroke``,
    never springs back and is rigid before and after).

    Two equal laws make ``a`` stretched by 2 (exactly one car into a rigid wall at half the
    penetration; any law). Otherwise the virgin loading response is exact (deformations added at each
    force), the unloading stiffness is the series one (at least the composite curve's steepest
    slope) and the damping that of ``a``. Contact laws only: a free negative side, no break, no
    rebound law, a loading response that never falls.
    """
    if b is not None and _same_law(a, b) and not crush:
        return varied(a, Variation(stretch=2.0))
    for law in (a, b):
        if law is not None:
            _check_in_series(law)
    parts = [_virgin(a)] + ([_virgin(b)] if b is not None else [])
    x, f = _series_response(parts, crush)
    tails = [p[2] for p in parts]
    tail = 1.0 / sum(1.0 / t for t in tails) if all(t > 0 for t in tails) and np.isfinite(x[-1]) else 0.0
    k = 1.0 / sum(1.0 / law.unloading_stiffness for law in (a, b) if law is not None)
    curve = Curve(f"{a.curve.name}+{b.curve.name if b is not None else 'crush'}", x, f, a.curve.unit)
    k = max(k, curve.steepest)
    return replace(a, curve=curve, unloading_stiffness=k, densification=(float(x[-1]), tail) if tail else None,
                   clearance=0.0, onset=0.0, damping=_series_damping(a, b))


def _check_in_series(law: HingeLaw) -> None:
    """ValueError unless ``law`` is a contact law whose virgin loading response never falls."""
    if law.negative != "free" or law.break_force or law.break_deformation or law.rebound_stiffness:
        raise ValueError("a law in series must be a contact law: free negative side, no break, no rebound")
    if np.any(np.diff(_virgin(law)[1]) < -1e-9 * max(1.0, float(np.max(law.curve.f)))):
        raise ValueError(f"curve {law.curve.name!r} falls; a law in series needs a loading curve that never falls")


def _series_response(parts: list[tuple[np.ndarray, np.ndarray, float]],
                     crush: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """The virgin loading response (x, F) of the ``parts`` (:func:`_virgin`) and the crush elements in
    series: at each force level the deformations added, on either side of a step, up to the first
    level no part reaches."""
    levels = np.unique(np.concatenate([p[1] for p in parts] + [np.array([fc for fc, _ in crush])]))
    pts_x: list[float] = []
    pts_f: list[float] = []
    for level in levels:
        for upper in (False, True):
            at = _series_deformation(parts, crush, level, upper)
            if not np.isfinite(at):
                return _rising(pts_x, pts_f)
            pts_x.append(at)
            pts_f.append(level)
    return _rising(pts_x, pts_f)


def _series_deformation(parts: list[tuple[np.ndarray, np.ndarray, float]], crush: tuple[tuple[float, float], ...],
                        level: float, upper: bool) -> float:
    """The deformation of the series at force ``level``: the parts' (the largest at it when ``upper``)
    and the strokes of the crush elements that have crushed."""
    at = sum(_deformation_at(*p, level, upper) for p in parts)
    at += sum(stroke for fc, stroke in crush if (level >= fc if upper else level > fc))
    return at


def _rising(pts_x: list[float], pts_f: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """The points (x, F) sorted by x, one per x, with F never falling."""
    x, idx = np.unique(np.array(pts_x), return_index=True)
    return x, np.maximum.accumulate(np.array(pts_f)[idx])


def _series_damping(a: HingeLaw, b: HingeLaw | None) -> float:
    """The viscous damping of ``a`` and ``b`` in series (``a``'s alone; none unless both damp)."""
    if b is None:
        return a.damping
    return a.damping * b.damping / (a.damping + b.damping) if a.damping and b.damping else 0.0


def _same_law(a: HingeLaw, b: HingeLaw) -> bool:
    if a is b:
        return True
    fields = ("unloading_stiffness", "negative", "densification", "clearance", "onset", "damping", "damping_ratio",
              "structural_damping")
    return all(getattr(a, n) == getattr(b, n) for n in fields) and np.array_equal(a.curve.x, b.curve.x) and \
        np.array_equal(a.curve.f, b.curve.f)


def crushed(law: HingeLaw, crush: tuple[tuple[float, float], ...], xp: np.ndarray) -> np.ndarray:
    """The stroke each rigid-plastic element of :func:`in_series` (``law`` its result) has crushed at
    plastic offsets ``xp`` (samples, ): on element ``e``'s plateau the law sits on its curve, so
    ``x = xp + F_e/k``; shape (samples, elements)."""
    out = np.zeros((len(xp), len(crush)))
    for e, (fc, stroke) in enumerate(crush):
        i = np.flatnonzero(law.curve.f >= fc * (1 - 1e-9))
        start = float(law.curve.x[i[0]]) if i.size else np.inf
        out[:, e] = np.clip(xp + fc / law.unloading_stiffness - start, 0.0, stroke)
    return out
