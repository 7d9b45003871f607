"""The README's shell commands and Python example run as written, so that none goes stale.

The blocks run in order in a fresh folder that holds a copy of the shipped vehicles with every
scenario cut to ``SHORT`` (and ``--frames`` beyond it dropped), so the whole README runs in
about a minute. The install and test commands are CI's own (``.ci/run``) and are not run again.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys

import pytest

from .conftest import ROOT

SHORT_MS = 30
CI_OWN = ("pip install", "python -m pytest")
BLOCK = re.compile(r"```(sh|python)\n(.*?)```", re.S)


def _blocks() -> list[tuple[str, str]]:
    return BLOCK.findall((ROOT / "README.md").read_text())


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    work = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "vehicles", work / "vehicles")
    for toml in (work / "vehicles").rglob("*.toml"):
        toml.write_text(re.sub(r'duration = "[^"]*"', f'duration = "{SHORT_MS} ms"', toml.read_text()))
    return work


def _commands(block: str) -> list[list[str]]:
    """The block's commands (continuation lines joined, comments dropped), without CI's own."""
    out = []
    for line in block.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        if words and not " ".join(words).startswith(CI_OWN):
            if "--frames" in words:
                i = words.index("--frames") + 1
                words[i] = ",".join(f for f in words[i].split(",") if float(f) <= SHORT_MS)
            out.append(words)
    return out


def test_the_readme_has_its_blocks():
    kinds = [k for k, _ in _blocks()]
    assert kinds.count("sh") >= 2 and kinds.count("python") >= 1
    first = _blocks()[0][1]
    assert "pip install" in first and "hingebody simulate vehicles/gcm" in first and "python -m pytest" in first


def test_every_readme_block_runs_as_written(workdir):
    for kind, block in _blocks():
        if kind == "python":
            proc = subprocess.run([sys.executable, "-c", block], cwd=workdir, capture_output=True, text=True,
                                  timeout=900)
            assert proc.returncode == 0, proc.stderr[-2000:]
            continue
        for words in _commands(block):
            assert words[0] == "hingebody", words
            proc = subprocess.run([sys.executable, "-m", "hingebody.cli", *words[1:]], cwd=workdir,
                                  capture_output=True, text=True, timeout=900)
            # identify exits 1 when it finishes without success (on a 30 ms crash a group may be
            # undetermined): the command ran as written and wrote its result
            allowed = (0, 1) if words[1] == "identify" else (0,)
            assert proc.returncode in allowed and "Traceback" not in proc.stderr, (words, proc.stderr[-2000:])
            if "--out" in words:
                assert any((workdir / words[words.index("--out") + 1]).iterdir())
