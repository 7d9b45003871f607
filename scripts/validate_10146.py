"""An identification against NHTSA test 10146, checked on what it fitted and on what it did not.

    python scripts/validate_10146.py IDENTIFY_FOLDER [PATH_TO/nhtsa-10146]

IDENTIFY_FOLDER is what ``hingebody identify vehicles/gcm/identify_10146.toml --out …`` wrote
(its ``best/`` run). Prints, per test channel, the ISO/TS 18571 rating (CFC60) of the raw GCM and
of the identified one: the fitted 093/094/095, and the channels the identification never saw —
096 (engine bottom X, valid until 67 ms; the model's engine is one rigid body, so its engine_top
X), 097/098 (crossmember Z), 099/100 (the redundant crossmember X sensors) — then the pulse
figures of the crossmembers (Δv, t(v=0), dynamic crush, rebound) for the test, raw and identified.
Beside each, how far the rating itself can be trusted: the raw model's R with every curve at 0.98
and at 1.02 (a rating that jumps there does not measure the model), and the R of a model that
predicts nothing (a zero signal). Y and Z channels are compared in the model's frame (z up; the
test's SAE J211 z points down).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import hingebody as hb
from hingebody.metrics import compare
from hingebody.trace import Trace

ROOT = Path(__file__).resolve().parents[1]
CHANNELS = [  # (test channel, model channel, fitted)
    ("093", "crossmember_left: acceleration x", True), ("094", "crossmember_right: acceleration x", True),
    ("095", "engine_top: acceleration x", True), ("096", "engine_top: acceleration x", False),
    ("097", "crossmember_left: acceleration local z", False), ("098", "crossmember_right: acceleration local z", False),
    ("099", "crossmember_left: acceleration x", False), ("100", "crossmember_right: acceleration x", False)]
PULSE = [("delta-v [m/s]", "Δv [m/s]", 1.0, ".2f"), ("time to zero velocity [s]", "t(v=0) [ms]", 1e3, ".1f"),
         ("dynamic crush [m]", "dynamic crush [m]", 1.0, ".3f"),
         ("rebound velocity [m/s]", "rebound [m/s]", 1.0, ".2f"), ("peak [g]", "peak CFC60 [g]", 1.0, ".1f")]


def main() -> None:
    warnings.simplefilter("ignore")
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    folder = Path(sys.argv[1])
    test_folder = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT.parent / "shared" / "reference" / "nhtsa-10146"
    test = hb.read_reference(test_folder)
    vehicle = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    runs = {"raw": hb.simulate(vehicle, "nhtsa_10146"), "identified": hb.read_run(folder / "best")}
    for s in (0.98, 1.02):
        runs[f"raw x{s}"] = hb.simulate(vehicle, "nhtsa_10146", scales=dict.fromkeys(vehicle.groups, s))
    rows = {}
    for ch, model, _ in CHANNELS:
        rows[ch] = {name: compare(m, test, {model: ch})[model] for name, m in runs.items()}
        t = runs["raw"].time
        zero = Trace(model, "acceleration", "g", t, np.zeros_like(t), source={"impact speed [m/s]": 0.0})
        rows[ch]["zero"] = compare({model: zero}, test, {model: ch})[model]
    print("| channel | model channel | fitted | R raw | R identified | corridor / phase / magnitude / slope "
          "(identified) | R raw, curves x0.98 / x1.02 | R of a zero signal |")
    print("|---|---|---|---|---|---|---|---|")
    for ch, model, fitted in CHANNELS:
        r, i = (rows[ch][k]["ISO 18571"] for k in ("raw", "identified"))
        parts = " / ".join(f"{i[k]:.2f}" for k in ("corridor", "phase", "magnitude", "slope"))
        spread = " / ".join(f"{rows[ch][f'raw x{s}']['ISO 18571']['overall R']:.3f}" for s in (0.98, 1.02))
        print(f"| {ch} | {model} | {'yes' if fitted else 'no'} | {r['overall R']:.3f} | {i['overall R']:.3f} "
              f"| {parts} | {spread} | {rows[ch]['zero']['ISO 18571']['overall R']:.3f} |")
    print()
    print("| crossmember X | " + " | ".join(f"{ch} test / raw / identified" for ch in ("093", "094")) + " |")
    print("|---|---|---|")
    for key, label, f, fmt in PULSE:
        cells = []
        for ch in ("093", "094"):
            p = {k: rows[ch][k]["pulse"][key] for k in ("raw", "identified")}
            cells.append(f"{p['raw']['reference'] * f:{fmt}} / {p['raw']['model'] * f:{fmt}} / "
                         f"{p['identified']['model'] * f:{fmt}}")
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
