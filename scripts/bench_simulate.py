"""Benchmark: CPU, wall time and memory of a crash for every shipped vehicle, against the
previous engine.

    python scripts/bench_simulate.py                      # all vehicles, best of 3 runs each
    python scripts/bench_simulate.py --repeat 5 vehicles/gcm
    python scripts/bench_simulate.py --against a5471b7    # the engine to compare with (git revision)
    python scripts/bench_simulate.py --tree vehicles/gcm  # the tree engine against the redundant one

Per vehicle and scenario: bodies, springs, steps, CPU and wall seconds per crash (best of N,
model re-used), Newton iterations per step, repeated solves (a hinge changed its linear piece),
the share of the CPU in the Python hinge callbacks, and the peak resident memory of the process.
Every crash runs in a fresh worker process, alternating between this engine and the previous
one (its package and vehicles extracted from git at ``--against``, each with its own vehicle
data), so that a busy machine slows both alike; the ratio is previous CPU / this CPU. Then,
for the 3-D check vehicle: a fresh build and run against a re-run of the built model.

With ``--tree``, "this" is the tree engine (minimal coordinates, ``engine="tree"``) and
"previous" the redundant engine of the same checkout, alternating in fresh workers as above.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
import warnings
from io import BytesIO
from pathlib import Path

import hingebody as hb
from hingebody.engine import CrashModel

ROOT = Path(__file__).resolve().parents[1]
PREVIOUS = "a5471b7"  # main before the engine was made fit for an optimiser (issue 7)

WORKER = """
import json, sys, time, warnings
sys.path.insert(0, sys.argv[1])
warnings.simplefilter("ignore")
import hingebody as hb
v = hb.load_vehicle(sys.argv[2])
model = hb.CrashModel(v, sys.argv[3])
best = None
for _ in range(int(sys.argv[4])):
    c0, t0 = time.process_time(), time.perf_counter()
    r = model.run()
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    if best is None or cpu < best[0]:
        best = (cpu, wall, r)
cpu, wall, r = best
s = r.summary
name = v.accelerometers[0].name
status = open("/proc/self/status").read()
print(json.dumps({"bodies": len(v.bodies), "springs": len(model.dofs), "steps": s["steps"], "cpu": cpu,
                  "wall": wall, "update": s["hinge update time [s]"],
                  "newton": s.get("Newton iterations per step"),
                  "repeats": s.get("repeated solves (hinge changed its piece)"),
                  "rss": int(status.split("VmHWM:")[1].split()[0]) / 1024,
                  "peak": r.pulse[name]["peak [g]"], "crush": r.pulse[name]["dynamic crush [m]"]}))
"""


def vehicle_files() -> list[Path]:
    return sorted(p for p in (ROOT / "vehicles").glob("**/*.toml")
                  if p.name == "vehicle.toml" or p.parent.name == "krash")


def previous_tree(rev: str, into: Path) -> Path:
    """The package and vehicles of git revision ``rev``, extracted into ``into``."""
    data = subprocess.run(["git", "archive", rev, "hingebody", "vehicles"], cwd=ROOT, check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    return into


def worker(root: Path, path: Path, scenario: str, runs: int, engine: str | None = None) -> dict:
    env = dict(os.environ)
    env.pop("HINGEBODY_ENGINE", None)
    if engine:
        env["HINGEBODY_ENGINE"] = engine  # CrashModel's choice where none is given
    out = subprocess.run([sys.executable, "-c", WORKER, str(root), str(path), scenario, str(runs)],
                         capture_output=True, text=True, check=True, cwd=root, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench(path: Path, repeat: int, old_root: Path | None, tree: bool = False) -> list[dict]:
    v = hb.load_vehicle(path)
    old_path = old_root / path.relative_to(ROOT) if old_root else None
    rows = []
    for name in v.scenarios:
        new, old = [], []
        for _ in range(repeat):  # alternate, one crash per worker after one warm-up in it
            if tree:
                new.append(worker(ROOT, path, name, 2, "tree"))
                old.append(worker(ROOT, path, name, 2, "redundant"))
                continue
            new.append(worker(ROOT, path, name, 2))
            if old_path is not None and old_path.exists():
                old.append(worker(old_root, old_path, name, 2))
        best = min(new, key=lambda r: r["cpu"])
        row = {"vehicle": v.name, "scenario": name, "bodies": best["bodies"], "springs": best["springs"],
               "steps": best["steps"], "CPU [s]": best["cpu"], "wall [s]": best["wall"],
               "Newton iterations per step": best["newton"], "repeated solves": best["repeats"],
               "callback share of CPU [%]": 100 * best["update"] / best["cpu"], "peak memory [MB]": best["rss"]}
        if old:
            prev = min(old, key=lambda r: r["cpu"])
            row |= {"previous CPU [s]": prev["cpu"], "speed-up (previous/this CPU)": prev["cpu"] / best["cpu"],
                    "peak [g] this/previous": f"{best['peak']:.1f}/{prev['peak']:.1f}",
                    "crush [m] this/previous": f"{best['crush']:.3f}/{prev['crush']:.3f}"}
        rows.append(row)
        print(" | ".join(f"{k}: {x:.3f}" if isinstance(x, float) else f"{k}: {x}" for k, x in row.items()),
              flush=True)
    return rows


def reuse_vs_fresh(path: Path, repeat: int) -> dict:
    v = hb.load_vehicle(path)
    groups = v.groups
    fresh, reused = [], []
    model = CrashModel(v)
    for i in range(repeat):
        scales = {g: 0.8 + 0.1 * ((i + k) % 4) for k, g in enumerate(groups)}
        t0 = time.perf_counter()
        CrashModel(v).run(scales)
        fresh.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        model.run(scales)
        reused.append(time.perf_counter() - t0)
    return {"vehicle": v.name, "fresh build + run [s]": min(fresh), "re-run of built model [s]": min(reused),
            "ratio fresh/re-run": min(fresh) / min(reused)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("vehicles", nargs="*", type=Path, help="vehicle files (default: all shipped)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--against", default=PREVIOUS, help="git revision of the engine to compare with ('' for none)")
    ap.add_argument("--tree", action="store_true",
                    help="the tree engine against the redundant engine of this checkout (ignores --against)")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmp:
        old_root = previous_tree(args.against, Path(tmp)) if args.against and not args.tree else None
        rows = [r for p in (args.vehicles or vehicle_files())
                for r in bench(p.resolve(), args.repeat, old_root, args.tree)]
    reuse = reuse_vs_fresh(ROOT / "vehicles" / "frame3d", args.repeat)
    print()
    print(" | ".join(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}" for k, v in reuse.items()))
    if args.json:
        args.json.write_text(json.dumps({"vehicles": rows, "reuse": reuse}, indent=2))


if __name__ == "__main__":
    main()
