"""The compiled marker and sensor kinematics against exudyn's own outputs (GetObjectOutput,
GetObjectOutputBody) at random poses: exudyn computes, the kernel follows exudyn's formulas in
its order of operations, so they agree bitwise."""

import exudyn as exu
import numpy as np
import pytest
from exudyn.utilities import (
    CoordinateSpringDamper, MarkerBodiesRelativeRotationCoordinate, MarkerBodiesRelativeTranslationCoordinate,
    MarkerNodeCoordinate, NodePointGround, RigidBodyInertia,
)
from scipy.spatial.transform import Rotation

import hingebody as hb
from hingebody import _kinematics as K

from .conftest import VEHICLES

OV = exu.OutputVariableType


def _quaternion(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])  # exudyn's Euler parameters e0..e3


@pytest.fixture(scope="module")
def system():
    """Ground and two free rigid bodies; every marker kind the engine uses (relative translation
    body-body and ground-body, relative rotation) on random axes and points, each in a connector
    in both marker orders."""
    rng = np.random.default_rng(7)
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    ground = mbs.CreateGround(referencePosition=[0.0, 0.0, 0.0])
    inertia = RigidBodyInertia(mass=3.0, inertiaTensor=np.diag([0.2, 0.3, 0.4]), com=[0.0, 0.0, 0.0])
    b0 = mbs.CreateRigidBody(referencePosition=[0.1, 0.2, 0.3], inertia=inertia)
    b1 = mbs.CreateRigidBody(referencePosition=[0.5, -0.2, 0.1], inertia=inertia)
    m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
    axes = [a / np.linalg.norm(a) for a in rng.normal(size=(4, 3))] + [np.eye(3)[0], np.eye(3)[2]]
    specs = []  # (connector, kind, body0, body1, local0, local1, axis, sign)
    for axis in axes:
        p0, p1 = rng.normal(size=3), rng.normal(size=3)
        markers = [(0, pair, mbs.AddMarker(MarkerBodiesRelativeTranslationCoordinate(
            bodyNumbers=list(pair), localPosition0=p0.tolist(), localPosition1=p1.tolist(), axis0=axis.tolist())))
            for pair in ((b0, b1), (ground, b1))]
        markers.append((1, (b0, b1), mbs.AddMarker(MarkerBodiesRelativeRotationCoordinate(
            bodyNumbers=[b0, b1], axis0=axis.tolist()))))
        for kind, (o0, o1), mk in markers:
            for pair, sign in (((mk, m_ground), -1.0), ((m_ground, mk), 1.0)):
                o = mbs.AddObject(CoordinateSpringDamper(markerNumbers=list(pair), stiffness=1.0))
                specs.append((o, kind, o0, o1, p0 if kind == 0 else 0 * p0, p1 if kind == 0 else 0 * p1, axis, sign))
    mbs.Assemble()
    node = {ground: -1, **{b: mbs.GetNodeODE2Index(mbs.GetObject(b)["nodeNumber"]) for b in (b0, b1)}}
    arrays = (np.array([[node[s[2]], node[s[3]]] for s in specs]), np.array([s[1] for s in specs]),
              np.array([[s[4], s[5]] for s in specs]), np.array([s[6] for s in specs]),
              np.array([s[7] for s in specs]))
    yield mbs, (b0, b1), node, specs, arrays
    mbs.Reset()
    sc.Reset()


def _pose(mbs, rng, rel: Rotation, normalised: bool) -> tuple[np.ndarray, ...]:
    """Random positions and rates; body 1 rotated against body 0 by ``rel``."""
    ref = mbs.systemData.GetODE2Coordinates(configuration=exu.ConfigurationType.Reference)
    r0 = Rotation.random(random_state=rng)
    e = [_quaternion(r0), _quaternion(r0 * rel)]
    if not normalised:  # as a Newton iterate leaves them: |e| = 1 only to the tolerance
        e = [x * (1 + 1e-9 * rng.normal()) for x in e]
    q = np.concatenate([rng.normal(size=3), e[0], rng.normal(size=3), e[1]]) - ref
    qt, qtt = rng.normal(size=14), rng.normal(size=14)
    mbs.systemData.SetODE2Coordinates(q)
    mbs.systemData.SetODE2Coordinates_t(qt)
    mbs.systemData.SetODE2Coordinates_tt(qtt)
    return ref + q, qt, qtt


@pytest.mark.parametrize("normalised", [True, False])
def test_spring_deformations_and_rates_equal_exudyns_markers(system, normalised):
    """Displacement and Velocity of every connector at 60 random poses. Rotation markers are
    checked where the bodies turn about that marker's axis (as the revolute joints make them,
    off it by 1e-6 rad when not normalised), translations everywhere."""
    mbs, _, _, specs, arrays = system
    rng = np.random.default_rng(1 + normalised)
    axes = arrays[3]
    checked = 0
    for trial in range(60):
        k = trial % len(axes)
        rel = Rotation.from_rotvec(rng.uniform(-3.0, 3.0) * axes[k])
        if not normalised:
            rel = rel * Rotation.from_rotvec(1e-6 * rng.normal(size=3))
        q, qt, _ = _pose(mbs, rng, rel, normalised)
        x, v = K.springs(q, qt, *arrays)
        for j, s in enumerate(specs):
            if s[1] == 1 and not np.array_equal(s[6], axes[k]):
                continue
            assert x[j] == mbs.GetObjectOutput(s[0], OV.Displacement), (j, s[1])
            assert v[j] == mbs.GetObjectOutput(s[0], OV.Velocity), (j, s[1])
            checked += 1
    assert checked > 60 * 20


@pytest.mark.parametrize("normalised", [True, False])
def test_body_points_and_energy_equal_exudyns_sensors(system, normalised):
    """Position, velocity and acceleration (global, local) of random body points, rotation
    matrices and kinetic energy at random poses, against GetObjectOutputBody."""
    mbs, bodies, node, _, _ = system
    rng = np.random.default_rng(3 + normalised)
    nodes = np.array([node[b] for b in bodies])
    mass = np.full(2, 3.0)
    inertia = np.array([np.diag([0.2, 0.3, 0.4])] * 2)
    for _ in range(40):
        q, qt, qtt = _pose(mbs, rng, Rotation.random(random_state=rng), normalised)
        local = rng.normal(size=(2, 3))
        out = np.zeros((5, 2, 3))
        K.points(q, qt, qtt, nodes, local, *out)
        ke, rot, vel = np.zeros(2), np.zeros((2, 3, 3)), np.zeros((2, 3))
        K.bodies(q, qt, nodes, mass, inertia, ke, rot, vel)
        for i, b in enumerate(bodies):
            for mine, ov in zip(out[:, i], (OV.Position, OV.Velocity, OV.VelocityLocal, OV.Acceleration,
                                            OV.AccelerationLocal)):
                assert np.array_equal(mine, mbs.GetObjectOutputBody(b, ov, local[i].tolist())), ov
            assert np.array_equal(rot[i].ravel(), mbs.GetObjectOutputBody(b, OV.RotationMatrix, [0.0] * 3))
            assert np.array_equal(vel[i], mbs.GetObjectOutputBody(b, OV.Velocity, [0.0] * 3))
            assert ke[i] == mbs.GetObjectOutputBody(b, OV.KineticEnergy, [0.0] * 3)


def test_engine_reads_every_gcm_spring_as_exudyn_does():
    """At the end of a GCM crash (bodies turned, rails crushed, contacts closed) the engine's
    one-call read equals exudyn's per-connector Displacement and Velocity for all 53 springs,
    bitwise."""
    model = hb.CrashModel(hb.load_vehicle(VEHICLES / "gcm"), "ece_r33", engine="redundant")  # its connectors
    model.run()
    x, v = model._kin.read(np.ones(len(model._springs), dtype=bool))  # every rate
    mbs = model.mbs
    theirs_x = np.array([mbs.GetObjectOutput(o, OV.Displacement) for o in model._springs])
    theirs_v = np.array([mbs.GetObjectOutput(o, OV.Velocity) for o in model._springs])
    assert np.max(np.abs(theirs_x)) > 0.1  # crushed: the check is not at the undeformed state
    assert np.array_equal(x, theirs_x) and np.array_equal(v, theirs_v)
