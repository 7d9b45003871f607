"""CalculiX reference traces (vehicles/tube_*/reference) and the hingebody vehicles derived
from them (scripts/fe_reference/). CI never runs ccx: it re-checks the stored traces and
runs the derived vehicles against them."""

import gzip
import hashlib
import json
import sys

import numpy as np
import pytest

import hingebody as hb
from hingebody.signals import cfc_filter

from .conftest import ROOT, VEHICLES

sys.path.insert(0, str(ROOT / "scripts" / "fe_reference"))
import deck
import derive

CRUSH, BENDING = VEHICLES / "tube_crush", VEHICLES / "tube_bending"
CASES = {"crush_500kg_15ms": CRUSH, "crush_500kg_25ms": CRUSH, "bending_2kg_20ms": BENDING,
         "bending_strike_2kg_20ms": BENDING}   # the last: a failed attempt, kept as evidence
SCENARIO = {derive.CONDITION_1: "500kg_15ms", "crush_500kg_25ms": "500kg_25ms"}

# tolerances, stated (see the vehicles' README.md for the measured values)
ENERGY_TOL = 0.005        # axial: |E_int + E_kin + E_contact - E_0| / E_0
WORK_TOL = 0.001          # axial: wall-force work over the crush vs E_0 - E_kin, of E_0
EXCESS_TOL = 0.001        # axial: element energies above E_0 - E_kin, of E_0
IMPULSE_ABS = 3.0         # axial: wall impulse vs momentum change of mass and tube [N*s]
MOMENT_WORK_TOL = 0.02    # bending: E_kin loss vs work of the root moment, of E_0
CRUSH_TOL = {"500kg_15ms": 0.5e-3, "500kg_25ms": 1.0e-3}   # max |crush error| [m]
VELOCITY_TOL = {"500kg_15ms": 0.02, "500kg_25ms": 0.04}   # max |v error| CFC180 [m/s]
DV_TOL = {"500kg_15ms": 0.03, "500kg_25ms": 0.15}    # velocity change at the end
RATING_MIN = {"500kg_15ms": 0.9, "500kg_25ms": 0.7}   # ISO/TS 18571 R of v0 - v


def fe(case: str) -> tuple[dict[str, np.ndarray], dict]:
    ref = CASES[case] / "reference"
    return derive.read_trace(ref / f"{case}.csv"), json.loads((ref / f"{case}.json").read_text())


def cfc180(t: np.ndarray, y: np.ndarray, slope: float = 0.0) -> np.ndarray:
    """CFC180 with 50 ms of steady pre-impact history prepended, as hingebody filters."""
    dt = t[1] - t[0]
    n = round(0.05 / dt)
    pre = y[0] + slope * dt * np.arange(-n, 0)
    return cfc_filter(np.r_[pre, y], dt, 180)[n:]


@pytest.fixture(scope="module")
def runs() -> dict[str, hb.CrashResult]:
    v = hb.load_vehicle(CRUSH)
    out = {case: hb.simulate(v, sc) for case, sc in SCENARIO.items()}
    out["bending_2kg_20ms"] = hb.simulate(hb.load_vehicle(BENDING))
    return out


# ------------------------------------------------------------------ (a) stored traces
@pytest.mark.parametrize("case", list(CASES))
def test_stored_deck_is_the_one_run_and_deck_py_writes_it(case, tmp_path):
    ref = CASES[case] / "reference"
    prov = json.loads((ref / f"{case}.json").read_text())
    stored = gzip.decompress((ref / prov["deck"]).read_bytes())
    assert hashlib.sha256(stored).hexdigest() == prov["deck sha256"]
    deck.write(deck.CASES[case], tmp_path / "d.inp")
    new, old = (tmp_path / "d.inp").read_text().splitlines(), stored.decode().splitlines()
    assert len(new) == len(old)
    # the same deck except the header comment and a shortened step duration
    diff = [i for i, (a, b) in enumerate(zip(new, old)) if a != b]
    assert all(i == 0 or old[i - 1].startswith("*DYNAMIC") for i in diff)
    assert prov["mass scaling"] == "none" and prov["ccx version"] == "2.20"


def test_quarter_deck_is_the_whole_decks_quarter(tmp_path):
    """The quarter case (tried for 150 mm, not stored: README.md) has exactly the whole deck's
    nodes with x, y >= 0, a quarter of its tube elements, the whole tube's mass once scaled, and
    a symmetry condition on every tube node in the planes x = 0 and y = 0."""
    import parse
    whole = deck.write(deck.CASES["crush_500kg_15ms_long"], tmp_path / "w.inp")
    quarter = deck.write(deck.CASES["crush_500kg_15ms_quarter"], tmp_path / "q.inp")

    def tube_and_ring(path) -> np.ndarray:
        nodes, wall = parse.read_deck_nodes(path, "NWALL")
        wall = set(wall)
        return np.array([c for n, c in nodes.items() if n not in wall])

    w, q = tube_and_ring(tmp_path / "w.inp"), tube_and_ring(tmp_path / "q.inp")
    w = w[(w[:, 0] > -1e-9) & (w[:, 1] > -1e-9)]
    assert {tuple(c) for c in q.round(6)} == {tuple(c) for c in w.round(6)}
    assert (quarter["elements"] - 5 * 5) * 4 == whole["elements"] - 10 * 10   # less the wall blocks
    assert quarter["moving mass [kg]"] == pytest.approx(whole["moving mass [kg]"], rel=1e-9)
    text = (tmp_path / "q.inp").read_text()
    tube = q[q[:, 2] < deck.CASES["crush_500kg_15ms_quarter"].length]   # the ring is held anyway
    for dof, axis in ((1, 0), (2, 1)):
        assert text.count(f", {dof}, {dof}\n") == np.sum(np.abs(tube[:, axis]) < 1e-9)


@pytest.mark.parametrize("case", [c for c in CASES if c.startswith("crush")])
def test_axial_energy_balance(case):
    tr, prov = fe(case)
    e0 = prov["initial kinetic energy [J]"]
    err = tr["internal energy [J]"] + tr["kinetic energy [J]"] + tr["contact energy [J]"] - e0
    assert np.max(np.abs(err)) <= ENERGY_TOL * e0
    # the kinetic energy lost is the work of the wall force over the crush (to within the
    # ring's axial vibration, which the kinetic energy carries)
    absorbed = e0 - tr["kinetic energy [J]"]
    f, u = tr["wall force [N]"], tr["crush [m]"]
    work = np.r_[0.0, np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(u))]
    assert np.max(np.abs(work - absorbed)) <= WORK_TOL * e0


@pytest.mark.parametrize("case", [c for c in CASES if c.startswith("crush")])
def test_axial_elements_hold_no_more_energy_than_the_mass_gave_up(case):
    """ccx's element (and contact) energies never exceed the kinetic energy lost by more than
    EXCESS_TOL of E_0. Condition 1's run broke this from 7.2 ms (104 mm) on, where the folds had left
    the contact-slave zone (the first 75 mm of tube) and energy appeared from nothing; the stored
    trace stops at 6.95 ms (README.md)."""
    tr, prov = fe(case)
    e0 = prov["initial kinetic energy [J]"]
    held = tr["internal energy [J]"] + tr["contact energy [J]"]
    assert np.max(held - (e0 - tr["kinetic energy [J]"])) <= EXCESS_TOL * e0


@pytest.mark.parametrize("case", [c for c in CASES if c.startswith("crush")])
def test_axial_wall_impulse_is_momentum_change(case):
    """The wall impulse stops the mass and the tube: m_ring dv plus the tube's momentum
    (its uncrushed part moves at the mass speed, the crushed part is at rest)."""
    tr, prov = fe(case)
    t, f, v, u = tr["time [s]"], tr["wall force [N]"], tr["mass velocity [m/s]"], tr["crush [m]"]
    impulse = np.r_[0.0, np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))]  # exact: f are
    # means over each sample's interval
    m_ring = prov["impact mass [kg]"]
    m_tube = prov["moving mass [kg]"] - m_ring
    p = m_ring * v + m_tube * (1.0 - u / (prov["tube length [mm]"] * 1e-3)) * v
    dp = p[0] - p
    # after the first 0.3 ms, within the ring's axial vibration (~5 mm/s on 500 kg)
    late = t >= 0.3e-3
    assert np.all(np.abs(impulse[late] - dp[late]) <= IMPULSE_ABS)


def test_bending_kinetic_energy_loss_is_root_moment_work():
    tr, prov = fe("bending_2kg_20ms")
    e0 = prov["initial kinetic energy [J]"]
    m, th = tr["root moment [N*m]"], tr["rotation [rad]"]
    work = np.r_[0.0, np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(th))]
    assert np.max(np.abs(e0 - tr["kinetic energy [J]"] - work)) <= MOMENT_WORK_TOL * e0
    # documented defect: ccx's element energies miss ~10 % of E_0 here (README.md)
    missing = e0 - tr["kinetic energy [J]"][-1] - tr["internal energy [J]"][-1]
    assert 0.05 * e0 < missing < 0.12 * e0


def test_derived_curves_are_the_stored_ones():
    tr, _ = fe(derive.CONDITION_1)
    pts = derive.crush_curve(tr)
    v = hb.load_vehicle(CRUSH)
    law = v.contacts[0].law
    assert np.allclose(law.curve.x, pts[:, 0], rtol=1e-3, atol=1e-7)
    assert np.allclose(law.curve.f, pts[:, 1], rtol=1e-4)
    assert law.unloading_stiffness >= np.max(np.diff(law.curve.f) / np.diff(law.curve.x))
    trb, _ = fe("bending_2kg_20ms")
    ptsb = derive.bending_curve(trb)
    lawb = hb.load_vehicle(BENDING).joints[0].laws[0]
    assert np.allclose(lawb.curve.x, ptsb[:, 0], rtol=1e-3, atol=1e-7)
    assert np.allclose(lawb.curve.f, ptsb[:, 1], rtol=1e-4)
    assert lawb.unloading_stiffness >= np.max(np.diff(lawb.curve.f) / np.diff(lawb.curve.x))


# ---------------------------------------------------- (b) hingebody against the FE traces
def _on_model_grid(res: hb.CrashResult, tr: dict, key: str) -> np.ndarray:
    return np.interp(res.time, tr["time [s]"], tr[key])


@pytest.mark.parametrize("case", list(SCENARIO))
def test_tube_crush_matches_fe(case, runs):
    """Condition 1 (the curve's source) and condition 2 (25 m/s, not used for the curve)."""
    res, (tr, prov), sc = runs[case], fe(case), SCENARIO[case]
    t = res.time
    assert t[-1] == pytest.approx(tr["time [s]"][-1], abs=1e-9)
    crush = res.hinges["tube"]["deformation [m]"]
    assert np.max(np.abs(crush - _on_model_grid(res, tr, "crush [m]"))) <= CRUSH_TOL[sc]
    v0 = prov["speed [m/s]"]
    v_fe = cfc180(t, _on_model_grid(res, tr, "mass velocity [m/s]"))
    v_hb = res["mass: velocity x [m/s]"]
    assert np.max(np.abs(v_hb - v_fe)) <= VELOCITY_TOL[sc]
    d_fe = cfc180(t, _on_model_grid(res, tr, "mass displacement [m]"), slope=v0)
    assert np.max(np.abs(res["mass: displacement x [m]"] - d_fe)) <= CRUSH_TOL[sc]
    # velocity change at the end, unfiltered (hingebody's from its kinetic energy)
    dv_hb = v0 - np.sqrt(2.0 * res["energy kinetic [J]"][-1] / res.summary["mass [kg]"])
    dv_fe = v0 - tr["mass velocity [m/s]"][-1]
    assert dv_hb == pytest.approx(dv_fe, rel=DV_TOL[sc])
    metrics = pytest.importorskip("hingebody.metrics")
    grid = np.arange(0.0, t[-1] + 1e-12, 1e-4)
    r = metrics.iso18571(grid, np.interp(grid, t, v0 - v_fe), np.interp(grid, t, v0 - v_hb))
    assert r["overall R"] >= RATING_MIN[sc]


def test_tube_bending_matches_fe(runs):
    res, (tr, _) = runs["bending_2kg_20ms"], fe("bending_2kg_20ms")
    th = res.hinges["root_bending"]["deformation [rad]"]
    th_fe = _on_model_grid(res, tr, "rotation [rad]")
    assert np.max(np.abs(th - th_fe)) <= 0.002
    om = np.gradient(th, res.time)
    om_fe = _on_model_grid(res, tr, "angular velocity [rad/s]")
    late = res.time >= 0.1e-3            # after the stopper has halted the base
    assert np.max(np.abs(om[late] - om_fe[late])) <= 0.07 * om_fe[0]
