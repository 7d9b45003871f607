"""Write a vehicle folder: a source vehicle's files copied, its ``vehicle.toml`` (tomlkit: comments
and layout kept) and hinge tables rewritten, checked by reading it back before it replaces anything.

:func:`hingebody.derive.derive` (a car brought to a test) and :func:`hingebody.baked.bake` (an
identified car) write through :func:`write_vehicle_folder`.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

from .files import atomic_folder
from .vehicle_reader import load_vehicle

Editor = Callable[[Path], None]  # writes its own files into the new folder (tables, curves)


def write_vehicle_folder(source: str | Path, doc, out: str | Path, edit: Editor | None = None,
                         written: tuple[str, ...] = ()) -> Path:
    """Write ``doc`` (the source's TOML as tomlkit parsed it, edited) as ``out/vehicle.toml`` beside a
    copy of the files it names (tables, curve files, meshes), then ``edit(folder)``; the new car is
    read back before it replaces ``out``. A file outside the source's folder, and a second car named
    by path, are named by their absolute path instead; ``written``: the names that ``edit`` writes.
    Returns the folder."""
    import tomlkit
    src = Path(source)
    files = _referenced(doc, src.parent, written)
    with atomic_folder(out, marker="vehicle.toml") as tmp:
        for rel in files:
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src.parent / rel, tmp / rel)
        (tmp / "vehicle.toml").write_text(tomlkit.dumps(doc), encoding="utf-8")
        if edit is not None:
            edit(tmp)
        load_vehicle(tmp)  # what is written reads back, before it replaces anything
    out = Path(out)
    return out if not out.is_symlink() else out.resolve()


def _referenced(doc, base: Path, written: tuple[str, ...]) -> list[str]:
    """The files ``doc`` names inside ``base`` (relative paths, to copy); those outside, and a second
    car named by path, made absolute in ``doc``."""
    inside: list[str] = []

    def visit(table, key: str) -> None:
        name = table.get(key) if hasattr(table, "get") else None
        if not isinstance(name, str) or name in written or (key == "vehicle" and name == "self"):
            return
        path = (base / name).resolve()
        if key != "vehicle" and path.is_file() and path.is_relative_to(base.resolve()):
            inside.append(str(path.relative_to(base.resolve())))
            table[key] = inside[-1]
        else:
            table[key] = str(path)
    head = doc.get("vehicle") or {}
    for key in ("hinges", "contacts"):
        visit(head, key)
    for spec in (doc.get("curve") or {}).values():
        visit(spec, "file")
    for body in doc.get("body") or []:
        for shape in [body.get("shape"), *(body.get("shapes") or [])]:
            visit(shape, "file")
    for sc in (doc.get("scenario") or {}).values():
        visit(sc.get("barrier") if hasattr(sc, "get") else None, "vehicle")
    return list(dict.fromkeys(inside))
