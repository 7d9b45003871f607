"""Seed 000's objectives (Fender et al. §4.2–4.4) for any identification problem.

``normalised``: Φ = √(Σ ωᵢ eᵢ² / Σ ωᵢ) (Eq. 26) over the accelerometers' acceleration,
velocity and displacement, eᵢ the normalised error of Eq. 24 with the normaliser of
Eq. 27 (displacements: √(max|yᵢ| · maxⱼ max|yⱼ|), progressive; accelerations and
velocities: max|yᵢ|). ``hybrid``: Φ* = √(β Φ² + (1 − β) Ψ²) (Eq. 28 for one model),
Ψ = √(Σ γₖ ψₖ²) (Eq. 29), ψ₀ the relative error of the peak CFC60 acceleration at one
accelerometer (Eq. 30) and ψₖ that of the final intrusion at named points (Eq. 31),
an intrusion being the final deformation of a named hinge (the GCM's and its
substitute's firewall: ``dash``). With ``intrusion_floor`` [m], Eq. 31 divides by the larger of
the reference intrusion and the floor, so that a variant whose firewall barely moves does not
turn millimetres into a relative error of hundreds of per cent. Over several models
(:mod:`.variants`) the values combine as √(Σⱼ Φ*ⱼ²).

Eq. 24 as printed, ∫Δy² dt / (T f_norm), carries the unit of y, so β would trade m/s²
against relative errors; §4.3 says eᵢ lies within ±1 for deviations below 100 %, which
holds for the root-mean-square form used here, eᵢ = √(∫Δy² dt / T) / f_norm:
:func:`hingebody.metrics.normalised_l2` with f_norm² gives eᵢ². ``compare`` keeps the
printed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..metrics import f_norm_eq27, normalised_l2
from ..units import G0
from .objective_l1 import PENALTY, L1Acceleration, residuals
from .targets import Target
from .spec_rules import OBJECTIVE, Table, validate

QUANTITIES = ("acceleration", "velocity", "displacement")
PEAK = "peak CFC60 [g]"
INTRUSION = "intrusion [m]"
ZERO_VELOCITY = "time to zero velocity [s]"


def _arrays(t: Target) -> dict[str, np.ndarray]:
    return {"acceleration": t.acc, "velocity": t.vel, "displacement": t.disp}


def normalisers(targets: dict[str, Target]) -> dict[str, float]:
    """f_norm per ``"quantity: accelerometer"``: Eq. 27 for displacements, max |y| otherwise."""
    out = {}
    peaks = {q: [float(np.max(np.abs(_arrays(t)[q]))) for t in targets.values()] for q in QUANTITIES}
    for a, t in targets.items():
        for q, y in _arrays(t).items():
            p = float(np.max(np.abs(y)))
            out[f"{q}: {a}"] = f_norm_eq27(p, peaks[q]) if q == "displacement" else p
    return out


def peak_g(acc: np.ndarray) -> float:
    """Peak CFC60 acceleration [g] (magnitude) of a window."""
    return float(np.max(np.abs(acc))) / G0


def zero_velocity_time(t: np.ndarray, v: np.ndarray) -> float:
    """First time [s] the velocity reaches zero (linear between samples); NaN if it never does."""
    i = np.flatnonzero(v <= 0.0)
    if not i.size:
        return float("nan")
    k = int(i[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * v[k - 1] / (v[k - 1] - v[k]))


def target_values(result, targets: dict[str, Target], t_model: np.ndarray, peak: str,
                  intrusion: dict[str, str]) -> dict[str, float]:
    """The design target values of a run on the problem's windows: peak CFC60 [g] and time to
    zero velocity [s] at ``peak``, final deformation [m] of each intrusion hinge."""
    t = targets[peak]
    acc = np.asarray(result[f"{peak}: acceleration x CFC60 [g]"])[t.index] * G0
    vel = np.asarray(result[f"{peak}: velocity x [m/s]"])[t.index]
    out = {f"{PEAK}: {peak}": peak_g(acc), f"{ZERO_VELOCITY}: {peak}": zero_velocity_time(t_model[t.index], vel)}
    for name, hinge in intrusion.items():
        h = result.hinges.get(hinge)
        if h is None:
            raise InputError(f"intrusion point {name!r}: the model has no hinge {hinge!r}", key="objective.intrusion")
        out[f"{INTRUSION}: {name}"] = float(np.asarray(h["deformation [m]"])[t.index[-1]])
    return out


@dataclass(frozen=True, eq=False)
class NormalisedCriterion:
    """A seed 000 objective (normalised or hybrid) bound to one problem's targets and reference
    target values (an :class:`.objective_l1.Criterion`)."""

    kind: str
    targets: dict[str, Target]
    t_model: np.ndarray
    weights: dict[str, float]  # per accelerometer (the problem's)
    omega: dict[str, float]  # per quantity (Eq. 26)
    beta: float = 0.5
    peak: str | None = None
    intrusion: dict[str, str] = field(default_factory=dict)
    gamma: dict[str, float] = field(default_factory=dict)  # "peak" and intrusion names (Eq. 29)
    reference: dict[str, float] = field(default_factory=dict)  # target values of the reference
    f_norm: dict[str, float] = field(default_factory=dict)
    intrusion_floor: float = 0.0  # [m] Eq. 31's divisor is at least this
    traced = False
    fine = True

    def channels(self) -> list[tuple[str, str, float]]:
        """``(quantity, accelerometer, weight)`` of each channel in Φ: ωᵢ times the accelerometer's weight,
        the quantities with ω = 0 left out."""
        return [(q, a, self.omega[q] * self.weights.get(a, 1.0)) for a in self.targets for q in QUANTITIES
                if self.omega.get(q, 0.0) > 0]

    def measures(self, result) -> dict[str, float]:
        """eᵢ (Eq. 24, RMS form) per channel and the target values of a run."""
        out = {}
        for q, a, _ in self.channels():
            t = self.targets[a]
            ref = _arrays(t)[q]
            model = ref + residuals(result, t)[q]
            e2 = normalised_l2(self.t_model[t.index], ref, model, self.f_norm[f"{q}: {a}"] ** 2)
            out[f"seed 000 error {q}: {a}"] = float(np.sqrt(e2))
        if self.peak is not None:
            out.update(target_values(result, self.targets, self.t_model, self.peak, self.intrusion))
        return out

    def penalty(self) -> dict[str, float]:
        """A failed run: every eᵢ ten times that of a car standing still, every ψ equal to ten."""
        out = {}
        for q, a, _ in self.channels():
            y = _arrays(self.targets[a])[q]
            out[f"seed 000 error {q}: {a}"] = PENALTY * float(np.sqrt(np.mean(y ** 2))) / self.f_norm[f"{q}: {a}"]
        for k, v in self.reference.items():
            out[k] = v * (1.0 - PENALTY) if k.startswith((PEAK, INTRUSION)) else float("nan")
        return out

    def phi(self, m: dict[str, float]) -> float:
        """Eq. 26."""
        ch = self.channels()
        return float(np.sqrt(sum(w * m[f"seed 000 error {q}: {a}"] ** 2 for q, a, w in ch) / sum(w for *_, w in ch)))

    def psi_terms(self, m: dict[str, float]) -> dict[str, float]:
        """ψ₀ (Eq. 30) and ψₖ (Eq. 31), keyed "peak" and by intrusion name."""
        out = {}
        if self.peak is not None:
            k = f"{PEAK}: {self.peak}"
            out["peak"] = (self.reference[k] - m[k]) / self.reference[k]
        for name in self.intrusion:
            k = f"{INTRUSION}: {name}"
            ref = self.reference[k]
            out[name] = (ref - m[k]) / math.copysign(max(abs(ref), self.intrusion_floor), ref)
        return out

    def psi(self, m: dict[str, float]) -> float:
        """Eq. 29."""
        return float(np.sqrt(sum(self.gamma.get(k, 1.0) * v ** 2 for k, v in self.psi_terms(m).items())))

    def value(self, m: dict[str, float], smooth: bool = False) -> float:
        """Φ (normalised) or √(β Φ² + (1 − β) Ψ²) (hybrid, Eq. 28 for one model); smooth already."""
        phi = self.phi(m)
        if self.kind == "normalised":
            return phi
        return float(np.sqrt(self.beta * phi ** 2 + (1.0 - self.beta) * self.psi(m) ** 2))

    def explained(self) -> None:
        """None: the F that the reference's noise explains is not known for a seed 000 objective."""
        return None

    def describe(self) -> dict:
        """The criterion for ``problem.json``: kind, β, ω, peak, intrusion, γ, the reference target values and
        the intrusion floor [m]."""
        return {"kind": self.kind, "beta": self.beta, "omega": dict(self.omega), "peak": self.peak,
                "intrusion": dict(self.intrusion), "gamma": dict(self.gamma), "reference": dict(self.reference),
                "intrusion floor [m]": self.intrusion_floor}


def _omega(spec: dict) -> dict[str, float]:
    """ω per quantity (Eq. 26): 1 unless given, at least one > 0."""
    omega = {q: 1.0 for q in QUANTITIES} | dict(spec.get("omega") or {})
    if not any(omega.values()):
        raise InputError(f"weights of {', '.join(QUANTITIES)} are all zero; allowed: at least one > 0",
                         key="objective.omega")
    return omega


def _peak(kind: str, spec: dict, targets: dict[str, Target]) -> str | None:
    """The accelerometer of Eq. 30's peak: as given, or for ``hybrid`` the B-pillar's (else the first)."""
    peak = spec.get("peak")
    if kind == "hybrid" and peak is None:
        peak = "B_pillar_bot" if "B_pillar_bot" in targets else next(iter(targets))
    if peak is not None and peak not in targets:
        raise InputError(f"peak accelerometer {peak!r} is not in the problem ({', '.join(targets)})",
                         key="objective.peak")
    return peak


def _intrusion_gamma(spec: dict) -> tuple[dict[str, str], dict[str, float]]:
    """The intrusion points {name: hinge} and γ (Eq. 29), γ only for the peak and those points."""
    intrusion, gamma = dict(spec.get("intrusion") or {}), dict(spec.get("gamma") or {})
    bad = sorted(set(gamma) - {"peak", *intrusion})
    if bad:
        raise InputError(f"gamma for {', '.join(bad)}, which is neither 'peak' nor an intrusion point",
                         key="objective.gamma")
    return intrusion, gamma


def _given_reference(spec: dict, peak: str | None, intrusion: dict[str, str]) -> dict[str, float]:
    """The reference target values given in the spec, each of something the objective measures."""
    reference = dict(spec.get("reference") or {})
    known = {f"{INTRUSION}: {n}" for n in intrusion}
    known |= {f"{PEAK}: {peak}", f"{ZERO_VELOCITY}: {peak}"} if peak else set()
    unknown = sorted(set(reference) - known)
    if unknown:
        raise InputError(f"reference value(s) {', '.join(map(repr, unknown))} of nothing the objective measures; "
                         f"allowed: {', '.join(map(repr, sorted(known))) or 'none'}", key="objective.reference")
    return reference


def _complete_reference(reference: dict[str, float], target: Target, t_model: np.ndarray, peak: str,
                        intrusion: dict[str, str], floor: float) -> None:
    """Fill in the peak and the time to zero velocity from the reference's window where not given; refuse a
    missing intrusion and a zero that Eq. 30/31 would divide by."""
    reference.setdefault(f"{PEAK}: {peak}", peak_g(target.acc))
    reference.setdefault(f"{ZERO_VELOCITY}: {peak}", zero_velocity_time(np.asarray(t_model)[target.index], target.vel))
    missing = [n for n in intrusion if f"{INTRUSION}: {n}" not in reference]
    if missing:
        raise InputError(f"no reference intrusion for {', '.join(missing)}: give objective.reference."
                         f"\"{INTRUSION}: NAME\" or simulate the reference", key="objective.reference")
    for k, v in reference.items():
        if k.startswith(PEAK if floor else (PEAK, INTRUSION)) and not abs(v) > 0:
            raise InputError(f"reference {k} is {v:g}; Eq. 30/31 divide by it"
                             + ("" if k.startswith(PEAK) else "; give objective.intrusion_floor"),
                             key="objective.reference")


def make_criterion(spec: dict | str | None, targets: dict[str, Target], t_model: np.ndarray,
                   weights: dict[str, float]) -> L1Acceleration | NormalisedCriterion:
    """The criterion of an objective spec: seed 001's Eq. 3.1 by default, or one of seed 000's.

    ``spec``: a kind, or ``{kind, beta, omega = {quantity = ω}, peak = accelerometer,
    intrusion = {name = hinge}, gamma = {peak = γ₀, name = γₖ}, intrusion_floor = "50 mm",
    reference = {"peak CFC60 [g]: A" = value, "intrusion [m]: name" = value}}``. The peak and the
    time to zero velocity of the reference come from its own window unless given; intrusions must
    be given (a simulated reference's hinge deformation, :mod:`.variants`).
    """
    if spec is None:
        return L1Acceleration(targets, dict(weights))
    spec = validate({"objective": spec}, Table({"objective": OBJECTIVE}))["objective"]
    spec = {"kind": spec} if isinstance(spec, str) else spec
    kind = spec.get("kind", "l1-acceleration")
    if kind == "l1-acceleration":
        return L1Acceleration(targets, dict(weights))
    beta = spec.get("beta", 0.5)
    omega = _omega(spec)
    peak = _peak(kind, spec, targets)
    intrusion, gamma = _intrusion_gamma(spec)
    reference = _given_reference(spec, peak, intrusion)
    floor = float(spec.get("intrusion_floor", 0.0))
    if peak is not None:
        _complete_reference(reference, targets[peak], t_model, peak, intrusion, floor)
    return NormalisedCriterion(kind, targets, np.asarray(t_model, dtype=float), dict(weights), omega, beta, peak,
                               intrusion, gamma, reference, normalisers(targets), floor)
