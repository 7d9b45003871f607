"""Running simulations for the optimiser: the worker task, executors, and the cached evaluator.

A task is ``run_point(problem, x)``: it builds the problem's
:class:`~hingebody.engine.CrashModel` once per worker process (and thread) and
returns the error measures of one run, or the failure. :class:`Evaluator`
submits a batch of points at once (the n + 1 points of a forward-difference
gradient run in parallel), appends every finished simulation to the history as
it arrives, and answers repeated points from the cache without recomputing.
"""

from __future__ import annotations

import os
import threading
import time
import warnings
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SimulationError, SimulationWarning
from .objective_l1 import OBJECTIVE_FACTOR, measures, objective, penalty_measures, residuals
from .optimisers.base import BudgetExhausted, Point, Traces, key
from .problem import Problem

_MODELS: dict[tuple[str, int], object] = {}  # (problem key, thread) -> CrashModel, per worker process
MODELS_KEPT = 32  # models a worker keeps per thread (a calibration alternates between its variants)


def _model(problem: Problem):
    key = (problem.key, threading.get_ident())
    model = _MODELS.get(key)
    if model is None:
        from ..engine import CrashModel
        mine = [k for k in _MODELS if k[1] == key[1]]
        for k in mine[:max(len(mine) - MODELS_KEPT + 1, 0)]:  # the oldest of this thread's models go
            del _MODELS[k]
        model = _MODELS[key] = CrashModel(problem.vehicle, problem.scenario)
    return model


def run_point(problem: Problem, x: tuple[float, ...], detail: str = "measures") -> dict:
    """One simulation at ``x``: ``{"status", "wall [s]", "measures"}``; with ``detail`` "residuals"
    the residual traces per accelerometer instead, "both" both, "result" the whole CrashResult."""
    start = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SimulationWarning)
            result = _model(problem).run(problem.run_scales(x))
    except SimulationError as e:
        return {"status": f"failed: {e}", "wall [s]": time.perf_counter() - start}
    status = "ok" + "".join(f"; warning: {w.message}" for w in caught if issubclass(w.category, SimulationWarning))
    out = {"status": status, "wall [s]": time.perf_counter() - start}
    if detail == "result":
        out["result"] = result
    if detail in ("residuals", "both"):  # float32: a checkpoint's 9 digits read back bit for bit
        out["residuals"] = {a: {q: v.astype(np.float32) for q, v in residuals(result, t).items()}
                            for a, t in problem.targets.items()}
    if detail in ("measures", "both"):
        out["measures"] = all_measures(problem, result)
    return out


def all_measures(problem: Problem, result) -> dict[str, float]:
    """Eq. 2.1's measures and the criterion's own (a seed 000 objective's)."""
    return measures(result, problem.targets) | problem.criterion.measures(result)


def all_penalties(problem: Problem) -> dict[str, float]:
    """What a failed run is charged, for every measure of :func:`all_measures`."""
    return penalty_measures(problem.targets) | problem.criterion.penalty()


class SerialExecutor(Executor):
    """Runs each task at once in this process (debugging, tests, one-core machines)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Run ``fn(*args, **kwargs)`` now; a done Future holding its result or the exception it raised."""
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # handed to the caller through the future
            f.set_exception(e)
        return f


@contextmanager
def executor_for(workers: int | None = None, scheduler: str | None = None, executor: Executor | None = None):
    """The executor to run on: a given one (left open), a Dask cluster at ``scheduler``, a serial
    one for ``workers == 1``, else a process pool with ``workers`` (default: one per core)."""
    if executor is not None:
        yield executor
        return
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--scheduler needs dask.distributed: pip install 'hingebody[dask]'",
                             key="--scheduler") from None
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, ValueError) as e:  # unreachable, or an address Dask cannot use
            raise InputError(f"cannot reach the Dask scheduler: {e}", key="--scheduler") from None
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    if n == 1:
        yield SerialExecutor()
        return
    with ProcessPoolExecutor(max_workers=n, initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
        yield pool


def _die_with_parent(parent: int) -> None:
    """A pool worker's start: it is killed when the run that started it dies (Linux), a SIGKILLed run too."""
    import ctypes
    import signal
    try:
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool ends its workers when its run ends normally
        return
    if os.getppid() != parent:  # the run died before the signal was armed
        os._exit(1)


@dataclass
class Evaluation:
    """One finished simulation as the history records it."""

    id: int
    x: tuple[float, ...]
    status: str
    wall: float
    measures: dict[str, float]
    replayed: bool = False
    residuals: dict | None = None  # this session's runs keep their residual traces (never written)

    @property
    def failed(self) -> bool:
        """Whether the simulation failed: its status does not start with ``"ok"``."""
        return not self.status.startswith("ok")


class Evaluator:
    """Points -> Evaluations through ``executor``, with the history as cache and checkpoint."""

    def __init__(self, problem: Problem, executor: Executor, history, max_fev: int, on_simulation=None) -> None:
        self.problem, self.executor, self.history, self.max_fev = problem, executor, history, max_fev
        self.cache: dict[tuple[float, ...], Evaluation] = dict(history.replay)
        self.used: set[tuple[float, ...]] = set()
        self.penalty = all_penalties(problem)
        self.on_simulation = on_simulation or (lambda ev: None)
        self.simulations = 0  # run in this session (not replayed)
        self.keep_traces = True  # runs return their residual traces (Eq. 3.1's trace model needs them)

    key = staticmethod(key)

    def __call__(self, points) -> list[Evaluation]:
        return self.finish(self.submit(points))

    def submit(self, points) -> tuple[list, dict]:
        """Start the points that are not cached (so several evaluators can share one batch)."""
        keys = [self.key(p) for p in points]
        new = [k for k in dict.fromkeys(keys) if k not in self.used]
        if len(self.used) + len(new) > self.max_fev:
            raise BudgetExhausted
        self.used.update(new)
        todo = [k for k in dict.fromkeys(keys) if k not in self.cache]
        detail = "both" if self.keep_traces and self.problem.criterion.traced else "measures"
        return keys, {self.executor.submit(run_point, self.problem, k, detail): k for k in todo}

    def finish(self, pending: tuple[list, dict]) -> list[Evaluation]:
        """Wait for a :meth:`submit`'s runs, recording each as it finishes."""
        keys, futures = pending
        try:
            for f in as_completed(futures):
                self._finished(futures[f], f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        return [self.cache[k] for k in keys]

    def _finished(self, k: tuple[float, ...], out: dict) -> None:
        ok = out["status"].startswith("ok")
        ev = Evaluation(self.history.next_id(), k, out["status"], out["wall [s]"],
                        out["measures"] if ok else dict(self.penalty), residuals=out.get("residuals"))
        self.history.append(ev)
        self.cache[k] = ev
        self.simulations += 1
        self.on_simulation(ev)

    def residual_traces(self, points) -> tuple[list[Evaluation], list[dict | None]]:
        """The evaluations of ``points`` and their residual traces: runs of this session answer
        from the cache; replayed ones are run again for their traces (None where a run failed)."""
        evs = self(points)
        for ev in evs:
            if ev.residuals is None and ev.replayed and not ev.failed:
                ev.residuals = self.history.traces(ev.id)
        redo = {i: self.executor.submit(run_point, self.problem, ev.x, "residuals")
                for i, ev in enumerate(evs) if ev.residuals is None and not ev.failed}
        for i, f in redo.items():
            evs[i].residuals = f.result().get("residuals")
        return evs, [ev.residuals for ev in evs]

    def detail(self, points, detail: str) -> list[dict]:
        """Runs that return traces (not cached, not in the history): residuals or results."""
        futures = [self.executor.submit(run_point, self.problem, self.key(p), detail) for p in points]
        return [f.result() for f in futures]


def raw_model(evaluator, n: int, what: str = "the raw model (all factors 1)") -> Evaluation:
    """The run at every factor 1 (every onset 0) through ``evaluator`` (one model's or an array's);
    SimulationError saying ``what`` fails, when it does."""
    raw = evaluator([np.ones(n)])[0]
    if raw.failed:
        raise SimulationError(f"{what} fails: {raw.status}")
    return raw


TRACE_KINDS = {"velocity error": ("velocity", "vel"), "displacement error": ("displacement", "disp")}
CONSTRAINT_SMOOTHING = 1e-3  # the constraints' |r| is rounded below this fraction of the reference's RMS


class ProblemFunction:
    """A problem through its evaluator as the optimisers' batch callable (:mod:`.optimisers.base`):
    F (Eq. 3.1 or the problem's criterion), the constrained measures, and — for Eq. 3.1 on one
    model — the weighted acceleration residuals and the constrained velocity (displacement)
    error traces."""

    def __init__(self, problem: Problem, constraints: list, evaluator) -> None:
        self.problem, self.constraints, self.evaluator = problem, constraints, evaluator
        self.traced = problem.criterion.traced and hasattr(evaluator, "residual_traces")
        if self.traced:
            w = problem.weights
            self.eps = np.concatenate([np.full(t.index.size, w[a] * t.smoothing) for a, t in problem.targets.items()])
            self.value_eps = {}
            for c in constraints:
                if c.kind in TRACE_KINDS:
                    q, attr = TRACE_KINDS[c.kind]
                    ref = getattr(problem.targets[c.accelerometer], attr)
                    eps = CONSTRAINT_SMOOTHING * float(np.sqrt(np.mean(np.square(ref)))) + 1e-300
                    self.value_eps[c.name] = (c.accelerometer, q, np.full(ref.size, eps))

    def __call__(self, points, traces: bool = False) -> list[Point]:
        if traces and self.traced:
            evs, tr = self.evaluator.residual_traces(points)
        else:
            evs = self.evaluator(points)
            tr = [None] * len(evs)
        return [self.point(ev, t) for ev, t in zip(evs, tr)]

    def point(self, ev: Evaluation, traces: dict | None = None) -> Point:
        """``ev`` as the optimisers' Point: F, the constrained measures, the smoothed F and the status;
        with the run's residual ``traces`` (Eq. 3.1 on one model) also the weighted residuals of its trace model."""
        m = ev.measures
        p = Point(np.array(ev.x), objective(self.problem, m), {c.name: m[c.name] for c in self.constraints},
                  objective(self.problem, m, smooth=True), ev.status)
        if traces is not None:
            w = self.problem.weights
            r = np.concatenate([w[a] * np.asarray(traces[a]["acceleration"], dtype=float)
                                for a in self.problem.targets])
            p.traces = Traces(r, self.eps, OBJECTIVE_FACTOR, {
                name: (np.asarray(traces[a][q], dtype=float), eps) for name, (a, q, eps) in self.value_eps.items()})
        return p
