"""The tree engine's plan (no exudyn): a vehicle as one kinematic tree on its joint coordinates, its
hinge DOFs, and its contacts against the barrier (:mod:`hingebody.barriers`) as springs between
link points; the DOFs of both engines (:class:`Dof`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .barriers import Placed
from .errors import InputError
from .laws import HingeLaw
from .vehicle import Body, Joint, Vehicle

CROSS_MASS_FRACTION = 1e-3  # mass of a universal joint's cross, of the lighter body it joins
REVOLUTE_X, REVOLUTE_Y, REVOLUTE_Z, PRISMATIC_X = 0, 1, 2, 3  # joint type codes of hingebody._tree


class TreeUnsupported(InputError):
    """A vehicle the tree engine, asked for by name, cannot build (the redundant engine can)."""


@dataclass(frozen=True)
class Dof:
    """One spring of the model: a hinge DOF or a wall contact."""

    name: str  # hinge name, with ':ry'/':rz' for universal joints
    group: str
    law: HingeLaw
    rotational: bool
    contact: bool
    reduced_mass: float  # for the damping ratio [kg or kg·m²]


@dataclass
class _Walk:
    """The vehicle's joints as the tree is walked from the roots: bodies by name (index, mass), each
    body's non-spring joints as parent and the bodies that are a joint's child; then each placed body's
    link, each joint's DOF links and each universal joint's cross (its link and mass)."""

    index: dict[str, int]
    mass: dict[str, float]
    children: dict[str, list[Joint]]
    is_child: set[str]
    placed: dict[str, int] = field(default_factory=dict)
    coords: dict[str, list[int]] = field(default_factory=dict)  # joint name -> its DOFs' links
    cross_of: dict[str, int] = field(default_factory=dict)  # universal joint -> its cross's link
    cross_mass: dict[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, v: Vehicle) -> _Walk:
        """The walk of ``v`` before any body is placed."""
        children: dict[str, list[Joint]] = {b.name: [] for b in v.bodies}
        is_child = set()
        for j in v.joints:
            if j.kind != "spring":
                children[j.parent].append(j)
                is_child.add(j.child)
        return cls({b.name: k for k, b in enumerate(v.bodies)}, {b.name: b.mass for b in v.bodies}, children,
                   is_child)


class TreePlan:
    """A vehicle's kinematic tree (no exudyn): links with their joint types, parents, joint
    transformations and the bodies on them, and where every DOF of the model lives.

    Each group of bodies joined by joints hangs from a root body (one that is no joint's child):
    6 coordinates (x, y, z, then rotations about x, y, z) or, for a body guided along x, one.
    The joints are walked from the roots, parent to child. A revolute or torsion joint is one
    link rotating about the joint frame's e1, a prismatic one sliding along e1, a universal
    joint a cross (the redundant engine's light Cardan cross, with its mass) rotating about e2
    and the child rotating about the cross's e3; a rigid joint puts the child on its parent's
    link. A joint whose child is already in the tree closes a loop: its links (without the child)
    hang from the parent and a 6-equation constraint locks the last to the child. A hinge DOF is
    then its link's coordinate (sign -1 for slides: crush positive); a spring joint and a wall
    contact are springs between link points for the compiled kernel.
    """

    def __init__(self, v: Vehicle, speed: float, velocities: Mapping[str, np.ndarray] | None = None) -> None:
        velocities = velocities or {}
        self.friction: dict[int, float] = {}  # DOF -> Coulomb coefficient (contacts on a fixed barrier)
        self.jtype: list[int] = []
        self.parent: list[int] = []
        self.RJ: list[np.ndarray] = []
        self.pJ: list[np.ndarray] = []
        self.Rref: list[np.ndarray] = []
        self.oref: list[np.ndarray] = []
        self.on_link: list[list] = []  # per link: (mass, CoG, inertia about the CoG, body), global at reference
        self.qt0: list[float] = []
        self.closures: list[tuple] = []
        nb = len(v.bodies)
        self.body_link = [-1] * nb  # then one per cross
        self.body_rot: list[np.ndarray] = [np.eye(3)] * nb
        self.body_pos: list[np.ndarray] = [np.zeros(3)] * nb
        walk = _Walk.of(v)
        for b in v.bodies:
            if b.name in walk.is_child:
                if b.guide != "free":
                    raise TreeUnsupported(f"the tree engine cannot guide body '{b.name}' along {b.guide}: it is a "
                                          f"joint's child; use engine='redundant' (HINGEBODY_ENGINE=redundant)")
                continue
            vel = velocities.get(b.name, (speed, 0.0, 0.0))
            self._place(walk, b, self._root(b, vel))
            self._hang(v, walk, b.name)
        missing = [b.name for b in v.bodies if b.name not in walk.placed]
        if missing:
            raise TreeUnsupported(f"the tree engine found no root (a body that is no joint's child) for "
                                  f"{', '.join(missing)}; use engine='redundant' (HINGEBODY_ENGINE=redundant)")
        # the DOFs in the redundant engine's order, and the crosses in its order
        self.dofs: list[Dof] = []
        self.coord: list[int] = []
        self.csign: list[float] = []
        self.spring_of: list[int] = []
        self.springs: list[tuple] = []  # (link0, local0, link1, local1, axis in link 0, sign)
        self.hist: list[tuple] = []  # the redundant engine's spring description, on body indices
        self.cross_mass: list[float] = []
        for j in v.joints:
            self._add_joint_dofs(v, walk, j, nb)
        self.body_mass = [b.mass for b in v.bodies] + self.cross_mass
        self.body_inertia = [np.asarray(b.inertia, dtype=float) for b in v.bodies] + \
            [np.eye(3) * 0.4 * m * 0.02**2 for m in self.cross_mass]

    def _root(self, b: Body, vel: np.ndarray | tuple[float, float, float]) -> int:
        """A root body's links from the ground at initial velocity ``vel``: a slide along x, then (unless
        it is guided along x) slides along y and z and rotations about x, y, z; returns the last."""
        link = self._add(PRISMATIC_X, -1, np.eye(3), b.cog)
        self.qt0[link] = vel[0]
        if b.guide != "x":
            for t in (4, 5, REVOLUTE_X, REVOLUTE_Y, REVOLUTE_Z):
                link = self._add(t, link, np.eye(3), b.cog)
                if t in (4, 5):
                    self.qt0[link] = vel[t - 3]
        return link

    def _place(self, walk: _Walk, b: Body, link: int) -> None:
        """Body ``b`` on ``link``: its pose in the link frame and its mass on the link."""
        k = walk.index[b.name]
        walk.placed[b.name] = link
        self.body_link[k] = link
        self.body_rot[k] = self.Rref[link].T.copy()
        self.body_pos[k] = self.Rref[link].T @ (b.cog - self.oref[link])
        self.on_link[link].append((b.mass, b.cog, np.asarray(b.inertia, dtype=float), b.name))

    def _hang(self, v: Vehicle, walk: _Walk, root: str) -> None:
        """The joints below body ``root``, parent to child (breadth first): each child on the end of
        its joint's links, or a loop closed where the child is already in the tree."""
        queue = [root]
        while queue:
            name = queue.pop(0)
            for j in walk.children[name]:
                end = self._chain(walk, j, walk.placed[j.parent])
                child = v.body(j.child)
                if j.child in walk.placed:  # closes a loop
                    self._close(walk, j, end)
                else:
                    self._place(walk, child, end)
                    queue.append(j.child)

    def _chain(self, walk: _Walk, j: Joint, link: int) -> int:
        """The joint's links from ``link``; returns the last (the child's)."""
        A, at = j.frame, j.location
        if j.kind in ("revolute", "torsion"):
            link = self._add(REVOLUTE_X, link, A, at)
            walk.coords[j.name] = [link]
        elif j.kind == "prismatic":
            link = self._add(PRISMATIC_X, link, A, at)
            walk.coords[j.name] = [link]
        elif j.kind == "universal":
            cross = self._add(REVOLUTE_Y, link, A, at)
            m = CROSS_MASS_FRACTION * min(walk.mass[j.parent], walk.mass[j.child])
            self.on_link[cross].append((m, at, np.eye(3) * 0.4 * m * 0.02**2, None))
            walk.cross_of[j.name], walk.cross_mass[j.name] = cross, m
            link = self._add(REVOLUTE_Z, cross, A, at)
            walk.coords[j.name] = [cross, link]
        elif j.kind == "rigid":
            walk.coords[j.name] = []
        else:
            raise TreeUnsupported(f"the tree engine has no joint of kind {j.kind!r}; use engine='redundant' "
                                  f"(HINGEBODY_ENGINE=redundant)")
        return link

    def _close(self, walk: _Walk, j: Joint, end: int) -> None:
        """The loop that joint ``j`` closes: link ``end`` locked to its child's link by a constraint."""
        lc = walk.placed[j.child]
        if not self.on_link[end]:
            # the two links are locked together: the child's mass split between
            # them is the same body (a link without mass makes the solve singular)
            k = [i for i, it in enumerate(self.on_link[lc]) if it[3] == j.child][0]
            m, cog, J, _ = self.on_link[lc][k]
            self.on_link[lc][k] = (0.5 * m, cog, 0.5 * J, j.child)
            self.on_link[end].append((0.5 * m, cog, 0.5 * J, j.child))
        self.closures.append(((end, self.Rref[end].T @ (j.location - self.oref[end]),
                               self.Rref[end].T @ j.frame),
                              (lc, self.Rref[lc].T @ (j.location - self.oref[lc]),
                               self.Rref[lc].T @ j.frame)))

    def _add_cross(self, walk: _Walk, j: Joint, nb: int) -> int:
        """Universal joint ``j``'s cross as a body of the redundant engine (after the ``nb`` bodies);
        returns its body index."""
        cross = nb + len(self.cross_mass)
        self.cross_mass.append(walk.cross_mass[j.name])
        link = walk.cross_of[j.name]
        self.body_link.append(link)
        self.body_rot.append(self.Rref[link].T.copy())
        self.body_pos.append(self.Rref[link].T @ (j.location - self.oref[link]))
        return cross

    def _add_joint_dofs(self, v: Vehicle, walk: _Walk, j: Joint, nb: int) -> None:
        """Joint ``j``'s hinge DOFs: each a tree coordinate, or a kernel spring for a spring joint."""
        cross = self._add_cross(walk, j, nb) if j.kind == "universal" else -1
        P, C = v.body(j.parent), v.body(j.child)
        p0, p1 = j.location - P.cog, j.location - C.cog
        mass = walk.mass
        mred = mass[j.parent] * mass[j.child] / (mass[j.parent] + mass[j.child])
        axes = [j.frame[:, 1], j.frame[:, 2]] if j.kind == "universal" else [j.frame[:, 0]]
        pairs = [(walk.index[j.parent], cross), (cross, walk.index[j.child])] if cross >= 0 else \
            [(walk.index[j.parent], walk.index[j.child])]
        for i, (law, axis, dof, name, (b0, b1)) in enumerate(zip(j.laws, axes, j.dofs, j.hinge_names, pairs)):
            rot = dof.startswith("r")
            red = rotational_mass(v, j.parent, j.child, axis, j.location) if rot else mred
            self.dofs.append(Dof(name, j.group, law, rot, False, red))
            if rot:
                self.hist.append((1, b0, b1, [0.0] * 3, [0.0] * 3, axis, 1.0))
            else:
                self.hist.append((0, b0, b1, p0.tolist(), p1.tolist(), axis, -1.0))
            if j.kind == "spring":
                l0, l1 = walk.placed[j.parent], walk.placed[j.child]
                self._spring(l0, j.location, l1, j.location, self.Rref[l0].T @ axis, -1.0)
            else:
                self.coord.append(walk.coords[j.name][i])
                self.csign.append(1.0 if rot else -1.0)
                self.spring_of.append(-1)

    def _add(self, jtype: int, parent: int, Rg: np.ndarray, og: np.ndarray) -> int:
        """A link whose joint frame is ``Rg`` at ``og`` (global, at reference)."""
        Rp, op = (self.Rref[parent], self.oref[parent]) if parent >= 0 else (np.eye(3), np.zeros(3))
        self.jtype.append(jtype)
        self.parent.append(parent)
        self.RJ.append(Rp.T @ Rg)
        self.pJ.append(Rp.T @ (np.asarray(og, dtype=float) - op))
        self.Rref.append(np.array(Rg, dtype=float))
        self.oref.append(np.array(og, dtype=float))
        self.on_link.append([])
        self.qt0.append(0.0)
        return len(self.jtype) - 1

    def _spring(self, l0: int, at0, l1: int, at1, axis, sign: float) -> None:
        """A kernel spring between global reference points ``at0`` on link ``l0`` (-1: ground) and
        ``at1`` on ``l1``, along ``axis`` (local to link 0)."""
        def local(link, at):
            return at if link < 0 else self.Rref[link].T @ (at - self.oref[link])
        self.coord.append(-1)
        self.csign.append(0.0)
        self.spring_of.append(len(self.springs))
        self.springs.append((l0, local(l0, np.asarray(at0, dtype=float)), l1, local(l1, at1),
                             np.asarray(axis, dtype=float), sign))

    def add_contacts(self, v: Vehicle, placed: Placed) -> None:
        """The contacts against a flat rigid wall (no friction): springs along its normal from a point
        of the wall's plane, their radius ahead of it."""
        n = placed.normal
        for c in v.contacts:
            k = [b.name for b in v.bodies].index(c.body)
            p0 = placed.centre - c.radius * n
            self.dofs.append(Dof(c.name, c.group, c.law, False, True, v.body(c.body).mass))
            self.hist.append((0, -1, k, p0.tolist(), (c.point - v.body(c.body).cog).tolist(), n, 1.0))
            self._spring(-1, p0, self.body_link[k], c.point, n, 1.0)

    def add_barrier_contacts(self, v: Vehicle, contacts, placed: Placed) -> None:
        """The car's contacts against a barrier that is not today's wall: each a spring along the
        normal of the plane where it meets the barrier (a fixed barrier's from the ground, updated every
        step where the surface is curved; a trolley's or the other car's fixed to that body), with the
        law it meets the barrier with (in series with a honeycomb or the other car's contact)."""
        names = [b.name for b in v.bodies]
        self.contact_radius = [c.radius for c in contacts]
        pair = dict(placed.pairs)
        p = np.array([c.point for c in contacts])
        r = np.array([c.radius for c in contacts])
        p0s, ns = placed.surface(p, r)
        for i, c in enumerate(contacts):
            k = names.index(c.body)
            engaged = placed.engaged is None or bool(placed.engaged[i])
            law = placed.laws[i]
            m = v.body(c.body).mass
            l1 = self.body_link[k]
            if placed.pairs and i in pair:
                o = placed.other_contacts[pair[i]]
                ko = names.index(o.body)
                l0 = self.body_link[ko]
                m0 = v.body(o.body).mass
                at0 = o.point - (c.radius + o.radius) * placed.normal
                self._spring(l0, at0, l1, c.point, self.Rref[l0].T @ placed.normal, 1.0)
                red = m * m0 / (m + m0)
            elif placed.bodies and not placed.pairs and engaged:
                l0 = self.body_link[names.index(placed.bodies[0].name)]
                at0 = np.array([placed.front - c.radius, c.point[1], c.point[2]])
                self._spring(l0, at0, l1, c.point, self.Rref[l0].T @ placed.normal, 1.0)
                m0 = placed.bodies[0].mass
                red = m * m0 / (m + m0)
            else:
                at0 = p0s[i] if engaged else c.point + 10.0 * ns[i]  # a contact that meets nothing: a far plane
                self._spring(-1, at0, l1, c.point, ns[i], 1.0)
                red = m
                if engaged and placed.barrier.friction > 0:
                    self.friction[len(self.dofs)] = placed.barrier.friction
            self.dofs.append(Dof(c.name, c.group, law, False, True, red))
            self.hist.append((0, -1, k, at0.tolist(), (c.point - v.body(c.body).cog).tolist(), ns[i], 1.0))

    def coordinate_springs(self) -> list[tuple[int, int, float]] | None:
        """Where every DOF is one tree coordinate or the difference of two plus a constant (a tree
        of slides without loops): per DOF the coordinates (first, second; -1 for none) whose
        difference ``q[second] - q[first]`` the DOF's deformation is, less the constant; else None."""
        if self.closures:
            return None
        out = []
        for d, j in enumerate(self.coord):
            if j >= 0:
                out.append((j, -1, 0.0) if self.csign[d] < 0 else (-1, j, 0.0))
                continue
            pair = self._spring_coordinates(self.springs[self.spring_of[d]])
            if pair is None:
                return None
            out.append(pair)
        return out

    def _spring_coordinates(self, spring: tuple) -> tuple[int, int, float] | None:
        """A kernel spring as (first, second, constant) of :meth:`coordinate_springs`, or None where its
        deformation is not the difference of two slide coordinates."""
        l0, r0, l1, r1, axis, sign = spring
        a0 = axis if l0 < 0 else self.Rref[l0] @ axis
        g = self._slide_weights(l0, l1, a0, sign)
        if g is None:
            return None
        g = {k: x for k, x in g.items() if abs(x) > 1e-12}
        plus = [k for k, x in g.items() if abs(x - 1.0) < 1e-12]
        minus = [k for k, x in g.items() if abs(x + 1.0) < 1e-12]
        if len(plus) + len(minus) != len(g) or len(plus) > 1 or len(minus) > 1 or not g:
            return None
        p0 = r0 if l0 < 0 else self.oref[l0] + self.Rref[l0] @ r0
        p1 = self.oref[l1] + self.Rref[l1] @ r1
        return (minus[0] if minus else -1, plus[0] if plus else -1, float(sign * (a0 @ (p1 - p0))))

    def _slide_weights(self, l0: int, l1: int, a0: np.ndarray, sign: float) -> dict[int, float] | None:
        """Per link behind a spring's ends (``l1`` +, ``l0`` −), the weight of its coordinate in the
        spring's deformation along ``a0``; None where a rotation is behind either end."""
        g: dict[int, float] = {}
        for link, side in ((l1, 1.0), (l0, -1.0)):
            k = link
            while k >= 0:
                if self.jtype[k] < PRISMATIC_X:  # behind a rotation: not a coordinate difference
                    return None
                g[k] = g.get(k, 0.0) + side * sign * float(a0 @ self.Rref[k][:, self.jtype[k] % 3])
                k = self.parent[k]
        return g

    def inertia(self) -> tuple[list, list, list]:
        """Per link: mass, CoG and inertia about the CoG in the link frame (bodies and crosses on it)."""
        masses, coms, inertias = [], [], []
        for R, o, items in zip(self.Rref, self.oref, self.on_link):
            m = sum(it[0] for it in items)
            if m == 0.0:
                masses.append(0.0)
                coms.append(np.zeros(3))
                inertias.append(np.zeros((3, 3)))
                continue
            com = sum(it[0] * it[1] for it in items) / m
            J = np.zeros((3, 3))
            for mi, cog, Ji, _ in items:
                d = cog - com
                J += Ji + mi * (d @ d * np.eye(3) - np.outer(d, d))
            masses.append(m)
            coms.append(R.T @ (com - o))
            inertias.append(R.T @ J @ R)
        return masses, coms, inertias


def rotational_mass(v: Vehicle, parent: str, child: str, axis: np.ndarray, at: np.ndarray) -> float:
    """Reduced moment of inertia of the two bodies about the hinge axis through ``at``."""
    def j(name: str) -> float:
        b = v.body(name)
        d = b.cog - at
        return float(axis @ b.inertia @ axis + b.mass * (d @ d - (d @ axis) ** 2))
    jp, jc = j(parent), j(child)
    return jp * jc / (jp + jc)
