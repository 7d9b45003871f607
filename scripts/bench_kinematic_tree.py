"""Benchmark: what exudyn's implicit solve would cost the GCM on minimal coordinates.

    python scripts/bench_kinematic_tree.py [--repeat 3]
    python scripts/bench_kinematic_tree.py --engines [--repeat 3]

``--engines`` times the real thing instead (issue 19): the GCM's ECE R33 crash on the redundant
engine, on the tree engine (``engine="tree"``: exudyn's ``ObjectGenericODE2`` with the compiled
tree dynamics) and on the tree engine built on exudyn's ``ObjectKinematicTree`` (its own
mass matrix and inertia forces, the compiled springs as its ``forceUserFunction``; numerical
Jacobian, so modified Newton), alternating in one process, with the solve's share and the
callbacks' share of the CPU.

A rough floor for idea 3 of docs/benchmarks.md, not a model of the car: an exudyn
``ObjectKinematicTree`` of 34 joint coordinates (a prismatic root of 1,100 kg, then 33
revolute and prismatic joints in a random tree of 5–60 kg links), 38 coordinate springs
carrying the engine's linear-piece user function (``b·x + a + c·v`` as a symbolic user
function) for the hinges, three coordinate constraints standing in for the loop closures,
and the engine's solver settings for 1,500 steps of 0.1 ms from 15 m/s. The 15 wall contacts
come four ways:

- none;
- linear Cartesian springs from ground to points of the links (``MarkerKinematicTreeRigid``,
  the only way exudyn gives to a point of a tree link);
- constant loads at such points (no stiffness);
- linear springs in x at points of the links, as generalized forces ``Jᵀ·F`` that a compiled
  kernel computes from the tree's own kinematics, through the tree's ``forceUserFunction``
  (its link-point positions are checked against exudyn's markers first).

Not in it: the hinge laws' pieces changing (no repeated solves), the contacts' one-sidedness
and the Python callbacks. It alternates with the GCM's ECE R33 crash, whose solve is timed
without the callbacks, and prints CPU seconds and microseconds per Newton iteration of each.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import exudyn as exu
import numpy as np
from exudyn.advancedUtilities import CreateSymbolicUserFunction
from exudyn.rigidBodyUtilities import HomogeneousTransformation, InertiaCuboid, TreeLink
from exudyn.utilities import (
    CartesianSpringDamper, CoordinateConstraint, CoordinateSpringDamper, LoadForceVector, MarkerBodyPosition,
    MarkerKinematicTreeRigid, MarkerNodeCoordinate, NodePointGround,
)
from numba import njit

import hingebody as hb
from hingebody.engine import _settings

ROOT = Path(__file__).resolve().parents[1]

LINKS, HINGES, CONTACTS, STEPS, STEP = 34, 38, 15, 1500, 1e-4
K_CONTACT, D_CONTACT = 1e5, 1e3  # [N/m], [N·s/m]
PRISMATIC = 3  # joint kind codes of the kernel: 0, 1, 2 revolute about local x, y, z


def _linear(mbs, t, itemNumber, deltaL, deltaL_t, stiffness, damping, offset):
    return stiffness * deltaL + offset + damping * deltaL_t


@njit(cache=True)
def _frames(q, kind, parent, offset, R, o, axis):
    """Link frames of the tree (joint frames unrotated, translated by ``offset``) into R, o and
    the joint axes into ``axis``."""
    for i in range(q.size):
        p = parent[i]
        for a in range(3):
            s = 0.0
            for b in range(3):
                s += offset[i, b] * (R[p, a, b] if p >= 0 else (1.0 if a == b else 0.0))
            o[i, a] = (o[p, a] if p >= 0 else 0.0) + s
        ax = 0 if kind[i] == PRISMATIC else kind[i]
        for a in range(3):
            axis[i, a] = R[p, a, ax] if p >= 0 else (1.0 if a == ax else 0.0)
        if kind[i] == PRISMATIC:
            for a in range(3):
                o[i, a] += axis[i, a] * q[i]
                for b in range(3):
                    R[i, a, b] = R[p, a, b] if p >= 0 else (1.0 if a == b else 0.0)
        else:
            c, s = np.cos(q[i]), np.sin(q[i])
            u, w = (ax + 1) % 3, (ax + 2) % 3
            for a in range(3):
                pu = R[p, a, u] if p >= 0 else (1.0 if a == u else 0.0)
                pw = R[p, a, w] if p >= 0 else (1.0 if a == w else 0.0)
                R[i, a, ax] = axis[i, a]
                R[i, a, u] = c * pu + s * pw
                R[i, a, w] = -s * pu + c * pw


@njit(cache=True)
def _point_x_row(lk, p, kind, parent, o, axis, row):
    """The x row of the Jacobian of point ``p`` on link ``lk`` into ``row`` (zero elsewhere)."""
    row[:] = 0.0
    j = lk
    while j >= 0:
        if kind[j] == PRISMATIC:
            row[j] = axis[j, 0]
        else:
            row[j] = axis[j, 1] * (p[2] - o[j, 2]) - axis[j, 2] * (p[1] - o[j, 1])
        j = parent[j]


@njit(cache=True)
def _contact_forces(q, qt, kind, parent, offset, link, local, R, o, axis, row, p, out):
    _frames(q, kind, parent, offset, R, o, axis)
    out[:] = 0.0
    for c in range(link.size):
        lk = link[c]
        for a in range(3):
            p[a] = o[lk, a] + R[lk, a, 0] * local[c, 0] + R[lk, a, 1] * local[c, 1] + R[lk, a, 2] * local[c, 2]
        _point_x_row(lk, p, kind, parent, o, axis, row)
        v = 0.0
        for j in range(q.size):
            v += row[j] * qt[j]
        f = -K_CONTACT * p[0] - D_CONTACT * v
        for j in range(q.size):
            out[j] += row[j] * f
    return out


class _Tree:
    """The random tree's structure for the compiled kernel, with work arrays."""

    def __init__(self, kind, parent, offset, link, local):
        self.args = (np.array(kind), np.array(parent), np.array(offset, dtype=float), np.array(link),
                     np.array(local, dtype=float))
        self.work = (np.zeros((LINKS, 3, 3)), np.zeros((LINKS, 3)), np.zeros((LINKS, 3)), np.zeros(LINKS),
                     np.zeros(3), np.zeros(LINKS))

    def forces(self, mbs, t, itemNumber, q, q_t):
        return _contact_forces(np.asarray(q), np.asarray(q_t), *self.args, *self.work)

    def points(self, q) -> np.ndarray:
        R, o, axis = self.work[:3]
        _frames(q, *self.args[:3], R, o, axis)
        return np.array([o[lk] + R[lk] @ c for lk, c in zip(*self.args[3:])])


def tree_model(contacts: str):
    """The kinematic tree, its springs, the contacts ('none', 'springs', 'loads' or 'forces')
    and the closures, assembled; returns (mbs, things to keep alive)."""
    rng = np.random.default_rng(0)
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    joint = [exu.JointType.RevoluteX, exu.JointType.RevoluteY, exu.JointType.RevoluteZ, exu.JointType.PrismaticX]
    links, kind, parent, offset = [], [], [], []
    for i in range(LINKS):
        m = 1100.0 if i == 0 else float(rng.uniform(5, 60))
        inertia = InertiaCuboid(density=m / 0.06, sideLengths=[0.5, 0.4, 0.3]).Translated([0.05, 0.0, 0.0])
        kind.append(PRISMATIC if i == 0 else [2, 1, 0, PRISMATIC][i % 4])
        offset.append([0.0, 0.0, 0.0] if i == 0 else list(rng.normal(scale=0.3, size=3)))
        parent.append(-1 if i == 0 else int(rng.integers(0, i)))
        links.append(TreeLink(linkInertia=inertia, jointType=joint[kind[-1]], parent=parent[-1],
                              jointHT=HomogeneousTransformation(np.eye(3), offset[-1])))
    v0 = np.zeros(LINKS)
    v0[0] = 15.0
    tree = mbs.CreateKinematicTree(listOfTreeLinks=links, initialCoordinates_t=v0, show=False)
    node = mbs.GetObject(tree)["nodeNumber"]
    ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
    coordinate = [mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=i)) for i in range(LINKS)]
    alive = [sc]
    for k in range(HINGES):
        i = k % LINKS
        k_spring = 2e6 if i == 0 else 5e4
        o = mbs.AddObject(CoordinateSpringDamper(markerNumbers=[ground, coordinate[i]], stiffness=k_spring,
                                                 damping=0.02 * k_spring, offset=0.0))
        alive.append(CreateSymbolicUserFunction(mbs, _linear, "springForceUserFunction", o))
        mbs.SetObjectParameter(o, "springForceUserFunction", alive[-1])
    wall = mbs.AddMarker(MarkerBodyPosition(bodyNumber=mbs.CreateGround(referencePosition=[0.0, 0.0, 0.0]),
                                            localPosition=[0.0, 0.0, 0.0]))
    link = [1 + 2 * k for k in range(CONTACTS)]
    local = rng.normal(scale=0.2, size=(CONTACTS, 3))
    model = _Tree(kind, parent, offset, link, local)
    points = [mbs.AddMarker(MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=lk, localPosition=list(c)))
              for lk, c in zip(link, local)] if contacts in ("springs", "loads") else []
    for point in points:
        if contacts == "loads":
            mbs.AddLoad(LoadForceVector(markerNumber=point, loadVector=[-100.0, 0.0, 0.0]))
        else:
            mbs.AddObject(CartesianSpringDamper(markerNumbers=[wall, point], stiffness=[K_CONTACT, 0.0, 0.0],
                                                damping=[D_CONTACT, 0.0, 0.0]))
    if contacts == "forces":
        mbs.SetObjectParameter(tree, "forceUserFunction", model.forces)
        alive.append(model)
    for a, b in ((3, 7), (5, 11), (13, 17)):
        mbs.AddObject(CoordinateConstraint(markerNumbers=[coordinate[a], coordinate[b]]))
    mbs.Assemble()
    if contacts == "springs":  # the kernel's link points against exudyn's markers, at a random pose
        q = rng.normal(size=LINKS)
        mbs.systemData.SetODE2Coordinates(q)
        theirs = np.array([mbs.GetMarkerOutput(p, exu.OutputVariableType.Position) for p in points])
        gap = np.max(np.abs(model.points(q) - theirs))
        print(f"kernel's link points against exudyn's markers: max difference {gap:.1e} m")
        mbs.systemData.SetODE2Coordinates(np.zeros(LINKS))
    return mbs, alive


def tree_solve(mbs) -> tuple[float, int]:
    solver = exu.MainSolverImplicitSecondOrder()
    c0 = time.process_time()
    solver.SolveSystem(mbs, _settings(STEPS, STEP))
    return time.process_time() - c0, int(solver.it.newtonStepsCount)


def engines(repeat: int) -> None:
    """The GCM crash on the redundant engine and on both tree variants, alternating."""
    from hingebody import engine
    v = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    models = {"redundant (231 coordinates, 198 constraint equations)": hb.CrashModel(v, "ece_r33", engine="redundant"),
              "tree, ObjectGenericODE2 (39 coordinates, 6 closure equations)": hb.CrashModel(v, "ece_r33",
                                                                                             engine="tree")}
    old, engine.TREE_OBJECT = engine.TREE_OBJECT, "kinematic tree"
    try:
        models["tree, ObjectKinematicTree (39 coordinates, 6 closure equations)"] = hb.CrashModel(v, "ece_r33",
                                                                                                  engine="tree")
    finally:
        engine.TREE_OBJECT = old
    runs: dict[str, list] = {name: [] for name in models}
    for m in models.values():
        m.run()  # warm-up
    for _ in range(repeat):
        for name, m in models.items():
            s = m.run().summary
            runs[name].append((s["CPU time [s]"], s["hinge update time [s]"], s["Newton iterations per step"],
                               s["Jacobian updates"]))
    for name, figures in runs.items():
        cpu, update, its, jac = min(figures)
        print(f"{name}: {cpu:.3f} s CPU (best of {len(figures)}), solve without callbacks {cpu - update:.3f} s, "
              f"callbacks {update:.3f} s, {its:.2f} Newton iterations per step, {jac} Jacobians")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--engines", action="store_true", help="time the engines instead of the rough floor")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.engines:
        engines(args.repeat)
        return
    names = {"none": "no contacts", "springs": f"{CONTACTS} link-point springs",
             "loads": f"{CONTACTS} link-point loads", "forces": f"{CONTACTS} contacts as generalized forces"}
    trees = {key: tree_model(key) for key in names}
    gcm = hb.CrashModel(hb.load_vehicle(ROOT / "vehicles" / "gcm"), "ece_r33")
    gcm.run()  # warm-up: compiled law loops
    car = "GCM ECE R33, 231 coordinates and 198 algebraic equations"
    runs: dict[str, list] = {**{f"kinematic tree, 34 coordinates, {n}": [] for n in names.values()}, car: []}
    for _ in range(args.repeat):
        for key, (mbs, _alive) in trees.items():
            runs[f"kinematic tree, 34 coordinates, {names[key]}"].append(tree_solve(mbs))
        s = gcm.run().summary
        runs[car].append((s["CPU time [s]"] - s["hinge update time [s]"],
                          round(s["Newton iterations per step"] * s["steps"])))
    for name, figures in runs.items():
        cpu, its = min(figures)
        print(f"{name}: solve {cpu:.3f} s CPU (best of {len(figures)}), {its / STEPS:.2f} Newton iterations per step, "
              f"{cpu / its * 1e6:.0f} µs per iteration")


if __name__ == "__main__":
    main()
