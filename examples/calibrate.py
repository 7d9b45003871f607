"""Calibrate the lumped GCM (seed 000's substitute) on three GCM design variants at once, then let
it predict two it never saw, beside a single-model calibration on the nominal car alone.

    python examples/calibrate.py          # about a minute on 2 cores
"""

from hingebody.calibration import calibrate, load_calibration

cal, strategy, options, run = load_calibration("vehicles/gcm_lumped/calibrate_small.toml")
res = calibrate(cal, strategy=strategy, options=options, polish=run.get("polish", True),
                workers=run.get("workers"), out="out/example_calibrate")
print(res.message)
print("multi-model x:", ", ".join(f"{g} {v:.3f}" for g, v in res.x_dict.items()))
print("single-model x:", ", ".join(f"{g} {v:.3f}" for g, v in res.single["x"].items()))
for p in res.predictions:
    if p["set"] == "validation" and p["calibration"] == "multi":
        print(f"{p['variant']} ({p['calibration']}): {p['target']} predicted {p['predicted']:.4g}, "
              f"reference {p['reference']:.4g} ({p['error [%]']:+.1f} %)")
