"""Pictures of the model and its motion: deformation sheets, animations, load paths.

Bodies are drawn as filled convex hulls of their projected meshes, posed at a
recorded time as ``p(t) + R(t) @ (v0 - cog0)``; hinges ride on their parent body.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.patches import Polygon
from scipy.spatial import ConvexHull, QhullError

from .barriers import barrier_of, place
from . import plot_page
from .result import CrashResult
from .vehicle import Vehicle

VIEWS = (("side view", 2, "z [m]"), ("top view", 1, "y [m]"))  # (title, vertical axis, label); x across
KIND_STYLE = {"revolute": ("o", "tab:blue"), "universal": ("s", "tab:orange"), "torsion": ("D", "tab:green"),
              "prismatic": (">", "tab:red"), "rigid": ("X", "0.2"), "spring": ("*", "tab:purple")}
BODY_FACE, BODY_EDGE = (0.78, 0.78, 0.78, 0.45), "0.25"  # see-through fills
ENERGY_CMAP = "plasma_r"
MARGIN = 0.1  # [m] around the drawn motion


def _hull(points: np.ndarray) -> np.ndarray:
    """Outline of 2-D points (their convex hull; a degenerate hull is joggled)."""
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        return points[ConvexHull(points, qhull_options="QJ").vertices]


def _parts(vehicle: Vehicle) -> list[tuple[int, np.ndarray]]:
    """(body index, global convex-hull vertices at t = 0) of every connected piece of every body mesh."""
    cube = 0.025 * np.array(list(itertools.product((-1, 1), repeat=3)))  # a body without a mesh
    out: list[tuple[int, np.ndarray]] = []
    for i, b in enumerate(vehicle.bodies):
        pieces = b.mesh.split(only_watertight=False) if b.mesh is not None else []
        out += [(i, np.asarray(p.convex_hull.vertices)) for p in pieces] if b.mesh is not None else [(i, b.cog + cube)]
    return out


def _limits(points: np.ndarray, wall_x: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Axis limits around ``points`` and the wall."""
    lo, hi = points.min(axis=0) - MARGIN, points.max(axis=0) + MARGIN
    if wall_x is not None:
        hi[0] = max(hi[0], wall_x + 2 * MARGIN)
    return lo, hi


def _depth_order(parts: list[np.ndarray], axis: int) -> np.ndarray:
    """Drawing order, far to near: the side view looks towards +y, the top view down -z."""
    return np.argsort([-v[:, 1].mean() if axis == 2 else v[:, 2].mean() for v in parts])


def _wall(ax, wall_x: float, hi_x: float) -> None:
    ax.axvspan(wall_x, hi_x + 1.0, color="0.45", hatch="///", alpha=0.35, lw=0, zorder=1)
    ax.axvline(wall_x, color="k", lw=3.5, zorder=3.5, label="rigid wall")


class _Motion:
    """Body hull vertices, hinge locations and hinge energies at every recorded pose."""

    def __init__(self, result: CrashResult, vehicle: Vehicle):
        idx = {b.name: i for i, b in enumerate(vehicle.bodies)}
        self.parts = [(i, v - vehicle.bodies[i].cog) for i, v in _parts(vehicle)]
        self.hinges = [j for j in vehicle.joints if j.laws]
        self.parent = [idx[j.parent] for j in self.hinges]
        self.hinge_local = np.array([j.location - vehicle.bodies[i].cog for j, i in zip(self.hinges, self.parent)])
        self.time = result.poses["time [s]"]
        self.pos, self.rot = result.poses["position [m]"], result.poses["rotation"]
        self.energy = np.array([np.interp(self.time, result.time,
                                          sum(result.hinges[n]["work [J]"] for n in j.hinge_names))
                                for j in self.hinges]).reshape(len(self.hinges), len(self.time)) / 1e3  # [kJ]
        self.wall_x = float(result.summary["wall x [m]"])
        self.barrier = result.barrier
        pts = np.vstack([v for k in range(len(self.time)) for v in self.bodies(k)])
        fixed = self.barrier["type"] == "rigid_wall" and "outline" not in self.barrier
        self.lo, self.hi = _limits(pts, self.wall_x if fixed else None)
        for view, axis in (("side", 2), ("top", 1)):  # a fixed barrier's outline in sight
            for poly in self.barrier.get("outline", {}).get(view, []):
                p = np.asarray(poly)
                self.hi[0] = max(self.hi[0], min(p[:, 0].max(), self.wall_x + 0.4))
                self.lo[axis], self.hi[axis] = min(self.lo[axis], p[:, 1].min()), max(self.hi[axis], p[:, 1].max())

    def bodies(self, k: int) -> list[np.ndarray]:
        """Hull vertices of every body part at pose ``k``."""
        return [self.pos[k, i] + v @ self.rot[k, i].T for i, v in self.parts]

    def hinge_points(self, k: int) -> np.ndarray:
        if not self.hinges:
            return np.zeros((0, 3))
        p, r = self.pos[k, self.parent], self.rot[k, self.parent]
        return p + np.einsum("hij,hj->hi", r, self.hinge_local)

    def nearest(self, t_ms: float) -> int:
        return int(np.argmin(np.abs(self.time - t_ms / 1e3)))


class _View:
    """One projection of the vehicle on one axes: body hulls and hinge markers, updatable per pose."""

    def __init__(self, ax, motion: _Motion, axis: int, norm: Normalize):
        self.motion, self.axis = motion, axis
        first = motion.bodies(0)
        patches = {i: ax.add_patch(Polygon(np.zeros((3, 2)), closed=True, fc=BODY_FACE, ec=BODY_EDGE, lw=0.7,
                                           zorder=2 + z / len(first)))
                   for z, i in enumerate(_depth_order(first, axis))}
        self.patches = [patches[i] for i in range(len(first))]
        n = len(motion.hinges)
        self.markers = ax.scatter(np.zeros(n), np.zeros(n), c=np.zeros(n), s=18, cmap=ENERGY_CMAP, norm=norm,
                                  edgecolors="k", linewidths=0.4, zorder=4)
        outline = motion.barrier.get("outline")
        if outline is not None:
            for poly in outline["side" if axis == 2 else "top"]:
                ax.add_patch(Polygon(np.asarray(poly), closed=True, fc="0.55", ec="k", lw=1.2, hatch="///",
                                     alpha=0.6, zorder=1))
        elif motion.barrier["type"] == "rigid_wall":
            _wall(ax, motion.wall_x, motion.hi[0])
        ax.set_xlim(motion.lo[0], motion.hi[0])
        ax.set_ylim(motion.lo[axis], motion.hi[axis])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.25, lw=0.5)

    def show(self, k: int) -> None:
        cols = [0, self.axis]
        for patch, verts in zip(self.patches, self.motion.bodies(k)):
            patch.set_xy(_hull(verts[:, cols]))
        energy = self.motion.energy[:, k]
        order = np.argsort(energy)  # most loaded hinge on top where L and R overlap
        self.markers.set_offsets(self.motion.hinge_points(k)[order][:, cols])
        self.markers.set_array(energy[order])


def _energy_norm(motion: _Motion) -> Normalize:
    return Normalize(0.0, max(float(motion.energy.max(initial=0.0)), 1e-3))


def _energy_bar(fig, axes, norm: Normalize, cax=None) -> None:
    sm = ScalarMappable(norm=norm, cmap=ENERGY_CMAP)
    kw = {"cax": cax} if cax is not None else {"ax": axes, "shrink": 0.9, "pad": 0.01, "aspect": 25}
    fig.colorbar(sm, label="energy absorbed per hinge [kJ]", **kw)


def _heights(motion: _Motion) -> list[float]:
    return [motion.hi[a] - motion.lo[a] for _, a, _ in VIEWS]


SEQUENCE_COLS = 3  # frames across a page


def deformation_sequence(result: CrashResult, vehicle: Vehicle, frames_ms: list[float], path: Path) -> Path:
    """Side and top views at the recorded poses nearest ``frames_ms``, in a grid of up to
    :data:`SEQUENCE_COLS` frames across an A4 page, hinges coloured by the energy they have absorbed."""
    motion = _Motion(result, vehicle)
    norm = _energy_norm(motion)
    width = motion.hi[0] - motion.lo[0]
    cols = min(SEQUENCE_COLS, len(frames_ms))
    grid_rows = -(-len(frames_ms) // cols)
    left, right, bottom, top, gap = 0.75, 0.85, 0.45, 0.55, 0.45  # [in]; fixed margins: no layout pass
    col_in = (plot_page.WIDTH - left - right) / cols
    frame_in = col_in * sum(_heights(motion)) / width + 0.3  # [in] a frame's side and top view
    size = (plot_page.WIDTH, min(grid_rows * (frame_in + gap) + bottom + top, plot_page.A4[1]))
    fig = plot_page.figure(*size)
    outer = fig.add_gridspec(grid_rows, cols, left=left / size[0], right=1 - right / size[0], bottom=bottom / size[1],
                             top=1 - top / size[1], wspace=0.06, hspace=gap / frame_in)
    axes = []
    for n, t_ms in enumerate(frames_ms):
        k = motion.nearest(t_ms)
        g, c = divmod(n, cols)
        cell = outer[g, c].subgridspec(2, 1, height_ratios=_heights(motion), hspace=0.12)
        for r, (title, axis, label) in enumerate(VIEWS):
            ax = fig.add_subplot(cell[r])
            axes.append(ax)
            _View(ax, motion, axis, norm).show(k)
            ax.tick_params(labelsize=6)
            if c == 0:
                ax.set_ylabel(f"{title}\n{label}", fontsize=7)
            else:
                ax.tick_params(labelleft=False)
            if r == len(VIEWS) - 1:
                ax.set_xlabel("x [m]", fontsize=7, labelpad=1)
            else:
                ax.tick_params(labelbottom=False)
                ax.set_title(f"t = {motion.time[k] * 1e3:.0f} ms", fontsize=9, y=1.0, pad=3)
    x0 = 1 - (right - 0.2) / size[0]
    _energy_bar(fig, axes, norm, cax=fig.add_axes((x0, bottom / size[1], 0.14 / size[0], 1 - (bottom + top) / size[1])))
    fig.suptitle(f"{result.vehicle} — {result.scenario['name']}, {result.scenario['speed [m/s]'] * 3.6:.1f} km/h, "
                 f"{result.barrier['description']}: deformation sequence", fontsize=10, y=1 - 0.08 / size[1],
                 va="top")
    return plot_page.save(fig, path)


def animation(result: CrashResult, vehicle: Vehicle, path: Path, fps: int = 20, every: int = 2) -> Path:
    """Animated GIF of the side and top views over every ``every``-th recorded pose."""
    motion = _Motion(result, vehicle)
    norm = _energy_norm(motion)
    fig = plot_page.figure(8, 5, layout="constrained")
    axes = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": _heights(motion)})
    views = [_View(ax, motion, axis, norm) for ax, (_, axis, _) in zip(axes, VIEWS)]
    for ax, (title, _, label) in zip(axes, VIEWS):
        ax.set_ylabel(f"{title}\n{label}", fontsize=9)
        ax.tick_params(labelsize=8)
    axes[-1].set_xlabel("x [m]", fontsize=9)
    _energy_bar(fig, axes, norm)
    title = axes[0].set_title("", fontsize=10)
    from matplotlib.animation import PillowWriter
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, path, dpi=60):
        for n, k in enumerate(range(0, len(motion.time), every)):
            title.set_text(f"{result.vehicle} — {result.scenario['name']}: t = {motion.time[k] * 1e3:.0f} ms")
            for view in views:
                view.show(k)
            writer.grab_frame()
            if n == 0:  # lay out once, then keep the axes still
                fig.set_layout_engine("none")
    return Path(path)


OFFSETS = [(dx, dy) for r in (5, 12, 22, 34) for dx, dy in ((r, r), (r, -r), (-r, r), (-r, -r), (0, r + 4),
                                                                 (0, -r - 4))]  # [pt] tried in turn


def _labels(ax, points: np.ndarray, names: list[str]) -> None:
    """Label points, one label per coincident group with the names joined; each label at the first of
    :data:`OFFSETS` where it overlaps no label placed before it (else where it overlaps least)."""
    groups: dict[tuple, list[str]] = {}
    for p, n in zip(np.round(points, 3), names):
        groups.setdefault(tuple(p), []).append(n)
    ax.apply_aspect()  # the view where it will be drawn (equal aspect moves it)
    renderer = ax.figure.canvas.get_renderer()
    placed: list = []
    for p, ns in groups.items():
        best = None
        for dx, dy in OFFSETS:
            ann = ax.annotate("\n".join(ns), p, xytext=(dx, dy), textcoords="offset points", fontsize=6.5,
                              ha="left" if dx > 0 else "right" if dx < 0 else "center",
                              va="bottom" if dy > 0 else "top", zorder=7, arrowprops={"arrowstyle": "-", "lw": 0.5,
                                                                                        "color": "0.3"},
                              bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85})
            box = ann.get_window_extent(renderer).expanded(1.05, 1.1)
            outside = not (ax.bbox.contains(*box.p0) and ax.bbox.contains(*box.p1))
            hits = sum(box.overlaps(b) for b in placed) + outside
            if best is not None and hits >= best[0]:
                ann.remove()
                continue
            if best is not None:
                best[1].remove()
            best = (hits, ann, box)
            if hits == 0:
                break
        assert best is not None
        placed.append(best[2])


def model_picture(vehicle: Vehicle, path: Path) -> Path:
    """The undeformed model: side, top and 3-D views, hinges by kind, accelerometers and wall contacts."""
    parts = [v for _, v in _parts(vehicle)]
    sc = vehicle.scenario()
    wall_x = place(barrier_of(sc), vehicle, sc.gap).front if vehicle.contacts else None
    lo, hi = _limits(np.vstack(parts), wall_x)
    kinds = [k for k in KIND_STYLE if any(j.kind == k for j in vehicle.joints)]
    hinges = {k: np.array([j.location for j in vehicle.joints if j.kind == k]) for k in kinds}
    span = hi - lo
    plot_w = plot_page.WIDTH - 0.9  # [in] the views' width
    heights = [plot_w * span[2] / span[0], plot_w * span[1] / span[0], 3.2]  # side, top, 3-D [in]
    size = (plot_page.WIDTH, min(sum(heights) + 2.4, plot_page.A4[1]))
    fig = plot_page.figure(*size)
    grid = fig.add_gridspec(3, 1, height_ratios=heights, left=0.7 / size[0], right=1 - 0.2 / size[0],
                            bottom=1.05 / size[1], top=1 - 0.45 / size[1], hspace=0.45 * 3 / sum(heights) * 2)
    axes = [fig.add_subplot(grid[0]), fig.add_subplot(grid[1])]
    for ax, view in zip(axes, VIEWS):
        _plane_view(ax, view, vehicle, parts, hinges, wall_x, lo, hi)
    for ax, (_, axis, _) in zip(axes, VIEWS):  # labelled once the views are in place
        if vehicle.accelerometers:
            pts = np.array([a.point for a in vehicle.accelerometers])
            _labels(ax, pts[:, [0, axis]], [a.name for a in vehicle.accelerometers])
    _view_3d(fig.add_subplot(grid[2], projection="3d"), vehicle, hinges, lo, hi)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=min(len(names), 4), fontsize=7.5)
    fig.suptitle(f"{vehicle.name}: {len(vehicle.bodies)} bodies, {len(vehicle.joints)} joints, "
                 f"{len(vehicle.contacts)} wall contacts, {vehicle.mass:.0f} kg", fontsize=10, y=1 - 0.1 / size[1],
                 va="top")
    return plot_page.save(fig, path)


def _plane_view(ax, view: tuple[str, int, str], vehicle: Vehicle, parts: list[np.ndarray],
                hinges: dict[str, np.ndarray], wall_x: float | None, lo: np.ndarray, hi: np.ndarray) -> None:
    """The side or top ``view`` (title, the axis drawn against x, its label): bodies, hinges, contacts,
    the wall and the accelerometers."""
    title, axis, label = view
    cols = [0, axis]
    for z, i in enumerate(_depth_order(parts, axis)):
        ax.add_patch(Polygon(_hull(parts[i][:, cols]), closed=True, fc=BODY_FACE, ec=BODY_EDGE, lw=0.7,
                             zorder=2 + z / len(parts)))
    for kind, pts in hinges.items():
        marker, color = KIND_STYLE[kind]
        ax.scatter(pts[:, 0], pts[:, axis], marker=marker, c=color, s=30, edgecolors="k", linewidths=0.5,
                   zorder=4, label=f"{kind} joint")
    if vehicle.contacts:
        pts = np.array([c.point for c in vehicle.contacts])
        ax.scatter(pts[:, 0], pts[:, axis], c="tab:cyan", s=12, edgecolors="k", linewidths=0.5, zorder=5,
                   label="wall contact")
    if wall_x is not None:
        _wall(ax, wall_x, hi[0])
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[axis], hi[axis]), aspect="equal", ylabel=label, xlabel="x [m]")
    ax.set_title(title, fontsize=9, pad=3)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.25, lw=0.5)
    if vehicle.accelerometers:
        pts = np.array([a.point for a in vehicle.accelerometers])
        ax.scatter(pts[:, 0], pts[:, axis], marker="^", c="gold", s=26, edgecolors="k", linewidths=0.6,
                   zorder=6, label="accelerometer")


def _view_3d(ax3, vehicle: Vehicle, hinges: dict[str, np.ndarray], lo: np.ndarray, hi: np.ndarray) -> None:
    """The 3-D view: the bodies' meshes and the hinges."""
    for b in vehicle.bodies:
        if b.mesh is not None:
            ax3.plot_trisurf(*b.mesh.vertices.T, triangles=b.mesh.faces, color=BODY_FACE, edgecolor="none",
                             alpha=0.55, shade=True)
    for kind, pts in hinges.items():
        marker, color = KIND_STYLE[kind]
        ax3.scatter(*pts.T, marker=marker, c=color, s=22, edgecolors="k", linewidths=0.4, depthshade=False)
    ax3.set_box_aspect(hi - lo, zoom=1.7)
    ax3.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax3.view_init(elev=22, azim=-125)
    ax3.tick_params(labelsize=5, pad=0)
    ax3.set_title("3-D view (x, y, z in m)", fontsize=9)


def load_paths(result: CrashResult, path: Path) -> Path:
    """Wall impulse share per load path (bars) and wall impulse per load cell at the cells' y and z
    across the barrier face (heat map) [kN·s]."""
    shares = result.summary["wall impulse share per load path [%]"]
    total = result.summary["barrier impulse [N*s]"] / 1e3
    impulse = result.cell_impulse / 1e3
    edges = result.summary.get("load cell edges [mm]") or {"y": np.arange(impulse.shape[1] + 1),
                                                           "z": np.arange(impulse.shape[0] + 1)}
    y, z = np.asarray(edges["y"]), np.asarray(edges["z"])
    fig = plot_page.figure(plot_page.WIDTH, 2.2 + 0.3 * len(shares) + 8.0 * (z[-1] - z[0]) / (y[-1] - y[0]),
                      layout="constrained")
    ax, ax2 = fig.subplots(2, 1, height_ratios=[0.3 * max(len(shares), 2), 6.5 * (z[-1] - z[0]) / (y[-1] - y[0])])
    names = sorted(shares, key=shares.get)
    values = [shares[n] for n in names]
    bars = ax.barh(names, values, color="tab:blue")
    ax.bar_label(bars, [f"{v:.1f} %  ({v * total / 100:.2f} kN·s)" for v in values], fontsize=7, padding=3)
    ax.set_xlim(0, max(max(values, default=0) * 1.5, 1.0))
    ax.set_xlabel("share of the wall impulse [%]")
    ax.set_ylabel("load path (contact group)")
    ax.tick_params(labelsize=7)
    ax.set_title("wall impulse per load path", fontsize=9)
    ax.grid(axis="x", alpha=0.3)
    im = ax2.pcolormesh(y, z, impulse, cmap="Reds", vmin=0, edgecolors="0.7", linewidth=0.4)
    top = max(float(impulse.max()), 1e-9)
    for (r, c), v in np.ndenumerate(impulse):
        ax2.text((y[c] + y[c + 1]) / 2, (z[r] + z[r + 1]) / 2, f"{v:.2f}", ha="center", va="center", fontsize=6.5,
                 color="white" if v > 0.6 * top else "k" if v > 0 else "0.65")
    ax2.set_aspect("equal")
    ax2.set_xticks(y, [f"{v:.0f}" for v in y], fontsize=6.5, rotation=90 if len(y) > 8 else 0)
    ax2.set_yticks(z, [f"{v:.0f}" for v in z], fontsize=6.5)
    ax2.set_xlabel("y across the barrier face [mm] (cell edges)")
    ax2.set_ylabel("z [mm] (cell edges)")
    outside = np.trapezoid(result["barrier force outside cells [N]"], result.time) / 1e3
    where = {"odb": " on the wall behind the honeycomb", "moving_barrier": " on the trolley's face",
             "vehicle": " between the two cars' fronts", "pole": " along the car's front (the pole's load)"}.get(
        result.barrier["type"], "")
    ax2.set_title(f"impulse per load cell{where} [kN·s]: total {total:.2f} kN·s, {outside:.2f} kN·s outside the "
                  "cells", fontsize=9)
    fig.colorbar(im, ax=ax2, label="impulse [kN·s]", shrink=0.8)
    fig.suptitle(f"{result.vehicle} — {result.scenario['name']}, {result.scenario['speed [m/s]'] * 3.6:.1f} km/h, "
                 f"{result.barrier['description']}: load paths", fontsize=10)
    return plot_page.save(fig, path)
