"""Identification (seed 001, GCM3 SQP): scale hinge-group curves until the model matches a reference.

``hingebody.identify(problem, ...)`` runs it (this module is callable); the pieces:
:mod:`.problem` (design groups, reference on the model grid, constraints), :mod:`.objective`
(Eq. 2.1/3.1), :mod:`.optimise` (SLSQP/trust-constr, parallel forward differences),
:mod:`.evaluate` (tasks, executors, cache), :mod:`.checkpoint` (CSV/JSON, resume),
:mod:`.identifiability`, :mod:`.report` and :mod:`.spec` (the TOML spec of the CLI); seed 000's
objectives (:mod:`.hybrid`), differential evolution (:mod:`.evolve`) and multi-model
calibration (:mod:`.variants`, :mod:`.calrun`, :mod:`.calreport`, :mod:`.calspec`).
It sits on top of CrashModel and metrics; nothing below imports it.
"""

from __future__ import annotations

import sys
import types

from .variants import Calibration, Variant, latin_hypercube
from .calrun import calibrate
from .calspec import load_calibration
from .optimisers import DEOptions, Options, SearchOptions, evolve
from .problem import Constraint, Problem, make_problem, split_groups
from .run import identify
from .spec import load_spec, problem_from_spec


class _CallableModule(types.ModuleType):
    def __call__(self, problem, **kwargs):
        return identify(problem, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

__all__ = ["Calibration", "Constraint", "DEOptions", "Options", "SearchOptions", "Variant", "calibrate", "evolve",
           "latin_hypercube", "load_calibration", "Problem", "identify", "load_spec", "make_problem",
           "problem_from_spec",
           "split_groups"]
