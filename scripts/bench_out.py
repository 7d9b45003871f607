"""Benchmark: ``hingebody simulate VEHICLE --out DIR`` end to end, with all its pictures.

Prints wall and CPU time of whole CLI runs (best of ``--repeat``) and, in one process, where the
time goes: imports, the crash, the CSVs, each picture (CPU seconds, so a busy machine inflates
them less than wall time). Compare two trees with ``--code``::

    python scripts/bench_out.py                          # this tree, the README's command (6 frames)
    python scripts/bench_out.py --frames ""              # without the deformation sequence
    python scripts/bench_out.py --code /path/to/other/tree
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASES = r"""
import json, sys, time
T, W = time.process_time, time.perf_counter
marks, t0, w0 = [], T(), W()
def mark(name):
    global t0, w0
    marks.append((name, T() - t0, W() - w0)); t0, w0 = T(), W()
import hingebody.cli; from hingebody.vehicle_reader import load_vehicle; mark("import hingebody, table")
from hingebody.engine import CrashModel; mark("import engine (exudyn)")
v = load_vehicle(sys.argv[1]); m = CrashModel(v); mark("load vehicle, build model")
r = m.run(); mark("crash (incl. result)")
import matplotlib; matplotlib.use("Agg")
from hingebody import plot_traces, plot_scenes; mark("import matplotlib, plot_traces, plot_scenes")
from pathlib import Path
import numpy as np
out = Path(sys.argv[2]); out.mkdir(exist_ok=True)
from hingebody import run_writer
run_writer._csv(out / "traces.csv", {"time [s]": r.time, **r.channels})
hc = {"time [s]": r.time}
for n, tr in r.hinges.items():
    hc.update({f"{n}: {k}": np.asarray(x, dtype=float) for k, x in tr.items()})
run_writer._csv(out / "hinges.csv", hc); mark("traces.csv, hinges.csv")
plot_traces.pulses(r, out / "pulses.png"); mark("pulses.png")
plot_traces.energies(r, out / "energy.png"); mark("energy.png")
from hingebody import plot_run
plot_run._barrier_force(r, v, out, None, False); mark("barrier_force.png")
plot_traces.hinge_paths(r, v, out / "hinges.png"); mark("hinges*.png")
plot_scenes.load_paths(r, out / "load_paths.png"); mark("load_paths.png")
plot_scenes.deformation_sequence(r, v, [0, 20, 40, 60, 80, 100], out / "sequence.png")
mark("sequence.png (6 frames; imports trimesh)")
print(json.dumps(marks))
"""


def cli_run(code: Path, vehicle: str, out: Path, frames: str) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hingebody.cli", "simulate", vehicle, "--out", str(out),
                    *(["--frames", frames] if frames else [])], cwd=code, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--code", type=Path, default=Path(__file__).resolve().parents[1], help="source tree to time")
    ap.add_argument("--vehicle", default="vehicles/gcm")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--frames", default="0,20,40,60,80,100", help='the --frames of the runs ("": none)')
    args = ap.parse_args()
    code = args.code.resolve()
    print(f"{code}: hingebody simulate {args.vehicle} --out DIR" + (f" --frames {args.frames}" if args.frames else "")
          + f" ({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f})")
    with tempfile.TemporaryDirectory() as tmp:
        runs = [cli_run(code, args.vehicle, Path(tmp) / f"run{i}", args.frames) for i in range(args.repeat)]
        print("end to end: " + ", ".join(f"wall {w:.2f} s / CPU {c:.2f} s" for w, c in runs)
              + f"; best wall {min(w for w, _ in runs):.2f} s")
        p = subprocess.run([sys.executable, "-c", PHASES, args.vehicle, str(Path(tmp) / "phases")], cwd=code,
                           check=True, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(code)})
    marks = json.loads(p.stdout.strip().splitlines()[-1])
    print("one process, one step after the other:")
    for name, cpu, wall in marks:
        print(f"  {name:<45} CPU {cpu:5.2f} s  wall {wall:5.2f} s")
    print(f"  {'total':<45} CPU {sum(m[1] for m in marks):5.2f} s  wall {sum(m[2] for m in marks):5.2f} s")


if __name__ == "__main__":
    main()
