"""Variables chosen by the measurement (issue 30 §4): ``[variables] auto = true``.

A synthetic truth on KRASH model 4 (100 ms) with its longitudinals split front and rear: the
firewall engages 30 mm later (an onset into its 125 mm dead space), the front longitudinals carry
0.9 of their force, the rear ones unload 1.5 times stiffer; nothing else differs. Among the 16
candidates (four groups, four kinds each) the forward selection must keep those three and recover
them within 5 %.
"""

from __future__ import annotations

import json
import warnings

import pytest

import hingebody as hb
from hingebody.identification import split_groups
from hingebody.laws import Variation
from hingebody.run_writer import write_run

from .conftest import ROOT, cli_run, krash4, needs_10146

SPLIT = {"front": ["front_longitudinal_L", "front_longitudinal_R"],
         "rear": ["rear_longitudinal_L", "rear_longitudinal_R"]}
TRUTH = {"firewall.onset": 0.03, "front": 0.9, "rear.unloading": 1.5}
SPEC = """
vehicle = "krash.toml"
reference = "ref"
groups = ["contact", "firewall", "front", "rear"]
workers = 2
[split]
front = ["front_longitudinal_L", "front_longitudinal_R"]
rear = ["rear_longitudinal_L", "rear_longitudinal_R"]
"""


@pytest.fixture(scope="module")
def selected(tmp_path_factory):
    folder = tmp_path_factory.mktemp("select")
    krash4(folder)
    car = split_groups(hb.load_vehicle(folder / "krash.toml"), SPLIT)
    truth = {"firewall": Variation(onset=0.03), "front": 0.9, "rear": Variation(unloading=1.5)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write_run(hb.CrashModel(car).run(truth), car, folder / "ref", pictures=False)
    (folder / "spec.toml").write_text(SPEC + "[variables]\nauto = true\n")
    run = cli_run("identify", folder / "spec.toml", "--out", folder / "out")
    assert run.returncode == 0, run.stderr
    return folder, json.loads((folder / "out" / "result.json").read_text()), run.stdout


def test_the_selection_keeps_what_the_truth_varied_and_recovers_it(selected):
    folder, res, stdout = selected
    sel = res["selection"]
    assert len(sel["candidates"]) == 16 and set(TRUTH) <= set(sel["kept"]), sel["kept"]
    for label, v in TRUTH.items():
        assert res["x"][label] == pytest.approx(v, rel=0.05), (label, res["x"])
    assert len(sel["kept"]) <= 4  # at most one variable the truth did not vary
    assert "## Variables chosen by the measurement" in (folder / "out" / "tables.md").read_text()
    assert "variables chosen from 16 candidates" in stdout
    # the identified car carries them: the firewall's onset in its law
    car = hb.load_vehicle(folder / "out" / "vehicle")
    firewall = next(j for j in car.joints if j.group == "firewall").laws[0]
    assert firewall.onset == pytest.approx(res["x"]["firewall.onset"], rel=1e-12)


def test_a_global_identification_explores_the_kept_variables_from_where_the_selection_ended(selected, tmp_path):
    """--global after the selection: the screen and polish run on the kept variables only, and end
    where the local identification did (the selection replays: same candidates, same rounds)."""
    from hingebody.identification import ScreenOptions, SearchOptions, identify, load_spec, problem_from_spec
    folder, res, _ = selected
    problem, run, options = problem_from_spec(load_spec(folder / "spec.toml"))
    glob = identify(problem, method="global", search=SearchOptions(strategy=ScreenOptions(points=8), polish=1),
                    options=options, select=run["select"], workers=2, report=False)
    assert glob.selection["kept"] == res["selection"]["kept"] and glob.names == list(res["x"])
    assert glob["global"]["strategy"] == "screen"
    for label, v in TRUTH.items():
        assert glob.x_dict[label] == pytest.approx(v, rel=0.05)


@pytest.mark.parametrize("top, tables, message", [
    ("", "[variables]\nauto = false", "variables.auto: false is not allowed"),
    ("", '[variables]\nauto = true\nfront = ["force"]', "auto alone"),
    ("", "[variables]\nauto = true\n[select]\nbudget = 1", "select.budget: 1 is out of range"),
    ("", "[select]\nbudget = 50", "with variables auto"),
    ("", '[variables]\nauto = ["shift"]', "'shift' is not allowed"),
    ("x0 = 1.1", "[variables]\nauto = true", "starts from the raw model"),
    ("starts = 2", "[variables]\nauto = true", "starts from the raw model"),
])
def test_selection_mistakes_are_one_line_errors(selected, tmp_path, capsys, top, tables, message):
    from hingebody.cli import main
    folder, _, _ = selected
    head, _, split = SPEC.partition("[split]")
    spec = folder / f"bad_{abs(hash(top + tables))}.toml"
    spec.write_text(f"{head}{top}\n[split]{split}{tables}\n")
    code = main(["identify", str(spec), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "\n" not in err, err
    assert not (tmp_path / "out").exists()


@needs_10146
def test_the_10146_spec_with_chosen_variables_reads_as_its_comments_say():
    """vehicles/gcm/identify_10146_auto.toml: the worked case's groups and splits as candidates, every
    valid kind of each (29: an onset only where a group is all crush or all rotation), 2 % gain."""
    from hingebody.identification import load_spec, problem_from_spec
    problem, run, _ = problem_from_spec(load_spec(ROOT / "vehicles" / "gcm" / "identify_10146_auto.toml"))
    assert problem.n == 29 and run["select"].gain == 0.02 and run["select"].budget == 700
    assert "rails.onset" in problem.groups and "bumper.onset" not in problem.groups  # bumper: crush and bending
    assert run["method"] == "global"
