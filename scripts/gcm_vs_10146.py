"""The raw GCM (before identification) beside NHTSA test 10146: prints the README's table.

    python scripts/gcm_vs_10146.py [PATH_TO/nhtsa-10146]

Pulse figures of the CFC60 crossmember accelerations (integrated from 57.09 km/h) for
the test and for the GCM's `nhtsa_10146` scenario, plus the GCM's B-pillar-bottom
figures at 56 km/h (US NCAP) against the plausibility ranges of the GCM issue.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import hingebody as hb
from hingebody import signals
from hingebody.readers import read_ev5
from hingebody.units import G0

ROOT = Path(__file__).resolve().parents[1]

FIGURES = [("peak [g]", "peak CFC60 [g]", 1.0, ".1f"), ("time of peak [s]", "time of peak [ms]", 1e3, ".1f"),
           ("time to zero velocity [s]", "time to zero velocity [ms]", 1e3, ".1f"),
           ("dynamic crush [m]", "dynamic crush [m]", 1.0, ".3f"),
           ("rebound velocity [m/s]", "rebound velocity [m/s]", 1.0, ".2f"), ("OLC [g]", "OLC [g]", 1.0, ".1f")]


def test_figures(folder: Path, v0: float) -> dict[str, dict]:
    out = {}
    for ch, label in (("093", "test left"), ("094", "test right")):
        tr = read_ev5(folder, channels=[ch])[ch].valid()
        a = signals.cfc_filter(np.asarray(tr.values) * G0, 1.0 / tr.sample_rate, 60)
        out[label] = signals.pulse_figures(np.asarray(tr.time), a, v0)
    return out


def main() -> None:
    warnings.simplefilter("ignore")
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "reference" / "nhtsa-10146"
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    r = hb.simulate(gcm, "nhtsa_10146")
    cols = {**test_figures(folder, r.scenario["speed [m/s]"]),
            "GCM left": r.pulse["crossmember_left"], "GCM right": r.pulse["crossmember_right"]}
    print("| figure (crossmember X, CFC60, 57.09 km/h) | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for key, label, f, fmt in FIGURES:
        print(f"| {label} | " + " | ".join(format(c[key] * f, fmt) for c in cols.values()) + " |")
    ncap = hb.simulate(gcm, "us_ncap")
    p, s = ncap.pulse["B_pillar_bot"], ncap.summary
    print()
    print("| GCM at 56 km/h (US NCAP) | value | plausible range |")
    print("|---|---|---|")
    print(f"| B-pillar bottom peak CFC60 | {-p['peak [g]']:.1f} g | 30–55 g |")
    print(f"| time to zero velocity | {p['time to zero velocity [s]'] * 1e3:.1f} ms | 60–90 ms |")
    print(f"| dynamic crush | {p['dynamic crush [m]']:.3f} m | 0.5–0.9 m |")
    print(f"| rebound velocity | {p['rebound velocity [m/s]']:.2f} m/s | < 4 m/s |")
    print(f"| barrier force peak CFC60 | {s['barrier force peak CFC60 [kN]']:.0f} kN | 400–900 kN |")
    err = s['energy balance error [% of initial kinetic energy]']
    print(f"| energy balance error | {err:.3f} % of E_kin,0 | < 0.5 % |")
    shares = ", ".join(f"{g} {v:.0f} %" for g, v in s["wall impulse share per load path [%]"].items())
    print(f"| wall impulse per load path | {shares} | |")


if __name__ == "__main__":
    main()
