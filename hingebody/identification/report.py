"""The evidence for a colleague: result.json, tables.md, best/ and the plots of an identification."""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial
from pathlib import Path

from ..files import json_ready
from .optimisers.global_method import BASIN_BAND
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
        from ..run_writer import write_run
        write_run(optimal, problem.vehicle, folder / "best", pictures=True)
    from ..plot_run import draw_beside
    from .plots import accelerometer_sheet, plot_accelerometer, plot_candidates, plot_curves, plot_history
    history = folder / "history.csv"
    jobs: list[Callable[[], object]] = [partial(plot_history, res, folder / "objective_history.png", problem, history),
                                        partial(plot_candidates, res, problem, history, folder / "candidates.png")]
    if initial is not None and optimal is not None:
        jobs += [partial(plot_accelerometer, a, t, initial, optimal, problem, folder / f"model_vs_reference_{a}.png",
                         res.get("ratings")) for a, t in problem.targets.items()]
        jobs += [partial(accelerometer_sheet, problem, initial, optimal, folder / "model_vs_reference.png",
                         res.get("ratings")),
                 partial(barrier_force_of, problem, {"identified model": optimal, "initial model (x₀)": initial},
                         folder / "barrier_force.png")]
    jobs.append(partial(plot_curves, problem, res.x_dict, folder / "hinge_curves.png"))
    draw_beside(jobs)  # on two cores, in about half the time


def barrier_force_of(problem: Problem, runs: dict, path: Path) -> Path | None:
    """The barrier force of ``runs`` (identified, initial: CrashResults) against the reference's,
    where the reference has a ``barrier force`` channel (another model's run)."""
    if not problem.barrier:
        return None
    from ..plot_traces import barrier_force
    from ..result import BARRIER_CHANNELS
    from ..readers import traces_from_result
    ref = problem.source.get("reference path") or problem.source.get("reference")
    label = f"reference {Path(str(ref)).name}" if ref else "reference"
    drawn = {k: traces_from_result(r, list(BARRIER_CHANNELS)) for k, r in runs.items()}
    first, *others = drawn  # the identified model, the reference, the others: in the charts' colour order
    return barrier_force({first: drawn[first], label: problem.barrier, **{k: drawn[k] for k in others}}, path,
                         title=f"{problem.vehicle.name}: barrier force against {label}")


def write_vehicle(problem: Problem, res, out: Path) -> Path | None:
    """The identified car as a vehicle folder (:func:`hingebody.baked.bake`): the best x in its laws,
    a note of the spec, x and F in ``[vehicle.meta] identified``."""
    from ..baked import bake
    x = problem.vector(res.x_dict, "x")
    note = {"by": f"hingebody identify ({res['method']})",
            **{k: str(v) for k, v in problem.source.items()},
            "scenario": problem.scenario.name, "x": res.x_dict, "F": float(res["fun"])}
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
    """``folder/result.json``: the result (:class:`.named.NamedResult`) as plain JSON."""
    write_whole(folder / "result.json", json.dumps(json_ready(res.to_json()), indent=2) + "\n")


def table_row(cells) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _parameter_table(params) -> list[str]:
    """The design variables: start, identified value, bounds, standard error (units: factor; onset m or rad)."""
    lines = ["## Parameters (factors; an onset in m or rad)", "",
             table_row(["name", "kind", "start", "identified", "min", "max", "standard error (acceleration)"]),
             table_row(["---"] * 7)]
    for n, p in params.items():
        se = "" if p.stderr is None else f"{p.stderr:.3g}"
        lines.append(table_row([n, p.kind, f"{p.init_value:.5g}", f"{p.value:.5g}", f"{p.min:g}", f"{p.max:g}", se]))
    return lines


def _summary(res) -> str:
    """The run in one paragraph: message, F from start to end, violation, effort, FD step and noise."""
    return (f"{res['message']} — success {res['success']}; F {res['fun0']:.5g} → {res['fun']:.5g} "
            f"({100 * (1 - res['fun'] / res['fun0']) if res['fun0'] else 0:.1f} % lower), max violation "
            f"{res['maxcv']:.3g}, {res['nit']} iterations, {res['nfev']} simulations, {res['wall_time']:.1f} s wall; "
            f"forward-difference step {res['fd_step']:g} relative ({res['fd_source']}), noise "
            f"{'not measured' if res['noise'] is None else format(res['noise'], 'g')}.")


def _error_lines(res, problem: Problem) -> list[str]:
    """Seed 001 Eq. 2.1's errors per accelerometer, initial and optimal (Tables 4/6)."""
    lines = ["## Errors per accelerometer (seed 001 Eq. 2.1, SI units)", "",
             _sums_note(problem), "",
             table_row(["accelerometer", "f_acc initial [m/s²]", "f_acc optimal", "f_vel initial [m/s]",
                        "f_vel optimal", "f_disp initial [m]", "f_disp optimal"]), table_row(["---"] * 7)]
    for a in problem.targets:
        i, o = res["errors"]["initial"][a], res["errors"]["optimal"][a]
        lines.append(table_row([a, f"{i['f_acc [m/s^2]']:.4g}", f"{o['f_acc [m/s^2]']:.4g}", f"{i['f_vel [m/s]']:.4g}",
                                f"{o['f_vel [m/s]']:.4g}", f"{i['f_disp [m]']:.4g}", f"{o['f_disp [m]']:.4g}"]))
    return lines


def _selection_lines(res) -> list[str]:
    """The rounds of the variables' forward selection, where the measurement chose them."""
    if "selection" not in res:
        return []
    sel = res["selection"]
    lines = ["", f"## Variables chosen by the measurement ({len(sel['candidates'])} candidates, "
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
    return lines + ["", f"Kept: {', '.join(sel['kept'])}."]


def _iteration_lines(res, g: list[str]) -> list[str]:
    """The iterations of the best start (seed 001 Table 3)."""
    lines = ["", f"## Iterations of the best start ({res['start']})", "",
             table_row(["iteration", *g, "f(x)", "max violation", "simulations"]), table_row(["---"] * (len(g) + 4))]
    for r in res["iterations"]:
        lines.append(table_row([r["iteration"], *(f"{r['x'][k]:.5f}" for k in g), f"{r['f']:.5g}",
                                f"{r['max violation']:.2g}", r["simulations"]]))
    return lines


def _start_lines(res, g: list[str]) -> list[str]:
    """Every start, from where to where (seed 001 Table 7)."""
    lines = ["", "## Starts (seed 001 Table 7)", "",
             table_row(["start", "iterations", "f(x0)", "f(x)", "max violation", "success",
                        *(f"x0:{k} → x:{k}" for k in g)]), table_row(["---"] * (6 + len(g)))]
    for s in res["starts"]:
        lines.append(table_row([s["start"], s["nit"], f"{s['fun0']:.5g}", f"{s['fun']:.5g}", f"{s['maxcv']:.2g}",
                                s["success"], *(f"{s['x0'][k]:.3f} → {s['x'][k]:.4f}" for k in g)]))
    return lines


def _global_lines(res, g: list[str]) -> list[str]:
    """The global phase, where there was one: its outcome and the polish starts, best first."""
    if "global" not in res:
        return []
    ph = res["global"]
    lines = ["", f"## Global phase ({ph['strategy']})", "",
             f"{ph['message']}: best F {ph['fun']:.5g} (max violation {ph['maxcv']:.2g}) in "
             f"{ph['simulations']} simulations, {ph['wall [s]']:.1f} s wall. Polish starts, best first:", "",
             table_row(["candidate", "F", *g]), table_row(["---"] * (2 + len(g)))]
    for i, c in enumerate(ph["candidates"]):
        lines.append(table_row([f"basin {i + 1}", f"{c['fun']:.5g}", *(f"{c['x'][k]:.4f}" for k in g)]))
    return lines


def _basin_lines(res, g: list[str]) -> list[str]:
    """The distinct minima within the basin band of the best F, and a warning where there are several."""
    lines = ["", f"## Basins (distinct minima within {100 * BASIN_BAND:.0f} % of the best F)", "",
             table_row(["start", "F", "max violation", *g]), table_row(["---"] * (3 + len(g)))]
    for b in res["basins"]:
        lines.append(table_row([b["start"], f"{b['fun']:.5g}", f"{b['maxcv']:.2g}", *(f"{b['x'][k]:.4f}" for k in g)]))
    if len(res["basins"]) > 1:
        lines += ["", "More than one car fits almost equally well: the reference does not single one out."]
    return lines


def _identifiability_lines(res, g: list[str]) -> list[str]:
    """Singular values, condition numbers and standard errors at the optimum, and the groups left undetermined."""
    ident = res["identifiability"]
    lines = ["", "## Identifiability at the optimum", ""]
    if "error" in ident:
        return lines + [ident["error"]]
    lines += [table_row(["residuals", "singular values", "condition number", *(f"SE {k}" for k in g)]),
              table_row(["---"] * (3 + len(g)))]
    for q in ("acceleration", "velocity", "displacement"):
        d = ident[q]
        cond = "∞" if d["condition number"] is None else f"{d['condition number']:.3g}"
        lines.append(table_row([q, ", ".join(f"{s:.3g}" for s in d["singular values"]), cond,
                                *(f"{d['standard error'][k]:.2g}" for k in g)]))
    return lines + ["", "Groups the reference cannot determine: "
                    + (", ".join(ident["undeterminable groups"]) or "none")]


def tables(res, problem: Problem) -> str:
    """Markdown: errors initial/optimal (Tables 4/6), iterations (Table 3), starts (Table 7), identifiability."""
    g = problem.groups
    lines = [f"# Identification of {problem.vehicle.name} / {problem.scenario.name}", "", _summary(res), "",
             *_parameter_table(res["params"]), "", *_error_lines(res, problem), *_selection_lines(res),
             *_iteration_lines(res, g), *_start_lines(res, g), *_global_lines(res, g), *_basin_lines(res, g),
             *_rating_lines(res), *_identifiability_lines(res, g)]
    return "\n".join(lines) + "\n"


def _sums_note(problem: Problem) -> str:
    """What the Eq. 2.1 errors and F are: sums over the samples, so they depend on the sample rate."""
    n = max((len(t.index) for t in problem.targets.values()), default=0)
    rate = problem.scenario.sample_rate
    return (f"f_acc, f_vel and f_disp are sums Σ|reference − model| over the common samples (up to {n}, at "
            f"{rate:g} Hz), and F (Eq. 3.1: 10⁻⁴ times the weighted sum of the f_acc, in m/s²) with them: they "
            "grow with the sample rate, so compare them only between runs at one rate.")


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
