"""Print the figures of vehicles/tube_crush/README.md from the stored CalculiX traces and from
hingebody's runs of the derived vehicle against them.

    python scripts/fe_reference/figures.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import derive

import hingebody as hb
from hingebody.metrics import iso18571
from hingebody.signals import cfc_filter

CASES = {derive.CONDITION_1: "500kg_15ms", "crush_500kg_25ms": "500kg_25ms"}


def fe_facts(case: str) -> None:
    ref = derive.CRUSH / "reference"
    tr, prov = derive.read_trace(ref / f"{case}.csv"), json.loads((ref / f"{case}.json").read_text())
    t, f, v, u = tr["time [s]"], tr["wall force [N]"], tr["mass velocity [m/s]"], tr["crush [m]"]
    e0 = prov["initial kinetic energy [J]"]
    bal = tr["internal energy [J]"] + tr["kinetic energy [J]"] + tr["contact energy [J]"] - e0
    work = np.r_[0.0, np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(u))]
    impulse = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))
    m_ring, m_tube = prov["impact mass [kg]"], prov["moving mass [kg]"] - prov["impact mass [kg]"]
    p = m_ring * v + m_tube * (1.0 - u / (prov["tube length [mm]"] * 1e-3)) * v
    print(f"## {case}")
    print(f"run reached / requested: {prov['end time [s]'] * 1e3:.2f} / {prov['duration requested [s]'] * 1e3:g} ms;"
          f" CPU {prov['cpu time [s]']} s, wall {prov['wall time [s]']} s")
    print(f"E0 {e0 / 1e3:.2f} kJ; energy balance max {100 * np.max(np.abs(bal)) / e0:.2f} % of E0; "
          f"KE loss vs wall-force work max "
          f"{100 * np.max(np.abs(e0 - tr['kinetic energy [J]'] - work)) / e0:.3f} % of E0")
    print(f"wall impulse {impulse:.1f} N*s vs momentum change {p[0] - p[-1]:.1f} N*s")
    absorbed = e0 - tr["kinetic energy [J]"]
    trail = absorbed - tr["internal energy [J]"] - tr["contact energy [J]"]
    late = absorbed > 0.05 * absorbed[-1]
    print(f"element energies trail E0 - E_kin by {100 * trail[-1] / absorbed[-1]:.1f} % of the absorbed energy at "
          f"the end, at most {100 * np.max(trail[late] / absorbed[late]):.1f} % (beyond the first 5 %)")
    dt = t[1] - t[0]
    pre = round(0.01 / dt)  # 10 ms of rest before the impact
    print(f"peak wall force (50 us mean) {f.max() / 1e3:.1f} kN at {u[np.argmax(f)] * 1e3:.2f} mm; CFC180 "
          f"{cfc_filter(np.r_[np.zeros(pre), f], dt, 180)[pre:].max() / 1e3:.1f} kN")
    fs = np.convolve(f, np.ones(5) / 5, mode="same")
    ext = [i for i in range(3, len(fs) - 3)
           if (fs[i] == fs[i - 3:i + 4].max() or fs[i] == fs[i - 3:i + 4].min()) and u[i] > 5e-3]
    print("extremes (5-sample smoothing, beyond 5 mm): " + ", ".join(
        f"{'peak' if fs[i] == fs[max(i - 3, 0):i + 4].max() else 'trough'} {fs[i] / 1e3:.1f} kN at {u[i] * 1e3:.1f} mm"
        for i in ext))
    for lo in (0.0, 0.010):
        sel = u >= lo
        print(f"mean force {lo * 1e3:g} mm to end: {np.trapezoid(f[sel], u[sel]) / (u[-1] - u[sel][0]) / 1e3:.1f} kN")
    print(f"crush {u[-1] * 1e3:.1f} mm; velocity {v[0]:g} -> {v[-1]:.3f} m/s at {t[-1] * 1e3:.2f} ms")


def model_vs_fe(case: str, vehicle: hb.Vehicle) -> None:
    ref = derive.CRUSH / "reference"
    tr, prov = derive.read_trace(ref / f"{case}.csv"), json.loads((ref / f"{case}.json").read_text())
    res = hb.simulate(vehicle, CASES[case])
    t, v0 = res.time, prov["speed [m/s]"]

    def fe_on_grid(key: str, slope: float = 0.0) -> np.ndarray:
        y = np.interp(t, tr["time [s]"], tr[key])
        n = round(0.05 / (t[1] - t[0]))
        return cfc_filter(np.r_[y[0] + slope * (t[1] - t[0]) * np.arange(-n, 0), y], t[1] - t[0], 180)[n:]

    crush = np.abs(res.hinges["tube"]["deformation [m]"] - np.interp(t, tr["time [s]"], tr["crush [m]"])).max()
    v_fe, v_hb = fe_on_grid("mass velocity [m/s]"), res["mass: velocity x [m/s]"]
    d_err = np.abs(res["mass: displacement x [m]"] - fe_on_grid("mass displacement [m]", slope=v0)).max()
    dv_hb = v0 - np.sqrt(2.0 * res["energy kinetic [J]"][-1] / res.summary["mass [kg]"])
    dv_fe = v0 - tr["mass velocity [m/s]"][-1]
    grid = np.arange(0.0, t[-1] + 1e-12, 1e-4)
    r = iso18571(grid, np.interp(grid, t, v0 - v_fe), np.interp(grid, t, v0 - v_hb))["overall R"]
    print(f"model vs FE {case}: crush error {crush * 1e3:.3f} mm, velocity error {np.abs(v_hb - v_fe).max():.3f} m/s, "
          f"displacement error {d_err * 1e3:.3f} mm, dv {dv_hb:.4f} vs {dv_fe:.4f} m/s "
          f"({100 * (dv_hb / dv_fe - 1):+.1f} %), R {r:.3f}")


def main() -> None:
    for case in CASES:
        fe_facts(case)
    rows = [ln for ln in (derive.CRUSH / "curves" / "tube_crush.csv").read_text().splitlines() if ln[:1] != "#"]
    curve = np.array([[float(x) for x in ln.split(",")] for ln in rows[1:]])
    print(f"curve: {len(curve)} points to {curve[-1, 0]:.1f} mm, tail {curve[-1, 1]:.1f} kN")
    vehicle = hb.load_vehicle(derive.CRUSH)
    for case in CASES:
        model_vs_fe(case, vehicle)


if __name__ == "__main__":
    main()
