"""The evidence for a colleague: result.json, tables.md, best/ and the plots of an identification."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..files import json_ready
from ..units import G0
from .optimisers.search import BASIN_BAND
from .problem import Problem


def write_report(res, problem: Problem, folder: Path, details: list[dict] | None, *, figures: bool = True) -> None:
    """result.json, tables.md and vehicle/ (the identified car); with ``details`` (initial and optimal
    runs) best/ and the plots."""
    write_result(res, folder)
    write_whole(folder / "tables.md", tables(res, problem))
    write_vehicle(problem, res, folder / "vehicle")
    if not (figures and details):
        return
    initial, optimal = (d.get("result") for d in details)
    if optimal is not None:
        from ..runfolder import write_run
        write_run(optimal, problem.vehicle, folder / "best", pictures=True)
    plot_history(res, folder / "objective_history.png")
    plot_candidates(res, problem, folder / "history.csv", folder / "candidates.png")
    if initial is not None and optimal is not None:
        for a, t in problem.targets.items():
            plot_accelerometer(a, t, initial, optimal, problem, folder / f"model_vs_reference_{a}.png")
    plot_curves(problem, res["x"], folder / "hinge_curves.png")


def write_vehicle(problem: Problem, res, out: Path) -> Path | None:
    """The identified car as a vehicle folder (:func:`hingebody.baked.bake`): the best x in its laws,
    a note of the spec, x and F in ``[vehicle.meta] identified``."""
    from ..baked import bake
    x = problem.vector(res["x"], "x")
    note = {"by": f"hingebody identify ({res['method']})",
            **{k: str(v) for k, v in problem.source.items()},
            "scenario": problem.scenario.name, "x": {k: float(v) for k, v in res["x"].items()}, "F": float(res["fun"])}
    return baked_or_warned(bake, problem.vehicle, problem.run_scales(x), out, note)


def baked_or_warned(bake, *args) -> Path | None:
    """``bake(*args)``; a car that cannot be written (one of its other scenarios refuses the identified
    laws) is a warning naming why, never the loss of the finished identification."""
    import warnings

    from ..errors import InputError, InputWarning
    try:
        return bake(*args)
    except InputError as e:
        warnings.warn(f"the identified car was not written as a vehicle folder: {e}", InputWarning, stacklevel=2)
        return None


def write_whole(path: Path, text: str) -> None:
    """Whole or not at all: written beside, then renamed."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def write_result(res, folder: Path) -> None:
    """``folder/result.json``: the OptimizeResult as plain JSON."""
    write_whole(folder / "result.json", json.dumps(json_ready(dict(res)), indent=2) + "\n")


def save_figure(fig, path: Path) -> Path:
    """Lay out, save and close a figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def table_row(cells) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def tables(res, problem: Problem) -> str:
    """Markdown: errors initial/optimal (Tables 4/6), iterations (Table 3), starts (Table 7), identifiability."""
    g = problem.groups
    lines = [f"# Identification of {problem.vehicle.name} / {problem.scenario.name}", "",
             (f"{res['message']} — success {res['success']}; F {res['fun0']:.5g} → {res['fun']:.5g} "
              f"({100 * (1 - res['fun'] / res['fun0']) if res['fun0'] else 0:.1f} % lower), max violation "
              f"{res['maxcv']:.3g}, {res['nit']} iterations, {res['nfev']} simulations, {res['wall_time']:.1f} s wall; "
              f"forward-difference step {res['fd_step']:g} relative ({res['fd_source']}), noise "
              f"{'not measured' if res['noise'] is None else format(res['noise'], 'g')}."), "",
             "## Errors per accelerometer (seed 001 Eq. 2.1, SI units)", "",
             table_row(["accelerometer", "f_acc initial [m/s²]", "f_acc optimal", "f_vel initial [m/s]",
                        "f_vel optimal",
                   "f_disp initial [m]", "f_disp optimal"]), table_row(["---"] * 7)]
    for a in problem.targets:
        i, o = res["errors"]["initial"][a], res["errors"]["optimal"][a]
        lines.append(table_row([a, f"{i['f_acc [m/s^2]']:.4g}", f"{o['f_acc [m/s^2]']:.4g}", f"{i['f_vel [m/s]']:.4g}",
                           f"{o['f_vel [m/s]']:.4g}", f"{i['f_disp [m]']:.4g}", f"{o['f_disp [m]']:.4g}"]))
    if "selection" in res:
        sel = res["selection"]
        lines += ["", f"## Variables chosen by the measurement ({len(sel['candidates'])} candidates, "
                      f"{sel['simulations']} simulations)", "",
                  table_row(["round", "tried", "predicted F (screen)", "F before", "F after", "kept", "simulations"]),
                  table_row(["---"] * 7)]
        for r in sel["rounds"]:
            if "tried" not in r:
                lines.append(table_row([r.get("round", ""), r.get("why", ""), "", "", "", "", ""]))
                continue
            predicted = r["screen"][r["tried"]]["predicted F"]
            lines.append(table_row([r["round"], r["tried"], f"{predicted:.5g}", f"{r['F before']:.5g}",
                                    f"{r['F after']:.5g}" if "F after" in r else "", r["kept"],
                                    r.get("simulations", "")]))
        lines += ["", f"Kept: {', '.join(sel['kept'])}."]
    lines += ["", f"## Iterations of the best start ({res['start']})", "",
              table_row(["iteration", *g, "f(x)", "max violation", "simulations"]), table_row(["---"] * (len(g) + 4))]
    for r in res["iterations"]:
        lines.append(table_row([r["iteration"], *(f"{r['x'][k]:.5f}" for k in g), f"{r['f']:.5g}",
                           f"{r['max violation']:.2g}", r["simulations"]]))
    lines += ["", "## Starts (seed 001 Table 7)", "",
              table_row(["start", "iterations", "f(x0)", "f(x)", "max violation", "success",
                    *(f"x0:{k} → x:{k}" for k in g)]), table_row(["---"] * (6 + len(g)))]
    for s in res["starts"]:
        lines.append(table_row([s["start"], s["nit"], f"{s['fun0']:.5g}", f"{s['fun']:.5g}", f"{s['maxcv']:.2g}",
                           s["success"], *(f"{s['x0'][k]:.3f} → {s['x'][k]:.4f}" for k in g)]))
    if "global" in res:
        ph = res["global"]
        lines += ["", f"## Global phase ({ph['strategy']})", "",
                  f"{ph['message']}: best F {ph['fun']:.5g} (max violation {ph['maxcv']:.2g}) in "
                  f"{ph['simulations']} simulations, {ph['wall [s]']:.1f} s wall. Polish starts, best first:", "",
                  table_row(["candidate", "F", *g]), table_row(["---"] * (2 + len(g)))]
        for i, c in enumerate(ph["candidates"]):
            lines.append(table_row([f"basin {i + 1}", f"{c['fun']:.5g}", *(f"{c['x'][k]:.4f}" for k in g)]))
    lines += ["", f"## Basins (distinct minima within {100 * BASIN_BAND:.0f} % of the best F)", "",
              table_row(["start", "F", "max violation", *g]), table_row(["---"] * (3 + len(g)))]
    for b in res["basins"]:
        lines.append(table_row([b["start"], f"{b['fun']:.5g}", f"{b['maxcv']:.2g}", *(f"{b['x'][k]:.4f}" for k in g)]))
    if len(res["basins"]) > 1:
        lines += ["", "More than one car fits almost equally well: the reference does not single one out."]
    lines += _rating_lines(res)
    ident = res["identifiability"]
    lines += ["", "## Identifiability at the optimum", ""]
    if "error" in ident:
        lines.append(ident["error"])
    else:
        lines += [table_row(["residuals", "singular values", "condition number", *(f"SE {k}" for k in g)]),
                  table_row(["---"] * (3 + len(g)))]
        for q in ("acceleration", "velocity", "displacement"):
            d = ident[q]
            cond = "∞" if d["condition number"] is None else f"{d['condition number']:.3g}"
            lines.append(table_row([q, ", ".join(f"{s:.3g}" for s in d["singular values"]), cond,
                               *(f"{d['standard error'][k]:.2g}" for k in g)]))
        lines += ["", "Groups the reference cannot determine: "
                  + (", ".join(ident["undeterminable groups"]) or "none")]
    return "\n".join(lines) + "\n"


def _rating_lines(res) -> list[str]:
    """The ISO/TS 18571 table: R initial → identified, the identified components, the attainable fit."""
    if "ratings" not in res:
        return []
    lines = ["", "## ISO/TS 18571 ratings (CFC60 accelerations) and the attainable fit", "",
             table_row(["accelerometer", "R initial", "R identified", "corridor", "phase", "magnitude", "slope",
                        "objective's class", "ceiling R", "share of the CFC60 error above the class",
                        "of the ceiling"]), table_row(["---"] * 11)]
    for a, r in res["ratings"]["identified"].items():
        c = res["attainable"][a]
        lines.append(table_row([a, f"{res['ratings']['initial'][a]['overall R']:.3f}", f"{r['overall R']:.3f}",
                                *(f"{r[k]:.3f}" for k in ("corridor", "phase", "magnitude", "slope")), c["class"],
                                f"{c['ceiling']['overall R']:.3f}", f"{100 * c['share above the class']:.0f} %",
                                f"{100 * c['of the ceiling']:.0f} %"]))
    return lines


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display), imported when a picture is drawn."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_history(res, path: Path) -> Path:
    """Seed 001 Fig. 9: F and the max violation per iteration of the best start."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax2 = ax.twinx()
    rows = res["iterations"]
    it = [r["iteration"] for r in rows]
    ax.plot(it, [r["f"] for r in rows], "o-", color="C0", label=f"F, start {res['start']}")
    ax2.semilogy(it, [max(r["max violation"], 1e-12) for r in rows], "x:", color="0.5",
                 label="max violation (1e-12 = none)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective F (Eq. 3.1)")
    ax2.set_ylabel("max constraint violation (relative)")
    ax.grid(alpha=0.3)
    fig.legend(fontsize=8, loc="upper right")
    return save_figure(fig, path)


def plot_candidates(res, problem: Problem, history: Path, path: Path) -> Path | None:
    """F of every finished simulation against each factor (log F), the polish starts and the basins
    marked, the answer starred: where the minima lie and how many there are."""
    import csv
    with open(history, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"].startswith("ok")]
    if not rows:
        return None
    plt = pyplot()
    f = np.array([float(r["f"]) for r in rows])
    cols = min(3, problem.n)
    nrows = -(-problem.n // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.3 * nrows), squeeze=False, sharey=True)
    starts = res.get("global", {}).get("candidates", [])
    for ax, g in zip(axes.flat, problem.groups):
        ax.semilogy([float(r[f"x:{g}"]) for r in rows], f, ".", ms=3, color="0.6", label="simulations")
        ax.semilogy([c["x"][g] for c in starts], [c["fun"] for c in starts], "o", mfc="none", color="C0",
                    label="polish starts")
        ax.semilogy([b["x"][g] for b in res["basins"]], [b["fun"] for b in res["basins"]], "s", color="C1",
                    label="basins")
        ax.semilogy([res["x"][g]], [max(res["fun"], 1e-12)], "*", ms=12, color="C3", label="identified")
        ax.set_xlabel(f"factor {g}")
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel("F (Eq. 3.1)")
    for ax in list(axes.flat)[problem.n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{problem.vehicle.name}: {len(rows)} simulations ({res['method']})", fontsize=10)
    return save_figure(fig, path)


def plot_accelerometer(a: str, target, initial, optimal, problem: Problem, path: Path) -> Path:
    """Seed 001 Fig. 6/10/12: acceleration, velocity, displacement — reference, initial, optimal
    (accelerations CFC60, and the reference at the objective's class where that is another)."""
    plt = pyplot()
    t = np.asarray(optimal.time)[target.index] * 1e3
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    rows = (("acceleration x CFC60 [g]", target.standard / G0, "acceleration CFC60 [g]"),
            ("velocity x [m/s]", target.vel, "velocity CFC180 [m/s]"),
            ("displacement x [m]", target.disp, "displacement CFC180 [m]"))
    if target.cfc != 60:
        axes[0].plot(t, target.acc / G0, "k--", lw=1.0, label=f"reference {target.reference} CFC{target.cfc} "
                                                               "(the objective's)")
    for ax, (channel, ref, label) in zip(axes, rows):
        ax.plot(t, ref, "k", lw=1.6 if target.cfc == 60 or ax is not axes[0] else 0.8,
                label=f"reference {target.reference}")
        ax.plot(t, np.asarray(initial[f"{a}: {channel}"])[target.index], "C0", lw=1.0, label="initial model")
        ax.plot(t, np.asarray(optimal[f"{a}: {channel}"])[target.index], "C3", lw=1.2, label="identified model")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{problem.vehicle.name}: {a}", fontsize=10)
    axes[-1].set_xlabel("time [ms]")
    return save_figure(fig, path)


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
    plt = pyplot()
    panels = curve_panels(problem)
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.5 * rows), squeeze=False)
    for ax, (g, kind, curves) in zip(axes.flat, panels):
        rot = kind.startswith("bending")
        unit = 1.0 if rot else 1e3
        s, lam, dx = x.get(g, 1.0), x.get(f"{g}.stretch", 1.0), x.get(f"{g}.onset", 0.0)
        for k, c in enumerate(curves):
            ax.plot(c.x * unit, c.f / 1e3, color=f"C{k % 10}", ls="--", lw=1, label=f"{c.name} ×1")
            lead = [0.0, dx] if dx > 0 else []  # the dead space an onset adds
            ax.plot(np.concatenate([lead, c.x * lam + dx]) * unit, np.concatenate([[0.0] * len(lead), c.f * s]) / 1e3,
                    color=f"C{k % 10}", lw=1.6, label=f"{c.name} ×{s:.3f}")
        ax.set_xlabel("rotation [rad]" if rot else "deformation [mm]")
        ax.set_ylabel("moment [kN·m]" if rot else "force [kN]")
        shown = ", ".join(f"{v.kind} {x[v.label]:.4g}" for v in problem.variables if v.group == g)
        ax.set_title(f"group {g} ({kind}): {shown}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    return save_figure(fig, path)
