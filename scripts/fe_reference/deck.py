"""Write CalculiX explicit-dynamics decks for the hingebody FE reference cases.

Units in the decks: mm, tonne, s, N (MPa). Tube axis is z.

* ``axial``: square steel tube 60 x 60 x 1.5 mm on a fixed wall block at z = 0,
  driven by a heavy, very stiff rear ring (the impact mass, guided: x, y held)
  with initial velocity -v along z; node-to-surface penalty contact between the
  tube and the wall; 0.6 mm dent trigger at the wall end.
* ``bending``: the same section as a cantilever clamped at z = 0 with the heavy
  ring as tip mass; the whole structure starts in rigid rotation about the root
  (tip-mass centre moving at v along x), or (``strike``) the ring alone moves at v.

The time step is ccx's own Courant estimate (no mass scaling).

Mesh: 48 elements round the section (12 per side, ~4.9 mm), ~5 mm along the
axis, two C3D8R layers through the wall.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

B, T = 60.0, 1.5           # outer width, wall thickness [mm]
NSIDE = 12                 # elements per side
NLAYER = 2                 # elements through the wall
RING_LEN = 20.0            # the impact / tip mass: a ring continuing the section, heavy and
#                            stiff in proportion (rigid at the steel wave speed)
E, NU, RHO = 210000.0, 0.3, 7.85e-9
# multilinear hardening: (true stress MPa, plastic strain)
HARDENING = [(250.0, 0.0), (320.0, 0.03), (380.0, 0.08), (430.0, 0.15), (470.0, 0.30)]
TRIGGER_DEPTH, TRIGGER_LEN = 0.6, 35.0
WALL_HALF, WALL_EL, WALL_T = 50.0, 10.0, 10.0
CONTACT_K = 2.0e5          # penalty slope [N/mm^3]


@dataclass
class Case:
    name: str
    kind: str               # "axial" | "bending"
    mass: float             # impact / tip mass [kg]
    speed: float            # [m/s]
    duration: float         # [s]
    length: float = 300.0   # tube length [mm]
    dt_stable: float = 4.60275e-8  # ccx's Courant estimate for this mesh (sets the print rate)
    out_dt: float = 1e-5    # print interval [s]
    alpha: float | None = None  # numerical damping of ccx's alpha scheme (None: ccx default -0.05)
    ring_nel: int = 1       # ring elements along the axis
    store_rate: float = 20e3  # sample rate of the stored traces [Hz]
    strike: bool = False    # bending: only the tip ring moves at t = 0 (else rigid rotation)
    dent_faces: int | None = None  # dented faces: 2 (x = +-h) or 1 (x = +h); None: 2 if axial
    dent_at: float = 0.0    # dent start from the wall end / clamp [mm]
    slave_frac: float = 0.25  # tube length (from the wall) whose faces are contact slaves: it must
    # exceed the crush divided by ~0.7 (the folded share), or folds reach the wall unchecked
    quarter: bool = False   # axial: model the quarter x >= 0, y >= 0 with symmetry planes x = 0
    # and y = 0 (the dents are symmetric about both); forces and energies are the quarter's, x 4

    @property
    def symmetry(self) -> int:
        """The whole tube over the modelled part: 4 for a quarter, else 1."""
        return 4 if self.quarter else 1


CASES = {
    "crush_500kg_15ms": Case("crush_500kg_15ms", "axial", 500.0, 15.0, 6e-3),
    "crush_500kg_25ms": Case("crush_500kg_25ms", "axial", 500.0, 25.0, 3e-3),
    # to 150 mm of crush: slaves over 70 % of the tube. Not run to the end: ~2,000 CPU-s per
    # crash-ms here, ~4.7 h wall on two threads, more than a session (vehicles/tube_crush/README.md)
    "crush_500kg_15ms_long": Case("crush_500kg_15ms_long", "axial", 500.0, 15.0, 10.6e-3, slave_frac=0.7),
    # the same as a quarter with symmetry planes: 3.3x cheaper, but 15 % softer over the first fold
    # than the whole tube, for a cause not proven (README.md); not stored
    "crush_500kg_15ms_quarter": Case("crush_500kg_15ms_quarter", "axial", 500.0, 15.0, 10.6e-3, slave_frac=0.7,
                                     quarter=True),
    "bending_2kg_20ms": Case("bending_2kg_20ms", "bending", 2.0, 20.0, 3.5e-3, length=150.0,
                             out_dt=2e-5, store_rate=50e3),
    "bending_strike_2kg_20ms": Case("bending_strike_2kg_20ms", "bending", 2.0, 20.0, 3e-3, length=150.0,
                                    out_dt=2e-5, store_rate=50e3, strike=True, dent_faces=1, dent_at=5.0),
}


def _section(k: int) -> np.ndarray:
    """Points of node layer k (0 inner .. NLAYER outer) round the section, counter-clockwise."""
    h = (B - T) / 2.0                       # mid-wall half width
    a = h + (k / NLAYER - 0.5) * T          # this layer's half width
    s = np.linspace(-h, h, NSIDE + 1)[:-1]
    mid = np.concatenate([np.c_[np.full(NSIDE, h), s], np.c_[-s, np.full(NSIDE, h)],
                          np.c_[np.full(NSIDE, -h), -s], np.c_[s, np.full(NSIDE, -h)]])
    return mid * (a / h)


class Mesh:
    def __init__(self):
        self.nodes: list[tuple[float, float, float]] = []
        self.elsets: dict[str, list[tuple[int, list[int]]]] = {}

    def node(self, x, y, z) -> int:
        self.nodes.append((float(x), float(y), float(z)))
        return len(self.nodes)

    def element(self, elset: str, conn: list[int]) -> int:
        eid = sum(len(v) for v in self.elsets.values()) + 1
        self.elsets.setdefault(elset, []).append((eid, conn))
        return eid


def _tube(m: Mesh, case: Case) -> dict:
    dent_faces = case.dent_faces if case.dent_faces is not None else (2 if case.kind == "axial" else 0)
    nc = 4 * NSIDE
    nz_tube = round(case.length / 5.0)
    zs = np.r_[np.linspace(0.0, case.length, nz_tube + 1),
               case.length + np.linspace(0.0, RING_LEN, case.ring_nel + 1)[1:]]
    sec = [_section(k) for k in range(NLAYER + 1)]
    ids = np.zeros((len(zs), NLAYER + 1, nc), dtype=int)
    # the quarter keeps the points from mid-face x = +h (y = 0) to mid-face y = +h (x = 0)
    keep = range(NSIDE // 2, NSIDE // 2 + NSIDE + 1) if case.quarter else range(nc)
    h = (B - T) / 2.0
    for i, z in enumerate(zs):
        for k in range(NLAYER + 1):
            for j in keep:
                x, y = sec[k][j]
                on_face = abs(abs(x) - (h + (k / NLAYER - 0.5) * T)) < 1e-9
                zd = z - case.dent_at
                if dent_faces and on_face and 0.0 < zd < TRIGGER_LEN and (dent_faces == 2 or x > 0):
                    # dent on the face(s) x = +-const, deepest at mid-face
                    d = TRIGGER_DEPTH * math.sin(math.pi * zd / TRIGGER_LEN) * max(0.0, math.cos(math.pi * y / (2 * h)))
                    x -= math.copysign(d, x)
                ids[i, k, j] = m.node(x, y, z)
    faces = {"outer": [], "inner": [], "end": []}
    for i in range(len(zs) - 1):
        elset = "TUBE" if i < nz_tube else "RING"
        for k in range(NLAYER):
            for j in keep[:-1] if case.quarter else keep:
                j1 = (j + 1) % nc
                bot = [ids[i, k, j], ids[i, k + 1, j], ids[i, k + 1, j1], ids[i, k, j1]]
                top = [ids[i + 1, k, j], ids[i + 1, k + 1, j], ids[i + 1, k + 1, j1], ids[i + 1, k, j1]]
                eid = m.element(elset, bot + top)
                if elset == "TUBE" and zs[i] < case.slave_frac * case.length:
                    if k == NLAYER - 1:
                        faces["outer"].append(eid)
                    if k == 0:
                        faces["inner"].append(eid)
                    if i == 0:
                        faces["end"].append(eid)
    return {"ids": ids, "nz_tube": nz_tube, "faces": faces}


def _wall(m: Mesh, quarter: bool) -> list[int]:
    lo = 0.0 if quarter else -WALL_HALF
    n = round((WALL_HALF - lo) / WALL_EL)
    g = np.linspace(lo, WALL_HALF, n + 1)
    ids = {}
    for iz, z in enumerate((-WALL_T, 0.0)):
        for ix, x in enumerate(g):
            for iy, y in enumerate(g):
                ids[iz, ix, iy] = m.node(x, y, z)
    for ix in range(n):
        for iy in range(n):
            q = [(ix, iy), (ix + 1, iy), (ix + 1, iy + 1), (ix, iy + 1)]
            m.element("WALL", [ids[0, a, b] for a, b in q] + [ids[1, a, b] for a, b in q])
    return sorted(ids.values())


def _rigid(m: Mesh, rho: dict[str, float]) -> tuple[float, np.ndarray, float]:
    """Mass [kg], centre [mm] and moment of inertia about the y axis through the origin
    (the bending root) [kg m^2] of the tube and ring as one rigid body (2x2x2 Gauss)."""
    xyz = np.array(m.nodes)
    g = np.array([[a, b, c] for c in (-1, 1) for b in (-1, 1) for a in (-1, 1)]) / math.sqrt(3)
    sign = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                     [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]])
    mass, first, second = 0.0, np.zeros(3), 0.0
    for name, r in rho.items():
        conn = np.array([c for _, c in m.elsets[name]]) - 1
        X = xyz[conn]                                        # (el, 8, 3)
        for p in g:
            n = np.prod(1 + sign * p, axis=1) / 8            # (8,)
            dn = np.stack([sign[:, k] * np.prod(np.delete(1 + sign * p, k, axis=1), axis=1) / 8
                           for k in range(3)])               # (3, 8)
            jac = np.einsum("kn,enj->ekj", dn, X)
            w = np.abs(np.linalg.det(jac)) * r * 1e3         # kg per Gauss point
            pos = np.einsum("n,enj->ej", n, X)
            mass += w.sum()
            first += (w[:, None] * pos).sum(axis=0)
            second += (w * (pos[:, 0] ** 2 + pos[:, 2] ** 2)).sum() * 1e-6
    return float(mass), first / mass, float(second)


def _lines(ids, per=8) -> str:
    ids = list(ids)
    return "\n".join(", ".join(str(i) for i in ids[p:p + per]) for p in range(0, len(ids), per))


def write(case: Case, path: Path) -> dict:
    """Write ``path`` (.inp); return the mesh facts for the provenance record."""
    m = Mesh()
    tube = _tube(m, case)
    ids, nzt = tube["ids"], tube["nz_tube"]
    wall = _wall(m, case.quarter) if case.kind == "axial" else []
    ring_nodes = sorted(set(ids[nzt:].ravel()) - {0})
    moving = sorted(set(ids.ravel()) - {0})
    ring_vol = 4 * (B - T) * T * RING_LEN
    ring_rho = case.mass * 1e-3 / ring_vol
    # output nodes: both ends of the ring, mid-wall, at mid-face of x = +h and x = -h
    sec_mid = _section(1)
    jmid = int(np.argmin(np.abs(sec_mid[:, 1]) + np.abs(sec_mid[:, 0] - sec_mid[:, 0].max())))
    jopp = int(np.argmin(np.abs(sec_mid[:, 1]) + np.abs(sec_mid[:, 0] - sec_mid[:, 0].min())))
    rp = [ids[nzt, 1, jmid], ids[-1, 1, jmid]] + ([] if case.quarter else [ids[nzt, 1, jopp], ids[-1, 1, jopp]])
    out = []
    w = out.append
    # ccx reads at most 16 comma-separated entries a line, comment lines included
    w(f"** hingebody FE reference case {case.name}: " + "; ".join(f"{k}={v}" for k, v in asdict(case).items()))
    w("*NODE, NSET=NALL")
    for n, (x, y, z) in enumerate(m.nodes, 1):
        w(f"{n}, {x:.6f}, {y:.6f}, {z:.6f}")
    for elset, els in m.elsets.items():
        w(f"*ELEMENT, TYPE=C3D8R, ELSET={elset}")
        for eid, conn in els:
            w(f"{eid}, " + ", ".join(map(str, conn)))
    w("*NSET, NSET=MOVING\n" + _lines(moving))
    w("*NSET, NSET=RING\n" + _lines(ring_nodes))
    w("*NSET, NSET=RP\n" + _lines(rp))
    w("*ELSET, ELSET=STRUCT\nTUBE, RING")
    w("*MATERIAL, NAME=STEEL\n*ELASTIC\n" + f"{E}, {NU}\n*DENSITY\n{RHO}\n*PLASTIC")
    for s, e in HARDENING:
        w(f"{s}, {e}")
    w(f"*MATERIAL, NAME=RINGMAT\n*ELASTIC\n{float(f'{E * ring_rho / RHO:.0e}'):.6e}, {NU}\n*DENSITY\n{ring_rho:.6e}")
    w("*SOLID SECTION, ELSET=TUBE, MATERIAL=STEEL")
    w("*SOLID SECTION, ELSET=RING, MATERIAL=RINGMAT")
    root = sorted(set(ids[0].ravel()) - {0})
    if case.kind == "axial":
        w("*MATERIAL, NAME=WALLMAT\n*ELASTIC\n" + f"{E}, {NU}\n*DENSITY\n{RHO}")
        w("*SOLID SECTION, ELSET=WALL, MATERIAL=WALLMAT")
        w("*NSET, NSET=NWALL\n" + _lines(wall))
        w("*SURFACE, NAME=SSLAVE, TYPE=ELEMENT")
        for key, face in (("end", "S1"), ("outer", "S4"), ("inner", "S6")):
            for eid in tube["faces"][key]:
                w(f"{eid}, {face}")
        w("*SURFACE, NAME=SMASTER, TYPE=ELEMENT")
        for eid, _ in m.elsets["WALL"]:
            w(f"{eid}, S2")
        w("*SURFACE INTERACTION, NAME=SI\n*SURFACE BEHAVIOR, PRESSURE-OVERCLOSURE=LINEAR")
        w(f"{CONTACT_K:.3e}, 0.1")
        w("*CONTACT PAIR, INTERACTION=SI, TYPE=NODE TO SURFACE\nSSLAVE, SMASTER")
        w("*BOUNDARY\nNWALL, 1, 3\nRING, 1, 2")
        if case.quarter:  # symmetry planes through the tube's axis
            tube_nodes = sorted(set(ids[:nzt].ravel()) - {0})
            for dof, axis in ((1, 0), (2, 1)):
                w("\n".join(f"{n}, {dof}, {dof}" for n in tube_nodes if abs(m.nodes[n - 1][axis]) < 1e-9))
        w("*INITIAL CONDITIONS, TYPE=VELOCITY")
        w(f"MOVING, 3, {-case.speed * 1e3:.6f}")
    else:
        w("*NSET, NSET=ROOT\n" + _lines(root))
        w("*BOUNDARY\nROOT, 1, 3")
        zc = case.length + RING_LEN / 2
        w("*INITIAL CONDITIONS, TYPE=VELOCITY")
        omega = case.speed * 1e3 / zc       # rigid rotation about y through the root centre
        for n in (ring_nodes if case.strike else sorted(set(moving) - set(root))):
            x, _, z = m.nodes[n - 1]
            if case.strike:                     # the ring struck sideways, the tube at rest
                w(f"{n}, 1, {case.speed * 1e3:.6f}")
            else:
                w(f"{n}, 1, {omega * z:.6f}\n{n}, 3, {-omega * x:.6f}")
    dt = 1e-9                               # below the stable step: ccx uses its own
    freq = f"FREQUENCY={max(1, round(case.out_dt / case.dt_stable))}"
    w("*STEP, NLGEOM, INC=100000000")
    w("*DYNAMIC, EXPLICIT" + ("" if case.alpha is None else f", ALPHA={case.alpha}"))
    w(f"{dt:.4e}, {case.duration:.6e}")
    w(f"*NODE PRINT, NSET=RP, {freq}\nU, V")
    if case.kind == "axial":
        w(f"*NODE PRINT, NSET=NWALL, TOTALS=ONLY, {freq}\nRF")
    else:
        w(f"*NODE PRINT, NSET=ROOT, {freq}\nRF")
    w(f"*EL PRINT, ELSET=STRUCT, TOTALS=ONLY, {freq}\nELSE, ELKE")
    w("*END STEP")
    path.write_text("\n".join(out) + "\n")
    mass, cog, i_root = _rigid(m, {"TUBE": RHO, "RING": ring_rho})
    if case.quarter:  # the whole tube's
        mass, cog = case.symmetry * mass, cog * [0.0, 0.0, 1.0]
    return {"nodes": len(m.nodes), "elements": sum(len(v) for v in m.elsets.values()),
            "moving mass [kg]": mass, "moving cog [mm]": cog.round(3).tolist(),
            "inertia about the root [kg*m^2]": i_root,
            "ring_density_t_per_mm3": ring_rho, "rp_nodes": [int(i) for i in rp],
            "root_nodes": len(root), "time_step_requested_s": dt, "case": asdict(case)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("case", choices=sorted(CASES))
    p.add_argument("out", type=Path, help="deck file to write (.inp)")
    p.add_argument("--duration", type=float, help="override the case duration [s]")
    a = p.parse_args()
    case = CASES[a.case]
    if a.duration:
        case.duration = a.duration
    print(write(case, a.out))


if __name__ == "__main__":
    main()
