"""What the car meets: rigid walls (at an angle), offset faces, the EEVC honeycomb, poles, moving
barriers and other cars. Pure numpy; no exudyn.

A :class:`Barrier` is what a scenario names (``barrier = {type = "odb", overlap = "40 %"}``);
:func:`place` sets it in front of a vehicle and returns a :class:`Placed` barrier, which the engine
asks where each contact meets it (a plane per contact: a point and the normal pointing into the
barrier, updated every solver step where the surface is curved or has an edge), which law each
contact acts with there (the EEVC honeycomb and a second car's contacts in series with the car's own),
and which bodies it adds (a trolley, the other car). The result asks it for the load cells behind
the face and the drawings for its outline.

Coordinates are the vehicle's: x forward (the travel direction), y left, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .laws import HingeLaw, in_series
from .shapes import Shapes
from .vehicle import Accelerometer, Body, Contact, Joint, Scenario, ScenarioError, Vehicle

TYPES = ("rigid_wall", "offset_rigid", "odb", "pole", "moving_barrier", "vehicle")
SIDES = ("left", "right")
FACES = ("rigid", "honeycomb")
# which keys each type takes (beyond "type")
TYPE_KEYS = {
    "rigid_wall": {"angle", "friction"},
    "offset_rigid": {"overlap", "side", "y", "edge_radius", "angle", "friction"},
    "odb": {"overlap", "side", "y", "friction"},
    "pole": {"y", "diameter", "friction"},
    "moving_barrier": {"mass", "speed", "overlap", "side", "y", "face", "height", "clearance"},
    "vehicle": {"vehicle", "speed", "y", "angle"},
}
# ECE R94 Annex 9 (the EEVC deformable barrier): (name, width, height, depth [m], crush strength [Pa],
# bottom above ground [m]); the bumper element sits on the main block's front face
HONEYCOMB = (("main block", 1.0, 0.65, 0.45, 0.342e6, 0.20), ("bumper element", 1.0, 0.33, 0.09, 1.711e6, 0.20))
HONEYCOMB_STROKE = 0.8  # of a block's depth crushed before it bottoms out on the wall (then rigid)
POLE_DIAMETER = 0.254  # FMVSS 214 [m]
TROLLEY_SIZE = (1.6, 1.7, 1.0)  # length, width, height of a moving barrier's trolley [m] (uniform box inertia)
PAIR_DISTANCE = 0.1  # two cars' contacts closer than this across the impact direction meet [m]
DEFAULT_PATCH = 0.1  # a contact's face (width and height) when its table gives none [m]


@dataclass(frozen=True)
class Barrier:
    """A scenario's barrier, as the vehicle TOML names it (SI units, angles in rad).

    ``angle`` turns the wall's normal towards +y (a positive angle: the car's left front meets it
    first; a second car: its heading, turned the same way); ``overlap`` is the fraction of the
    vehicle's width the face covers on ``side``; ``y`` places a pole's axis, an offset face's inner
    edge or the other car's centreline; ``friction`` is the Coulomb coefficient between contacts and a
    fixed barrier; ``mass`` and ``speed`` are a trolley's or the other car's; ``vehicle`` the other
    car's file (``"self"``: an identical copy).
    """

    type: str = "rigid_wall"
    angle: float = 0.0
    overlap: float = 1.0
    side: str = "left"
    y: float | None = None
    friction: float = 0.0
    mass: float = 1400.0
    speed: float = 0.0
    vehicle: str | None = None
    edge_radius: float = 0.0
    diameter: float = POLE_DIAMETER
    face: str = "rigid"
    height: float = 0.65
    clearance: float = 0.2
    other: Vehicle | None = field(default=None, compare=False, repr=False)  # the loaded second car

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ScenarioError("barrier.type", f"unknown barrier {self.type!r}; allowed: {', '.join(TYPES)}")
        if not -math.radians(60) <= self.angle <= math.radians(60):
            raise ScenarioError("barrier.angle", f"{math.degrees(self.angle):g} deg is out of range; allowed: "
                                                 "-60 deg to 60 deg")
        if not 0.0 < self.overlap <= 1.0:
            raise ScenarioError("barrier.overlap", f"{100 * self.overlap:g} % is out of range; allowed: above 0 "
                                                   "and at most 100 %")
        if self.side not in SIDES:
            raise ScenarioError("barrier.side", f"{self.side!r}; allowed: {', '.join(SIDES)}")
        if self.face not in FACES:
            raise ScenarioError("barrier.face", f"{self.face!r}; allowed: {', '.join(FACES)}")
        for key, lo, hi, unit in (("friction", 0.0, 2.0, ""), ("mass", 1.0, 1e5, " kg"), ("speed", 0.0, 100.0, " m/s"),
                                  ("edge_radius", 0.0, 1.0, " m"), ("diameter", 1e-3, 5.0, " m"),
                                  ("height", 0.01, 5.0, " m"), ("clearance", 0.0, 2.0, " m")):
            v = getattr(self, key)
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ScenarioError(f"barrier.{key}", f"{v:g}{unit} is out of range; allowed: {lo:g}{unit} to "
                                                      f"{hi:g}{unit}")
        if self.y is not None and not (math.isfinite(self.y) and abs(self.y) <= 100.0):
            raise ScenarioError("barrier.y", f"{self.y:g} m is out of range; allowed: -100 m to 100 m")
        if self.type == "vehicle" and self.vehicle is None and self.other is None:
            raise ScenarioError("barrier.vehicle", "required for a barrier of type 'vehicle' (the other car's "
                                                   "folder or TOML, or \"self\")")
        if self.type == "moving_barrier" and self.speed == 0.0:
            raise ScenarioError("barrier.speed", "required for a moving barrier (its speed towards the car)")

    @property
    def moves(self) -> bool:
        """Whether the barrier is a body of the model (a trolley or a second car)."""
        return self.type in ("moving_barrier", "vehicle")

    @property
    def in_series(self) -> bool:
        """Whether a contact meets it through a law in series (the honeycomb, the other car's
        contact): then a contact's law must be a contact law (:func:`hingebody.laws.in_series`)."""
        return self.type in ("odb", "vehicle") or (self.type == "moving_barrier" and self.face == "honeycomb")

    @property
    def default(self) -> bool:
        """Today's full-width rigid wall normal to x, without friction."""
        return self.type == "rigid_wall" and self.angle == 0.0 and self.friction == 0.0

    def describe(self) -> str:
        """One line for a person, as ``hingebody check`` and the pictures' titles print it."""
        b = self
        if b.type == "rigid_wall":
            return "full-width rigid wall" + (f" at {math.degrees(b.angle):g} deg" if b.angle else "") + \
                (f", friction {b.friction:g}" if b.friction else "")
        if b.type in ("offset_rigid", "odb"):
            kind = "rigid barrier" if b.type == "offset_rigid" else "deformable barrier (EEVC honeycomb)"
            return f"{100 * b.overlap:g} % {b.side} offset {kind}" + \
                (f", {1e3 * b.edge_radius:g} mm edge" if b.edge_radius else "")
        if b.type == "pole":
            return f"rigid pole {1e3 * b.diameter:g} mm at y = {1e3 * (b.y or 0.0):g} mm"
        if b.type == "moving_barrier":
            return f"{b.face} moving barrier {b.mass:g} kg at {3.6 * b.speed:g} km/h, {100 * b.overlap:g} % {b.side}"
        name = b.other.name if b.other is not None else b.vehicle
        return f"car-to-car with {name} at {3.6 * b.speed:g} km/h" + (f", y {1e3 * (b.y or 0):g} mm" if b.y else "")


# ---------------------------------------------------------------- surfaces (signed distance, outward normal)
def _plane(p: np.ndarray, origin: np.ndarray, outward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (p - origin) @ outward, np.broadcast_to(outward, p.shape).copy()


def _quadrant(u: np.ndarray, w: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance to the solid ``u >= 0, w >= 0`` with its corner rounded by ``rho`` and the
    outward gradient (du, dw)."""
    a, b = rho - u, rho - w
    both = (a > 0) & (b > 0)
    r = np.sqrt(np.where(both, a * a + b * b, 1.0))
    d = np.where(both, r, np.maximum(a, b)) - rho
    gu = np.where(both, a / r, np.where(a >= b, 1.0, 0.0))
    gw = np.where(both, b / r, np.where(a >= b, 0.0, 1.0))
    return d, -gu, -gw


@dataclass
class Placed:
    """A barrier set in front of a vehicle at t = 0 (see :func:`place`)."""

    barrier: Barrier
    front: float  # the face's x where it is met first (the wall's x for a wall normal to x) [m]
    normal: np.ndarray  # the face's normal into the barrier, at t = 0
    lateral: np.ndarray  # the face's in-plane horizontal axis (cells' columns from -lateral to +lateral)
    centre: np.ndarray  # a point of the face on the car's centreline
    edge: float | None = None  # offset faces: y of the face's inner edge [m]
    pole: np.ndarray | None = None  # (x, y) of a pole's axis
    engaged: np.ndarray | None = None  # per contact: does it meet the barrier
    crush: list[tuple[tuple[float, float], ...]] = field(default_factory=list)  # per contact: honeycomb blocks
    laws: list[HingeLaw] = field(default_factory=list)  # per contact: the law it meets the barrier with
    bodies: tuple[Body, ...] = ()  # bodies the barrier adds (a trolley, the other car)
    velocities: dict[str, np.ndarray] = field(default_factory=dict)  # their initial velocities
    joints: tuple[Joint, ...] = ()
    accelerometers: tuple[Accelerometer, ...] = ()
    pairs: list[tuple[int, int]] = field(default_factory=list)  # car-to-car: (contact, other car's contact)
    heading: float = 0.0  # the other car's (or trolley's) heading [rad]: its x axis at t = 0
    other_contacts: tuple[Contact, ...] = ()

    @property
    def curved(self) -> bool:
        """Whether a contact's plane must follow it every step (an edge, a pole)."""
        return self.barrier.type == "pole" or (self.barrier.type == "offset_rigid" and self.edge is not None)

    # -------------------------------------------------------- where contacts meet a fixed barrier
    def surface(self, p: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For contact points ``p`` (n, 3) of spheres ``radius``: per contact a point ``p0`` and the
        unit normal ``n`` into the barrier such that ``n·(p - p0)`` is the penetration (positive in
        contact) and ``n`` its direction, taken at the nearest point of the barrier's surface."""
        b = self.barrier
        if b.type == "pole" and self.pole is not None:
            c = np.array([self.pole[0], self.pole[1], 0.0])
            d = p - c
            d[:, 2] = 0.0
            r = np.linalg.norm(d, axis=1)
            out = np.where(r[:, None] > 1e-9, d / np.maximum(r, 1e-9)[:, None], -self.normal)
            dist = r - 0.5 * b.diameter
        elif self.barrier.type == "odb":  # the honeycomb's front: the bumper element's, 90 mm further above it
            name, w, h, depth, _, bottom = HONEYCOMB[1]
            setback = np.where((p[:, 2] >= bottom) & (p[:, 2] <= bottom + h), 0.0, depth)
            dist, out = _plane(p, self.centre, -self.normal)
            dist = dist + setback
        elif self.edge is not None:
            u = (p - self.centre) @ self.normal  # depth into the face
            sgn = 1.0 if b.side == "left" else -1.0
            w = sgn * (p[:, 1] - self.edge)  # lateral, into the face
            dist, gu, gw = _quadrant(u, w, b.edge_radius)
            out = gu[:, None] * self.normal + (sgn * gw)[:, None] * np.array([0.0, 1.0, 0.0])
            out /= np.linalg.norm(out, axis=1)[:, None]
        else:
            dist, out = _plane(p, self.centre, -self.normal)
        n = -out
        # n·(p - p0) = radius - dist  ⇒  p0 = p - (radius - dist)·n
        return p - (radius - dist)[:, None] * n, n

    def cells(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Face coordinates (lateral, z) of points ``p`` (..., 3), for the load cells."""
        return (p - self.centre) @ self.lateral, p[..., 2]

    def outline(self, view: str, depth: float = 2.0) -> list[np.ndarray]:
        """Polygons (k, 2) of the barrier at t = 0 in a drawing's plane: ``"side"`` (x, z) or ``"top"``
        (x, y), for a car of half-width ``depth`` (how far the fixed walls are drawn)."""
        b = self.barrier
        if b.type == "pole" and self.pole is not None:
            if view == "top":
                t = np.linspace(0, 2 * np.pi, 41)
                return [np.c_[self.pole[0] + 0.5 * b.diameter * np.cos(t), self.pole[1] + 0.5 * b.diameter * np.sin(t)]]
            return [np.array([[self.pole[0] - b.diameter / 2, 0], [self.pole[0] + b.diameter / 2, 0],
                              [self.pole[0] + b.diameter / 2, 2.0], [self.pole[0] - b.diameter / 2, 2.0]])]
        if view == "side":
            x0 = self.front
            polys = [np.array([[x0, 0.0], [x0 + 0.6, 0.0], [x0 + 0.6, 1.6], [x0, 1.6]])]
            if b.type == "odb":
                polys = [np.array([[x0 + 0.54, 0.0], [x0 + 1.0, 0.0], [x0 + 1.0, 1.6], [x0 + 0.54, 1.6]])]
                for name, w, h, d, s, z0 in HONEYCOMB:
                    x = x0 if name == "bumper element" else x0 + HONEYCOMB[1][3]
                    polys.append(np.array([[x, z0], [x + d, z0], [x + d, z0 + h], [x, z0 + h]]))
            return polys
        lo, hi = (-depth, depth)
        if self.edge is not None and b.type == "odb":
            w = HONEYCOMB[0][1]
            lo, hi = (self.edge, self.edge + w) if b.side == "left" else (self.edge - w, self.edge)
            back = self.front + HONEYCOMB[0][3] + HONEYCOMB[1][3]
            return [np.array([[back, lo], [back + 0.5, lo], [back + 0.5, hi], [back, hi]]),
                    np.array([[self.front, lo], [back, lo], [back, hi], [self.front, hi]])]
        if self.edge is not None:
            if b.side == "left":
                lo = self.edge
            else:
                hi = self.edge
        t = self.lateral[:2]
        c = self.centre[:2]
        n = self.normal[:2]
        a, bb = c + lo * t, c + hi * t
        return [np.array([a, bb, bb + 0.6 * n, a + 0.6 * n])]


def _width(v: Vehicle) -> tuple[float, float]:
    """The vehicle's width and the y of its centre: ``meta.width`` about the contacts' centre, else
    the contacts' extent."""
    y = np.array([c.point[1] for c in v.contacts])
    r = np.array([c.radius for c in v.contacts])
    centre = 0.5 * (float(np.max(y + r)) + float(np.min(y - r)))
    width = v.meta.get("width")
    if isinstance(width, (int, float)) and not isinstance(width, bool) and width > 0:
        return float(width), centre
    return max(float(np.max(y + r) - np.min(y - r)), 1e-3), centre


def _ys(p: np.ndarray) -> str:
    return ", ".join(f"{1e3 * y:.0f}" for y in sorted(set(p[:, 1].round(4))))


def _patch(c: Contact) -> tuple[float, float]:
    return (c.width if c.width is not None else DEFAULT_PATCH), (c.height if c.height is not None else DEFAULT_PATCH)


def _overlap_1d(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


def honeycomb(c: Contact, y_lo: float, y_hi: float, z0: float = 0.0) -> tuple[tuple[float, float], ...]:
    """The EEVC honeycomb in series with contact ``c``: (crush force, stroke) per block its face
    loads, the force the block's strength times the area of the contact's face on the block (its
    lateral extent ``y_lo``…``y_hi``, bottoms ``z0`` higher)."""
    w, h = _patch(c)
    y, z = c.point[1], c.point[2]
    out = []
    for name, bw, bh, depth, strength, bottom in HONEYCOMB:
        area = _overlap_1d(y - w / 2, y + w / 2, y_lo, y_hi) * _overlap_1d(z - h / 2, z + h / 2, bottom + z0,
                                                                                   bottom + z0 + bh)
        if area > 0:
            out.append((strength * area, HONEYCOMB_STROKE * depth))
    return tuple(sorted(out))


def barrier_of(scenario: Scenario) -> Barrier:
    """The barrier ``scenario`` meets: its own, or the full-width rigid wall when it names none."""
    b = scenario.barrier
    if b is None:
        return Barrier()
    if not isinstance(b, Barrier):
        raise TypeError(f"scenario {scenario.name!r}: barrier must be a hingebody.barriers.Barrier, "
                        f"got {type(b).__name__}")
    return b


def place(barrier: Barrier, v: Vehicle, gap: float = 0.0) -> Placed:
    """Set ``barrier`` in front of vehicle ``v`` at t = 0, ``gap`` ahead of the first contact that
    meets it. Raises :class:`~hingebody.vehicle.ScenarioError` naming the key when it cannot be met."""
    b = barrier
    p = np.array([c.point for c in v.contacts])
    r = np.array([c.radius for c in v.contacts])
    width, yc = _width(v)
    zc = float(np.min(p[:, 2] - r))
    if b.type == "rigid_wall":
        placed = _wall(b, p, r, yc, zc, gap)
    elif b.type in ("offset_rigid", "odb"):
        placed = _offset_face(b, v, p, r, width, yc, zc, gap)
    elif b.type == "pole":
        placed = _pole(b, v, p, r, yc, zc, gap)
    elif b.type == "moving_barrier":
        placed = _trolley(b, v, p, r, width, yc, gap)
    else:
        placed = _other_car(b, v, p, r, yc, gap)
    if not placed.laws:
        placed.laws = [c.law for c in v.contacts]
        placed.crush = [()] * len(v.contacts)
    if b.type == "odb" and placed.edge is not None:
        _load_honeycomb(placed, v, placed.edge)
    return placed


def _wall(b: Barrier, p: np.ndarray, r: np.ndarray, yc: float, zc: float, gap: float) -> Placed:
    """A full-width rigid wall turned by ``b.angle``, ``gap`` ahead of the contacts (points ``p``,
    radii ``r``) that reach furthest along its normal."""
    n = np.array([math.cos(b.angle), math.sin(b.angle), 0.0])
    front = float(np.max(p @ n + r)) + gap
    centre = np.array([0.0, yc, zc]) + (front - n @ np.array([0.0, yc, zc])) * n
    return Placed(b, front, n, np.array([-n[1], n[0], 0.0]), centre)


def _offset_face(b: Barrier, v: Vehicle, p: np.ndarray, r: np.ndarray, width: float, yc: float, zc: float,
                 gap: float) -> Placed:
    """An offset rigid face (or the EEVC honeycomb's) covering ``b.overlap`` of the car's width on
    ``b.side`` (or from its inner edge at ``b.y``), ``gap`` ahead of the contacts it covers."""
    sgn = 1.0 if b.side == "left" else -1.0
    edge = b.y if b.y is not None else yc + sgn * (width / 2 - b.overlap * width)
    inside = sgn * (p[:, 1] + sgn * r - edge) > 0
    if b.type == "odb":
        w = HONEYCOMB[0][1]
        inside &= sgn * (p[:, 1] - sgn * r - edge) < w
    if not inside.any():
        raise ScenarioError("barrier.overlap" if b.y is None else "barrier.y",
                            f"the face (inner edge at y = {1e3 * edge:.0f} mm, {b.side} side) meets no contact of "
                            f"'{v.name}' (contacts at y = {1e3 * p[:, 1].min():.0f} to {1e3 * p[:, 1].max():.0f} "
                            "mm); allowed: an overlap or y that covers a contact")
    n = np.array([math.cos(b.angle), math.sin(b.angle), 0.0])
    front = float(np.max((p @ n + r)[inside])) + gap
    if b.type == "odb":
        front = float(np.max((p[:, 0] + r)[inside])) + gap
    centre = np.array([0.0, yc, zc]) + (front - n @ np.array([0.0, yc, zc])) * n
    return Placed(b, front, n, np.array([-n[1], n[0], 0.0]), centre, edge=edge)


def _pole(b: Barrier, v: Vehicle, p: np.ndarray, r: np.ndarray, yc: float, zc: float, gap: float) -> Placed:
    """A rigid pole at ``b.y`` (the car's centre by default), ``gap`` ahead of the first contact it meets."""
    y = b.y if b.y is not None else yc
    R = 0.5 * b.diameter
    near = np.abs(p[:, 1] - y) < R + r
    if not near.any():
        raise ScenarioError("barrier.y", f"a {1e3 * b.diameter:g} mm pole at y = {1e3 * y:.0f} mm meets no contact "
                                         f"of '{v.name}' (contacts at y = {_ys(p)} mm); allowed: a y within a "
                                         "pole radius of a contact")
    reach = np.where(near, p[:, 0] + np.sqrt(np.maximum((R + r) ** 2 - (p[:, 1] - y) ** 2, 0.0)), -np.inf)
    xp = float(np.max(reach)) + gap + R
    n = np.array([1.0, 0.0, 0.0])
    return Placed(b, xp - R, n, np.array([0.0, 1.0, 0.0]), np.array([xp - R, y, zc]), pole=np.array([xp, y]))


def _load_honeycomb(placed: Placed, v: Vehicle, edge: float) -> None:
    """The EEVC honeycomb on the offset face whose inner edge is at y = ``edge``: each contact's crush
    blocks, the law it meets them with and whether it meets them at all."""
    sgn = 1.0 if placed.barrier.side == "left" else -1.0
    lo, hi = sorted((edge, edge + sgn * HONEYCOMB[0][1]))
    placed.crush = [honeycomb(c, lo, hi) for c in v.contacts]
    placed.laws = [_with_crush(c, cr) for c, cr in zip(v.contacts, placed.crush)]
    placed.engaged = np.array([bool(cr) for cr in placed.crush])


def _with_crush(c: Contact, crush: tuple[tuple[float, float], ...]) -> HingeLaw:
    if not crush:
        return c.law
    try:
        return in_series(c.law, crush=crush)
    except ValueError as e:
        raise ScenarioError("barrier.type", f"contact '{c.name}' cannot load the honeycomb: {e}") from None


def _trolley(b: Barrier, v: Vehicle, p, r, width, yc, gap) -> Placed:
    """A trolley of ``b.mass`` whose face covers ``b.overlap`` of the car's width on ``b.side``, met
    head-on, rolling towards the car at ``b.speed`` (guided along x: its wheels on the ground)."""
    sgn = 1.0 if b.side == "left" else -1.0
    edge = b.y if b.y is not None else yc + sgn * (width / 2 - b.overlap * width)
    face_w = HONEYCOMB[0][1]  # the face's width: the 1,000 mm of the EEVC and MPDB blocks
    lo, hi = sorted((edge, edge + sgn * face_w))
    inside = (p[:, 1] + r > lo) & (p[:, 1] - r < hi) & (p[:, 2] + r > b.clearance) & \
        (p[:, 2] - r < b.clearance + b.height)
    if not inside.any():
        raise ScenarioError("barrier.overlap", f"the trolley's face (y {1e3 * lo:.0f} to {1e3 * hi:.0f} mm, z "
                                               f"{1e3 * b.clearance:.0f} to {1e3 * (b.clearance + b.height):.0f} mm) "
                                               f"meets no contact of '{v.name}'; allowed: a face that covers a contact")
    front = float(np.max((p[:, 0] + r)[inside])) + gap
    L, W, H = TROLLEY_SIZE
    depth = HONEYCOMB[0][3] + HONEYCOMB[1][3] if b.face == "honeycomb" else 0.0
    cog = np.array([front + depth + L / 2, 0.5 * (lo + hi), b.clearance + H / 2])
    m = b.mass
    inertia = np.diag([m * (W * W + H * H) / 12, m * (L * L + H * H) / 12, m * (L * L + W * W) / 12])
    box = Shapes(({"type": "box", "size": [L, W, H], "center": cog.tolist()},), Path("."))
    # on its wheels: it rolls along x and the ground takes its lateral and vertical loads
    trolley = Body(name="moving_barrier", mass=m, cog=cog, inertia=inertia, guide="x", shapes=box)
    placed = Placed(b, front, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]),
                    np.array([front, 0.5 * (lo + hi), b.clearance]), edge=None, engaged=inside,
                    bodies=(trolley,), velocities={"moving_barrier": np.array([-b.speed, 0.0, 0.0])},
                    accelerometers=(Accelerometer("moving_barrier", "moving_barrier", cog.copy()),),
                    heading=math.pi)
    placed.crush = [honeycomb(c, lo, hi, b.clearance - HONEYCOMB[0][5]) if ok and b.face == "honeycomb" else ()
                    for c, ok in zip(v.contacts, inside)]
    placed.laws = [_with_crush(c, cr) for c, cr in zip(v.contacts, placed.crush)]
    return placed


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _other_car(b: Barrier, v: Vehicle, p, r, yc, gap) -> Placed:
    """The other car turned to face this one (heading π + angle), its front ``gap`` ahead, its
    centreline at ``y``; its contacts paired with this car's that face them."""
    o = b.other
    if o is None:
        raise ScenarioError("barrier.vehicle", "the other vehicle is not loaded")
    heading = math.pi + b.angle
    R = _rz(heading)
    po = np.array([c.point for c in o.contacts])
    ro = np.array([c.radius for c in o.contacts])
    front_a = float(np.max(p[:, 0] + r))
    front_b = float(np.max(po[:, 0] + ro))
    _, yco = _width(o)
    t = np.array([front_a + gap + front_b, (b.y or 0.0) + yc, 0.0]) - R @ np.array([0.0, yco, 0.0])
    prefix = f"{o.name}_2." if o.name == v.name else f"{o.name}."
    bodies, joints, accels, contacts = _moved(o, prefix, R, t)
    pairs = _pairs(p, r, contacts, ro)
    if not pairs:
        raise ScenarioError("barrier.y", f"no contact of '{o.name}' faces one of '{v.name}' (within "
                                         f"{1e3 * PAIR_DISTANCE:g} mm across the impact direction); allowed: a y and "
                                         "angle at which the fronts overlap")
    pairs.sort()
    speed = b.speed
    velocities = {bd.name: R @ np.array([speed, 0.0, 0.0]) for bd in bodies}
    laws = _paired_laws(v, o, contacts, pairs)
    engaged = np.zeros(len(v.contacts), dtype=bool)
    engaged[[i for i, _ in pairs]] = True
    return Placed(b, front_a + gap, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]),
                  np.array([front_a + gap, yc, 0.0]), engaged=engaged, laws=laws, crush=[()] * len(v.contacts),
                  bodies=bodies, velocities=velocities, joints=joints, accelerometers=accels, pairs=pairs,
                  heading=heading, other_contacts=contacts)


def _moved(o: Vehicle, prefix: str, R: np.ndarray,
           t: np.ndarray) -> tuple[tuple[Body, ...], tuple[Joint, ...], tuple[Accelerometer, ...], tuple[Contact, ...]]:
    """The other car's bodies, joints, accelerometers and contacts turned by ``R`` and moved by ``t``,
    their names (and groups, bodies) with ``prefix``."""
    def move(x: np.ndarray) -> np.ndarray:
        return t + R @ x
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    bodies = tuple(replace(bd, name=prefix + bd.name, cog=move(bd.cog), inertia=R @ bd.inertia @ R.T,
                           shapes=bd.shapes.moved(T) if bd.shapes is not None else None) for bd in o.bodies)
    joints = tuple(replace(j, name=prefix + j.name, group=prefix + j.group, parent=prefix + j.parent,
                           child=prefix + j.child, location=move(j.location), frame=R @ j.frame) for j in o.joints)
    accels = tuple(Accelerometer(prefix + a.name, prefix + a.body, move(a.point)) for a in o.accelerometers)
    contacts = tuple(replace(c, name=prefix + c.name, body=prefix + c.body, point=move(c.point),
                             group=prefix + c.group) for c in o.contacts)
    return bodies, joints, accels, contacts


def _pairs(p: np.ndarray, r: np.ndarray, contacts: tuple[Contact, ...], ro: np.ndarray) -> list[tuple[int, int]]:
    """This car's contacts (points ``p``, radii ``r``) paired with the other car's that face them
    (within :data:`PAIR_DISTANCE` across the impact direction), nearest first, each used once."""
    q = np.array([c.point for c in contacts])
    d = np.hypot(p[:, None, 1] - q[None, :, 1], p[:, None, 2] - q[None, :, 2])
    pairs, used_a, used_b = [], set(), set()
    for i, j in sorted(zip(*np.nonzero(d <= PAIR_DISTANCE + r[:, None] + ro[None, :])), key=lambda ij: d[ij]):
        if i not in used_a and j not in used_b:
            pairs.append((int(i), int(j)))
            used_a.add(i)
            used_b.add(j)
    return pairs


def _paired_laws(v: Vehicle, o: Vehicle, contacts: tuple[Contact, ...], pairs: list[tuple[int, int]]) -> list[HingeLaw]:
    """Per contact of ``v`` the law it meets the other car with: in series with its partner's (named
    in ``contacts``), its own where it has none (it meets nothing)."""
    laws = [c.law for c in v.contacts]
    for i, j in pairs:
        try:
            laws[i] = in_series(v.contacts[i].law, o.contacts[j].law)
        except ValueError as e:
            raise ScenarioError("barrier.vehicle", f"contacts '{v.contacts[i].name}' and '{contacts[j].name}' "
                                                   f"cannot meet: {e}") from None
    return laws
