"""Result folders are all or nothing: a writer killed at any moment leaves the complete old run or
the complete new one, never a mix, and the next writer clears what the killed one left."""

import hashlib
import json
import os
import pickle
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from hingebody.errors import InputError
from hingebody.files import atomic_folder, check_out, clean_leftovers

from .conftest import ROOT, VEHICLES


def hidden(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def test_replace_keep_and_refuse(tmp_path):
    out = tmp_path / "run"
    with atomic_folder(out, marker="summary.json") as tmp:
        (tmp / "a.csv").write_text("1")
        (tmp / "summary.json").write_text("{}")
    assert sorted(p.name for p in out.iterdir()) == ["a.csv", "summary.json"]
    with atomic_folder(out, marker="summary.json") as tmp:  # a new run replaces the folder as a whole
        (tmp / "b.csv").write_text("2")
        (tmp / "summary.json").write_text("{}")
    assert sorted(p.name for p in out.iterdir()) == ["b.csv", "summary.json"]
    with pytest.raises(ZeroDivisionError), atomic_folder(out, marker="summary.json") as tmp:
        (tmp / "c.csv").write_text("3")  # a writer that fails leaves the old run
        raise ZeroDivisionError
    assert sorted(p.name for p in out.iterdir()) == ["b.csv", "summary.json"]
    with pytest.raises(RuntimeError, match="must hold summary.json"), atomic_folder(out, marker="summary.json") as tmp:
        (tmp / "d.csv").write_text("4")  # an incomplete run is not committed
    assert sorted(p.name for p in out.iterdir()) == ["b.csv", "summary.json"] and not hidden(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(InputError, match="other content"), atomic_folder(mine, marker="summary.json"):
        pass
    assert (mine / "notes.txt").read_text() == "keep"
    for bad in ("", None):
        with pytest.raises(InputError, match="empty folder name"):
            check_out(bad, marker="summary.json")


def test_leftovers_of_dead_writers_are_cleared(tmp_path):
    out = tmp_path / "run"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True)
    left = tmp_path / f".run.hingebody-new-{dead.stdout.strip()}-0000abcd"
    left.mkdir()
    (left / "traces.csv").write_text("half")
    alive = tmp_path / f".run.hingebody-new-{os.getppid()}-0000abcd"  # a live writer's folder stays
    alive.mkdir()
    other = tmp_path / ".unrelated"
    other.mkdir()
    assert clean_leftovers(out) == [left]
    assert sorted(hidden(tmp_path)) == sorted([alive.name, other.name])


WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from hingebody.files import atomic_folder
    out, first = Path(sys.argv[1]), int(sys.argv[2])
    for run in range(first, first + 10**6):
        with atomic_folder(out, marker="summary.json") as tmp:
            for k in range(12):
                with open(tmp / f"part{k}.csv", "w") as fh:
                    for _ in range(200):
                        fh.write(f"{run},{k}\\n" * 50)
                        fh.flush()
            (tmp / "summary.json").write_text(str(run))
        print("wrote", run, flush=True)
""")


def check_complete(out: Path) -> int | None:
    """The run id the folder holds whole, None if it does not exist; fails on a mix or a part."""
    if not out.exists():
        return None
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([f"part{k}.csv" for k in range(12)] + ["summary.json"]), names
    run = int((out / "summary.json").read_text())
    for k in range(12):
        whole = (out / f"part{k}.csv").read_text() == f"{run},{k}\n" * 50 * 200  # not in the assert: its
        assert whole, f"part{k}.csv is not the whole part of run {run}"  # diff of 60 kB strings takes minutes
    return run


def test_writer_killed_at_random_points(tmp_path):
    out = tmp_path / "run"
    rng = random.Random(12)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    seen = []
    for i in range(20):
        p = subprocess.Popen([sys.executable, "-c", WRITER, str(out), str(1000 * i)], env=env,
                             stdout=subprocess.PIPE, text=True)
        p.stdout.readline()  # one whole run written (however loaded the machine), then a kill at random
        time.sleep(rng.uniform(0.0, 0.3))
        p.send_signal(signal.SIGKILL)
        p.wait()
        p.stdout.close()
        seen.append(check_complete(out))
    assert len({s for s in seen if s is not None}) >= 3  # the kills did land between different runs
    p = subprocess.run([sys.executable, "-c", WRITER.replace("10**6", "1"), str(out), "99999"], env=env, check=False)
    assert p.returncode == 0 and check_complete(out) == 99999
    assert hidden(tmp_path) == []  # the last writer removed what the killed ones left


KILL_RUN = textwrap.dedent("""
    import pickle, sys
    from hingebody.run_writer import write_run
    results, vehicle = pickle.load(open(sys.argv[1], "rb"))
    print("ready", flush=True)
    for n in range(10**6):
        write_run(results[n % 2], vehicle, sys.argv[2], pictures=n % 4 < 2)
        print("wrote", n, flush=True)
""")


def digest(folder: Path, names: list[str]) -> dict[str, str]:
    """SHA-256 per file; of summary.json without its provenance (its date and command are the writer's)."""
    def content(n: str) -> bytes:
        if n != "summary.json":
            return (folder / n).read_bytes()
        return json.dumps({k: v for k, v in json.loads((folder / n).read_text()).items() if k != "provenance"}).encode()
    return {n: hashlib.sha256(content(n)).hexdigest() for n in names}


def test_write_run_killed_at_random_points(tmp_path):
    """Two different crashes written in turn into one folder and killed at random: the data files
    of the folder always come from one run."""
    from hingebody.engine import CrashModel
    from hingebody.run_writer import write_run
    from hingebody.vehicle_reader import load_vehicle
    vehicle = load_vehicle(VEHICLES / "krash" / "model1.toml")
    model = CrashModel(vehicle)
    results = [model.run(), model.run({"contact": 1.2})]
    (tmp_path / "results.pkl").write_bytes(pickle.dumps((results, vehicle)))
    data = ["cells.csv", "hinges.csv", "summary.json", "traces.csv"]
    expected = []
    for k, r in enumerate(results):
        write_run(r, vehicle, tmp_path / f"ref{k}", pictures=False)
        expected.append(digest(tmp_path / f"ref{k}", data))
    assert expected[0]["traces.csv"] != expected[1]["traces.csv"]
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    rng = random.Random(3)
    kinds = set()
    for _ in range(8):
        p = subprocess.Popen([sys.executable, "-c", KILL_RUN, str(tmp_path / "results.pkl"), str(out)], env=env,
                             stdout=subprocess.PIPE, text=True)
        for _ in range(rng.randint(1, 3)):  # "ready", then up to two complete writes
            p.stdout.readline()
        time.sleep(rng.uniform(0.0, 1.0))  # then somewhere in the next write
        p.send_signal(signal.SIGKILL)
        p.wait()
        if out.exists():
            names = sorted(f.name for f in out.iterdir())
            assert set(data) <= set(names), names
            d = digest(out, data)
            assert d in expected, "the folder mixes two runs"
            pngs = {n for n in names if n.endswith(".png")}
            drawn = {"pulses.png", "energy.png", "barrier_force.png", "hinges.png", "load_paths.png"}
            assert pngs in (set(), drawn), pngs
            kinds.add((expected.index(d), bool(pngs)))
    assert len(kinds) >= 2
    write_run(results[0], vehicle, out, pictures=False)
    assert digest(out, data) == expected[0]
    assert [n for n in hidden(tmp_path)] == []


def _write_in_worker(args):
    result, vehicle, out = args
    from hingebody.run_writer import write_run
    return sorted(p.name for p in write_run(result, vehicle, out))


def test_write_run_in_a_pool_worker(tmp_path):
    """A daemonic pool worker may not fork a picture process: it draws everything itself."""
    import multiprocessing

    from hingebody.engine import CrashModel
    from hingebody.vehicle_reader import load_vehicle
    vehicle = load_vehicle(VEHICLES / "krash" / "model1.toml")
    result = CrashModel(vehicle).run()
    with multiprocessing.get_context("fork").Pool(1) as pool:
        names = pool.map(_write_in_worker, [(result, vehicle, tmp_path / "run")])[0]
    assert {"hinges.png", "pulses.png", "summary.json", "traces.csv"} <= set(names)
