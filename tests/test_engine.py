"""The exudyn engine against the numpy law, hand calculations and physics."""

import gc
import pickle
from dataclasses import replace

import numpy as np
import pytest

import hingebody as hb
from hingebody.engine import CrashModel, law_response
from hingebody.laws import Curve, HingeLaw, LawBank, Variation, run_history
from hingebody.units import G0

from .conftest import VEHICLES

PEAK = Curve("peak", [0.0, 0.01, 0.05, 0.2], [0.0, 80e3, 50e3, 60e3])
OWN_NEG = Curve("neg", [0.0, 0.02, 0.1], [0.0, 30e3, 35e3])
LAWS = {
    "mirror": HingeLaw(PEAK, 1e7),
    "own negative curve": HingeLaw(PEAK, 1e7, negative=OWN_NEG),
    "free (contact)": HingeLaw(PEAK, 1e7, negative="free"),
    "elastic tension": HingeLaw(PEAK, 1e7, negative="elastic"),
    "densification": HingeLaw(PEAK, 1e7, negative="free", densification=(0.12, 5e7)),
    "break force": HingeLaw(PEAK, 1e7, break_force=70e3),
    "break deformation": HingeLaw(PEAK, 1e7, break_deformation=0.1),
    "clearance": HingeLaw(PEAK, 1e7, negative="free", clearance=0.03),
}


def _history(n: int = 1200, dt: float = 1e-4) -> np.ndarray:
    t = dt * np.arange(n)
    return 0.16 * np.sin(2 * np.pi * t / 0.06) * np.minimum(t / 0.04, 1.0) + 0.02 * np.sin(2 * np.pi * t / 0.011)


@pytest.mark.parametrize("name", list(LAWS))
def test_exudyn_stepper_follows_the_numpy_law(name):
    """The solver coupling (linear pieces, re-linearization, commit) applies what the numpy law
    gives on a cyclic history, for every kind of law; the law itself is checked against hand
    calculations in test_laws.py and below."""
    law, x = LAWS[name], _history()
    ex = law_response(law, x, 1e-4, scale=1.3)
    np.testing.assert_allclose(ex["x"], x, rtol=0, atol=1e-12)
    ref = run_history(law, ex["x"], scale=1.3)
    assert np.abs(ref.force).max() > 10e3  # the history really loads the law
    np.testing.assert_allclose(ex["force"], ref.force, rtol=1e-8, atol=1e-3)


def test_exudyn_damping_equals_numpy_law():
    law, x = LAWS["free (contact)"], _history()
    ex = law_response(law, x, 1e-4, damping=2e4)
    bank, xp, broken = LawBank([law]), np.zeros(1), np.zeros(1, dtype=bool)
    expected = []
    for xi, vi in zip(ex["x"], ex["v"]):
        expected.append(bank.force(np.array([xi]), vi, xp, broken, 1.0, 2e4)[0])
        xp, broken = bank.commit(np.array([xi]), xp, broken)
    expected = np.array(expected)
    assert np.abs(expected - run_history(law, x).force).max() > 1e3  # damping matters here
    np.testing.assert_allclose(ex["force"], expected, rtol=1e-8, atol=1e-3)
    assert ex["force"].min() >= 0.0  # a contact never pulls


def _peak_curve(x: float) -> float:
    """PEAK written out by hand: (0, 0), (10 mm, 80 kN), (50 mm, 50 kN), (200 mm, 60 kN)."""
    if x <= 0.01:
        return 8e6 * x
    if x <= 0.05:
        return 80e3 - 7.5e5 * (x - 0.01)
    return 50e3 + 10e3 / 0.15 * (x - 0.05)


def test_exudyn_hinge_force_against_hand_calculation():
    """The force exudyn applies (connector sensor) on the prescribed path 0 → 30 → 10 → 60 mm,
    against values worked out by hand from PEAK with k = 1e7 N/m and a mirror negative side."""
    knots = (0.0, 0.03, 0.01, 0.06)
    x = np.concatenate([np.linspace(a, b, 201)[:-1] for a, b in zip(knots[:-1], knots[1:])] + [[0.06]])
    f = law_response(LAWS["mirror"], x, 1e-4)["force"]
    # loading: k is above the first slope (8e6 N/m), so the hinge rides the curve from 0
    for i in (50, 100, 199):
        assert f[i] == pytest.approx(_peak_curve(x[i]), rel=1e-9)
    # unloading from 65 kN at 30 mm: xp = 30 - 6.5 = 23.5 mm, elastic down to it; below it the
    # negative envelope at positive deformation is the curve at 0: zero force, down to 10 mm
    assert x[250] == pytest.approx(0.025) and f[250] == pytest.approx(1e7 * (0.025 - 0.0235), rel=1e-9)
    assert f[399] == pytest.approx(0.0, abs=1e-6)
    # reloading from xp = 10 mm: elastic until it meets the falling segment at 17.4 mm
    assert x[420] == pytest.approx(0.015) and f[420] == pytest.approx(1e7 * 0.005, rel=1e-9)
    assert x[520] == pytest.approx(0.04) and f[520] == pytest.approx(_peak_curve(0.04), rel=1e-9)
    assert f[-1] == pytest.approx(_peak_curve(0.06), rel=1e-9)


def test_structural_damping_dissipates_pi_c_omega_a2_and_nothing_in_crush():
    """On the elastic line a dashpot c dissipates π·c·ω·A² per cycle of x = A·sin(ωt); on the
    loading curve the structural damper adds nothing, where a viscous one adds c·v."""
    plateau = HingeLaw(Curve("plateau", [0.0, 1.0], [50e3, 50e3]), 1e7)  # elastic within ±5 mm
    c, dt, w, amp = 2e3, 1e-5, 2 * np.pi * 50.0, 1e-3
    t = dt * np.arange(int(round(0.02 / dt)) + 1)  # one period
    ex = law_response(plateau, amp * np.sin(w * t), dt, structural=c)
    assert np.abs(ex["force"]).max() < 50e3  # stayed elastic
    assert np.trapezoid(ex["force"], ex["x"]) == pytest.approx(np.pi * c * w * amp**2, rel=5e-3)
    # crushing PEAK at 2 m/s: at 120 mm the structural damper leaves the force on the curve
    v0, xr = 2.0, 2.0 * 1e-4 * np.arange(801)
    structural = law_response(LAWS["mirror"], xr, 1e-4, structural=5e4)["force"]
    viscous = law_response(LAWS["mirror"], xr, 1e-4, damping=5e4)["force"]
    assert structural[600] == pytest.approx(_peak_curve(xr[600]), rel=1e-6)
    assert viscous[600] == pytest.approx(_peak_curve(xr[600]) + 5e4 * v0, rel=1e-3)


@pytest.fixture(scope="module")
def krash1():
    return hb.load_vehicle(VEHICLES / "krash" / "model1.toml")


def test_krash_model1_hand_calculation(krash1):
    """Seed 004: 163,207 N on 1000 kg from 15.65 m/s gives 16.64 g for 96 ms over 0.75 m."""
    r = hb.simulate(krash1)
    t, a = r.time, r.acceleration("cg", cfc=None)
    plateau = a[(t > 0.01) & (t < 0.085)]
    assert plateau.mean() == pytest.approx(-16.64, rel=0.01)
    v = r["cg: velocity x [m/s]"]
    t0 = t[np.argmax(v < 0)]
    assert t0 == pytest.approx(0.096, rel=0.01)
    p = r.pulse["cg"]
    assert p["time to zero velocity [s]"] == pytest.approx(0.096, rel=0.01)
    assert p["dynamic crush [m]"] == pytest.approx(0.75, rel=0.01)
    # rebound from the springs' elastic energy, 2·F²/(2k), returned to the 1000 kg car
    e_el = 2 * 81603.0**2 / (2 * 5e7)
    assert -v.min() == pytest.approx(np.sqrt(2 * e_el / 1000.0), rel=0.05)
    assert p["rebound velocity [m/s]"] == pytest.approx(np.sqrt(2 * e_el / 1000.0), rel=0.05)


def test_damping_ratio_adds_viscous_force():
    """10 % damping: at first contact the force is 2·(F0 + c·v0) with c = 2ζ√(k·m)."""
    v = hb.load_vehicle(VEHICLES / "krash" / "model1_damping10.toml")
    r = hb.simulate(v)
    c = 2 * 0.10 * np.sqrt(5e7 * 1000.0)
    a = r.acceleration("cg", cfc=None)
    # the second output sample: the springs are on the loading line, velocity ~ v0
    vel = r["cg: velocity x [m/s]"][2]
    assert -a[2] * G0 * 1000 == pytest.approx(2 * (81603.0 + c * vel), rel=0.02)
    assert r.summary["energy balance error [% of initial kinetic energy]"] < 0.5


def test_group_scale_factor_is_physical(krash1):
    """Doubling the longitudinals' force doubles the deceleration and halves the crush."""
    model = CrashModel(krash1)
    base, stiff = model.run(), model.run({"contact": 2.0})
    expected = 2 * base.acceleration("cg", cfc=None)[200]
    assert stiff.acceleration("cg", cfc=None)[200] == pytest.approx(expected, rel=1e-3)
    assert stiff.pulse["cg"]["dynamic crush [m]"] == pytest.approx(base.pulse["cg"]["dynamic crush [m]"] / 2, rel=0.01)
    from hingebody.errors import InputError
    with pytest.raises(InputError, match="scales: unknown group") as e:  # what the CLI reports (issue 32 §5)
        model.run({"bonnet": 1.2})
    assert e.value.key == "scales"
    with pytest.raises(ValueError, match="positive"):
        model.run({"contact": -1.0})
    with pytest.raises(ValueError, match="allowed: 1e-3 to 1e3"):
        model.run({"contact": 1e30})


@pytest.mark.parametrize("vehicle", ["frame3d", "gcm"])
def test_barrier_impulse_equals_momentum_change(vehicle):
    """The wall's impulse up to a recorded pose equals the vehicle's momentum change Σ m·Δv over
    its bodies (CoG velocities recorded at the poses) to 0.5 %."""
    v = hb.load_vehicle(VEHICLES / vehicle)
    r = hb.simulate(v)
    t_pose = r.poses["time [s]"]
    k = int(np.flatnonzero(t_pose <= 0.08)[-1])  # well into the crash, after the peak
    mass = np.array([b.mass for b in v.bodies])
    momentum_change = float(mass @ (r.scenario["speed [m/s]"] - r.poses["velocity [m/s]"][k, :, 0]))
    f, t = r["barrier force [N]"], r.time
    upto = t <= t_pose[k] + 1e-12
    impulse = float(np.trapezoid(f[upto], t[upto]))
    assert momentum_change > 0.3 * v.mass * r.scenario["speed [m/s]"]  # the crash is well under way
    assert impulse == pytest.approx(momentum_change, rel=5e-3)
    grid_total = r.cells.sum(axis=(1, 2)) + r["barrier force outside cells [N]"]
    np.testing.assert_allclose(grid_total, r["barrier force [N]"], rtol=1e-12, atol=1e-9)


def test_breakage_in_exudyn_mount_carries_nothing_after_break():
    v = hb.load_vehicle(VEHICLES / "krash" / "model6.toml")
    r = hb.simulate(v)
    t_break = r.summary["broken hinges [s]"]["mount_L"]
    h = r.hinges["mount_L"]
    assert 0.005 < t_break < 0.025  # paper: 14.5 ms
    after = r.time > t_break + 2e-4
    assert np.all(h["force [N]"][after] == 0.0)
    # the force never exceeds the break force; it fades out from it within a few samples
    peak = np.abs(h["force [N]"]).max()
    assert 0.95 * 98100.0 < peak <= 98100.0 * (1 + 1e-9)


def _all_vehicle_scenarios():
    for path in sorted(VEHICLES.glob("**/*.toml")):
        if path.name == "vehicle.toml" or path.parent.name == "krash":
            v = hb.load_vehicle(path)
            for s in v.scenarios:
                yield pytest.param(path, s, id=f"{path.parent.name}/{path.stem}:{s}")


@pytest.mark.parametrize("path,scenario", list(_all_vehicle_scenarios()))
def test_energy_balance_of_every_shipped_vehicle(path, scenario):
    r = hb.simulate(hb.load_vehicle(path), scenario)
    assert r.summary["energy balance error [% of initial kinetic energy]"] < 0.5
    absorbed = r["energy hinges [J]"][-1] + r["energy contacts [J]"][-1]
    assert absorbed > 0.01 * r["energy kinetic [J]"][0]  # the crash really happened (FE cases run ~1 ms)


def test_rerun_is_bitwise_equal_to_fresh_build_and_pickles(krash1):
    v = hb.load_vehicle(VEHICLES / "frame3d")
    model = CrashModel(v)
    first = model.run({"bumper": 0.7})
    model.run({"frame": 1.4})  # a different run in between leaves no trace
    again = model.run({"bumper": 0.7})
    fresh = CrashModel(v).run({"bumper": 0.7})
    clone = pickle.loads(pickle.dumps(model)).run({"bumper": 0.7})
    for other in (again, fresh, clone):
        for key in first.channels:
            assert np.array_equal(first[key], other[key]), key
    assert pickle.loads(pickle.dumps(first)).channels.keys() == first.channels.keys()


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 2**20


def test_repeated_builds_do_not_grow_memory(krash1):
    short = krash1.with_scenario(replace(krash1.scenario(), duration=0.02, name="short"))
    for _ in range(10):
        CrashModel(short, "short").run()
    gc.collect()
    before = _rss_mb()
    for _ in range(100):
        CrashModel(short, "short").run()
    gc.collect()
    assert _rss_mb() - before < 5.0


def test_nan_in_the_solve_is_reported_with_time_and_hinges(krash1):
    """A NaN that reaches the solver (a NaN damping coefficient set through the API, past the
    reader's checks) ends in SimulationError, never in a silent NaN result."""
    law = replace(krash1.contacts[0].law, damping=float("nan"))
    v = replace(krash1, contacts=(replace(krash1.contacts[0], law=law), krash1.contacts[1]))
    with pytest.raises(hb.SimulationError, match=r"diverged near t = \d+\.\d+ ms.*longitudinal_"):
        CrashModel(v).run()


def test_energy_balance_warning_for_too_stiff_a_contact(krash1):
    law = replace(krash1.contacts[0].law, unloading_stiffness=1e16, curve=Curve("wall", [0.0, 1.0], [0.0, 1e16]))
    v = replace(krash1, contacts=(replace(krash1.contacts[0], law=law),))
    scen = replace(krash1.scenario(), step=1e-3, duration=0.02, sample_rate=1000.0)
    with pytest.warns(hb.SimulationWarning, match="energy balance error"):
        CrashModel(v, scen).run()


def test_run_refuses_scale_factors_of_the_wrong_type(krash1):
    model = CrashModel(krash1)
    for bad, what in (({"contact": "0.8"}, "str"), (0.8, "mapping"), ({"contact": True}, "bool")):
        with pytest.raises(TypeError, match=what):
            model.run(bad)
    assert model.run({"contact": np.float64(1.0)}).pulse["cg"]["peak [g]"] < 0  # numpy numbers are numbers


def test_ctrl_c_during_a_solve_is_an_interruption_not_a_divergence(tmp_path):
    import shutil
    import signal
    import subprocess
    import sys
    import time
    car = shutil.copytree(VEHICLES / "gcm", tmp_path / "gcm")  # a 3 s crash: still solving when Ctrl-C comes
    toml = car / "vehicle.toml"
    toml.write_text(toml.read_text().replace('duration = "150 ms"', 'duration = "3 s"'))
    p = subprocess.Popen([sys.executable, "-m", "hingebody.cli", "simulate", str(car)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)  # imports and build done, the crash under way
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, (out, err)
    assert "interrupted" in err and "diverged" not in err and "Traceback" not in err


@pytest.fixture(scope="module")
def tube():
    return hb.load_vehicle(VEHICLES / "tube_crush")


def test_an_onset_delays_the_crush_by_the_free_flight_it_adds(tube):
    """An onset of 7.5 mm on the tube's contact law: the mass flies 7.5 mm further at 15 m/s
    before it touches, so the wall force is the raw run's, 0.5 ms (10 samples) later."""
    model = CrashModel(tube, "500kg_15ms")
    raw, late = model.run({}), model.run({"tube": Variation(onset=0.0075)})
    f, g = raw["barrier force [N]"], late["barrier force [N]"]
    assert np.all(g[:10] == 0.0) and late.variations == {"tube": {"onset": 0.0075, "stretch": 1.0, "unloading": 1.0}}
    np.testing.assert_allclose(g[10:], f[:-10], rtol=0, atol=1e-9 * f.max())


def test_a_stretch_is_the_same_crush_of_a_heavier_slower_mass(tube):
    """m·ẍ = −F(x/λ) is, in y = x/λ, (λm)·ÿ = −F(y) with ẏ(0) = v₀/λ: the tube stretched by 1.25
    crushes 1.25 times as far as the raw tube under a 1.25× heavier mass at v₀/1.25, with the same
    force at every instant."""
    lam = 1.25
    sc = tube.scenario("500kg_15ms")
    heavy = replace(tube, bodies=tuple(replace(b, mass=b.mass * lam) for b in tube.bodies))
    stretched = CrashModel(tube, sc).run({"tube": Variation(stretch=lam)})
    slow = CrashModel(heavy, replace(sc, speed=sc.speed / lam)).run({})
    x, y = stretched.hinges["tube"]["deformation [m]"], slow.hinges["tube"]["deformation [m]"]
    np.testing.assert_allclose(x, lam * y, rtol=0, atol=1e-9 * x.max())
    np.testing.assert_allclose(stretched["barrier force [N]"], slow["barrier force [N]"], rtol=0,
                               atol=1e-9 * slow["barrier force [N]"].max())


def test_a_variation_that_makes_an_invalid_law_is_refused_before_the_run(tube):
    with pytest.raises(ValueError, match="hinge 'tube': .*dead space"):  # the tube has no clearance to give up
        CrashModel(tube, "500kg_15ms").run({"tube": Variation(onset=-0.01)})


@pytest.mark.parametrize("engine", ["redundant", "tree"])
def test_a_rebound_law_gives_back_its_stored_energy_as_rebound_speed(tmp_path, engine):
    """Seed 000's one-element car with a rebound law on its front structure (k_r = 5 MN/m): all the
    crush energy ½mv₀² is in the spring at the largest crush x_m, the law stores F(x_m)²/2k at the
    knee (k = max(k_r, F/x_m, F²/2W), laws.py), and that energy comes back as ½m·v_r²: 4.23 m/s,
    against 0.30 m/s of the present law."""
    import shutil
    car = shutil.copytree(VEHICLES / "one_element", tmp_path / "car")
    rows = (car / "contacts.csv").read_text().splitlines()
    (car / "contacts.csv").write_text("\n".join(r + (",rebound_stiffness [N/m]" if r.startswith("name,") else
                                                     ",5e6" if r and not r.startswith("#") else "")
                                                for r in rows) + "\n")
    v = hb.load_vehicle(car)
    run = CrashModel(v, engine=engine).run({})
    law, m, v0 = v.contacts[0].law, v.mass, v.scenario("usncap").speed
    x_m = run.hinges["front_structure"]["deformation [m]"].max()
    f_m = float(law.curve(x_m))
    k = max(law.rebound_stiffness, f_m / x_m, f_m ** 2 / (m * v0 ** 2))
    assert -run["B_pillar: velocity x [m/s]"][-1] == pytest.approx(np.sqrt(f_m ** 2 / k / m), rel=1e-3)
    assert run.summary["energy balance error [% of initial kinetic energy]"] < 0.01


def test_a_channel_without_its_unit_resolves_when_one_has_that_name(krash1):
    """Issue 32 §5: result["cg: acceleration x CFC60"] is the [g] channel; an unknown name fails
    listing names with their units."""
    r = CrashModel(krash1).run()
    np.testing.assert_array_equal(r["cg: acceleration x CFC60"], r["cg: acceleration x CFC60 [g]"])
    np.testing.assert_array_equal(r["time"], r["time [s]"])
    with pytest.raises(KeyError, match=r"named with their units, e.g. 'cg: acceleration x \[g\]'"):
        r["cg: accel"]
