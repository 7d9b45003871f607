"""An identified car as a vehicle folder: a run's group variations baked into the hinge laws.

:func:`bake` writes the vehicle whose laws are what the run at ``{group: factor or Variation}``
computes (:func:`hingebody.laws.applied`): each varied curve as a curve file of its own
(``curves/identified/CURVE@GROUP.csv``, force and deformation axes scaled and stretched), the
unloading, rebound and densification stiffnesses, break limits, clearance and ``onset`` (the
positive side's further dead space) written into the hinge rows in SI units. Run at factor 1,
the folder is the identified car: ``simulate`` on it reproduces the identification's best run.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Mapping
from pathlib import Path

from .laws import Curve, HingeLaw, Variation, applied
from .units import split_header
from .vehicle import Vehicle
from .vehicle_writer import write_vehicle_folder

CURVES = "curves/identified"  # where the varied curves go, inside the folder
ROTATIONAL = ("revolute", "torsion", "universal")
# the law fields a variation changes, with their SI units (translational, rotational)
FIELDS = {"unloading_stiffness": ("N/m", "N*m/rad"), "rebound_stiffness": ("N/m", "N*m/rad"),
          "densification": ("m", "rad"), "densification_stiffness": ("N/m", "N*m/rad"),
          "break_force": ("N", "N*m"), "break_deformation": ("m", "rad"), "clearance": ("m", "rad"),
          "onset": ("m", "rad")}


def bake(vehicle: Vehicle, scales: Mapping[str, float | Variation], out: str | Path, note: dict) -> Path:
    """Write ``vehicle`` with ``scales`` ({group: factor or Variation}, as a run takes them) in its laws
    to the folder ``out``, ``note`` (where it came from: spec, x, F) in ``[vehicle.meta] identified``.
    Hinges are matched by name, so ``vehicle`` may carry split groups its table does not name."""
    import tomlkit
    var = {g: v if isinstance(v, Variation) else Variation(force=float(v)) for g, v in scales.items()}
    src = Path(vehicle.source)
    doc = tomlkit.parse(src.read_text(encoding="utf-8"))
    curves: dict[str, tuple[Curve, bool]] = {}
    rows = _baked_rows(vehicle, var, curves)
    tables: dict[str, str] = {}
    for key, kind in (("hinges", "hinge"), ("contacts", "contact")):
        for entry in doc.get(kind, []):
            if entry.get("name") in rows:
                entry.update(rows[entry["name"]])
        name = (doc.get("vehicle") or {}).get(key)
        if name:
            path = src.parent / str(name)
            tables[Path(name).name] = _edited_table(path.read_text(encoding="utf-8-sig"), rows)
            doc["vehicle"][key] = Path(name).name  # beside vehicle.toml, wherever the source's was
    table = doc.setdefault("curve", tomlkit.table(is_super_table=True))
    for name in curves:
        table[name] = {"file": f"{CURVES}/{_file_name(name)}"}
    meta = doc.setdefault("vehicle", tomlkit.table()).setdefault("meta", tomlkit.table())
    meta["identified"] = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in note.items()}

    def edit(folder: Path) -> None:
        for name, text in tables.items():
            (folder / name).write_text(text, encoding="utf-8")
        (folder / CURVES).mkdir(parents=True, exist_ok=True)
        for name, (c, rot) in curves.items():
            head = "rotation [rad],moment [N*m]" if rot else "deformation [m],force [N]"
            lines = [head] + [f"{x!r},{f!r}" for x, f in zip(c.x.tolist(), c.f.tolist())]
            (folder / CURVES / _file_name(name)).write_text("\n".join(lines) + "\n", encoding="utf-8")
    written = (*tables, *(f"{CURVES}/{_file_name(n)}" for n in curves))
    return write_vehicle_folder(src, doc, out, edit, written)


def _baked_rows(vehicle: Vehicle, var: dict[str, Variation], curves: dict) -> dict[str, dict[str, str]]:
    """Per hinge or contact of a varied group, the cells its row gets; the new curves into ``curves``."""
    out = {}
    members = [(j.name, j.group, j.laws, j.kind in ROTATIONAL) for j in vehicle.joints if j.laws]
    members += [(c.name, c.group, (c.law,), False) for c in vehicle.contacts]
    for name, group, laws, rot in members:
        v = var.get(group)
        if v is None or v == Variation():
            continue
        new = [applied(law, v) for law in laws]
        cells = {"curve": _curve(new[0].curve, group, rot, curves)}
        if len(new) > 1:
            cells["curve2"] = _curve(new[1].curve, group, rot, curves)
        if isinstance(new[0].negative, Curve):
            cells["curve_neg"] = _curve(new[0].negative, group, rot, curves)
        fields = [_fields(law, rot) for law in new]
        assert all(f == fields[0] for f in fields), f"{name}: a universal joint's two laws differ beyond their curves"
        out[name] = cells | fields[0]
    return out


def _curve(c: Curve, group: str, rot: bool, curves: dict) -> str:
    name = f"{c.name}@{group}"
    curves[name] = (c, rot)
    return name


def _fields(law: HingeLaw, rot: bool) -> dict[str, str]:
    dens = law.densification or (None, None)
    values = {"unloading_stiffness": law.unloading_stiffness, "rebound_stiffness": law.rebound_stiffness,
              "densification": dens[0], "densification_stiffness": dens[1], "break_force": law.break_force,
              "break_deformation": law.break_deformation, "clearance": law.clearance or None,
              "onset": law.onset or None}
    return {k: f"{float(v)!r} {FIELDS[k][rot]}" for k, v in values.items() if v is not None}


def _file_name(curve: str) -> str:
    return re.sub(r"[^\w@.-]+", "_", curve) + ".csv"


def _edited_table(text: str, rows: dict[str, dict[str, str]]) -> str:
    """A hinge (contact) table with the baked rows' cells in place (new columns added at the end);
    comment lines and every other row as they were."""
    records = list(csv.reader(io.StringIO(text)))
    data = [i for i, r in enumerate(records) if any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not data:
        return text
    header = records[data[0]]
    names = [split_header(h)[0] for h in header]
    for i in data[1:]:
        r = records[i]
        cells = rows.get(r[names.index("name")].strip()) if "name" in names and len(r) > names.index("name") else None
        if not cells:
            continue
        for key, value in cells.items():
            if key not in names:
                names.append(key)
                header.append(key)
            r.extend([""] * (len(names) - len(r)))
            r[names.index(key)] = value
    for i in data:  # every row as wide as the header (a short last row reads as a cut-off file)
        records[i].extend([""] * (len(names) - len(records[i])))
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(records)
    return buf.getvalue()
