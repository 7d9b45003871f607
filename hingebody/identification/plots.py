"""The pictures of an identification: the objective's history with its phases, the simulations
over each factor, model against reference per accelerometer and on one sheet, the curves."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator

from .. import plot_page
from ..plot_overlays import corridors
from ..units import G0
from .problem import Problem


def f_label(problem: Problem | None) -> str:
    """The objective's axis label, with its unit or the word that it has none."""
    kind = getattr(getattr(problem, "objective", None), "kind", "l1-acceleration")
    if kind == "l1-acceleration":
        return "F, Eq. 3.1 [m/s²]\n(10⁻⁴ Σ w|Δa|: a sum, grows with the sample rate)"
    return f"F ({kind}) [–] (no unit)"


def _history_rows(history: Path | None) -> list[dict]:
    if history is None or not Path(history).is_file():
        return []
    with open(history, newline="") as fh:
        return [r for r in csv.DictReader(fh)]


def _shade_stages(ax, stages: list[dict], n_rows: int) -> None:
    """The stages of the run (a global phase, the polishes) shaded over the simulations each ran, one legend
    entry per kind, the long ones named."""
    named = set()
    for k, s in enumerate(stages):
        end = stages[k + 1]["from simulation"] if k + 1 < len(stages) else n_rows
        kind = "SQP polish" if s["stage"].startswith("polish") else f"global phase ({s['stage']})"
        ax.axvspan(s["from simulation"] + 0.5, end + 0.5, color="C2" if kind == "SQP polish" else "C0",
                   alpha=0.12, lw=0, label=None if kind in named else kind)
        named.add(kind)
        ax.axvline(s["from simulation"] + 0.5, color="0.5", lw=0.5)
        if end - s["from simulation"] >= 0.04 * n_rows:
            ax.text(s["from simulation"] + 1, 0.98, s["stage"], transform=ax.get_xaxis_transform(), fontsize=6.5,
                    va="top", rotation=90, color="0.25", clip_on=True)


def _simulations_panel(ax, res, rows: list[dict], problem: Problem | None) -> None:
    """F of every simulation of history.csv against its number, the best so far, the stages shaded."""
    n = np.arange(1, len(rows) + 1)
    f = np.array([float(r["f"]) if r["status"].startswith("ok") and r["f"] else np.nan for r in rows])
    ax.semilogy(n, f, ".", ms=3, color="0.45", label="F of a simulation")
    ax.semilogy(n, np.fmin.accumulate(np.where(np.isfinite(f), f, np.inf)), "-", color="C3", lw=1.2,
                label="best F so far")
    _shade_stages(ax, res.get("global", {}).get("stages", []), len(rows))
    ax.set_xlabel("simulation (in the order run)")
    ax.set_ylabel(f_label(problem), fontsize=8)
    ax.set_title(f"{res.get('method', '')} identification: {len(rows)} simulations", fontsize=10)
    ax.grid(alpha=0.3, which="both")


def _iterations_panel(ax, res, problem: Problem | None) -> list:
    """Seed 001 Fig. 9: F per iteration of the best start and, on a twin axis where there is one, the largest
    constraint violation; the twin axes drawn (none or one)."""
    it = [r["iteration"] for r in res["iterations"]]
    ax.plot(it, [r["f"] for r in res["iterations"]], "o-", color="C0", ms=4,
            label=f"F per iteration, start {res['start']}")
    ax.set_xlabel(f"SQP iteration of the best start ({res['start']})")
    ax.set_ylabel(f_label(problem), fontsize=8)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    f = np.array([r["f"] for r in res["iterations"]], dtype=float)
    if f.size and np.all(f > 0) and f.max() > 30 * f.min():
        ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    violation = np.array([r["max violation"] for r in res["iterations"]], dtype=float)
    twin = []
    if np.any(violation > 0):
        ax2 = ax.twinx()
        ax2.semilogy(np.array(it)[violation > 0], violation[violation > 0], "x:", color="0.4",
                     label="largest constraint violation (only where there is one)")
        ax2.set_ylabel("largest constraint violation\n(relative to its bound)", fontsize=8)
        twin.append(ax2)
    else:
        ax.text(0.99, 0.95, "no constraint violated at any iteration", transform=ax.transAxes, ha="right",
                va="top", fontsize=7, color="0.3")
    return twin


def plot_history(res, path: Path, problem: Problem | None = None, history: Path | None = None) -> Path:
    """F of every simulation against its number, the stages of the run (a global phase, the
    polishes) shaded, with the best so far; below it seed 001 Fig. 9: F and the largest constraint
    violation per iteration of the best start."""
    rows = _history_rows(history)
    fig = plot_page.figure(plot_page.WIDTH, 7.5 if rows else 4.5, layout="constrained")
    axes = fig.subplots(2 if rows else 1, 1, squeeze=False)[:, 0]
    if rows:
        _simulations_panel(axes[0], res, rows, problem)
    twin = _iterations_panel(axes[-1], res, problem)
    pairs = [hl for a in [*axes, *twin] for hl in zip(*a.get_legend_handles_labels())]
    fig.legend(*zip(*pairs), loc="outside lower center", ncol=2, fontsize=7)
    return plot_page.save(fig, path)


def plot_candidates(res, problem: Problem, history: Path, path: Path) -> Path | None:
    """F of every finished simulation against each factor (log F), the polish starts and the basins
    marked (where there are any), the answer starred: where the minima lie and how many there are."""
    rows = [r for r in _history_rows(history) if r["status"].startswith("ok")]
    if not rows:
        return None
    f = np.array([float(r["f"]) for r in rows])
    cols = min(3, problem.n)
    nrows = -(-problem.n // cols)
    fig = plot_page.figure(plot_page.WIDTH, min(2.6 * nrows + 1.2, plot_page.A4[1]), layout="constrained")
    axes = fig.subplots(nrows, cols, squeeze=False, sharey=True)
    starts = res.get("global", {}).get("candidates", [])
    x = res.x_dict
    for ax, g in zip(axes.flat, problem.groups):
        ax.semilogy([float(r[f"x:{g}"]) for r in rows], f, ".", ms=3, color="0.6", label="simulations")
        if starts:
            ax.semilogy([c["x"][g] for c in starts], [c["fun"] for c in starts], "o", mfc="none", color="C0",
                        label="polish starts")
        if len(res["basins"]) > 1:
            ax.semilogy([b["x"][g] for b in res["basins"]], [b["fun"] for b in res["basins"]], "s", color="C1",
                        label="basins (other cars that fit almost as well)")
        ax.semilogy([x[g]], [max(res["fun"], 1e-12)], "*", ms=12, color="C3", label="identified")
        ax.set_xlabel(f"factor {g} [–]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel(f_label(problem), fontsize=7)
    for ax in list(axes.flat)[problem.n:]:
        ax.set_visible(False)
    fig.suptitle(f"{problem.vehicle.name}: {len(rows)} simulations ({res['method']})", fontsize=10)
    plot_page.legend_outside(fig, axes.flat[0], ncol=4)
    return plot_page.save(fig, path)


def _rating(scores: dict | None, a: str, which: str) -> dict | None:
    return ((scores or {}).get(which) or {}).get(a)


def _labels(problem: Problem) -> tuple[str, str, str]:
    ref = Path(str(problem.source.get("reference path") or problem.source.get("reference") or "")).name or "traces"
    return f"reference {ref}", "initial model (x₀)", "identified model"


def plot_accelerometer(a: str, target, initial, optimal, problem: Problem, path: Path,
                       ratings: dict | None = None) -> Path:
    """Seed 001 Fig. 6/10/12: acceleration (CFC60, in the ISO/TS 18571 corridors of the reference,
    and at the objective's class where that is another), velocity and displacement (CFC180) —
    reference, initial and identified — with the identified minus the reference below each;
    ``ratings`` (``res["ratings"]``): R initial and identified in the title."""
    t = np.asarray(optimal.time)[target.index] * 1e3
    ref_name, init_name, opt_name = _labels(problem)
    fig = plot_page.figure(plot_page.WIDTH, 10.5, layout="constrained")
    axes = fig.subplots(6, 1, sharex=True, height_ratios=[3, 1, 3, 1, 3, 1])
    quantities = (("acceleration x CFC60 [g]", target.standard / G0, "acceleration [g]\nCFC60", "g"),
                  ("velocity x [m/s]", target.vel, "velocity [m/s]\nCFC180", "m/s"),
                  ("displacement x [m]", target.disp * 1e3, "displacement [mm]\nCFC180", "mm"))
    for k, (channel, ref, label, unit) in enumerate(quantities):
        ax, diff = axes[2 * k], axes[2 * k + 1]
        f = 1e3 if unit == "mm" else 1.0
        model0 = np.asarray(initial[f"{a}: {channel}"])[target.index] * f
        model = np.asarray(optimal[f"{a}: {channel}"])[target.index] * f
        if k == 0:
            corridors(ax, t, ref)
            if target.cfc != 60:
                ax.plot(t, target.acc / G0, "k--", lw=0.8, label=f"{ref_name} at CFC{target.cfc} (the objective's)")
        ax.plot(t, ref, "k", lw=1.4, label=f"{ref_name}: {target.reference}")
        ax.plot(t, model0, "C0", lw=0.9, label=init_name)
        ax.plot(t, model, "C3", lw=1.2, label=opt_name)
        ax.set_ylabel(label, fontsize=8)
        diff.plot(t, model - ref, "C3", lw=0.9)
        diff.axhline(0.0, color="k", lw=0.6)
        diff.set_ylabel(f"identified −\nreference [{unit}]", fontsize=7)
        for x in (ax, diff):
            x.grid(alpha=0.3)
            x.tick_params(labelsize=7)
    axes[-1].set_xlabel("time [ms]")
    r0, r1 = _rating(ratings, a, "initial"), _rating(ratings, a, "identified")
    title = f"{problem.vehicle.name}: {a} against {ref_name}"
    if r1:
        title += (f"\nISO/TS 18571 R {r0['overall R']:.3f} → {r1['overall R']:.3f} (identified: corridor "
                  f"{r1['corridor']:.2f}, phase {r1['phase']:.2f}, magnitude {r1['magnitude']:.2f}, "
                  f"slope {r1['slope']:.2f})" if r0 else f"\nISO/TS 18571 R {r1['overall R']:.3f}")
    axes[0].set_title(title, fontsize=9)
    plot_page.legend_outside(fig, axes[0], ncol=2)
    return plot_page.save(fig, path)


def accelerometer_sheet(problem: Problem, initial, optimal, path: Path, ratings: dict | None = None) -> Path:
    """Every target's CFC60 acceleration on one A4 sheet: reference (in its ISO corridors), initial
    and identified, each panel with its R."""
    targets = list(problem.targets.items())
    cols = 1 if len(targets) == 1 else 2
    rows = math.ceil(len(targets) / cols)
    fig = plot_page.figure(plot_page.WIDTH, min(2.4 * rows + 1.3, plot_page.A4[1]), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    ref_name, init_name, opt_name = _labels(problem)
    for ax, (a, target) in zip(axes.flat, targets):
        t = np.asarray(optimal.time)[target.index] * 1e3
        ref = target.standard / G0
        corridors(ax, t, ref)
        ax.plot(t, ref, "k", lw=1.2, label=ref_name)
        ax.plot(t, np.asarray(initial[f"{a}: acceleration x CFC60 [g]"])[target.index], "C0", lw=0.8, label=init_name)
        ax.plot(t, np.asarray(optimal[f"{a}: acceleration x CFC60 [g]"])[target.index], "C3", lw=1.0, label=opt_name)
        r0, r1 = _rating(ratings, a, "initial"), _rating(ratings, a, "identified")
        ax.set_title(f"{a} ({target.reference})" + (f"   R {r0['overall R']:.3f} → {r1['overall R']:.3f}"
                                                     if r0 and r1 else ""), fontsize=8)
        ax.set_xlabel("time [ms]", fontsize=7)
        ax.set_ylabel("acceleration x [g]\nCFC60", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(targets):]:
        ax.set_visible(False)
    fig.suptitle(f"{problem.vehicle.name} against {ref_name}: every accelerometer", fontsize=10)
    plot_page.legend_outside(fig, axes.flat[0], ncol=3)
    return plot_page.save(fig, path)


NEAR_RIGID = 20.0  # a curve whose peak exceeds this many times that of every other curve of its kind in the group


def curve_panels(problem: Problem) -> list[tuple[str, str, list]]:
    """(group, kind, curves) per panel of :func:`plot_curves`: per design group its crush curves
    (force against deformation), its bending and torsion curves (moment against rotation), and
    its near-rigid curves (peak above ``NEAR_RIGID`` times every other of their kind) apart."""
    rotational = ("revolute", "torsion", "universal")
    found: dict[tuple[str, str], dict] = {}
    for j in problem.vehicle.joints:
        for law in j.laws:
            found.setdefault((j.group, "bending" if j.kind in rotational else "crush"), {})[law.curve.name] = law.curve
    for c in problem.vehicle.contacts:
        found.setdefault((c.group, "crush"), {})[c.law.curve.name] = c.law.curve
    panels = []
    for g in dict.fromkeys(v.group for v in problem.variables):
        for kind in ("crush", "bending"):
            curves = list(found.get((g, kind), {}).values())
            if not curves:
                continue
            peaks = np.array([np.max(np.abs(c.f)) for c in curves])
            rigid = np.array([len(curves) > 1 and p > NEAR_RIGID * np.max(np.delete(peaks, i))
                              for i, p in enumerate(peaks)])
            panels.append((g, kind, [c for c, r in zip(curves, rigid) if not r]))
            if rigid.any():
                panels.append((g, f"{kind}, near-rigid", [c for c, r in zip(curves, rigid) if r]))
    return panels


def plot_curves(problem: Problem, x: dict[str, float], path: Path) -> Path:
    """Seed 001 Fig. 7: each design group's loading curves before and after scaling (and, where
    they are variables, stretched and moved by the onset), one axis per kind of curve with its
    own unit (crush: kN over mm; bending: kN·m over rad), near-rigid curves on an axis of their own."""
    panels = curve_panels(problem)
    cols = min(2, len(panels))
    rows = -(-len(panels) // cols)
    fig = plot_page.figure(plot_page.WIDTH, min(3.0 * rows + 0.6, plot_page.A4[1]), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, (g, kind, curves) in zip(axes.flat, panels):
        rot = kind.startswith("bending")
        unit = 1.0 if rot else 1e3
        s, lam, dx = x.get(g, 1.0), x.get(f"{g}.stretch", 1.0), x.get(f"{g}.onset", 0.0)
        for k, c in enumerate(curves):
            ax.plot(c.x * unit, c.f / 1e3, color=f"C{k % 10}", ls="--", lw=1, label=f"{c.name} ×1")
            lead = [0.0, dx] if dx > 0 else []  # the dead space an onset adds
            ax.plot(np.concatenate([lead, c.x * lam + dx]) * unit, np.concatenate([[0.0] * len(lead), c.f * s]) / 1e3,
                    color=f"C{k % 10}", lw=1.6, label=f"{c.name} ×{s:.3f}")
        ax.set_xlabel("rotation [rad]" if rot else "deformation [mm]", fontsize=8)
        ax.set_ylabel("moment [kN·m]" if rot else "force [kN]", fontsize=8)
        shown = ", ".join(f"{v.kind} {x[v.label]:.4g}" for v in problem.variables if v.group == g)
        ax.set_title(f"group {g} ({kind}): {shown}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(f"{problem.vehicle.name}: loading curves before (dashed) and after the identification (solid)",
                 fontsize=10)
    return plot_page.save(fig, path)
