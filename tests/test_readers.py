"""Tests for hingebody.readers and hingebody.trace: the readers on NHTSA test 10146, unit conversion and bad data."""

import math
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from hingebody import signals
from hingebody.errors import InputError, ReaderWarning
from hingebody.readers import (
    ev5_channels,
    from_result,
    read_binout,
    read_csv,
    read_ev5,
    read_isomme,
    read_nodout,
    read_reference,
    write_csv,
)
from hingebody.trace import Trace, unit_info
from hingebody.units import unit_factor

from .conftest import REFERENCE_10146 as REF
from .conftest import needs_10146


@pytest.fixture(scope="module")
def ev5():
    # the folder holds 8 of the 634 channels the header lists (its README): the rest are skipped, said once
    with pytest.warns(ReaderWarning, match=r"626 of 634 listed channels have no channel file and were skipped: "
                                           r"001-092, 101-634"):
        return read_ev5(REF)


def _trace(values, dt=1e-3, **kw):
    values = np.asarray(values, dtype=float)
    kw = {"name": "a", "quantity": "acceleration", "unit": "g", **kw}
    return Trace(time=dt * np.arange(values.size), values=values, **kw)


# ---------------------------------------------------------------- NHTSA 10146
@needs_10146
def test_ev5_channel_093_unit_description_and_provenance(ev5):
    tr = ev5["093"]
    assert tr.unit == "g" and tr.quantity == "acceleration"
    assert tr.description == "LEFT REAR SEAT CROSSMEMBER X"
    assert tr.sample_rate == pytest.approx(10_000.0)
    assert tr.time[0] == pytest.approx(-0.05) and tr.time[-1] == pytest.approx(0.2999)
    assert tr.time.size == 3500
    assert tr.filter_class is None and tr.valid_until is None
    assert tr.source["sensor attachment"] == "FLLR" and tr.source["axis"] == "XG"
    assert tr.source["pre-filter [Hz]"] == "2800"
    assert tr.source["impact speed [m/s]"] == pytest.approx(57.09 / 3.6)
    assert set(ev5) == {"093", "094", "095", "096", "097", "098", "099", "100"}


@needs_10146
def test_ev5_channel_093_pulse_figures(ev5):
    a = ev5["093"].to_si().filtered(60)
    assert a.filter_class == "CFC60" and a.unit == "m/s^2"
    p = signals.pulse_figures(a.time, a.values, 57.09 / 3.6)
    # measured: peak -45.42 g at 63.0 ms, v = 0 at 74.2 ms, crush 0.751 m
    assert p["peak [g]"] == pytest.approx(-45.4, abs=0.3)
    assert p["time of peak [s]"] == pytest.approx(0.063, abs=0.001)
    assert p["time to zero velocity [s]"] == pytest.approx(0.074, abs=0.001)
    assert p["dynamic crush [m]"] == pytest.approx(0.75, abs=0.01)


@needs_10146
def test_ev5_10146_header_units_all_known_and_strict_fails_on_a_missing_file():
    """The whole 10146 header (dummy, barrier load cells, vehicle: G'S, NWT, NWM, DPS, MM) parses."""
    records = ev5_channels(REF)
    assert len(records) == 634 and {r["unit"] for r in records.values()} == {"G'S", "NWT", "NWM", "DPS", "MM"}
    quantities = {r["unit"]: unit_info(r["unit"]) for r in records.values()}
    assert quantities["DPS"] == ("angular velocity", pytest.approx(np.pi / 180))
    assert quantities["NWM"] == ("moment", 1.0) and quantities["NWT"] == ("force", 1.0)
    assert quantities["MM"] == ("displacement", 1e-3) and quantities["G'S"] == ("acceleration", 9.80665)
    with pytest.raises(InputError, match=r"nhtsa-10146: 001: channel file v10146\.001 is missing"):
        read_ev5(REF, strict=True)


@needs_10146
def test_ev5_channel_096_valid_until_67_ms(ev5):
    tr = ev5["096"]
    assert tr.valid_until == pytest.approx(0.067)
    assert "No valid data after 67ms" in tr.description
    assert tr.valid().time[-1] <= 0.067 + 1e-12
    assert tr.filtered(60).time[-1] <= 0.067 + 1e-12


@needs_10146
def test_ev5_select_channels_and_missing_channel():
    assert list(read_ev5(REF / "v10146.EV5", channels=["93", "099"])) == ["093", "099"]
    with pytest.raises(InputError, match="channel file v10146.001 is missing"):
        read_ev5(REF, channels=["1"])
    with pytest.raises(InputError, match="not in the INSTRUMENTATION records"):
        read_ev5(REF, channels=["999"])
    with pytest.warns(ReaderWarning):
        assert "093" in read_reference(REF)


@needs_10146
def test_ev5_truncated_channel_file(tmp_path):
    (tmp_path / "v10146.EV5").write_bytes((REF / "v10146.EV5").read_bytes())
    lines = (REF / "v10146.093").read_text().splitlines()
    (tmp_path / "v10146.093").write_text("\n".join(lines[:2000]) + "\n")
    # the only channel file there is broken: its own error, not "nothing could be read"
    with pytest.raises(InputError, match=r"v10146\.093.*truncated: 2000 samples.*announces 3500"):
        read_ev5(tmp_path)
    (tmp_path / "v10146.093").write_text("\n".join(lines[:-1] + ["0.299900"]) + "\n")
    with pytest.raises(InputError, match=r"row 3500: channel 093: expected 2 columns"):
        read_ev5(tmp_path)


# ---------------------------------------------------------------- Trace
def test_unit_conversion_round_trips():
    tr = _trace([1.0, -2.0, 0.5])
    si = tr.to_si()
    assert si.unit == "m/s^2"
    np.testing.assert_allclose(si.values, [9.80665, -19.6133, 4.903325])
    np.testing.assert_allclose(si.to_unit("g").values, tr.values)
    d = _trace([100.0, 250.0], quantity="displacement", unit="mm").to_si()
    assert d.unit == "m" and list(d.values) == pytest.approx([0.1, 0.25])
    v = _trace([36.0, 72.0], quantity="velocity", unit="km/h").to_si()
    assert list(v.values) == pytest.approx([10.0, 20.0])
    with pytest.raises(InputError, match="cannot convert g"):
        tr.to_unit("mm")


def test_trace_checks_unit_quantity_and_sampling():
    with pytest.raises(InputError, match="unit kN is a unit of force, not of acceleration"):
        _trace([1.0, 2.0], unit="kN")
    with pytest.raises(InputError, match="unknown unit 'furlong'"):
        _trace([1.0, 2.0], unit="furlong")
    uneven = Trace(name="u", quantity="acceleration", unit="g", time=[0, 1e-4, 3e-4, 4e-4], values=[0, 1, 2, 3])
    with pytest.raises(InputError, match="u: mixed sample rates"):
        uneven.filtered(60)
    with pytest.raises(InputError, match="time is not increasing"):
        Trace(name="b", quantity="acceleration", unit="g", time=[0, 1e-4, 1e-4], values=[0, 1, 2])


def test_shift_and_cut():
    tr = _trace(np.arange(11.0), valid_until=0.008)
    s = tr.shifted(0.002)
    assert s.time[0] == pytest.approx(-0.002) and s.valid_until == pytest.approx(0.006)
    c = tr.cut(0.0025, 0.0055)
    np.testing.assert_allclose(c.time, [0.003, 0.004, 0.005])
    np.testing.assert_allclose(c.values, [3, 4, 5])
    assert tr.valid().time[-1] == pytest.approx(0.008)


# ---------------------------------------------------------------- CSV
def test_csv_wide_with_provenance(tmp_path):
    f = tmp_path / "ref.csv"
    f.write_text("# vehicle: tiny\ntime [ms],sled: acceleration x CFC60 [g],sled: displacement x [mm]\n"
                 "0,0,0\n1,-10,1\n2,-20,3\n")
    tr = read_csv(f)
    a = tr["sled: acceleration x CFC60"]
    assert a.unit == "g" and a.filter_class == "CFC60" and a.source["vehicle"] == "tiny"
    assert list(a.time) == pytest.approx([0, 0.001, 0.002])
    assert tr["sled: displacement x"].quantity == "displacement"


def test_csv_long_format(tmp_path):
    f = tmp_path / "long.csv"
    f.write_text("name,time,value,unit\nA,0,1,g\nA,0.001,2,g\nB,0,5,kN\nB,0.002,6,kN\n")
    tr = read_csv(f)
    assert tr["A"].unit == "g" and tr["B"].quantity == "force"
    assert list(tr["B"].to_si().values) == pytest.approx([5000, 6000])


def test_csv_long_format_errors_name_the_file_row(tmp_path):
    f = tmp_path / "long.csv"
    f.write_text("name,time,value,unit\nA,0,1,g\nB,0,5,kN\nA,0.001,2,g\nB,0.002,6,kN\nA,0.0005,3,g\n")
    with pytest.raises(InputError, match=r"long.csv:row 6: A: time is not increasing"):
        read_csv(f)
    f.write_text("name,time,value,unit\nA,0,1,g\nA,0.001,2,mm\n")
    with pytest.raises(InputError, match=r"row 3: A: unit 'mm' differs from 'g'"):
        read_csv(f)


def test_write_csv_round_trip_is_atomic(tmp_path):
    a = _trace([0.0, -1.0, -2.0])
    path = write_csv({"a": a}, tmp_path / "g" / "golden.csv", {"vehicle": "tiny"})
    assert [p.name for p in path.parent.iterdir()] == ["golden.csv"]
    back = read_csv(path)["a"]
    np.testing.assert_allclose(back.values, a.values)
    assert back.source["vehicle"] == "tiny"


@pytest.mark.parametrize("text, match", [
    ("time [s],a [g]\n0,1\n0.001,2\n0.001,3\n", r"row 4: a: time is not increasing"),
    ("time [s],a [g]\n0,1\n0.001,2\n0.003,3\n0.004,3\n", r"row 4: a: mixed sample rates"),
    ("time [s],a [furlong]\n0,1\n0.001,2\n", r"a: unknown unit 'furlong'"),
    ("time [s],a\n0,1\n0.001,2\n", r"a: no unit"),
    ("time [s],a [g]\n0,1\n0.001,\n0.002,nan\n0.003,4\n", r"row 3: a: 2 NaN or missing value\(s\) from row 3"),
    ("time [s],a [g],b [g]\n0,1,2\n0.001,2\n", r"row 3: truncated row"),
    ("time [s],a [g]\n0,1\n0.001,x\n", r"row 3: a \[g\]: not a number"),
    ("t,a [g]\n0,1\n", r"first column must be 'time \[s\]'"),
    ("time [s],a [g]\n", r"no data rows"),
])
def test_csv_bad_data(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        read_csv(f)
    assert e.value.file == str(f)


def test_missing_files():
    with pytest.raises(InputError, match="no such file"):
        read_csv("/nonexistent/ref.csv")
    with pytest.raises(InputError, match="no such EV5 file or folder"):
        read_ev5("/nonexistent")
    with pytest.raises(InputError, match="no such file or folder"):
        read_reference("/nonexistent")


# ---------------------------------------------------------------- ISO-MME
def _write_mme(folder: Path, values: list[float], n_declared: int | None = None) -> Path:
    """An ISO-MME test in the layout pyisomme 1.1.0 writes (padded keys, unit 'm / s2'), plus
    the optional 'Time of first sample' and a channel text after the code in the .chn list."""
    (folder / "Channel").mkdir(parents=True)
    (folder / "T1.mme").write_text("Data format edition number  :1.6\nTitle                       :sled test\n"
                                   "Velocity test object 1      :56.0\n")
    (folder / "Channel" / "T1.chn").write_text("Number of channels          :2\n"
                                               "Name of channel 001         :10SILLLE0000ACXP / LEFT SILL X\n"
                                               "Name of channel 002         :11HEAD0000H3ACXP\n")
    head = ("Channel code                :10SILLLE0000ACXP\nUnit                        :g\n"
            "Channel frequency class     :60\nSampling interval           :0.0001\n"
            f"Time of first sample        :-0.0010\nNumber of samples           :{n_declared or len(values)}\n")
    (folder / "Channel" / "T1.001").write_text(head + "\n".join(f"{v:e}" for v in values) + "\n")
    (folder / "Channel" / "T1.002").write_text(
        "Sampling interval           :9.99999999999994e-05\nChannel code                :11HEAD0000H3ACXP\n"
        "Unit                        :m / s2\nNumber of samples           :3\n"
        "First global minimum value  :-3.0\n0.000000e+00\n-3.000000e+00\n-1.000000e+00\n")
    return folder


def test_isomme_reader(tmp_path):
    folder = _write_mme(tmp_path / "T1", [0.0, -1.0, -2.0, -3.0, -2.0])
    traces = read_isomme(folder)
    tr = traces["10SILLLE0000ACXP"]
    assert tr.unit == "g" and tr.filter_class == "CFC60" and tr.description == "LEFT SILL X"
    assert tr.time[0] == pytest.approx(-0.001) and tr.sample_rate == pytest.approx(1e4)
    assert "impact speed [m/s]" not in tr.source
    assert tr.source["velocity test object 1 (as in the .mme file)"] == "56.0"
    head = traces["11HEAD0000H3ACXP"]
    assert head.unit == "m/s^2" and head.time[0] == 0.0 and list(head.values) == [0.0, -3.0, -1.0]
    assert head.filter_class is None
    assert list(read_reference(folder / "T1.mme")) == ["10SILLLE0000ACXP", "11HEAD0000H3ACXP"]


def test_isomme_truncated_channel_is_skipped_or_strict_fails(tmp_path):
    folder = _write_mme(tmp_path / "T1", [0.0, -1.0, -2.0], n_declared=10)
    with pytest.warns(ReaderWarning, match=r"channel 10SILLLE0000ACXP skipped: .*T1\.001: 10SILLLE0000ACXP: "
                                           r"truncated: 3 samples, the header announces 10"):
        traces = read_isomme(folder)
    assert list(traces) == ["11HEAD0000H3ACXP"] and "truncated" in traces.skipped["10SILLLE0000ACXP"]
    with pytest.raises(InputError, match=r"T1\.001: 10SILLLE0000ACXP: truncated: 3 samples"):
        read_isomme(folder, strict=True)


# ---------------------------------------------------------------- LS-DYNA (optional)
def test_binout_without_lasso_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "lasso", None)
    monkeypatch.setitem(sys.modules, "lasso.dyna", None)
    with pytest.raises(InputError, match=r"needs lasso-python: pip install 'hingebody\[dyna\]'"):
        read_nodout(tmp_path / "binout")
    with pytest.raises(InputError, match="needs lasso-python"):
        read_binout(tmp_path / "binout", "rcforc", "x_force")


# ---------------------------------------------------------------- CrashResult
class _FakeResult:
    vehicle = "tiny"
    scenario: ClassVar[dict] = {"name": "frontal", "speed [m/s]": 15.0}
    scales: ClassVar[dict] = {"frame": 1.0}
    time = np.arange(5) * 1e-4
    channels: ClassVar[dict] = {"cabin: acceleration x CFC60 [g]": np.array([0.0, -1, -2, -1, 0]),
                "cabin: velocity x [m/s]": np.array([15.0, 14.9, 14.8, 14.7, 14.6])}


def test_from_result():
    tr = from_result(_FakeResult(), "cabin: acceleration x CFC60 [g]")
    assert tr.name == "cabin: acceleration x CFC60" and tr.unit == "g" and tr.filter_class == "CFC60"
    assert tr.source["vehicle"] == "tiny" and tr.source["impact speed [m/s]"] == 15.0
    assert from_result(_FakeResult(), "cabin: velocity x").quantity == "velocity"
    with pytest.raises(InputError, match="no channel 'cabin: jerk'"):
        from_result(_FakeResult(), "cabin: jerk")


# ---------------------------------------------------------------- units (pint)
@pytest.mark.parametrize(("unit", "dimension", "factor"), [
    ("G'S", "acceleration", 9.80665), ("NWT", "force", 1.0), ("NWM", "moment", 1.0), ("MM", "length", 1e-3),
    ("MPS", "speed", 1.0), ("KPH", "speed", 1 / 3.6), ("DEG", "angle", math.pi / 180),
    ("DPS", "angular velocity", math.pi / 180), ("RP2", "angular acceleration", 1.0), ("VOL", "voltage", 1.0),
    ("SEC", "time", 1.0), ("POUNDS", "force", 0.45359237 * 9.80665), ("MILES/HOUR", "speed", 1609.344 / 3600),
    ("PERCENT STRAIN", "ratio", 0.01), ("MICROMET/MET", "ratio", 1e-6), ("KILOPASCALS GA", "pressure", 1e3),
    ("POUND-FEET", "moment", 0.3048 * 0.45359237 * 9.80665), ("FOOT-POUNDS", "energy", 0.3048 * 0.45359237 * 9.80665),
    ("m/(s*s)", "acceleration", 1.0), ("m / s2", "acceleration", 1.0), ("N*m/deg", "rotational stiffness",
                                                                       180 / math.pi),
    ("kN/mm", "stiffness", 1e6), ("µm", "length", 1e-6), ("μm", "length", 1e-6), ("um", "length", 1e-6),
    ("deg/s", "angular velocity", math.pi / 180), ("rad/s**2", "angular acceleration", 1.0),
    ("kNm", "moment", 1e3), ("N·mm", "moment", 1e-3), ("kg*mm^2", "inertia", 1e-6), ("t", "mass", 1e3),
    ("g", "mass", 1e-3), ("g", "acceleration", 9.80665), ("%", "ratio", 0.01), ("rpm", "angular velocity",
                                                                               2 * math.pi / 60),
])
def test_units_parsed_by_pint_against_hand_factors(unit, dimension, factor):
    assert unit_factor(unit, dimension) == pytest.approx(factor, rel=1e-12)


def test_units_keep_dimensions_apart_and_errors_stay_one_line():
    for unit, dimension in [("deg", "ratio"), ("N*m/rad", "moment"), ("kN", "acceleration"), ("nm", "moment"),
                            ("g", "length"), ("ZZZ", "length"), ("m\nm", "length"), ("e" * 500, "length")]:
        with pytest.raises(ValueError, match=r"is not a unit of") as err:
            unit_factor(unit, dimension)
        assert "\n" not in str(err.value) and len(str(err.value)) < 200


def test_a_run_and_a_run_folder_read_as_dataframes(tmp_path, vehicles_dir):
    """CrashResult.to_pandas() and read_run(...).to_pandas(): the channels named with their units
    over time, the numbers those of traces.csv read here with the csv module."""
    import csv

    pytest.importorskip("pandas")
    import hingebody as hb
    from hingebody.readers import read_run
    from hingebody.run_writer import write_run
    vehicle = hb.load_vehicle(vehicles_dir / "krash" / "model1.toml")
    result = hb.simulate(vehicle)
    write_run(result, vehicle, tmp_path / "run", pictures=False)
    df = result.to_pandas()
    assert df.index.name == "time [s]" and list(df.columns) == list(result.channels)
    with open(tmp_path / "run" / "traces.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    channel = next(c for c in result.channels if c.endswith("CFC60 [g]"))
    np.testing.assert_allclose(df[channel].to_numpy(), [float(r[channel]) for r in rows], rtol=1e-8, atol=1e-9)
    back = read_run(tmp_path / "run").to_pandas()
    np.testing.assert_allclose(back.index.to_numpy(), [float(r["time [s]"]) for r in rows], rtol=1e-12)
    np.testing.assert_allclose(back[channel].to_numpy(), df[channel].to_numpy(), rtol=1e-8, atol=1e-9)
