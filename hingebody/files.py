"""Result folders written all or nothing.

A writer fills a fresh hidden sibling folder and swaps it into place when every
file is complete. On Linux the swap is one atomic ``renameat2(RENAME_EXCHANGE)``;
elsewhere it is two renames. After a crash or a SIGKILL the result folder is
therefore either the complete old run or the complete new one, and a later
write to the same folder removes the hidden folders a killed writer left::

    check_out(out, marker="summary.json")          # before the long computation
    with atomic_folder(out, marker="summary.json") as tmp:
        (tmp / "summary.json").write_text(...)     # every file goes into tmp
    # here out holds the new files, and only those

``marker`` is a file every result of this kind holds: an existing non-empty
folder without it is not ours and is never replaced.

A long run that checkpoints as it goes (``identify``, ``calibrate``) uses
:func:`work_folder`: it works in ``out`` itself when that is new, else in a hidden
sibling that replaces ``out`` when the run ends, so a kill leaves the earlier result
whole; ``--resume`` continues in the sibling a killed run left.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import sys
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import InputError

_TAG = ".hingebody-"  # hidden siblings: .<name>.hingebody-<new|old>-<pid>-<random>


def leaves_folder(name: str) -> bool:
    """Whether ``name``, as a file or folder name, would not stay a name in its folder: a path
    separator, a control character, or ``.`` / ``..``."""
    return any(c in "/\\" or ord(c) < 32 or ord(c) == 127 for c in name) or name.strip() in (".", "..")


def _hidden(out: Path, kind: str) -> Path:
    return out.with_name(f".{out.name}{_TAG}{kind}-{os.getpid()}-{uuid.uuid4().hex[:8]}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_leftovers(out: str | Path, keep: Path | None = None) -> list[Path]:
    """Remove the hidden folders that killed writers of ``out`` left beside it (but ``keep``); returns them."""
    out = Path(out)
    removed: list[Path] = []
    if not out.parent.is_dir():
        return removed
    prefix = f".{out.name}{_TAG}"
    dead = []
    for p in out.parent.iterdir():
        if not p.name.startswith(prefix) or p == keep:
            continue
        try:
            kind, number = p.name[len(prefix):].split("-")[:2]
            pid = int(number)
        except ValueError:
            continue
        if pid == os.getpid() or not _alive(pid):
            dead.append((kind, p))
    if not out.exists():  # killed between the two renames of the fallback swap: the old run goes back
        old = [p for kind, p in dead if kind == "old"]
        if old:
            os.rename(old[0], out)
            dead = [(k, p) for k, p in dead if p != old[0]]
    for _, p in dead:
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed


def _dead_writers(out: Path, kind: str) -> list[Path]:
    """Hidden ``kind`` siblings of ``out`` whose writer is no longer running, newest first."""
    prefix = f".{out.name}{_TAG}{kind}-"
    found = []
    for p in out.parent.iterdir() if out.parent.is_dir() else ():
        pid = p.name[len(prefix):].split("-")[0] if p.name.startswith(prefix) else ""
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            found.append(p)
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def check_out(out: str | Path | None, *, marker: str, key: str = "--out") -> Path:
    """Validate a result folder before the work that fills it: InputError naming ``key`` if ``out`` is
    empty, a file, below a file, not writable, or a non-empty folder that is not a result (no ``marker``)."""
    if out is None or str(out).strip() == "":
        raise InputError("empty folder name; allowed: a path to a new or an earlier result folder", key=key)
    out = Path(out)
    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:
        raise InputError(f"{out} is the folder the command runs in{' or holds it' if out.resolve() != here else ''}; "
                         "a result folder is replaced as a whole, so give a folder of its own, e.g. "
                         f"{key} out/run", key=key)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder; allowed: a new folder or an earlier result folder",
                         key=key)
    if out.is_dir() and any(out.iterdir()) and not (out / marker).exists():
        raise InputError(f"{out} is a folder with other content (no {marker}); hingebody replaces a result "
                         "folder as a whole, so give a new or an empty folder, or an earlier result folder",
                         key=key)
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{parent} is a file, so {out} cannot be created below it", key=key)
    probe = parent / f".{out.name}{_TAG}probe-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:  # os.access would not do: it says yes to root on a read-only or virtual file system
        probe.mkdir()
        probe.rmdir()
    except OSError as e:
        raise InputError(f"cannot create a folder in {parent}: {e.strerror}", key=key) from None
    return out


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):  # EINVAL, ENOSYS, EOPNOTSUPP: the file system cannot exchange
        return False
    raise OSError(err, os.strerror(err), str(b))


def commit(tmp: Path, out: Path) -> None:
    """Put the complete folder ``tmp`` in the place of ``out`` (created or replaced). This guards against
    a killed or failing process, not against a power cut (no fsync: it would cost more than the writing)."""
    if not out.exists():
        os.rename(tmp, out)
    elif _exchange(tmp, out):
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old run
    else:
        old = _hidden(out, "old")
        os.rename(out, old)
        os.rename(tmp, out)
        shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_folder(out: str | Path, *, marker: str, key: str = "--out") -> Iterator[Path]:
    """Yield an empty hidden folder beside ``out``; on a normal exit it replaces ``out`` as a whole,
    on an exception it is removed and ``out`` is left as it was. Leftovers of killed writers go first."""
    out = check_out(out, marker=marker, key=key)
    if out.is_symlink():  # replace the folder it points to; the link stays
        out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(out)
    tmp = _hidden(out, "new")
    tmp.mkdir()
    try:
        yield tmp
        if not (tmp / marker).is_file():
            raise RuntimeError(f"a result folder must hold {marker}")
        commit(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def work_folder(out: str | Path, *, marker: str, resume: bool, key: str = "--out") -> Iterator[Path]:
    """The folder a checkpointing run works in: ``out`` itself when it is new or empty (or on
    ``resume``), else a hidden sibling that replaces ``out`` as a whole when the run ends. On an
    exception or a kill the sibling stays, and ``resume`` continues in the newest one a dead run
    left (a new run without ``resume`` removes them)."""
    out = check_out(out, marker=marker, key=key)
    if out.is_symlink():
        out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    left = [p for p in _dead_writers(out, "new") if (p / marker).exists()] if resume else []
    clean_leftovers(out, keep=left[0] if left else None)
    work = None
    if left:
        work = _hidden(out, "new")
        os.rename(left[0], work)  # ours now: others' clean_leftovers leave a live writer's folder alone
    if work is None and (resume or not out.is_dir() or not any(out.iterdir())):
        out.mkdir(exist_ok=True)
        yield out
        return
    if work is None:
        work = _hidden(out, "new")
        work.mkdir()
    yield work
    commit(work, out)


def json_ready(obj):
    """``obj`` for ``json.dumps``: numpy scalars and arrays as Python numbers and lists, tuples as
    lists, keys as strings, NaN and inf as None (JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    return obj
