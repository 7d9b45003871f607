"""Pictures of a crash: pulses per accelerometer, energies, the barrier force, hinge paths over
their curves; each an A4-wide page (:mod:`hingebody.plot_page`)."""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.ticker import FixedLocator, MaxNLocator

from . import plot_page
from .laws import HingeLaw, Variation, varied
from .result import CRUSH, CrashResult
from .units import unit_factor
from .vehicle import Vehicle


def pulses(result: CrashResult, path: Path) -> Path:
    """Acceleration (raw and CFC60), velocity and displacement (CFC180) of every accelerometer."""
    names = [k.split(":")[0] for k in result.channels if k.endswith("velocity x [m/s]")]
    fig = plot_page.figure(8.0, 10.0, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t = result.time * 1e3
    for i, name in enumerate(names):
        c = f"C{i % 10}"
        axes[0].plot(t, result.acceleration(name, cfc=None), color=c, alpha=0.25, lw=0.6)
        axes[0].plot(t, result.acceleration(name), color=c, label=name)
        axes[1].plot(t, result[f"{name}: velocity x [m/s]"], color=c)
        axes[2].plot(t, result[f"{name}: displacement x [m]"] * 1e3, color=c)
    axes[0].set_ylabel("acceleration x [g]\nCFC60 (raw faint)")
    axes[1].set_ylabel("velocity x [m/s]\nCFC180")
    axes[2].set_ylabel("displacement x [mm]\nCFC180")
    axes[2].set_xlabel("time [ms]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{result.vehicle} — {result.scenario['name']}, "
                      f"{result.scenario['speed [m/s]'] * 3.6:.1f} km/h", fontsize=10)
    plot_page.legend_outside(fig, axes[0], ncol=3)
    return plot_page.save(fig, path)


def energies(result: CrashResult, path: Path) -> Path:
    """Kinetic energy, absorbed energy per group and the balance error over time."""
    t = result.time * 1e3
    fig = plot_page.figure(8.0, 7.5, layout="constrained")
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    ax.plot(t, result["energy kinetic [J]"] / 1e3, "k", lw=2, label="kinetic")
    groups = [k for k in result.channels if k.startswith("energy group ")]
    friction = result.channels.get("energy friction [J]")
    stack = [result[k] / 1e3 for k in groups] + ([friction / 1e3] if friction is not None else [])
    if stack:
        ax.stackplot(t, np.array(stack), labels=[f"group {k[13:-4]}" for k in groups]
                     + (["friction (barrier)"] if friction is not None else []), alpha=0.7)
    absorbed = result["energy hinges [J]"] + result["energy contacts [J]"] + (friction if friction is not None else 0.0)
    ax.plot(t, (result["energy kinetic [J]"] + absorbed - result["energy gravity [J]"]) / 1e3, "k--", lw=1,
            label="kinetic + absorbed")
    if "energy barrier [J]" in result.channels:  # the honeycomb's share of the contact groups' work
        ax.plot(t, result["energy barrier [J]"] / 1e3, color="tab:brown", lw=2, ls=":",
                label="barrier (honeycomb; in the contact groups)")
    ax.set_ylabel("energy [kJ]")
    ax.grid(alpha=0.3)
    e0 = result["energy kinetic [J]"][0]
    ax2.plot(t, 100 * result["energy balance error [J]"] / e0, "r")
    ax2.set_ylabel("balance error\n[% of E_kin,0]")
    ax2.set_xlabel("time [ms]")
    ax2.grid(alpha=0.3)
    ax.set_title(f"{result.vehicle} — {result.scenario['name']}: energy", fontsize=10)
    plot_page.legend_outside(fig, ax, ncol=3)
    return plot_page.save(fig, path)


RUN_COLOURS = ("C3", "k", "C0", "C2", "C4")  # the model first, the reference second


def barrier_force(runs: dict[str, dict], path: Path, title: str = "") -> Path:
    """The barrier force against time and against the CoG's displacement (force–crush) of each run
    (label: its traces by name, :func:`hingebody.readers.traces_from_result` for a result); a run
    without a CoG displacement has its force–time curve only. Raw faint, CFC60 drawn."""
    from .signals import cfc_filter
    fig = plot_page.figure(8.0, 7.5, layout="constrained")
    ax, ax2 = fig.subplots(2, 1)
    for i, (label, traces) in enumerate(runs.items()):
        force = traces["barrier force"].to_si()
        t, f = force.time, force.values
        smooth = cfc_filter(f, float(np.median(np.diff(t))), 60) if len(t) > 10 else f
        c = RUN_COLOURS[i % len(RUN_COLOURS)]
        ax.plot(t * 1e3, f / 1e3, color=c, alpha=0.25, lw=0.6)
        ax.plot(t * 1e3, smooth / 1e3, color=c, lw=1.4, label=label)
        if CRUSH in traces:
            d = traces[CRUSH].to_si()
            ax2.plot(np.interp(t, d.time, d.values) * 1e3, smooth / 1e3, color=c, lw=1.4, label=label)
    ax.set(xlabel="time [ms]", ylabel="barrier force [kN]\nCFC60 (raw faint)")
    ax2.set(xlabel="CoG displacement x [mm]", ylabel="barrier force [kN]\nCFC60")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    if not ax2.lines:
        ax2.text(0.5, 0.5, "no CoG displacement in these traces", ha="center", va="center", transform=ax2.transAxes)
    ax.set_title(title or "barrier force", fontsize=10)
    plot_page.legend_outside(fig, ax, ncol=2)
    return plot_page.save(fig, path)


IDLE_SHARE = 1e-3  # a hinge whose work stays below this share of the busiest hinge's is listed, not drawn


def drawn_hinges(result: CrashResult) -> list[str]:
    """The hinge DOFs the sheets draw, in the result's order: those that did work, at least
    :data:`IDLE_SHARE` of the busiest one's (all of them if none did)."""
    work = {n: float(np.max(np.abs(h["work [J]"]))) for n, h in result.hinges.items()}
    top = max(work.values(), default=0.0)
    return [n for n, w in work.items() if w >= IDLE_SHARE * top] if top > 0 else list(work)


def _mirror(name: str) -> str:
    """``name`` with its left and right swapped: the tokens (between ``_`` and ``:``) L and R."""
    return "".join({"L": "R", "R": "L"}.get(t, t) for t in re.split(r"([_:])", name))


def _pair_name(panel: tuple[str, ...]) -> str:
    """A panel's name: its hinge's, or a pair's with ``L/R`` where the two differ (``rail_L/R:ry``)."""
    if len(panel) == 1:
        return panel[0]
    a, b = (re.split(r"([_:])", n) for n in panel)
    return "".join(x if x == y else f"{x}/{y}" for x, y in zip(a, b))


def hinge_panels(result: CrashResult) -> list[tuple[str, ...]]:
    """The panels of the hinge sheets: each drawn hinge (:func:`drawn_hinges`), a left one with its
    right mirror (``rail_L`` and ``rail_R``, ``kink_L:rz`` and ``kink_R:rz``) in one panel."""
    names = drawn_hinges(result)
    drawn, paired = set(names), set[str]()
    panels: list[tuple[str, ...]] = []
    for n in names:
        if n in paired:
            continue
        m = _mirror(n)
        pair = m != n and m in drawn and m not in paired
        paired.update((n, m) if pair else (n,))
        panels.append((n, m) if pair else (n,))
    return panels


_SHEET_STYLE: dict[Any, Any] = {"xtick.labelsize": 7, "ytick.labelsize": 7, "axes.titlesize": 8, "axes.labelsize": 7,
                "legend.fontsize": 6.5, "axes.grid": True, "grid.alpha": 0.3}  # set once, not per axes
SHEET_COLS, SHEET_ROWS = 3, 4  # panels across and down an A4 page
PANEL_IN = 2.45  # [in] a panel's height with its labels
LEFT, RIGHT = "tab:blue", "tab:orange"  # a pair's left and right hinge; the loading curve is black


def hinge_paths(result: CrashResult, vehicle: Vehicle, path: Path, per_sheet: int = SHEET_COLS * SHEET_ROWS,
                sheets: list[int] | None = None) -> list[Path]:
    """Force–deformation path of every hinge DOF that did work over its (scaled) loading curves, a
    left and right pair in one panel (:func:`hinge_panels`; the others are named at the foot of the
    last sheet), ``per_sheet`` panels to a sheet: ``path`` itself, or ``NAME_1.png``, ``NAME_2.png``,
    … where one sheet is not enough. ``sheets`` draws only those (0-based). Deformations are in
    their curve table's unit (mm, deg), forces in kN and moments in kN·m."""
    with rc_context(_SHEET_STYLE):
        return _hinge_sheets(result, vehicle, path, per_sheet, sheets)


def _hinge_sheets(result: CrashResult, vehicle: Vehicle, path: Path, per_sheet: int,
                  only: list[int] | None) -> list[Path]:
    laws = {j.name: j.laws for j in vehicle.joints} | {c.name: (c.law,) for c in vehicle.contacts}
    panels = hinge_panels(result)
    drawn = {n for p in panels for n in p}
    idle = [n for n in result.hinges if n not in drawn]
    sheets = []
    for s in range(0, len(panels), per_sheet):
        if only is not None and s // per_sheet not in only:
            continue
        chunk = panels[s: s + per_sheet]
        cols = min(SHEET_COLS, len(chunk))
        rows = math.ceil(len(chunk) / cols)
        last = s + per_sheet >= len(panels)
        note = textwrap.wrap(f"Not drawn, their work below {IDLE_SHARE:.1%} of the busiest hinge's ({len(idle)}, "
                             f"in hinges.csv): " + ", ".join(idle), width=150) if idle and last else []
        foot = 0.1 + 0.12 * len(note)  # [in] the note
        height = PANEL_IN * rows + foot + 0.55
        fig = plot_page.figure(plot_page.WIDTH, height)
        fig.subplots_adjust(left=0.6 / plot_page.WIDTH, right=1 - 0.1 / plot_page.WIDTH, bottom=(foot + 0.45) / height,
                            top=1 - 0.5 / height, wspace=0.42, hspace=0.5)
        axes = fig.subplots(rows, cols, squeeze=False)
        for ax, panel in zip(axes.flat, chunk):
            _hinge_panel(ax, result, vehicle, laws, panel)
        for ax in list(axes.flat)[len(chunk):]:
            ax.set_visible(False)
        n = -(-len(panels) // per_sheet)
        fig.suptitle(f"{result.vehicle} — {result.scenario['name']}: hinge paths over their loading curves"
                     + (f" (sheet {s // per_sheet + 1} of {n})" if n > 1 else ""), fontsize=10)
        if note:
            fig.text(0.01, 0.06 / height, "\n".join(note), fontsize=6.5, va="bottom")
        sheets.append(plot_page.save(fig, path.with_name(f"{path.stem}_{s // per_sheet + 1}{path.suffix}")
                                if len(panels) > per_sheet else path))
    return sheets


def _hinge_panel(ax, result: CrashResult, vehicle: Vehicle, laws: dict, panel: tuple[str, ...]) -> None:
    """One panel: the paths of its hinges (a pair: left and right in two colours) over their ``laws``'
    curves (by joint or contact name, black dashed)."""
    drawn: list[tuple] = []  # the curves drawn, not drawn twice
    for i, name in enumerate(panel):
        h = result.hinges[name]
        dkey = next(k for k in h if k.startswith("deformation"))
        fkey = next(k for k in h if k.startswith("force"))
        law, group, scale = _hinge_law(result, vehicle, laws, name)
        rotational = dkey.endswith("[rad]")
        unit = law.curve.unit or ("deg" if rotational else "mm")
        per = unit_factor(unit, "angle" if rotational else "length")  # SI per shown unit
        x = h[dkey]
        _loading_curve(ax, law, scale, x, per, drawn)
        ax.plot(x / per, h[fkey] / 1e3, lw=1.3 if i == 0 else 1.0, color=LEFT if i == 0 else RIGHT, label=name)
    ax.set_xlabel(f"{'rotation' if rotational else 'deformation'} [{unit}]", labelpad=1)
    ax.set_ylabel("moment [kN·m]" if rotational else "force [kN]", labelpad=1)
    ax.set_title(f"{_pair_name(panel)} ({group})", y=1.0, pad=3)  # fixed: no layout
    ax.legend(loc="best", handlelength=1.6, borderpad=0.3, labelspacing=0.2, framealpha=0.8)
    for axis, bins in ((ax.xaxis, 4), (ax.yaxis, 4)):
        lo, hi = axis.get_view_interval()
        ticks = MaxNLocator(bins).tick_values(lo, hi)
        axis.set_major_locator(FixedLocator(ticks[(ticks >= lo) & (ticks <= hi)]))  # none drawn unseen


def _hinge_law(result: CrashResult, vehicle: Vehicle, laws: dict, name: str) -> tuple[HingeLaw, str, float]:
    """The law of the hinge DOF ``name`` as the run varied it, its group and the group's force scale."""
    base, _, dof = name.partition(":")
    group = _group_of(vehicle, base)
    law = varied(laws[base][1 if dof == "rz" else 0], Variation(**result.variations.get(group, {})))
    return law, group, result.scales.get(group, 1.0)


def _loading_curve(ax, law: HingeLaw, scale: float, x: np.ndarray, per: float, drawn: list[tuple]) -> None:
    """The scaled loading curve of ``law`` over the deformations ``x`` (``per`` SI per shown unit), unless ``drawn``."""
    lo, hi = min(x.min(), 0.0), max(x.max(), 1e-9)
    xs = np.linspace(lo, hi + 0.1 * (hi - lo), 200)
    env = scale * law.curve(np.maximum(xs - law.clearance - law.onset, 0.0))
    neg = scale * law.negative_curve(np.maximum(np.abs(xs) - law.clearance, 0.0)) \
        if law.negative_curve is not None else None
    if not any(np.array_equal(xs, a) and np.array_equal(env, b) for a, b, _ in drawn):
        curve = np.where(xs >= 0, env, -neg if neg is not None else np.nan)
        ax.plot(xs / per, curve / 1e3, color="k", lw=0.9, ls="--",
                label=f"loading curve ×{scale:.3g}" if not drawn else None)
        drawn.append((xs, env, neg))


def _group_of(vehicle: Vehicle, name: str) -> str:
    for j in vehicle.joints:
        if j.name == name:
            return j.group
    return next(c.group for c in vehicle.contacts if c.name == name)
