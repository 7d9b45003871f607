"""Hostile input, as a careless user or a damaged disk produces it: every case ends in a one-line
InputError (or a warning) that names the place and what is allowed; never a traceback, never a run."""

import json
import re
import subprocess
from pathlib import Path
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hingebody.cli import main
from hingebody.errors import InputError, InputWarning
from hingebody.vehicle_reader import BARRIER_DIMS, load_vehicle
from hingebody.readers import read_csv
from hingebody.vehicle import MAX_STEPS, Scenario

from .conftest import VEHICLES
from .test_table import TOML

KRASH = (VEHICLES / "krash" / "model1.toml").read_text()
SCENARIO = '[scenario.frontal]\nspeed = "15.65 m/s"\nduration = "150 ms"\nsample_rate = "10 kHz"\n'
assert SCENARIO in KRASH
ONE_LINE = re.compile(r"^hingebody: error: \S.*: .+")
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# values a user gets wrong: zero, negative, absurd, not finite, unitless, wrong unit, wrong type
BAD_TIMES = ["0 s", "-1 ms", "1e9 s", "nan s", "inf ms", "1e-300 s", "abc", "", "150", "150 m", "true", "[1, 2]"]
BAD_SPEEDS = ["0 km/h", "-56 km/h", "1e30 m/s", "nan m/s", "56", "56 kg", "fast", "1e400 m/s"]
BAD_RATES = ["0 Hz", "-10 kHz", "nan Hz", "3 kHz", "1e30 Hz", "10", "7 kHz"]
BAD_LENGTHS = ["-1 m", "1e30 m", "nan m", "inf", "1 kg"]


def krash(scenario: str = SCENARIO, replace: tuple[str, str] | None = None) -> str:
    text = KRASH.replace(SCENARIO, scenario)
    return text.replace(*replace) if replace else text


def loads_or_input_error(tmp_path, text: str, name: str = "v.toml"):
    """The vehicle, or None after an InputError naming the file; any other exception fails the test."""
    path = tmp_path / name
    path.write_text(text)
    try:
        return load_vehicle(path)
    except InputError as e:
        assert "\n" not in str(e) and str(path) in str(e), str(e)
        return None


def assert_runnable(s: Scenario) -> None:
    """What a scenario that loads must be: a crash exudyn and numpy can hold."""
    assert 0 < s.speed <= 100 and 0 < s.step <= 1e-3 and s.step < s.duration <= 10
    assert s.duration / s.step <= MAX_STEPS and s.gap / s.speed < s.duration
    assert all(isinstance(n, int) and n > 0 for n in s.cells) and min(s.cell_size) > 0


@pytest.mark.parametrize("key,values", [("duration", BAD_TIMES), ("step", BAD_TIMES), ("speed", BAD_SPEEDS),
                                        ("sample_rate", BAD_RATES), ("gap", BAD_LENGTHS)])
def test_bad_scenario_values_fail_at_check_time(tmp_path, key, values):
    for value in values:
        line = f'{key} = "{value}"\n' if not value.startswith(("[", "t")) or value == "" else f"{key} = {value}\n"
        text = SCENARIO.replace(f"{key} = ", "#") + line if key in SCENARIO else SCENARIO + line
        v = loads_or_input_error(tmp_path, krash(text))
        assert v is None, f"{key} = {value!r} was accepted"


@pytest.mark.parametrize("extra,needle", [
    ('step = "0.1 ms"\nduration = "10 s"\n', None),  # 1e5 steps: fine
    ('step = "1e-7 s"\nduration = "10 s"\n', "1e+08 solver steps"),
    ('gap = "5 m"\n', "beyond the 150 ms duration"),
    ("cells = [0, 9]\n", "positive"),
    ("cells = []\n", "positive"),
    ("cells = [100000, 100000]\n", "GB"),
    ("cell_size = [0.0, 0.25]\n", "cell_size"),
    ("cell_size = [-0.25, 0.25]\n", "cell_size"),
])
def test_scenario_limits(tmp_path, extra, needle):
    text = SCENARIO.replace('duration = "150 ms"\n', "") if "duration" in extra else SCENARIO
    path = tmp_path / "v.toml"
    path.write_text(krash(text + extra))
    if needle is None:
        assert_runnable(load_vehicle(path).scenario())
        return
    with pytest.raises(InputError, match=re.escape(needle)):
        load_vehicle(path)


@FAST
@given(key=st.sampled_from(["speed", "duration", "step", "sample_rate", "gap"]),
       number=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30)),
       unit=st.sampled_from(["", "s", "ms", "m/s", "km/h", "Hz", "kHz", "m", "mm", "kg", "N"]))
def test_any_scenario_value_loads_runnable_or_fails_cleanly(tmp_path, key, number, unit):
    value = f'"{number!r} {unit}"' if unit else repr(number)
    value = value.replace("inf", "inf").replace("nan", "nan")
    text = (SCENARIO.replace(f"{key} = ", "#") if key in SCENARIO else SCENARIO) + f"{key} = {value}\n"
    try:
        v = loads_or_input_error(tmp_path, krash(text))
    except Exception as e:  # noqa: BLE001  (anything but an InputError is the failure this test looks for)
        raise AssertionError(f"{key} = {value}: {type(e).__name__}: {e}") from None
    if v is not None:
        assert_runnable(v.scenario())


def test_scenario_refuses_bad_values_in_the_python_api():
    with pytest.raises(ValueError, match="step: .* not below the duration"):
        Scenario("s", speed=10.0, duration=1e-4, step=1e-4)
    with pytest.raises(ValueError, match="speed: nan is not a finite number"):
        Scenario("s", speed=float("nan"), duration=0.1)
    with pytest.raises(ValueError, match="gravity"):
        Scenario("s", speed=10.0, duration=0.1, gravity="yes")


@pytest.mark.parametrize("body,needle", [
    ('inertia = [4000.0, 1.0, 1.0]', "triangle inequality"),
    ('inertia = [400.0, 1600.0, 2000.1]', "triangle inequality"),
    ('inertia = [400.0, 1600.0, 2000.0]', None),  # a flat plate: the limit itself is allowed
    ('inertia = [-1.0, 1.0, 1.0]', "positive definite"),
    ('inertia = [[1, 2, 0], [0, 1, 0], [0, 0, 1]]', "symmetric"),
    ('inertia = ["nan", 1.0, 1.0]', "inertia"),
])
def test_inertia(tmp_path, body, needle):
    text = krash(replace=("inertia = [400.0, 1600.0, 1800.0]", body))
    v = loads_or_input_error(tmp_path, text)
    assert (v is not None) == (needle is None)
    if needle:
        with pytest.raises(InputError, match=needle):
            load_vehicle(tmp_path / "v.toml")


@pytest.mark.parametrize("old,new,needle", [
    ('mass = "1000 kg"', 'mass = "1e30 kg"', "allowed: 1 mg to 1000 t"),
    ('mass = "1000 kg"', 'mass = "1e-9 kg"', "allowed: 1 mg to 1000 t"),
    ('mass = "1000 kg"', 'mass = "1e400 kg"', "finite"),
    ('unloading_stiffness = "5e7 N/m"\n\n[[contact]]',
     ('unloading_stiffness = "5e7 N/m"\ndamping_ratio = 1e30\n\n[[contact]]'),
     "damping_ratio: 1e+30 is out of range; allowed: 0 to 10"),
    ('unloading_stiffness = "5e7 N/m"\n\n[[contact]]', 'unloading_stiffness = "1e30 N/m"\n\n[[contact]]',
     "allowed: at most 1e12 N/m"),  # measured: exudyn lets the car pass through the wall, energy error 0
    ("points = [[0.0, 81603.0], [1.0, 81603.0]]", "points = [[0.0, 8e30], [1.0, 8e30]]", "allowed: at most 1e9 N"),
    ("cog = [-2.0, 0.0, 0.5]", "cog = [-2e30, 0.0, 0.5]", "allowed: -100 m to 100 m"),  # measured: passes the wall
    ("x = -2.0\ny = 0.0", "x = -2e30\ny = 0.0", "allowed: -100 m to 100 m"),
    ('name = "longitudinal_R"', 'name = "longitudinal_L"', "duplicate hinge or contact name"),
    ('name = "longitudinal_R"', 'name = "a:b"', "':'"),
    ('name = "cg"', 'name = "cg [g]"', "'['"),
])
def test_absurd_values_and_names(tmp_path, old, new, needle):
    assert old in KRASH
    path = tmp_path / "v.toml"
    path.write_text(krash(replace=(old, new)))
    with pytest.raises(InputError, match=re.escape(needle)):
        load_vehicle(path)


def test_a_hinge_named_like_a_contact_is_refused(tmp_path):
    car = tmp_path / "car"
    import shutil
    shutil.copytree(VEHICLES / "gcm", car)
    table = (car / "hinges.csv").read_text()
    contact = (car / "contacts.csv").read_text().splitlines()[1].split(",")[0]
    first_hinge = table.splitlines()[1].split(",")[0]
    (car / "hinges.csv").write_text(table.replace(first_hinge + ",", contact + ",", 1))
    with pytest.raises(InputError, match=f"duplicate hinge or contact name '{contact}'"):
        load_vehicle(car)


def test_a_placed_cell_grid_that_no_contact_touches_is_warned_about(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text(krash(SCENARIO + "cell_origin = [0.0, 5.0]\n"))
    with pytest.warns(InputWarning, match="no wall contact lies on the 4 x 9 load-cell grid"):
        load_vehicle(path)


# ---------------------------------------------------------------- damaged tables
CURVE = VEHICLES / "gcm" / "curves" / "rail_crush.csv"


def gcm_with_curve(tmp_path, text: str):
    import shutil
    car = tmp_path / "car"
    if not car.exists():
        shutil.copytree(VEHICLES / "gcm", car)
    (car / "curves" / CURVE.name).write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return car


@FAST
@given(cut=st.integers(min_value=0, max_value=len(CURVE.read_bytes()) - 1))
def test_a_curve_cut_anywhere_is_an_error_a_warning_or_harmless(tmp_path, cut):
    whole = CURVE.read_bytes()
    car = gcm_with_curve(tmp_path, whole[:cut])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            load_vehicle(car)
        except InputError as e:
            assert "\n" not in str(e)
            return
    kept = whole[:cut].decode()
    lines = [ln for ln in kept.splitlines() if ln.strip() and not ln.startswith("#")]
    full = [ln for ln in whole.decode().splitlines() if ln.strip() and not ln.startswith("#")]
    last = lines[-1]
    cut_mid_line = not kept.endswith("\n") and last != full[len(lines) - 1]
    other = [ln.split(",")[-1].strip() for ln in lines[1:-1]]
    short = cut_mid_line and other and len(last.split(",")[-1].strip()) < min(len(o) for o in other)
    if short or (len(lines) > 2 and last.count(",") < min(ln.count(",") for ln in lines[1:-1])):
        assert any(issubclass(w.category, InputWarning) for w in caught), f"cut at byte {cut}: {last!r}"


def test_truncated_curve_warnings_name_file_and_row(tmp_path):
    lines = CURVE.read_text().splitlines()
    car = gcm_with_curve(tmp_path, "\n".join(lines) + "\n" + lines[-1].split(",")[0][:1])
    with pytest.raises(InputError, match=r"rail_crush\.csv:row \d+: .*row of 1 cells .*cut off mid-row"):
        load_vehicle(car)  # a last row without its force and without a newline: cut mid-row
    last = lines[-1].rsplit(",", 1)
    car = gcm_with_curve(tmp_path, "\n".join(lines[:-1]) + "\n" + last[0] + "," + last[1][:1])
    with pytest.warns(InputWarning, match=r"rail_crush\.csv:row \d+: .*cut off mid-number"):
        load_vehicle(car)


def test_binary_and_non_utf8_tables(tmp_path):
    car = gcm_with_curve(tmp_path, "deformation [mm],force [kN]\n0,1\n5,\xb5\n".encode("latin-1"))
    with pytest.raises(InputError, match="not a UTF-8 text file"):
        load_vehicle(car)
    car = gcm_with_curve(tmp_path, b"\x00\x01\x02" * 50)
    with pytest.raises(InputError, match="rail_crush.csv"):
        load_vehicle(car)


def test_a_semicolon_table_is_named_as_such(tmp_path):
    car = gcm_with_curve(tmp_path, "deformation [mm];force [kN]\n0;0\n50;550,5\n")
    with pytest.raises(InputError, match=r"rail_crush\.csv:row 1: .*separated by ';'"):
        load_vehicle(car)


def test_non_utf8_reference_csv(tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_bytes("time [s],sled [g]\n0,1\n0.001,2 \xb5\n".encode("latin-1"))
    with pytest.raises(InputError,
                       match=r"ref\.csv: not UTF-8 text \(byte 0xb5 at offset 30\); save the file as UTF-8"):
        read_csv(ref)


@FAST
@given(junk=st.binary(min_size=0, max_size=400))
def test_random_bytes_as_a_vehicle_file(tmp_path, junk):
    path = tmp_path / "junk.toml"
    path.write_bytes(junk)
    with pytest.raises(InputError):
        load_vehicle(path)


# ---------------------------------------------------------------- the command line
def cli(capsys, *args) -> tuple[int, str]:
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("args", [
    ["--out", ""], ["--out", " "], ["--speed", "0 km/h"], ["--speed", "-3 m/s"], ["--speed", "nan m/s"],
    ["--speed", "1e30 km/h"], ["--speed", "56"], ["--speed", ""], ["--scale", "contact=1"],
    ["--scale", "contact=1", "--scale", "contact=2"], ["--scale", "contact=1e30"], ["--scale", "contact=nan"],
    ["--scale", "contact=0"], ["--scale", "contact=-1"], ["--scale", "contact=inf"], ["--frames", "nan"],
    ["--frames", "1e9"], ["--frames", "-5"], ["--frames", "inf"], ["--frames", ","], ["--frames", "0,200"],
    ["--frames", ",".join(["1"] * 25)], ["--scenario", "nope"],
])
def test_bad_simulate_options_fail_before_the_crash(capsys, tmp_path, args):
    if args == ["--scale", "contact=1"]:
        args = ["--scale", "contact=1", "--scale", " contact =1"]
    code, err = cli(capsys, "simulate", VEHICLES / "krash" / "model1.toml", *args)
    assert code == 2 and ONE_LINE.match(err) and err.count("\n") == 1, err
    assert "steps in" not in capsys.readouterr().out


def test_bad_out_folders_fail_before_the_crash(capsys, tmp_path):
    model = VEHICLES / "krash" / "model1.toml"
    (tmp_path / "file").write_text("x")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    for out, needle in ((tmp_path / "file", "exists and is not a folder"),
                        (tmp_path / "file" / "run", "is a file"),
                        (tmp_path / "mine", "other content"),
                        ("/proc/run", "cannot create a folder")):
        code, err = cli(capsys, "simulate", model, "--out", out)
        assert code == 2 and needle in err and ONE_LINE.match(err), err
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "precious"
    code, err = cli(capsys, "compare", model, tmp_path / "nothing.csv", "--map", "a=b", "--out", tmp_path / "file")
    assert code == 2 and "exists and is not a folder" in err


def test_argparse_errors_are_one_line():
    p = subprocess.run([sys.executable, "-m", "hingebody.cli", "simulate"], capture_output=True, text=True, check=False)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and p.stderr.startswith("hingebody: error: ")


def test_energy_balance_over_5_percent_is_invalid():
    from hingebody.run_writer import invalid_because, summary_dict
    from hingebody.result import CrashResult

    def result(err):
        return CrashResult(vehicle="v", scenario={}, scales={}, time=np.zeros(1), channels={}, hinges={},
                           cells=np.zeros((1, 1, 1)), pulse={},
                           summary={"energy balance error [% of initial kinetic energy]": err})
    assert invalid_because(result(4.9)) is None and summary_dict(result(4.9))["valid"] is True
    for err in (5.01, 35.0, float("nan")):
        assert "exceeds 5 %" in invalid_because(result(err))
        assert summary_dict(result(err))["valid"] is False


# ---------------------------------------------------------------- every cell of the GCM tables
HOSTILE_CELLS = ["", "nan", "inf", "-inf", "1e400", "-1", "0", "1e30", "-1e30", "abc", "1 kg", "1e-300", "-0",
                 " ", '"', "1,2", "١", "0x10", "None", "true", "1e6 N*m/deg", "5 mm", "bumper", "free", "mirror"]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(table=st.sampled_from(["hinges.csv", "contacts.csv"]), row=st.integers(1, 40), col=st.integers(0, 18),
       value=st.sampled_from(HOSTILE_CELLS))
def test_any_bad_cell_in_the_gcm_tables(tmp_path_factory, table, row, col, value):
    """A hostile value in any cell: an InputError naming the table, or a vehicle exudyn can assemble."""
    import shutil

    from hingebody.engine import CrashModel
    car = tmp_path_factory.mktemp("car")
    shutil.copytree(VEHICLES / "gcm", car, dirs_exist_ok=True)
    lines = (car / table).read_text().splitlines()
    r = row % (len(lines) - 1) + 1
    cells = lines[r].split(",")
    cells[col % len(cells)] = value
    lines[r] = ",".join(cells)
    (car / table).write_text("\n".join(lines) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        try:
            v = load_vehicle(car)
        except InputError as e:
            assert "\n" not in str(e) and table in str(e), str(e)
            return
    CrashModel(v)  # assembles without an exudyn error
    for s in v.scenarios.values():
        assert_runnable(s)


TOML_LINES = [i for i, ln in enumerate(KRASH.splitlines()) if re.match(r"^\w+ = ", ln)]
HOSTILE_TOML = ['""', '"nan"', "nan", "inf", "-inf", "0", "-1", "1e30", "1e-300", '"1e400 kg"', "true", "[]",
                "[1, 2]", '["a", 1, 2]', "{}", '"abc"', '"5 km/h"', '"0 ms"', '"1 kg"', "[[0.0, 1.0]]",
                "[[0.0, -1.0], [1.0, 2.0]]", "[[1.0, 1.0], [0.5, 1.0]]", '["m"]', '["kg", "N"]']


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(line=st.sampled_from(TOML_LINES), value=st.sampled_from(HOSTILE_TOML))
def test_any_bad_value_in_a_vehicle_file(tmp_path_factory, line, value):
    """Any key of the KRASH vehicle file set to a hostile value: InputError, or a model that assembles."""
    from hingebody.engine import CrashModel
    lines = KRASH.splitlines()
    lines[line] = lines[line].split(" = ")[0] + " = " + value
    v = loads_or_input_error(tmp_path_factory.mktemp("v"), "\n".join(lines) + "\n")
    if v is not None:
        CrashModel(v)
        assert_runnable(v.scenario())


def test_an_invalid_run_exits_4_and_is_marked(capsys, tmp_path, monkeypatch):
    """The CLI wiring of the 5 % rule, with the limit lowered so that KRASH model 1 (0.002 %) breaks it."""
    import json

    import hingebody.run_writer
    monkeypatch.setattr(hingebody.run_writer, "BALANCE_INVALID", 1e-6)
    code, err = cli(capsys, "simulate", VEHICLES / "krash" / "model1.toml", "--out", tmp_path / "run", "--no-plots")
    assert code == 4 and "hingebody: INVALID RESULT: energy balance error" in err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["valid"] is False and "exceeds 1e-06 %" in summary["invalid because"]


# ---------------------------------------------------------------- reference traces
REF_CELLS = ["", "nan", "inf", "-1e400", "abc", "1,2", '"', "0.1", "-0.01", "1e30", " ", "1;2", "\x00", "١"]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(row=st.integers(0, 12), col=st.integers(0, 2), value=st.sampled_from(REF_CELLS),
       cut=st.one_of(st.none(), st.integers(0, 400)))
def test_any_damaged_reference_csv_is_an_input_error_or_compares(tmp_path_factory, row, col, value, cut):
    """A reference CSV with a hostile cell (or cut short) reads and compares, or is one InputError."""
    import hingebody as hb
    t = np.round(np.arange(0.0, 0.05, 1e-4), 10)
    a = -20 * np.sin(np.pi * t / 0.05) ** 2
    lines = ["time [s],sled [g],spare [g]"] + [f"{ti:.9g},{ai:.9g},{2 * ai:.9g}" for ti, ai in zip(t, a)]
    cells = lines[row].split(",")
    cells[col] = value
    lines[row] = ",".join(cells)
    text = "\n".join(lines) + "\n"
    path = tmp_path_factory.mktemp("ref") / "ref.csv"
    path.write_text(text[:cut] if cut is not None else text)
    model = {"m": hb.Trace(name="m", quantity="acceleration", unit="g", time=t, values=a, filter_class="CFC60",
                           source={"impact speed [m/s]": 5.0})}
    try:
        ref = hb.read_reference(path)
        hb.compare(model, ref, {"m": "sled"})
    except InputError as e:
        assert "\n" not in str(e)


def test_compare_reads_the_reference_before_simulating_and_flags_invalid_runs(capsys, tmp_path):
    import json
    code, err = cli(capsys, "compare", VEHICLES / "krash" / "model1.toml", tmp_path / "missing.csv", "--map", "a=b",
                    "--out", tmp_path / "cmp")
    assert code == 2 and "missing.csv" in err and "steps in" not in capsys.readouterr().out
    run = tmp_path / "run"
    run.mkdir()
    t = np.arange(0, 0.05, 1e-4)
    a = -20 * np.sin(np.pi * t / 0.05) ** 2
    (run / "traces.csv").write_text("time [s],cg: acceleration x CFC60 [g]\n"
                                    + "".join(f"{x:.9g},{y:.9g}\n" for x, y in zip(t, a)))
    (run / "summary.json").write_text(json.dumps({"valid": False, "invalid because": "energy balance error 34 %",
                                                  "impact speed [km/h]": 18.0}))
    ref = tmp_path / "ref.csv"
    ref.write_text("time [s],sled CFC60 [g]\n" + "".join(f"{x:.9g},{1.1 * y:.9g}\n" for x, y in zip(t, a)))
    code, err = cli(capsys, "compare", run, ref, "--map", "cg: acceleration x CFC60=sled CFC60", "--out",
                    tmp_path / "cmp")
    assert code == 4 and "INVALID RESULT" in err and "energy balance error 34 %" in err
    assert (tmp_path / "cmp" / "comparison.json").is_file()


def test_a_stray_quote_in_a_table_gives_a_one_line_error(tmp_path):
    """A lone '"' opens a CSV field that swallows the following rows; the error stays one line."""
    import shutil
    car = tmp_path / "car"
    shutil.copytree(VEHICLES / "gcm", car)
    lines = (car / "contacts.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[6] = '"'
    lines[2] = ",".join(cells)
    (car / "contacts.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        load_vehicle(car)
    assert "\n" not in str(e.value) and "contacts.csv:row 3" in str(e.value)  # the third line of the file


# ---------------------------------------------------------------- identify and calibrate (issue 20)
# test_table's two-body car with its contact in a table instead of inline
TINY = TOML.replace('hinges = "hinges.csv"\n', 'hinges = "hinges.csv"\ncontacts = "contacts.csv"\n').replace(
    TOML[TOML.index("[[contact]]"):TOML.index("[[accelerometer]]")], "")
TINY_HINGES = ("name,group,kind,parent,child,x [mm],y [mm],z [mm],ax,ay,az,curve,unloading_stiffness\n"
               "rail,front,prismatic,rear,front,0,0,500,1,0,0,crush,50 kN/mm\n")
TINY_CONTACTS = ("name,body,x [mm],y,z,curve,unloading_stiffness,group\n"
                 "bumper,front,1000,0.0,0.5,crush,50 kN/mm,contact\n")


class Reached(Exception):
    """The identification (calibration) was reached with everything checked: a valid run."""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    """A two-body car with CSV tables (no closed loop: `check` passes) and a reference CSV of its cg."""
    root = tmp_path_factory.mktemp("tiny")
    car = root / "car"
    car.mkdir()
    (car / "vehicle.toml").write_text(TINY)
    (car / "hinges.csv").write_text(TINY_HINGES)
    (car / "contacts.csv").write_text(TINY_CONTACTS)
    t = np.arange(0, 0.1001, 1e-4)
    (root / "ref.csv").write_text("time [s],cg: acceleration x [g]\n" + "".join(
        f"{x:.4f},{-20 * np.sin(np.pi * x / 0.1):.5f}\n" for x in t))
    return car, root / "ref.csv"


@pytest.fixture
def stubbed(monkeypatch):
    """identify and calibrate stop where they would start simulating, after checking what they got."""
    import hingebody.identification
    import hingebody.calibration.procedure
    from hingebody.identification import DEOptions, Options, Problem
    from hingebody.calibration.variants import Calibration

    def identify(problem, *, options, **kw):
        assert isinstance(problem, Problem) and isinstance(options, Options)
        if kw.get("select") is not None:
            kw["select"].check()
        assert all(np.isfinite(v) for v in (options.tol_fun, options.tol_x, options.tol_con, problem.fd_step))
        assert options.tol_fun > 0 and options.tol_x > 0 and all(w >= 0 for w in problem.weights.values())
        assert np.all(np.isfinite(problem.lower)) and np.all(problem.lower > 0)
        assert np.all(problem.upper > problem.lower)
        assert any(problem.weights.values()) and all(isinstance(g, str) and g and ":" not in g for g in problem.groups)
        assert isinstance(kw.get("workers", 1), int) and kw.get("workers", 1) >= 1
        assert isinstance(kw.get("starts", 0), int) and kw.get("starts", 0) >= 0
        raise Reached

    def calibrate(cal, *, strategy, options, **kw):
        assert isinstance(cal, Calibration) and isinstance(strategy, DEOptions) and isinstance(options, Options)
        strategy.check()
        assert isinstance(kw.get("polish", True), bool)
        raise Reached
    def identify_cases(cases, *, options, **kw):
        from hingebody.identification.cases import Cases
        assert isinstance(cases, Cases) and isinstance(options, Options) and cases.problems
        for name, p in cases.problems.items():
            assert p.scenario.speed > 0 and p.vehicle.mass > 0 and np.all(p.upper > p.lower), name
        assert all(np.isfinite(c) and c > 0 for c in cases.coefficients.values()), cases.coefficients
        raise Reached
    import hingebody.identification.cases
    monkeypatch.setattr(hingebody.identification, "identify", identify)
    monkeypatch.setattr(hingebody.identification.cases, "identify_cases", identify_cases)
    monkeypatch.setattr(hingebody.calibration.procedure, "calibrate", calibrate)


def clean_or_valid(capsys, *args) -> str:
    """Run the CLI in this process: a one-line error (exit 2) or a valid run; returns which."""
    try:
        code = main([str(a) for a in args])
    except Reached:
        capsys.readouterr()
        return "valid"
    err = capsys.readouterr().err
    assert "Traceback" not in err and code in (0, 2), (args, code, err)
    if code == 2:
        lines = [ln for ln in err.splitlines() if not ln.startswith("hingebody: warning: ")]
        assert len(lines) == 1 and ONE_LINE.match(lines[0]), (args, err)
    return "error" if code else "valid"


SPEC_KEYS = ["scenario", "groups", "accelerometers", "x0", "designs", "starts", "seed", "subproblem", "method",
             "workers",
             "scheduler", "fd_step", "bounds", "split", "map", "weights", "constraints.velocity",
             "constraints.displacement", "constraints.peak_acceleration", "constraints.dynamic_crush", "constraints",
             "options.TolFun", "options.maxiter", "options.ftol",
             "options.TolX", "options.TolCon", "options.MaxIter", "options.MaxFunEvals", "options",
             "objective", "objective.kind", "objective.beta", "objective.gamma", "objective.peak", "search.global",
             "search.strategy", "search.points", "search.polish", "search.distance", "search.MaxFunEvals",
             "search.seed", "search.population", "search.coarse", "out", "case", "variables", "variables.auto",
             "select", "select.budget", "select.gain", "select.distinct", "select.probe", "select.MaxFunEvals",
             "nope"]
CASE_KEYS = ["name", "scenario", "reference", "map", "accelerometers", "weights", "constraints", "weight", "mass",
             "mass_on", "speed", "nope"]
CASE_VALUES = ['"40 km/h"', '"0 km/h"', '"1000 km/h"', '"40 kg"', "1200", "0.5", '["rear"]', '["rear", "nope"]',
               '"frontal"', "{velocity = 1}", '"a"', "-1", "nan", "[]", "{}"]
SPEC_VALUES = ["0", "-1", "1", "1.5", "2", "1099511627776", "nan", "inf", "-inf", '"x"', '""', '":"', '"a:b"', "true",
               "false", "[]", "[0.1]", "[0.1, 2.0]", "[nan, 1]", "[2.0, 0.1]", "[0.1, inf]", "{}", "{cg = 1}",
               '{cg = "a"}', "{nope = 1}", '{front = "a"}', '"raw"', "1e-300", "0.01", "[1]", '["cg"]', '["front"]',
               '["front", "front"]', "{front = [0.5, 1.5]}", '{x = ["rail"]}', '{x = [""]}', '{cg = [1, 2]}',
               '{cg = ["", 40]}', '{cg = ["a", 1]}', '"slsqp"', '"hybrid"', '"normalised"', '"de"', '"frontal"',
               '"tcp://127.0.0.1:1"', '"::"', "{peak = -1}", "[[0.5], [1.5]]", "{cg = 0}", "{cg = 0.5}", "[x]"]
FLAGS = {"--workers": ["-1", "0", "1", "2", "x", "1e3"], "--starts": ["-1", "0", "2", "x"],
         "--scheduler": ["nope", "tcp://", "::", "", "tcp://127.0.0.1:1"],
         "--fd-step": ["1e-300", "0.01", "nan", "-1", "0.6", "inf"],
         "--groups": ["", ",", "a:b", "front", "front,x=rail", "x=", "=rail", "front,front", "x=rail+", "nope"],
         "--x0": ["1", "nan", "0", "1,1", "1,1,1", "x", "-1", "inf"],
         "--map": ["cg=cg: acceleration x", "x=y", "=", "cg="],
         "--subproblem": ["slsqp", "trust-constr", "x"], "--method": ["slsqp", "x"],
         "--out": ["", " "], "--scenario": ["frontal", "nope"], "--global": [None],
         "--variables": ["auto", "auto=force+onset", "auto=x", "front=force+onset", "front=auto"],
         "--bounds": ["0.5,2", "2,0.5", "0.5", "x", "front=0.5:1.5", "front=a:b", "nope=0.5:1.5", "=0.5:1"],
         "--max-sims": ["0", "1", "10", "x", "-1"],
         "--resume": [None]}
DERIVE_FLAGS = {"--mass": ["1200 kg", "1e9 kg", "0 kg", "-5 kg", "1200", "x", "nan kg", "2 t"],
                "--mass-on": ["rear", "front", "rear,rear", "nope", "", ","],
                "--speed": ["50 km/h", "0 km/h", "-1 m/s", "1e6 km/h", "50", "x"],
                "--test": ["nowhere", ".", "ref.csv"]}
TABLE_CELLS = ["", "x", "nan", "-1", "0", "1e400", "1 kg", '"', "a:b", "front", "rear", "crush", "1e-300", "50 kN/mm",
               "prismatic", "rigid", "universal", "5 mm"]
CAL_KEYS = ["scenario", "groups", "bounds", "accelerometers", "velocity", "single", "fd_step", "workers", "scheduler",
            "out", "de.population", "de.CR", "de.F", "de.generations", "de.strategy", "de.tol", "de.penalty",
            "polish", "strategy", "options.MaxFunEvals", "latin_hypercube.n", "latin_hypercube.calibration",
            "latin_hypercube.factors", "latin_hypercube.mass", "objective.kind", "substitute", "nope"]


def test_any_spec_flag_or_table_is_a_clean_error_or_a_valid_run(capsys, tmp_path, tiny, stubbed):
    """Seeded fuzz over identification specs, identify flags, calibration specs and vehicle tables (issue 20):
    every case ends in one line (exit 2, no traceback) or reaches the run with checked settings."""
    import random
    car, ref = tiny
    rnd = random.Random(20)
    seen = {"valid": 0, "error": 0}
    spec = tmp_path / "spec.toml"
    for i in range(160):
        lines = [f"{rnd.choice(SPEC_KEYS)} = {rnd.choice(SPEC_VALUES)}" for _ in range(rnd.randint(1, 3))]
        spec.write_text(f'vehicle = "{car}"\nreference = "{ref}"\n' + "\n".join(lines) + "\n")
        seen[clean_or_valid(capsys, "identify", spec, "--out", tmp_path / f"o{i}")] += 1
    for i in range(120):
        args = []
        for flag in rnd.sample(sorted(FLAGS), rnd.randint(1, 3)):
            value = rnd.choice(FLAGS[flag])
            args += [flag] if value is None else [flag, value]
        out = [] if "--out" in args else ["--out", tmp_path / f"f{i}"]
        seen[clean_or_valid(capsys, "identify", car, "--reference", ref, *args, *out)] += 1
    for i in range(60):  # several cases (issue 30): [[case]] tables
        cases = []
        for k in range(rnd.randint(1, 2)):
            lines = [f'name = "c{k}"', f'reference = "{ref}"']
            lines += [f"{rnd.choice(CASE_KEYS)} = {rnd.choice(CASE_VALUES + SPEC_VALUES)}"
                      for _ in range(rnd.randint(0, 2))]
            cases.append("[[case]]\n" + "\n".join(lines))
        spec.write_text(f'vehicle = "{car}"\n' + "\n".join(cases) + "\n")
        seen[clean_or_valid(capsys, "identify", spec, "--out", tmp_path / f"k{i}")] += 1
    for i in range(40):  # derive (issue 30): a car brought to a test's mass and speed
        args = []
        for flag in rnd.sample(sorted(DERIVE_FLAGS), rnd.randint(1, 3)):
            args += [flag, rnd.choice(DERIVE_FLAGS[flag])]
        seen[clean_or_valid(capsys, "derive", car, "--out", tmp_path / f"d{i}", *args)] += 1
    cal = tmp_path / "cal.toml"
    for i in range(60):
        lines = [f"{rnd.choice(CAL_KEYS)} = {rnd.choice(SPEC_VALUES)}" for _ in range(rnd.randint(1, 2))]
        cal.write_text(f'substitute = "{car}"\nreference_vehicle = "{car}"\naccelerometers = ["cg"]\n'
                       'objective = {kind = "normalised", peak = "cg"}\n' + "\n".join(lines)
                       + '\n[[variant]]\nname = "nominal"\n')
        seen[clean_or_valid(capsys, "calibrate", cal, "--out", tmp_path / f"c{i}")] += 1
    import shutil
    for i in range(100):
        bad = tmp_path / f"car{i}"
        shutil.copytree(car, bad)
        table = bad / rnd.choice(["hinges.csv", "contacts.csv"])
        text = table.read_text()
        if rnd.random() < 0.3:
            table.write_text(text[:rnd.randrange(len(text))])
        else:
            rows = [r.split(",") for r in text.splitlines()]
            r = rnd.randrange(len(rows))
            rows[r][rnd.randrange(len(rows[r]))] = rnd.choice(TABLE_CELLS)
            table.write_text("\n".join(",".join(c) for c in rows) + "\n")
        seen[clean_or_valid(capsys, "check", bad)] += 1
    assert seen["valid"] > 20 and seen["error"] > 200, seen  # both sides are exercised


def test_bounds_and_a_budget_on_the_command_line_reach_the_run(capsys, tmp_path, tiny, monkeypatch):
    """--bounds LABEL=LO:HI and --max-sims N are the spec's bounds and [options] MaxFunEvals."""
    import hingebody.identification
    car, ref = tiny
    got = {}

    def identify(problem, *, options, **kw):
        got.update(lower=problem.lower.tolist(), upper=problem.upper.tolist(), budget=options.max_fev)
        raise Reached
    monkeypatch.setattr(hingebody.identification, "identify", identify)
    args = ["identify", car, "--reference", ref, "--groups", "front", "--out", tmp_path / "o"]
    assert clean_or_valid(capsys, *args, "--bounds", "front=0.5:1.5", "--max-sims", "7") == "valid"
    assert got == {"lower": [0.5], "upper": [1.5], "budget": 7}
    assert clean_or_valid(capsys, *args, "--bounds", "0.25,1.75") == "valid"
    assert got["lower"] == [0.25] and got["upper"] == [1.75]
    code, err = cli(capsys, *args, "--bounds", "front=1.5:0.5")
    assert code == 2 and "--bounds" in err and "low is not below high" in err and ONE_LINE.match(err), err


@pytest.mark.parametrize("body,needle", [
    ("bounds = [0.1]", "bounds: [0.1] is not allowed"), ('weights = {cg = "a"}', "weights.cg: 'a' is not a number"),
    ("options.MaxFunEvals = 0", "options.MaxFunEvals: 0 is out of range; allowed: an integer >= 1"),
    ("workers = 1.5", "workers: 1.5 is not an integer"), ('starts = "3"', "starts: '3' is not an integer"),
    ("weights = {cg = 0}", "weights: every accelerometer's weight is 0"),
    ("constraints.velocity = nan", "constraints.velocity: nan is not allowed"),
    ("options.TolX = 0", "options.TolX: 0 is out of range"), ("x0 = true", "x0: true is not allowed"),
    ('split = {x = ["a:b"]}', "split.x[0]: 'a:b' is not a name"),
    ("objective = {kind = \"hybrid\", gamma = {peak = -1}}", "objective.gamma.peak: -1 is out of range"),
    ('vehicle = "a"', "not valid TOML"),  # a duplicate key
])
def test_identification_spec_mistakes_name_the_key(capsys, tmp_path, tiny, stubbed, body, needle):
    car, ref = tiny
    spec = tmp_path / "spec.toml"
    spec.write_text(f'vehicle = "{car}"\nreference = "{ref}"\n{body}\n')
    code, err = cli(capsys, "identify", spec, "--out", tmp_path / "o")
    assert code == 2 and needle in err and str(spec) in err and ONE_LINE.match(err), err


@pytest.mark.parametrize("args,needle", [
    (["--scheduler", "nope"], "--scheduler: 'nope' is not a scheduler address"),
    (["--workers", "-1"], "--workers: -1 is out of range"), (["--starts", "-1"], "--starts: -1 is out of range"),
    (["--fd-step", "1e-300"], "--fd-step: 1e-300 is not allowed"),
    (["--groups", "front,"], "--groups: '' is not a name"),
    (["--groups", "x=a:b"], "--groups: 'a:b' is not a name"), (["--out", ""], "--out: '' is not a non-empty string"),
])
def test_identify_flag_mistakes_name_the_flag(capsys, tmp_path, tiny, stubbed, args, needle):
    car, ref = tiny
    code, err = cli(capsys, "identify", car, "--reference", ref, *args)
    assert code == 2 and needle in err and ONE_LINE.match(err), err


@pytest.mark.parametrize("body,needle", [
    ('scenario = "nope"', "scenario: vehicle 'tiny' has no scenario 'nope'"),
    ("latin_hypercube.factors = {nope = [0.8, 1.2]}", "latin_hypercube.factors: unknown group(s) nope"),
    ("substitute = 5", "substitute: 5 is not a non-empty string"), ("de.CR = 2", "de.CR: 2 is out of range"),
])
def test_calibration_spec_mistakes_name_the_key(capsys, tmp_path, tiny, stubbed, body, needle):
    car, _ = tiny
    spec = tmp_path / "cal.toml"
    head = "" if body.startswith("substitute") else f'substitute = "{car}"\n'
    spec.write_text(f'{head}reference_vehicle = "{car}"\naccelerometers = ["cg"]\n'
                    f'objective = {{kind = "normalised", peak = "cg"}}\n{body}\n[[variant]]\nname = "nominal"\n')
    code, err = cli(capsys, "calibrate", spec, "--out", tmp_path / "o")
    assert code == 2 and needle in err and str(spec) in err and ONE_LINE.match(err), err


def test_identify_and_calibrate_check_their_folder_first(capsys, tmp_path, tiny, stubbed):
    car, ref = tiny
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    (tmp_path / "file").write_text("x")
    (tmp_path / "ident").mkdir()
    (tmp_path / "ident" / "history.csv").write_text("id\n")
    spec = tmp_path / "cal.toml"
    spec.write_text(f'substitute = "{car}"\nreference_vehicle = "{car}"\naccelerometers = ["cg"]\n'
                    'objective = {kind = "normalised", peak = "cg"}\n[[variant]]\nname = "nominal"\n')
    for out, needle in ((tmp_path / "mine", "other content"), (tmp_path / "file", "not a folder"),
                        ("", "--out: ")):
        code, err = cli(capsys, "identify", car, "--reference", ref, "--out", out)
        assert code == 2 and needle in err and ONE_LINE.match(err), err
        code, err = cli(capsys, "calibrate", spec, "--out", out)
        assert code == 2 and needle in err and ONE_LINE.match(err), err
    code, err = cli(capsys, "calibrate", spec, "--out", tmp_path / "ident")  # an identification is not a calibration
    assert code == 2 and "other content (no variants)" in err
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "precious"


def test_python_api_misuse_is_a_type_error(tiny):
    import hingebody as hb
    from hingebody.identification import identify, make_problem
    from hingebody.readers import read_reference
    car, ref_path = tiny
    v, ref = load_vehicle(car), read_reference(ref_path)
    problem = make_problem(v, ref)
    for call, needle in ((lambda: hb.CrashModel("x"), "vehicle: expected Vehicle"),
                         (lambda: make_problem(None, ref), "vehicle: expected Vehicle"),
                         (lambda: make_problem(v, ref, constraints="x"), "constraints: expected list"),
                         (lambda: hb.compare(ref, ref, "x"), "mapping: expected dict"),
                         (lambda: hb.compare(None, ref, {"a": "b"}), "model_traces: expected dict or CrashResult"),
                         (lambda: identify(problem, options="x"), "options: expected Options"),
                         (lambda: identify(problem, executor="x"), "executor: expected Executor")):
        with pytest.raises(TypeError, match=needle):
            call()
    for kw, needle in (({"bounds": [float("nan"), 1]}, "bounds"), ({"weights": {"cg": float("nan")}}, "weights.cg"),
                       ({"velocity": float("nan")}, "velocity"), ({"design": {"front": float("nan")}}, "design.front")):
        with pytest.raises(InputError, match=needle):
            make_problem(v, ref, **kw)


def test_damaged_checkpoints_on_resume_are_one_line_errors(tiny):
    from hingebody.identification import make_problem
    from hingebody.identification.checkpoint import History, check_problem
    from hingebody.readers import read_reference
    car, ref = tiny
    problem = make_problem(load_vehicle(car), read_reference(ref))
    folder = ref.parent / "damaged"
    folder.mkdir()
    (folder / "problem.json").write_text("{x")
    with pytest.raises(InputError, match="problem.json: not a problem description"):
        check_problem(folder / "problem.json", problem.describe(), resume=True)
    (folder / "history.csv").write_bytes(b"id,x:front\n0,\xff\xfe\n")
    with pytest.raises(InputError, match="history.csv: damaged history: byte 13 is not UTF-8"):
        History(folder / "history.csv", problem, resume=True)
    (folder / "history.csv").write_text("")  # killed before its header: nothing to replay, not another problem
    History(folder / "history.csv", problem, resume=True).close()
    assert (folder / "history.csv").read_text().startswith("id,x:contact,x:front,f,")


def test_cut_and_empty_tables_are_warned_about_or_refused(tmp_path):
    import shutil
    car = tmp_path / "gcm"
    shutil.copytree(VEHICLES / "gcm", car)
    toml = (car / "vehicle.toml").read_text()  # its full-width scenarios: two contacts meet no offset face
    (car / "vehicle.toml").write_text(re.sub(r"# load cases beyond.*?(?=\[curve\.)", "", toml, flags=re.S))
    whole = (car / "contacts.csv").read_bytes()
    header, first, second = whole.decode().splitlines()[:3]
    n = len(header.split(","))  # every row of the GCM's contacts has as many cells as the header
    cut = len(header) + 1 + len(",".join(first.split(",")[:8])) - 1  # into the first row's 8th cell
    (car / "contacts.csv").write_bytes(whole[:cut])  # the header and most of one row, no newline
    with pytest.raises(InputError, match=rf"contacts\.csv:row 2: .*row of 8 cells where the header has at least {n}"):
        load_vehicle(car)
    (car / "contacts.csv").write_text(f"{header}\n{first}\n{','.join(second.split(',')[:8])}\n")  # short, ended
    with pytest.warns(InputWarning, match=rf"contacts\.csv:row 3: last row has 8 cells, every other row at least {n}"):
        load_vehicle(car)
    (car / "contacts.csv").write_bytes(whole)
    (car / "hinges.csv").write_text((VEHICLES / "gcm" / "hinges.csv").read_text().splitlines()[0] + "\n")
    with pytest.raises(InputError, match="vehicle.hinges: .*hinges.csv has a header but no rows"):
        load_vehicle(car)


@pytest.mark.parametrize("old,new,needle", [
    ('type = "box", size = [2.0, 1.4, 1.0]', 'type = "box", size = [2.0, 0.0, 1.0]', "three positive edge lengths"),
])
def test_a_flat_box_is_refused(tmp_path, old, new, needle):
    text = (VEHICLES / "frame3d" / "vehicle.toml").read_text()
    assert old in text
    path = VEHICLES / "frame3d"
    import shutil
    shutil.copytree(path, tmp_path / "car")
    (tmp_path / "car" / "vehicle.toml").write_text(text.replace(old, new))
    with pytest.raises(InputError, match=needle):
        load_vehicle(tmp_path / "car")


def test_a_curve_with_a_file_and_points_is_refused(tmp_path):
    import shutil
    shutil.copytree(VEHICLES / "gcm", tmp_path / "car")
    toml = tmp_path / "car" / "vehicle.toml"
    text = toml.read_text()
    head = re.search(r'\[curve\.(\w+)\]\nfile = "[^"]+"\n', text)
    toml.write_text(text.replace(head.group(0), head.group(0) + "points = [[0, 1], [1, 1]]\n"))
    with pytest.raises(InputError, match=f"curve.{head.group(1)}: give 'file' or 'points'"):
        load_vehicle(tmp_path / "car")


# ---------------------------------------------------------------- barriers
BARRIER_TYPES = ['"rigid_wall"', '"offset_rigid"', '"odb"', '"pole"', '"moving_barrier"', '"vehicle"', '"wall"', "1",
                 '""']
BARRIER_VALUES = HOSTILE_TOML + ['"30 deg"', '"-75 deg"', '"40 %"', '"140 %"', '"0 %"', '"left"', '"middle"',
                                 '"150 mm"', '"1400 kg"', '"50 km/h"', '"self"', '"nowhere"', '"model1.toml"',
                                 '"honeycomb"', '"0.3"', "0.3", "-0.3", '"3 m"']


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(BARRIER_TYPES),
       entries=st.lists(st.tuples(st.sampled_from(sorted(BARRIER_DIMS)), st.sampled_from(BARRIER_VALUES)),
                        max_size=3))
def test_any_barrier_is_an_input_error_or_a_model_that_runs(tmp_path_factory, kind, entries):
    """Any barrier table (types, keys, units, overlaps, angles, second vehicles): a one-line InputError
    naming the file, or a model that assembles with a runnable scenario."""
    from hingebody.engine import CrashModel
    folder = tmp_path_factory.mktemp("b")
    (folder / "model1.toml").write_text(KRASH)
    table = ", ".join([f"type = {kind}"] + [f"{k} = {v}" for k, v in dict(entries).items()])
    v = loads_or_input_error(folder, KRASH.replace(SCENARIO, SCENARIO + f"barrier = {{{table}}}\n"))
    if v is not None:
        model = CrashModel(v)
        assert_runnable(v.scenario())
        assert len(model.dofs) >= len(v.contacts)


def test_the_renamed_subproblem_flag_and_key_name_their_new_name(capsys, tmp_path, tiny, stubbed):
    """Issue 32 §4: --method (and the spec's method) was the SQP's subproblem solver, while the Python
    method is local/global: one word, one meaning; the old spelling is refused, naming the new."""
    car, ref = tiny
    code, err = cli(capsys, "identify", car, "--reference", ref, "--method", "slsqp", "--out", tmp_path / "o")
    assert code == 2 and "--method" in err and "--subproblem" in err and ONE_LINE.match(err), err
    spec = tmp_path / "spec.toml"
    spec.write_text(f'vehicle = "{car}"\nreference = "{ref}"\nmethod = "slsqp"\n')
    code, err = cli(capsys, "identify", spec, "--out", tmp_path / "o")
    assert code == 2 and "method: is now called 'subproblem'" in err and ONE_LINE.match(err), err
    assert clean_or_valid(capsys, "identify", car, "--reference", ref, "--subproblem", "trust-constr",
                          "--out", tmp_path / "o") == "valid"


def test_a_reference_or_noise_study_of_another_scenario_is_warned_about(tmp_path, tiny):
    """Issue 32 §4: a run-folder reference whose summary.json names another scenario, and a noise study
    made at another scenario, each get one warning line naming it (and the run goes on)."""
    import shutil

    import hingebody as hb
    from hingebody.errors import InputWarning
    from hingebody.identification import make_problem
    from hingebody.run_writer import write_run
    car, ref = tiny
    own = tmp_path / "car"
    shutil.copytree(car, own)
    vehicle = hb.load_vehicle(own)
    run = tmp_path / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write_run(hb.CrashModel(vehicle).run({}), vehicle, run, pictures=False)
    summary = json.loads((run / "summary.json").read_text())
    asked = summary["scenario"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_problem(vehicle, hb.read_run(run))
    assert not [w for w in caught if issubclass(w.category, InputWarning)]
    (run / "summary.json").write_text(json.dumps(summary | {"scenario": "side_impact"}))
    (own / "noise_study.json").write_text(json.dumps({"fd_step": 0.01, "scenario": "side_impact"}))
    with pytest.warns(InputWarning) as caught:
        make_problem(hb.load_vehicle(own), hb.read_run(run))
    messages = [str(w.message) for w in caught]
    assert any(f"reference was made at scenario side_impact, the problem runs {asked!r}" in m for m in messages)
    assert any("noise study was made at scenario 'side_impact'" in m and "noise_study.json" in m for m in messages)
    assert all("\n" not in m for m in messages)


def test_compare_without_a_map_rates_the_accelerations_two_runs_share(capsys, tmp_path, tiny):
    """Issue 32 §4: two runs of one car need no --map: the x accelerations both name alike are
    compared; a vehicle whose accelerometers the reference does not name is refused before it runs."""
    car, ref = tiny
    for name, scale in (("a", []), ("b", ["--scale", "front=1.2"])):
        assert main(["simulate", str(car), "--out", str(tmp_path / name), "--no-plots", *scale]) == 0
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "no --map: comparing the 1 x accelerations" in out
    assert list(json.loads((tmp_path / "c" / "comparison.json").read_text())) == ["cg: acceleration x"]
    code, err = cli(capsys, "compare", car, tmp_path / "nothing.csv", "--out", tmp_path / "d")
    assert code == 2 and ONE_LINE.match(err), err


# ---------------------------------------------------------------- issue 33: names, bounds, the API
CAL_SPEC = ('substitute = "{car}"\nreference_vehicle = "{car}"\naccelerometers = ["cg"]\n'
            'objective = {{kind = "normalised", peak = "cg"}}\n{extra}\n[[variant]]\nname = "{name}"\n')


@pytest.mark.parametrize("name", ["../escape", "a/b", "../../outside", ".", "..", "/abs", "a\\\\b", "tab\\there"])
def test_a_variant_or_case_name_that_would_be_a_path_is_refused(capsys, tmp_path, tiny, stubbed, name):
    """A name is a name: a variant's or a case's names a folder, so path separators, '.', '..' and
    control characters are refused before anything is written, inside --out or beside it."""
    car, ref = tiny
    spec = tmp_path / "cal.toml"
    spec.write_text(CAL_SPEC.format(car=car, name=name, extra=""))
    code, err = cli(capsys, "calibrate", spec, "--out", tmp_path / "o")
    assert code == 2 and "variant[0].name" in err and "names a folder" in err and ONE_LINE.match(err), err
    spec.write_text(f'vehicle = "{car}"\n[[case]]\nname = "{name}"\nreference = "{ref}"\n')
    code, err = cli(capsys, "identify", spec, "--out", tmp_path / "i")
    assert code == 2 and "case[0].name" in err and "names a folder" in err, err
    assert not any((tmp_path / n).exists() for n in ("escape", "o", "i", "a", "outside"))


@pytest.mark.parametrize("cell", ["a/b", "..", "x\\\\y"])
def test_a_table_name_that_would_be_a_path_is_refused(tmp_path, tiny, cell):
    """Group and curve names name the identified car's curve files (curves/identified/CURVE@GROUP.csv)."""
    import shutil
    car, _ = tiny
    bad = tmp_path / "car"
    shutil.copytree(car, bad)
    (bad / "hinges.csv").write_text(TINY_HINGES.replace("rail,front,", f"rail,{cell},"))
    with pytest.raises(InputError, match=r"hinges.csv.*would name a file outside its folder"):
        load_vehicle(bad)


def test_out_as_the_working_folder_is_a_clear_error(capsys, tmp_path, tiny, monkeypatch):
    car, _ = tiny
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    for out in (".", "..", str(empty)):
        code, err = cli(capsys, "simulate", car, "--out", out)
        assert code == 2 and "--out: " in err and "is the folder the command runs in" in err and ONE_LINE.match(err)
    assert list(empty.iterdir()) == []


def _tiny_problem(tiny, **kw):
    from hingebody.identification import make_problem
    car, ref = tiny
    return make_problem(car, ref, **kw)


@pytest.mark.parametrize("kw,needle", [
    ({"bounds": {"front": [0.1, 1e4]}}, "bounds: bounds of front: 0.1 .. 10000; allowed: within 1e-3 to 1e3"),
    ({"bounds": [0.0005, 2]}, "allowed: within 1e-3 to 1e3"),
    ({"variables": {"front": ["force", "stretch"]}, "bounds": {"front.stretch": [0.5, 1e6]}}, "front.stretch"),
    ({"variables": {"front": ["force", "unloading"]}, "bounds": {"front.unloading": [1e-9, 1]}}, "front.unloading"),
    ({"weights": {"cg": 1e300}}, "weights.cg: 1e+300 is out of range"),
    ({"design": {"nope": 1.0}}, "design: design factor(s) for nope"),
    ({"objective": {"kind": "hybrid", "reference": {"bogus: x": 1.0}}}, "objective.reference: reference value(s) "
                                                                        "'bogus: x' of nothing the objective"),
    ({"objective": {"kind": "hybrid", "reference": {"intrusion [m]: nope": 1.0}}}, "'intrusion [m]: nope'"),
    ({"velocity": 0}, "velocity: 0 is not allowed; allowed: false, 'raw' or a finite number > 0"),
    ({"velocity": -0.0}, "velocity: -0.0 is not allowed"),
])
def test_bounds_weights_and_objective_values_are_checked_where_they_are_read(tiny, kw, needle):
    """What the run would refuse (or divide by) is refused when the problem is made, naming the key."""
    with pytest.raises(InputError) as e:
        _tiny_problem(tiny, **kw)
    assert needle in str(e.value), str(e.value)


def test_a_start_of_the_wrong_length_is_refused_not_broadcast(tiny):
    from hingebody.identification import identify
    problem = _tiny_problem(tiny, groups=["front", "contact"])
    for kw, key in (({"x0": [1.0]}, "x0"), ({"designs": [[1.0]]}, "designs"), ({"x0": [1.0, 1.0, 1.0]}, "x0")):
        with pytest.raises(InputError, match=rf"^{key}: \d values for 2 variables; allowed: a number"):
            identify(problem, **kw)


@pytest.mark.parametrize("kw,needle", [
    ({"starts": 1.5}, "starts: 1.5 is not an integer"), ({"seed": -1}, "seed: -1 is out of range"),
    ({"seed": 1.5}, "seed: 1.5 is not an integer"), ({"workers": 0}, "workers: 0 is out of range"),
    ({"x0": True}, "x0: true is not allowed"), ({"resume": "yes"}, "resume: 'yes' is not True or False"),
    ({"x0": "a"}, "x0: 'a' is not allowed"), ({"designs": "x"}, "designs: 'x' is not a list"),
    ({"out": 123}, "out: 123 is not a non-empty string"),
])
def test_the_apis_keywords_are_checked_as_the_spec_checks_them(tiny, kw, needle):
    from hingebody.identification import identify
    with pytest.raises(InputError) as e:
        identify(_tiny_problem(tiny), **kw)
    assert str(e.value).startswith(needle), str(e.value)


@pytest.mark.parametrize("kw,needle", [
    ({"tol_fun": -1}, "options.TolFun: -1 is out of range"), ({"max_iter": -1}, "options.MaxIter: -1 is out"),
    ({"max_iter": 1.5}, "options.MaxIter: 1.5 is not an integer"), ({"tol_x": 0}, "options.TolX: 0 is out"),
    ({"max_fev": 0}, "options.MaxFunEvals: 0 is out of range"), ({"method": "x"}, "options.method: 'x'"),
])
def test_options_check_themselves_as_the_spec_checks_their_names(kw, needle):
    from hingebody.identification import Options
    with pytest.raises(InputError) as e:
        Options(**kw)
    assert str(e.value).startswith(needle), str(e.value)


def test_paths_in_the_api_name_the_argument(tmp_path):
    import hingebody as hb
    for bad in (None, 123, [str(tmp_path)]):
        with pytest.raises(TypeError, match=r"^path: expected str or Path"):
            hb.load_vehicle(bad)
        with pytest.raises(TypeError, match=r"^folder: expected str or Path"):
            hb.read_run(bad)


def test_calibration_bounds_and_peak_are_checked_before_a_reference_is_simulated(capsys, tmp_path, tiny, stubbed):
    car, _ = tiny
    spec = tmp_path / "cal.toml"
    for extra, needle in (("bounds = [1.5, 2.0]", "bounds: bounds of every factor 1.5 .. 2 leave out 1"),
                          ("velocity = 0", "velocity: 0 is not allowed"),
                          ("velocity = -0.0", "velocity: -0.0 is not allowed")):
        spec.write_text(CAL_SPEC.format(car=car, name="nominal", extra=extra))
        code, err = cli(capsys, "calibrate", spec, "--out", tmp_path / "o")
        assert code == 2 and needle in err and ONE_LINE.match(err), err
    spec.write_text(CAL_SPEC.format(car=car, name="nominal", extra="").replace(', peak = "cg"', ""))
    code, err = cli(capsys, "calibrate", spec, "--out", tmp_path / "o")
    assert code == 2 and "objective.peak: objective 'normalised' needs peak" in err and "cg" in err, err
    assert "B_pillar_bot" not in err


def test_a_toml_file_with_a_byte_order_mark_reads(tmp_path, tiny):
    import shutil
    car, _ = tiny
    bom = tmp_path / "car"
    shutil.copytree(car, bom)
    (bom / "vehicle.toml").write_bytes(b"\xef\xbb\xbf" + (car / "vehicle.toml").read_bytes())
    assert load_vehicle(bom).name == load_vehicle(car).name


def test_clearance_beyond_any_car_is_refused(tmp_path, tiny):
    import shutil
    car, _ = tiny
    bad = tmp_path / "car"
    shutil.copytree(car, bad)
    header = TINY_HINGES.replace(",unloading_stiffness\n", ",unloading_stiffness,clearance [m]\n")
    (bad / "hinges.csv").write_text(header.replace("50 kN/mm\n", "50 kN/mm,1e9\n"))
    with pytest.raises(InputError, match=r"clearance: 1e\+09 m is out of range; allowed: at most 10 m"):
        load_vehicle(bad)


NAME_PIECES = ["a", "b", "..", ".", "/", "\\\\", "\\t", " ", "x:y", "é", "-", "_", "~"]
BOUNDS_FORMS = ["[0.1, 2.0]", "[0.0005, 2]", "[0.5, 1e4]", "{front = [0.1, 1e4]}", "{front = [0.5, 1.5]}",
                '{"front.stretch" = [0.5, 1e6]}', '{"front.unloading" = [1e-9, 1]}', '{"front.onset" = [-1, 1]}',
                "{front = [2, 1]}", "{nope = [0.5, 1.5]}", "[1, 1]", "{front = [0.001, 1000]}"]
API_KEYWORDS = {"x0": [True, "a", [1.0], [1.0, 1.0], 1.0, -1.0, 0.5, np.array([1.0, 1.0]), {"front": 1.2}, {"no": 1},
                       float("nan")],
                "designs": ["x", [[1.0]], [[1.0, 1.0]], [], [np.ones(2)], [True]],
                "starts": [1.5, -1, 0, 2, "2", True], "seed": [-1, 1.5, 0, 7, None], "workers": [0, 1, 2, -3, 1.0],
                "resume": ["yes", 1, False], "out": [123, "", None], "progress": ["no", False]}


def test_names_bounds_and_api_keywords_fuzz(capsys, tmp_path, tiny, stubbed, monkeypatch):
    """Seeded fuzz over issue 33's kinds: variant and case names built of path pieces, bounds in every
    form, and identify's keywords from the API. Every case is a one-line InputError (or TypeError for
    an argument of the wrong type) or reaches the run with what it would run; nothing is written
    outside --out."""
    import random
    from hingebody.identification import procedure as run_module
    car, ref = tiny
    rnd = random.Random(33)
    seen = {"valid": 0, "error": 0}
    spec = tmp_path / "spec.toml"
    for i in range(60):
        name = "".join(rnd.choice(NAME_PIECES) for _ in range(rnd.randint(1, 3)))
        spec.write_text(CAL_SPEC.format(car=car, name=name, extra=f"bounds = {rnd.choice(BOUNDS_FORMS)}"
                                        if rnd.random() < 0.5 else ""))
        seen[clean_or_valid(capsys, "calibrate", spec, "--out", tmp_path / "w" / f"c{i}")] += 1
        spec.write_text(f'vehicle = "{car}"\ngroups = ["front", "contact"]\nbounds = {rnd.choice(BOUNDS_FORMS)}\n'
                        f'[[case]]\nname = "{name}"\nreference = "{ref}"\n')
        seen[clean_or_valid(capsys, "identify", spec, "--out", tmp_path / "w" / f"i{i}")] += 1
    assert not [p for p in tmp_path.iterdir() if p.name not in ("spec.toml", "w")]  # nothing beside --out

    def reached(*a, **k):
        raise Reached
    monkeypatch.setattr(run_module, "checkpointed", reached)
    problem = _tiny_problem(tiny, groups=["front", "contact"])
    for _ in range(80):
        kw = {k: rnd.choice(v) for k, v in rnd.sample(sorted(API_KEYWORDS.items()), rnd.randint(1, 3))}
        try:
            run_module.identify(problem, **{k: v for k, v in kw.items() if v is not None})
            raise AssertionError(f"{kw}: returned without reaching the run")
        except Reached:
            seen["valid"] += 1
        except (InputError, TypeError) as e:
            assert "\n" not in str(e) and any(str(e).startswith((f"{k}:", f"{k}[")) for k in kw), (kw, str(e))
            seen["error"] += 1
    assert seen["valid"] > 10 and seen["error"] > 60, seen


def test_calibrate_and_identify_cases_check_their_keywords(tmp_path, tiny):
    """The calibration's and several cases' API keywords go through identify's checks."""
    from hingebody.calibration import calibrate, load_calibration
    from hingebody.identification import load_spec, problem_from_spec
    from hingebody.identification.cases import identify_cases
    car, ref = tiny
    spec = tmp_path / "cal.toml"
    spec.write_text(CAL_SPEC.format(car=car, name="nominal", extra=""))
    cal, strategy, options, _ = load_calibration(spec)
    for kw, needle in (({"out": 123}, "out: 123 is not a non-empty string"), ({"workers": 0}, "workers: 0 is out"),
                       ({"resume": "yes"}, "resume: 'yes' is not True or False"),
                       ({"polish": 1}, "polish: 1 is not True or False")):
        with pytest.raises(InputError) as e:
            calibrate(cal, strategy=strategy, options=options, **kw)
        assert str(e.value).startswith(needle), str(e.value)
    cases_spec = tmp_path / "cases.toml"
    cases_spec.write_text(f'vehicle = "{car}"\n[[case]]\nname = "a"\nreference = "{ref}"\n')
    cases = problem_from_spec(load_spec(cases_spec))[0]
    with pytest.raises(InputError, match=r"^out: 123 is not a non-empty string"):
        identify_cases(cases, out=123)
