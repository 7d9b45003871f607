"""Tests for hingebody.metrics: seed error measures, ISO/TS 18571 rating, compare and the CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

from hingebody import signals
from hingebody.cli import main
from hingebody.errors import InputError
from hingebody.metrics import (
    compare,
    compare_traces,
    error_sum_abs,
    f_norm_eq27,
    format_table,
    iso18571,
    normalised_l2,
)
from hingebody.plot_overlays import plot_overlays
from hingebody.readers import read_ev5
from hingebody.trace import SAE_J211, Trace

from .conftest import REFERENCE_10146 as REF
from .conftest import needs_10146

DT = 1e-4
T = np.round(np.arange(-0.01, 0.15, DT), 10)


def pulse(shift=0.0, scale=1.0, peak=40.0, length=0.1):
    """Haversine deceleration pulse [g] starting at ``shift`` [s]."""
    s = np.clip((T - shift) / length, 0.0, 1.0)
    return -scale * peak * np.sin(np.pi * s) ** 2


def trace(values, name="a", **kw):
    return Trace(name=name, quantity="acceleration", unit="g", time=T, values=values,
                 filter_class="CFC60", source={"impact speed [m/s]": 15.0}, **kw)


# ---------------------------------------------------------------- seed measures
def test_seed001_error_hand_computed():
    assert error_sum_abs([0, 1, 2, 3], [0, 2, 2, 1]) == pytest.approx(3.0)
    assert error_sum_abs(pulse(), pulse()) == 0.0
    with pytest.raises(ValueError, match="differ in shape"):
        error_sum_abs([1, 2], [1, 2, 3])


def test_seed000_error_hand_computed():
    # ∫Δ² dt = 4 (trapezoid), T = 2, f_norm = max|y| = 2  ->  e = 4 / (2 * 2) = 1
    assert normalised_l2([0, 1, 2], [0, 2, 0], [0, 0, 0]) == pytest.approx(1.0)
    assert normalised_l2([0, 1, 2], [0, 2, 0], [0, 0, 0], f_norm=4.0) == pytest.approx(0.5)
    assert normalised_l2(T, pulse(), pulse()) == 0.0
    assert f_norm_eq27(4.0, [4.0, -16.0]) == pytest.approx(8.0)  # sqrt(4 * 16)


# ---------------------------------------------------------------- ISO/TS 18571
def test_iso18571_identical_is_one():
    s = iso18571(T, pulse(), pulse())
    assert s == {"corridor": 1.0, "phase": 1.0, "magnitude": 1.0, "slope": 1.0, "overall R": 1.0}


def test_iso18571_matches_the_published_examples():
    """The two examples of the objective-rating-metrics 1.3 README (its sdist's README.md), with their
    signals as published: sin(20 t) against 1.3 sin(20 t) rates R = 0.713; sin(20 t) against itself
    10 ms later, both cut to the common window, rates R = 0.815."""
    time_ = np.arange(0, 0.150, 0.0001)
    scaled = iso18571(time_, np.sin(time_ * 20), np.sin(time_ * 20) * 1.3)
    assert scaled["overall R"] == pytest.approx(0.713, abs=5e-4)
    ref = np.vstack((time_ + 0.02, np.sin(time_ * 20))).T
    comp = np.vstack((time_ + 0.03, np.sin(time_ * 20))).T
    start, end = max(ref[0, 0], comp[0, 0]), min(ref[-1, 0], comp[-1, 0])
    ref_cut = ref[(ref[:, 0] >= start) & (ref[:, 0] <= end)]
    comp_cut = comp[(comp[:, 0] >= start) & (comp[:, 0] <= end)]
    offset = iso18571(ref_cut[:, 0], ref_cut[:, 1], comp_cut[:, 1])
    assert offset["overall R"] == pytest.approx(0.815, abs=5e-4)
    # the direction each sub-score must move: scale costs magnitude, not phase; an offset the reverse
    assert scaled["phase"] == 1.0 and scaled["magnitude"] < 1.0
    assert offset["magnitude"] == 1.0 and offset["phase"] < 1.0


def test_iso18571_needs_10_khz():
    with pytest.raises(ValueError, match="10 kHz"):
        iso18571(T[::2], pulse()[::2], pulse()[::2])


# ---------------------------------------------------------------- compare
def test_compare_identical_traces():
    c = compare({"m": trace(pulse(), "m")}, {"r": trace(pulse(), "r")}, {"m": "r"})["m"]
    assert c["ISO 18571"]["overall R"] == 1.0
    assert c["seed 001 error (Eq. 2.1)"] == 0.0 and c["seed 000 error (Eq. 24)"] == 0.0
    assert c["unit"] == "m/s^2" and c["window [s]"] == pytest.approx((-0.01, 0.1499))
    for fig in c["pulse"].values():
        assert fig["difference"] == pytest.approx(0.0, abs=1e-12)
    assert c["pulse"]["peak [g]"]["model"] == pytest.approx(-40.0, abs=0.01)
    assert "m" in format_table({"m": c})


def test_compare_turns_an_sae_z_channel_into_the_model_frame():
    # one vertical motion: the model's z points up, the test's (SAE J211) down, so the recorded
    # values are opposite; compared in one frame they are the same signal
    up = 12.0 * np.sin(2 * np.pi * T / 0.05) * (T > 0)
    sae = {"frame": SAE_J211, "direction": "Z", "impact speed [m/s]": 15.0}
    test = Trace(name="r", quantity="acceleration", unit="g", time=T, values=-up, filter_class="CFC60", source=sae)
    c = compare({"m": trace(up, "m")}, {"r": test}, {"m": "r"})["m"]
    assert c["ISO 18571"]["overall R"] == 1.0 and c["seed 001 error (Eq. 2.1)"] == 0.0
    assert "negated from SAE J211" in c["reference sign"]
    same = compare({"m": trace(up, "m")}, {"r": trace(up, "r")}, {"m": "r"})["m"]  # no frame: as recorded
    assert same["ISO 18571"]["overall R"] == 1.0 and "reference sign" not in same


def test_compare_window_and_units():
    # model in m/s^2 on 0..0.1 s, reference in g from -0.01 s: window is the overlap, SI units
    t = np.round(np.arange(0.0, 0.1, DT), 10)
    model = Trace(name="m", quantity="acceleration", unit="m/s^2", time=t,
                  values=np.interp(t, T, pulse()) * signals.G, filter_class="CFC60")
    c = compare_traces(model, trace(pulse(), "r"), v0=15.0)
    assert c["window [s]"] == pytest.approx((0.0, 0.0999))
    assert c["seed 001 error (Eq. 2.1)"] == pytest.approx(0.0, abs=1e-9)
    assert c["impact speed [m/s]"] == {"model": 15.0, "reference": 15.0}


def test_pulse_figures_use_each_traces_own_speed():
    slow = trace(pulse(), "m")
    slow.source["impact speed [m/s]"] = 10.0
    c = compare_traces(slow, trace(pulse(), "r"))
    assert c["impact speed [m/s]"] == {"model": 10.0, "reference": 15.0}
    expected = signals.pulse_figures(T, pulse() * signals.G, 10.0)["dynamic crush [m]"]
    assert c["pulse"]["dynamic crush [m]"]["model"] == pytest.approx(expected)
    assert c["pulse"]["dynamic crush [m]"]["difference"] < 0


def test_compare_honours_valid_until():
    ref = trace(pulse(), "r", valid_until=0.067)
    c = compare({"m": trace(pulse(scale=1.5), "m")}, {"r": ref}, {"m": "r"})["m"]
    assert c["window [s]"][1] <= 0.067 + 1e-12
    assert c["pulse"]["peak [g]"]["reference"] == pytest.approx(pulse()[T <= 0.067].min(), abs=1e-9)


def test_compare_errors():
    m, r = {"m": trace(pulse(), "m")}, {"r": trace(pulse(), "r")}
    with pytest.raises(InputError, match="no model channel 'x'"):
        compare(m, r, {"x": "r"})
    with pytest.raises(InputError, match="no reference channel 'y'"):
        compare(m, r, {"m": "y"})
    with pytest.raises(InputError, match="no channels to compare"):
        compare(m, r, {})
    force = Trace(name="f", quantity="force", unit="kN", time=T, values=np.ones(T.size))
    with pytest.raises(InputError, match=r"\(acceleration \[g\]\) and reference channel 'f' \(force \[kN\]\) "
                                         "measure different"):
        compare(m, {"f": force}, {"m": "f"})
    late = Trace(name="late", quantity="acceleration", unit="g", time=T + 1.0, values=pulse())
    with pytest.raises(InputError, match="overlap by less than"):
        compare(m, {"late": late}, {"m": "late"})


def test_force_channels_use_eq27_normaliser():
    f1 = Trace(name="f1", quantity="force", unit="kN", time=T, values=-pulse(peak=100.0))
    f2 = Trace(name="f2", quantity="force", unit="kN", time=T, values=-pulse(peak=400.0))
    m = {"m1": Trace(name="m1", quantity="force", unit="kN", time=T, values=-pulse(peak=90.0)),
         "m2": Trace(name="m2", quantity="force", unit="kN", time=T, values=-pulse(peak=400.0))}
    c = compare(m, {"f1": f1, "f2": f2}, {"m1": "f1", "m2": "f2"})
    t = np.round(np.arange(-0.01, 0.1499 + DT / 2, DT), 10)
    y, yh = np.interp(t, T, -pulse(peak=100.0)) * 1e3, np.interp(t, T, -pulse(peak=90.0)) * 1e3
    expected = normalised_l2(t, y, yh, f_norm=np.sqrt(100e3 * 400e3))
    assert c["m1"]["seed 000 error (Eq. 24)"] == pytest.approx(expected, rel=1e-9)
    assert "pulse" not in c["m1"] and c["m2"]["seed 000 error (Eq. 24)"] == 0.0


def test_plot_overlays(tmp_path):
    m, r = {"cabin: acceleration x CFC60": trace(pulse(0.003), "m")}, {"093": trace(pulse(), "r")}
    mapping = {"cabin: acceleration x CFC60": "093"}
    paths = plot_overlays(m, r, mapping, tmp_path, comparison=compare(m, r, mapping))
    assert [p.name for p in paths] == ["cabin_acceleration_x_CFC60.png"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@needs_10146
def test_redundant_sensor_rates_high_against_primary():
    ev5 = read_ev5(REF)
    c = compare({"099": ev5["099"]}, ev5, {"099": "093"})["099"]
    # measured: R 0.960 (corridor 0.997, phase 1.0, magnitude 0.96, slope 0.843); both CFC60
    assert c["filter"] == "CFC60" and c["window [s]"] == pytest.approx((-0.05, 0.2999))
    assert c["ISO 18571"]["overall R"] > 0.9
    assert c["pulse"]["peak [g]"]["reference"] == pytest.approx(-45.4, abs=0.3)
    c96 = compare({"095": ev5["095"]}, ev5, {"095": "096"})["095"]
    assert c96["window [s]"][1] <= 0.067


# ---------------------------------------------------------------- CLI
def haversine_figures(v0, peak_g, length):
    """Time to zero velocity and crush from the start of a haversine pulse, by hand: v(u) = v0 - A(u/2 -
    L/(4 pi) sin(2 pi u/L)) and x(u) = v0 u - A(u^2/4 + L^2/(8 pi^2)(cos(2 pi u/L) - 1)), A = peak [m/s^2]."""
    a = peak_g * signals.G
    def v(u):
        return v0 - a * (u / 2 - length / (4 * np.pi) * np.sin(2 * np.pi * u / length))
    lo, hi = 0.0, length
    for _ in range(200):  # bisection: v falls monotonically over the pulse
        lo, hi = ((lo + hi) / 2, hi) if v((lo + hi) / 2) > 0 else (lo, (lo + hi) / 2)
    u = (lo + hi) / 2
    return u, v0 * u - a * (u**2 / 4 + length**2 / (8 * np.pi**2) * (np.cos(2 * np.pi * u / length) - 1))


def test_cli_compare_run_folder(tmp_path, capsys):
    """A run folder whose pulse is the reference's delayed by 2 ms: every figure checked by hand."""
    run = tmp_path / "run"
    run.mkdir()
    t = np.round(np.arange(0.0, 0.12, DT), 10)
    rows = "\n".join(f"{ti:.9g},{a:.9g}" for ti, a in zip(t, np.interp(t - 0.002, T, pulse())))
    (run / "traces.csv").write_text("time [s],cabin: acceleration x CFC60 [g]\n" + rows + "\n")
    (run / "summary.json").write_text(json.dumps({"impact speed [km/h]": 54.0}))
    ref = tmp_path / "ref.csv"
    ref.write_text("time [s],sled CFC60 [g]\n" + "\n".join(f"{ti:.9g},{a:.9g}" for ti, a in zip(T, pulse())) + "\n")
    out = tmp_path / "cmp"
    assert main(["compare", str(run), str(ref), "--map", "cabin: acceleration x CFC60=sled CFC60",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cabin: acceleration x CFC60" in text and "sled" in text and "nan" not in text
    assert (out / "cabin_acceleration_x_CFC60.png").is_file()
    c = json.loads((out / "comparison.json").read_text())["cabin: acceleration x CFC60"]
    assert c["impact speed [m/s]"]["model"] == pytest.approx(15.0)
    assert c["window [s]"] == pytest.approx([0.0, 0.1199])  # the model's span, inside the reference's
    # Eq. 2.1 on the common 10 kHz grid, from the analytic pulses (both already CFC60: not filtered again)
    grid = np.arange(1200) * DT
    def hav(s):
        return -40.0 * np.sin(np.pi * np.clip((grid - s) / 0.1, 0.0, 1.0)) ** 2 * signals.G
    assert c["seed 001 error (Eq. 2.1)"] == pytest.approx(np.sum(np.abs(hav(0.002) - hav(0.0))), rel=1e-6)
    assert c["peak"]["model"] == pytest.approx(-40.0 * signals.G, rel=1e-9)
    p = c["pulse"]
    u, crush = haversine_figures(15.0, 40.0, 0.1)  # from the start of the pulse
    assert p["peak [g]"]["model"] == pytest.approx(-40.0, rel=1e-9)
    assert p["time of peak [s]"]["model"] == pytest.approx(0.052, abs=1e-9)
    assert p["time of peak [s]"]["reference"] == pytest.approx(0.05, abs=1e-9)
    assert p["delta-v [m/s]"]["model"] == pytest.approx(40.0 * signals.G * 0.1 / 2, rel=1e-4)
    assert p["time to zero velocity [s]"]["model"] == pytest.approx(0.002 + u, abs=2e-6)
    assert p["time to zero velocity [s]"]["reference"] == pytest.approx(u, abs=2e-6)
    assert p["dynamic crush [m]"]["model"] == pytest.approx(15.0 * 0.002 + crush, rel=1e-4)
    assert p["dynamic crush [m]"]["reference"] == pytest.approx(crush, rel=1e-4)
    assert 0.5 < c["ISO 18571"]["overall R"] < 1.0


def one_mass_crash(mass, v0, x_curve, f_curve, dt=1e-6):
    """m x'' = -F(x) from x = 0, x' = v0 until x' = 0 (RK4): time and crush, by hand from the curve."""
    def acc(x):
        return -np.interp(x, x_curve, f_curve) / mass
    x, v, t = 0.0, v0, 0.0
    while True:
        k1 = (v, acc(x))
        k2 = (v + dt / 2 * k1[1], acc(x + dt / 2 * k1[0]))
        k3 = (v + dt / 2 * k2[1], acc(x + dt / 2 * k2[0]))
        k4 = (v + dt * k3[1], acc(x + dt * k3[0]))
        xn = x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        vn = v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if vn <= 0:
            return t + dt * v / (v - vn), xn
        x, v, t = xn, vn, t + dt


@needs_10146
def test_cli_compare_simulates_a_vehicle(tmp_path, capsys):
    """The one-element car simulated and compared with test 10146: its pulse figures against a hand
    integration of m x'' = -F(x) over its crush curve (the 1000 kN/mm unloading stiffness and the CFC60
    filter shift them by less than 0.5 % and 0.3 ms)."""
    vehicle = Path(__file__).resolve().parents[1] / "vehicles/one_element"
    out = tmp_path / "cmp"
    assert main(["compare", str(vehicle), str(REF), "--map", "B_pillar: acceleration x CFC60 [g]=093",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "(simulated) vs" in text and "B_pillar: acceleration x CFC60 [g]" in text and "-45.4" in text
    assert (out / "B_pillar_acceleration_x_CFC60_g.png").is_file()
    saved = json.loads((out / "comparison.json").read_text())["B_pillar: acceleration x CFC60 [g]"]
    assert saved["impact speed [m/s]"]["reference"] == pytest.approx(57.09 / 3.6)
    assert saved["impact speed [m/s]"]["model"] == pytest.approx(56 / 3.6)
    curve = np.loadtxt(vehicle / "curves" / "front_structure.csv", delimiter=",", comments="#", skiprows=6)
    t0, crush = one_mass_crash(1600.0, 56 / 3.6, curve[:, 0] * 1e-3, curve[:, 1] * 1e3)
    p = saved["pulse"]
    assert p["dynamic crush [m]"]["model"] == pytest.approx(crush, rel=5e-3)
    assert p["time to zero velocity [s]"]["model"] == pytest.approx(t0, abs=3e-4)
    assert p["delta-v [m/s]"]["model"] >= 56 / 3.6  # stopped, then a small elastic rebound
    assert 0.0 <= saved["ISO 18571"]["overall R"] <= 1.0


def test_cli_compare_bad_map(tmp_path, capsys):
    assert main(["compare", str(tmp_path), str(tmp_path), "--map", "nothing"]) == 2
    assert "--map: expected MODEL_CHANNEL=REFERENCE_CHANNEL" in capsys.readouterr().err
    assert main(["compare", str(tmp_path), str(tmp_path), "--map", "a=093", "--map", "a=099"]) == 2
    assert "--map: model channel 'a' is mapped twice" in capsys.readouterr().err


def test_compare_refuses_dead_reference_channels():
    m = trace(pulse())
    for values, needle in ((np.zeros(T.size), "all zero"), (np.full(T.size, 3.0), r"constant \(3 g\)")):
        with pytest.raises(InputError, match=needle):
            compare({"a": m}, {"r": trace(values, name="r")}, {"a": "r"})


def test_compare_table_says_what_it_could_not_compare():
    """A reference that stops early is marked; a velocity that never reaches zero prints n/a, not nan."""
    short = Trace(name="r", quantity="acceleration", unit="g", time=T[T <= 0.06], values=pulse()[T <= 0.06],
                  filter_class="CFC60", source={"impact speed [m/s]": 15.0})
    c = compare({"a": trace(pulse())}, {"r": short}, {"a": "r"})
    assert c["a"]["window [s]"][1] == pytest.approx(0.06)
    table = format_table(c)
    assert "-60*" in table and "reference ends at 60.0 ms, before the model (149.9 ms)" in table
    gentle = compare({"a": trace(pulse(peak=5.0))}, {"r": trace(pulse(peak=5.0, shift=0.001), name="r")}, {"a": "r"})
    table = format_table(gentle)
    assert "nan" not in table.lower() and "n/a/n/a" in table
    assert "a: model t(v=0) n/a: the velocity does not reach zero within the trace" in table
