"""Benchmark: reading large vehicle tables (issue 20 §4).

The GCM with its hinge table repeated to ``--rows`` rows (unique names, ~170 bytes a row): the
time ``load_vehicle`` takes to read it, and the time to the first error in the same table with a
duplicate name at row 33 (it should come at once, not after every row is parsed). Prints figures;
not a test::

    python scripts/bench_tables.py                 # 100,000 rows
    python scripts/bench_tables.py --rows 40000    # about the 6.7 MB table of the issue
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hingebody.errors import InputError  # noqa: E402
from hingebody.vehicle_reader import load_vehicle  # noqa: E402


def big_gcm(folder: Path, rows: int, duplicate_at: int | None = None) -> Path:
    """A copy of the GCM whose hinges.csv holds ``rows`` rows; with ``duplicate_at`` that row repeats row 2's name."""
    car = folder / "gcm"
    shutil.copytree(ROOT / "vehicles" / "gcm", car)
    header, *body = [ln for ln in (car / "hinges.csv").read_text().splitlines() if ln.strip()]
    lines = [header]
    for i in range(rows):
        name, rest = body[i % len(body)].split(",", 1)
        lines.append(f"{name}_{i},{rest}")
    if duplicate_at is not None:
        lines[duplicate_at - 1] = lines[1].split(",", 1)[0] + "," + lines[duplicate_at - 1].split(",", 1)[1]
    (car / "hinges.csv").write_text("\n".join(lines) + "\n")
    return car


def timed(car: Path) -> tuple[float, float, str]:
    """Wall and CPU seconds of ``load_vehicle(car)`` (CPU: a busy machine inflates it less), and what it gave."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        v = load_vehicle(car)
        what = f"{len(v.joints)} joints"
    except InputError as e:
        what = f"error: {str(e)[:100]}"
    return time.perf_counter() - t0, time.process_time() - c0, what


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        load_vehicle(ROOT / "vehicles" / "gcm")  # imports and unit registry, once
        car = big_gcm(Path(tmp) / "ok", args.rows)
        size = (car / "hinges.csv").stat().st_size / 1e6
        wall, cpu, what = timed(car)
        print(f"{args.rows} rows ({size:.1f} MB): load_vehicle {wall:.2f} s wall, {cpu:.2f} s CPU "
              f"({1e6 * cpu / args.rows:.0f} µs a row): {what}")
        wall, cpu, what = timed(big_gcm(Path(tmp) / "dup", args.rows, duplicate_at=33))
        print(f"the same with a duplicate name at row 33: first error after {wall:.2f} s wall, {cpu:.2f} s CPU: {what}")


if __name__ == "__main__":
    main()
