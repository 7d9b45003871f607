"""Model against reference, as a report shows them: the two runs named, the ISO/TS 18571
corridors shaded, R and its components in the title, the difference below; one channel a
file and every channel on one sheet."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import plot_page, signals
from .metrics import ISO_CORRIDORS, on_common_grid, pick_channel, prepare, slug
from .readers import traces_from_result
from .trace import Trace


def run_label(trace: Trace) -> str:
    """The run a trace comes from: its vehicle and scenario, else its file's name."""
    src = trace.source
    if src.get("vehicle"):
        return f"{src['vehicle']}, {src['scenario']}" if src.get("scenario") else str(src["vehicle"])
    file = Path(str(src.get("file", trace.name)))
    return file.parent.name if file.name == "traces.csv" else file.name


def _scores_text(scores: dict | None) -> str:
    if not scores:
        return ""
    return ("ISO/TS 18571 R {overall R:.3f}: corridor {corridor:.2f}, phase {phase:.2f}, magnitude "
            "{magnitude:.2f}, slope {slope:.2f}").format(**scores)


def corridors(ax, t_ms: np.ndarray, reference: np.ndarray) -> None:
    """The ISO/TS 18571 inner and outer corridors about ``reference`` (±0.05 and ±0.5 of its
    largest magnitude over the window drawn), shaded on ``ax`` over ``t_ms``, the outer first."""
    peak = float(np.max(np.abs(reference)))
    for width, alpha in zip(ISO_CORRIDORS[::-1], (0.12, 0.25)):
        ax.fill_between(t_ms, reference - width * peak, reference + width * peak, color="0.4", alpha=alpha, lw=0,
                        label=f"ISO/TS 18571 {'outer' if width == max(ISO_CORRIDORS) else 'inner'} corridor "
                              f"(±{width:g} of max |reference|)")


def _draw(ax, model: Trace, reference: Trace, labels: tuple[str, str], cfc: int | None, diff=None,
          channels: bool = True) -> None:
    """The overlay on ``ax`` (and the difference on ``diff``); ``channels``: the legend names them too."""
    m, r = prepare(model, reference, cfc)
    scale, unit = (1 / signals.G, "g") if m.quantity == "acceleration" else (1.0, m.unit)
    t, ym, yr = on_common_grid(m, r)
    corridors(ax, t * 1e3, yr * scale)
    turned = " (into the model's frame)" if r.source.get("frame") != reference.source.get("frame") else ""
    ax.plot(r.time * 1e3, r.values * scale, "k", lw=1.4,
            label=f"{labels[1]}: {reference.name}{turned}" if channels else labels[1])
    ax.plot(m.time * 1e3, m.values * scale, "C3", lw=1.1, label=f"{labels[0]}: {model.name}" if channels else labels[0])
    if reference.valid_until is not None:
        ax.axvline(reference.valid_until * 1e3, color="0.5", ls=":", label="reference valid until")
    ax.set_xlim(t[0] * 1e3, t[-1] * 1e3)
    ax.grid(alpha=0.3)
    ax.set_ylabel(f"{m.quantity} [{unit}]" + (f"\n{m.filter_class}" if m.filter_class else ""))
    if diff is not None:
        diff.plot(t * 1e3, (ym - yr) * scale, "C3", lw=1.0, label=f"{labels[0]} − {labels[1]}")
        diff.axhline(0.0, color="k", lw=0.6)
        diff.set_ylabel(f"difference [{unit}]\n(model − reference)")
        diff.grid(alpha=0.3)


def plot_overlay(model: Trace, reference: Trace, path: str | Path, *, cfc: int | None = 60,
                 scores: dict | None = None, title: str | None = None,
                 labels: tuple[str, str] | None = None) -> Path:
    """One channel: model and reference (SI, valid part, filtered as compared) over time [ms] in the
    ISO corridors, the difference below; ``labels`` name the runs (default: :func:`run_label`)."""
    labels = labels or (run_label(model), run_label(reference))
    fig = plot_page.figure(plot_page.WIDTH, 6.5, layout="constrained")
    ax, diff = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    _draw(ax, model, reference, labels, cfc, diff)
    diff.set_xlabel("time [ms]")
    text = title or f"{labels[0]} against {labels[1]}: {model.name}"
    ax.set_title(text + ("\n" + _scores_text(scores) if scores else ""), fontsize=9)
    plot_page.legend_outside(fig, ax, ncol=2)
    return plot_page.save(fig, path)


def plot_overlays(model_traces, reference: dict[str, Trace], mapping: dict[str, str], out_dir: str | Path, *,
                  comparison: dict[str, dict] | None = None, cfc: int | None = 60, prefix: str = "",
                  labels: tuple[str, str] | None = None) -> list[Path]:
    """``<prefix><model channel>.png`` per mapped channel into ``out_dir``, and, with more than one,
    ``<prefix>all_channels.png`` with every channel on one sheet."""
    if not isinstance(model_traces, dict):
        model_traces = traces_from_result(model_traces)
    pairs = [(n, pick_channel(model_traces, n, "model"), pick_channel(reference, ref, "reference"))
             for n, ref in mapping.items()]
    scores = {n: (comparison or {}).get(n, {}).get("ISO 18571") for n, _, _ in pairs}
    paths = [plot_overlay(m, r, Path(out_dir) / f"{prefix}{slug(n)}.png", cfc=cfc, scores=scores[n], labels=labels)
             for n, m, r in pairs]
    if len(pairs) > 1:
        paths.append(overlay_sheet(pairs, scores, Path(out_dir) / f"{prefix}all_channels.png", cfc=cfc,
                                   labels=labels))
    return paths


def overlay_sheet(pairs: list[tuple[str, Trace, Trace]], scores: dict[str, dict | None], path: Path, *,
                  cfc: int | None = 60, labels: tuple[str, str] | None = None) -> Path:
    """Every (name, model, reference) pair on one A4 sheet, two across, each with its R."""
    cols = 1 if len(pairs) == 1 else 2
    rows = math.ceil(len(pairs) / cols)
    fig = plot_page.figure(plot_page.WIDTH, min(2.3 * rows + 1.4, plot_page.A4[1]), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, (name, m, r) in zip(axes.flat, pairs):
        names = labels or (run_label(m), run_label(r))
        _draw(ax, m, r, names, cfc, channels=False)
        s = scores.get(name)
        ax.set_title(f"{name}" + (f"   R {s['overall R']:.3f}" if s else ""), fontsize=8)
        ax.set_xlabel("time [ms]", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.yaxis.label.set_fontsize(7)
    for ax in list(axes.flat)[len(pairs):]:
        ax.set_visible(False)
    first = pairs[0]
    names = labels or (run_label(first[1]), run_label(first[2]))
    fig.suptitle(f"{names[0]} against {names[1]}: every channel", fontsize=10)
    plot_page.legend_outside(fig, axes.flat[0], ncol=2)
    return plot_page.save(fig, path)
