"""hingebody: 3-D plastic-hinge multibody vehicle crash models and their identification."""

from importlib import import_module

__version__ = "0.1.0"

# name -> module; imported on first use, so `hingebody check` and `simulate` start without loading
# what they do not need (scipy.signal alone takes about half a second), and data and law code work
# without exudyn
_LAZY = {
    "InputError": "errors", "ReaderWarning": "errors", "SimulationError": "errors", "SimulationWarning": "errors",
    "Curve": "laws", "HingeLaw": "laws", "LawBank": "laws", "run_history": "laws",
    "compare": "metrics", "CrashResult": "result", "load_vehicle": "vehicle_reader", "assert_matches": "testing",
    "Trace": "trace", "from_result": "readers", "read_csv": "readers", "read_ev5": "readers",
    "read_isomme": "readers", "read_reference": "readers", "read_run": "readers", "Vehicle": "vehicle",
    "CrashModel": "engine", "simulate": "engine",
    "identify": "identification", "make_problem": "identification", "calibrate": "calibration",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hingebody' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [
    "CrashModel",
    "CrashResult",
    "Curve",
    "HingeLaw",
    "InputError",
    "LawBank",
    "ReaderWarning",
    "SimulationError",
    "SimulationWarning",
    "Trace",
    "Vehicle",
    "__version__",
    "assert_matches",
    "calibrate",
    "compare",
    "from_result",
    "identify",
    "load_vehicle",
    "make_problem",
    "read_csv",
    "read_ev5",
    "read_isomme",
    "read_reference",
    "read_run",
    "run_history",
    "simulate",
]
