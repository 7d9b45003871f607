"""Benchmark of issue 8: the GCM 5-group recovery problem from x0 = 1, serial, on the local
2-process pool, and on a 2-worker Dask LocalCluster (one thread each). A benchmark, not a test.

    python scripts/bench_identify.py [--only serial,pool,dask] [--repeat N] [--vehicle vehicles/gcm --scenario ece_r33]
    python scripts/bench_identify.py --vehicle vehicles/krash/model4.toml --scenario 35mph \
        --truth firewall=1.15,frame=0.85

Prints, per executor, the wall time, the simulations run, seconds per simulation, the
factors found, and the speed-up against serial. Targets on a 2-core machine: the whole
identification <= 2 min wall and a parallel speed-up >= 1.8x.

On a shared virtual machine the same run's wall time varies by up to 2x from one minute to
the next. ``--repeat N`` runs the executors in turn N times (serial, pool, dask, serial, ...),
so that a slow spell hits them alike, and reports each one's fastest and median wall time; the
speed-ups are of the fastest runs.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import hingebody as hb
from hingebody.identification import identify, make_problem
from hingebody.run_writer import write_run

ROOT = Path(__file__).resolve().parents[1]

TRUE = {"body": 0.9, "frame": 0.85, "bumper": 1.15, "subframe": 0.9, "bumper_subframe": 1.1}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", default="serial,pool,dask")
    parser.add_argument("--vehicle", default=str(ROOT / "vehicles" / "gcm"))
    parser.add_argument("--scenario", default="ece_r33")
    parser.add_argument("--truth", help="known factors GROUP=F,GROUP=F (default: the GCM's five)")
    parser.add_argument("--repeat", type=int, default=1, help="rounds of all executors (default 1)")
    args = parser.parse_args()
    vehicle = hb.load_vehicle(args.vehicle)
    truth = {k: float(v) for k, v in (i.split("=") for i in args.truth.split(","))} if args.truth else TRUE
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write_run(hb.CrashModel(vehicle, args.scenario).run(truth), vehicle, Path(tmp) / "ref", pictures=False)
        problem = make_problem(vehicle, hb.read_run(Path(tmp) / "ref"), scenario=args.scenario,
                               groups=list(truth))
        walls: dict[str, list[float]] = {}
        found = {}
        for _ in range(args.repeat):
            for kind in args.only.split(","):
                t0 = time.perf_counter()
                if kind == "dask":
                    from distributed import LocalCluster
                    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
                        res = identify(problem, scheduler=c.scheduler_address)
                else:
                    res = identify(problem, workers=1 if kind == "serial" else 2)
                walls.setdefault(kind, []).append(time.perf_counter() - t0)
                found[kind] = res
    print(f"{vehicle.name} / {args.scenario}: recovery of {truth} from x0 = 1, {args.repeat} round(s)")
    print("| executor | fastest wall [s] | median wall [s] | simulations | fastest wall per simulation [s] "
          "| speed-up | F0 -> F | max factor error |")
    print("|---|---|---|---|---|---|---|---|")
    base = min(walls["serial"]) if "serial" in walls else None
    for kind, res in found.items():
        wall = min(walls[kind])
        err = max(abs(res.x_dict[g] / v - 1) for g, v in truth.items())
        speed = f"{base / wall:.2f}x" if base else "–"
        print(f"| {kind} | {wall:.1f} | {statistics.median(walls[kind]):.1f} | {res.nfev} | {wall / res.nfev:.2f} "
              f"| {speed} | {res.fun0:.4g} -> {res.fun:.4g} | {100 * err:.2f} % |")
    print("all wall times [s]: " + "; ".join(f"{k} " + ", ".join(f"{w:.1f}" for w in v) for k, v in walls.items()))


if __name__ == "__main__":
    main()
