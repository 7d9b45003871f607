"""What a result depends on, as checksums: the problem's physics and the files it was read from.

:func:`problem_digest` hashes what decides every simulation of a problem (the vehicle's bodies,
joints, laws and contacts, the scenario, the reference's targets, the objective, the variables
and their bounds), not where it came from (paths, notes, the drawing solids). A history row
carries the digest of that and of its own cells (:mod:`.checkpoint`), so that a row is replayed
only into the problem that wrote it. :func:`file_checksums` names each input file with its
SHA-256, so that a resume after an edit says which file changed.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from ..provenance import checksum, folder_files

IGNORED = {"source", "meta", "description", "shapes"}  # provenance and drawings, not physics


def _feed(h, obj: Any) -> None:
    """Feed ``obj`` into the hash ``h``, the same bytes for the same content in every process."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(type(obj).__name__.encode())
        for f in dataclasses.fields(obj):
            if f.name not in IGNORED and not f.name.startswith("_"):
                h.update(f.name.encode())
                _feed(h, getattr(obj, f.name))
    elif isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes() if a.dtype != object else repr(a.tolist()).encode())
    elif isinstance(obj, dict):
        h.update(b"{")
        for k in sorted(obj, key=repr):
            _feed(h, k)
            _feed(h, obj[k])
        h.update(b"}")
    elif isinstance(obj, (list, tuple)):
        h.update(b"[")
        for v in obj:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(obj, (set, frozenset)):
        _feed(h, sorted(obj, key=repr))
    elif obj is None or isinstance(obj, (bool, int, float, str, np.number, Path)):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif hasattr(obj, "__dict__"):  # a plain object (a criterion): its attributes
        h.update(type(obj).__name__.encode())
        _feed(h, {k: v for k, v in vars(obj).items() if k not in IGNORED and not k.startswith("_")})
    else:
        h.update(type(obj).__name__.encode())  # a function or the like: its kind only


def digest(obj: Any) -> str:
    """SHA-256 of ``obj``'s content (:func:`_feed`)."""
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()


def problem_digest(problem) -> str:
    """What decides every simulation of ``problem`` and its F, as SHA-256."""
    return digest([problem.vehicle, problem.scenario, problem.groups, problem.lower, problem.upper, problem.targets,
                   problem.weights, problem.constraints, problem.criterion, problem.splits, problem.design,
                   problem.variables])


def file_checksums(files: dict[str, object]) -> dict[str, dict[str, str]]:
    """Per input (``files``: {role: path}) {name: SHA-256} of its files: a file by its name, a folder's
    files by their names in it, wherever the folder lies now; what no run reads is left out (hidden
    files, caches, notes in Markdown, and beside a ``vehicle.toml`` the other TOML files: specs)."""
    out: dict[str, dict[str, str]] = {}
    for role, f in files.items():
        if not f:
            continue
        p = Path(str(f))
        if p.is_file():
            out[role] = {p.name: checksum(p) or ""}
        elif p.is_dir():
            out[role] = {str(q.relative_to(p)): checksum(q) or "" for q in _read_from(p)}
    return out


def _read_from(folder: Path) -> list[Path]:
    vehicle = (folder / "vehicle.toml").is_file()
    return [q for q in folder_files(folder) if q.suffix != ".md"
            and not (vehicle and q.suffix == ".toml" and q.name != "vehicle.toml")]


def changed(saved: dict, now: dict[str, dict[str, str]], files: dict[str, object]) -> list[str]:
    """The input files (as ``files`` names them now) whose checksum is not the one ``saved``, gone or new."""
    out = []
    for role in sorted(set(saved) | set(now)):
        old, new = saved.get(role, {}), now.get(role, {})
        base = Path(str(files.get(role) or role))
        for name in sorted(set(old) | set(new)):
            if old.get(name) != new.get(name):
                out.append(str(base / name if base.is_dir() else base))
    return out
