"""The left and right rails identified apart: a full-width and an offset test together against the
full-width test alone (docs/validation/cases.md).

    python scripts/validate_cases.py [OUT]          (default out/validate_cases; about 15 min on 2 cores)

The hidden truth is the GCM with its left rail (rail_crush_L, rail_kink_L, rail_root_L) at 0.75 and
its right rail at 1.25: the references are that car crashed full-width (us_ncap, 56 km/h) and in the
40 % offset on its left (offset_rigid_40_left). Two identifications of the same two variables
(rail_L, rail_R split out of the frame group), from the raw model (1, 1):

- **both cases** (`[[case]]`, F = Σ W_c F_c/N_c): the spec this script writes;
- **full-width alone**: the same variables against the us_ncap reference only, with its
  identifiability report (on a symmetric crash the two rails take the same load, so only their
  sum should be determinable).

Each pair twice: seen by the rails' own sensors (B-pillar and the two crossmembers) and by one
sensor on the car's centreline (the B-pillar). Prints the recovered factors, their errors against
the truth, F, simulations and wall time of each, and the full-width-alone identifiability
(condition number and standard errors of the acceleration Jacobian), as the markdown rows of
docs/validation/cases.md. Every run is resumable (--resume
semantics of ``hingebody identify``: run the script again).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

import hingebody as hb
from hingebody.identification import split_groups
from hingebody.run_writer import write_run

ROOT = Path(__file__).resolve().parents[1]
TRUTH = {"rail_L": 0.75, "rail_R": 1.25}
SPLIT = {"rail_L": ["rail_crush_L", "rail_kink_L", "rail_root_L"],
         "rail_R": ["rail_crush_R", "rail_kink_R", "rail_root_R"]}
CASES = {"full_width": "us_ncap", "offset_left": "offset_rigid_40_left"}
SENSORS = {"three sensors": ["B_pillar_bot", "crossmember_left", "crossmember_right"],
           "centreline sensor": ["B_pillar_bot"]}  # the rails' own sensors, or one on the car's centreline


def _spec(out: Path, cases: dict[str, str], sensors: list[str]) -> str:
    lines = [f'vehicle = "{ROOT / "vehicles" / "gcm"}"', 'groups = ["rail_L", "rail_R"]',
             f"accelerometers = {json.dumps(sensors)}", "workers = 2", "[split]"]
    lines += [f"{g} = {json.dumps(h)}" for g, h in SPLIT.items()]
    if len(cases) == 1:
        (name, scenario), = cases.items()
        lines[:0] = [f'reference = "{out / ("ref_" + name)}"', f'scenario = "{scenario}"']
    for name, scenario in cases.items() if len(cases) > 1 else ():
        lines += ["[[case]]", f'name = "{name}"', f'scenario = "{scenario}"', f'reference = "{out / ("ref_" + name)}"']
    return "\n".join(lines) + "\n"


def _identify(spec: Path, out: Path) -> dict:
    resume = ["--resume"] if out.exists() else []
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "hingebody.cli", "identify", str(spec), "--out", str(out), *resume],
                         cwd=ROOT, text=True)
    if run.returncode not in (0, 1):
        sys.exit(f"identify {spec} failed ({run.returncode})")
    res = json.loads((out / "result.json").read_text())
    res["script wall [s]"] = time.perf_counter() - t0
    return res


def main() -> None:
    warnings.simplefilter("ignore")
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "validate_cases"
    out.mkdir(parents=True, exist_ok=True)
    gcm = split_groups(hb.load_vehicle(ROOT / "vehicles" / "gcm"), SPLIT)
    for name, scenario in CASES.items():
        if not (out / f"ref_{name}" / "traces.csv").is_file():
            write_run(hb.CrashModel(gcm, scenario).run(TRUTH), gcm, out / f"ref_{name}", pictures=False)
    results = {}
    for seen, sensors in SENSORS.items():
        for label, cases in (("both cases", CASES), ("full-width alone", {"full_width": CASES["full_width"]})):
            tag = f"{label}, {seen}"
            spec = out / f"spec_{tag.replace(' ', '_').replace(',', '')}.toml"
            spec.write_text(_spec(out, cases, sensors))
            results[tag] = _identify(spec, out / tag.replace(" ", "_").replace(",", ""))
    print("| identification | rail_L (truth 0.75) | rail_R (truth 1.25) | largest error | F0 -> F | simulations | "
          "wall [s] | identifiability (full width alone): condition number, standard errors |")
    print("|---|---|---|---|---|---|---|---|")
    for tag, r in results.items():
        err = max(abs(r["x"][g] / v - 1) for g, v in TRUTH.items())
        sims = r["simulations"].get("simulated", r["simulations"].get("optimiser"))
        acc = r.get("identifiability", {}).get("acceleration", {})
        errors = ", ".join(f"{g} {e:.2g}" for g, e in acc.get("standard error", {}).items())
        ident = f"{acc['condition number']:.3g}; {errors}" if acc else ""
        print(f"| {tag} | {r['x']['rail_L']:.4f} | {r['x']['rail_R']:.4f} | {100 * err:.2f} % | "
              f"{r['fun0']:.4g} -> {r['fun']:.4g} | {sims} | {r['wall_time']:.0f} | {ident} |")


if __name__ == "__main__":
    main()
