"""The examples a newcomer runs first (examples/*.py) run as written, each in a fresh folder that
holds a copy of the shipped vehicles with every scenario cut to 30 ms (as tests/test_readme.py
runs the README), so that none goes stale."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys

import pytest

from .conftest import ROOT

EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    work = tmp_path_factory.mktemp("examples")
    shutil.copytree(ROOT / "vehicles", work / "vehicles")
    for toml in (work / "vehicles").rglob("*.toml"):
        toml.write_text(re.sub(r'duration = "[^"]*"', 'duration = "30 ms"', toml.read_text()))
    return work


def test_there_are_the_five_examples():
    assert [p.stem for p in EXAMPLES] == ["calibrate", "compare_with_a_test", "crash_a_car", "identify",
                                          "regression_test"]


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_runs_as_written(workdir, example):
    proc = subprocess.run([sys.executable, str(example)], cwd=workdir, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert proc.stdout.strip(), "an example says what it found"
