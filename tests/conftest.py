import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WARM = "import hingebody as hb; hb.simulate(hb.load_vehicle('vehicles/gcm'))"  # the three kernel modules compiled


def pytest_sessionstart(session):
    """Compile the numba kernels once where they are stale, before the test processes (pytest-xdist)
    start: no test then meets the first-use compile notice, and no two processes compile the same
    kernel at once."""
    from hingebody.cli import kernels_stale
    if hasattr(session.config, "workerinput") or not kernels_stale():  # a test process, or nothing to compile
        return
    subprocess.run([sys.executable, "-c", WARM], cwd=ROOT, check=True, capture_output=True, timeout=900)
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


@pytest.fixture
def drawn(monkeypatch):
    """Every picture saved while the test runs: {file name: (figure, path)}, through the one saver."""
    from hingebody import plot_page
    figures: dict = {}
    save = plot_page.save

    def keep(fig, path, **kw):
        out = save(fig, path, **kw)
        figures[Path(path).name] = (fig, out)
        return out
    monkeypatch.setattr(plot_page, "save", keep)
    return figures


UNIT = re.compile(r"\[[^\]]+\]")
COUNT = re.compile(r"^(SQP )?(simulations?|iteration|generation)\b")  # numbers of things: no unit


def _numeric(tick: str) -> bool:
    bare = re.sub(r"\\mathdefault|[${}]", "", tick).replace("−", "-").replace("×", "")
    return "^" in bare or re.fullmatch(r"[-+]?[0-9.,]+([eE][-+]?\d+)?", bare.strip()) is not None


def _draws(artist) -> bool:
    """Whether ``artist`` (a legend entry's) puts anything on the page."""
    import numpy as np
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    if isinstance(artist, Line2D):
        x, y = (np.asarray(v, dtype=float) for v in artist.get_data())
        return bool(np.isfinite(x).any() and np.isfinite(y).any()) and artist.get_visible()
    if isinstance(artist, Collection):
        paths = artist.get_paths()
        offsets = artist.get_offsets()
        return bool(len(offsets) if type(artist).__name__ == "PathCollection" else
                    any(len(p.vertices) for p in paths))
    return artist.get_window_extent().width > 0 or artist.get_window_extent().height > 0


def readable(fig, png: Path | None = None, name: str = "") -> None:
    """What a reader of a report needs, checked (not pixel for pixel): within A4 at 150 dpi, every
    numeric axis that carries data labelled with a unit, every legend entry drawing something."""
    from PIL import Image
    w, h = fig.get_size_inches()
    assert w <= 8.27 + 1e-9 and h <= 11.69 + 1e-9, f"{name}: {w:.2f} × {h:.2f} in is larger than A4"
    if png is not None:
        px = Image.open(png).size
        assert px[0] <= 8.27 * 150 + 1 and px[1] <= 11.69 * 150 + 1, f"{name}: {px} px beyond A4 at 150 dpi"
    fig.canvas.draw()
    artists: dict = {}
    for ax in fig.axes:
        for artist, label in zip(*ax.get_legend_handles_labels()):
            artists.setdefault(label, []).append(artist)
        if not ax.get_visible() or ax.name == "3d" or not (ax.lines or ax.collections or ax.patches or ax.images):
            continue
        for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel())):
            ticks = [t.get_text() for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
            if not axis.get_visible() or not ticks:
                continue  # no tick labels: it shares a labelled axis
            where = f"{name}: axes {ax.get_title()!r}"
            assert "1e-12" not in label, f"{where}: {label!r}"
            if all(_numeric(t) for t in ticks):
                assert UNIT.search(label) or COUNT.match(label), f"{where}: numeric axis labelled {label!r}, no unit"
            else:
                assert label.strip(), f"{where}: an axis of categories without a label"
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    for legend in legends:
        for text in legend.get_texts():
            t = text.get_text()
            assert t.strip(), f"{name}: an empty legend entry"
            assert any(_draws(a) for a in artists.get(t, [])), f"{name}: legend entry {t!r} draws nothing"
