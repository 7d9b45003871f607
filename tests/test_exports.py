"""Whole test exports in the shapes of real ones (tests/data, written by tests/data/make_fixtures.py):
an NHTSA EV5 two-vehicle test, one ISO-MME test in three encodings and zipped, an LS-DYNA binout.
Expected values come from the signals the generator wrote, in closed form, not from the readers."""

import math
import random
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hingebody.errors import InputError, ReaderWarning
from hingebody.metrics import compare
from hingebody.readers import (
    read_binout,
    read_ev5,
    read_isomme,
    read_nodout,
    read_reference,
)
from hingebody.trace import Trace

DATA = Path(__file__).parent / "data"
EV5 = DATA / "ev5_v99001"
G = 9.80665
T_PULSE = 0.035  # the generator's half-sine duration [s]


def _ev5():
    with pytest.warns(ReaderWarning) as caught:
        traces = read_ev5(EV5)
    return traces, [str(w.message) for w in caught]


def _header_row(prefix: str) -> int:
    lines = (EV5 / "v99001.EV5").read_text(encoding="latin-1").splitlines()
    return next(i for i, line in enumerate(lines, start=1) if line.startswith(prefix))


# ---------------------------------------------------------------- NHTSA EV5
def test_ev5_and_isomme_channels_carry_their_sae_axis_and_turn_into_the_model_frame():
    # SAE J211 (y right, z down) and the model's frame (y left, z up) differ by half a turn about x:
    # an X channel is the same in both, a Y channel (here an angular velocity about y) changes sign
    traces, _ = _ev5()
    sill, head = traces["001"], traces["002"]
    assert (sill.source["direction"], head.source["direction"], traces["004"].source["direction"]) == ("X", "Y", None)
    assert sill.in_model_frame() is sill and traces["004"].in_model_frame() is traces["004"]
    np.testing.assert_array_equal(head.in_model_frame().values, -head.values)
    assert head.in_model_frame().in_model_frame().values[1] == -head.values[1]  # once turned, left alone
    mme = read_isomme(DATA / "isomme_utf-8")
    assert mme["11HEAD0000H3AVYP"].source["direction"] == "Y" and mme["10SILLLE0000ACXP"].source["direction"] == "X"
    np.testing.assert_array_equal(mme["11HEAD0000H3AVZP"].in_model_frame().values, -mme["11HEAD0000H3AVZP"].values)


def test_ev5_whole_export_reads_every_known_unit_and_skips_the_rest_with_warnings():
    traces, warned = _ev5()
    assert list(traces) == ["001", "002", "003", "004", "005", "006"]
    assert {k: (tr.quantity, tr.unit) for k, tr in traces.items()} == {
        "001": ("acceleration", "g"), "002": ("angular velocity", "deg/s"),
        "003": ("angular acceleration", "rad/s^2"), "004": ("voltage", "V"), "005": ("displacement", "mm"),
        "006": ("acceleration", "g")}
    t = traces["002"].time
    assert t[0] == pytest.approx(-0.005) and t.size == 500 and traces["002"].sample_rate == pytest.approx(1e4)
    np.testing.assert_allclose(traces["002"].to_si().values, 900.0 * np.sin(40 * t) * math.pi / 180, atol=1e-7)
    np.testing.assert_allclose(traces["003"].to_si().values, 1500.0 * np.cos(40 * t), atol=1e-6)
    np.testing.assert_allclose(traces["005"].to_si().values, t, atol=1e-9)  # 1000 mm/s * t, in m
    assert traces["004"].to_si().values.max() == 12.0
    assert set(traces.skipped) == {"007", "008"}
    row = _header_row("1|7|")
    assert warned == ["tests/data/ev5_v99001/v99001.EV5: 1 of 8 listed channels have no channel file and were "
                      "skipped: 008 (strict=True fails instead)".replace("tests/data", str(DATA)),
                      f"channel 007 skipped: {EV5 / 'v99001.EV5'}:row {row}: unit: unknown unit 'ZZZ'; known units: "
                      + traces.skipped["007"].split("known units: ")[1]]
    assert "v99001.008 is missing" in traces.skipped["008"]


def test_ev5_strict_fails_on_the_first_channel_it_cannot_read():
    with pytest.raises(InputError, match=rf"v99001\.EV5:row {_header_row('1|7|')}: unit: unknown unit 'ZZZ'"):
        read_ev5(EV5, strict=True)
    assert list(read_ev5(EV5, channels=["1", "6"])) == ["001", "006"]  # named channels read strictly, and do


def test_ev5_zipped_download_reads_like_its_folder(tmp_path):
    zipped = tmp_path / "v99001ev5.zip"
    with zipfile.ZipFile(zipped, "w") as z:
        for f in sorted(EV5.iterdir()):
            z.write(f, f"v99001/{f.name}")
    with pytest.warns(ReaderWarning, match="1 of 8 listed channels have no channel file"):
        traces = read_reference(zipped)
    folder, _ = _ev5()
    assert list(traces) == list(folder)
    for key, tr in traces.items():
        np.testing.assert_array_equal(tr.values, folder[key].values)
    assert traces["006"].source["file"] == f"{zipped}:v99001/v99001.006"


def test_ev5_each_channel_carries_its_own_vehicle_speed():
    traces, _ = _ev5()
    assert traces["001"].source["impact speed [m/s]"] == pytest.approx(50.0 / 3.6)  # vehicle 1: 50 km/h
    assert traces["006"].source["impact speed [m/s]"] == 0.0  # vehicle 2 stands; the test's 50 km/h is not its own
    assert traces["006"].source["vehicle number"] == "2"


def test_compare_pulse_figures_use_the_reference_vehicle_own_speed():
    """Model: vehicle 1's half sine (30 g, 35 ms) from 50 km/h; reference: standing vehicle 2's (20 g).
    Delta-v of a half sine a(t) = -A sin(pi t / T) is 2 A T / pi."""
    traces, _ = _ev5()
    v1 = traces["001"]
    model = Trace(name="car: acceleration x", quantity="acceleration", unit="g", time=v1.time, values=v1.values,
                  source={"impact speed [m/s]": 50.0 / 3.6})
    out = compare({"car: acceleration x": model}, traces, {"car: acceleration x": "006"})["car: acceleration x"]
    assert out["impact speed [m/s]"] == {"model": pytest.approx(50.0 / 3.6), "reference": 0.0}
    pulse = out["pulse"]
    assert pulse["delta-v [m/s]"]["model"] == pytest.approx(2 * 30 * G * T_PULSE / math.pi, rel=0.01)
    assert pulse["delta-v [m/s]"]["reference"] == pytest.approx(2 * 20 * G * T_PULSE / math.pi, rel=0.01)
    assert pulse["peak [g]"]["reference"] == pytest.approx(-20.0, rel=0.01)
    assert math.isnan(pulse["dynamic crush [m]"]["reference"])  # a standing vehicle does not crush into a wall
    with pytest.raises(InputError, match=r"reference channel '7' could not be read: .*unknown unit 'ZZZ'"):
        compare({"car: acceleration x": model}, traces, {"car: acceleration x": "7"})
    # the model's travel: x(T) = v0 T - A T^2 / pi at the pulse's end, then on at v0 - 2 A T / pi
    v0, a, end = 50 / 3.6, 30 * G, out["window [s]"][1]
    travel = v0 * T_PULSE - a * T_PULSE ** 2 / math.pi + (v0 - 2 * a * T_PULSE / math.pi) * (end - T_PULSE)
    assert pulse["dynamic crush [m]"]["model"] == pytest.approx(travel, rel=0.01)


# ---------------------------------------------------------------- ISO-MME
MME_T = -0.0005 + 1e-4 * np.arange(20)
MME_CASES = ["isomme_utf-8", "isomme_latin-1", "isomme_cp1252", "isomme_cp1252.zip"]
TEXT = {"utf-8": "Δv = 56 km/h → Pulsdauer 78 ms; 22 °C", "latin-1": "Prüftemperatur 22 °C, Meßunsicherheit ±0,5 %",
        "cp1252": "Prüfkosten 25.000 €; Bericht „Nr. 4711“ … Kistler™"}


def _isomme(path):
    with pytest.warns(ReaderWarning) as caught:
        traces = read_reference(path)
    return traces, [str(w.message) for w in caught]


@pytest.mark.parametrize("case", MME_CASES)
def test_isomme_every_encoding_and_the_zip_read_the_same_channels(case):
    traces, warned = _isomme(DATA / case)
    encoding = case.removeprefix("isomme_").removesuffix(".zip")
    assert list(traces) == ["11TIRS000000TIRP", "11HEADCG0000ACXP", "11CHST0000H3DSXP", "10SILLLE0000ACXP",
                            "11HEAD0000H3AVYP", "11HEAD0000H3AVZP"]
    time_ref = traces["11TIRS000000TIRP"]
    assert time_ref.quantity == "time" and time_ref.unit == "s"
    np.testing.assert_allclose(time_ref.values, MME_T, atol=1e-12)
    head = traces["11HEADCG0000ACXP"]  # explicit reference: its time is the time channel's values
    np.testing.assert_allclose(head.time, MME_T, atol=1e-12)
    np.testing.assert_allclose(head.values, np.where(MME_T < 0, 0.0, 42.0 * np.sin(np.pi * MME_T / 0.002)),
                               atol=1e-5)
    assert head.filter_class == "CFC1000" and TEXT[encoding] in head.description
    chest = traces["11CHST0000H3DSXP"].to_si()  # µm, or um
    np.testing.assert_allclose(chest.values, np.where(MME_T < 0, 0.0, 1.4e4 * (MME_T / 0.002) ** 2) * 1e-6,
                               rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(chest.time, MME_T, atol=1e-12)
    np.testing.assert_allclose(traces["10SILLLE0000ACXP"].to_unit("g").values, -10.0 * (MME_T > 0), atol=1e-6)
    assert traces["11HEAD0000H3AVYP"].to_si().values[0] == pytest.approx(math.pi / 2)  # 90 deg/s
    assert traces["11HEAD0000H3AVZP"].to_si().values[0] == 2.0  # rad/s
    assert traces["10SILLLE0000ACXP"].source["test"] == TEXT[encoding]
    assert set(traces.skipped) == {"10BPILLE0000ACXP", "11PELV0000H3ACXP"}
    assert len(warned) == 2
    assert "'Channel code' 10BPILRI0000ACXP differs from 10BPILLE0000ACXP" in warned[0]
    assert "test.008:row 21: 11PELV0000H3ACXP: 1 NaN or missing value(s) from row 21" in warned[1]


def test_isomme_strict_fails_on_a_wrong_channel_code():
    with pytest.raises(InputError, match=r"test\.007: 10BPILLE0000ACXP: 'Channel code' 10BPILRI0000ACXP differs"):
        read_isomme(DATA / "isomme_utf-8", strict=True)


def test_isomme_read_from_its_files_and_from_a_flat_zip(tmp_path):
    for path in (DATA / "isomme_latin-1" / "test.mme", DATA / "isomme_latin-1" / "Channel" / "test.chn"):
        assert "11CHST0000H3DSXP" in _isomme(path)[0]
    flat = tmp_path / "flat.zip"
    with zipfile.ZipFile(flat, "w") as z:
        for f in (DATA / "isomme_utf-8").rglob("*"):
            if f.is_file():
                z.write(f, f.relative_to(DATA / "isomme_utf-8").as_posix())
    traces, _ = _isomme(flat)
    assert traces["11HEAD0000H3AVZP"].source["file"] == f"{flat}:Channel/test.006"


def test_unpacked_downloads_one_folder_down_and_a_repeated_channel_code(tmp_path):
    shutil.copytree(EV5, tmp_path / "ev5" / "v99001")
    shutil.copytree(DATA / "isomme_utf-8", tmp_path / "mme" / "test")
    assert list(_ev5_quiet(tmp_path / "ev5")) == ["001", "002", "003", "004", "005", "006"]
    chn = tmp_path / "mme" / "test" / "Channel" / "test.chn"
    chn.write_text(chn.read_text(encoding="utf-8").replace("11HEAD0000H3AVZP / Head angular velocity Z",
                                                           "11HEAD0000H3AVYP / Head angular velocity Z"),
                   encoding="utf-8")
    traces, warned = _isomme(tmp_path / "mme")
    # file 006 now listed under the code of file 005: kept apart, and its own 'Channel code' disagrees
    assert "11HEAD0000H3AVYP" in traces and "11HEAD0000H3AVYP #006" in traces.skipped
    assert "'Channel code' 11HEAD0000H3AVZP differs from 11HEAD0000H3AVYP" in traces.skipped["11HEAD0000H3AVYP #006"]


def test_one_channel_file_reads_its_channel():
    assert list(read_reference(EV5 / "v99001.006")) == ["006"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReaderWarning)
        head = read_reference(DATA / "isomme_cp1252" / "Channel" / "test.002")
        assert list(head) == ["11HEADCG0000ACXP"]  # with its explicit time reference, channel 001
        np.testing.assert_allclose(head["11HEADCG0000ACXP"].time, MME_T, atol=1e-12)
        with pytest.raises(InputError, match="'Channel code' 10BPILRI0000ACXP differs"):
            read_reference(DATA / "isomme_cp1252" / "Channel" / "test.007")


def _ev5_quiet(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReaderWarning)
        return read_reference(path)


def test_isomme_missing_time_reference_and_missing_channel_file(tmp_path):
    test = shutil.copytree(DATA / "isomme_utf-8", tmp_path / "t")
    (test / "Channel" / "test.001").unlink()  # the time-reference channel
    traces, warned = _isomme(test)
    assert "11TIRS000000TIRP" in traces.skipped and "11HEADCG0000ACXP" in traces.skipped
    assert "explicit time reference '11TIRS000000TIRP' is not a channel of this test" in traces.skipped[
        "11HEADCG0000ACXP"]
    assert any("1 of 8 listed channels have no channel file and were skipped: 11TIRS000000TIRP" in w for w in warned)
    assert "11CHST0000H3DSXP" in traces


def test_isomme_bad_containers(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="expected one .mme file, found 0"):
        read_isomme(tmp_path / "empty")
    (tmp_path / "broken.zip").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(InputError, match="not a reference"):
        read_reference(tmp_path / "broken.zip")


# ---------------------------------------------------------------- LS-DYNA binout
def test_binout_fixture_reads_nodout_and_rcforc():
    """The binout was written by lasso-python's own LSDA writer (tests/data/make_fixtures.py): node
    101 x acceleration -100 k and node 202 -50 k, interface 1 x force 1000 k, at t = 0.1 k ms."""
    pytest.importorskip("lasso.dyna", reason="lasso-python (extras 'dyna', 'test') not installed")
    path = DATA / "binout_nodout" / "binout"
    nodes = read_nodout(path)
    assert list(nodes) == ["node 101: acceleration x", "node 202: acceleration x"]
    k = np.arange(6)
    np.testing.assert_allclose(nodes["node 101: acceleration x"].time, 1e-4 * k, rtol=1e-6)  # stored as float32
    np.testing.assert_array_equal(nodes["node 202: acceleration x"].values, -50.0 * k)
    forces = read_binout(path, "rcforc", "x_force", ids=[1], unit="kN")
    assert list(forces) == ["rcforc 1: x_force"]
    np.testing.assert_array_equal(forces["rcforc 1: x_force"].to_si().values, 1e6 * k)
    with pytest.raises(InputError, match="node 7 is not in nodout"):
        read_nodout(path, nodes=[7])
    with pytest.raises(InputError, match="no category 'glstat'; the binout has nodout, rcforc"):
        read_binout(path, "glstat", "kinetic_energy")


# ---------------------------------------------------------------- damaged copies
def _damage(rng, data: bytes) -> bytes:
    b = bytearray(data)
    i = rng.randrange(len(b)) if b else 0
    kind = rng.randrange(5)
    if kind == 0:
        del b[i:i + rng.randrange(1, 200)]
    elif kind == 1:
        b = b[:i]
    elif kind == 2:
        b[i:i] = rng.choice([b"nan", b"inf", b"|", b":", b"\n", b"\r", b"\x85", b"1e999", b"NOVALUE", b"\x00", b"\xff"])
    elif kind == 3 and b:
        b[i] = rng.randrange(256)
    else:
        b = b.replace(b"\n", b"\r", rng.randrange(1, 50))
    return bytes(b)


@pytest.mark.parametrize("seed", range(60))
def test_damaged_exports_read_in_part_or_fail_in_one_line(tmp_path, seed):
    """A copy of a fixture with a few files cut, truncated or with stray bytes either reads (the damaged
    channels skipped) or fails with a one-line InputError: never a traceback."""
    rng = random.Random(seed)
    src = ["ev5_v99001", "isomme_utf-8", "isomme_cp1252", "isomme_cp1252.zip"][seed % 4]
    target = tmp_path / src
    if src.endswith(".zip"):
        with zipfile.ZipFile(DATA / src) as z, zipfile.ZipFile(target, "w") as out:
            for name in z.namelist():
                out.writestr(name, _damage(rng, z.read(name)) if rng.random() < 0.4 else z.read(name))
        if seed % 8 == 3:
            target.write_bytes(_damage(rng, target.read_bytes()))
    else:
        shutil.copytree(DATA / src, target)
        for f in rng.sample(sorted(p for p in target.rglob("*") if p.is_file()), 2):
            f.write_bytes(_damage(rng, f.read_bytes()))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ReaderWarning)
            traces = read_reference(target)
    except InputError as e:
        assert "\n" not in str(e) and len(str(e)) < 600
    else:
        assert all(isinstance(tr, Trace) for tr in traces.values())
