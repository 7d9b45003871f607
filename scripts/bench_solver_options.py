"""Benchmark: exudyn solver options on the GCM crash (the time step of docs/engine.md).

    python scripts/bench_solver_options.py [--scenario ece_r33] [--repeat 2]

Each option changes one solver setting (or the step) of the default engine; per option it
prints the CPU seconds of the crash (best of N), Newton iterations per step, repeated solves,
and the largest change of a seed-001 accelerometer's velocity against the default [m/s], so
that an option that is fast because it is wrong shows it.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import hingebody as hb
from hingebody.engine import CrashModel

ROOT = Path(__file__).resolve().parents[1]

SENSORS = ("A_pillar", "FW_center", "front_sill", "B_pillar_mid", "B_pillar_bot")
OPTIONS = {
    "default (modified Newton, contractivity 0.5)": {},
    "Jacobian every step": {"timeIntegration.newton.modifiedNewtonJacUpdatePerStep": True},
    "modified-Newton contractivity 0.2": {"timeIntegration.newton.modifiedNewtonContractivity": 0.2},
    "modified-Newton contractivity 0.8": {"timeIntegration.newton.modifiedNewtonContractivity": 0.8},
    "accelerations reset each step (no predictor)": {"timeIntegration.generalizedAlpha.resetAccelerations": True},
    "step 0.2 ms": {"step": 2e-4},
}


def run(vehicle, scenario, option: dict, repeat: int):
    sc = vehicle.scenario(scenario)
    if "step" in option:
        sc = replace(sc, step=option["step"], sample_rate=min(sc.sample_rate, 1.0 / option["step"]))
    model = CrashModel(vehicle, sc)
    for key, value in option.items():
        if key != "step":
            *path, last = key.split(".")
            obj = model._settings
            for p in path:
                obj = getattr(obj, p)
            setattr(obj, last, value)
    best = None
    for _ in range(repeat):
        c0 = time.process_time()
        r = model.run()
        cpu = time.process_time() - c0
        best = (cpu, r) if best is None or cpu < best[0] else best
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="ece_r33")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    v = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    ref = None
    print("| option | CPU [s] | Newton iterations per step | repeated solves | max Δv against default [m/s] |")
    print("|---|---|---|---|---|")
    for name, option in OPTIONS.items():
        cpu, r = run(v, args.scenario, option, args.repeat)
        vel = np.array([np.interp(ref.time if ref else r.time, r.time, r[f"{s}: velocity x [m/s]"]) for s in SENSORS])
        if ref is None:
            ref, ref_vel = r, vel
        s = r.summary
        print(f"| {name} | {cpu:.2f} | {s['Newton iterations per step']:.2f} | "
              f"{s['repeated solves (hinge changed its piece)']} | {np.abs(vel - ref_vel).max():.4f} |", flush=True)


if __name__ == "__main__":
    main()
