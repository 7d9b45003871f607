"""A car brought to a test: the vehicle at another test mass and speed, written as a vehicle folder.

:func:`derive` puts the mass change where a crash engineer puts ballast — on the rear body
(``meta.rear_body``, a body named ``rear_body``, else the heaviest: as calibration's variants do) by
default, or spread over named bodies in proportion to their masses, each body's mass
and inertia scaled together (its density changes, its CoG stays), so that the car's CoG and inertia
follow from the bodies — and, from a test's own header (NHTSA EV5 VEHICLE record, ISO-MME ``Mass test
object 1`` / ``Velocity test object 1``), takes the test vehicle's mass and impact speed and adds a
scenario named after the test. The folder is the source vehicle's, copied, with its ``vehicle.toml``
rewritten (:mod:`.vehicle_writer`) and a note of where it came from in ``[vehicle.meta]``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError
from .vehicle_reader import load_vehicle
from .vehicle import RANGES, Vehicle
from .vehicle_writer import write_vehicle_folder

if TYPE_CHECKING:
    from tomlkit import TOMLDocument


TEST_SPEED_MAX = 30.0  # [m/s]: a test header's speed above it (108 km/h) is a unit mistake


@dataclass(frozen=True)
class TestedCar:
    """What a test's header says of its test vehicle."""

    name: str  # the scenario's name: "nhtsa_10146", "isomme_<number>"
    mass: float | None  # [kg]
    speed: float | None  # [m/s]
    source: str


def car_in_test(path: str | Path) -> TestedCar:
    """The test vehicle's mass and impact speed from an NHTSA EV5 test (folder, .EV5 or zip) or an
    ISO-MME test (folder or zip); InputError naming the file when neither is there."""
    from .readers.ev5 import ev5_channels
    p = Path(path)
    if not p.exists():
        raise InputError("no such test", file=str(p), key="--test")
    try:
        records = ev5_channels(p)
    except InputError:
        return _isomme_vehicle(p)
    vehicle: dict = next((r["vehicle"] for r in records.values() if r["vehicle number"] == "1"), {})
    header = next(iter(records.values()))["header"]
    m = re.search(r"v(\d+)\.EV5", header, re.I)
    speed = vehicle.get("speed [km/h]")
    return TestedCar(f"nhtsa_{m.group(1) if m else 'test'}", vehicle.get("test mass [kg]"),
                       speed / 3.6 if speed is not None else None, header)


def _isomme_vehicle(p: Path) -> TestedCar:
    from .readers.isomme import _container, _info
    try:
        files, mme = _container(p)
    except InputError:
        raise InputError("neither an NHTSA EV5 nor an ISO-MME test; allowed: a test folder, its .EV5 header or "
                         "a zip", file=str(p), key="--test") from None
    info, _ = _info(files.text(mme))

    def number(key: str) -> float | None:  # ISO/TS 13499: SI units (kg, m/s)
        try:
            return float(info[key].split()[0])
        except (KeyError, ValueError, IndexError):
            return None
    ref = re.sub(r"\W+", "_", info.get("Laboratory test ref. number") or info.get("Test number") or p.stem).strip("_")
    return TestedCar(f"isomme_{ref or 'test'}", number("Mass test object 1"), number("Velocity test object 1"),
                     files.where(mme))


def rear_body(v: Vehicle) -> str:
    """The body that takes a test mass by default: ``meta.rear_body``, else one named ``rear_body``,
    else the heaviest (as calibration's design variants do)."""
    names = [b.name for b in v.bodies]
    named = v.meta.get("rear_body", "rear_body")
    return named if named in names else max(v.bodies, key=lambda b: b.mass).name


def ballast(v: Vehicle, mass: float, on: list[str] | None = None) -> dict[str, float]:
    """Each body's new mass to bring ``v`` to ``mass`` [kg]: the change on ``on`` (default
    :func:`rear_body`), spread in proportion to their masses (inertias scale with them)."""
    names = [b.name for b in v.bodies]
    on = on or [rear_body(v)]
    unknown = [n for n in on if n not in names]
    if unknown:
        raise InputError(f"unknown body {', '.join(map(repr, unknown))}; bodies: {', '.join(names)}", key="--mass-on")
    if len(set(on)) != len(on):
        raise InputError("a body named twice", key="--mass-on")
    carried = sum(v.body(n).mass for n in on)
    new = {n: v.body(n).mass + (mass - v.mass) * (v.body(n).mass / carried) for n in on}
    lo, hi, allowed = RANGES["mass"]
    if not all(lo <= m <= hi for m in new.values()):
        raise InputError(f"{mass:g} kg takes the {', '.join(on)} ({carried:g} kg) to {sum(new.values()):g} kg; "
                         f"allowed: bodies of {allowed} (spread the change with --mass-on)", key="--mass")
    return new


def at_mass(v: Vehicle, mass: float, on: list[str] | None = None) -> Vehicle:
    """``v`` at ``mass`` [kg] in memory, the change put as :func:`ballast` puts it (each body's
    inertia scaled with its mass, its CoG kept); ``v`` itself at its own mass."""
    masses = ballast(v, mass, on) if mass != v.mass else {}
    return replace(v, bodies=tuple(replace(b, mass=masses[b.name], inertia=b.inertia * (masses[b.name] / b.mass))
                                   if b.name in masses else b for b in v.bodies))


def derive(vehicle: str | Path, out: str | Path, *, mass: float | None = None, mass_on: list[str] | None = None,
           speed: float | None = None, test: str | Path | None = None) -> Path:
    """Write a vehicle folder: ``vehicle`` brought to ``mass`` [kg] (or the test's) and, with ``test``, a
    scenario named after it at the test's impact speed (or ``speed`` [m/s]); ``speed`` alone sets
    the first scenario's. Returns the folder. At the same mass the car is the source's bit for bit."""
    import tomlkit
    v = load_vehicle(vehicle)
    tv = car_in_test(test) if test is not None else None
    mass = _test_mass(mass, tv)
    car = at_mass(v, mass, mass_on) if mass is not None else v
    masses = [b.name for b, o in zip(car.bodies, v.bodies) if b.mass != o.mass]  # the ballasted bodies
    speed = _test_speed(speed, tv)
    src = Path(v.source)
    doc = tomlkit.parse(src.read_text(encoding="utf-8"))
    _write_masses(doc, car, masses)
    scenarios = doc["scenario"]
    first = next(iter(scenarios))
    _write_speed(scenarios, first, tv, speed)
    meta = doc.setdefault("vehicle", tomlkit.table()).setdefault("meta", tomlkit.table())
    meta["derived_from"] = str(src.resolve())
    if masses and mass is not None:
        meta["test_mass"] = float(mass)
    meta["derived"] = ", ".join(
        ([f"mass {v.mass:.1f} -> {mass:.1f} kg on {', '.join(masses)}"] if masses else [])
        + ([f"scenario {tv.name} at {speed * 3.6:.2f} km/h from {tv.source}"] if tv is not None and speed else [])
        + ([f"scenario {first} at {speed * 3.6:.2f} km/h"] if tv is None and speed is not None else [])) or "a copy"
    return write_vehicle_folder(src, doc, out)


def _test_mass(mass: float | None, tv: TestedCar | None) -> float | None:
    """``mass``, else the test vehicle's mass (None without a test)."""
    if mass is None and tv is not None:
        if tv.mass is None:
            raise InputError("the test's header gives no test vehicle mass; give --mass", file=tv.source)
        mass = tv.mass
    return mass


def _test_speed(speed: float | None, tv: TestedCar | None) -> float | None:
    """``speed``, else the test vehicle's impact speed [m/s], one a crash test can have (None without a test)."""
    if tv is not None and speed is None:
        if tv.speed is None:
            raise InputError("the test's header gives no impact speed; give --speed", file=tv.source)
        if not 0 < tv.speed <= TEST_SPEED_MAX:  # ISO-MME: m/s by ISO/TS 13499, km/h by mistake
            raise InputError(f"the test vehicle's speed reads as {tv.speed:g} m/s ({tv.speed * 3.6:.0f} km/h), "
                             "no crash test's (km/h where m/s belong?); allowed: up to "
                             f"{TEST_SPEED_MAX:g} m/s, or give --speed", file=tv.source, key="--test")
        speed = tv.speed
    return speed


def _write_masses(doc: TOMLDocument, car: Vehicle, masses: list[str]) -> None:
    """The ``[[body]]`` entries of the bodies ``masses`` given ``car``'s mass, CoG and inertia (no density)."""
    for entry in doc.get("body", []):
        if entry.get("name") in masses:
            b = car.body(entry["name"])
            entry["mass"] = float(b.mass)
            entry["cog"] = [float(c) for c in b.cog]
            entry["inertia"] = [[float(x) for x in row] for row in b.inertia]
            entry.pop("density", None)


def _write_speed(scenarios: Any, first: str, tv: TestedCar | None, speed: float | None) -> None:
    """With a test, a scenario named after it (the ``first`` one's, without its barrier) at ``speed``;
    without, ``speed`` set on the ``first`` scenario."""
    import tomlkit
    if tv is not None and speed is not None:
        new = tomlkit.table()
        for k, value in scenarios[first].items():
            if k != "barrier":
                new[k] = value
        new["speed"] = f"{speed * 3.6:.6g} km/h"
        scenarios[tv.name] = new
    elif speed is not None:
        scenarios[first]["speed"] = f"{speed * 3.6:.6g} km/h"
