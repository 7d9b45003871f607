"""A resume that cannot be fooled (issue 33 §1): a result folder is resumed only with the inputs it
was made from. Every file a result depends on is edited in turn (the vehicle's tables and TOML, the
reference, the history's rows, a traces file, another problem's history copied in) and the resume
must refuse, naming what changed: never the stale result, never a mix."""

from __future__ import annotations

import csv
import gzip
import os
import shutil
import warnings
from pathlib import Path

import pytest

import hingebody as hb
from hingebody.errors import InputError
from hingebody.identification import identify, make_problem
from hingebody.run_writer import write_run

from .conftest import krash4

TRUTH = {"firewall": 1.1, "frame": 0.9}
GROUPS = ("firewall", "frame")


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """KRASH model 4 crashed for 40 ms, references made by it at TRUTH and elsewhere, and a finished
    identification of the first."""
    root = tmp_path_factory.mktemp("resume")
    (root / "car").mkdir()
    krash4(root / "car", "40 ms")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vehicle = hb.load_vehicle(root / "car" / "krash.toml")
        write_run(hb.CrashModel(vehicle).run(TRUTH), vehicle, root / "ref", pictures=False)
        write_run(hb.CrashModel(vehicle).run({"frame": 1.2}), vehicle, root / "other_ref", pictures=False)
    here = os.getcwd()
    os.chdir(root)  # the folder names its inputs as given: relative, so that a copy elsewhere names them alike
    try:
        res = identify(make_problem("car/krash.toml", "ref", groups=list(GROUPS)), out="out", workers=2, report=False)
    finally:
        os.chdir(here)
    assert res.x_dict == pytest.approx(TRUTH, rel=0.02)
    return root, res


@pytest.fixture
def copied(done, tmp_path, monkeypatch):
    """A copy of the car, the references and the finished folder, to edit, in the working folder."""
    root, res = done
    for name in ("car", "ref", "other_ref", "out"):
        shutil.copytree(root / name, tmp_path / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path, res


def _resume(root, ref="ref"):
    return identify(make_problem("car/krash.toml", ref, groups=list(GROUPS)), out="out", workers=2, report=False,
                    resume=True)


def test_an_untouched_folder_resumes_to_the_same_x_without_a_simulation(copied):
    root, res = copied
    again = _resume(root)
    assert again.x_dict == res.x_dict and again.simulations["simulated"] == 0


@pytest.mark.parametrize("old,new", [
    ("points = [[0.0, 81603.0], [1.0, 81603.0]]", "points = [[0.0, 60000.0], [1.0, 60000.0]]"),  # a curve
    ('mass = "760 kg"', 'mass = "900 kg"'),  # a body's mass
])
def test_an_edited_vehicle_is_refused_naming_the_file(copied, old, new):
    root, _ = copied
    path = root / "car" / "krash.toml"
    assert old in path.read_text()
    path.write_text(path.read_text().replace(old, new))
    with pytest.raises(InputError, match=r"car/krash.toml changed since the run in this folder began"):
        _resume(root)


def test_a_reference_replaced_by_another_runs_traces_is_refused(copied):
    root, _ = copied
    shutil.copy(root / "other_ref" / "traces.csv", root / "ref" / "traces.csv")
    with pytest.raises(InputError, match=r"ref/traces.csv changed since"):
        _resume(root)


def test_another_problems_history_copied_in_is_refused(copied):
    """Problem B (the other reference) with A's history and traces in its folder: the rows were
    written for A, so B refuses them instead of replaying A's F."""
    root, _ = copied
    b = root / "b"
    other = make_problem("car/krash.toml", "other_ref", groups=list(GROUPS))
    identify(other, out=b, workers=2, report=False, options={"MaxIter": 1})
    shutil.copy(root / "out" / "history.csv", b / "history.csv")
    shutil.rmtree(b / "traces")
    shutil.copytree(root / "out" / "traces", b / "traces")
    with pytest.raises(InputError, match=r"history.csv:row 2: this row was not written for this problem"):
        identify(other, out=b, workers=2, report=False, options={"MaxIter": 1}, resume=True)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)


@pytest.mark.parametrize("edit,needle", [
    (lambda rows: rows + [rows[2]], "a second row of simulation"),  # a duplicate id
    (lambda rows: rows + [[str(100 + i), *rows[1][1:]] for i in range(1000)], "row"),  # rows appended
    (lambda rows: [rows[0], [*rows[1][:2], "0.001", *rows[1][3:]], *rows[2:]], "row 2: this row was not written"),
    (lambda rows: [rows[0], [*rows[1][:-3], "failed: bogus", *rows[1][-2:]], *rows[2:]], "row 2: this row"),
])
def test_an_edited_history_is_refused(copied, edit, needle):
    root, _ = copied
    path = root / "out" / "history.csv"
    _write(path, edit(_rows(path)))
    with pytest.raises(InputError, match=needle):
        _resume(root)


def test_a_traces_file_edited_to_nan_is_refused(copied):
    root, _ = copied
    trace = sorted((root / "out" / "traces").glob("*.csv.gz"))[1]
    text = gzip.decompress(trace.read_bytes()).decode()
    a, q, first, *rest = text.splitlines()[0].split(",")
    trace.write_bytes(gzip.compress("\n".join([",".join([a, q, "nan", *rest]), *text.splitlines()[1:]]).encode()
                                    + b"\n"))
    with pytest.raises(InputError, match=r"not the traces that history.csv names"):
        _resume(root)


def test_a_vehicle_changed_in_memory_is_refused_by_the_rows(copied):
    """Through the API with a Vehicle object whose bodies were made heavier in memory: refused, by the
    problem or by the rows' checks, never replayed."""
    from dataclasses import replace
    root, _ = copied
    vehicle = hb.load_vehicle(root / "car" / "krash.toml")
    heavier = replace(vehicle, bodies=tuple(replace(b, mass=b.mass * 1.2) for b in vehicle.bodies))
    with pytest.raises(InputError, match=r"this row was not written for this problem|another identification problem"):
        identify(make_problem(heavier, "ref", groups=list(GROUPS)), out="out", workers=2, report=False,
                 resume=True)


def test_a_vehicle_object_edited_between_run_and_resume_is_refused_by_the_rows(copied):
    """The API with Vehicle objects both times (no file, the same description): the rows' checks,
    made of the problem's physics, tell the heavier car from the one that wrote them."""
    from dataclasses import replace
    root, _ = copied
    vehicle = hb.load_vehicle("car/krash.toml")
    identify(make_problem(vehicle, "ref", groups=list(GROUPS)), out="obj", workers=2, report=False,
             options={"MaxIter": 1})
    heavier = replace(vehicle, bodies=tuple(replace(b, mass=b.mass * 1.2) for b in vehicle.bodies))
    with pytest.raises(InputError, match=r"history.csv:row 2: this row was not written for this problem"):
        identify(make_problem(heavier, "ref", groups=list(GROUPS)), out="obj", workers=2, report=False,
                 options={"MaxIter": 1}, resume=True)
    again = identify(make_problem(vehicle, "ref", groups=list(GROUPS)), out="obj", workers=2, report=False,
                     options={"MaxIter": 1}, resume=True)
    assert again.simulations["simulated"] == 0  # the same car resumes


def test_any_byte_edited_in_any_input_is_refused(done, tmp_path, monkeypatch):
    """Seeded fuzz (issue 33): one byte of one input changed at random (the vehicle, the reference's
    traces and summary, the history, a traces file) and the resume is an InputError every time."""
    import random
    root, _ = done
    rnd = random.Random(33)
    refused = 0
    for i in range(24):
        here = tmp_path / f"e{i}"
        for name in ("car", "ref", "out"):
            shutil.copytree(root / name, here / name)
        monkeypatch.chdir(here)
        traces = sorted((here / "out" / "traces").glob("*.csv.gz"))
        path = rnd.choice([here / "car" / "krash.toml", here / "ref" / "traces.csv", here / "ref" / "summary.json",
                           here / "out" / "history.csv", rnd.choice(traces)])
        data = bytearray(path.read_bytes())
        k = rnd.randrange(len(data))
        new = rnd.choice([c for c in b"0123456789.-e,x " if c != data[k]])
        data[k] = new
        path.write_bytes(bytes(data))
        with pytest.raises(InputError):
            _resume(here)
        refused += 1
    assert refused == 24


def test_the_pool_workers_of_a_killed_identification_end_with_it(done, tmp_path):
    """SIGKILL of the run alone (not its session): its pool workers do not go on without it."""
    import signal
    import subprocess
    import sys
    import time
    root, _ = done
    for name in ("car", "ref"):
        shutil.copytree(root / name, tmp_path / name)
    cmd = [sys.executable, "-m", "hingebody.cli", "identify", "car/krash.toml", "--reference", "ref", "--groups",
           "firewall,frame", "--workers", "2", "--out", "out"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    history = tmp_path / "out" / "history.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (history.is_file() and len(history.read_text().splitlines()) > 3):
        time.sleep(0.05)

    def children() -> list[int]:
        out = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == proc.pid:
                out.append(int(stat.parent.name))
        return out
    workers = children()
    assert len(workers) >= 2, workers
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() and "Z" not in
                                         Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0]
                                         for w in workers if Path(f"/proc/{w}/stat").exists()):
        time.sleep(0.1)
    alive = [w for w in workers if Path(f"/proc/{w}/stat").exists()
             and Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
    os.killpg(proc.pid, signal.SIGKILL) if alive else None
    assert not alive, f"pool workers {alive} outlived their run"
