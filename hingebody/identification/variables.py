"""Design variables beyond the force scale: per hinge group, any of ``force`` (seed 001's factor),
``onset`` (the positive side of its laws moved along the deformation axis [m or rad]), ``stretch``
(the deformation axis scaled) and ``unloading`` (a factor on the unloading stiffness); the laws
change as :func:`hingebody.laws.varied` says.

The optimisers see every variable as a number near 1 (their trust radius, TolX and relative FD
step are in those units): a factor as it is, an onset δ as u = 1 + δ/``ONSET_UNIT``. The unit is a
power of two, so δ and u convert into each other exactly and a history written in δ replays bit
for bit. Every point inside the bounds is a valid vehicle: :func:`check_bounds` tries the laws of
every group at every corner of its box (each condition is monotonic in each variable) before
anything runs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..barriers import barrier_of
from ..errors import InputError
from ..laws import HingeLaw, Variation, in_series, varied
from ..vehicle import RANGES, Vehicle

ONSET_UNIT = 0.0625  # [m or rad]: u = 1 + δ/ONSET_UNIT
DEFAULT_BOUNDS = {"force": (0.1, 2.0), "stretch": (0.5, 2.0), "unloading": (0.5, 4.0), "onset": (-0.03125, 0.05)}
ROTATIONAL = ("revolute", "torsion", "universal")


@dataclass(frozen=True)
class Variable:
    """One design variable: a ``kind`` of :data:`hingebody.laws.VARIABLES` on a hinge ``group``."""

    group: str
    kind: str = "force"

    @property
    def label(self) -> str:
        """The name a user reads: the group for its force factor, else ``group.kind``."""
        return self.group if self.kind == "force" else f"{self.group}.{self.kind}"

    def inner(self, value: float) -> float:
        """The optimiser's number for a value in the user's units."""
        return 1.0 + value / ONSET_UNIT if self.kind == "onset" else value

    def outer(self, u: float) -> float:
        """The user's value [factor, m or rad] of the optimiser's number."""
        return (u - 1.0) * ONSET_UNIT if self.kind == "onset" else u

    def outer_step(self, d: float) -> float:
        """A difference (a step, a standard error) in the user's units."""
        return d * ONSET_UNIT if self.kind == "onset" else d


def group_laws(vehicle: Vehicle, group: str) -> list[tuple[str, HingeLaw, bool]]:
    """(hinge, law, rotational) of every hinge DOF of the group."""
    out = [(j.name, law, j.kind in ROTATIONAL) for j in vehicle.joints if j.group == group for law in j.laws]
    return out + [(c.name, c.law, False) for c in vehicle.contacts if c.group == group]


def make_variables(vehicle: Vehicle, groups: list[str], kinds: dict[str, list[str]]) -> list[Variable]:
    """The force factor of each of ``groups``, or the kinds ``kinds`` names for it (a group only in
    ``kinds`` joins the problem)."""
    out = []
    for g in list(dict.fromkeys([*groups, *kinds])):
        chosen = list(dict.fromkeys(kinds.get(g, ["force"])))  # kinds checked by the schema
        if "onset" in chosen and len({rot for _, _, rot in group_laws(vehicle, g)}) > 1:
            raise InputError(f"group {g!r} holds crush and rotation hinges, so one onset [m or rad] cannot move "
                             "them all; split it (splits) into a crush and a bending group", key=f"variables.{g}")
        out += [Variable(g, k) for k in chosen]
    return out


def default_bounds(vehicle: Vehicle, v: Variable, stretch_lower: float = 1.0) -> tuple[float, float]:
    """The kind's default bounds, narrowed where the laws need it: an unloading factor no lower than
    the group's steepest curve allows (the law needs k ≥ every slope; one that can rebound does not),
    an onset no lower than the
    least dead space of the group's hinges (at the lowest stretch) takes."""
    lo, hi = DEFAULT_BOUNDS[v.kind]
    laws = [law for _, law, _ in group_laws(vehicle, v.group)]
    plain = [law for law in laws if law.rebound_stiffness is None and law.negative not in ("free", "elastic")]
    if v.kind == "unloading" and plain:
        need = max(max(c.steepest for c in (law.curve, law.negative_curve) if c is not None) / law.unloading_stiffness
                   for law in plain)
        lo = max(lo, float(need))
    if v.kind == "unloading" and series_scenarios(vehicle) and any(c.group == v.group for c in vehicle.contacts):
        lo = max(lo, 1.0)  # below 1 a contact unloads as a rebound law, which no honeycomb or other car takes
    if v.kind == "onset" and laws:
        lo = max(lo, -min(law.clearance + law.onset for law in laws) * stretch_lower)
    return lo, hi


def variations(variables: list[Variable], values, design: dict[str, float]) -> dict[str, float | Variation]:
    """The run's {group: factor or Variation} of user values (one per variable), the force times
    ``design`` (a calibration variant's factors)."""
    out: dict[str, dict[str, float]] = {g: {"force": f} for g, f in design.items()}
    for v, value in zip(variables, values):
        kw = out.setdefault(v.group, {})
        kw[v.kind] = kw.get("force", 1.0) * float(value) if v.kind == "force" else float(value)
    return {g: kw["force"] if set(kw) == {"force"} else Variation(**kw) for g, kw in out.items()}


def series_scenarios(vehicle: Vehicle) -> list[str]:
    """The scenarios whose barrier a contact meets through a law in series (honeycomb, other car)."""
    return [n for n, sc in vehicle.scenarios.items() if barrier_of(sc).in_series]


def _valid_varied(law: HingeLaw, var: Variation, series: list[str], contact: bool) -> None:
    """Refuse (ValueError saying why) a law that ``var`` makes invalid: a stiffness out of range, or a
    contact's law that is no contact law where ``series`` (scenarios) meet the contacts in series."""
    new = varied(law, var)
    top = RANGES["stiffness"]
    for what, k in (("unloading", new.unloading_stiffness), ("rebound", new.rebound_stiffness or 0.0),
                    ("densification", new.densification[1] if new.densification else 0.0)):
        if k > top[1]:
            raise ValueError(f"its {what} stiffness {k:.3g} is out of range ({top[2]})")
    if series and contact:
        try:
            in_series(new)
        except ValueError as e:
            raise ValueError(f"{e}, which scenario {series[0]!r} needs (its barrier meets the contacts "
                             "in series)") from None


def _check_corner(vehicle: Vehicle, group: str, variables: list[Variable], idx: list[int], corner: tuple,
                  series: list[str], contacts: set[str]) -> None:
    """Every law of ``group`` at one corner of its box (the values ``corner`` of the variables ``idx``) a
    valid law; an InputError naming the corner and the hinge if not."""
    var = Variation(**{variables[i].kind: c for i, c in zip(idx, corner)})
    for hinge, law, _ in group_laws(vehicle, group):
        try:
            _valid_varied(law, var, series, hinge in contacts)
        except ValueError as e:
            labels = ", ".join(f"{variables[i].label} = {c:g}" for i, c in zip(idx, corner))
            raise InputError(f"at {labels} hinge {hinge!r} is not a valid law: {e}; narrow the bounds",
                             key="bounds") from None


def check_bounds(vehicle: Vehicle, variables: list[Variable], lower: list[float], upper: list[float]) -> None:
    """Refuse bounds inside which some point makes an invalid law (InputError naming the variable),
    in any scenario of the vehicle: a contact's law must stay a contact law where one meets a
    honeycomb or another car."""
    series = series_scenarios(vehicle)
    contacts = {c.name for c in vehicle.contacts}
    for g in dict.fromkeys(v.group for v in variables):
        idx = [i for i, v in enumerate(variables) if v.group == g and v.kind != "force"]
        if not idx:
            continue
        for corner in itertools.product(*[(lower[i], upper[i]) for i in idx]):
            _check_corner(vehicle, g, variables, idx, corner, series, contacts)


def inner(variables: list[Variable], values) -> np.ndarray:
    """The optimiser's numbers of user ``values``, one per variable (:meth:`Variable.inner`)."""
    return np.array([v.inner(float(u)) for v, u in zip(variables, values)])


def outer(variables: list[Variable], x) -> list[float]:
    """The user's values [factor, m or rad] of the optimiser's ``x``, one per variable (:meth:`Variable.outer`)."""
    return [v.outer(float(u)) for v, u in zip(variables, x)]
