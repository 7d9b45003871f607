"""The KRASH step-by-step car (seed 004) beside the paper: prints the README's markdown table.

    python scripts/krash_table.py
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from scipy.signal import find_peaks

import hingebody as hb

ROOT = Path(__file__).resolve().parents[1]

# model, file, scenario, paper's figures
CASES = [
    ("1", "model1.toml", None, "16.6 g, 96 ms"),
    ("1, 1 % damping", "model1_damping1.toml", None, "32 g, 65 ms"),
    ("1, 10 % damping", "model1_damping10.toml", None, "130 g, 22 ms"),
    ("2", "model2.toml", None, "≈17 g rising to 22 g at 80 ms (KRASH beam error)"),
    ("3", "model3.toml", None, "18–22 g; rebound ≈15 ms later than model 2"),
    ("4", "model4.toml", None, "26 g, 74 ms"),
    ("5", "model5.toml", None, "40 g, 56 ms; mounts break at 5 ms"),
    ("6", "model6.toml", None, "38.7 g; mounts break at 14.5 ms"),
    ("7", "model7.toml", "35mph", "peaks 120 g and 85 g"),
    ("8", "model7.toml", "10mph", "≤ 20 g"),
]


def two_peaks(a: np.ndarray) -> str:
    idx, _ = find_peaks(-a, distance=50, prominence=10)
    top = sorted(idx, key=lambda i: a[i])[:2]
    return " and ".join(f"{-a[i]:.0f} g" for i in sorted(top))


def main() -> None:
    warnings.simplefilter("ignore")
    print("| model | peak CFC60 [g] | rebound (v = 0) [ms] | mount break [ms] | paper |")
    print("|---|---|---|---|---|")
    for label, file, scenario, paper in CASES:
        v = hb.load_vehicle(ROOT / "vehicles" / "krash" / file)
        r = hb.simulate(v, scenario)
        p = r.pulse["cg"]
        peak = f"{-p['peak [g]']:.1f}"
        if label == "7":
            peak += f" (peaks {two_peaks(r.acceleration('cg'))})"
        breaks = r.summary["broken hinges [s]"]
        brk = f"{1e3 * min(breaks.values()):.1f}" if breaks else "–"
        print(f"| {label} | {peak} | {1e3 * p['time to zero velocity [s]']:.1f} | {brk} | {paper} |")


if __name__ == "__main__":
    main()
