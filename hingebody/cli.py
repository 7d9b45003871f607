"""The ``hingebody`` command: a thin shell over the API."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import InputError, SimulationError

if TYPE_CHECKING:  # the CLI imports the heavy modules when a command needs them
    from .result import CrashResult
    from .trace import Trace

MAX_FRAMES = 24  # columns of a deformation-sequence sheet
EXIT_INVALID = 4  # the run finished but its result is not to be trusted (energy balance)
EXIT_CODES = """exit codes:
  0    done
  1    identify finished without success (the result is written)
  2    bad input, one line naming the file, row or key (or a disk error); nothing half-written
  3    a simulation diverged
  4    a result that is not to be trusted (energy balance error above 5 %), marked in summary.json
  130  interrupted (Ctrl-C); finished work is kept"""


class _Parser(argparse.ArgumentParser):
    """argparse with hingebody's one-line errors."""

    def error(self, message: str):
        self.exit(2, f"hingebody: error: {message}; see '{self.prog} --help'\n")


def _scales(items: list[str]) -> dict[str, float]:
    """``--scale GROUP=FACTOR`` items as {group: factor}; the factors' range is CrashModel.group_scales'."""
    scales: dict[str, float] = {}
    for item in items:
        group, sep, value = item.partition("=")
        group = group.strip()
        try:
            factor = float(value)
        except ValueError:
            sep = ""
        if not sep or not group:
            raise InputError(f"expected GROUP=FACTOR such as frame=0.8, got {item!r}", key="--scale")
        if group in scales:
            raise InputError(f"group '{group}' is scaled twice ({scales[group]:g} and {value.strip()}); give each "
                             "group once", key="--scale")
        scales[group] = factor
    return scales


def _frames(text: str) -> list[float]:
    try:
        frames = [float(f) for f in text.split(",") if f.strip()]
    except ValueError:
        frames = []
    if not frames or not all(math.isfinite(f) and f >= 0 for f in frames):
        raise argparse.ArgumentTypeError(f"expected milliseconds >= 0 such as 0,20,40,60, got {text!r}")
    if len(frames) > MAX_FRAMES:
        raise argparse.ArgumentTypeError(f"{len(frames)} frames; allowed: at most {MAX_FRAMES}")
    return frames


def _check_frames(frames: list[float] | None, duration: float) -> None:
    late = [f for f in frames or [] if f > duration * 1e3 * (1 + 1e-9)]
    if late:
        raise InputError(f"{late[0]:g} ms is after the end of the crash; allowed: 0 to {duration * 1e3:g} ms",
                         key="--frames")


def _n(value: float, fmt: str) -> str:
    """``value`` formatted, ``n/a`` when it is not a number (never a bare 'nan' on the terminal)."""
    return f"{value:{fmt}}" if math.isfinite(value) else f"{'n/a':>{int(fmt.split('.')[0] or 0)}}"


KERNELS = ("_tree", "_lawkernel", "_kinematics")  # the numba modules, compiled on first use and cached


def kernels_stale() -> bool:
    """Whether a compiled kernel module is missing from the package's cache or older than its source
    (False where that cache cannot be written: numba caches elsewhere then, and nothing tells from here).
    The cache folder need not exist yet: numba makes it on the first compile."""
    pkg = Path(__file__).parent
    cache = pkg / "__pycache__"
    if not os.access(cache if cache.is_dir() else pkg, os.W_OK):
        return False
    for mod in KERNELS:
        cached = list((pkg / "__pycache__").glob(f"{mod}.*.nbi"))
        if not cached or max(f.stat().st_mtime for f in cached) < (pkg / f"{mod}.py").stat().st_mtime:
            return True
    return False


def _say_if_compiling() -> None:
    """One line, once, when the compiled kernels are missing or older than their sources."""
    if kernels_stale():
        print("hingebody: compiling the hinge and tree kernels (numba): once, about 40 s; later runs reuse them",
              file=sys.stderr, flush=True)


def _one_line_warnings(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"hingebody: warning: {message}", file=sys.stderr)


def _check(args) -> int:
    from .engine import CrashModel
    from .vehicle_reader import load_vehicle
    vehicle = load_vehicle(args.vehicle)
    print(vehicle.summary())
    mobility = CrashModel(vehicle).mobility()
    print(f"joints    {mobility['degrees of freedom']} degrees of freedom, "
          f"{mobility['redundant constraints']} redundant constraints")
    if mobility["redundant constraints"]:
        raise InputError("the joints form a closed loop that locks the same motion twice (redundant "
                         "constraint: the solver's Jacobian is singular); free one more axis in that loop, "
                         "e.g. make a revolute joint universal", file=str(args.vehicle), key="hinges")
    print("ok")
    return 0


def _simulate(args) -> int:
    if args.out is not None:
        from .run_writer import check_run_folder
        check_run_folder(args.out)  # now, not after the crash
    from .engine import CrashModel
    from .vehicle_reader import load_vehicle
    vehicle = load_vehicle(args.vehicle)
    try:
        scenario = vehicle.scenario(args.scenario)
    except KeyError as e:
        raise InputError(e.args[0], key="--scenario") from None
    if args.speed is not None:
        from dataclasses import replace

        from .units import quantity
        from .vehicle import ScenarioError
        try:
            scenario = replace(scenario, speed=quantity(args.speed, "speed", unit_required=True))
        except ScenarioError as e:
            raise InputError(e.message, key="--speed") from None
        except ValueError as e:
            raise InputError(str(e), key="--speed") from None
    _check_frames(args.frames, scenario.duration)
    for flag, given in (("--frames", args.frames), ("--gif", args.gif)):
        if given and (args.no_plots or args.out is None):
            raise InputError("draws pictures into --out; allowed: with --out and without --no-plots", key=flag)
    scales = _scales(args.scale)
    model = CrashModel(vehicle, scenario)
    try:
        model.group_scales(scales)
    except InputError as e:
        raise InputError(e.message, key="--scale") from None
    except ValueError as e:  # a law a variation makes invalid
        raise InputError(str(e.args[0]), key="--scale") from None
    from .plot_run import Painters
    with Painters(model.scene, args.frames, args.gif) if args.out and not args.no_plots else nullcontext() as painters:
        result = model.run(scales, progress=sys.stderr.isatty())  # the painters load matplotlib meanwhile
        return _report_run(args, vehicle, scenario, result, painters)


def _report_run(args, vehicle, scenario, result, painters) -> int:
    """Print the run's figures and write ``--out``; the exit code."""
    s = result.summary
    print(f"{vehicle.name} / {scenario.name}: {scenario.speed * 3.6:.2f} km/h, {s['steps']} steps in "
          f"{s['wall time [s]']:.2f} s; energy balance error "
          f"{s['energy balance error [% of initial kinetic energy]']:.3f} % of E_kin,0")
    print(f"barrier force peak {s['barrier force peak CFC60 [kN]']:.0f} kN (CFC60)")
    for name, p in result.pulse.items():
        print(f"  {name:<18} peak {_n(p['peak [g]'], '7.1f')} g  "
              f"t(v=0) {_n(p['time to zero velocity [s]'] * 1e3, '6.1f')} ms  "
              f"crush {_n(p['dynamic crush [m]'], '.3f')} m  rebound {_n(p['rebound velocity [m/s]'], '.2f')} m/s  "
              f"OLC {_n(p['OLC [g]'], '.1f')} g")
    if any(not math.isfinite(v) for p in result.pulse.values() for v in p.values()):
        print("  (n/a: not reached within the run, e.g. the velocity never falls to zero or the occupant "
              "never travels 65 mm)")
    print("wall impulse per load path: " + ", ".join(
        f"{g} {v:.0f} %" for g, v in s["wall impulse share per load path [%]"].items()))
    if s["broken hinges [s]"]:
        print("broken: " + ", ".join(f"{k} at {t * 1e3:.1f} ms" for k, t in s["broken hinges [s]"].items()))
    from .run_writer import invalid_because
    problem = invalid_because(result)
    if problem:
        print(f"hingebody: INVALID RESULT: {problem}", file=sys.stderr)
    if args.out is not None:
        from .run_writer import write_run
        files = write_run(result, vehicle, args.out, pictures=not args.no_plots, painters=painters)
        print(f"wrote {len(files)} files to {args.out}{' (marked invalid in summary.json)' if problem else ''}: "
              + ", ".join(f.name for f in files))
    if args.json:
        from .run_writer import summary_dict
        print(json.dumps(summary_dict(result), indent=2))
    return EXIT_INVALID if problem else 0


def _mapping(items: list[str]) -> dict[str, str]:
    mapping = {}
    for item in items:
        model, sep, ref = item.rpartition("=")
        if not sep or not model.strip() or not ref.strip():
            raise InputError(f"expected MODEL_CHANNEL=REFERENCE_CHANNEL such as "
                             f"'B_pillar_bot: acceleration x CFC60=093', got {item!r}", key="--map")
        if model.strip() in mapping:
            raise InputError(f"model channel {model.strip()!r} is mapped twice; compare it with one reference "
                             "channel per run", key="--map")
        mapping[model.strip()] = ref.strip()
    return mapping


def _shared(names, reference: dict) -> dict[str, str]:
    """Without --map: the x accelerations both sides name alike (two runs of one car, a run and its FE)."""
    shared = {n: n for n in names if n.endswith(": acceleration x") and n in reference}
    if not shared:
        raise InputError("the model and the reference share no 'ACCELEROMETER: acceleration x' channel by name; "
                         "give --map MODEL_CHANNEL=REFERENCE_CHANNEL (repeatable)", key="--map")
    return shared


COMPARISON = "comparison.json"  # every compare folder holds it


def _compare(args) -> int:
    from .files import atomic_folder, check_out
    from .files import json_ready
    from .metrics import compare, format_table
    from .plot_overlays import plot_overlays
    from .plot_traces import barrier_force
    from .readers import read_reference, read_run, traces_from_result
    mapping = _mapping(args.map)
    problem = None
    out = check_out(args.out if args.out is not None else "compare", marker=COMPARISON)
    reference = read_reference(args.reference)  # before a simulation, not after it
    run = args.run_or_model
    model: dict[str, Trace] | CrashResult
    if run.is_dir() and (run / "traces.csv").is_file():
        model, label = read_run(run), str(run)
        mapping = mapping or _shared(model, reference)
        try:
            saved = json.loads((run / "summary.json").read_text())
        except (OSError, ValueError):
            saved = {}
        if isinstance(saved, dict) and saved.get("valid") is False:
            problem = f"{run} was marked invalid: {saved.get('invalid because', 'see its summary.json')}"
            print(f"hingebody: INVALID RESULT: {problem}", file=sys.stderr)
    else:
        from .engine import simulate
        from .vehicle_reader import load_vehicle
        vehicle = load_vehicle(run)
        mapping = mapping or _shared([f"{a.name}: acceleration x" for a in vehicle.accelerometers], reference)
        try:
            result = simulate(vehicle, args.scenario, progress=sys.stderr.isatty())
        except KeyError as e:
            raise InputError(e.args[0], key="--scenario") from None
        model, label = result, f"{vehicle.name} (simulated)"
        from .run_writer import invalid_because
        problem = invalid_because(result)
        if problem:
            print(f"hingebody: INVALID RESULT: {problem}", file=sys.stderr)
    if not args.map:
        print(f"no --map: comparing the {len(mapping)} x accelerations both name alike")
    comparison = compare(model, reference, mapping)
    print(f"{label} vs {args.reference}")
    print(format_table(comparison))
    with atomic_folder(out, marker=COMPARISON) as tmp:
        files = plot_overlays(model, reference, mapping, tmp, comparison=comparison,
                              labels=(label, str(args.reference)))
        ours = model if isinstance(model, dict) else traces_from_result(model)
        if "barrier force" in reference and "barrier force" in ours:  # a reference run: the force–crush too
            files.append(barrier_force({label: ours, str(args.reference): reference}, tmp / "barrier_force.png",
                                       title=f"barrier force: {label} against {args.reference}"))
        (tmp / COMPARISON).write_text(json.dumps(json_ready(comparison), indent=2) + "\n")
    print(f"wrote {len(files) + 1} files to {out}: " + ", ".join(f.name for f in files) + f", {COMPARISON}")
    return EXIT_INVALID if problem else 0


IDENTIFY_FLAGS = {"reference": "--reference", "scenario": "--scenario", "subproblem": "--subproblem",
                  "workers": "--workers",
                  "scheduler": "--scheduler", "out": "--out", "starts": "--starts", "fd_step": "--fd-step",
                  "groups": "--groups", "split": "--groups", "map": "--map", "x0": "--x0", "variables": "--variables",
                  "filter": "--filter", "bounds": "--bounds", "options": "--max-sims"}


def _bounds(items: list[str]) -> list[float] | dict[str, list[float]]:
    """``--bounds LO,HI`` (every force factor) or ``--bounds LABEL=LO:HI`` (repeatable)."""
    def pair(text: str, sep: str) -> list[float]:
        lo, mid, hi = text.partition(sep)
        try:
            return [float(lo), float(hi)] if mid else []
        except ValueError:
            return []
    if len(items) == 1 and "=" not in items[0]:
        out = pair(items[0], ",")
        if out:
            return out
    per: dict[str, list[float]] = {}
    for item in items:
        label, sep, text = item.partition("=")
        bounds = pair(text, ":") if sep and label.strip() else []
        if not bounds:
            raise InputError(f"{item!r} is neither LO,HI (every force factor) nor LABEL=LO:HI (e.g. frame=0.5:1.5, "
                             "frame.onset=0:0.02)", key="--bounds")
        per[label.strip()] = bounds
    return per


def _groups(text: str) -> tuple[list[str], dict[str, list[str]] | None]:
    """``--groups A,B,NEW=H1+H2``: the design groups and the split ones."""
    items = [g.partition("=") for g in text.split(",")]
    split = {k.strip(): [h.strip() for h in v.split("+")] for k, sep, v in items if sep}
    return [k.strip() for k, _, _ in items], split or None


def _variables(items: list[str]) -> dict:
    """``--variables GROUP=KIND+KIND`` items as {group: [kind, ...]}; ``auto`` (or ``auto=KIND+KIND``)
    lets the measurement choose."""
    out: dict = {}
    for item in items:
        if item.strip() == "auto":  # the measurement chooses (identification.selection)
            out["auto"] = True
            continue
        group, sep, kinds = item.partition("=")
        if not sep or not group.strip() or not kinds.strip():
            raise InputError(f"{item!r} is not GROUP=KIND+KIND (e.g. frame=force+onset)", key="--variables")
        out[group.strip()] = [k.strip() for k in kinds.split("+")]
    return out


def _identify(args) -> int:
    """``hingebody identify``: the spec (or vehicle) with the flags over it, identified and reported."""
    from .files import check_out
    from .identification import identify
    from .identification.procedure import HISTORY
    from .identification.cases import MARKER as CASES, Cases
    from .identification.spec_reader import problem_from_spec
    spec = _identify_spec(args, _identify_flags(args))
    marker = CASES if spec.get("case") else HISTORY
    check_out(spec["out"], marker=marker, key="out" if args.out is None else "--out")  # now, not after the run
    problem, run, options = problem_from_spec(spec)
    if isinstance(problem, Cases):
        return _identify_cases(problem, run, options, args.resume)
    print(f"finite-difference step {problem.fd_step:.3g} (relative; from {problem.fd_source}), "
          f"{len(problem.groups)} variables: {', '.join(problem.groups)}")
    res = identify(problem, options=options, resume=args.resume, progress=True, **run)
    _print_identified(problem, res, run)
    return 0 if res.success else 1


def _identify_flags(args) -> dict:
    """The spec keys the identify flags give, checked as the spec's keys are."""
    from .identification.spec_rules import IDENTIFY, validate
    groups, split = _groups(args.groups) if args.groups is not None else (None, None)
    if args.method is not None:
        raise InputError("is now --subproblem (the SQP's subproblem solver: slsqp or trust-constr; local or global "
                         "is --global)", key="--method")
    flags = {"reference": args.reference, "scenario": args.scenario, "subproblem": args.subproblem,
             "workers": args.workers,
             "scheduler": args.scheduler, "out": args.out, "starts": args.starts, "fd_step": args.fd_step,
             "groups": groups, "split": split, "map": _mapping(args.map) if args.map else None,
             "x0": args.x0[0] if args.x0 and len(args.x0) == 1 else args.x0,
             "variables": _variables(args.variables) if args.variables else None, "filter": args.filter,
             "bounds": _bounds(args.bounds) if args.bounds else None,
             "options": {"MaxFunEvals": args.max_sims} if args.max_sims is not None else None}
    return validate({k: v for k, v in flags.items() if v is not None}, IDENTIFY, flags=IDENTIFY_FLAGS)


def _identify_spec(args, flags: dict) -> dict:
    """The identification spec: the spec file's (or one naming the vehicle) with the ``flags`` over it."""
    from .identification.spec_reader import is_spec, load_spec
    if is_spec(args.spec_or_vehicle):
        spec = load_spec(args.spec_or_vehicle)
    else:
        if not args.reference:
            raise InputError("give --reference REF (or an identification spec TOML)", key="--reference")
        spec = {"vehicle": args.spec_or_vehicle}
    if "options" in flags:  # --max-sims sets one key of the spec's [options]
        flags["options"] = {**(spec.get("options") or {}), **flags["options"]}
    spec.update(flags)
    if args.global_search:
        spec["search"] = {**(spec.get("search") or {}), "global": True}
    spec.setdefault("out", Path("identify"))
    return spec


def _print_identified(problem, res, run: dict) -> None:
    """The identification's outcome in a few lines: F, the factors, the chosen variables, other basins."""
    print(f"{problem.vehicle.name} / {problem.scenario.name}: {res.message}; F {res.fun0:.4g} -> {res.fun:.4g}, "
          f"max violation {res.maxcv:.2g}, {res.nit} iterations, {res.nfev} simulations, {res.wall_time:.1f} s")
    print("x = " + ", ".join(f"{g} {v:.4f}" for g, v in res.x_dict.items()))
    if "selection" in res:
        sel = res["selection"]
        print(f"variables chosen from {len(sel['candidates'])} candidates in {sel['simulations']} simulations: "
              + ", ".join(sel["kept"]))
    for b in res.basins[1:]:
        factors = ", ".join(f"{g} {v:.4f}" for g, v in b["x"].items())
        print(f"  other basin ({b['start']}): F {b['fun']:.4g}, x = {factors}")
    print(f"wrote {run['out']}: result.json, history.csv, iterations.csv, tables.md, best/, vehicle/, plots")


def _identify_cases(cases, run: dict, options, resume: bool) -> int:
    """identify on a spec with [[case]] tables (:func:`hingebody.identification.cases.identify_cases`)."""
    from .identification.cases import identify_cases
    for key in ("starts", "designs"):
        if run.pop(key, None):
            raise InputError(f"{key}: further starts are a one-case identification's; allowed: x0, or --global "
                             "for several cases", key=key)
    run.pop("seed", None)
    res = identify_cases(cases, options=options, resume=resume, progress=True, **run)
    print(f"{cases.vehicle.name}, {len(cases.problems)} cases: {res.message}; F {res.fun0:.4g} -> {res.fun:.4g}, "
          f"max violation {res.maxcv:.2g}, {res.nfev} points ({res.simulations['simulated']} crashes simulated), "
          f"{res.wall_time:.1f} s")
    print("x = " + ", ".join(f"{g} {v:.4f}" for g, v in res.x_dict.items()))
    for n, c in res.cases.items():
        print(f"  {n} ({c['scenario']}): F {c['F initial']:.4g} -> {c['F identified']:.4g}")
    print(f"wrote {run['out']}: result.json, tables.md, iterations.csv, cases/NAME/ (history.csv, best/), vehicle/")
    return 0 if res.success else 1


def _calibrate(args) -> int:
    from .files import check_out
    from .calibration.procedure import MARKER, calibrate
    from .calibration.spec_reader import load_calibration
    cal, strategy, options, run = load_calibration(args.spec)
    spec_out = run.pop("out")
    out = check_out(args.out if args.out is not None else spec_out or "calibrate", marker=MARKER,
                    key="--out" if args.out is not None or spec_out is None else "out")  # before the references
    res = calibrate(cal, strategy=strategy, options=options, out=out, resume=args.resume, progress=True, **run)
    print(f"{cal.substitute.name}: multi-model Φ* {res.fun0:.4g} -> {res.fun:.4g} on {len(cal.of('calibration'))} "
          f"variants; single-model ({cal.single}) {res.single['fun0']:.4g} -> {res.single['fun']:.4g}; "
          f"{res.simulations['simulated']} simulations, {res.wall_time:.1f} s")
    print("x multi  = " + ", ".join(f"{g} {v:.4f}" for g, v in res.x_dict.items()))
    print("x single = " + ", ".join(f"{g} {v:.4f}" for g, v in res.single["x"].items()))
    for target, d in res.r2.items():
        print(f"validation R² {target}: multi {d['multi']['R2']:.3f}, single {d['single']['R2']:.3f}, "
              f"uncalibrated {d['uncalibrated']['R2']:.3f} (n = {d['multi']['n']})")
    print(f"wrote {out}: result.json, r2.json, validation.csv, tables.md, references/, variants/, plots")
    return 0


def _x0(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values:
        raise argparse.ArgumentTypeError(f"expected a factor or comma-separated factors such as 0.1,0.2, got {text!r}")
    return values


def parser() -> argparse.ArgumentParser:
    """The command line: one sub-command per job."""
    from .provenance import package_version
    ours = package_version("hingebody") or "unknown"  # "unknown": a source tree that is not installed
    parser = _Parser(prog="hingebody", description="3-D plastic-hinge multibody vehicle crash models and their "
                     "identification; one sub-command per job.", epilog=EXIT_CODES,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"hingebody {ours}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_check, _add_simulate, _add_compare, _add_identify, _add_calibrate, _add_derive):
        add(sub)
    return parser


def _add_check(sub) -> None:
    """``hingebody check VEHICLE``"""
    p = sub.add_parser("check", help="validate a vehicle and print its summary")
    p.add_argument("vehicle", type=Path, help="vehicle TOML file or folder with vehicle.toml")
    p.set_defaults(func=_check)


def _add_simulate(sub) -> None:
    """``hingebody simulate VEHICLE``"""
    p = sub.add_parser("simulate", help="crash a vehicle into its scenario's barrier")
    p.add_argument("vehicle", type=Path, help="vehicle TOML file or folder with vehicle.toml")
    p.add_argument("--scenario", help="scenario name (default: the first in the file)")
    p.add_argument("--speed", help="override the impact speed, e.g. '56 km/h'")
    p.add_argument("--scale", action="append", default=[], metavar="GROUP=FACTOR",
                   help="scale a hinge group's forces (repeatable)")
    p.add_argument("--out", help="folder for traces (CSV), summary (JSON) and plots (PNG); replaced as a whole")
    p.add_argument("--no-plots", action="store_true", help="write no PNG files")
    p.add_argument("--frames", type=_frames, metavar="MS,MS,...",
                   help="with --out: a deformation-sequence sheet at these milliseconds, e.g. 0,20,40,60")
    p.add_argument("--gif", action="store_true", help="with --out: an animated GIF of the crash")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_simulate)


def _add_compare(sub) -> None:
    """``hingebody compare RUN_OR_MODEL REFERENCE``"""
    p = sub.add_parser("compare", help="compare a run or a simulated vehicle with reference traces")
    p.add_argument("run_or_model", type=Path, metavar="RUN_OR_MODEL",
                   help="folder written by 'simulate --out' (traces.csv), or a vehicle TOML file or folder")
    p.add_argument("reference", type=Path, metavar="REFERENCE",
                   help="a 'simulate --out' run folder, CSV file, EV5 folder, ISO-MME folder/.mme or LS-DYNA binout")
    p.add_argument("--map", action="append", default=[], metavar="MODEL_CHANNEL=REFERENCE_CHANNEL",
                   help="pair a model channel with a reference channel (repeatable); default: the x accelerations "
                        "both name alike")
    p.add_argument("--scenario", help="scenario when simulating a vehicle (default: the first)")
    p.add_argument("--out", help="folder for overlay plots and comparison.json (default: ./compare); replaced as "
                                 "a whole")
    p.set_defaults(func=_compare)


def _add_identify(sub) -> None:
    """``hingebody identify SPEC_OR_VEHICLE``"""
    p = sub.add_parser("identify", help="identify hinge-group scale factors against a reference (seed 001 SQP)")
    p.add_argument("spec_or_vehicle", type=Path, metavar="SPEC_OR_VEHICLE",
                   help="identification spec TOML, or a vehicle TOML file or folder (then give --reference)")
    p.add_argument("--reference", type=Path, metavar="REF",
                   help="simulate --out folder, CSV file, NHTSA EV5 folder or ISO-MME test")
    p.add_argument("--scenario", help="scenario name (default: the first in the vehicle file)")
    p.add_argument("--groups", metavar="A,B,NEW=HINGE+HINGE",
                   help="design groups (default: the vehicle's design groups); NEW=H1+H2 splits hinges into a new "
                        "group")
    p.add_argument("--map", action="append", default=[], metavar="MODEL_ACCELEROMETER=REF_CHANNEL",
                   help="pair a model accelerometer with a reference channel (repeatable)")
    p.add_argument("--variables", action="append", default=[], metavar="GROUP=KIND+KIND | auto",
                   help="the group's design variables: force (default), onset [m or rad], stretch, unloading "
                        "(repeatable); auto: the measurement chooses them among every group's kinds "
                        "(a forward selection, docs/identification.md)")
    p.add_argument("--x0", type=_x0, metavar="1 | 0.1,0.2,...",
                   help="start: one factor for all groups or one per variable")
    p.add_argument("--filter", metavar="CFC60", help="class of the objective's accelerations: CFC60 (default), "
                                                     "CFC30, CFC20, CFC10")
    p.add_argument("--starts", type=int, help="Latin-hypercube starts in addition to x0")
    p.add_argument("--global", action="store_true", dest="global_search",
                   help="explore the bounds first (spec [search]), then polish the best basins with the SQP")
    p.add_argument("--subproblem", choices=["slsqp", "trust-constr"],
                   help="the SQP's subproblem solver (default slsqp)")
    p.add_argument("--method", help=argparse.SUPPRESS)  # renamed --subproblem: refused, naming it
    p.add_argument("--workers", type=int, help="local processes (default one per core; 1 = serial)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the simulations on a Dask cluster, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--fd-step", type=float, dest="fd_step",
                   help="relative forward-difference step (default: the noise study's, else 1e-2)")
    p.add_argument("--bounds", action="append", metavar="LO,HI | LABEL=LO:HI",
                   help="bounds of every force factor, or of one variable (repeatable; an onset in m or rad); "
                        "default 0.1-2 for a force factor")
    p.add_argument("--max-sims", type=int, dest="max_sims", metavar="N",
                   help="the SQP's simulation budget per start (spec [options] MaxFunEvals; default 100 per "
                        "variable)")
    p.add_argument("--out", help="output folder (default ./identify)")
    p.add_argument("--resume", action="store_true", help="continue in --out from its history.csv without re-running")
    p.set_defaults(func=_identify)


def _add_calibrate(sub) -> None:
    """``hingebody calibrate SPEC``"""
    p = sub.add_parser("calibrate", help="calibrate a substitute on an array of variant references (seed 000)")
    p.add_argument("spec", type=Path, metavar="SPEC", help="calibration spec TOML (see docs/calibration.md)")
    p.add_argument("--out", help="output folder (default: the spec's out, else ./calibrate)")
    p.add_argument("--resume", action="store_true", help="continue in --out from its histories without re-running")
    p.set_defaults(func=_calibrate)


def _add_derive(sub) -> None:
    """``hingebody derive VEHICLE --out DIR``"""
    p = sub.add_parser("derive", help="a vehicle folder brought to a test's mass and speed")
    p.add_argument("vehicle", type=Path, help="vehicle TOML file or folder with vehicle.toml")
    p.add_argument("--out", required=True, help="the new vehicle folder; replaced as a whole")
    p.add_argument("--mass", help="total test mass, e.g. '1330 kg' (default: the test's)")
    p.add_argument("--mass-on", dest="mass_on", metavar="BODY,BODY",
                   help="bodies that carry the change, in proportion to their masses (default: the heaviest)")
    p.add_argument("--speed", help="impact speed, e.g. '50 km/h' (default: the test's; without --test: the first "
                                   "scenario's)")
    p.add_argument("--test", type=Path, metavar="EV5_OR_ISOMME",
                   help="NHTSA EV5 or ISO-MME test: its vehicle's mass and speed, a scenario named after it")
    p.set_defaults(func=_derive)


def _derive(args) -> int:
    from .derive import derive
    from .vehicle_reader import load_vehicle
    from .units import quantity
    values = {}
    for key, flag, dim in (("mass", "--mass", "mass"), ("speed", "--speed", "speed")):
        raw = getattr(args, key)
        if raw is not None:
            try:
                values[key] = quantity(raw, dim, unit_required=True)
            except ValueError as e:
                raise InputError(str(e), key=flag) from None
            if not values[key] > 0:
                raise InputError(f"must be positive, got {raw!r}", key=flag)
    on = [n.strip() for n in args.mass_on.split(",") if n.strip()] if args.mass_on else None
    out = derive(args.vehicle, args.out, mass_on=on, test=args.test, **values)
    print(load_vehicle(out).summary())
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command; exit status 0 done, 2 bad input (or disk), 3 a failed simulation, 4 an invalid
    result, 130 interrupted."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed as one line
        return int(e.code or 0)
    from .provenance import COMMAND
    token = COMMAND.set(["hingebody", *(sys.argv[1:] if argv is None else map(str, argv))])
    if args.command in ("check", "simulate", "compare", "identify", "calibrate"):
        _say_if_compiling()
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warnings
            return args.func(args)
    except InputError as e:
        print(f"hingebody: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"hingebody: simulation failed: {e}", file=sys.stderr)
        return 3
    except OSError as e:  # the disk, not the input: full, read-only, removed while running
        print(f"hingebody: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hingebody: interrupted", file=sys.stderr)
        return 130
    finally:
        COMMAND.reset(token)


def command() -> None:
    """The ``hingebody`` command: :func:`main`, then the process ends without tearing the interpreter
    down (0.2–0.3 s of module finalizers: numba's LLVM, exudyn). Every file is closed and every
    painter joined by then; the output streams are flushed here."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    command()
