"""Predictions rated blind: a car identified on one test, rated on tests it never saw (docs/identification.md,
"Predictions").

    python scripts/validate_predict.py [OUT]        (default out/validate_predict; about 10 min on 2 cores)

The tests are a hidden truth's, the GCM with its five design groups off their raw values, crashed
full-width at 56 km/h (us_ncap, the test it is identified on) and, never shown to the identification,
at 48.3 km/h (ece_r33: another speed), brought to 1,900 kg at 56 km/h (``derive --mass``: another
mass) and in the 40 % offset on its left (another load case). ``hingebody identify`` fits the five
force factors on us_ncap alone; the identified car (``OUT/TRUTH/identified/vehicle``), and the raw
GCM beside it, are then crashed in each blind test (the heavier one through ``hingebody derive
OUT/TRUTH/identified/vehicle --mass``) and rated against it: ISO/TS 18571 R (CFC60) per
accelerometer. Two truths: one the five force factors can express ("in the model"), and one whose
frame crushes on a 20 % longer axis, subframe unloads 1.5 times stiffer and bumper_subframe engages
10 mm later ("outside the model": what a real car does to a model, model-form error, which the
force factors can only compensate in the test they are fitted to). Prints the markdown tables of
docs/identification.md.
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import hingebody as hb
from hingebody.derive import derive
from hingebody.laws import Variation
from hingebody.metrics import compare
from hingebody.run_writer import write_run

ROOT = Path(__file__).resolve().parents[1]
GCM = ROOT / "vehicles" / "gcm"
FORCES = {"body": 1.1, "frame": 0.85, "bumper": 1.2, "subframe": 0.9, "bumper_subframe": 1.15}
TRUTHS = {"in_the_model": FORCES,
          "outside_the_model": {**FORCES, "frame": Variation(force=0.85, stretch=1.2),
                                "subframe": Variation(force=0.9, unloading=1.5),
                                "bumper_subframe": Variation(force=1.15, onset=0.01)}}
FITTED = "us_ncap"
HEAVY = 1900.0  # [kg]
BLIND = {"48.3 km/h (ece_r33)": ("ece_r33", False), f"{HEAVY:.0f} kg at 56 km/h": ("us_ncap", True),
         "40 % offset left": ("offset_rigid_40_left", False)}
RATED = ["B_pillar_bot", "crossmember_left", "crossmember_right", "engine_top"]


def _crash(vehicle, scenario: str, out: Path, scales=None) -> dict:
    if not (out / "traces.csv").is_file():
        write_run(hb.CrashModel(vehicle, scenario).run(scales or {}), vehicle, out, pictures=False)
    return hb.read_run(out)


def _rate(model: dict, test: dict) -> dict[str, float]:
    rated = compare(model, test, {f"{a}: acceleration x": f"{a}: acceleration x" for a in RATED})
    return {a: rated[f"{a}: acceleration x"]["ISO 18571"]["overall R"] for a in RATED}


def predict(out: Path, truth: dict) -> None:
    """One truth: its tests, the identification on us_ncap, the table of raw and identified R."""
    out.mkdir(parents=True, exist_ok=True)
    gcm = hb.load_vehicle(GCM)
    heavy_truth = hb.load_vehicle(derive(GCM, out / "truth_heavy_car", mass=HEAVY))
    test = {FITTED: _crash(gcm, FITTED, out / "test_fitted", truth)}
    for label, (scenario, heavy) in BLIND.items():
        test[label] = _crash(heavy_truth if heavy else gcm, scenario, out / f"test_{scenario}{'_heavy' * heavy}", truth)
    ident = out / "identified"
    cmd = [sys.executable, "-m", "hingebody.cli", "identify", str(GCM), "--reference", str(out / "test_fitted"),
           "--scenario", FITTED, "--groups", ",".join(FORCES), "--workers", "2", "--out", str(ident)]
    run = subprocess.run(cmd + (["--resume"] if ident.exists() else []), cwd=ROOT, text=True, capture_output=True)
    if run.returncode not in (0, 1):
        sys.exit(f"identify failed ({run.returncode}): {run.stderr}")
    res = json.loads((ident / "result.json").read_text())
    car = hb.load_vehicle(ident / "vehicle")
    heavy_car = hb.load_vehicle(derive(ident / "vehicle", out / "identified_heavy_car", mass=HEAVY))
    heavy_raw = hb.load_vehicle(derive(GCM, out / "raw_heavy_car", mass=HEAVY))
    print(f"### {out.name}: identified on us_ncap in {res['simulations']['simulated']} simulations, F "
          f"{res['fun0']:.4g} -> {res['fun']:.4g}: " + ", ".join(f"{g} {v:.4f}" for g, v in res["x"].items()))
    print()
    print("| test | fitted | " + " | ".join(f"R {a} raw / identified" for a in RATED) + " |")
    print("|---|---|" + "---|" * len(RATED))
    rows = {FITTED: (FITTED, False), **BLIND}
    for label, (scenario, heavy) in rows.items():
        tag = f"{scenario}{'_heavy' * heavy}"
        raw = _rate(_crash(heavy_raw if heavy else gcm, scenario, out / f"raw_{tag}"), test[label])
        idf = _rate(_crash(heavy_car if heavy else car, scenario, out / f"identified_{tag}"), test[label])
        cells = " | ".join(f"{raw[a]:.3f} / {idf[a]:.3f}" for a in RATED)
        print(f"| {label} | {'yes' if label == FITTED else 'no (blind)'} | {cells} |")
    print()


def main() -> None:
    warnings.simplefilter("ignore")
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "validate_predict"
    for name, truth in TRUTHS.items():
        predict(out / name, truth)


if __name__ == "__main__":
    main()
