import numpy as np
import pytest
from PIL import Image

import hingebody as hb
from hingebody import drawings
from hingebody.drawings import _Motion


@pytest.fixture(scope="module")
def frame3d(vehicles_dir):
    vehicle = hb.load_vehicle(vehicles_dir / "frame3d")
    return vehicle, hb.simulate(vehicle)


def _pixels(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"), dtype=int)


def test_poses_carry_hinges_with_both_bodies(frame3d):
    vehicle, result = frame3d
    motion = _Motion(result, vehicle)
    np.testing.assert_allclose(motion.hinge_points(0), [j.location for j in motion.hinges], atol=1e-9)
    idx = {b.name: i for i, b in enumerate(vehicle.bodies)}
    k = len(motion.time) - 1
    for joint, p in zip(motion.hinges, motion.hinge_points(k)):
        if joint.kind in ("revolute", "universal", "torsion"):  # the joint point is shared by both bodies
            c = idx[joint.child]
            q = motion.pos[k, c] + motion.rot[k, c] @ (joint.location - vehicle.bodies[c].cog)
            np.testing.assert_allclose(p, q, atol=1e-6)
    assert np.linalg.norm(motion.hinge_points(k) - motion.hinge_points(0), axis=1).min() > 0.1
    assert motion.energy[:, 0].max() == pytest.approx(0.0) and motion.energy[:, -1].max() > 1.0  # kJ


def test_deformation_sequence_shows_motion(frame3d, tmp_path):
    vehicle, result = frame3d
    still = drawings.deformation_sequence(result, vehicle, [0, 0], tmp_path / "still.png")
    moved = drawings.deformation_sequence(result, vehicle, [0, 90], tmp_path / "moved.png")
    a, b = _pixels(still), _pixels(moved)
    assert a.shape == b.shape and a.shape[1] > 1.5 * a.shape[0] and a.shape[1] >= 600
    differs = np.flatnonzero(np.any(a != b, axis=(0, 2)))  # pixel columns that differ
    assert len(differs) > 0.1 * a.shape[1]
    assert differs.min() > 0.4 * a.shape[1]  # only the second frame column changed
    four = drawings.deformation_sequence(result, vehicle, [0, 30, 60, 90], tmp_path / "four.png")
    assert Image.open(four).width > 1.7 * a.shape[1]


def test_animation_frames(frame3d, tmp_path):
    vehicle, result = frame3d
    gif = Image.open(drawings.animation(result, vehicle, tmp_path / "crash.gif", fps=20))
    assert gif.format == "GIF" and gif.size == (480, 300)
    assert gif.n_frames == len(result.poses["time [s]"][::2]) > 10
    gif.seek(0)
    first = np.asarray(gif.convert("RGB"), dtype=int)
    gif.seek(gif.n_frames - 1)
    assert np.any(np.asarray(gif.convert("RGB"), dtype=int) != first)


def test_model_picture(frame3d, tmp_path):
    vehicle, _ = frame3d
    img = Image.open(drawings.model_picture(vehicle, tmp_path / "model.png"))
    assert img.format == "PNG" and img.width > img.height > 400
    assert len(np.unique(_pixels(img.filename).reshape(-1, 3), axis=0)) > 50  # drawn, not blank


def test_load_paths(frame3d, tmp_path):
    _, result = frame3d
    img = Image.open(drawings.load_paths(result, tmp_path / "loads.png"))
    assert img.format == "PNG" and img.width > 2 * img.height > 600
    red = _pixels(img.filename)
    assert np.count_nonzero((red[..., 0] > 150) & (red[..., 1] < 80)) > 500  # loaded cells in the heat map


def _draw(painters, result, folder):
    folder.mkdir()
    painters.draw(result, folder)
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


FORKED = """
import sys
from pathlib import Path
import hingebody as hb
from hingebody.painters import Painters
vehicle = hb.load_vehicle(sys.argv[1])
with Painters(vehicle, [0.0, 20.0]) as p:
    print(len(p._jobs))
    result = hb.simulate(vehicle)  # the painters load matplotlib meanwhile
    Path(sys.argv[2]).mkdir()
    p.draw(result, Path(sys.argv[2]))
"""


def test_painters_forked_before_the_crash_draw_what_this_process_draws(frame3d, tmp_path, vehicles_dir):
    """Two painters forked before the crash (in a fresh process: this one may run other threads)
    give the same files, byte for byte, as drawing in one process."""
    import os
    import subprocess
    import sys

    from hingebody import painters as painters_
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: the painters are not forked")
    out = subprocess.run([sys.executable, "-c", FORKED, str(vehicles_dir / "frame3d"), str(tmp_path / "forked")],
                         capture_output=True, text=True, check=True).stdout
    assert out.split()[0] == "2"
    theirs = {p.name: p.read_bytes() for p in sorted((tmp_path / "forked").iterdir())}
    vehicle, result = frame3d
    here = painters_.Painters(vehicle, [0.0, 20.0])
    here.close()  # no painters: draw() draws in this process
    ours = _draw(here, result, tmp_path / "here")
    assert set(ours) == {"hinges.png", "pulses.png", "energy.png", "load_paths.png", "sequence.png"}
    assert theirs == ours


DIED = """
import sys
from pathlib import Path
import hingebody as hb
from hingebody.painters import Painters
vehicle = hb.load_vehicle(sys.argv[1])
p = Painters(vehicle)
proc, _ = p._jobs[0]
proc.kill()
proc.join()
Path(sys.argv[2]).mkdir()
p.draw(hb.simulate(vehicle), Path(sys.argv[2]))
"""


def test_a_painter_that_died_has_its_part_drawn_here(tmp_path, vehicles_dir):
    import os
    import subprocess
    import sys
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: the painters are not forked")
    subprocess.run([sys.executable, "-c", DIED, str(vehicles_dir / "frame3d"), str(tmp_path / "run")], check=True)
    written = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"hinges.png", "pulses.png", "energy.png", "load_paths.png"} <= written


def test_unused_painters_end(frame3d):
    from hingebody import painters as painters_
    with painters_.Painters(frame3d[0]) as p:
        procs = [proc for proc, _ in p._jobs]
    assert all(not proc.is_alive() and proc.exitcode == 0 for proc in procs)


def test_a_hinge_sheet_drawn_alone_is_the_sheet_of_the_whole_set(frame3d, tmp_path):
    """The painters draw hinge sheets apart: sheet 2 alone is, byte for byte, sheet 2 of all."""
    from hingebody import charts
    vehicle, result = frame3d
    (tmp_path / "all").mkdir()
    (tmp_path / "one").mkdir()
    per_sheet = -(-len(charts.hinge_panels(result)) // 3)
    every = charts.hinge_paths(result, vehicle, tmp_path / "all" / "hinges.png", per_sheet=per_sheet)
    alone = charts.hinge_paths(result, vehicle, tmp_path / "one" / "hinges.png", per_sheet=per_sheet, sheets=[1])
    assert [p.name for p in every] == ["hinges_1.png", "hinges_2.png", "hinges_3.png"]
    assert [p.name for p in alone] == ["hinges_2.png"]
    assert alone[0].read_bytes() == every[1].read_bytes()


@pytest.fixture(scope="module")
def gcm_run(vehicles_dir):
    vehicle = hb.load_vehicle(vehicles_dir / "gcm")
    return vehicle, hb.simulate(vehicle)


def test_hinge_sheets_draw_the_hinges_that_did_work(gcm_run):
    """A GCM frontal crash: the crush and bending hinges of the front end are drawn; hinges that
    stayed elastic with next to no work are not (their work, the integral of force over
    deformation, computed here from the traces)."""
    from hingebody import charts
    _, result = gcm_run
    drawn = charts.drawn_hinges(result)
    work = {}
    for name, h in result.hinges.items():
        x = h[next(k for k in h if k.startswith("deformation"))]
        f = h[next(k for k in h if k.startswith("force"))]
        work[name] = np.abs(np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(x))).max()  # trapezoidal ∫ f dx
    top = max(work.values())
    assert {"rail_crush_L", "rail_crush_R", "crash_box_L", "bumper_1"} <= set(drawn)
    for name, w in work.items():
        if name in drawn:
            assert w > 0.5e-3 * top, name
        else:
            assert w < 2e-3 * top, name  # (the trapezoid against the engine's work: within a factor 2)
    assert 10 < len(result.hinges) - len(drawn) < len(result.hinges) // 2


def test_a_left_and_right_pair_shares_a_panel(gcm_run):
    """Mirror hinges (tokens L and R swapped) that both did work share a panel; every drawn hinge
    is in exactly one panel, in the result's order."""
    from hingebody import charts
    _, result = gcm_run
    panels = charts.hinge_panels(result)
    assert ("rail_crush_L", "rail_crush_R") in panels and ("engine_mount_L", "engine_mount_R") in panels
    assert ("bumper_1",) in panels and ("dash",) in panels
    flat = [n for p in panels for n in p]
    assert sorted(flat) == sorted(charts.drawn_hinges(result)) and len(flat) == len(set(flat))
    assert all(len(p) == 1 or p[1] == charts._mirror(p[0]) for p in panels)
    assert charts._mirror("a_L_b:L") == "a_R_b:R" and charts._mirror("LR_x") == "LR_x"


def test_pictures_are_shared_out_once_each_and_sheets_counted_as_drawn(gcm_run):
    from hingebody import charts
    from hingebody.painters import SHEET_PANELS, split
    _, result = gcm_run
    parts = split(result, [0.0, 50.0], gif=True)
    jobs = [job for part in parts for job in part]
    sheets = -(-len(charts.hinge_panels(result)) // SHEET_PANELS)
    assert len(parts) == 2 and all(parts) and len(jobs) == len(set(jobs)) == sheets + 5
