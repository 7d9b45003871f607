"""Run the CalculiX reference cases and store their traces in the vehicle folders.

    python scripts/fe_reference/runner.py start CASE RUNDIR [--duration S] [--threads N]
    python scripts/fe_reference/runner.py stop RUNDIR
    python scripts/fe_reference/runner.py collect CASE RUNDIR DEST [--until S]

``start`` writes the deck and launches ``nice -n 19 ccx`` (one thread unless ``--threads``) in the
background (raw output stays in RUNDIR, e.g. under /tmp). ``stop`` records the run's CPU
time and ends it (a run need not reach its requested duration). ``collect`` parses what the run
has written so far (a run stopped early gives its traces up to the last complete print) and
writes DEST/reference/: the deck (gzip), ``CASE.csv`` (20 kHz traces) and ``CASE.json`` (provenance).
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import deck
import parse


def start(name: str, run: Path, duration: float | None, threads: int = 1) -> None:
    case = deck.CASES[name]
    if duration:
        case.duration = duration
    run.mkdir(parents=True, exist_ok=True)
    deck.write(case, run / f"{name}.inp")
    (run / "threads").write_text(str(threads))
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBER_OF_CPUS=str(threads))
    with open(run / "ccx.log", "w") as log:
        p = subprocess.Popen(["nice", "-n", "19", "ccx", "-i", name], cwd=run, stdout=log,
                             stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:  # nice alone does not yield to other sessions when the kernel groups tasks per session
        Path(f"/proc/{p.pid}/autogroup").write_text("19")
    except OSError:
        pass
    (run / "pid").write_text(str(p.pid))
    (run / "t0").write_text(str(int(time.time())))
    print(f"started {name} (pid {p.pid}) in {run}")


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stop(run: Path) -> None:
    pid = int((run / "pid").read_text())
    (run / "cpu").write_text(f"{_cpu_seconds(pid):.0f}")
    (run / "t1").write_text(str(int(time.time())))
    os.kill(pid, 15)
    print(f"stopped pid {pid}; CPU {(run / 'cpu').read_text()} s")


def _same_but_duration(a: Path, b: Path) -> bool:
    """The decks agree but for the header comment and the step duration (``start --duration``)."""
    la, lb = a.read_text().splitlines(), b.read_text().splitlines()
    diff = [i for i, (x, y) in enumerate(zip(la, lb)) if x != y]
    return len(la) == len(lb) and all(i == 0 or la[i - 1].startswith("*DYNAMIC") for i in diff)


def _ccx_version() -> str:
    out = subprocess.run(["ccx", "-v"], capture_output=True, text=True, check=False).stdout
    m = re.search(r"Version\s+(\S+)", out)
    return m.group(1) if m else "unknown"


def collect(name: str, run: Path, dest: Path, until: float | None = None) -> dict:
    case = deck.CASES[name]
    inp = run / f"{name}.inp"
    regen = run / "regenerated.inp"
    mesh = deck.write(deck.CASES[name], regen)   # the run's own duration is in its deck
    same = _same_but_duration(regen, inp)
    lines = inp.read_text().splitlines()
    requested = float(lines[next(i for i, ln in enumerate(lines) if ln.startswith("*DYNAMIC")) + 1].split(",")[1])
    if case.kind != "axial" and until is not None:
        raise SystemExit("--until is for the axial cases")
    traces, facts = (parse.axial_traces(run, name, case.store_rate, until, case.symmetry)
                     if case.kind == "axial"
                     else parse.bending_traces(run, name, case.store_rate))
    log = (run / "ccx.log").read_text(errors="replace")
    dt = float(re.search(r"SELECTED time increment:\s*(\S+)", log).group(1))
    ref = dest / "reference"
    ref.mkdir(parents=True, exist_ok=True)
    with open(inp, "rb") as src, gzip.GzipFile(ref / f"{inp.name}.gz", "wb", mtime=0) as dst:
        shutil.copyfileobj(src, dst)
    t0 = int((run / "t0").read_text())
    t1 = int((run / "t1").read_text()) if (run / "t1").exists() else (run / f"{name}.dat").stat().st_mtime
    cpu = float((run / "cpu").read_text()) if (run / "cpu").exists() else None
    paused = float((run / "paused").read_text()) if (run / "paused").exists() else 0.0
    prov = {
        "case": name, "solver": "CalculiX ccx", "ccx version": _ccx_version(),
        "deck": f"{inp.name}.gz", "deck sha256": hashlib.sha256(inp.read_bytes()).hexdigest(),
        "deck reproduced by deck.py": same,
        "nodes": mesh["nodes"], "elements C3D8R": mesh["elements"],
        "moving mass [kg]": mesh["moving mass [kg]"], "moving cog [mm]": mesh["moving cog [mm]"],
        "inertia about the root [kg*m^2]": mesh["inertia about the root [kg*m^2]"],
        "mesh": "48 elements round the section (~4.9 mm), ~5 mm axially, 2 layers through the 1.5 mm wall"
                + ("; the quarter x >= 0, y >= 0 modelled (12 elements round), symmetry planes x = 0 and "
                   "y = 0: the stored forces and energies are the quarter's x 4" if case.quarter else ""),
        "contact slaves": f"tube faces over the first {case.slave_frac * case.length:g} mm from the wall",
        "time step [s]": dt, "mass scaling": "none" if "Selective Mass Scaling is active" not in log
        else "selective", "numerical damping alpha": -0.05 if case.alpha is None else case.alpha,
        "impact mass [kg]": case.mass, "speed [m/s]": case.speed, "tube length [mm]": case.length,
        "duration requested [s]": requested, **({"stored up to [s]": until} if until else {}),
        "completed": "Job finished" in log,
        "wall time [s]": round(t1 - t0 - paused), "cpu time [s]": cpu,
        "threads": int((run / "threads").read_text()) if (run / "threads").exists() else 1,
        "machine": "2 cores shared with other jobs; ccx at nice 19", **facts,
        "stored": f"{inp.stem}.csv, {case.store_rate / 1e3:g} kHz (forces and moments averaged over "
                  "each sample interval)",
    }
    header = (f"CalculiX {prov['ccx version']} reference trace {name}; deck {inp.name} "
              f"sha256 {prov['deck sha256'][:16]}...; see {name}.json")
    parse.write_csv(ref / f"{name}.csv", traces, header)
    (ref / f"{name}.json").write_text(json.dumps(prov, indent=1) + "\n")
    return prov


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("start")
    s.add_argument("case", choices=sorted(deck.CASES))
    s.add_argument("run", type=Path)
    s.add_argument("--duration", type=float)
    s.add_argument("--threads", type=int, default=1, help="ccx threads (two: ~1.1x sustained on the 150 mm deck)")
    sub.add_parser("stop").add_argument("run", type=Path)
    c = sub.add_parser("collect")
    c.add_argument("case", choices=sorted(deck.CASES))
    c.add_argument("run", type=Path)
    c.add_argument("dest", type=Path)
    c.add_argument("--until", type=float, help="store the traces up to this time [s] only (the rest is not valid)")
    a = p.parse_args()
    if a.cmd == "start":
        start(a.case, a.run, a.duration, a.threads)
    elif a.cmd == "stop":
        stop(a.run)
    else:
        print(json.dumps(collect(a.case, a.run, a.dest, a.until), indent=1))


if __name__ == "__main__":
    main()
