"""Provenance (issue 32 §3): summary.json, result.json and calibration's results say what made them —
versions, engine, command line, date, CPU count, and the input files with their SHA-256 (computed
here with hashlib from the files' names and bytes, independently of the code's walk)."""

from __future__ import annotations

import hashlib
import json
import os
from datetime import datetime, timezone
from importlib.metadata import version

import hingebody.cli as cli

from .conftest import VEHICLES


def _sha(*files) -> str:
    h = hashlib.sha256()
    for name, path in files:
        h.update(name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def test_a_run_folder_says_what_made_it(tmp_path, capsys):
    car = VEHICLES / "krash" / "model1.toml"
    assert cli.main(["simulate", str(car), "--out", str(tmp_path / "run"), "--no-plots"]) == 0
    p = json.loads((tmp_path / "run" / "summary.json").read_text())["provenance"]
    assert p["hingebody"] == version("hingebody") and p["exudyn"] == version("exudyn")
    assert p["engine"] == json.loads((tmp_path / "run" / "summary.json").read_text())["engine"] in ("tree", "redundant")
    assert p["host CPUs"] == os.cpu_count() and "simulate" in p["command"]
    assert abs((datetime.now(timezone.utc) - datetime.fromisoformat(p["date"])).total_seconds()) < 600
    assert p["files"]["vehicle"] == {"path": str(car.resolve()), "sha256": _sha((car.name, car))}


def test_a_folder_vehicle_is_hashed_file_by_file(tmp_path, capsys):
    car = VEHICLES / "one_element"
    assert cli.main(["simulate", str(car), "--out", str(tmp_path / "run"), "--no-plots"]) == 0
    p = json.loads((tmp_path / "run" / "summary.json").read_text())["provenance"]
    files = sorted(f for f in car.rglob("*") if f.is_file() and "__pycache__" not in f.parts
                   and not any(part.startswith(".") for part in f.relative_to(car).parts))
    assert p["files"]["vehicle"]["sha256"] == _sha(*((str(f.relative_to(car)), f) for f in files))
