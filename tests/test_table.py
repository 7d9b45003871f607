"""Tests for the vehicle reader (hingebody.vehicle_reader): SI conversion, defaults and user mistakes."""

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hingebody.errors import InputError
from hingebody.laws import Curve
from hingebody.vehicle_reader import HINGE_FIELDS, load_vehicle
from hingebody.vehicle import Vehicle

ROOT = Path(__file__).resolve().parents[1]

# A small two-body vehicle: TOML with inline curves, bodies, a contact and a sensor, plus a hinge CSV.
TOML = """\
[vehicle]
name = "tiny"
hinges = "hinges.csv"

[scenario.frontal]
speed = "56 km/h"
duration = "100 ms"

[curve.crush]
points = [[0, 50], [100, 50]]
units = ["mm", "kN"]

[curve.bend]
points = [[0, 2], [10, 3]]
units = ["deg", "kN*m"]

[[body]]
name = "front"
mass = "100 kg"
cog = [0.5, 0.0, 0.5]
inertia = [10.0, 10.0, 10.0]

[[body]]
name = "rear"
mass = "0.9 t"
cog = [-1.5, 0.0, 0.5]
inertia = [300.0, 1200.0, 1300.0]

[[contact]]
name = "bumper"
body = "front"
x = "1000 mm"
y = 0.0
z = 0.5
curve = "crush"
unloading_stiffness = "50 kN/mm"

[[accelerometer]]
name = "cg"
body = "rear"
x = -1.5
y = 0.0
z = 0.5
"""

HEADER = ("name,group,kind,parent,child,x [mm],y [mm],z [mm],ax,ay,az,curve,curve2,"
          "unloading_stiffness,break_force [kN],clearance [mm]")
ROWS = [
    "rail,front,prismatic,rear,front,0,0,500,1,0,0,crush,,50 kN/mm,200,2",  # row 2
    "bend,front,revolute,rear,front,0,0,500,0,1,0,bend,,100 kN*m/rad,,",  # row 3
    "uj,front,universal,rear,front,0,0,500,1,0,0,bend,bend,100 kN*m/rad,,",  # row 4
    "fix,front,rigid,rear,front,0,0,500,1,0,0,,,,,",  # row 5
]
CSV = "\n".join([HEADER, *ROWS]) + "\n"


def write(folder: Path, toml: str = TOML, csv: str | None = CSV, extra: dict[str, str] | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "vehicle.toml").write_text(toml, encoding="utf-8")
    if csv is not None:
        (folder / "hinges.csv").write_text(csv, encoding="utf-8")
    for name, text in (extra or {}).items():
        (folder / name).write_text(text, encoding="utf-8")
    return folder / "vehicle.toml"


def sub(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"{old!r} must occur exactly once"
    return text.replace(old, new)


def csv_rows(*rows: str, header: str = HEADER) -> str:
    return "\n".join([header, *rows]) + "\n"


# ---------------------------------------------------------------- the example vehicle
def test_krash_model1():
    v = load_vehicle(ROOT / "vehicles" / "krash" / "model1.toml")
    assert isinstance(v, Vehicle)
    assert v.name == "krash-1"
    assert v.mass == pytest.approx(1000.0)
    assert len(v.bodies) == 1 and v.bodies[0].guide == "x"
    np.testing.assert_allclose(v.bodies[0].cog, [-2.0, 0.0, 0.5])
    np.testing.assert_allclose(v.bodies[0].inertia, np.diag([400.0, 1600.0, 1800.0]))
    assert len(v.contacts) == 2
    assert {c.name for c in v.contacts} == {"longitudinal_L", "longitudinal_R"}
    assert len(v.accelerometers) == 1 and v.accelerometers[0].name == "cg"
    assert v.joints == ()
    s = v.scenario()
    assert s.name == "frontal"
    assert s.speed == pytest.approx(15.65)
    assert s.duration == pytest.approx(0.15)
    assert s.sample_rate == pytest.approx(10e3)
    for c in v.contacts:
        assert c.law.negative == "free"
        assert c.law.unloading_stiffness == pytest.approx(5e7)
        np.testing.assert_allclose(c.law.curve.f, [81603.0, 81603.0])


# ---------------------------------------------------------------- conversion and defaults
def test_small_vehicle_units_converted_to_si(tmp_path):
    v = load_vehicle(write(tmp_path))
    assert v.mass == pytest.approx(1000.0)  # 100 kg + 0.9 t
    assert v.scenario().speed == pytest.approx(56 / 3.6)
    assert v.scenario().duration == pytest.approx(0.1)
    rail = next(j for j in v.joints if j.name == "rail")
    np.testing.assert_allclose(rail.location, [0.0, 0.0, 0.5])  # "z [mm]" = 500
    (law,) = rail.laws
    assert law.unloading_stiffness == pytest.approx(5e7)  # "50 kN/mm"
    assert law.break_force == pytest.approx(2e5)  # "break_force [kN]" = 200
    assert law.clearance == pytest.approx(2e-3)  # "clearance [mm]" = 2
    np.testing.assert_allclose(law.curve.x, [0.0, 0.1])  # curve in mm
    np.testing.assert_allclose(law.curve.f, [50e3, 50e3])  # and kN
    bend = next(j for j in v.joints if j.name == "bend")
    np.testing.assert_allclose(bend.laws[0].curve.x, [0.0, math.radians(10)])
    np.testing.assert_allclose(bend.laws[0].curve.f, [2e3, 3e3])  # kN*m -> N*m
    assert bend.laws[0].unloading_stiffness == pytest.approx(1e5)
    np.testing.assert_allclose(bend.frame[:, 0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(bend.frame.T @ bend.frame, np.eye(3), atol=1e-12)
    c = v.contacts[0]
    np.testing.assert_allclose(c.point, [1.0, 0.0, 0.5])  # x = "1000 mm"
    assert c.law.unloading_stiffness == pytest.approx(5e7)
    assert [j.row for j in v.joints] == [2, 3, 4, 5]


def test_header_units_kn_per_mm_and_cells_with_units(tmp_path):
    header = "name,group,kind,parent,child,x [cm],y,z [m],ax,ay,az,curve,unloading_stiffness [kN/mm]," \
             "densification [mm],densification_stiffness [kN/m],break_deformation [mm],damping [N*s/m]"
    row = "rail,front,prismatic,rear,front,10,20 mm,0.5,2,0,0,crush,80,300,500,400,1500"
    v = load_vehicle(write(tmp_path, csv=csv_rows(row, header=header)))
    (j,) = v.joints
    np.testing.assert_allclose(j.location, [0.1, 0.02, 0.5])
    np.testing.assert_allclose(j.frame[:, 0], [1.0, 0.0, 0.0])  # axis normalised
    w = j.laws[0]
    assert w.unloading_stiffness == pytest.approx(8e7)
    assert w.densification == pytest.approx((0.3, 5e5))
    assert w.break_deformation == pytest.approx(0.4)
    assert w.damping == pytest.approx(1500.0)


def test_curve_file_with_header_units(tmp_path):
    toml = sub(TOML, 'points = [[0, 50], [100, 50]]\nunits = ["mm", "kN"]', 'file = "crush.csv"')
    curve = "# crush curve of the rail\ndeformation [mm],force [kN]\n0,40\n50,60\n\n200,60\n"
    v = load_vehicle(write(tmp_path, toml=toml, extra={"crush.csv": curve}))
    c = v.contacts[0].law.curve
    assert isinstance(c, Curve)
    np.testing.assert_allclose(c.x, [0.0, 0.05, 0.2])
    np.testing.assert_allclose(c.f, [40e3, 60e3, 60e3])


def test_joint_kinds_laws_and_negative_defaults(tmp_path):
    rows = [*ROWS,
            "twist,front,torsion,rear,front,0,0,500,1,0,0,bend,,100 kN*m/rad,,",
            "spr,front,spring,rear,front,0,0,500,1,0,0,crush,,50 kN/mm,,"]
    v = load_vehicle(write(tmp_path, csv=csv_rows(*rows)))
    j = {x.name: x for x in v.joints}
    assert len(j["uj"].laws) == 2 and j["uj"].dofs == ("ry", "rz")
    assert j["fix"].laws == () and j["fix"].dofs == ()
    assert j["bend"].laws[0].negative == "mirror"
    assert j["uj"].laws[0].negative == "mirror" and j["uj"].laws[1].negative == "mirror"
    assert j["twist"].laws[0].negative == "mirror"
    assert j["rail"].laws[0].negative == "elastic"
    assert j["spr"].laws[0].negative == "elastic"
    assert v.contacts[0].law.negative == "free"
    assert v.groups == ["contact", "front"]


def test_universal_second_curve_and_explicit_negative_side(tmp_path):
    toml = TOML + '\n[curve.soft]\npoints = [[0, 1], [20, 1.5]]\nunits = ["deg", "kN*m"]\n'
    header = HEADER + ",curve_neg"
    rows = ["uj,front,universal,rear,front,0,0,500,1,0,0,bend,soft,100 kN*m/rad,,,soft",
            "rail,front,prismatic,rear,front,0,0,500,1,0,0,crush,,50 kN/mm,,,free"]
    v = load_vehicle(write(tmp_path, toml=toml, csv=csv_rows(*rows, header=header)))
    uj, rail = v.joints
    np.testing.assert_allclose(uj.laws[0].curve.f, [2e3, 3e3])
    np.testing.assert_allclose(uj.laws[1].curve.f, [1e3, 1.5e3])
    assert isinstance(uj.laws[0].negative, Curve) and uj.laws[0].negative.name == "soft"
    assert rail.laws[0].negative == "free"


def test_inline_hinge_entries(tmp_path):
    toml = sub(TOML, 'hinges = "hinges.csv"\n', "") + """
[[hinge]]
name = "rail"
group = "front"
kind = "prismatic"
parent = "rear"
child = "front"
x = 0.0
y = 0.0
z = "500 mm"
ax = 1
curve = "crush"
unloading_stiffness = "50 kN/mm"
"""
    v = load_vehicle(write(tmp_path, toml=toml, csv=None))
    (j,) = v.joints
    np.testing.assert_allclose(j.location, [0.0, 0.0, 0.5])
    assert j.laws[0].unloading_stiffness == pytest.approx(5e7)


def test_folder_with_vehicle_toml(tmp_path):
    write(tmp_path)
    assert load_vehicle(tmp_path).name == "tiny"


def test_comment_and_blank_lines_keep_file_row_numbers(tmp_path):
    text = "# hinge table\n" + HEADER + "\n\n" + ROWS[0] + "\n# a comment\n" + \
           ROWS[1].replace("rear,front", "rear,nobody") + "\n"
    with pytest.raises(InputError) as e:
        load_vehicle(write(tmp_path, csv=text))
    assert "hinges.csv" in str(e.value)
    assert "row 6" in str(e.value)  # line 6 of the file
    assert e.value.row == 6 and e.value.key == "child"


# ---------------------------------------------------------------- user mistakes
def _bad_row(i: int, old: str, new: str) -> str:
    rows = list(ROWS)
    rows[i - 2] = sub(rows[i - 2], old, new)
    return csv_rows(*rows)


MISTAKES = {
    # name: (toml, csv, substrings of str(InputError))
    "unknown body": (TOML, _bad_row(3, "rear,front", "chassis,front"),
                     ["hinges.csv", "row 3", "parent", "unknown body", "'chassis'", "front, rear"]),
    "duplicate hinge name": (TOML, _bad_row(4, "uj,", "bend,"),
                             ["hinges.csv", "row 4", "name", "duplicate hinge", "'bend'", "row 3", "unique"]),
    "duplicate body name": (sub(TOML, 'name = "rear"', 'name = "front"'), CSV,
                            ["vehicle.toml", "[[body]] entry 2", "name", "duplicate body", "'front'", "unique"]),
    "non-monotonic abscissa": (sub(TOML, "[[0, 50], [100, 50]]", "[[0, 50], [100, 50], [80, 60]]"), CSV,
                               ["vehicle.toml", "curve.crush", "non-monotonic", "must increase"]),
    "curve not starting at 0": (sub(TOML, "[[0, 50], [100, 50]]", "[[5, 50], [100, 50]]"), CSV,
                                ["vehicle.toml", "curve.crush", "start at deformation 0"]),
    "negative force": (sub(TOML, "[[0, 50], [100, 50]]", "[[0, 50], [100, -50]]"), CSV,
                       ["vehicle.toml", "curve.crush", "negative force", "magnitudes"]),
    "negative mass": (sub(TOML, 'mass = "100 kg"', 'mass = "-100 kg"'), CSV,
                      ["vehicle.toml", "[[body]] entry 1", "mass", "must be positive"]),
    "zero mass": (sub(TOML, 'mass = "0.9 t"', "mass = 0"), CSV,
                  ["vehicle.toml", "[[body]] entry 2", "body 'rear'.mass", "must be positive"]),
    "missing law for a free DOF": (TOML, _bad_row(3, ",bend,,", ",,,"),
                                   ["hinges.csv", "row 3", "curve", "missing hinge law", "bend, crush"]),
    "unknown curve name": (TOML, _bad_row(2, ",crush,", ",crsh,"),
                           ["hinges.csv", "row 2", "curve", "unknown curve 'crsh'", "bend, crush"]),
    "unknown joint kind": (TOML, _bad_row(3, "revolute", "hinge"),
                           ["hinges.csv", "row 3", "kind", "'hinge'", "revolute", "prismatic"]),
    "speed without unit": (sub(TOML, 'speed = "56 km/h"', "speed = 15.65"), CSV,
                           ["vehicle.toml", "scenario.frontal.speed", "no unit", "km/h"]),
    "speed in kg": (sub(TOML, 'speed = "56 km/h"', 'speed = "15 kg"'), CSV,
                    ["vehicle.toml", "scenario.frontal.speed", "'kg'", "speed", "m/s", "km/h"]),
    "unknown toml key": (sub(TOML, 'mass = "100 kg"', 'mas = "100 kg"'), CSV,
                         ["vehicle.toml", "[[body]] entry 1", "mas", "unknown key", "mass", "inertia"]),
    "unknown csv column": (TOML, csv_rows(*ROWS, header=HEADER.replace("curve2", "colour")),
                           ["hinges.csv", "colour", "unknown column", "curve2", "parent"]),
    "stiffness below steepest slope": (TOML, _bad_row(3, "100 kN*m/rad", "5 kN*m/rad"),
                                       ["hinges.csv", "row 3", "unloading_stiffness", "steepest slope",
                                        "'bend'", "at least"]),
    "rotational curve on prismatic": (TOML, _bad_row(2, ",crush,", ",bend,"),
                                      ["hinges.csv", "row 2", "curve", "'bend' is rotational",
                                       "force–deformation"]),
    "inertia not positive definite": (sub(TOML, "[10.0, 10.0, 10.0]", "[10.0, -1.0, 10.0]"), CSV,
                                      ["vehicle.toml", "[[body]] entry 1", "inertia", "positive definite"]),
    "missing hinge table": (sub(TOML, 'hinges = "hinges.csv"', 'hinges = "hinge.csv"'), CSV,
                            ["vehicle.toml", "vehicle.hinges", "no such table", "hinge.csv"]),
    "invalid toml": (TOML + "\n[[body\n", CSV, ["vehicle.toml", "not valid TOML"]),
    "rigid joint with a curve": (TOML, _bad_row(5, ",,,,,", ",crush,,,,"),
                                 ["hinges.csv", "row 5", "curve", "rigid joint", "no hinge law"]),
    "too many cells": (TOML, csv_rows(ROWS[0], ROWS[1] + ",7,8"),
                       ["hinges.csv", "row 3", "18 cells", "16 columns"]),
    "wrong unit in header": (TOML, csv_rows(*ROWS, header=HEADER.replace("x [mm]", "x [kN]")),
                             ["hinges.csv", "row 2", "x", "'kN'", "length", "mm"]),
    "stray bracket in header": (TOML, csv_rows(*ROWS, header=HEADER.replace("x [mm]", "x [mm")),
                                ["hinges.csv", "x [mm", "unknown column"]),
    "zero axis": (TOML, _bad_row(2, "1,0,0", "0,0,0"), ["hinges.csv", "row 2", "ax", "zero vector"]),
    "zero up vector": (TOML, csv_rows("rail,front,prismatic,rear,front,0,0,500,1,0,0,crush,,50 kN/mm,,,0,0,0",
                                      header=HEADER + ",upx,upy,upz"),
                       ["hinges.csv", "row 2", "upx", "zero vector"]),
    "curve2 on a revolute": (TOML, _bad_row(3, ",bend,,", ",bend,bend,"),
                             ["hinges.csv", "row 3", "curve2", "universal"]),
    "meta not a table": (sub(TOML, 'name = "tiny"', 'name = "tiny"\nmeta = 5'), CSV,
                         ["vehicle.toml", "vehicle.meta", "table"]),
    "shapes not a list": (sub(TOML, 'mass = "100 kg"', 'mass = "100 kg"\nshapes = 5'), CSV,
                          ["vehicle.toml", "[[body]] entry 1", "shapes", "list"]),
    "zero shape axis": (sub(TOML, 'mass = "100 kg"', 'mass = "100 kg"\nshape = {type = "cylinder", '
                                                   'radius = 0.1, length = 1.0, axis = [0, 0, 0]}'), CSV,
                        ["vehicle.toml", "[[body]] entry 1", "shape[0].axis", "zero vector"]),
    "scale on a primitive": (sub(TOML, 'mass = "100 kg"', 'mass = "100 kg"\nshape = {type = "box", '
                                                        'size = [1.0, 1.0, 1.0], scale = 2}'), CSV,
                             ["vehicle.toml", "shape[0].scale", "only a mesh file"]),
    "curve key not a table": ("curve = 5\n" + TOML.split("[curve.crush]")[0] + "[[body]]"
                              + TOML.split("[[body]]", 1)[1], CSV, ["vehicle.toml", "curve", "[curve.NAME]"]),
}


@pytest.mark.parametrize("case", list(MISTAKES))
def test_user_mistakes_raise_input_error(tmp_path, case):
    toml, csv, expected = MISTAKES[case]
    with pytest.raises(InputError) as e:
        load_vehicle(write(tmp_path, toml=toml, csv=csv))
    msg = str(e.value)
    for part in expected:
        assert part in msg, f"{case}: {part!r} not in {msg!r}"
    assert "\n" not in msg  # one line


def test_missing_vehicle_file(tmp_path):
    with pytest.raises(InputError) as e:
        load_vehicle(tmp_path / "nope.toml")
    assert "nope.toml" in str(e.value) and "no such vehicle file" in str(e.value)
    with pytest.raises(InputError) as e:
        load_vehicle(tmp_path)  # a folder without vehicle.toml
    assert "vehicle.toml" in str(e.value)


def test_missing_curve_file(tmp_path):
    toml = sub(TOML, 'points = [[0, 50], [100, 50]]\nunits = ["mm", "kN"]', 'file = "crush.csv"')
    with pytest.raises(InputError) as e:
        load_vehicle(write(tmp_path, toml=toml))
    assert "curve.crush.file" in str(e.value) and "crush.csv" in str(e.value)


def test_curve_file_mistakes_name_file_and_row(tmp_path):
    toml = sub(TOML, 'points = [[0, 50], [100, 50]]\nunits = ["mm", "kN"]', 'file = "crush.csv"')
    cases = {
        "deformation [mm],force [kN]\n0,40\n50,\n": ["crush.csv", "row 3", "force", "empty cell"],
        "deformation [mm],force [kN]\n0,40\n50,60\n40,60\n": ["crush.csv", "crush", "non-monotonic"],
        "deformation [mm],force [kg]\n0,40\n": ["crush.csv", "row 2", "force", "'kg'", "kN"],
        "deformation [mm],force [kN]\n0,40\n50,abc\n": ["crush.csv", "row 3", "force", "'abc'"],
        "deformation [mm]\n0\n50\n": ["crush.csv", "force (or moment) column"],
        "# only a comment\n": ["crush.csv", "empty table"],
    }
    for i, (text, expected) in enumerate(cases.items()):
        folder = tmp_path / f"v{i}"
        with pytest.raises(InputError) as e:
            load_vehicle(write(folder, toml=toml, extra={"crush.csv": text}))
        for part in expected:
            assert part in str(e.value), f"{part!r} not in {str(e.value)!r}"


def test_input_error_attributes(tmp_path):
    with pytest.raises(InputError) as e:
        load_vehicle(write(tmp_path, csv=_bad_row(3, "rear,front", "chassis,front")))
    assert Path(e.value.file).name == "hinges.csv"
    assert e.value.row == 3
    assert e.value.key == "parent"
    assert isinstance(e.value, ValueError)


# ---------------------------------------------------------------- property-based: never anything but InputError
FIELDS = sorted(HINGE_FIELDS)
UNITS = ["mm", "m", "kN", "N", "kN/mm", "N/m", "deg", "rad", "kN*m", "N*m/rad", "kg", "s", "ms",
         "km/h", "%", "-", "1", "", "[", "]", "mm]", "x"]

cell_text = st.one_of(
    st.sampled_from(["", " ", "0", "1", "-1", "1e400", "nan", "inf", "-inf", "0.5", "500 mm", "5 kN",
                     "50 kN/mm", "10 deg", "100 kN*m/rad", "abc", "front", "rear", "crush", "bend",
                     "prismatic", "revolute", "universal", "rigid", "torsion", "spring", "mirror", "free",
                     "elastic", '"', '"a,b"', "#", "1,2", "[1, 2]", "true", "1e5e5", "--1", ".", "e"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.text(max_size=12),
    st.builds(lambda n, u: f"{n} {u}", st.floats(-1e6, 1e6), st.sampled_from(UNITS)),
)

toml_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**63, 2**63 - 1),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=10),
              st.sampled_from(["15 kg", "56 km/h", "100 ms", "-5 kg", "0 kg", "1 t", "10 kHz", "mm", "kN",
                               "abc", "", "1e999 m/s", "box", "sphere", "mesh", "x", "free"])),
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(st.sampled_from(["type", "size", "radius", "file", "points",
                                                                "units", "x", "y"]), children, max_size=3)),
    max_leaves=8,
)


def toml_literal(v) -> str | None:
    """TOML text of a Python value (None: leave the key out)."""
    if v is None:
        return None
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\U{ord(c):08x}" for c in v) + '"'
    if isinstance(v, list):
        items = [toml_literal(x) for x in v]
        return "[" + ", ".join(x for x in items if x is not None) + "]"
    if isinstance(v, dict):
        items = [(k, toml_literal(x)) for k, x in v.items()]
        return "{" + ", ".join(f"{k} = {x}" for k, x in items if x is not None) + "}"
    raise TypeError(v)


BODY_KEYS = ["name", "mass", "cog", "inertia", "density", "shape", "shapes", "guide", "mas"]
SCENARIO_KEYS = ["speed", "duration", "sample_rate", "gravity", "gap", "cells", "cell_size", "cell_origin",
                 "step", "sped"]
CURVE_KEYS = ["points", "units", "file", "pts"]
CONTACT_KEYS = ["name", "body", "x", "y", "z", "curve", "unloading_stiffness", "radius", "clearance",
                "damping", "break_force", "curve_neg"]
VEHICLE_KEYS = ["name", "description", "hinges", "meta", "contacts"]


def replace_key(toml: str, section: str, key: str, literal: str | None) -> str:
    """Set (or delete, literal None) ``key`` in the first TOML table whose header line is ``section``."""
    lines = toml.split("\n")
    start = lines.index(section)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    body = [ln for ln in lines[start + 1:end] if not ln.startswith(f"{key} =")]
    if literal is not None:
        body.insert(0, f"{key} = {literal}")
    return "\n".join(lines[:start + 1] + body + lines[end:])


@st.composite
def malformed_vehicle(draw):
    toml = TOML
    for _ in range(draw(st.integers(0, 3))):
        section, keys = draw(st.sampled_from([
            ("[[body]]", BODY_KEYS), ("[scenario.frontal]", SCENARIO_KEYS), ("[curve.crush]", CURVE_KEYS),
            ("[curve.bend]", CURVE_KEYS), ("[[contact]]", CONTACT_KEYS), ("[vehicle]", VEHICLE_KEYS),
        ]))
        toml = replace_key(toml, section, draw(st.sampled_from(keys)), toml_literal(draw(toml_value)))
    if draw(st.integers(0, 9)) == 0:  # raw garbage appended to the TOML
        toml += draw(st.text(max_size=30))
    extra = {}
    if draw(st.integers(0, 4)) == 0 and "[curve.crush]\npoints" in toml:  # the crush curve from a CSV file
        toml = toml.replace("[curve.crush]\npoints", '[curve.crush]\nfile = "crush.csv"\npoints', 1)
        toml = replace_key(toml, "[curve.crush]", "points", None)
        toml = replace_key(toml, "[curve.crush]", "units", None)
        head = [draw(st.sampled_from(["deformation", "crush", "rotation", "force", "moment", "x", ""]))
                + draw(st.sampled_from(["", " [mm]", " [m]", " [kN]", " [deg]", " [kN*m]", " [kg]", " [mm"]))
                for _ in range(draw(st.integers(0, 3)))]
        lines = [",".join(head)] + [",".join(draw(st.lists(cell_text, max_size=3)))
                                    for _ in range(draw(st.integers(0, 4)))]
        extra["crush.csv"] = "\n".join(lines) + "\n"

    # the hinge CSV: shuffled and mutated header, rows with random, missing or extra cells
    names = [h for h in HEADER.split(",")]
    if draw(st.booleans()):
        names = draw(st.permutations(names))
    if draw(st.booleans()):
        i = draw(st.integers(0, len(names) - 1))
        base = names[i].split(" [")[0]
        names[i] = draw(st.one_of(
            st.sampled_from(FIELDS),
            st.builds(lambda u: f"{base} [{u}]", st.sampled_from(UNITS)),
            st.text(max_size=8),
        ))
    orig = HEADER.split(",")
    rows = []
    for template in draw(st.lists(st.sampled_from(ROWS), min_size=0, max_size=4)):
        cells = dict(zip(orig, template.split(",")))
        row = [cells.get(n, "") for n in names]
        for _ in range(draw(st.integers(0, 3))):
            row[draw(st.integers(0, len(row) - 1))] = draw(cell_text)
        cut = draw(st.integers(0, 2))
        if cut == 1:  # missing cells
            row = row[: draw(st.integers(0, len(row)))]
        elif cut == 2:  # extra cells
            row = row + draw(st.lists(cell_text, min_size=1, max_size=2))
        rows.append(",".join(c.replace(",", ";") if draw(st.booleans()) else c for c in row))
    csv = "\n".join([",".join(names), *rows]) + "\n"
    if draw(st.integers(0, 9)) == 0:
        csv = draw(st.text(max_size=60))
    return toml, csv, extra


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(malformed_vehicle())
def test_malformed_input_raises_only_input_error(case):
    toml, csv, extra = case
    with tempfile.TemporaryDirectory() as d:
        path = write(Path(d), toml=toml, csv=csv, extra=extra)
        try:
            v = load_vehicle(path)
        except InputError as e:
            assert str(e)
        else:
            assert isinstance(v, Vehicle)
            for j in v.joints:
                assert np.all(np.isfinite(j.frame)) and np.all(np.isfinite(j.location))
                for w in j.laws:
                    assert math.isfinite(w.unloading_stiffness) and w.unloading_stiffness > 0


def test_a_body_of_shape_and_density_with_its_own_cog_and_inertia_gets_its_mass_from_the_volume(tmp_path):
    """0.4 × 0.5 × 1.0 m of 500 kg/m³ is 100 kg; the given cog and inertia are kept."""
    toml = TOML.replace('mass = "100 kg"', 'density = "500 kg/m^3"\nshape = {type = "box", size = [0.4, 0.5, 1.0]}', 1)
    front = load_vehicle(write(tmp_path, toml=toml)).bodies[0]
    assert front.mass == pytest.approx(100.0, rel=1e-12)
    np.testing.assert_allclose(front.cog, [0.5, 0.0, 0.5])
    np.testing.assert_allclose(np.diag(front.inertia), [10.0, 10.0, 10.0])


def test_a_rebound_stiffness_of_zero_is_refused_with_what_is_allowed(tmp_path):
    import shutil
    car = shutil.copytree(ROOT / "vehicles" / "tube_crush", tmp_path / "tube")
    toml = car / "vehicle.toml"
    toml.write_text(toml.read_text().replace('unloading_stiffness = "2e9 N/m"',
                                             'unloading_stiffness = "2e9 N/m"\nrebound_stiffness = "0 N/m"'))
    with pytest.raises(InputError, match="rebound_stiffness.*allowed: a stiffness > 0"):
        load_vehicle(car)
