"""A calibration's evidence: validation.csv, r2.json, the scatter plot (seed 000 Fig. 15), tables.md."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from ..identification.arrays import split
from .variants import Calibration
from ..identification.objective_normalised import INTRUSION, PEAK, ZERO_VELOCITY
from ..identification.objective_l1 import objective
from ..files import json_ready
from .. import plot_page
from ..identification.plots import accelerometer_sheet, plot_accelerometer, plot_curves
from ..identification.report import table_row, write_result, write_whole

LABELS = ("uncalibrated", "single", "multi")
TARGET_KINDS = (PEAK, ZERO_VELOCITY, INTRUSION)
BOOTSTRAP = 2000  # resamples of the variants for the R² intervals


def _target_keys(problem) -> list[str]:
    return [k for k in problem.criterion.reference if k.startswith(TARGET_KINDS)]


def predictions(cal: Calibration, problems: dict, measures: dict[str, dict]) -> list[dict]:
    """Per variant, calibration (uncalibrated, single, multi) and target value: reference and predicted."""
    rows = []
    for v in cal.variants:
        p = problems[v.name]
        for label in LABELS:
            m = split(measures[label], v.name)
            for k in _target_keys(p):
                ref, pred = p.criterion.reference[k], m[k]
                rows.append({"variant": v.name, "set": v.set, "calibration": label, "target": k, "reference": ref,
                             "predicted": pred, "error [%]": 100 * (pred - ref) / ref if ref else float("nan")})
    return rows


def r_squared(reference, predicted) -> float:
    """Coefficient of determination of the predictions: 1 − Σ(y − ŷ)² / Σ(y − ȳ)²."""
    y, f = np.asarray(reference, dtype=float), np.asarray(predicted, dtype=float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum((y - f) ** 2)) / ss_tot if ss_tot > 0 else float("nan")


def _r2_rows(y: np.ndarray, f: np.ndarray) -> np.ndarray:
    """R² of each row of resampled (reference, prediction) arrays; NaN where the references are all equal."""
    ss_tot = np.sum((y - y.mean(axis=1, keepdims=True)) ** 2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ss_tot > 0, 1.0 - np.sum((y - f) ** 2, axis=1) / ss_tot, np.nan)


def _target_arrays(rows: list[dict], target: str, which: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The references and each calibration's predictions of ``target`` over the variants of set ``which``."""
    sel = [r for r in rows if r["target"] == target and r["set"] == which]
    variants = list(dict.fromkeys(r["variant"] for r in sel))
    by = {(r["variant"], r["calibration"]): r for r in sel}
    ref = np.array([by[v, LABELS[0]]["reference"] for v in variants], dtype=float)
    pred = {lab: np.array([by[v, lab]["predicted"] for v in variants], dtype=float) for lab in LABELS}
    return ref, pred


def _scores(y: np.ndarray, f: np.ndarray, boot: np.ndarray | None) -> dict:
    """R², r² (correlation), n, R²'s bootstrap interval and the RMS error of predictions ``f`` of ``y``."""
    corr = float(np.corrcoef(y, f)[0, 1] ** 2) if y.size > 2 and np.std(f) > 0 else float("nan")
    return {"R2": r_squared(y, f) if y.size > 1 else float("nan"), "r2 (correlation)": corr,
            "n": int(y.size), "R2 95 % interval": _interval(boot),
            "RMS error": float(np.sqrt(np.mean((y - f) ** 2))) if y.size else None}


def _multi_minus_single(scores: dict, boot: dict[str, np.ndarray]) -> dict:
    """The paired difference of R² (multi − single), its interval and the share of draws where multi rates higher."""
    diff = boot["multi"] - boot["single"] if boot else None
    return {"R2 difference": scores["multi"]["R2"] - scores["single"]["R2"],
            "95 % interval": _interval(diff),
            "share of draws multi > single": float(np.mean(diff[np.isfinite(diff)] > 0)) if diff is not None
            and np.isfinite(diff).any() else float("nan")}


def r2_table(rows: list[dict], which: str = "validation", resamples: int = BOOTSTRAP) -> dict:
    """R² (and the squared correlation r², the 'relative prediction') per target and calibration,
    with a 95 % bootstrap interval over the variants (resampled with replacement, the same draws
    for every calibration, seeded); per target also ``"multi - single"``: the paired difference of
    R², its interval and the share of draws in which the multi-model calibration rates higher."""
    out: dict[str, dict] = {}
    for target in dict.fromkeys(r["target"] for r in rows):
        ref, pred = _target_arrays(rows, target, which)
        ok = np.isfinite(ref) & np.all([np.isfinite(p) for p in pred.values()], axis=0)
        draws = np.random.default_rng(0).integers(0, max(int(ok.sum()), 1), (resamples, int(ok.sum())))
        y = ref[ok]
        boot = {lab: _r2_rows(y[draws], pred[lab][ok][draws]) for lab in LABELS} if y.size > 1 else {}
        out[target] = {lab: _scores(y, pred[lab][ok], boot.get(lab)) for lab in LABELS}
        out[target]["multi - single"] = _multi_minus_single(out[target], boot)
    return out


def _interval(samples: np.ndarray | None) -> list[float]:
    """The 2.5 and 97.5 percentiles of the finite samples (NaN, NaN if none)."""
    if samples is None or not np.isfinite(samples).any():
        return [float("nan"), float("nan")]
    lo, hi = np.percentile(samples[np.isfinite(samples)], [2.5, 97.5])
    return [float(lo), float(hi)]


def variant_errors(cal: Calibration, problems: dict, measures: dict[str, dict]) -> dict:
    """Per variant and calibration: the objective v (Eq. 28 for one model), Φ (Eq. 26), Ψ (Eq. 29), ψₖ."""
    out: dict[str, dict] = {}
    for v in cal.variants:
        p, out[v.name] = problems[v.name], {"set": v.set}
        for label in LABELS:
            m = split(measures[label], v.name)
            c = p.criterion
            out[v.name][label] = {"objective": objective(p, m), "Phi": c.phi(m), "Psi": c.psi(m),
                                  "psi": c.psi_terms(m)}
    return out


def write_substitute(cal: Calibration, nominal, x: dict, fun: float, by: str, out: Path) -> Path | None:
    """The substitute with the calibrated factors in its laws (:func:`hingebody.baked.bake`), at its own
    mass and without any variant's design factors."""
    from ..baked import bake
    from ..identification.report import baked_or_warned
    from ..identification.variables import variations
    note = {"by": f"hingebody calibrate ({by})", **{k: str(v) for k, v in cal.source.items()},
            "x": {k: float(v) for k, v in x.items()}, "F": float(fun)}
    return baked_or_warned(bake, cal.substitute, variations(nominal.variables, [x[v.label] for v in nominal.variables],
                                                            {}), out, note)


def write_calibration(res, cal: Calibration, problems: dict, folder: Path, details, *, figures: bool = True) -> None:
    """result.json, r2.json, validation.csv, tables.md, the calibrated substitutes as vehicle folders
    (``vehicle/`` multi-model, ``vehicle_single/``); with figures the scatter plot, the objective
    history, the hinge curves and, for the single-model variant, best/ and model-vs-reference plots."""
    write_result(res, folder)
    for sub, x, fun, by in (("vehicle", res.x_dict, res["fun"], "multi-model"),
                            ("vehicle_single", res["single"]["x"], res["single"]["fun"], "single-model")):
        write_substitute(cal, problems[cal.single], x, fun, by, folder / sub)
    write_whole(folder / "r2.json", json.dumps(json_ready({"validation": res["r2"], "calibration":
                                                  r2_table(res["predictions"], "calibration")}), indent=2) + "\n")
    buf = io.StringIO()
    w = csv.DictWriter(buf, ["variant", "set", "calibration", "target", "reference", "predicted", "error [%]"],
                       lineterminator="\n")
    w.writeheader()
    w.writerows({k: (repr(float(v)) if isinstance(v, float) else v) for k, v in r.items()} for r in res["predictions"])
    write_whole(folder / "validation.csv", buf.getvalue())
    write_whole(folder / "tables.md", tables(res, cal))
    if not figures:
        return
    from ..plot_run import draw_beside
    nominal = problems[cal.single]
    jobs: list[Callable[[], object]] = [partial(plot_scatter, res, folder / "predicted_vs_reference.png"),
                                        partial(plot_generations, res, folder / "objective_history.png"),
                                        partial(plot_curves, nominal, res.x_dict, folder / "hinge_curves.png")]
    if details:
        initial, optimal = (d.get("result") for d in details)
        if optimal is not None:
            from ..run_writer import write_run
            write_run(optimal, nominal.vehicle, folder / "best", pictures=True)
        if initial is not None and optimal is not None:
            jobs += [partial(plot_accelerometer, a, t, initial, optimal, nominal,
                             folder / f"model_vs_reference_{a}.png") for a, t in nominal.targets.items()]
            jobs.append(partial(accelerometer_sheet, nominal, initial, optimal, folder / "model_vs_reference.png"))
    draw_beside(jobs)


def tables(res, cal: Calibration) -> str:
    """The calibration's ``tables.md`` (Markdown): the multi- and single-model factors, the validation set's
    R² with bootstrap intervals, each variant's objective (Φ, Ψ) and predicted against reference target values.

    Parameters
    ----------
    res : NamedResult
        What :func:`hingebody.calibrate` returns (``single``, ``r2``, ``errors``, ``predictions``, ...).
    cal : Calibration
        The calibration it solved.
    """
    g = list(res.names)
    lines = [f"# Calibration of {cal.substitute.name} on {len(cal.of('calibration'))} variants "
             f"(validation: {len(cal.of('validation'))})", "",
             f"Multi-model: Φ* {res['fun0']:.4g} → {res['fun']:.4g}; single-model ({cal.single}): "
             f"{res['single']['fun0']:.4g} → {res['single']['fun']:.4g}. {res['simulations']['simulated']} simulations "
             f"run ({res['simulations']['replayed']} replayed), {res['wall_time']:.1f} s wall.", "",
             "## Calibration factors", "", table_row(["calibration", *g]), table_row(["---"] * (len(g) + 1)),
             table_row(["multi-model", *(f"{res.x_dict[k]:.4f}" for k in g)]),
             table_row(["single-model", *(f"{res['single']['x'][k]:.4f}" for k in g)]), "",
             "## R² of the predicted target values, validation set (seed 000 Fig. 15)", "",
             "R² [95 % bootstrap interval over the validation variants]; the last column is R² multi − single "
             "with its paired interval.", "",
             table_row(["target", *(f"R² {lab}" for lab in LABELS), *(f"r² {lab}" for lab in LABELS), "n",
                        "multi − single"]),
             table_row(["---"] * 9)]
    for target, d in res["r2"].items():
        diff = d["multi - single"]
        lines.append(table_row([target, *(_with_interval(d[lab]["R2"], d[lab]["R2 95 % interval"]) for lab in LABELS),
                                *(f"{d[lab]['r2 (correlation)']:.3f}" for lab in LABELS), d["multi"]["n"],
                                _with_interval(diff["R2 difference"], diff["95 % interval"])]))
    lines += ["", "## Per-variant errors: objective (Φ, Ψ)", "",
              table_row(["variant", "set", *(f"{lab}" for lab in LABELS)]), table_row(["---"] * 5)]
    for v, d in res["errors"].items():
        lines.append(table_row([v, d["set"], *(f"{d[lab]['objective']:.4f} ({d[lab]['Phi']:.4f}, {d[lab]['Psi']:.4f})"
                                          for lab in LABELS)]))
    lines += ["", "## Predicted against reference target values", "",
              table_row(["variant", "set", "target", "reference", *(f"{lab} (error)" for lab in LABELS)]),
              table_row(["---"] * 7)]
    by: dict[tuple, dict] = {}
    for r in res["predictions"]:
        by.setdefault((r["variant"], r["set"], r["target"], r["reference"]), {})[r["calibration"]] = r
    for (v, s, t, ref), d in by.items():
        lines.append(table_row([v, s, t, f"{ref:.4g}", *(f"{d[lab]['predicted']:.4g} ({d[lab]['error [%]']:+.1f} %)"
                                                    for lab in LABELS)]))
    return "\n".join(lines) + "\n"


def _with_interval(value: float, interval: list[float]) -> str:
    return f"{value:.3f} [{interval[0]:.2f}, {interval[1]:.2f}]"


def plot_scatter(res, path: Path) -> Path:
    """Seed 000 Fig. 15: predicted against reference target values, uncalibrated, single- and
    multi-model; validation points filled (R² and its bootstrap interval from them only),
    calibration points hollow."""
    targets = list(res["r2"])
    fig = plot_page.figure(plot_page.WIDTH, min(2.9 * len(targets) + 0.8, plot_page.A4[1]), layout="constrained")
    axes = fig.subplots(len(targets), len(LABELS), squeeze=False)
    for i, t in enumerate(targets):
        for j, lab in enumerate(LABELS):
            ax = axes[i][j]
            rows = [r for r in res["predictions"] if r["target"] == t and r["calibration"] == lab]
            for s, style in (("calibration", dict(facecolors="none", edgecolors="C0")),
                             ("validation", dict(color="C3"))):
                sel = [r for r in rows if r["set"] == s]
                ax.scatter([r["reference"] for r in sel], [r["predicted"] for r in sel], label=s, **style)
            vals = [v for r in rows for v in (r["reference"], r["predicted"]) if np.isfinite(v)]
            if vals:
                lo, hi = min(vals), max(vals)
                pad = 0.05 * (hi - lo or abs(hi) or 1)
                ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k:", lw=1)
            d = res["r2"][t][lab]
            lo, hi = d["R2 95 % interval"]
            name = lab if lab == "uncalibrated" else f"{lab}-model"
            ax.set_title(f"{name}: R² = {d['R2']:.2f}\n[{lo:.2f}, {hi:.2f}] (validation)", fontsize=8)
            ax.set_xlabel(f"reference {t}", fontsize=7)
            ax.set_ylabel(f"substitute {t}", fontsize=7)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    plot_page.legend_outside(fig, axes[0][0], ncol=2)
    return plot_page.save(fig, path)


def plot_generations(res, path: Path) -> Path:
    """The objective of the best point per generation of the phase and SQP iteration, multi- and single-model."""
    fig = plot_page.figure(plot_page.WIDTH, 4.5, layout="constrained")
    ax = fig.subplots()
    for k, (label, rows) in enumerate(res["iterations"].items()):
        ax.plot([r["simulations"] for r in rows], [r["f"] for r in rows], "x--" if label.endswith("polish") else "o-",
                color=f"C{k // 2}", ms=3, label=label)
    ax.set_xlabel("simulations")
    ax.set_ylabel("objective Φ* (seed 000 Eq. 28) [–]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    plot_page.legend_outside(fig, ax, ncol=2)
    return plot_page.save(fig, path)
