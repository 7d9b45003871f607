"""Benchmark of the global identification (issue 17): far starts on the GCM at ECE R33.

    python scripts/bench_global.py [--methods local,screen,de,de1,surrogate,lowfi] [--truths 8] [--seed 0]
                                   [--out out/bench_global] [--workers 2] [--only 1,4] [--near] [--table]

Hidden truths are drawn (seeded) from [0.55, 1.45]^5 over the five design groups, each with
at least two groups 30 % or more off the start; their references are made by
``hingebody simulate --scale``. Every method starts from x0 = 1 under the default bounds
(0.1–2) and constraints. A run's folder holds its whole identification (history.csv, …): an
interrupted benchmark resumes each run where it stopped and skips finished ones, so no
finished work is lost; wall times are reported only for runs that were not resumed.
``--table`` runs nothing and prints the rows and tables of the runs finished in ``--out``.
``--near`` runs the README's near case instead (body 0.9, frame 0.85, bumper 1.15, subframe
0.9, bumper_subframe 1.1): ``--global`` from a near start against plain ``identify``.

Methods: ``local`` (plain identify, the SQP from x0), ``screen`` (64 Latin-hypercube points,
then the SQP from the best 3 distinct; one round), ``de`` (differential evolution, NP 48, CR 0.9, F 0.8,
12 generations, then the SQP from the best 2 distinct; while no polish fits, a second round of 24
generations and 2 more polishes, and the first fit refined to TolFun 1e-3: the default), ``de1``
(its first round only, no refinement), ``surrogate`` (160 simulations chosen on a radial-basis
model of F, then as ``de``: 2 polishes, a second round of 320, the first fit refined), ``lowfi``
(``de`` with its phase on the GCM at twice the solver step, 0.2 ms). Prints a row per run and a table per
method: truths recovered with every factor within 5 %, median and worst of the largest factor
error, runs reported as a success with a factor more than 10 % off, simulations, wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import hingebody as hb
from hingebody.identification import make_problem
from hingebody.identification.optimisers import DEOptions, ScreenOptions, SearchOptions, SurrogateOptions
from hingebody.identification.procedure import identify

ROOT = Path(__file__).resolve().parents[1]
NEAR = {"body": 0.9, "frame": 0.85, "bumper": 1.15, "subframe": 0.9, "bumper_subframe": 1.1}
GROUPS = ("body", "frame", "bumper", "subframe", "bumper_subframe")
METHODS = {
    "default": ("global", SearchOptions()),  # the shipped default
    "local": ("local", None),
    "screen": ("global", SearchOptions(strategy=ScreenOptions(points=64), polish=3, rounds=1, refine=None)),
    "de": ("global", SearchOptions(strategy=DEOptions(generations=12), polish=2)),  # NP 48, 12 then 24 generations
    "de1": ("global", SearchOptions(strategy=DEOptions(generations=12), polish=2, rounds=1, refine=None)),
    "surrogate": ("global", SearchOptions(strategy=SurrogateOptions(points=160), polish=2)),
    "lowfi": ("global", SearchOptions(strategy=DEOptions(generations=12), polish=2, coarse=2)),  # phase at 0.2 ms
    "screen40": ("global", SearchOptions(strategy=ScreenOptions(points=40), polish=4)),
    "screen40b": ("global", SearchOptions(strategy=ScreenOptions(points=40), polish=4, box=0.25)),
    "de24b": ("global", SearchOptions(strategy=DEOptions(population=24, generations=6), polish=3, box=0.25)),
    "de24": ("global", SearchOptions(strategy=DEOptions(population=24, generations=6), polish=3)),
}


def truths(n: int, seed: int) -> list[dict[str, float]]:
    """``n`` truths in [0.55, 1.45]^5 with at least two groups 30 % or more off 1."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x = np.round(rng.uniform(0.55, 1.45, len(GROUPS)), 3)
        if np.sum(np.abs(x - 1) >= 0.3) >= 2:
            out.append(dict(zip(GROUPS, x.tolist())))
    return out


def reference(truth: dict[str, float], folder: Path) -> Path:
    if not (folder / "traces.csv").is_file():
        scales = [a for g, v in truth.items() for a in ("--scale", f"{g}={v}")]
        subprocess.run([sys.executable, "-m", "hingebody.cli", "simulate", str(ROOT / "vehicles" / "gcm"),
                        "--scenario", "ece_r33", *scales, "--out", str(folder), "--no-plots"],
                       check=True, stdout=subprocess.DEVNULL)
    return folder


def run(method: str, truth: dict[str, float], ref: Path, out: Path, workers: int) -> dict:
    row_file = out / "bench.json"
    if row_file.is_file():
        return json.loads(row_file.read_text())
    kind, search = METHODS[method]
    problem = make_problem(hb.load_vehicle(ROOT / "vehicles" / "gcm"), hb.read_run(ref), scenario="ece_r33")
    resumed = (out / "history.csv").is_file()
    t0 = time.perf_counter()
    res = identify(problem, method=kind, search=search, out=out, resume=resumed, workers=workers,
                   progress=sys.stderr.isatty(), report=False)
    errors = {g: res.x_dict[g] / truth[g] - 1 for g in truth}
    row = {"method": method, "truth": truth, "x": res.x_dict, "errors": errors,
           "worst error": max(abs(e) for e in errors.values()), "fun0": res.fun0, "fun": res.fun,
           "fun explained": res.fun_explained, "success": bool(res.success), "message": res.message,
           "simulations": res.simulations["total (with the identifiability Jacobian)"],
           "coarse simulations": res.simulations.get("phase at the coarse step", 0),
           "wall [s]": None if resumed else time.perf_counter() - t0,
           "basins": len(res.basins)}
    row_file.write_text(json.dumps(row, indent=2) + "\n")
    return row


def table(rows: list[dict]) -> None:
    print("| method | recovered within 5 % | median / worst largest factor error | successes > 10 % off "
          "| simulations median / max | of them at the coarse step | wall [min] median / max |")
    print("|---|---|---|---|---|---|---|")
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        worst = [r["worst error"] for r in rs]
        sims = [r["simulations"] + r.get("coarse simulations", 0) for r in rs]
        coarse = statistics.median(r.get("coarse simulations", 0) for r in rs)
        walls = [r["wall [s]"] / 60 for r in rs if r["wall [s]"] is not None]
        wall = f"{statistics.median(walls):.1f} / {max(walls):.1f}" if walls else "n/a (resumed)"
        false = sum(r["success"] and r["worst error"] > 0.10 for r in rs)
        print(f"| {method} | {sum(w <= 0.05 for w in worst)} of {len(rs)} | {100 * statistics.median(worst):.1f} % / "
              f"{100 * max(worst):.1f} % | {false} | {statistics.median(sims):.0f} / {max(sims)} | {coarse:.0f} "
              f"| {wall} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--methods", default="local,screen,de")
    parser.add_argument("--truths", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", help="comma-separated truth numbers (1-based) to run")
    parser.add_argument("--out", type=Path, default=Path("out/bench_global"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--near", action="store_true", help="the README's near case instead of the far truths")
    parser.add_argument("--table", action="store_true", help="print the finished runs' table, run nothing")
    args = parser.parse_args()
    methods = args.methods.split(",")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        parser.error(f"unknown method(s) {', '.join(unknown)}; allowed: {', '.join(METHODS)}")
    cases = list(enumerate(truths(args.truths, args.seed), start=1))
    if args.near:
        cases = [("near", NEAR)]
    elif args.only:
        keep = {int(i) for i in args.only.split(",")}
        cases = [(i, t) for i, t in cases if i in keep]
    rows = []
    if args.table:
        for method in methods:
            for i, _ in cases:
                done = args.out / method / f"truth{i}" / "bench.json"
                if done.is_file():
                    rows.append(json.loads(done.read_text()) | {"truth no.": i})
        for r in rows:
            print(f"{r['method']} truth {r['truth no.']}: worst error {100 * r['worst error']:.1f} %, success "
                  f"{r['success']}, F {r['fun0']:.3g} -> {r['fun']:.3g}, {r['simulations']} simulations "
                  f"(+ {r.get('coarse simulations', 0)} at the coarse step)")
        if rows:
            table(rows)
        return
    for method in methods:
        for i, truth in cases:
            ref = reference(truth, args.out / "references" / f"truth{i}")
            row = run(method, truth, ref, args.out / method / f"truth{i}", args.workers)
            rows.append(row)
            print(f"{method} truth {i} {truth}: worst error {100 * row['worst error']:.1f} %, success "
                  f"{row['success']}, F {row['fun0']:.3g} -> {row['fun']:.3g} (explained {row['fun explained']:.3g}), "
                  f"{row['simulations']} simulations (+ {row['coarse simulations']} at the coarse step), "
                  f"wall {row['wall [s]'] or float('nan'):.0f} s", flush=True)
    table(rows)


if __name__ == "__main__":
    main()
