import numpy as np
import pytest
from PIL import Image

import hingebody as hb
from hingebody import plot_scenes
from hingebody.plot_scenes import _Motion

from .conftest import VEHICLES, readable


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
    still = plot_scenes.deformation_sequence(result, vehicle, [0, 0], tmp_path / "still.png")
    moved = plot_scenes.deformation_sequence(result, vehicle, [0, 90], tmp_path / "moved.png")
    a, b = _pixels(still), _pixels(moved)
    assert a.shape == b.shape and a.shape[1] > 1.5 * a.shape[0] and a.shape[1] >= 600
    differs = np.flatnonzero(np.any(a != b, axis=(0, 2)))  # pixel columns that differ
    assert len(differs) > 0.1 * a.shape[1]
    assert differs.min() > 0.4 * a.shape[1]  # only the second frame column changed
    three = Image.open(plot_scenes.deformation_sequence(result, vehicle, [0, 45, 90], tmp_path / "three.png"))
    six = Image.open(plot_scenes.deformation_sequence(result, vehicle, [0, 20, 40, 60, 80, 90], tmp_path / "six.png"))
    assert six.width == three.width == a.shape[1] and six.height > 1.6 * three.height  # a grid, not a strip


def test_animation_frames(frame3d, tmp_path):
    vehicle, result = frame3d
    gif = Image.open(plot_scenes.animation(result, vehicle, tmp_path / "crash.gif", fps=20))
    assert gif.format == "GIF" and gif.size == (480, 300)
    assert gif.n_frames == len(result.poses["time [s]"][::2]) > 10
    gif.seek(0)
    first = np.asarray(gif.convert("RGB"), dtype=int)
    gif.seek(gif.n_frames - 1)
    assert np.any(np.asarray(gif.convert("RGB"), dtype=int) != first)


def test_model_picture(frame3d, tmp_path):
    vehicle, _ = frame3d
    img = Image.open(plot_scenes.model_picture(vehicle, tmp_path / "model.png"))
    assert img.format == "PNG" and img.height > img.width > 400
    assert len(np.unique(_pixels(img.filename).reshape(-1, 3), axis=0)) > 50  # drawn, not blank


def test_the_model_pictures_labels_do_not_overlap(gcm_run, drawn, tmp_path):
    """The GCM's nine accelerometers, several close together: no two labels cover each other, and
    each names the accelerometers it points at."""
    vehicle, _ = gcm_run
    plot_scenes.model_picture(vehicle, tmp_path / "model.png")
    fig, png = drawn["model.png"]
    readable(fig, png, "model.png")
    for ax in fig.axes[:2]:  # the side and the top view
        boxes = [t.get_window_extent() for t in ax.texts]
        names = {n for t in ax.texts for n in t.get_text().split("\n")}
        assert names == {a.name for a in vehicle.accelerometers}
        overlaps = [(ax.texts[i].get_text(), ax.texts[j].get_text()) for i in range(len(boxes))
                    for j in range(i + 1, len(boxes)) if boxes[i].overlaps(boxes[j])]
        assert not overlaps, f"{ax.get_title()}: {overlaps}"


def test_load_paths(frame3d, tmp_path):
    _, result = frame3d
    img = Image.open(plot_scenes.load_paths(result, tmp_path / "loads.png"))
    assert img.format == "PNG" and img.height > img.width / 2 > 300
    red = _pixels(img.filename)
    assert np.count_nonzero((red[..., 0] > 150) & (red[..., 1] < 80)) > 500  # loaded cells in the heat map


def test_the_load_cells_sit_at_their_positions_on_the_barrier_in_mm(gcm_run, drawn, tmp_path):
    """The heat map's cell edges are the scenario's grid: columns of cell_size[1] about cell_origin's y,
    rows of cell_size[0] up from its z, in mm."""
    vehicle, result = gcm_run
    plot_scenes.load_paths(result, tmp_path / "loads.png")
    fig, png = drawn["loads.png"]
    readable(fig, png, "load_paths.png")
    sc = vehicle.scenario()
    (rows, cols), (h, w), (y0, z0) = sc.cells, sc.cell_size, sc.cell_origin
    heat = fig.axes[1]
    ys = [float(t.get_text().replace("−", "-")) for t in heat.get_xticklabels()]
    zs = [float(t.get_text().replace("−", "-")) for t in heat.get_yticklabels()]
    np.testing.assert_allclose(ys, 1e3 * (y0 - cols * w / 2 + w * np.arange(cols + 1)), atol=0.5)
    np.testing.assert_allclose(zs, 1e3 * (z0 + h * np.arange(rows + 1)), atol=0.5)
    assert "[mm]" in heat.get_xlabel() and "[mm]" in heat.get_ylabel()


def _draw(painters, result, folder):
    folder.mkdir()
    painters.draw(result, folder)
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


FORKED = """
import sys
from pathlib import Path
import hingebody as hb
from hingebody.plot_run import Painters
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

    from hingebody import plot_run as painters_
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
    assert set(ours) == {"hinges.png", "pulses.png", "energy.png", "barrier_force.png", "load_paths.png",
                         "sequence.png"}
    assert theirs == ours


DIED = """
import sys
from pathlib import Path
import hingebody as hb
from hingebody.plot_run import Painters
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
    assert {"hinges.png", "pulses.png", "energy.png", "barrier_force.png", "load_paths.png"} <= written


BESIDE = """
import os, sys
from pathlib import Path
from hingebody.plot_run import can_fork, draw_beside
out, parent, fail = Path(sys.argv[1]), os.getpid(), sys.argv[2] == "fail"
def job(i):
    def draw():
        if fail and i == 3 and os.getpid() != parent:
            os._exit(3)  # the forked drawer dies in the middle of its part
        (out / str(i)).write_text(str(os.getpid()))
    return draw
draw_beside([job(i) for i in range(6)])
print(parent, can_fork())
"""


@pytest.mark.parametrize("how", ["ok", "fail"])
def test_pictures_drawn_beside_are_shared_with_a_forked_process_and_redrawn_here_when_it_dies(tmp_path, how):
    """Every second picture is drawn in a forked process; when that process dies, its part is drawn here."""
    import os
    import subprocess
    import sys
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: nothing is forked")
    done = subprocess.run([sys.executable, "-c", BESIDE, str(tmp_path), how], check=True, capture_output=True,
                          text=True)
    parent, forked = done.stdout.split()
    assert forked == "True"
    by = {int(p.name): p.read_text() for p in tmp_path.iterdir()}
    assert sorted(by) == list(range(6))
    here = {i for i, pid in by.items() if pid == parent}
    assert here == ({0, 2, 4} if how == "ok" else set(range(6)))


def test_unused_painters_end(frame3d):
    from hingebody import plot_run as painters_
    with painters_.Painters(frame3d[0]) as p:
        procs = [proc for proc, _ in p._jobs]
    assert all(not proc.is_alive() and proc.exitcode == 0 for proc in procs)


def test_a_hinge_sheet_drawn_alone_is_the_sheet_of_the_whole_set(frame3d, tmp_path):
    """The painters draw hinge sheets apart: sheet 2 alone is, byte for byte, sheet 2 of all."""
    from hingebody import plot_traces
    vehicle, result = frame3d
    (tmp_path / "all").mkdir()
    (tmp_path / "one").mkdir()
    per_sheet = -(-len(plot_traces.hinge_panels(result)) // 3)
    every = plot_traces.hinge_paths(result, vehicle, tmp_path / "all" / "hinges.png", per_sheet=per_sheet)
    alone = plot_traces.hinge_paths(result, vehicle, tmp_path / "one" / "hinges.png", per_sheet=per_sheet, sheets=[1])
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
    from hingebody import plot_traces
    _, result = gcm_run
    drawn = plot_traces.drawn_hinges(result)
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
    from hingebody import plot_traces
    _, result = gcm_run
    panels = plot_traces.hinge_panels(result)
    assert ("rail_crush_L", "rail_crush_R") in panels and ("engine_mount_L", "engine_mount_R") in panels
    assert ("bumper_1",) in panels and ("dash",) in panels
    flat = [n for p in panels for n in p]
    assert sorted(flat) == sorted(plot_traces.drawn_hinges(result)) and len(flat) == len(set(flat))
    assert all(len(p) == 1 or p[1] == plot_traces._mirror(p[0]) for p in panels)
    assert plot_traces._mirror("a_L_b:L") == "a_R_b:R" and plot_traces._mirror("LR_x") == "LR_x"


def test_pictures_are_shared_out_once_each_and_sheets_counted_as_drawn(gcm_run):
    from hingebody import plot_traces
    from hingebody.plot_run import SHEET_PANELS, split
    _, result = gcm_run
    parts = split(result, [0.0, 50.0], gif=True)
    jobs = [job for part in parts for job in part]
    sheets = -(-len(plot_traces.hinge_panels(result)) // SHEET_PANELS)
    assert len(parts) == 2 and all(parts) and len(jobs) == len(set(jobs)) == sheets + 6


def test_every_picture_of_a_run_is_readable_on_a_page(gcm_run, drawn, tmp_path):
    """simulate --out's pictures of a GCM crash (six sequence frames): within A4 at 150 dpi, axes
    with units, legend entries that each draw something."""
    from hingebody import plot_run
    vehicle, result = gcm_run
    for part in plot_run.split(result, [0, 20, 40, 60, 80, 100], gif=False):
        for job in part:
            job(result, vehicle, tmp_path, [0, 20, 40, 60, 80, 100], False)
    assert {"pulses.png", "energy.png", "barrier_force.png", "load_paths.png", "sequence.png", "hinges_1.png",
            "hinges_2.png"} <= set(drawn)
    for name, (fig, png) in drawn.items():
        readable(fig, png, name)
    pulses = drawn["pulses.png"][0]
    assert [ax.get_ylabel().split("\n")[1] for ax in pulses.axes[:3]] == ["CFC60 (raw faint)", "CFC180", "CFC180"]


def test_hinge_panels_use_the_tables_units_and_tell_left_right_and_the_curve_apart(gcm_run, drawn, tmp_path):
    """At most 12 panels to an A4 sheet; the rails' crush in mm and the subframe mount's bending in
    deg, as their curve tables give them (read here from the files' headers); a pair's left and
    right paths and the loading curve in three colours, each named in the panel's legend."""
    from hingebody import plot_traces
    vehicle, result = gcm_run
    plot_traces.hinge_paths(result, vehicle, tmp_path / "hinges.png")
    panels = {ax.get_title(): ax for name in drawn for ax in drawn[name][0].axes if ax.get_visible()}
    assert max(sum(ax.get_visible() for ax in fig.axes) for fig, _ in drawn.values()) <= 12
    curves = VEHICLES / "gcm" / "curves"
    assert (curves / "rail_crush.csv").read_text().splitlines()[0].split(",")[0].endswith("[mm]")
    assert (curves / "subframe_mount.csv").read_text().splitlines()[0].split(",")[0].endswith("[deg]")
    rail = panels["rail_crush_L/R (frame)"]
    assert rail.get_xlabel() == "deformation [mm]" and rail.get_ylabel() == "force [kN]"
    mount = next(ax for t, ax in panels.items() if t.startswith("subframe_mount:rz"))
    assert mount.get_xlabel() == "rotation [deg]" and mount.get_ylabel() == "moment [kN·m]"
    colours = {line.get_label(): line.get_color() for line in rail.lines if not line.get_label().startswith("_")}
    assert set(colours) == {"rail_crush_L", "rail_crush_R", "loading curve ×1"}
    assert len(set(colours.values())) == 3
    # the path in mm: the hinge's largest deformation [m] × 1000
    x = result.hinges["rail_crush_L"]["deformation [m]"]
    drawn_x = next(line for line in rail.lines if line.get_label() == "rail_crush_L").get_xdata()
    assert np.max(drawn_x) == pytest.approx(1e3 * np.max(x))


def test_the_force_crush_chart_is_the_barrier_force_over_the_cogs_travel(gcm_run, drawn, tmp_path):
    """The CoG displacement of the run is the double integral of the barrier force over the car's
    mass from the impact speed (momentum: the wall is the only force along x), within 0.1 mm."""
    from hingebody import plot_run
    vehicle, result = gcm_run
    t, force = result.time, result["barrier force [N]"]
    v = result.scenario["speed [m/s]"] - np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1])
                                                                          * np.diff(t))]) / vehicle.mass
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    np.testing.assert_allclose(result["CoG displacement x [m]"], x, atol=1e-4)
    plot_run._barrier_force(result, vehicle, tmp_path, None, False)
    fig, png = drawn["barrier_force.png"]
    readable(fig, png, "barrier_force.png")
    crush = fig.axes[1]
    assert crush.get_xlabel() == "CoG displacement x [mm]"
    assert np.max(crush.lines[0].get_xdata()) == pytest.approx(1e3 * np.max(x), abs=0.2)


def test_model_against_reference_names_the_runs_and_shades_the_iso_corridors(gcm_run, drawn, tmp_path):
    """compare's overlays: the runs in the legend, R and its components in the title as rated, the
    ISO/TS 18571 corridors ±0.05 and ±0.5 of the reference's largest |a| (computed here from the
    reference's CFC60 trace), the difference panel, and every channel on one sheet."""
    from hingebody import plot_overlays
    from hingebody.metrics import compare
    from hingebody.readers import traces_from_result
    vehicle, result = gcm_run
    softer = traces_from_result(hb.CrashModel(vehicle).run({"frame": 0.8}))
    mapping = {"B_pillar_bot: acceleration x": "B_pillar_bot: acceleration x",
               "engine_top: acceleration x": "engine_top: acceleration x"}
    comparison = compare(result, softer, mapping)
    files = plot_overlays.plot_overlays(result, softer, mapping, tmp_path, comparison=comparison,
                                   labels=("gcm nominal", "gcm frame 0.8"))
    assert [f.name for f in files] == ["B_pillar_bot_acceleration_x.png", "engine_top_acceleration_x.png",
                                       "all_channels.png"]
    for name, (fig, png) in drawn.items():
        readable(fig, png, name)
    fig = drawn["B_pillar_bot_acceleration_x.png"][0]
    ax, diff = fig.axes
    r = comparison["B_pillar_bot: acceleration x"]["ISO 18571"]
    assert f"R {r['overall R']:.3f}" in ax.get_title() and f"phase {r['phase']:.2f}" in ax.get_title()
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("gcm nominal") for t in texts) and any(t.startswith("gcm frame 0.8") for t in texts)
    ref = softer["B_pillar_bot: acceleration x CFC60"].values
    peak = np.max(np.abs(ref))
    for band, width in zip(ax.collections, (0.5, 0.05)):  # outer first
        v = band.get_paths()[0].vertices[:, 1]
        assert (v.max() - v.min()) == pytest.approx(np.ptp(ref) + 2 * width * peak, rel=0.02)
    assert diff.get_ylabel().startswith("difference [g]") and len(diff.lines) >= 1
    sheet = drawn["all_channels.png"][0]
    assert sorted(ax.get_title().split(":")[0] for ax in sheet.axes if ax.get_visible()) == ["B_pillar_bot",
                                                                                           "engine_top"]
