"""Noise study: how smooth the GCM's identification objective is in each group's scale factor,
and the finite-difference step an optimiser should use.

    python scripts/noise_study.py                     # GCM, ECE R33, 41 points over ±5 %
    python scripts/noise_study.py --points 21 --span 0.05 --workers 2 --out out/noise

For each design group the factor is swept over 1 ± span with the others at 1. The reference is
the model itself at all factors 0.9, so the minimum lies outside the window and the objective
is smooth there. Two measures of seed 001 are swept: the objective F (Eq. 3.1, CFC60
accelerations, 1e-4 · Σ|Δa| [g]) and the velocity error f_vel (Σ|Δv| [m/s], CFC180), both
summed over the five seed-001 accelerometers. A local cubic (Savitzky-Golay, 9 points) stands
for the smooth response — the objective has real, smooth structure on the scale of a few
percent, which a global polynomial would count as noise; the noise is the standard deviation
of the residuals, cross-checked by the 6th-order difference estimate of Moré & Wild (ECnoise,
SIAM J. Sci. Comput. 33, 2011), and the curvature F'' at 1 comes from the same local fit. The
forward-difference step that balances truncation against noise is h = 2·sqrt(noise/|F''|)
(Gill, Murray & Wright, Practical Optimization, §8.6); the study recommends the largest h of
the groups, at least 1e-3.

Writes DIR/noise_study.json (the figures and the sweeps; the identification reads ``fd_step``
and ``noise``, F's relative noise per group, from it) and DIR/noise_study.png (each sweep with
its fit). ``--reanalyse DIR/noise_study.json`` recomputes the figures and the picture from
stored sweeps without running a crash.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import hingebody as hb

ROOT = Path(__file__).resolve().parents[1]

SENSORS = ("A_pillar", "FW_center", "front_sill", "B_pillar_mid", "B_pillar_bot")
GROUPS = ("body", "frame", "bumper", "subframe", "bumper_subframe")
_MODEL: dict = {}


def _channels(r) -> tuple[np.ndarray, np.ndarray]:
    """CFC60 accelerations [g] and CFC180 velocities [m/s] (as the result gives them) of the five sensors."""
    return (np.array([r[f"{s}: acceleration x CFC60 [g]"] for s in SENSORS]),
            np.array([r[f"{s}: velocity x [m/s]"] for s in SENSORS]))


def _run(args: tuple[str, str, dict]) -> tuple[np.ndarray, np.ndarray]:
    vehicle, scenario, scales = args
    if (vehicle, scenario) not in _MODEL:
        _MODEL[(vehicle, scenario)] = hb.CrashModel(hb.load_vehicle(vehicle), scenario)
    return _channels(_MODEL[(vehicle, scenario)].run(scales))


def smooth_fit(s: np.ndarray, f: np.ndarray, window: int = 9) -> tuple[np.ndarray, float]:
    """Local cubic fit (Savitzky-Golay) of the sweep, and its second derivative at s = 1."""
    from scipy.signal import savgol_filter
    ds = s[1] - s[0]
    window = min(window, len(s) - (1 - len(s) % 2))
    fit = savgol_filter(f, window, 3)
    d2 = savgol_filter(f, window, 3, deriv=2, delta=ds)
    return fit, float(np.interp(1.0, s, d2))


def difference_noise(f: np.ndarray, order: int = 6) -> float:
    """Moré & Wild's noise estimate from the ``order``-th differences of equally spaced samples."""
    from math import factorial
    d = np.diff(f, order)
    gamma = factorial(order) ** 2 / factorial(2 * order)
    return float(np.sqrt(gamma * np.mean(d**2)))


def fd_step(noise: float, curvature: float) -> float:
    """Forward-difference step balancing the truncation error h·|F''|/2 against 2·noise/h."""
    return 2.0 * np.sqrt(noise / max(abs(curvature), 1e-300))


def sweep(args, s: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Run the reference and every group's sweep; F and f_vel per group along ``s``."""
    jobs = [(args.vehicle, args.scenario, {g: 0.9 for g in GROUPS})]
    jobs += [(args.vehicle, args.scenario, {g: float(x)}) for g in GROUPS for x in s]
    from tqdm import tqdm
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(tqdm(pool.map(_run, jobs), total=len(jobs), desc="noise study", unit="crash"))
    (a_ref, v_ref), sweeps = runs[0], runs[1:]
    values = {}
    for j, g in enumerate(GROUPS):
        runs_g = sweeps[j * len(s):(j + 1) * len(s)]
        values[g] = {"F (Eq. 3.1) [g]": np.array([1e-4 * np.abs(a - a_ref).sum() for a, _ in runs_g]),
                     "f_vel [m/s]": np.array([np.abs(v - v_ref).sum() for _, v in runs_g])}
    return values


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicle", default=str(ROOT / "vehicles" / "gcm"))
    ap.add_argument("--scenario", default="ece_r33")
    ap.add_argument("--points", type=int, default=41)
    ap.add_argument("--span", type=float, default=0.05)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/noise"))
    ap.add_argument("--reanalyse", type=Path, metavar="JSON", help="stored sweeps to analyse again")
    args = ap.parse_args()
    if args.reanalyse:
        stored = json.loads(args.reanalyse.read_text())
        s = np.array(stored["factors"])
        values = {g: {n: np.array(r[n]["values"]) for n in r} for g, r in stored["groups"].items()}
        args.vehicle, args.scenario = str(ROOT / stored["vehicle"]), stored["scenario"]
    else:
        s = 1.0 + np.linspace(-args.span, args.span, args.points)
        values = sweep(args, s)
    vehicle = Path(args.vehicle).resolve()
    shown = str(vehicle.relative_to(ROOT)) if vehicle.is_relative_to(ROOT) else str(vehicle)
    figures: dict = {"vehicle": shown, "scenario": args.scenario, "factors": s.tolist(), "groups": {}}
    from hingebody import plot_page
    fig = plot_page.figure(plot_page.WIDTH, 2.0 * len(GROUPS) + 1.0, layout="constrained")
    axes = fig.subplots(len(GROUPS), 2, sharex=True, squeeze=False)
    for j, g in enumerate(GROUPS):
        row = {}
        for name, ax in (("F (Eq. 3.1) [g]", axes[j, 0]), ("f_vel [m/s]", axes[j, 1])):
            y = values[g][name]
            fit, curv = smooth_fit(s, y)
            noise = float(np.std(y - fit))
            row[name] = {"values": y.tolist(), "noise": noise, "relative noise": noise / float(np.mean(y)),
                         "difference noise (Moré-Wild, 6th order)": difference_noise(y),
                         "curvature at 1": curv, "fd step": fd_step(noise, curv)}
            ax.plot(s, y, "o", ms=2.5, label="the model")
            ax.plot(s, fit, "-", lw=1, label="local cubic fit")
            ax.set_title(f"{g}: {name}, noise {noise:.2g}", fontsize=8)
            ax.set_ylabel(name, fontsize=7)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        figures["groups"][g] = row
    for ax in axes[-1]:
        ax.set_xlabel("scale factor of the group [–]", fontsize=8)
    plot_page.legend_outside(fig, axes[0, 0], ncol=2)
    steps = [r["F (Eq. 3.1) [g]"]["fd step"] for r in figures["groups"].values()]
    figures["fd_step"] = max(1e-3, float(np.max(steps)))
    figures["noise"] = {g: r["F (Eq. 3.1) [g]"]["relative noise"] for g, r in figures["groups"].items()}
    figures["reasoning"] = ("h = 2·sqrt(noise/|F''|) per group for the objective F; the largest of the "
                            "groups (at least 1e-3) serves them all: a larger step than a group's optimum "
                            "only adds truncation error, a smaller one amplifies noise")
    fig.suptitle(f"{Path(args.vehicle).name} / {args.scenario}: the objective along each group's factor (reference: "
                 "all factors 0.9)\nF and f_vel are sums over the samples: they grow with the sample rate", fontsize=9)
    args.out.mkdir(parents=True, exist_ok=True)
    plot_page.save(fig, args.out / "noise_study.png")
    (args.out / "noise_study.json").write_text(json.dumps(figures, indent=2))
    print(f"{'group':<16} {'F noise':>10} {'rel.':>9} {'Moré-Wild':>10} {'F curv.':>10} {'h(F)':>9} "
          f"{'f_vel noise':>12} {'h(f_vel)':>9}")
    for g, r in figures["groups"].items():
        a, b = r["F (Eq. 3.1) [g]"], r["f_vel [m/s]"]
        print(f"{g:<16} {a['noise']:10.3g} {a['relative noise']:9.2e} "
              f"{a['difference noise (Moré-Wild, 6th order)']:10.3g} {a['curvature at 1']:10.3g} "
              f"{a['fd step']:9.2e} {b['noise']:12.3g} {b['fd step']:9.2e}")
    print(f"recommended forward-difference step: {figures['fd_step']:.2g} ({figures['reasoning']})")
    print(f"wrote {args.out / 'noise_study.json'} and {args.out / 'noise_study.png'}")


if __name__ == "__main__":
    main()
