"""Checkpoints as plain CSV/JSON: every finished simulation and iteration is on disk as it happens.

``history.csv`` holds one row per finished simulation: id, x per variable in the user's units
(17 significant digits, so the float reads back bit for bit), f (Eq. 3.1), every
measure (the constrained quantities among them), wall seconds, status, the SHA-256 of its
traces file and a check: the SHA-256 of the problem it was made for (:func:`.fingerprint.problem_digest`)
and of the row's own cells. A resume replays only rows whose check is the problem's, and traces
whose checksum is the row's: a history copied from another problem, a row edited, a traces file
replaced, are refused, never replayed.
``traces/<id>.csv.gz`` holds its residual traces (model − reference per accelerometer
and quantity, one row each, float32 written with 9 digits, so they read back bit for
bit), written before its history row. ``--resume`` reads both back and answers those
points without simulating: the optimiser is deterministic, so it retraces the
interrupted path and goes on. Nothing is unpickled, so a folder from someone else runs no code.
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .evaluate import Evaluation, all_penalties
from .fingerprint import changed, file_checksums, problem_digest
from .objective_l1 import objective
from .problem import Problem
from .variables import inner, outer


def _num(v: float) -> str:
    return repr(float(v))


def _write_line(fh, cells: list) -> None:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    fh.write(buf.getvalue())
    fh.flush()
    os.fsync(fh.fileno())


class History:
    """``DIR/history.csv``: appended (flush + fsync) as simulations finish; read back on resume."""

    def __init__(self, path: Path, problem: Problem, resume: bool) -> None:
        self.path, self.problem = Path(path), problem
        self.names = list(all_penalties(problem))
        self.header = ["id", *(f"x:{g}" for g in problem.groups), "f", *self.names, "wall [s]", "status",
                       "traces sha256", "check"]
        self.digest = problem_digest(problem)
        self.replay: dict[tuple[float, ...], Evaluation] = {}
        self.trace_sums: dict[int, str] = {}
        self._next = 0
        self.traces_dir = self.path.with_name("traces")
        self.traces_dir.mkdir(exist_ok=True)
        if resume and self.path.is_file() and self._load():
            self.fh = open(self.path, "a", newline="")
        else:
            self.fh = open(self.path, "w", newline="")
            _write_line(self.fh, self.header)

    def _load(self) -> bool:
        """Read the history back for replay; False when it holds nothing yet."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except UnicodeDecodeError as e:
            raise InputError(f"damaged history: byte {e.start} is not UTF-8 text; allowed: the history.csv a run "
                             "wrote, else start afresh in a new --out folder", file=str(self.path)) from None
        if not text.endswith("\n"):  # a row cut by a kill: drop it, it is simulated again
            text = text[: text.rfind("\n") + 1]
            self.path.write_text(text)
        try:
            rows = list(csv.reader(io.StringIO(text)))
        except csv.Error as e:
            raise InputError(f"not a history: {e}", file=str(self.path)) from None
        if not rows:  # killed before its header was written: nothing to replay
            return False
        if rows[0] != self.header:
            why = ("written by an earlier hingebody, without the rows' checks; start afresh in a new --out folder"
                   if "check" not in rows[0] else "the history belongs to another problem (its columns differ); "
                   "resume with the same groups and accelerometers or use a new --out folder")
            raise InputError(why, file=str(self.path))
        n = len(self.problem.groups)
        for i, row in enumerate(rows[1:], start=2):
            if len(row) != len(self.header) or self._check(row[:-1]) != row[-1]:
                raise InputError("this row was not written for this problem: the history is damaged (a row edited), "
                                 "copied from another identification, or its vehicle, reference or settings changed "
                                 "since; start afresh in a new --out folder", file=str(self.path), row=i)
            try:
                x = tuple(float(u) for u in inner(self.problem.variables, [float(v) for v in row[1:1 + n]]))
                m = {k: float(v) for k, v in zip(self.names, row[2 + n:2 + n + len(self.names)])}
                ev = Evaluation(int(row[0]), x, row[-3], float(row[-4]), m, replayed=True)
            except (ValueError, IndexError):
                raise InputError("not a history row", file=str(self.path), row=i) from None
            if ev.id in self.trace_sums or x in self.replay:
                what = f"simulation {ev.id}" if ev.id in self.trace_sums else "the same x"
                raise InputError(f"a second row of {what}: the history was edited; start afresh in a new --out "
                                 "folder", file=str(self.path), row=i)
            self.replay[x] = ev
            self.trace_sums[ev.id] = row[-2]
            self._next = max(self._next, ev.id + 1)
        return True

    def _check(self, cells: list[str]) -> str:
        """A row's check: the SHA-256 of the problem's digest and the row's cells."""
        return hashlib.sha256("\x1f".join([self.digest, *cells]).encode()).hexdigest()[:32]

    def _trace_path(self, id: int) -> Path:
        return self.traces_dir / f"{id}.csv.gz"

    def traces(self, id: int) -> dict | None:
        """A replayed simulation's residual traces, or None when they were not written; traces that
        are not the ones its history row names are refused."""
        path = self._trace_path(id)
        try:
            data = path.read_bytes()
        except OSError:
            return None
        if self.trace_sums.get(id) and hashlib.sha256(data).hexdigest()[:32] != self.trace_sums[id]:
            raise InputError(f"not the traces that history.csv names for simulation {id} (their SHA-256 differs): "
                             "edited, or copied from another run; start afresh in a new --out folder", file=str(path))
        try:
            out: dict = {}
            for row in csv.reader(io.StringIO(gzip.decompress(data).decode())):
                out.setdefault(row[0], {})[row[1]] = np.array(row[2:], dtype=np.float32)
        except (OSError, EOFError, ValueError, IndexError, UnicodeDecodeError):
            return None
        missing = [a for a in self.problem.targets if a not in out]
        return None if missing else out

    def _write_traces(self, ev: Evaluation, residuals: dict) -> str:
        """The traces file of ``ev``; returns its SHA-256 (32 hex digits), which the history row carries."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        for a, qs in residuals.items():
            for q, v in qs.items():
                w.writerow([a, q, *(format(u, ".9g") for u in v.tolist())])
        data = gzip.compress(buf.getvalue().encode(), compresslevel=3, mtime=0)
        tmp = self.traces_dir / f".{ev.id}.tmp"
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, self._trace_path(ev.id))
        return hashlib.sha256(data).hexdigest()[:32]

    def next_id(self) -> int:
        """A new simulation id, one past the last (on resume: past the highest in the history)."""
        self._next += 1
        return self._next - 1

    def append(self, ev: Evaluation) -> None:
        """Write ``ev``'s residual traces (when it has them), then its row with its check, flushed to disk."""
        traces = self._write_traces(ev, ev.residuals) if ev.residuals is not None else ""
        cells = [str(ev.id), *(_num(v) for v in outer(self.problem.variables, ev.x)),
                 _num(objective(self.problem, ev.measures)), *(_num(ev.measures[k]) for k in self.names),
                 f"{ev.wall:.3f}", ev.status, traces]
        _write_line(self.fh, [*cells, self._check(cells)])

    def close(self) -> None:
        """Close ``history.csv``."""
        self.fh.close()


class Iterations:
    """``DIR/iterations.csv`` (seed 001 Table 3): start, iteration, x, f, max violation, simulations,
    elapsed time, trust radius and what the iteration did."""

    def __init__(self, path: Path, groups: list[str], convert=None) -> None:
        self.convert = convert or (lambda x: x)  # the optimiser's x to the user's units
        self.fh = open(path, "w", newline="")
        _write_line(self.fh, ["start", "iteration", *(f"x:{g}" for g in groups), "f", "max violation",
                              "simulations", "elapsed [s]", "trust radius", "status"])

    def append(self, start: str, row: dict) -> None:
        """Write one iteration of start ``start``: ``row`` holds iteration, x (the optimiser's, written in the
        user's units), f, max violation, simulations, elapsed [s] and, optionally, trust radius and status."""
        _write_line(self.fh, [start, row["iteration"], *(_num(v) for v in self.convert(row["x"])), _num(row["f"]),
                              _num(row["max violation"]), row["simulations"], f"{row['elapsed [s]']:.2f}",
                              f"{row['trust radius']:.4g}" if "trust radius" in row else "", row.get("status", "")])

    def close(self) -> None:
        """Close ``iterations.csv``."""
        self.fh.close()


def check_problem(path: Path, description: dict, resume: bool, files: dict[str, object] | None = None) -> None:
    """Write ``DIR/problem.json`` with the SHA-256 of every input file (``files``: {role: path}); on
    resume, refuse a folder whose input files changed since (naming the first) or that holds
    another problem."""
    sums = file_checksums(files or {})
    text = json.dumps(description | {"input files": sums}, indent=2, sort_keys=True, default=str) + "\n"
    if resume and path.is_file():
        try:
            saved = json.loads(path.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as e:
            raise InputError(f"not a problem description ({e}); use a new --out folder", file=str(path)) from None
        if not isinstance(saved, dict) or "input files" not in saved:
            raise InputError("written by an earlier hingebody, without the checksums of its input files; "
                             "start afresh in a new --out folder", file=str(path))
        edited = changed(saved["input files"], sums, files or {})
        if edited:
            raise InputError(f"{edited[0]} changed since the run in this folder began (its SHA-256 differs"
                             f"{f', and {len(edited) - 1} other file(s)' if len(edited) > 1 else ''}): its results "
                             "are of the files as they were; resume with those files or use a new --out folder",
                             file=str(path))
        if saved != json.loads(text):
            raise InputError("the folder holds another identification problem (problem.json differs); "
                             "resume with the same spec or use a new --out folder", file=str(path))
        return
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(text)
    tmp.replace(path)


class NoHistory:
    """History stand-in when no output folder is given."""

    def __init__(self) -> None:
        self._next = 0
        self.replay: dict = {}

    def traces(self, id: int) -> None:
        """None: nothing is replayed."""
        return None

    def next_id(self) -> int:
        """A new simulation id: 0, 1, 2, ..."""
        self._next += 1
        return self._next - 1

    def append(self, ev) -> None:
        """Nothing: the simulation is not recorded."""
        pass

    def close(self) -> None:
        """Nothing to close."""
        pass
