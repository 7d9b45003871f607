"""Closed-form mass properties of the primitives against trimesh's measurement of the drawn mesh."""

import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hingebody import shapes

from .conftest import VEHICLES

SOLIDS = [
    {"type": "box", "size": [0.3, 1.2, 0.45], "center": [-1.0, 0.2, 0.5]},
    {"type": "cylinder", "radius": 0.12, "length": 0.5, "center": [0.1, -0.3, 0.2], "axis": [1.0, 2.0, -0.5]},
    {"type": "tube", "radius": 0.05, "inner_radius": 0.04, "length": 0.8, "center": [0.0, 0.4, 0.1],
     "axis": [0.0, 1.0, 0.0]},
]


@pytest.mark.parametrize("spec", SOLIDS, ids=lambda s: s["type"])
def test_closed_form_equals_trimesh_integration_of_the_drawn_mesh(spec):
    mesh = shapes.primitive(spec, Path("."))
    volume, center, inertia = shapes._closed_form(spec)
    assert volume == pytest.approx(mesh.volume, rel=1e-12)
    np.testing.assert_allclose(center, mesh.center_mass, atol=1e-12)
    np.testing.assert_allclose(inertia, mesh.moment_inertia, atol=1e-12 * np.abs(mesh.moment_inertia).max())


def test_a_24_sided_prism_is_short_of_the_round_cylinder_by_the_polygon_area_ratio():
    spec = {"type": "cylinder", "radius": 0.1, "length": 1.0}
    volume, _, inertia = shapes._closed_form(spec)
    ratio = 24 * math.sin(2 * math.pi / 24) / (2 * math.pi)  # area of the inscribed 24-gon / circle
    assert volume == pytest.approx(math.pi * 0.1**2 * ratio, rel=1e-14)
    assert inertia[2, 2] / volume == pytest.approx(0.1**2 / 2, rel=0.02)  # solid cylinder: m r^2 / 2


def test_union_with_a_given_mass_spreads_it_by_volume():
    a = {"type": "box", "size": [1.0, 1.0, 1.0], "center": [0.0, 0.0, 0.0]}
    b = {"type": "box", "size": [1.0, 1.0, 1.0], "center": [3.0, 0.0, 0.0]}
    mass, cog, inertia = shapes.Shapes((a, b), Path(".")).mass_properties(mass=10.0, density=None)
    assert mass == pytest.approx(10.0)
    np.testing.assert_allclose(cog, [1.5, 0.0, 0.0], atol=1e-15)
    own = 5.0 * (1 + 1) / 12  # each 5 kg unit cube about its centre
    np.testing.assert_allclose(np.diag(inertia), [2 * own, 2 * own + 2 * 5.0 * 1.5**2, 2 * own + 2 * 5.0 * 1.5**2])


def test_loading_a_vehicle_of_primitives_needs_no_trimesh_and_its_mesh_comes_on_demand():
    code = ("import json, sys, pickle; from hingebody.vehicle_reader import load_vehicle; "
            f"v = load_vehicle({str(VEHICLES / 'gcm')!r}); assert 'trimesh' not in sys.modules; "
            "b = pickle.loads(pickle.dumps(v)).bodies[0]; "
            "assert b.mesh.is_volume and 'trimesh' in sys.modules; print(json.dumps(b.mesh.bounds.tolist()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    lo, hi = np.array(json.loads(out))
    assert np.all(hi > lo)


def test_body_mesh_is_built_once():
    s = shapes.Shapes((SOLIDS[0], SOLIDS[1]), Path("."))
    assert s.mesh is s.mesh
    assert pickle.loads(pickle.dumps(s)).mesh.volume == pytest.approx(s.mesh.volume)
