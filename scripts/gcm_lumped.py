"""Derive the lumped-mass substitutes of the GCM (seed 000 §3) from the GCM's own data.

    python scripts/gcm_lumped.py [--check]

Each macro element of the substitute stands for members of the GCM that act in parallel
between the same two nodes, so its force-deformation curve is the sum of theirs:
``ELEMENTS`` names, per element, the GCM curve and how many GCM hinges or contacts carry
it (both rails, both crash boxes, the five bumper contacts, ...). Each node's mass is the
sum of the GCM bodies it lumps (``NODES``); the rear body takes everything behind the
firewall. Writes ``vehicles/gcm_lumped/curves/*.csv``.

It also writes ``vehicles/gcm_lumped_component``: the same nodes, elements and tables, but with
each crush element's curve as a component test reports it. That is a plateau at the member's mean
crush force over its stroke (energy / stroke), reached after ``RISE`` of elastic rise. The first
peaks and the hardening are not in it (the rise is no steeper than the element's unloading
stiffness, as the table requires); ``KEPT`` elements (the rigid lower link, the tyres, the
breakable engine mounts) keep their curves. ``--check`` only verifies that the shipped files
are these (exit 1 if not).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import hingebody as hb

ROOT = Path(__file__).resolve().parents[1]

GCM = ROOT / "vehicles" / "gcm"
OUT = ROOT / "vehicles" / "gcm_lumped"
COMPONENT = ROOT / "vehicles" / "gcm_lumped_component"
KEPT = ("lower_front", "tyres", "engine_mounts_rails", "engine_mount_subframe")
RISE = 5.0  # [mm] least elastic rise to the plateau of a component-data curve

# substitute curve: (GCM curve, the GCM hinges/contacts that carry it in parallel)
ELEMENTS = {
    "bumper_local": ("bumper_local", ["bumper_1", "bumper_2", "bumper_3", "bumper_4", "bumper_5"]),
    "crash_boxes": ("crash_box", ["crash_box_L", "crash_box_R"]),
    "rails": ("rail_crush", ["rail_crush_L", "rail_crush_R"]),
    "lower_front": ("stiff", ["lower_L", "lower_R"]),
    "lower_load_path": ("lower_crush", ["lower_crush_L", "lower_crush_R"]),
    "subframe_front": ("subframe_front", ["subframe_L", "subframe_R"]),
    "subframe": ("subframe_crush", ["subframe_crush"]),
    "suspension": ("suspension", ["suspension_L", "suspension_R"]),
    "tyres": ("tyre", ["wheel_L", "wheel_R"]),
    "wheel_pillar": ("wheel_pillar", ["wheel_pillar_L", "wheel_pillar_R"]),
    "engine_front": ("engine_front", ["engine_1", "engine_2", "engine_3", "engine_4"]),
    "engine_mounts_rails": ("engine_mount", ["engine_mount_L", "engine_mount_R"]),
    "engine_mount_subframe": ("engine_mount", ["engine_mount_rear"]),
    "engine_firewall": ("engine_firewall", ["engine_firewall"]),
    "dash": ("dash", ["dash"]),
}
# substitute node: the GCM bodies it lumps
NODES = {
    "bumper": ["bumper_beam", "crash_box_L", "crash_box_R"],
    "rail_front": ["rail_front_L", "rail_front_R"],
    "lower": ["lower_L", "lower_R"],
    "engine": ["engine"],
    "subframe": ["subframe", "subframe_mount"],
    "wheels": ["wheel_L", "wheel_R"],
    "firewall": ["firewall"],
    "rear_body": ["rear_body", "rail_rear_L", "rail_rear_R", "rail_kink_L", "rail_kink_R", "a_pillar_L",
                  "a_pillar_R", "sill_L", "sill_R", "b_pillar_L", "b_pillar_R", "roof_L", "roof_R"],
}


def gcm_curve_rows(name: str) -> tuple[list[str], list[list[float]]]:
    with open(GCM / "curves" / f"{name}.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [[float(v) for v in r] for r in rows[1:] if r]


def derived() -> dict[str, tuple[list[str], list[list[float]]]]:
    """Substitute curve name -> (header, rows): the GCM curve's forces times the number of members."""
    gcm = hb.load_vehicle(GCM)
    names = {j.name for j in gcm.joints} | {c.name for c in gcm.contacts}
    out = {}
    for element, (curve, members) in ELEMENTS.items():
        missing = [m for m in members if m not in names]
        if missing:
            raise SystemExit(f"GCM has no hinge/contact {missing}")
        head, rows = gcm_curve_rows(curve)
        out[element] = (head, [[x, f * len(members)] for x, f in rows])
    return out


def component(curves: dict[str, tuple[list[str], list[list[float]]]]) -> dict[str, tuple[list[str], list[list[float]]]]:
    """Each crush element's curve as a plateau at its mean force over its stroke (energy / stroke)."""
    sub = hb.load_vehicle(OUT)
    unloading = {j.name: j.laws[0].unloading_stiffness for j in sub.joints} | {
        c.name: c.law.unloading_stiffness for c in sub.contacts}
    out = {}
    for name, (head, rows) in curves.items():
        if name in KEPT:
            out[name] = (head, rows)
            continue
        x = [r[0] for r in rows]
        f = [r[1] for r in rows]
        energy = sum((x[i + 1] - x[i]) * (f[i + 1] + f[i]) / 2 for i in range(len(x) - 1))
        mean = round(energy / (x[-1] - x[0]), 1)  # [kN]
        rise = max(RISE, float(f"{1e6 * mean / unloading[name]:.3g}"))  # [mm]: slope ≤ unloading stiffness
        out[name] = (head, [[0.0, 0.0], [rise, mean], [x[-1], mean]])
    return out


def component_toml() -> str:
    """The substitute's vehicle.toml with the component curves and the shared tables."""
    text = (OUT / "vehicle.toml").read_text()
    head, _, rest = text.partition("[vehicle]")
    rest = rest.replace('name = "gcm-lumped"', 'name = "gcm-lumped-component"', 1)
    rest = rest.replace('hinges = "hinges.csv"', 'hinges = "../gcm_lumped/hinges.csv"', 1)
    rest = rest.replace('contacts = "contacts.csv"', 'contacts = "../gcm_lumped/contacts.csv"', 1)
    rest = rest.replace('description = "Lumped-mass', 'description = "Component-data lumped-mass', 1)
    return ("# Written by scripts/gcm_lumped.py: vehicles/gcm_lumped with each crush element's curve from component\n"
            "# data (a plateau at its mean crush force), not the GCM's shape; see README.md. Do not edit.\n"
            "[vehicle]" + rest)


def _write_curve(path: Path, head: list[str], rows: list[list[float]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(head)
        w.writerows([[f"{x:g}", f"{f:g}"] for x, f in rows])


def masses() -> dict[str, float]:
    gcm = hb.load_vehicle(GCM)
    out = {node: sum(gcm.body(b).mass for b in bodies) for node, bodies in NODES.items()}
    lumped = {b for bodies in NODES.values() for b in bodies}
    left = [b.name for b in gcm.bodies if b.name not in lumped]
    if left or abs(sum(out.values()) - gcm.mass) > 1e-9:
        raise SystemExit(f"GCM bodies not lumped: {left}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="verify the shipped curves and masses")
    args = ap.parse_args()
    curves = derived()
    bad = []
    for folder, table in ((OUT, curves), (COMPONENT, component(curves))):
        for name, (head, rows) in table.items():
            path = folder / "curves" / f"{name}.csv"
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                _write_curve(path, head, rows)
            elif not path.is_file() or gcm_curve_rows_at(path) != (head, rows):
                bad.append(f"{folder.name}/curves/{name}.csv")
    toml = COMPONENT / "vehicle.toml"
    if not args.check:
        toml.write_text(component_toml())
    elif not toml.is_file() or toml.read_text() != component_toml():
        bad.append(f"{COMPONENT.name}/vehicle.toml")
    sub = hb.load_vehicle(OUT)
    for node, m in masses().items():
        if abs(sub.body(node).mass - m) > 1e-9:
            bad.append(f"mass of {node}: {sub.body(node).mass} kg, GCM sum {m} kg")
    for b in bad:
        print(f"differs from the GCM: {b}")
    print(f"{len(curves)} curves, {len(NODES)} nodes, total {sub.mass:.1f} kg" + ("" if bad else ": ok"))
    return 1 if bad else 0


def gcm_curve_rows_at(path: Path) -> tuple[list[str], list[list[float]]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [[float(v) for v in r] for r in rows[1:] if r]


if __name__ == "__main__":
    sys.exit(main())
