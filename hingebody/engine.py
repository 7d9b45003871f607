"""The exudyn assembly and solve: the only module that imports exudyn.

:class:`CrashModel` builds the multibody model of a vehicle once; :meth:`CrashModel.run`
crashes it into the wall with given group scale factors and returns a
:class:`~hingebody.result.CrashResult`. Re-running changes connector parameters
only (no rebuild). Pickling a model pickles its vehicle; the model is rebuilt
on the other side, so a run is a picklable call.

Two engines solve the same car: ``"tree"`` (the default; minimal coordinates: the hinge DOFs
are the coordinates of one generic exudyn object whose dynamics :mod:`hingebody._tree`
computes, loops closed by 6 equations each) and ``"redundant"`` (rigid bodies on their own
coordinates, joined by exudyn's joints); see docs/engine.md.
"""

from __future__ import annotations

import os
import signal
import threading
import time
import weakref
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import replace
from numbers import Real

import numpy as np

import exudyn as exu
from exudyn.utilities import (
    CoordinateConstraint, CoordinateSpringDamper, MarkerBodiesRelativeRotationCoordinate,
    MarkerBodiesRelativeTranslationCoordinate, MarkerNodeCoordinate, MassPoint, NodePoint,
    NodePointGround, RigidBodyInertia, SensorObject,
)
from exudyn.advancedUtilities import CreateSymbolicUserFunction
from exudyn.rigidBodyUtilities import HomogeneousTransformation, TreeLink
from exudyn.utilities import (
    CoordinateVectorConstraint, MarkerNodeCoordinates, NodeGenericODE2, ObjectGenericODE2,
)

from . import _kinematics, _tree
from ._steppers import SPECTRAL_RADIUS, LinearTreeStepper, Stepper, TreeStepper
from ._treeplan import (
    CROSS_MASS_FRACTION, PRISMATIC_X, Dof, TreePlan, TreeUnsupported, rotational_mass,
)
from ._treestate import Closure, TreeKinematics
from .barriers import barrier_of, place
from .errors import InputError, SimulationError, expect
from .laws import HingeLaw, LawBank, Variation, applied, in_series, varied
from .provenance import ENGINE_VARIABLE
from .result import CrashResult, RawRun, build_result
from .vehicle import RANGES, Contact, Scenario, ScenarioError, Vehicle

OV = exu.OutputVariableType
POSE_EVERY = 10  # steps between recorded body poses (pictures, animations)
ENGINES = ("redundant", "tree")  # rigid bodies and joint constraints; minimal (joint) coordinates
TREE_OBJECT = "generic"  # the tree engine's exudyn object: "generic" (ObjectGenericODE2) or "kinematic tree"


def _linear_spring(mbs, t, itemNumber, deltaL, deltaL_t, stiffness, damping, offset):
    """The hinge force within a step: the law's current linear piece ``b·x + a + c·v`` with
    b in 'stiffness', a in 'offset' and c in 'damping' (see :meth:`LawBank.linearize`)."""
    return stiffness * deltaL + offset + damping * deltaL_t


class CrashModel:
    """A vehicle's exudyn model for one scenario, built once and run many times.

    Parameters
    ----------
    vehicle : Vehicle
        What :func:`hingebody.load_vehicle` returns.
    scenario : str or Scenario, optional
        A scenario of the vehicle by name, or a Scenario; default the vehicle's first.
    engine : {"tree", "redundant"}, optional
        ``"tree"`` (the default): minimal coordinates, the hinge deformations are the joint
        coordinates of one tree (a closure constraint per closed loop). ``"redundant"``: rigid
        bodies on their own coordinates joined by joint constraints, the same car at half the
        speed. Without it, the environment variable ``HINGEBODY_ENGINE`` chooses, else the
        tree engine, or the redundant one for a vehicle the tree cannot build (a guided body
        that is a joint's child).

    Attributes
    ----------
    barrier : hingebody.barriers.Placed
        The scenario's barrier set in front of the vehicle.
    scene : Vehicle
        The vehicle with the bodies its barrier adds (a trolley, the other car): what is drawn.

    Notes
    -----
    A model pickles as its vehicle and scenario and rebuilds on the other side, so it can be
    sent to worker processes; runs share no state.

    Examples
    --------
    >>> import hingebody as hb
    >>> model = hb.CrashModel(hb.load_vehicle("vehicles/gcm"), "ece_r33")  # doctest: +SKIP
    >>> soft = model.run({"frame": 0.8})  # doctest: +SKIP
    >>> soft.pulse["B_pillar_bot"]["dynamic crush [m]"]  # doctest: +SKIP
    """

    _kin: _Kinematics | TreeKinematics  # the recorded channels, read from the engine's coordinates

    def __init__(self, vehicle: Vehicle, scenario: str | Scenario | None = None, *,
                 engine: str | None = None) -> None:
        expect(vehicle, Vehicle, "vehicle")
        expect(scenario, (str, Scenario), "scenario", none=True)
        self.vehicle = vehicle
        self.scenario = scenario if isinstance(scenario, Scenario) else vehicle.scenario(scenario)
        self.engine, chosen = _engine(engine)
        barrier = barrier_of(self.scenario)
        try:
            self.barrier = place(barrier, vehicle, self.scenario.gap)
        except ScenarioError as e:
            raise InputError(e.message, key=f"scenario.{self.scenario.name}.{e.field}") from None
        self.scene = vehicle if not self.barrier.bodies else replace(
            vehicle, bodies=vehicle.bodies + self.barrier.bodies, joints=vehicle.joints + self.barrier.joints,
            accelerometers=vehicle.accelerometers + self.barrier.accelerometers)
        redundant_can = barrier.type == "rigid_wall" and barrier.friction == 0.0  # a flat wall, no friction
        if not redundant_can and self.engine == "redundant":
            if chosen:
                raise InputError(f"{barrier.describe()} needs the tree engine; engine='redundant' solves the "
                                 "rigid wall without friction only (unset HINGEBODY_ENGINE or use engine='tree')",
                                 key="engine")
            self.engine = "tree"
        if self.engine == "tree":
            try:
                self._build_tree()
            except TreeUnsupported:
                if chosen or not redundant_can:
                    raise
                self.engine = "redundant"  # the default: the engine that can build it
                self._build()
        else:
            self._build()

    def __reduce__(self):
        return (_model, (self.vehicle, self.scenario, self.engine))

    # ------------------------------------------------------------ build
    def _build(self) -> None:
        v, sc = self.vehicle, self.scenario
        self._sc = exu.SystemContainer()
        mbs = self.mbs = self._sc.AddSystem()
        weakref.finalize(self, _release, self._sc, mbs)
        ground = mbs.CreateGround(referencePosition=[0.0, 0.0, 0.0])
        g = [0.0, 0.0, -9.81] if sc.gravity else [0.0, 0.0, 0.0]
        self._add_bodies(ground, g)
        m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
        self.dofs: list[Dof] = []
        markers: list[tuple] = []  # (marker0, marker1) per DOF, ordered so that crush is positive
        kin: list[tuple] = []  # per DOF: marker kind, bodies, local positions, axis, connector sign
        self._crosses: list[tuple[object, float]] = []  # Cardan crosses of universal joints
        for j in v.joints:
            self._add_joint(j, m_ground, g, markers, kin)
        self.wall_x = self.barrier.front
        for c in v.contacts:
            self._add_contact(c, ground, m_ground, markers, kin)
        self.bank = LawBank([d.law for d in self.dofs])
        self._springs, self._ufs = [], []
        for (m0, m1), d in zip(markers, self.dofs):
            o = mbs.AddObject(CoordinateSpringDamper(markerNumbers=[m0, m1], stiffness=1.0, damping=0.0,
                                                     offset=0.0))
            uf = CreateSymbolicUserFunction(mbs, _linear_spring, "springForceUserFunction", o)
            mbs.SetObjectParameter(o, "springForceUserFunction", uf)
            self._springs.append(o)
            self._ufs.append(uf)  # the expression tree must outlive the connector
        mbs.Assemble()
        self._kin = _Kinematics(mbs, ground, kin, self._points(), self.n_steps_for(sc))
        self._stepper = Stepper(mbs, self._springs, self.bank, self.n_steps_for(sc), sc.step, self._kin)
        self._settings = self._solver_settings()

    def _add_bodies(self, ground, g: list[float]) -> None:
        """Every body a rigid body moving at the impact speed; one guided along x on a slide."""
        mbs, sc = self.mbs, self.scenario
        self._bodies = {}
        for b in self.vehicle.bodies:
            self._bodies[b.name] = mbs.CreateRigidBody(
                referencePosition=b.cog.tolist(), initialVelocity=[sc.speed, 0.0, 0.0], gravity=g,
                inertia=RigidBodyInertia(mass=b.mass, inertiaTensor=b.inertia, com=[0.0, 0.0, 0.0]))
            if b.guide == "x":
                mbs.CreatePrismaticJoint(itemNumbers=[ground, self._bodies[b.name]], position=b.cog.tolist(),
                                         axis=[1.0, 0.0, 0.0], show=False)

    def _add_joint(self, j, m_ground, g: list[float], markers: list[tuple], kin: list[tuple]) -> None:
        """A joint's constraint (a Cardan cross for a universal one) and a DOF per hinge law: its
        marker pair (crush positive), its kinematics and its reduced mass."""
        v, mbs = self.vehicle, self.mbs
        body = {b.name: b for b in v.bodies}
        parent, child = body[j.parent], body[j.child]
        bp, bc = self._bodies[j.parent], self._bodies[j.child]
        pairs = [(bp, bc)]
        if j.kind == "universal":
            cross = self._cardan(j, bp, bc, min(parent.mass, child.mass), g)
            pairs = [(bp, cross), (cross, bc)]
        elif j.kind != "spring":
            self._joint(j.kind, bp, bc, j.location, j.frame[:, 0])
        p0, p1 = (j.location - parent.cog).tolist(), (j.location - child.cog).tolist()
        mred = parent.mass * child.mass / (parent.mass + child.mass)
        axes = [j.frame[:, 1], j.frame[:, 2]] if j.kind == "universal" else [j.frame[:, 0]]
        for law, axis, dof, name, (b0, b1) in zip(j.laws, axes, j.dofs, j.hinge_names, pairs):
            rot = dof.startswith("r")
            if rot:
                mk = mbs.AddMarker(MarkerBodiesRelativeRotationCoordinate(bodyNumbers=[b0, b1], axis0=axis.tolist()))
                jred = rotational_mass(v, j.parent, j.child, axis, j.location)
                kin.append((1, b0, b1, [0.0] * 3, [0.0] * 3, axis, 1.0))
            else:
                mk = mbs.AddMarker(MarkerBodiesRelativeTranslationCoordinate(
                    bodyNumbers=[b0, b1], localPosition0=p0, localPosition1=p1, axis0=axis.tolist()))
                kin.append((0, b0, b1, p0, p1, axis, -1.0))
            self.dofs.append(Dof(name, j.group, law, rot, False, jred if rot else mred))
            markers.append((mk, m_ground) if not rot else (m_ground, mk))  # crush positive

    def _add_contact(self, c, ground, m_ground, markers: list[tuple], kin: list[tuple]) -> None:
        """A wall contact: the gap between its point (less its radius) and the wall, along its normal."""
        body = next(b for b in self.vehicle.bodies if b.name == c.body)
        n = self.barrier.normal
        p0, axis = (self.barrier.centre - c.radius * n).tolist(), n.tolist()
        p1 = (c.point - body.cog).tolist()
        mk = self.mbs.AddMarker(MarkerBodiesRelativeTranslationCoordinate(
            bodyNumbers=[ground, self._bodies[c.body]], localPosition0=p0, localPosition1=p1, axis0=axis))
        self.dofs.append(Dof(c.name, c.group, c.law, False, True, body.mass))
        markers.append((m_ground, mk))
        kin.append((0, ground, self._bodies[c.body], p0, p1, np.array(axis), 1.0))

    def _build_tree(self) -> None:
        """The same model on minimal coordinates: one tree whose joint coordinates are the hinge
        DOFs (a root of 6 coordinates, or 1 for a body guided along x, per connected group of
        bodies), a cut joint per closed loop closing it with one 6-equation constraint. In general
        an ``ObjectGenericODE2`` whose mass matrix, inertia and spring forces (hinges, spring
        joints, wall contacts) are compiled user functions; where every spring acts on one
        coordinate or the difference of two, exudyn's coordinate springs on a constant mass
        matrix (slides only) or on exudyn's ``ObjectKinematicTree`` (a tree that rotates)."""
        v, sc = self.scene, self.scenario
        plan = self._plan = TreePlan(v, sc.speed, self.barrier.velocities)  # (it may refuse the vehicle)
        self._sc = exu.SystemContainer()
        mbs = self.mbs = self._sc.AddSystem()
        weakref.finalize(self, _release, self._sc, mbs)
        g = [0.0, 0.0, -9.81] if sc.gravity else [0.0, 0.0, 0.0]
        self.wall_x = self.barrier.front
        if self.barrier.barrier.default:
            plan.add_contacts(v, self.barrier)
        else:
            plan.add_barrier_contacts(v, self.vehicle.contacts, self.barrier)
        # contacts whose planes follow the barrier, or that carry friction, need the compiled force function
        compiled = self.barrier.curved or bool(plan.friction)
        pairs = plan.coordinate_springs() if TREE_OBJECT == "generic" and not compiled else None
        slides = all(t >= PRISMATIC_X for t in plan.jtype)
        # a tree whose springs all act on coordinates but that rotates (a bending test): exudyn's
        # own tree computes its mass matrix and inertia forces, so no Python runs inside the solve
        native = TREE_OBJECT == "kinematic tree" or (pairs is not None and not slides)
        self._tree_object = "kinematic tree" if native else "generic"
        if self._tree_object == "kinematic tree":
            links = [TreeLink(linkInertia=RigidBodyInertia(mass=m, inertiaTensor=j, com=c.tolist(),
                                                           inertiaTensorAtCOM=True),
                              jointType=_JOINT_TYPES[t], parent=p,
                              jointHT=HomogeneousTransformation(rj, pj.tolist()), graphicsDataList=[])
                     for t, p, rj, pj, m, c, j in zip(plan.jtype, plan.parent, plan.RJ, plan.pJ, *plan.inertia())]
            self._tree = mbs.CreateKinematicTree(listOfTreeLinks=links, initialCoordinates_t=plan.qt0,
                                                 gravity=g, show=False)
            node = mbs.GetObject(self._tree)["nodeNumber"]
        else:
            n = len(plan.jtype)
            node = mbs.AddNode(NodeGenericODE2(referenceCoordinates=[0.0] * n, initialCoordinates=[0.0] * n,
                                               initialCoordinates_t=plan.qt0, numberOfODE2Coordinates=n))
            self._tree = mbs.AddObject(ObjectGenericODE2(nodeNumbers=[node], massMatrix=np.zeros((n, n))))
        self.dofs = plan.dofs
        self.bank = LawBank([d.law for d in self.dofs])
        self._bodies = {b.name: k for k, b in enumerate(v.bodies)}
        self._crosses = [(None, m) for m in plan.cross_mass]
        n_steps = self.n_steps_for(sc)
        kin = self._kin = TreeKinematics(mbs, plan, self._tree_points(), n_steps, g,
                                          None if self.barrier.barrier.default else self.barrier)
        self._closures = []
        m_tree = mbs.AddMarker(MarkerNodeCoordinates(nodeNumber=node))
        m_none = mbs.AddMarker(MarkerNodeCoordinates(nodeNumber=mbs.AddNode(NodePointGround())))
        for k in range(len(plan.closures)):
            c = Closure(kin, k)
            self._closures.append(c)  # the user functions must outlive the constraint
            mbs.AddObject(CoordinateVectorConstraint(
                markerNumbers=[m_tree, m_none], scalingMarker0=np.zeros((6, 1)), constraintUserFunction=c.equations,
                jacobianUserFunction=c.jacobian))
        self._linear = pairs is not None
        follow = self.barrier.curved
        if pairs is not None:  # every spring acts on one coordinate or two: exudyn's connectors, no Python per call
            self._build_linear_tree(node, n_steps, kin, pairs, constant_mass=slides)
        elif self._tree_object == "kinematic tree":
            st = self._stepper = TreeStepper(mbs, list(range(len(self.dofs))), self.bank, n_steps, sc.step, kin)
            mbs.SetObjectParameter(self._tree, "forceUserFunction", st.forces)
        else:
            st = self._stepper = TreeStepper(mbs, list(range(len(self.dofs))), self.bank, n_steps, sc.step, kin)
            # a constant mass matrix, the initial one: the inertia forces at the iterate's
            # accelerations are in the force function, the rest of M(q) in the Jacobian
            mbs.SetObjectParameter(self._tree, "massMatrix", _tree.packed_reference_mass(
                np.zeros(len(plan.jtype)), *kin.packed))
            for name, uf in (("forceUserFunction", st.generalized), ("jacobianUserFunction", st.jacobian)):
                mbs.SetObjectParameter(self._tree, name, uf)
        self._stepper.follow = follow
        mbs.Assemble()
        self._settings = self._solver_settings()

    def _build_linear_tree(self, node: int, n_steps: int, kin: TreeKinematics,
                           pairs: list[tuple[int, int, float]], constant_mass: bool) -> None:
        """A tree where every spring's deformation is one coordinate, or the difference of two,
        plus a constant: the springs are exudyn's coordinate springs with the linear-piece user
        function, as on the redundant engine (the constant goes into the piece's offset), and no
        Python runs inside the solve. With ``constant_mass`` (slides only: bodies guided along x,
        joined by spring joints and slides) the mass matrix and gravity forces are set once; else
        exudyn's ``ObjectKinematicTree`` computes them."""
        mbs, plan = self.mbs, self._plan
        n = len(plan.jtype)
        if constant_mass:
            zero = np.zeros(n)
            h = _tree.inertial_forces(zero, zero, zero, kin.tree, kin.body_inertia, kin.gravity, kin.work,
                                      kin.scratch, np.zeros(n))
            mbs.SetObjectParameter(self._tree, "massMatrix", _tree.packed_reference_mass(zero, *kin.packed))
            mbs.SetObjectParameter(self._tree, "forceVector", (-h).tolist())
        m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
        coordinate = [mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=i)) for i in range(n)]
        springs, self._ufs = [], []
        x_ref = []
        for first, second, x0 in pairs:
            m0 = m_ground if first < 0 else coordinate[first]
            m1 = m_ground if second < 0 else coordinate[second]
            o = mbs.AddObject(CoordinateSpringDamper(markerNumbers=[m0, m1], stiffness=1.0, damping=0.0, offset=0.0))
            uf = CreateSymbolicUserFunction(mbs, _linear_spring, "springForceUserFunction", o)
            mbs.SetObjectParameter(o, "springForceUserFunction", uf)
            springs.append(o)
            self._ufs.append(uf)
            x_ref.append(x0)
        self._springs = springs
        self._stepper = LinearTreeStepper(mbs, springs, self.bank, n_steps, self.scenario.step, kin,
                                           np.array(x_ref))

    def _tree_points(self) -> dict[str, list]:
        """The recorded bodies and body points: (body index, position from its CoG) per key; bodies
        as on the redundant engine (the vehicle's, then the universal joints' crosses)."""
        v, index = self.scene, self._bodies
        return {"bodies": [(k, [0.0] * 3) for k in range(len(v.bodies) + len(self._crosses))],
                "accelerometers": [(index[a.body], (a.point - v.body(a.body).cog).tolist()) for a in v.accelerometers],
                "contacts": [(index[c.body], (c.point - v.body(c.body).cog).tolist()) for c in v.contacts]}

    def _cardan(self, j, parent, child, mass: float, gravity: list[float]):
        """A universal joint as two revolutes through a light cross (Cardan joint), so that each
        bending angle is a true single-axis rotation and its spring's work is exact."""
        m = CROSS_MASS_FRACTION * mass
        cross = self.mbs.CreateRigidBody(
            referencePosition=j.location.tolist(), initialVelocity=[self.scenario.speed, 0.0, 0.0],
            gravity=gravity, inertia=RigidBodyInertia(mass=m, inertiaTensor=np.eye(3) * 0.4 * m * 0.02**2,
                                                      com=[0.0, 0.0, 0.0]))
        self._crosses.append((cross, m))
        self._joint("revolute", parent, cross, j.location, j.frame[:, 1])
        self._joint("revolute", cross, child, j.location, j.frame[:, 2])
        return cross

    def _joint(self, kind: str, b0, b1, at: np.ndarray, axis: np.ndarray) -> None:
        """exudyn's dedicated joints (cheaper than a generic joint): revolute and torsion rotate
        about ``axis``, prismatic slides along it, rigid locks all six DOFs."""
        kw = dict(itemNumbers=[b0, b1], position=at.tolist(), show=False)
        if kind in ("revolute", "torsion"):
            self.mbs.CreateRevoluteJoint(axis=axis.tolist(), **kw)
        elif kind == "prismatic":
            self.mbs.CreatePrismaticJoint(axis=axis.tolist(), **kw)
        else:
            self.mbs.CreateGenericJoint(constrainedAxes=[1] * 6, **kw)

    def _points(self) -> dict[str, list]:
        """The recorded bodies and body points: (body, local position) per key."""
        v, origin = self.vehicle, [0.0, 0.0, 0.0]
        return {"bodies": [(o, origin) for o in [*self._bodies.values(), *(c for c, _ in self._crosses)]],
                "accelerometers": [(self._bodies[a.body], (a.point - v.body(a.body).cog).tolist())
                                   for a in v.accelerometers],
                "contacts": [(self._bodies[c.body], (c.point - v.body(c.body).cog).tolist()) for c in v.contacts]}

    @staticmethod
    def n_steps_for(sc: Scenario) -> int:
        """The number of solver steps of scenario ``sc``: ``duration / step``, rounded."""
        return int(round(sc.duration / sc.step))

    def _solver_settings(self) -> exu.SimulationSettings:
        self.n_steps = self.n_steps_for(self.scenario)
        s = _settings(self.n_steps, self.scenario.step)
        if self.engine == "tree" and self._tree_object == "generic":
            if not self._linear:
                # the compiled Jacobian is cheap: a fresh one every step takes 2.5 Newton iterations
                # a step instead of 7 (the modified Newton's contraction on an old one)
                s.timeIntegration.newton.modifiedNewtonJacUpdatePerStep = True
            # a few dozen coordinates: a dense solver assembles the object's matrices without
            # sparse triplets, and Eigen's LU factorizes in a fraction of the time exudyn's own
            # dense inverse takes (GCM crash 0.51 against 0.59 s CPU; 0.59 s on sparse triplets)
            s.linearSolver.solverType = exu.LinearSolverType.EigenDense
        return s

    def mobility(self) -> dict[str, int]:
        """Degrees of freedom and redundant constraints of the assembled joints (exudyn's
        constraint Jacobian rank); a redundant constraint makes the solve singular."""
        from exudyn.solver import ComputeSystemDegreeOfFreedom
        if isinstance(self._kin, TreeKinematics):
            self._kin.forget()
        info = ComputeSystemDegreeOfFreedom(self.mbs, self._settings, threshold=1e-10, verbose=False)
        return {"degrees of freedom": int(info["degreeOfFreedom"]),
                "redundant constraints": int(info["redundantConstraints"])}

    # ------------------------------------------------------------ run
    def group_scales(self, scales: Mapping[str, float | Variation] | None) -> np.ndarray:
        """One force factor per spring from ``{group: factor or Variation}`` (groups not named keep 1.0)."""
        return self._variations(scales)[0]

    def _variations(self, scales) -> tuple[np.ndarray, LawBank, dict[str, Variation]]:
        """The force factor per spring, the run's law bank (the model's own unless a
        :class:`~hingebody.laws.Variation` changes a group's laws) and the groups whose laws change."""
        var = _as_variations(scales)
        composites = self._composites()
        known = {d.group for d in self.dofs} | {o.group for _, _, o in composites.values() if o is not None}
        unknown = sorted(set(var) - known)
        if unknown:
            raise InputError(f"unknown group(s) {', '.join(unknown)}; groups: {', '.join(sorted(known))}",
                             key="scales")
        _check_factors(var)
        scale = np.array([var[d.group].force if d.group in var else 1.0 for d in self.dofs])
        changed = {g: v for g, v in var.items() if v.changes_laws}
        # a contact in series with a honeycomb or the other car's contact: its own law varied and scaled,
        # then composed anew (the barrier and the other car keep their own strengths)
        recompose = [i for i, (_, _, o) in composites.items()
                     if self.dofs[i].group in var or (o is not None and o.group in var)]
        if not changed and not recompose:
            return scale, self.bank, changed
        return scale, self._varied_bank(var, composites, recompose, scale), changed

    def _varied_bank(self, var: dict[str, Variation], composites: dict[int, tuple[HingeLaw, tuple, Contact | None]],
                     recompose: list[int], scale: np.ndarray) -> LawBank:
        """The run's law bank: each DOF's law varied; a contact in ``recompose`` composed anew of its
        parts' laws with their variations and force factors applied (its own factor in ``scale`` set to 1)."""
        laws = []
        for i, d in enumerate(self.dofs):
            try:
                if i in recompose:
                    own, crush, other = composites[i]
                    laws.append(in_series(applied(own, var.get(d.group)),
                                          applied(other.law, var.get(other.group)) if other else None, crush))
                    scale[i] = 1.0
                else:
                    laws.append(varied(d.law, var[d.group]) if d.group in var else d.law)
            except ValueError as e:
                raise ValueError(f"group '{d.group}', hinge '{d.name}': {e}") from None
        return LawBank(laws)

    def _composites(self) -> dict[int, tuple[HingeLaw, tuple, Contact | None]]:
        """Per contact DOF whose law is a composite: its own law, the honeycomb's blocks (force, stroke)
        and the other car's contact it meets."""
        placed = self.barrier
        dofs = [i for i, d in enumerate(self.dofs) if d.contact]
        partner = dict(placed.pairs)
        out = {}
        for k, c in enumerate(self.vehicle.contacts):
            other = placed.other_contacts[partner[k]] if k in partner else None
            if placed.crush[k] or other is not None:
                out[dofs[k]] = (c.law, placed.crush[k], other)
        return out

    def _damping(self, scale: np.ndarray, bank: LawBank) -> tuple[np.ndarray, np.ndarray]:
        """Viscous and structural damping coefficients, ratios taken of the critical
        ``2·sqrt(s·k·m)`` with the unloading stiffness and the reduced mass."""
        critical = 2.0 * np.sqrt(scale * bank.k * np.array([d.reduced_mass for d in self.dofs]))
        viscous = np.array([d.law.damping + d.law.damping_ratio * cr for d, cr in zip(self.dofs, critical)])
        return viscous, np.array([d.law.structural_damping for d in self.dofs]) * critical

    def run(self, scales: Mapping[str, float | Variation] | None = None, *, progress: bool = False) -> CrashResult:
        """Crash the vehicle into the scenario's barrier (the full-width rigid wall when it names none).

        Parameters
        ----------
        scales : dict of str to float or Variation, optional
            A factor per hinge group on the force (moment) axis of its curves, default 1.0 each;
            or a :class:`~hingebody.laws.Variation` (force, onset, stretch, unloading).
        progress : bool
            Show a progress bar of the steps.

        Returns
        -------
        CrashResult
            Every channel (``"NAME: acceleration x CFC60 [g]"`` …), the hinge traces, energies,
            pulse figures per accelerometer and the run's summary.

        Raises
        ------
        SimulationError
            When the solve diverges.
        """
        scale, bank, changed = self._variations(scales)
        damping, structural = self._damping(scale, bank)
        mbs = self.mbs
        stepper = self._stepper
        stepper.bank = bank
        stepper.reset(scale, damping, structural)
        if progress:
            from tqdm import tqdm
            stepper.bar = tqdm(total=self.n_steps, unit="step", desc=f"{self.vehicle.name} crash", leave=False)
        t0, c0 = time.perf_counter(), time.process_time()
        solver = exu.MainSolverImplicitSecondOrder()
        try:
            with _ctrl_c_stops(stepper):
                ok = solver.SolveSystem(mbs, self._settings)
            stepper.record_end(mbs)
        except Exception as e:  # exudyn raises on a failed Newton iteration
            ok, stepper.failure = False, stepper.failure or str(e).splitlines()[0]
        finally:
            if stepper.bar is not None:
                stepper.bar.close()
                stepper.bar = None
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if stepper.interrupted:
            raise KeyboardInterrupt
        stats = {"Newton iterations": int(solver.it.newtonStepsCount),
                 "Jacobian updates": int(solver.it.newtonJacobiCount),
                 "repeated solves (hinge changed its piece)": stepper.repeats, "engine": self.engine}
        if not ok or stepper.failure:
            raise SimulationError(self._diagnose())
        raw = self._collect(scale, wall, cpu, stats)
        if not (np.all(np.isfinite(raw.body_ke)) and np.all(np.isfinite(raw.force))):
            stepper.failure = "NaN in the solution"
            raise SimulationError(self._diagnose())
        result = build_result(self.scene, self.scenario, self.dofs, bank, self.wall_x, raw,
                              placed=self.barrier, own=self.vehicle)
        result.variations = {g: {"onset": v.onset, "stretch": v.stretch, "unloading": v.unloading}
                             for g, v in changed.items()}
        return result

    def _diagnose(self) -> str:
        st = self._stepper
        rate = np.nan_to_num(st.rate, nan=np.inf)
        order = np.argsort(-np.abs(rate))[:3]
        fastest = ", ".join(f"{self.dofs[i].name} ({rate[i]:.3g}/s)" for i in order)
        why = st.failure or "the solver did not converge"
        return (f"simulation of '{self.vehicle.name}' diverged near t = {st.t * 1e3:.2f} ms ({why}); "
                f"fastest-moving hinges: {fastest}. Check those laws (stiffness, clearances) or use a "
                f"smaller step.")

    def _collect(self, scale: np.ndarray, wall: float, cpu: float, stats: dict) -> RawRun:
        st, kin = self._stepper, self._kin
        tr = kin.traces(st.coef_hist)
        every = np.arange(0, self.n_steps, POSE_EVERY)  # body poses for pictures
        nb = len(self._bodies)
        return RawRun(
            time=kin.t.copy(), body_ke=tr["ke"], body_pos=tr["pos"], force=tr["force"], disp=tr["disp"],
            vel=tr["vel"], acc_global=tr["a_glob"], acc_local=tr["a_loc"], acc_pos=tr["p_acc"],
            acc_vel=tr["v_acc"], acc_vel_local=tr["v_loc"], contact_pos=tr["cpos"],
            plastic_offset=st.xp_hist, broken=st.br_hist, damping_applied=st.coef_hist[:, 2],
            structural=st.structural, pose_time=every * self.scenario.step, pose_pos=tr["pos"][every, :nb],
            pose_rot=tr["rot"][every, :nb], pose_vel=tr["body_vel"][every, :nb],
            scale=scale, wall_time=wall, cpu_time=cpu, steps=self.n_steps, update_time=st.seconds,
            friction=tr.get("friction"), friction_power=tr.get("friction_power"),
            solver_stats=stats,
            body_mass=np.array([b.mass for b in self.scene.bodies] + [m for _, m in self._crosses]))


def _settings(n_steps: int, step: float) -> exu.SimulationSettings:
    """Implicit generalized-alpha (spectral radius :data:`SPECTRAL_RADIUS`), fixed step, one thread
    (deterministic)."""
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.numberOfSteps, ti.endTime = n_steps, n_steps * step
    ti.generalizedAlpha.spectralRadius = SPECTRAL_RADIUS
    ti.newton.useModifiedNewton = True
    ti.newton.absoluteTolerance = 1e-2  # [N]: residual forces of a crash model are 1e4-1e6 N
    ti.newton.relativeTolerance = 1e-7
    ti.adaptiveStep = False
    ti.verboseMode = 0
    s.linearSolver.solverType = exu.LinearSolverType.EigenSparse
    s.solution.file.write = False
    s.solution.sensors.writePeriod = step
    s.parallel.numberOfThreads = 1
    s.timeIntegration.discontinuous.maxIterations = 8
    s.timeIntegration.discontinuous.iterationTolerance = 0.5
    s.show.computationTime = False
    return s


class _Kinematics:
    """What exudyn's spring markers and body sensors give, computed from the coordinate vector
    with exudyn's formulas (:mod:`hingebody._kinematics`): one call per read instead of one per
    connector, and the state recorded once per step instead of by sensors."""

    def __init__(self, mbs, ground, springs: list[tuple], points: dict[str, list], n_steps: int) -> None:
        self.data = data = mbs.systemData
        self.ref = data.GetODE2Coordinates(configuration=exu.ConfigurationType.Reference)

        def node(o) -> int:
            return -1 if o == ground else int(mbs.GetNodeODE2Index(mbs.GetObject(o)["nodeNumber"]))
        self.kind = np.array([s[0] for s in springs], dtype=np.int64)
        self.nodes = np.array([[node(s[1]), node(s[2])] for s in springs], dtype=np.int64).reshape(-1, 2)
        self.local = np.array([[s[3], s[4]] for s in springs], dtype=float).reshape(-1, 2, 3)
        self.axis = np.array([s[5] for s in springs], dtype=float).reshape(-1, 3)
        self.sign = np.array([s[6] for s in springs], dtype=float)
        self.points = {k: (np.array([node(o) for o, _ in p], dtype=np.int64),
                           np.array([lp for _, lp in p], dtype=float).reshape(-1, 3)) for k, p in points.items()}
        objects = [mbs.GetObject(o) for o, _ in points["bodies"]]
        self.mass = np.array([o["mass"] for o in objects], dtype=float)
        self.inertia = np.array([_inertia_tensor(o["inertia"]) for o in objects]).reshape(-1, 3, 3)
        size = (n_steps + 1, len(self.ref))
        self.q, self.qt, self.qtt, self.t = np.zeros(size), np.zeros(size), np.zeros(size), np.zeros(n_steps + 1)

    def _springs(self, q: np.ndarray, qt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _kinematics.springs(q, qt, self.nodes, self.kind, self.local, self.axis, self.sign)

    def read(self, rated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every spring's deformation, and its rate where ``rated`` (zero elsewhere), in the current
        configuration."""
        d = self.data
        x, rate = self._springs(self.ref + d.GetODE2Coordinates(copy=False), d.GetODE2Coordinates_t(copy=False))
        return x, np.where(rated, rate, 0.0)

    def forget(self) -> None:
        """Nothing kept between solves (see :meth:`TreeKinematics.forget`)."""

    def record(self, k: int, t: float) -> None:
        """The current state (q, q_t, q_tt) as sample ``k`` at time ``t``."""
        d = self.data
        self.q[k] = d.GetODE2Coordinates(copy=False)
        self.qt[k] = d.GetODE2Coordinates_t(copy=False)
        self.qtt[k] = d.GetODE2Coordinates_tt(copy=False)
        self.t[k] = t

    def traces(self, coef: np.ndarray) -> dict[str, np.ndarray]:
        """The sensor traces of the recorded samples; ``coef`` (samples, 3, springs) is the linear
        piece (b, a, c) each sample's springs acted with."""
        p = self.points
        disp, vel, ke, rot, body_vel, pos, acc, cpos = _kinematics.history(
            self.ref, self.q, self.qt, self.qtt, self.nodes, self.kind, self.local, self.axis, self.sign,
            p["bodies"][0], self.mass, self.inertia, *p["accelerometers"], *p["contacts"])
        b, a, c = coef[:, 0], coef[:, 1], coef[:, 2]
        return {"disp": disp, "vel": vel, "force": b * disp + a + c * vel,  # the connectors' user function
                "ke": ke, "rot": rot, "body_vel": body_vel, "pos": pos, "cpos": cpos,
                **dict(zip(("p_acc", "v_acc", "v_loc", "a_glob", "a_loc"), acc))}


_JOINT_TYPES = (exu.JointType.RevoluteX, exu.JointType.RevoluteY, exu.JointType.RevoluteZ,
                exu.JointType.PrismaticX, exu.JointType.PrismaticY, exu.JointType.PrismaticZ)


def _inertia_tensor(j6) -> np.ndarray:
    """exudyn's inertia 6-vector (xx, yy, zz, yz, xz, xy) as a 3x3 tensor."""
    xx, yy, zz, yz, xz, xy = (float(x) for x in j6)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@contextmanager
def _ctrl_c_stops(stepper: Stepper):
    """While exudyn solves, Ctrl-C only flags the stepper, which stops the solve at its next
    step (a KeyboardInterrupt raised inside a callback would reach exudyn as a failed user
    function); the run then raises KeyboardInterrupt. Main thread only, where signals land."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def flag(signum, frame):
        stepper.interrupted = True
    previous = signal.signal(signal.SIGINT, flag)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _release(sc, mbs) -> None:
    """Free the C++ system (exudyn keeps ~3 MB per system otherwise) and its user functions."""
    mbs.SetPreStepUserFunction(0)
    mbs.SetPostNewtonUserFunction(0)
    mbs.Reset()
    sc.Reset()


def _as_variations(scales) -> dict[str, Variation]:
    """``{group: factor or Variation}`` (None: none) as a Variation per group; TypeError for what is not."""
    if scales is None:
        scales = {}
    if not isinstance(scales, Mapping):
        raise TypeError(f"scale factors must be a mapping {{group: factor}} such as {{'frame': 0.8}} (an "
                        f"identification's factors by name: res.x_dict), got {type(scales).__name__} {scales!r}")
    for g, f in scales.items():
        if not isinstance(f, Variation) and (isinstance(f, bool) or not isinstance(f, Real)):
            raise TypeError(f"scale factor of group {g!r} must be a number such as 0.8 or a Variation, "
                            f"got {type(f).__name__} {f!r}")
    return {g: f if isinstance(f, Variation) else Variation(force=float(f)) for g, f in scales.items()}


def _check_factors(var: dict[str, Variation]) -> None:
    """InputError unless every group's force factor, stretch and unloading factor is positive and in range."""
    lo, hi, allowed = RANGES["scale"]
    for g, v in var.items():
        for what, f in (("scale factor", v.force), ("stretch", v.stretch), ("unloading factor", v.unloading)):
            if not (np.isfinite(f) and f > 0):
                raise InputError(f"{what} of group '{g}' must be a positive number, got {f!r}", key="scales")
            if not lo <= f <= hi:
                raise InputError(f"{what} of group '{g}' is {f:g}; allowed: {allowed}", key="scales")


def simulate(vehicle: Vehicle, scenario: str | Scenario | None = None, *,
             scales: dict[str, float] | None = None, progress: bool = False,
             engine: str | None = None) -> CrashResult:
    """Build and crash a vehicle once (:class:`CrashModel` re-runs without rebuilding).

    Parameters
    ----------
    vehicle : Vehicle
        What :func:`hingebody.load_vehicle` returns.
    scenario : str or Scenario, optional
        One of the vehicle's scenarios; default its first.
    scales : dict of str to float, optional
        Scale factor per hinge group (seed 001's design variables); default 1.
    progress : bool
        A progress bar on stderr.
    engine : {"redundant", "tree"}, optional
        As :class:`CrashModel`.

    Returns
    -------
    CrashResult

    Examples
    --------
    >>> result = simulate(load_vehicle("vehicles/one_element"))
    >>> abs(result.summary["energy balance error [% of initial kinetic energy]"]) < 0.1
    True
    """
    return CrashModel(vehicle, scenario, engine=engine).run(scales, progress=progress)

def _engine(engine: str | None) -> tuple[str, bool]:
    """The engine asked for, else the environment's (``HINGEBODY_ENGINE``), else "tree"; and
    whether it was asked for."""
    where = "engine"
    if engine is None:
        engine, where = os.environ.get(ENGINE_VARIABLE) or None, ENGINE_VARIABLE
        if engine is None:
            return "tree", False
        if engine not in ENGINES:  # the user's environment: an input error, one line from the CLI
            raise InputError(f"must be one of {', '.join(ENGINES)}, got {engine!r}", key=ENGINE_VARIABLE)
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ValueError(f"{where} must be one of {', '.join(ENGINES)}, got {engine!r}")
    return engine, True


def _model(vehicle: Vehicle, scenario: Scenario, engine: str) -> CrashModel:
    """A CrashModel rebuilt from its pickle."""
    return CrashModel(vehicle, scenario, engine=engine)


def law_response(law: HingeLaw, x: np.ndarray, dt: float, *, scale: float = 1.0,
                 damping: float = 0.0, structural: float = 0.0) -> dict[str, np.ndarray]:
    """Drive one hinge law inside exudyn through the prescribed deformations ``x`` (one per
    step of ``dt``, starting at t = 0) and return the connector's force, deformation and rate;
    ``damping`` and ``structural`` are viscous and structural damping coefficients."""
    x = np.asarray(x, dtype=float)
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    n_ground = mbs.AddNode(NodePointGround())
    m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=n_ground, coordinate=0))
    node = mbs.AddNode(NodePoint(referenceCoordinates=[0.0, 0.0, 0.0]))
    mbs.AddObject(MassPoint(nodeNumber=node, mass=1.0))
    m_x = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=0))
    for c in (1, 2):
        m_c = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=c))
        mbs.AddObject(CoordinateConstraint(markerNumbers=[m_ground, m_c]))
    times = dt * np.arange(len(x))
    mbs.AddObject(CoordinateConstraint(
        markerNumbers=[m_ground, m_x],
        offsetUserFunction=lambda mbs, t, itemNumber, offset: float(np.interp(t, times, x))))
    o = mbs.AddObject(CoordinateSpringDamper(markerNumbers=[m_ground, m_x], stiffness=0.0, damping=0.0,
                                             offset=0.0))
    uf = CreateSymbolicUserFunction(mbs, _linear_spring, "springForceUserFunction", o)
    mbs.SetObjectParameter(o, "springForceUserFunction", uf)
    sensors = {key: mbs.AddSensor(SensorObject(objectNumber=o, outputVariableType=ov, storeInternal=True,
                                               writeToFile=False))
               for key, ov in (("force", OV.Force), ("x", OV.Displacement), ("v", OV.Velocity))}
    stepper = Stepper(mbs, [o], LawBank([law]), len(x) - 1, dt, outputs=(OV.Displacement, OV.Velocity))
    stepper.reset(np.array([scale]), np.array([damping]), np.array([structural]))
    mbs.Assemble()
    settings = _settings(len(x) - 1, dt)
    try:
        exu.MainSolverImplicitSecondOrder().SolveSystem(mbs, settings)
        return {key: mbs.GetSensorStoredData(i)[:, 1] for key, i in sensors.items()}
    finally:
        _release(sc, mbs)
