"""What a vehicle *is*: bodies, hinges, groups, barrier contacts, accelerometers, scenarios.

Pure data (numpy arrays and plain values, SI units, global coordinates with
x forward in the travel direction, z up). Readers live in :mod:`hingebody.vehicle_reader`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .laws import HingeLaw

if TYPE_CHECKING:
    import trimesh

    from .shapes import Shapes

JOINT_KINDS = ("revolute", "universal", "torsion", "prismatic", "rigid", "spring")
GUIDES = ("free", "x")


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body: ``mass`` [kg], ``cog`` and the ``inertia`` about it in global axes [kg·m²], its
    ``guide`` ("x" for a lumped mass moving along x only) and the solids it is drawn with.

    Attributes
    ----------
    name : str
        Unique among the vehicle's bodies.
    mass : float
        [kg].
    cog : ndarray, shape (3,)
        Centre of gravity at t = 0, global [m].
    inertia : ndarray, shape (3, 3)
        Inertia tensor about the CoG in global axes [kg·m²].
    guide : str
        ``"free"`` (default) or ``"x"``: constrained to translate along global x (lumped-mass models).
    shapes : Shapes or None
        Its solids, for drawing (and, when read, the source of mass and inertia without explicit ones).
    """

    name: str
    mass: float
    cog: np.ndarray  # [m], global
    inertia: np.ndarray  # 3x3 about the CoG, global axes [kg·m²]
    guide: str = "free"  # "x": constrained to translate along global x (lumped-mass models)
    shapes: Shapes | None = None  # its solids, for drawing

    @property
    def mesh(self) -> trimesh.Trimesh | None:
        """The solids as one trimesh mesh in global coordinates (built on first use), or None."""
        return None if self.shapes is None else self.shapes.mesh


@dataclass(frozen=True, eq=False)
class Joint:
    """A kinematic joint between two bodies carrying one hinge law per free DOF.

    ``axis`` is the member axis (prismatic, torsion, universal, spring) or the
    bending axis (revolute); ``frame`` columns are the joint axes e1, e2, e3 with
    e1 = axis. Free DOFs: prismatic/spring translate along e1, revolute/torsion
    rotate about e1, universal rotates about e2 and e3, rigid has none. A
    ``spring`` is a force element along e1 with no kinematic constraint.

    Attributes
    ----------
    name : str
        Unique among the vehicle's hinges and contacts.
    group : str
        The hinge group a run scales and identification varies (e.g. ``"frame"``).
    kind : str
        One of :data:`JOINT_KINDS`: revolute, universal, torsion, prismatic, rigid, spring.
    parent, child : str
        The bodies it joins; a crush axis points from parent to child.
    location : ndarray, shape (3,)
        The joint's point at t = 0, global [m].
    frame : ndarray, shape (3, 3)
        Columns e1 (= axis), e2, e3: unit vectors of the joint axes, global.
    laws : tuple of HingeLaw
        One per free DOF, in the order of :attr:`dofs` (two for universal, none for rigid).
    row : int or None
        Row of the hinge table it came from (None: inline or built in code).
    """

    name: str
    group: str
    kind: str
    parent: str
    child: str
    location: np.ndarray
    frame: np.ndarray
    laws: tuple[HingeLaw, ...]
    row: int | None = None  # row of the hinge table it came from

    @property
    def dofs(self) -> tuple[str, ...]:
        """Its free DOFs in the joint frame: ``"ux"`` along e1, ``"rx"`` about e1, ``"ry"``/``"rz"`` about e2/e3."""
        return {"revolute": ("rx",), "torsion": ("rx",), "prismatic": ("ux",), "spring": ("ux",),
                "universal": ("ry", "rz"), "rigid": ()}[self.kind]

    @property
    def hinge_names(self) -> tuple[str, ...]:
        """Its hinge DOFs as a run reports them: the joint's name for one law, else ``NAME:DOF`` per law."""
        return (self.name,) if len(self.laws) == 1 else tuple(f"{self.name}:{d}" for d in self.dofs[:len(self.laws)])


@dataclass(frozen=True, eq=False)
class Contact:
    """A body point (sphere of ``radius``) that can touch the wall, with its contact law.

    Attributes
    ----------
    name : str
        Unique among the vehicle's hinges and contacts.
    body : str
        The body it is fixed to.
    point : ndarray, shape (3,)
        Its centre at t = 0, global [m].
    law : HingeLaw
        Force [N] over penetration of the barrier [m]; its negative side free (a contact never pulls).
    radius : float
        Radius of the contact sphere [m] (0: a point).
    group : str
        The group a run scales and identification varies (default ``"contact"``).
    width, height : float or None
        The face it stands for, across y and along z [m] (what a honeycomb barrier feels; None: 100 mm).
    """

    name: str
    body: str
    point: np.ndarray  # global position at t = 0 [m]
    law: HingeLaw
    radius: float = 0.0
    group: str = "contact"
    width: float | None = None  # the face it stands for, across y [m] (what a honeycomb barrier feels)
    height: float | None = None  # and along z [m]


@dataclass(frozen=True)
class Accelerometer:
    """A point on a body whose motion a run reports (acceleration, velocity, displacement).

    Attributes
    ----------
    name : str
        Unique among the vehicle's accelerometers; its channels are named after it.
    body : str
        The body it is fixed to.
    point : ndarray, shape (3,)
        Its position at t = 0, global [m].
    """

    name: str
    body: str
    point: np.ndarray  # global position at t = 0 [m]


MAX_STEPS = 10**7  # solver steps of one crash
MAX_CELL_SAMPLES = 10**8  # output samples x load cells (8 bytes each)
# plausible ranges (SI); a value outside is a typo or a unit mistake and is refused
RANGES = {
    "speed": (0.0, 100.0, "0 < speed <= 100 m/s (360 km/h)"),
    "duration": (0.0, 10.0, "0 < duration <= 10 s"),
    "step": (0.0, 1e-3, "0 < step <= 1 ms (the CFC180 channel filter needs 1 kHz sampling or more)"),
    "gap": (0.0, 10.0, "0 <= gap <= 10 m"),
    "cell_size": (0.0, 10.0, "0 < height, width <= 10 m"),
    "cell_origin": (-100.0, 100.0, "-100 m to 100 m"),
    "mass": (1e-6, 1e6, "1 mg to 1000 t per body"),
    "damping_ratio": (0.0, 10.0, "0 to 10 (1 = critical)"),
    "scale": (1e-3, 1e3, "1e-3 to 1e3"),
    "coordinate": (-100.0, 100.0, "-100 m to 100 m"),
    "stiffness": (0.0, 1e12, "at most 1e12 N/m (or N*m/rad)"),
    "force": (0.0, 1e9, "at most 1e9 N (or N*m)"),
    "travel": (0.0, 10.0, "at most 10 m (or 10 rad)"),  # a hinge's clearance, densification or break deformation
}


class ScenarioError(ValueError):
    """An impossible or implausible scenario value; ``field`` names it."""

    def __init__(self, field: str, message: str) -> None:
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")


def _number(field: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(field, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ScenarioError(field, f"{value!r} is not a finite number")
    return float(value)


def _in_range(field: str, value: object, *, low_inclusive: bool = False, key: str | None = None) -> float:
    v = _number(field, value)
    lo, hi, allowed = RANGES[key or field]
    if not ((lo <= v) if low_inclusive else (lo < v)) or v > hi:
        unit = {"speed": " m/s", "duration": " s", "step": " s"}.get(key or field, " m")
        raise ScenarioError(field, f"{v:g}{unit} is out of range; allowed: {allowed}")
    return v


class Obstacle(Protocol):
    """What a :class:`Scenario` reads of its barrier; :class:`hingebody.barriers.Barrier` is the one
    kind there is (the car's room does not import the barriers' room, which imports it)."""

    @property
    def moves(self) -> bool:
        """Whether the barrier is a body of the model (a trolley or a second car)."""

    @property
    def speed(self) -> float:
        """A moving barrier's speed towards the car [m/s]."""

    def describe(self) -> str:
        """One line for a person."""


@dataclass(frozen=True)
class Scenario:
    """A crash: the vehicle moves in +x at ``speed`` into its ``barrier`` (None: the full-width flat
    rigid wall normal to x; :class:`~hingebody.barriers.Barrier` for the others).

    Construction checks every value (:class:`ScenarioError` naming the field and the allowed
    range), so a scenario that exists can be run without an exudyn or numpy failure.

    Attributes
    ----------
    name : str
        As the vehicle's ``[scenario.NAME]`` names it.
    speed : float
        The vehicle's initial speed in +x [m/s] (0 allowed when a moving barrier strikes it).
    duration : float
        Simulated time [s].
    sample_rate : float
        Output rate [Hz]: the solver rate ``1 / step`` divided by a whole number (default 10 kHz).
    gravity : bool
        Gravity 9.81 m/s² in −z on (default off).
    gap : float
        Distance from the foremost contact to the barrier at t = 0 [m].
    cells : tuple of int
        Load-cell grid on the barrier's face: rows x columns (default 4 x 9).
    cell_size : tuple of float
        A cell's height and width [m].
    cell_origin : tuple of float
        The grid's centre y and bottom z [m].
    step : float
        Solver step [s] (default 0.1 ms, at most 1 ms).
    barrier : Obstacle or None
        What the car meets (:class:`hingebody.barriers.Barrier`); None: the full-width flat rigid wall.
    """

    name: str
    speed: float  # [m/s]
    duration: float  # [s]
    sample_rate: float = 10_000.0  # [Hz]
    gravity: bool = False
    gap: float = 0.0  # distance from the foremost contact to the wall at t = 0 [m]
    cells: tuple[int, int] = (4, 9)  # load-cell rows x columns
    cell_size: tuple[float, float] = (0.25, 0.25)  # height, width [m]
    cell_origin: tuple[float, float] = (0.0, 0.08)  # wall centre y and bottom z of the grid [m]
    step: float = 1e-4  # solver step [s]
    barrier: Obstacle | None = None  # None: the full-width rigid wall

    def __post_init__(self) -> None:
        _check_motion(self)
        rate = _check_steps(self)
        _check_gap(self)
        _check_cells(self, rate)


def _check_motion(s: Scenario) -> None:
    """Speed (zero allowed when a moving barrier strikes the car), duration, step, gap and gravity."""
    struck = s.barrier is not None and s.barrier.moves and s.barrier.speed > 0  # may stand still
    _in_range("speed", s.speed, low_inclusive=struck)
    for f in ("duration", "step"):
        _in_range(f, getattr(s, f))
    _in_range("gap", s.gap, low_inclusive=True)
    if not isinstance(s.gravity, (bool, np.bool_)):
        raise ScenarioError("gravity", f"expected true or false, got {s.gravity!r}")


def _check_steps(s: Scenario) -> float:
    """The solver steps (below the duration, not too many) and the output rate (the solver's divided by
    a whole number); returns the rate."""
    if s.step >= s.duration:
        raise ScenarioError("step", f"{s.step:g} s is not below the duration {s.duration:g} s")
    steps = s.duration / s.step
    if steps > MAX_STEPS:
        raise ScenarioError("duration", f"{s.duration:g} s at a {s.step:g} s step needs {steps:.3g} solver "
                                        f"steps; allowed: at most {MAX_STEPS:.0e}")
    rate = _number("sample_rate", s.sample_rate)
    ratio = 1.0 / (rate * s.step) if rate > 0 else 0.0
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise ScenarioError("sample_rate", f"{rate:g} Hz is not the solver rate 1/step = {1 / s.step:g} Hz "
                                           "divided by a whole number")
    return rate


def _check_gap(s: Scenario) -> None:
    """The car (and a moving barrier) must cover the gap within the duration."""
    closing = s.speed + (s.barrier.speed if s.barrier is not None and s.barrier.moves else 0.0)
    if s.gap / closing >= s.duration:
        raise ScenarioError("gap", f"at {closing:g} m/s the vehicle covers the {s.gap:g} m gap only after "
                                   f"{s.gap / closing * 1e3:.4g} ms, beyond the {s.duration * 1e3:.4g} ms "
                                   "duration")


def _check_cells(s: Scenario, rate: float) -> None:
    """The load-cell grid: rows and columns (not too many samples at ``rate``), cell size and origin."""
    cells = tuple(s.cells)
    if len(cells) != 2 or not all(isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > 0
                                  for n in cells):
        raise ScenarioError("cells", f"expected [rows, columns] of positive whole numbers, got {s.cells!r}")
    samples = round(s.duration * rate) + 1
    if samples * cells[0] * cells[1] > MAX_CELL_SAMPLES:
        raise ScenarioError("cells", f"{cells[0]} x {cells[1]} load cells at {samples} output samples need "
                                     f"{samples * cells[0] * cells[1] * 8 / 1e9:.3g} GB; allowed: at most "
                                     f"{MAX_CELL_SAMPLES:.0e} cell samples")
    for f in ("cell_size", "cell_origin"):
        v = tuple(getattr(s, f))
        if len(v) != 2:
            raise ScenarioError(f, f"expected two numbers, got {v!r}")
        for x in v:
            _in_range(f, x, low_inclusive=f == "cell_origin")


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A car as hingebody models it: rigid bodies joined by hinges, contacts where it meets a
    barrier, accelerometers, and the crashes it is run in. Read one with
    :func:`hingebody.load_vehicle`; it is plain frozen data, so a changed car is a
    :func:`dataclasses.replace` of it.

    Attributes
    ----------
    name : str
        As the vehicle TOML names it.
    bodies : tuple of Body
        The rigid bodies (mass, CoG and inertia in global axes, SI units).
    joints : tuple of Joint
        The kinematic joints between bodies; each free DOF carries a hinge law.
    contacts : tuple of Contact
        The points that meet the barrier, each with its crush law.
    accelerometers : tuple of Accelerometer
        The points whose accelerations, velocities and displacements a run reports.
    scenarios : dict of str to Scenario
        The crashes by name, the first the default.
    source : str
        The file it was read from ("" when built in code).
    description : str
        Its TOML's description.
    meta : dict
        ``[vehicle.meta]``: notes such as ``test_mass`` [kg], ``rear_body`` and, for an identified car,
        ``identified``.

    Examples
    --------
    >>> car = load_vehicle("vehicles/gcm")  # doctest: +SKIP
    >>> car.mass, car.groups[:2], car.scenario().name  # doctest: +SKIP
    (1719.0, ['body', 'bumper'], 'us_ncap')
    """

    name: str
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    contacts: tuple[Contact, ...]
    accelerometers: tuple[Accelerometer, ...]
    scenarios: dict[str, Scenario]
    source: str = ""
    description: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def mass(self) -> float:
        """The total mass of the bodies [kg]."""
        return float(sum(b.mass for b in self.bodies))

    @property
    def cog(self) -> np.ndarray:
        """The CoG of the whole car, global [m]."""
        return np.sum([b.mass * b.cog for b in self.bodies], axis=0) / self.mass

    @property
    def groups(self) -> list[str]:
        """The hinge groups, sorted: those of the joints that carry a law and of the contacts (what
        :meth:`hingebody.CrashModel.run` scales and identification varies)."""
        return sorted({j.group for j in self.joints if j.laws} | {c.group for c in self.contacts})

    def body(self, name: str) -> Body:
        """The body named ``name`` (StopIteration if there is none)."""
        return next(b for b in self.bodies if b.name == name)

    def scenario(self, name: str | None = None) -> Scenario:
        """The scenario ``name``, default the first; KeyError listing the vehicle's scenarios."""
        if name is None:
            return next(iter(self.scenarios.values()))
        if name not in self.scenarios:
            raise KeyError(f"vehicle '{self.name}' has no scenario '{name}'; "
                           f"it has: {', '.join(self.scenarios)}")
        return self.scenarios[name]

    def with_scenario(self, scenario: Scenario) -> Vehicle:
        """The same car with ``scenario`` first (its default), replacing one of the same name."""
        return replace(self, scenarios={scenario.name: scenario, **self.scenarios})

    def summary(self) -> str:
        """Human-readable summary (``hingebody check``)."""
        lines = [f"vehicle   {self.name}  ({self.source})",
                 f"bodies    {len(self.bodies)}, total mass {self.mass:.1f} kg, "
                 f"CoG [{', '.join(f'{c:.3f}' for c in self.cog)}] m"]
        kinds = Counter((j.group, j.kind) for j in self.joints)
        lines.append(f"hinges    {len(self.joints)} joints, {sum(len(j.laws) for j in self.joints)} hinge DOFs")
        for group in sorted({g for g, _ in kinds}):
            per = ", ".join(f"{n} {k}" for (g, k), n in sorted(kinds.items()) if g == group)
            lines.append(f"  {group:<16} {per}")
        lines.append(f"contacts  {len(self.contacts)} wall contact points")
        lines.append(f"sensors   {len(self.accelerometers)} accelerometers: "
                     + ", ".join(a.name for a in self.accelerometers))
        for s in self.scenarios.values():
            lines.append(f"scenario  {s.name}: {s.speed * 3.6:.2f} km/h, {s.duration * 1e3:.0f} ms, "
                         f"{s.sample_rate / 1e3:g} kHz output, gravity {'on' if s.gravity else 'off'}, "
                         f"{s.barrier.describe() if s.barrier is not None else 'full-width rigid wall'}")
        return "\n".join(lines)
