"""The tree engine's state (no exudyn): the DOFs read from the tree coordinates, the states recorded
every step, the contacts' planes following a curved barrier, loop closures, and the traces of the
recorded states (:mod:`hingebody._tree`, :mod:`hingebody._kinematics`, compiled)."""

from __future__ import annotations

import numpy as np

from . import _kinematics, _tree
from ._treeplan import TreePlan
from .barriers import Placed


class Closure:
    """A loop closure's constraint equations and their Jacobian (:func:`_tree.closure`, compiled)."""

    def __init__(self, kin: TreeKinematics, k: int) -> None:
        self.kin, self.k = kin, k

    def equations(self, mbs, t, itemNumber, q, q_t, velocityLevel):
        return _tree.packed_closure(self.kin.state()[0], self.k, *self.kin.packed)[0]

    def jacobian(self, mbs, t, itemNumber, q, q_t, velocityLevel):
        return _tree.packed_closure(self.kin.state()[0], self.k, *self.kin.packed)[1]


class TreeKinematics:
    """The tree engine's reads and records: the DOFs from the tree coordinates (compiled, one call
    per read), the state recorded once per step, and the traces of the redundant engine computed
    from the recorded states' body poses with the same formulas (:func:`_kinematics.history`)."""

    def __init__(self, mbs, plan: TreePlan, points: dict[str, list], n_steps: int, gravity: list[float],
                 barrier: Placed | None = None) -> None:
        self.data = mbs.systemData
        n = len(plan.jtype)
        masses, coms, inertias = plan.inertia()
        self.body_inertia = (np.array(masses, dtype=float), np.array(coms, dtype=float).reshape(-1, 3),
                             np.array(inertias, dtype=float).reshape(-1, 3, 3))
        self.gravity = np.array(gravity, dtype=float)
        self._state: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.packed = _tree.pack({**_model_fields(plan, (masses, coms, inertias), gravity), **_work_fields(plan)})
        # zeros, then composite masses, first moments, inertias, subtree forces, moments, a CoG, an
        # inertia tensor, a gradient (kept zero between uses) and its entries
        self.scratch = (np.zeros(n), np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3)),
                        np.zeros((n, 3)), np.zeros(3), np.zeros((3, 3)), np.zeros(n), np.zeros(2 * n, dtype=np.int64))
        self.tree = (np.array(plan.jtype, dtype=np.int64), np.array(plan.parent, dtype=np.int64),
                     np.array(plan.RJ, dtype=float).reshape(-1, 3, 3), np.array(plan.pJ, dtype=float).reshape(-1, 3))
        self.springs = _spring_arrays(plan.springs)
        self.dof_map = (np.array(plan.coord, dtype=np.int64), np.array(plan.csign, dtype=float),
                        np.array(plan.spring_of, dtype=np.int64))
        self.work = (np.zeros((n, 3, 3)), *(np.zeros((n, 3)) for _ in range(6)))
        self.out = np.zeros(n)
        self.body = (np.array(plan.body_link, dtype=np.int64), np.array(plan.body_rot, dtype=float).reshape(-1, 3, 3),
                     np.array(plan.body_pos, dtype=float).reshape(-1, 3))
        self._set_history(plan, points)
        size = (n_steps + 1, n)
        self.q, self.qt, self.qtt, self.t = np.zeros(size), np.zeros(size), np.zeros(size), np.zeros(n_steps + 1)
        self.barrier = barrier
        if barrier is not None:
            self._set_contacts(plan, n_steps, barrier)

    def _set_history(self, plan: TreePlan, points: dict[str, list]) -> None:
        """The redundant engine's description of the springs, points and bodies, for :meth:`traces`."""
        h = plan.hist
        self.kind = np.array([s[0] for s in h], dtype=np.int64)
        self.nodes = np.array([[7 * s[1] if s[1] >= 0 else -1, 7 * s[2] if s[2] >= 0 else -1] for s in h],
                              dtype=np.int64).reshape(-1, 2)
        self.local = np.array([[s[3], s[4]] for s in h], dtype=float).reshape(-1, 2, 3)
        self.axis = np.array([s[5] for s in h], dtype=float).reshape(-1, 3)
        self.sign = np.array([s[6] for s in h], dtype=float)
        self.points = {k: (np.array([7 * b for b, _ in p], dtype=np.int64),
                           np.array([lp for _, lp in p], dtype=float).reshape(-1, 3)) for k, p in points.items()}
        self.mass = np.array(plan.body_mass, dtype=float)
        self.inertia = np.array(plan.body_inertia, dtype=float).reshape(-1, 3, 3)
        self.ref = np.zeros(7 * len(plan.body_link))

    def _set_contacts(self, plan: TreePlan, n_steps: int, barrier: Placed) -> None:
        """The contacts against a barrier that is not today's wall: their springs, the views onto their
        planes in the packed model, and what :meth:`record` keeps of them every step."""
        sp = plan.springs
        self.contact_dofs = np.array([d for d, dof in enumerate(plan.dofs) if dof.contact], dtype=np.int64)
        self.contact_springs = np.array([plan.spring_of[d] for d in self.contact_dofs], dtype=np.int64)
        self.contact_link = np.array([sp[s][2] for s in self.contact_springs], dtype=np.int64)
        self.contact_local = np.array([sp[s][3] for s in self.contact_springs], dtype=float).reshape(-1, 3)
        nc = len(self.contact_dofs)
        self.contact_radius = np.array(plan.contact_radius, dtype=float)
        self.contact_engaged = np.ones(nc, dtype=bool) if barrier.engaged is None else barrier.engaged.copy()
        self.all_rated = np.ones(len(plan.dofs), dtype=bool)
        self.contact_x, self.contact_xt = np.zeros((n_steps + 1, nc)), np.zeros((n_steps + 1, nc))
        self.spring_local = _tree.field(*self.packed, "local")
        self.spring_axis = _tree.field(*self.packed, "axis")
        self.kept_q = _tree.field(*self.packed, "qr")
        self.initial_planes = (self.spring_local.copy(), self.spring_axis.copy())
        self.mu = np.array([plan.friction.get(int(d), 0.0) for d in self.contact_dofs])
        self.slide, self.slide_factor = np.zeros((n_steps + 1, nc)), np.zeros((n_steps + 1, nc))

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The system's current coordinates, rates and accelerations, as the user functions are
        given them (exudyn hands the first two over as lists, 1.5 µs each to convert; the Newton
        iterate's accelerations are the ones its residual multiplies by the mass matrix): views
        onto exudyn's vectors, taken at the first call after :meth:`forget`
        (tests/test_engine_tree.py checks them against the lists through a whole crash)."""
        if self._state is None:
            d = self.data
            self._state = (d.GetODE2Coordinates(copy=False), d.GetODE2Coordinates_t(copy=False),
                           d.GetODE2Coordinates_tt(copy=False))
        return self._state

    def forget(self) -> None:
        """Take the views anew at the next call (before a solve: the solver may allocate anew), and the
        contacts' planes back to where they meet the barrier at t = 0."""
        self._state = None
        if self.barrier is not None:
            self.spring_local[:], self.spring_axis[:] = self.initial_planes
            self.kept_q[:] = np.nan

    def read(self, rated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every DOF's deformation, and its rate where ``rated`` (zero elsewhere), in the current
        configuration."""
        q, qt, _ = self.state()
        return _tree.packed_read(q, qt, rated, *self.packed)

    def forces(self, q, qt, coef: np.ndarray) -> np.ndarray:
        return _tree.forces(q, qt, coef[0], coef[1], coef[2], self.tree, self.springs, *self.dof_map, self.work,
                            self.out)

    def record(self, k: int, t: float) -> None:
        self.q[k], self.qt[k], self.qtt[k] = self.state()
        self.t[k] = t
        if self.barrier is not None:  # the contacts as their laws saw them (the planes move)
            x, xt = _tree.packed_read(self.q[k], self.qt[k], self.all_rated, *self.packed)
            self.contact_x[k], self.contact_xt[k] = x[self.contact_dofs], xt[self.contact_dofs]
            if self.mu.any():
                _tree.frames(self.q[k], self.qt[k], np.empty(0), *self.tree, *self.work)
                R, o, w, v = self.work[:4]
                link, local, axis = self.springs[0], self.spring_local, self.spring_axis
                for i in np.flatnonzero(self.mu):
                    _, _, speed, inv = _tree.sliding(R, o, w, v, link, local, axis, self.contact_springs[i],
                                                     _tree.VREG)
                    self.slide[k, i] = speed
                    self.slide_factor[k, i] = speed * inv

    def follow_barrier(self) -> None:
        """Each contact's plane anew at the nearest point of a curved barrier (a pole, a rounded edge), at
        the current state: the plane of the step to come."""
        q, qt, _ = self.state()
        _tree.frames(q, qt, np.empty(0), *self.tree, *self.work)
        R, o = self.work[0], self.work[1]
        p = o[self.contact_link] + np.einsum("kij,kj->ki", R[self.contact_link], self.contact_local)
        assert self.barrier is not None
        p0, n = self.barrier.surface(p, self.contact_radius)
        far = ~self.contact_engaged
        p0[far] = p[far] + 10.0 * n[far]
        self.spring_local[self.contact_springs, 0] = p0
        self.spring_axis[self.contact_springs] = n
        self.kept_q[:] = np.nan  # a kept read was of the planes before

    def traces(self, coef: np.ndarray) -> dict[str, np.ndarray]:
        """As :meth:`_Kinematics.traces`, from the recorded tree states."""
        X, Xt, Xtt = _tree.body_coordinates(self.q, self.qt, self.qtt, self.tree, *self.body, self.work)
        p = self.points
        disp, vel, ke, rot, body_vel, pos, acc, cpos = _kinematics.history(
            self.ref, X, Xt, Xtt, self.nodes, self.kind, self.local, self.axis, self.sign,
            p["bodies"][0], self.mass, self.inertia, *p["accelerometers"], *p["contacts"])
        b, a, c = coef[:, 0], coef[:, 1], coef[:, 2]
        extra = {}
        if self.barrier is not None:
            disp[:, self.contact_dofs], vel[:, self.contact_dofs] = self.contact_x, self.contact_xt
        if self.barrier is not None and self.mu.any():
            f = (b * disp + a + c * vel)[:, self.contact_dofs]
            friction = self.mu * np.maximum(f, 0.0) * self.slide_factor  # as the force function applied it
            extra = {"friction": friction, "friction_power": friction * self.slide}
        return {"disp": disp, "vel": vel, "force": b * disp + a + c * vel, **extra,
                "ke": ke, "rot": rot, "body_vel": body_vel, "pos": pos, "cpos": cpos,
                **dict(zip(("p_acc", "v_acc", "v_loc", "a_glob", "a_loc"), acc))}


def _spring_arrays(sp: list[tuple]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel springs' links (k, 2), local points (k, 2, 3), axes (k, 3) and signs (k,)."""
    return (np.array([[s[0], s[2]] for s in sp], dtype=np.int64).reshape(-1, 2),
            np.array([[s[1], s[3]] for s in sp], dtype=float).reshape(-1, 2, 3),
            np.array([s[4] for s in sp], dtype=float).reshape(-1, 3),
            np.array([s[5] for s in sp], dtype=float))


def _model_fields(plan: TreePlan, links: tuple[list, list, list], gravity: list[float]) -> dict:
    """The packed model's fields that describe the tree: links, springs, DOFs, loop closures, the
    links' masses, CoGs and inertias (``links``, as :meth:`TreePlan.inertia`), gravity and friction."""
    masses, coms, inertias = links
    link, local, axis, sign = _spring_arrays(plan.springs)
    nd = len(plan.coord)
    return {
        "jtype": plan.jtype, "parent": plan.parent, "link": link, "coord": plan.coord, "spring_of": plan.spring_of,
        "closure_link": np.array([[c[0][0], c[1][0]] for c in plan.closures], dtype=np.int64).reshape(-1, 2),
        "RJ": np.array(plan.RJ).reshape(-1, 3, 3), "pJ": np.array(plan.pJ).reshape(-1, 3),
        "mass": masses, "com": np.array(coms).reshape(-1, 3), "inertia": np.array(inertias).reshape(-1, 3, 3),
        "gravity": gravity, "local": local, "axis": axis, "sign": sign, "csign": plan.csign,
        "closure_pos": np.array([[c[0][1], c[1][1]] for c in plan.closures], dtype=float).reshape(-1, 2, 3),
        "closure_rot": np.array([[c[0][2], c[1][2]] for c in plan.closures], dtype=float).reshape(-1, 2, 3, 3),
        "mu": np.array([plan.friction.get(d, 0.0) for d in range(nd)], dtype=float)}


def _work_fields(plan: TreePlan) -> dict:
    """The packed model's working space: the compiled kernels' per-link frames, motions and forces, the
    mass matrix and its Jacobian, the DOFs' reads and the kept reads (NaN: none kept)."""
    n, nd, nk = len(plan.jtype), len(plan.coord), len(plan.closures)
    return {
        "idx": np.zeros(2 * n, dtype=np.int64),
        **{k: np.zeros((n, 3)) for k in ("o", "w", "v", "al", "a", "u", "s1", "F", "N")},
        "R": np.zeros((n, 3, 3)), "th": np.zeros((n, 3, 3)), "zero": np.zeros(n), "mc": np.zeros(n),
        "pc": np.zeros(3), "Jg": np.zeros((3, 3)), "g": np.zeros(n), "M": np.zeros((n, n)), "J": np.zeros((n, n)),
        "out": np.zeros(n), "x": np.zeros(nd), "xt": np.zeros(nd), "C": np.zeros((nk, 6)),
        "CJ": np.zeros((nk, 6, n)), "M0": np.zeros((n, n)), "qc": np.full(n, np.nan),
        "qr": np.full(n, np.nan), "qtr": np.full(n, np.nan)}
