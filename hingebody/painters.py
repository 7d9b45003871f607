"""A run's pictures, drawn by two forked processes beside each other.

``Painters(vehicle)`` forks them early, before the crash is run, so that they load matplotlib
while the crash is solved; ``draw(result, folder)`` hands them the result (through a pipe) and
waits. Where forking is not safe or not possible (not Linux, one core, a daemonic pool worker,
another thread running) or a painter fails, the pictures are drawn in this process instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from .result import CrashResult
from .vehicle import Vehicle


def _hinge_sheets(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import charts
    charts.hinge_paths(result, vehicle, folder / "hinges.png")


def _the_rest(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import charts, drawings
    charts.pulses(result, folder / "pulses.png")
    charts.energies(result, folder / "energy.png")
    drawings.load_paths(result, folder / "load_paths.png")
    if frames_ms:
        drawings.deformation_sequence(result, vehicle, frames_ms, folder / "sequence.png")
    if gif:
        drawings.animation(result, vehicle, folder / "animation.gif")


PARTS: tuple[Callable, ...] = (_hinge_sheets, _the_rest)  # about equal shares of the drawing
TIMEOUT = 300.0  # [s] a painter that takes longer is killed and its part drawn here


class Painters:
    """The pictures of one run: ``draw(result, folder)`` once, then ``close()`` (or use ``with``)."""

    def __init__(self, vehicle: Vehicle, frames_ms: list[float] | None = None, gif: bool = False):
        self.vehicle, self.frames_ms, self.gif = vehicle, frames_ms, gif
        self._jobs = _fork_all(vehicle, frames_ms, gif)

    def draw(self, result: CrashResult, folder: Path) -> None:
        """Every picture of ``result`` into ``folder``; a painter's error is raised from this process."""
        jobs, self._jobs = self._jobs, []
        sent = []
        for proc, conn in jobs:
            try:
                conn.send((result, str(folder)))
                sent.append(True)
            except OSError:  # it died before it was given its part
                sent.append(False)
        done = [ok and _joined(proc) for ok, (proc, _) in zip(sent, jobs)] if jobs else [False] * len(PARTS)
        for conn in (c for _, c in jobs):
            conn.close()
        for part, ok in zip(PARTS, done):
            if not ok:
                part(result, self.vehicle, folder, self.frames_ms, self.gif)

    def close(self) -> None:
        """End painters that were never given a run."""
        for proc, conn in self._jobs:
            conn.close()  # the painter's recv() ends, and so does the painter
            _joined(proc, timeout=5.0)
        self._jobs = []

    def __enter__(self) -> Painters:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _fork_all(vehicle: Vehicle, frames_ms, gif: bool) -> list:
    """A painter process per part, with its pipe end, or none at all. The painters share this process's
    memory as it was at the fork (the vehicle is not pickled); only the result goes through the pipe."""
    import multiprocessing
    import os
    import sys
    import threading
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if cores < 2 or not sys.platform.startswith("linux"):  # fork is safe with these libraries on Linux only
        return []
    if any(t is not threading.current_thread() and type(t).__name__ != "TMonitor" for t in threading.enumerate()):
        return []  # another thread may hold a lock (the import lock, say) that the child would inherit locked
    if multiprocessing.current_process().daemon:  # a pool worker: it may not have children
        return []
    ctx = multiprocessing.get_context("fork")
    jobs: list[tuple] = []
    for part in PARTS:
        ours, theirs = ctx.Pipe()
        parent_ends = [ours] + [c for _, c in jobs]  # closed in the child: else its recv() never sees EOF
        proc = ctx.Process(target=_paint, args=(theirs, parent_ends, part, vehicle, frames_ms, gif), daemon=True)
        try:
            proc.start()
        except OSError:  # no process to spare: draw here
            for p, c in jobs:
                c.close()
                _joined(p, timeout=5.0)
            return []
        theirs.close()
        jobs.append((proc, ours))
    return jobs


def _paint(conn, parent_ends: list, part: Callable, vehicle: Vehicle, frames_ms, gif: bool) -> None:
    """A painter: load matplotlib, wait for a run, draw its part; die with the parent (Linux)."""
    import ctypes
    import signal
    for end in parent_ends:
        end.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes the pipe
    try:
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    from . import charts, drawings  # noqa: F401  (loaded while the crash runs)
    try:
        result, folder = conn.recv()
    except EOFError:  # closed unused
        return
    part(result, vehicle, Path(folder), frames_ms, gif)


def _joined(proc, timeout: float = TIMEOUT) -> bool:
    proc.join(timeout)
    if proc.is_alive():  # stuck: draw here instead
        proc.kill()
        proc.join()
    return proc.exitcode == 0
