"""Derive the hinge curves of vehicles/tube_crush and vehicles/tube_bending from the stored
CalculiX traces (seed 000 Sec. 3.4: force-deformation characteristics measured in a reference
model and prescribed for the substitute model's elements).

    python scripts/fe_reference/derive.py

* crush: the wall force over crush of condition 1 (``CONDITION_1``), averaged over
  1.5 mm crush bins; beyond the last FE point the mean force of the last fold wavelength
  (35 mm) holds.
* bending: the clamp's reaction moment (section moment at the root) over the tip's rotation
  about the root, ``bending_2kg_20ms``, at each stored 50 kHz sample.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CRUSH = ROOT / "vehicles" / "tube_crush"
BENDING = ROOT / "vehicles" / "tube_bending"
FOLD = 0.035      # fold wavelength [m]
BIN = 1.5e-3      # crush bin [m]
CONDITION_1 = "crush_500kg_15ms"   # the stored trace the crush curve comes from (scenario 500kg_15ms)


def read_trace(path: Path) -> dict[str, np.ndarray]:
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    cols = lines[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    return {c: data[:, i] for i, c in enumerate(cols)}


def crush_curve(tr: dict[str, np.ndarray]) -> np.ndarray:
    """(crush [m], force [N]) points: bin means of the wall force over crush."""
    u, f = tr["crush [m]"], tr["wall force [N]"]
    edges = np.arange(0.0, u[-1] + 1e-12, BIN)
    pts = [(0.0, f[0])]
    for lo, hi in itertools.pairwise(edges):
        sel = (u > lo) & (u <= hi)
        if sel.any():
            pts.append((0.5 * (lo + hi), float(f[sel].mean())))
    tail = f[u > u[-1] - FOLD].mean()
    pts.append((u[-1] + BIN, float(tail)))
    return np.array(pts)


def bending_curve(tr: dict[str, np.ndarray]) -> np.ndarray:
    """(rotation [rad], moment [N*m]) points: the clamp's reaction moment (the section moment at
    the root) at each stored sample over the tip's rotation about the root, from (0, 0)."""
    th, m = tr["rotation [rad]"], tr["root moment [N*m]"]
    stop = int(np.argmax(th)) + 1
    return np.r_[[[0.0, 0.0]], np.c_[th[1:stop], m[1:stop]]]


def write_curve(path: Path, pts: np.ndarray, header: str, cols: str, scale: tuple[float, float]) -> None:
    with open(path, "w") as fh:
        fh.writelines(f"# {line}\n" for line in header.strip().splitlines())
        fh.write(cols + "\n")
        fh.writelines(f"{x * scale[0]:.4g},{y * scale[1]:.5g}\n" for x, y in pts)


def main() -> None:
    tr = read_trace(CRUSH / "reference" / f"{CONDITION_1}.csv")
    pts = crush_curve(tr)
    (CRUSH / "curves").mkdir(exist_ok=True)
    write_curve(CRUSH / "curves" / "tube_crush.csv", pts,
                "Crush characteristic of the 60x60x1.5 mm steel tube, derived by\n"
                f"scripts/fe_reference/derive.py from reference/{CONDITION_1}.csv (CalculiX):\n"
                f"wall force averaged over {BIN * 1e3:g} mm crush bins; the last point holds the mean\n"
                f"force of the last {FOLD * 1e3:g} mm (constant beyond).",
                "crush [mm],force [kN]", (1e3, 1e-3))
    trb = read_trace(BENDING / "reference" / "bending_2kg_20ms.csv")
    ptsb = bending_curve(trb)
    (BENDING / "curves").mkdir(exist_ok=True)
    write_curve(BENDING / "curves" / "tube_bending.csv", ptsb,
                "Bending characteristic (moment over rotation) of the 60x60x1.5 mm steel tube\n"
                "clamped at the root, derived by scripts/fe_reference/derive.py from\n"
                "reference/bending_2kg_20ms.csv (CalculiX): the clamp's reaction moment over the\n"
                "tip rotation about the root, one point per 50 kHz sample (constant beyond).",
                "rotation [rad],moment [N*m]", (1.0, 1.0))
    print(f"crush: {len(pts)} points, bending: {len(ptsb)} points")


if __name__ == "__main__":
    main()
