"""A run's pictures, drawn by two forked processes beside each other.

``Painters(vehicle)`` forks them early, before the crash is run, so that they load matplotlib
while the crash is solved; ``draw(result, folder)`` hands them the result (through a pipe) and
waits. Each painter shares the pictures out as the others do (:func:`split`, from the result:
the hinge sheets draw the hinges that did work) and draws its part. Where forking is not safe
or not possible (not Linux, one core, a daemonic pool worker, another thread running) or a
painter fails, the pictures are drawn in this process instead. :func:`draw_beside` shares any list of
pictures (an identification's report) with one forked process by the same rules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from .result import CrashResult
from .vehicle import Vehicle


def _hinge_sheet(k: int) -> Callable:
    """Hinge sheet ``k``."""
    def draw(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
        from . import plot_traces
        plot_traces.hinge_paths(result, vehicle, folder / "hinges.png", per_sheet=SHEET_PANELS, sheets=[k])
    return draw


def _pulses(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import plot_traces
    plot_traces.pulses(result, folder / "pulses.png")


def _energies(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import plot_traces
    plot_traces.energies(result, folder / "energy.png")


def _barrier_force(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import plot_traces
    from .readers.runfolder import traces_from_result
    from .result import BARRIER_CHANNELS
    plot_traces.barrier_force({result.vehicle: traces_from_result(result, list(BARRIER_CHANNELS))},
                         folder / "barrier_force.png", title=f"{result.vehicle} — {result.scenario['name']}, "
                         f"{result.scenario['speed [m/s]'] * 3.6:.1f} km/h: barrier force")


def _load_paths(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import plot_scenes
    plot_scenes.load_paths(result, folder / "load_paths.png")


def _sequence(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import plot_scenes
    plot_scenes.deformation_sequence(result, vehicle, frames_ms, folder / "sequence.png")


def _animation(result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms, gif: bool) -> None:
    from . import plot_scenes
    plot_scenes.animation(result, vehicle, folder / "animation.gif")


SHEET_PANELS = 12  # hinge panels per sheet, 3 × 4 on an A4 page (matplotlib is not imported here)
# drawing time [s] of each picture on 2 GHz-class cores (GCM: a hinge sheet 0.2 s and 0.05 s a
# panel, the sequence 0.2 s a frame; scripts/bench_out.py), only to share the pictures out evenly
SHEET, PANEL, FRAME = 0.2, 0.05, 0.2
COST: dict[Callable, float] = {_pulses: 0.43, _energies: 0.43, _barrier_force: 0.29, _load_paths: 0.46,
                               _animation: 10.0}
PARTS = 2  # painters


def split(result: CrashResult, frames_ms, gif: bool, parts: int = PARTS) -> list[list[Callable]]:
    """Every picture of a run, shared out into ``parts`` lists of about equal drawing time (the
    longest first, each to the least loaded part); a hinge sheet is a picture of its own."""
    from .plot_traces import hinge_panels  # (in a painter, or where the pictures are drawn anyway)
    panels = len(hinge_panels(result))
    n = max(1, -(-panels // SHEET_PANELS))
    jobs = [(_hinge_sheet(k), SHEET + PANEL * min(SHEET_PANELS, panels - k * SHEET_PANELS)) for k in range(n)]
    jobs += [(f, COST[f]) for f in (_pulses, _energies, _barrier_force, _load_paths)]
    if frames_ms:
        jobs.append((_sequence, FRAME * (1 + len(frames_ms))))
    if gif:
        jobs.append((_animation, COST[_animation]))
    out: list[list[Callable]] = [[] for _ in range(parts)]
    load = [0.0] * parts
    for job, cost in sorted(jobs, key=lambda jc: -jc[1]):
        i = load.index(min(load))
        out[i].append(job)
        load[i] += cost
    return out


def _draw_part(part: list[Callable], result: CrashResult, vehicle: Vehicle, folder: Path, frames_ms,
               gif: bool) -> None:
    for job in part:
        job(result, vehicle, folder, frames_ms, gif)


TIMEOUT = 300.0  # [s] a painter that takes longer is killed and its part drawn here


class Painters:
    """The pictures of one run: ``draw(result, folder)`` (or ``start`` it, do other work, then
    ``finish``) once, then ``close()`` (or use ``with``)."""

    def __init__(self, vehicle: Vehicle, frames_ms: list[float] | None = None, gif: bool = False):
        self.vehicle, self.frames_ms, self.gif = vehicle, frames_ms, gif
        self._jobs = _fork_all(vehicle, frames_ms, gif)
        self._started: tuple | None = None

    def draw(self, result: CrashResult, folder: Path) -> None:
        """Every picture of ``result`` into ``folder``; a painter's error is raised from this process."""
        self.start(result, folder)
        self.finish()

    def start(self, result: CrashResult, folder: Path) -> None:
        """Hand the painters ``result`` and return; :meth:`finish` waits for their pictures."""
        jobs, self._jobs = self._jobs, []
        sent = []
        for proc, conn in jobs:
            try:
                conn.send((result, str(folder)))
                sent.append(True)
            except OSError:  # it died before it was given its part
                sent.append(False)
        self._started = (jobs, sent, result, folder)

    def finish(self) -> None:
        """Wait for the pictures :meth:`start` asked for; draw here what a painter did not."""
        if self._started is None:
            return
        (jobs, sent, result, folder), self._started = self._started, None
        done = [ok and _joined(proc) for ok, (proc, _) in zip(sent, jobs)] if jobs else [False] * PARTS
        for conn in (c for _, c in jobs):
            conn.close()
        if not all(done):
            for part, ok in zip(split(result, self.frames_ms, self.gif), done):
                if not ok:
                    _draw_part(part, result, self.vehicle, folder, self.frames_ms, self.gif)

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
    """A painter process per part (:data:`PARTS`), with its pipe end, or none at all. The painters share this process's
    memory as it was at the fork (the vehicle is not pickled); only the result goes through the pipe."""
    import multiprocessing
    if not can_fork():
        return []
    ctx = multiprocessing.get_context("fork")
    jobs: list[tuple] = []
    for index in range(PARTS):
        ours, theirs = ctx.Pipe()
        parent_ends = [ours] + [c for _, c in jobs]  # closed in the child: else its recv() never sees EOF
        proc = ctx.Process(target=_paint, args=(theirs, parent_ends, index, vehicle, frames_ms, gif), daemon=True)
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


def can_fork() -> bool:
    """Whether a drawing process may be forked from this one: Linux (fork is safe with these libraries
    there only), two cores or more, no other thread (it may hold a lock, the import lock say, that the
    child would inherit locked; tqdm's monitor excepted), not a daemonic pool worker (it may not have
    children)."""
    import multiprocessing
    import os
    import sys
    import threading
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if cores < 2 or not sys.platform.startswith("linux"):
        return False
    if any(t is not threading.current_thread() and type(t).__name__ != "TMonitor" for t in threading.enumerate()):
        return False
    return not multiprocessing.current_process().daemon


def draw_beside(jobs: list[Callable[[], object]]) -> None:
    """Run ``jobs`` (each draws and saves a picture): every second one in a process forked beside this
    one where :func:`can_fork`, the others here; the forked part is drawn here again when its process
    fails or hangs."""
    import multiprocessing
    theirs, ours = jobs[1::2], jobs[::2]
    proc = None
    if theirs and can_fork():
        proc = multiprocessing.get_context("fork").Process(target=_draw_jobs, args=(theirs,), daemon=True)
        try:
            proc.start()
        except OSError:  # no process to spare
            proc = None
    for job in ours if proc is not None else jobs:
        job()
    if proc is not None and not _joined(proc):
        for job in theirs:
            job()


def _draw_jobs(jobs: list[Callable[[], object]]) -> None:
    """A forked drawer's work: die with the parent (Linux), leave Ctrl-C to it, run ``jobs``."""
    _child_of_this_process()
    for job in jobs:
        job()


def _child_of_this_process() -> None:
    """In a forked process: Ctrl-C is the parent's to handle, and the parent's death is this one's."""
    import ctypes
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _paint(conn, parent_ends: list, index: int, vehicle: Vehicle, frames_ms, gif: bool) -> None:
    """A painter: load matplotlib, wait for a run, draw part ``index``; die with the parent (Linux)."""
    for end in parent_ends:
        end.close()
    _child_of_this_process()  # Ctrl-C closes the pipe in the parent
    from . import plot_traces, plot_scenes  # noqa: F401  (loaded while the crash runs)
    try:
        result, folder = conn.recv()
    except EOFError:  # closed unused
        return
    _draw_part(split(result, frames_ms, gif)[index], result, vehicle, Path(folder), frames_ms, gif)


def _joined(proc, timeout: float = TIMEOUT) -> bool:
    proc.join(timeout)
    if proc.is_alive():  # stuck: draw here instead
        proc.kill()
        proc.join()
    return proc.exitcode == 0
