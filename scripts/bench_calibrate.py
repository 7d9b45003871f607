"""Benchmark of issue 9 (seed 000 calibration), printing the figures the README reports.

    python scripts/bench_calibrate.py substitute [--repeat 5]
    python scripts/bench_calibrate.py de [--population 16] [--generations 3] [--out out/bench_calibrate]
    python scripts/bench_calibrate.py r2 [--out out/calibrate_gcm]
    python scripts/bench_calibrate.py array [--out out/calibrate_array]

``substitute``: CPU time of one crash of vehicles/gcm_lumped against vehicles/gcm (US NCAP),
the median of ``--repeat`` runs after a warm-up run. ``de``: the shipped worked case
(vehicles/gcm_lumped/calibrate.toml) with a smaller DE (population, generations; no polish)
serial and on the 2-process pool: simulations and wall time of each, and whether they agree.
``r2``: runs the shipped worked case in full (or resumes it in ``--out``) and prints the
validation R² of the multi- and single-model calibrations (DE against the SQP on the GCM's
far starts: scripts/bench_global.py). ``array``: runs (or resumes, or reads when finished) seed
000's comparison on the wide array (vehicles/gcm_lumped/calibrate_array.toml) and prints the
validation R² of the uncalibrated, single-model and multi-model substitutes with their bootstrap
intervals beside seed 000's, then each DE's convergence, generation by generation. CPU and wall
times are those of a shared machine: read them as such.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import hingebody as hb
from hingebody.calibration import calibrate, load_calibration

ROOT = Path(__file__).resolve().parents[1]

SPEC = ROOT / "vehicles" / "gcm_lumped" / "calibrate.toml"


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def substitute(args) -> None:
    times = {}
    for name in ("gcm", "gcm_lumped"):
        model = hb.CrashModel(hb.load_vehicle(ROOT / "vehicles" / name), "us_ncap")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model.run()
            cpu = []
            for _ in range(args.repeat):
                c = _cpu()
                model.run()
                cpu.append(_cpu() - c)
        times[name] = statistics.median(cpu)
        print(f"{name}: {times[name]:.3f} s CPU per crash (median of {args.repeat})")
    ratio = times['gcm_lumped'] / times['gcm']
    print(f"substitute / GCM: {ratio:.3f} ({1 / ratio:.1f}x faster)")


def de(args) -> None:
    import shutil

    from hingebody.identification.evaluate import executor_for
    from hingebody.calibration.variants import references
    cal, de_opts, options, _ = load_calibration(SPEC)
    small = dataclasses.replace(de_opts, population=args.population, generations=args.generations)
    cache = Path(args.out) / "references"
    with executor_for(2) as ex:
        references(cal, cache, ex)  # the GCM references, simulated once and outside the timing
    rows = {}
    for label, workers in (("serial", 1), ("2-process pool", 2)):
        out = Path(args.out) / label.replace(" ", "_")
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(cache, out / "references")
        t = time.perf_counter()
        res = calibrate(cal, strategy=small, polish=False, options=options, workers=workers, out=out, report=False)
        rows[label] = (time.perf_counter() - t, res)
    print(f"DE population {args.population}, {args.generations} generations, {len(cal.of('calibration'))} "
          "calibration variants, multi- and single-model, no polish, validation runs included; the GCM "
          "references simulated before the timing")
    print("| executor | wall [s] | simulations | multi Φ* | x equal to serial |")
    print("|---|---|---|---|---|")
    base = rows["serial"][1].x
    for label, (wall, res) in rows.items():
        same = np.array_equal(res.x, base)
        print(f"| {label} | {wall:.1f} | {res.simulations['simulated']} | {res.fun:.5f} | {same} |")
    print(f"speed-up {rows['serial'][0] / rows['2-process pool'][0]:.2f}x")


def r2(args) -> None:
    cal, de_opts, options, run = load_calibration(SPEC)
    out = Path(args.out)
    res = calibrate(cal, strategy=de_opts, polish=run.get("polish", True), options=options,
                    workers=run.get("workers"), out=out, resume=(out / "problem.json").is_file(),
                    progress=sys.stderr.isatty())
    print(f"multi-model Φ* {res.fun0:.4g} -> {res.fun:.4g}; single-model {res.single['fun0']:.4g} -> "
          f"{res.single['fun']:.4g}; {res.simulations['simulated']} simulations run, "
          f"{res.simulations['replayed']} replayed, {res.wall_time:.0f} s wall")
    print("| target | R² multi | R² single | R² uncalibrated | r² multi | r² single | n |")
    print("|---|---|---|---|---|---|---|")
    for t, d in res.r2.items():
        print(f"| {t} | {d['multi']['R2']:.3f} | {d['single']['R2']:.3f} | {d['uncalibrated']['R2']:.3f} | "
              f"{d['multi']['r2 (correlation)']:.3f} | {d['single']['r2 (correlation)']:.3f} | {d['multi']['n']} |")
    print("x multi  = " + ", ".join(f"{g} {v:.4f}" for g, v in res.x_dict.items()))
    print("x single = " + ", ".join(f"{g} {v:.4f}" for g, v in res.single["x"].items()))


SEED000 = {"peak CFC60 [g]": {"single": 0.37, "multi": 0.74}}  # seed 000 §4.7, validation points only


def array(args) -> None:
    import json
    spec = ROOT / "vehicles" / "gcm_lumped" / "calibrate_array.toml"
    out = Path(args.out)
    if (out / "result.json").is_file() and not args.rerun:
        res = json.loads((out / "result.json").read_text())
    else:
        cal, de_opts, options, run = load_calibration(spec)
        res = calibrate(cal, strategy=de_opts, polish=run.get("polish", True), options=options,
                        workers=run.get("workers"), out=out, resume=(out / "problem.json").is_file(),
                        progress=sys.stderr.isatty()).to_json()
    print(f"{out}: multi-model Φ* {res['fun0']:.4g} -> {res['fun']:.4g}; single-model "
          f"{res['single']['fun0']:.4g} -> {res['single']['fun']:.4g}; {res['simulations']['simulated']} "
          f"simulations, {res['wall_time'] / 60:.1f} min wall")
    print("| validation R² [95 % bootstrap interval] | uncalibrated | single-model | multi-model | "
          "multi − single | seed 000 single / multi |")
    print("|---|---|---|---|---|---|")
    for t, d in res["r2"].items():
        cells = [f"{d[k]['R2']:.3f} [{d[k]['R2 95 % interval'][0]:.2f}, {d[k]['R2 95 % interval'][1]:.2f}]"
                 for k in ("uncalibrated", "single", "multi")]
        diff = d["multi - single"]
        seed = SEED000.get(t.split(":")[0])
        seed_cell = f"{seed['single']:.2f} / {seed['multi']:.2f}" if seed else "–"
        lo, hi = diff["95 % interval"]
        print(f"| {t} (n = {d['multi']['n']}) | " + " | ".join(cells)
              + f" | {diff['R2 difference']:+.3f} [{lo:+.2f}, {hi:+.2f}] | {seed_cell} |")
    print("x multi  = " + ", ".join(f"{g} {v:.4f}" for g, v in res["x"].items()))
    print("x single = " + ", ".join(f"{g} {v:.4f}" for g, v in res["single"]["x"].items()))
    for label, part in (("multi", res), ("single", res["single"])):
        de_run = part["phase"]
        rows = res["iterations"][f"{label} de"]
        print(f"{label}-model DE: {de_run['generations']} generations, {de_run['points']} points, "
              f"{de_run['message']}; polish: {(part.get('polish') or {}).get('message', 'none')}")
        print("  generation: best Φ* " + ", ".join(f"{r['iteration']}: {r['f']:.4f}" for r in rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("substitute")
    p.add_argument("--repeat", type=int, default=5)
    p.set_defaults(func=substitute)
    p = sub.add_parser("de")
    p.add_argument("--population", type=int, default=16)
    p.add_argument("--generations", type=int, default=3)
    p.add_argument("--out", default="out/bench_calibrate")
    p.set_defaults(func=de)
    p = sub.add_parser("array")
    p.add_argument("--out", default="out/calibrate_array")
    p.add_argument("--rerun", action="store_true", help="run again even where a finished result.json is")
    p.set_defaults(func=array)
    p = sub.add_parser("r2")
    p.add_argument("--out", default="out/calibrate_gcm")
    p.set_defaults(func=r2)
    args = ap.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
