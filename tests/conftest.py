import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = ROOT / "vehicles"
REFERENCE_10146 = ROOT.parent / "shared" / "reference" / "nhtsa-10146"
needs_10146 = pytest.mark.skipif(not (REFERENCE_10146 / "v10146.EV5").is_file(),
                                 reason=f"NHTSA test 10146 reference data not found at {REFERENCE_10146}")


@pytest.fixture(scope="session")
def vehicles_dir() -> Path:
    return VEHICLES


def cli_run(command: str, *args, timeout: float = 600):
    """``python -m hingebody.cli COMMAND ARGS`` from the repository root, its output captured."""
    return subprocess.run([sys.executable, "-m", "hingebody.cli", command, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def krash4(folder: Path, duration: str = "100 ms") -> Path:
    """KRASH model 4 (0.3 s CPU a crash) crashed for ``duration`` instead of 150 ms, as folder/krash.toml."""
    path = folder / "krash.toml"
    path.write_text((VEHICLES / "krash" / "model4.toml").read_text().replace('duration = "150 ms"',
                                                                              f'duration = "{duration}"'))
    return path


def kill_after_lines(proc, path: Path, lines: int, timeout: float = 120.0) -> None:
    """SIGKILL ``proc``'s whole session (a run and its pool workers, as a killed job dies) once
    ``path`` holds more than ``lines`` lines; fail if the run ends first."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if path.is_file() and path.read_text().count("\n") > lines:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


@pytest.fixture
def toy_strategy():
    """A strategy registered by a test (issue 31 §3): ``toy`` evaluates x₀ and ``points`` seeded uniform
    points in one batch; ``calls`` counts its runs. Unregistered afterwards."""
    from dataclasses import dataclass

    import numpy as np
    from scipy.optimize import OptimizeResult

    from hingebody.identification.optimisers import strategies

    @dataclass
    class ToyOptions:
        points: int = 3

        def check(self) -> None:
            if self.points < 1:
                raise ValueError(f"points {self.points}: at least 1")
    calls = []

    @strategies.register("toy", ToyOptions)
    def toy(batch, lower, upper, x0, options, *, seed=0, round=0, on_generation=None):
        """x₀ and uniform points."""
        rng = np.random.default_rng(seed + round)
        u = rng.random((options.points, len(lower)))
        points = [np.asarray(x0, dtype=float)] + list(lower + u * (upper - lower))
        values = batch(points)
        calls.append(len(points))
        i = min(range(len(points)), key=lambda k: (values[k][1] > 0, values[k][0]))
        return OptimizeResult(x=points[i], fun=values[i][0], maxcv=values[i][1], nit=1, message="toy")
    try:
        yield ToyOptions, calls
    finally:
        del strategies.REGISTRY["toy"]
