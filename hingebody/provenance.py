"""What made a result, for a later reader: versions, the engine, the command line, the date, the
host's CPU count, and the files it read with their SHA-256 (a folder's: of its files' names and
bytes, in order). :func:`provenance` is what ``summary.json``, ``result.json`` and calibration's
results carry under ``"provenance"``."""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import sys
from collections.abc import Mapping
from datetime import datetime, timezone
from importlib.metadata import PackageNotFoundError, version
from contextvars import ContextVar
from pathlib import Path

ENGINE_VARIABLE = "HINGEBODY_ENGINE"  # the environment's choice of engine where none is given (engine.py reads it)
COMMAND: ContextVar[list[str] | None] = ContextVar("command", default=None)  # the CLI's argv, set by cli.main


def checksum(path: str | Path) -> str | None:
    """SHA-256 of a file, or of a folder's files (their relative names and bytes, sorted, hidden
    ones and caches left out); None where there is nothing to read."""
    p = Path(path)
    if p.is_file():
        files, base = [p], p.parent
    elif p.is_dir():
        files, base = folder_files(p), p
    else:
        return None
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(base)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def folder_files(folder: Path) -> list[Path]:
    """The files of ``folder`` and below, sorted, hidden ones and caches left out."""
    return sorted(f for f in folder.rglob("*") if f.is_file()
                  and not any(part.startswith(".") or part == "__pycache__" for part in f.relative_to(folder).parts))


def package_version(package: str) -> str | None:
    """The installed version of ``package``; None when it is not installed (a source tree)."""
    try:
        return version(package)
    except PackageNotFoundError:
        return None


def vehicle_files(vehicle) -> str | None:
    """What a vehicle was read from: its folder (a ``vehicle.toml`` with its tables), or its TOML file."""
    src = Path(vehicle.source) if vehicle.source else None
    return None if src is None else str(src.parent if src.name == "vehicle.toml" else src)


def provenance(files: Mapping[str, object] | None = None, engine: str | None = None) -> dict:
    """``{"hingebody", "exudyn", "python", "engine", "command", "date", "host CPUs", "files"}``;
    ``files``: {role: path} of what the result was made from (vehicle, reference, spec); ``engine``
    the one that ran, else the one asked for (``HINGEBODY_ENGINE``, default tree)."""
    from . import __version__
    argv = COMMAND.get() or ([Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv and sys.argv[0] else [])
    return {
        "hingebody": package_version("hingebody") or __version__, "exudyn": package_version("exudyn"),
        "python": platform.python_version(),
        "engine": engine or f"{os.environ.get(ENGINE_VARIABLE) or 'tree'} (asked for)",
        "command": shlex.join(argv) if argv else None,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "host CPUs": os.cpu_count(),
        "files": {role: {"path": str(Path(str(f)).resolve()), "sha256": checksum(str(f))}
                  for role, f in (files or {}).items() if f},
    }
