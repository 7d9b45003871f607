"""Worked example of issue 8: identify the GCM's five group scale factors (seed 001 §3).

    python scripts/identify_gcm.py recovery [--truth body=0.9,frame=0.85,...] [--noise 0.01]
                                   [--out out/identify_gcm] [--workers 2] [--scheduler ADDRESS] [--starts N]
    python scripts/identify_gcm.py nhtsa [PATH_TO/nhtsa-10146] [--out out/identify_10146]
                                  [--velocity-on crossmember_left,crossmember_right]
    python scripts/identify_gcm.py scan [PATH_TO/nhtsa-10146]

``recovery``: the GCM crashed at ECE R33 with known factors (inside the bounds, none 1)
is the reference (``--noise 0.01``: with Gaussian noise of 1 % of each channel's peak
on its acceleration, velocity and displacement, seeded); the five design groups are
identified from the raw model (x0 = 1) against seed 001's five accelerometers, and the
factors found are printed beside the true ones. ``nhtsa``: the GCM is identified against NHTSA test 10146
(left and right
rear-seat crossmember X and engine top X: channels 093, 094, 095) in its ``nhtsa_10146``
scenario, and the ISO/TS 18571 ratings and pulse figures before and after are printed.
``scan``: what scale factors can do for the rating at all, without an optimiser: R of the
crossmembers when every group (or one group) is scaled by s.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

import hingebody as hb
from hingebody.identification import identify, make_problem
from hingebody.metrics import compare
from hingebody.run_writer import write_run

ROOT = Path(__file__).resolve().parents[1]

TRUE = {"body": 0.9, "frame": 0.85, "bumper": 1.15, "subframe": 0.9, "bumper_subframe": 1.1}
FAR = "body=0.6,frame=0.75,bumper=1.3,subframe=0.8,bumper_subframe=1.2"  # a local minimum from x0 = 1 (README)
NHTSA_MAP = {"crossmember_left": "093", "crossmember_right": "094", "engine_top": "095"}


def recovery(args) -> None:
    truth = {k: float(v) for k, v in (i.split("=") for i in args.truth.split(","))} if args.truth else TRUE
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    out = Path(args.out or "out/identify_gcm")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = hb.CrashModel(gcm, "ece_r33").run(truth)
    write_run(run, gcm, out / "reference", pictures=False)
    reference = hb.read_run(out / "reference")
    if args.noise:
        rng = np.random.default_rng(1)
        for name, tr in reference.items():
            if any(q in name for q in (": acceleration x CFC60", ": velocity x", ": displacement x")):
                tr.values = tr.values + rng.normal(0.0, args.noise * np.max(np.abs(tr.values)), tr.values.size)
    problem = make_problem(gcm, reference, scenario="ece_r33")
    res = identify(problem, out=out / "identification", workers=args.workers, scheduler=args.scheduler,
                   starts=args.starts, progress=sys.stderr.isatty())
    print(f"{res.message}; F {res.fun0:.4g} -> {res.fun:.4g} ({100 * (1 - res.fun / res.fun0):.1f} % lower), "
          f"max violation {res.maxcv:.2g}, {res.nit} iterations, {res.nfev} simulations, {res.wall_time:.0f} s wall")
    print("| group | true | identified | error |")
    print("|---|---|---|---|")
    for g, v in truth.items():
        print(f"| {g} | {v:.3f} | {res.x_dict[g]:.4f} | {100 * (res.x_dict[g] / v - 1):+.2f} % |")
    sv = res.identifiability.get("velocity", {}).get("singular values")
    if sv:
        print(f"velocity-residual singular values {', '.join(f'{s:.3g}' for s in sv)}; undeterminable: "
              f"{', '.join(res.identifiability['undeterminable groups']) or 'none'}")


def nhtsa(args) -> None:
    folder = Path(args.path or ROOT.parent / "shared" / "reference" / "nhtsa-10146")
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    test = hb.read_reference(folder)
    out = Path(args.out or "out/identify_10146")
    velocity = {a: "raw" for a in args.velocity_on.split(",")} if args.velocity_on else "raw"
    problem = make_problem(gcm, test, scenario="nhtsa_10146", mapping=NHTSA_MAP, velocity=velocity,
                           source={"reference path": folder})
    res = identify(problem, out=out, workers=args.workers, scheduler=args.scheduler, starts=args.starts,
                   progress=sys.stderr.isatty())
    print(f"{res.message}; F {res.fun0:.4g} -> {res.fun:.4g}, max violation {res.maxcv:.2g}, {res.nit} iterations, "
          f"{res.nfev} simulations, {res.wall_time:.0f} s wall")
    print("x = " + ", ".join(f"{g} {v:.4f}" for g, v in res.x_dict.items()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = hb.CrashModel(gcm, "nhtsa_10146")
        runs = {"raw": model.run(), "identified": model.run(res.x_dict)}
    mapping = {f"{a}: acceleration x CFC60 [g]": ch for a, ch in NHTSA_MAP.items()}
    rows = {k: compare(r, test, mapping) for k, r in runs.items()}
    print("| channel | R raw | R identified | peak [g] test / raw / identified | t(v=0) [ms] test / raw / identified "
          "| dynamic crush [m] test / raw / identified |")
    print("|---|---|---|---|---|---|")
    for name, ch in mapping.items():
        a, b = rows["raw"][name], rows["identified"][name]
        pa, pb = a["pulse"], b["pulse"]
        print(f"| {ch} {name.split(':')[0]} | {a['ISO 18571']['overall R']:.3f} | {b['ISO 18571']['overall R']:.3f} | "
              f"{pa['peak [g]']['reference']:.1f} / {pa['peak [g]']['model']:.1f} / {pb['peak [g]']['model']:.1f} | "
              f"{1e3 * pa['time to zero velocity [s]']['reference']:.1f} / "
              f"{1e3 * pa['time to zero velocity [s]']['model']:.1f} / "
              f"{1e3 * pb['time to zero velocity [s]']['model']:.1f} | "
              f"{pa['dynamic crush [m]']['reference']:.3f} / {pa['dynamic crush [m]']['model']:.3f} / "
              f"{pb['dynamic crush [m]']['model']:.3f} |")


def scan(args) -> None:
    folder = Path(args.path or ROOT.parent / "shared" / "reference" / "nhtsa-10146")
    gcm = hb.load_vehicle(ROOT / "vehicles" / "gcm")
    test = hb.read_reference(folder)
    mapping = {f"{a}: acceleration x CFC60 [g]": ch for a, ch in NHTSA_MAP.items() if a != "engine_top"}
    groups = list(gcm.meta["design_groups"])
    designs = [("all", s, {g: s for g in groups}) for s in (0.6, 0.7, 0.8, 0.9, 1.0, 1.1)]
    designs += [(g, 0.7, {g: 0.7}) for g in groups]
    model = hb.CrashModel(gcm, "nhtsa_10146")
    print("| scaled | s | R 093 left | R 094 right | dynamic crush [m] (test 0.751) | t(v=0) [ms] (test 74.2) |")
    print("|---|---|---|---|---|---|")
    for label, s, x in designs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rows = compare(model.run(x), test, mapping)
        r = [rows[m]["ISO 18571"]["overall R"] for m in mapping]
        p = rows[next(iter(mapping))]["pulse"]
        print(f"| {label} | {s:g} | {r[0]:.3f} | {r[1]:.3f} | {p['dynamic crush [m]']['model']:.3f} | "
              f"{1e3 * p['time to zero velocity [s]']['model']:.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("case", choices=["recovery", "nhtsa", "scan"])
    parser.add_argument("path", nargs="?", help="nhtsa: the NHTSA 10146 folder")
    parser.add_argument("--truth", help="recovery: the known factors GROUP=F,GROUP=F,... (default: TRUE)")
    parser.add_argument("--noise", type=float, default=0.0, help="recovery: relative noise on the reference")
    parser.add_argument("--starts", type=int, default=0, help="Latin-hypercube starts besides x0 = 1")
    parser.add_argument("--velocity-on", help="nhtsa: constrain only these accelerometers' velocity errors "
                        "(default all), e.g. crossmember_left,crossmember_right")
    parser.add_argument("--out")
    parser.add_argument("--workers", type=int)
    parser.add_argument("--scheduler")
    args = parser.parse_args()
    {"recovery": recovery, "nhtsa": nhtsa, "scan": scan}[args.case](args)


if __name__ == "__main__":
    main()
