"""Identification (seed 001, GCM3 SQP): scale hinge-group curves until the model matches a reference.

:func:`identify` runs it; the pieces: :mod:`.problem` (design groups, the reference on the model
grid, constraints), :mod:`.objective_l1` (Eq. 2.1/3.1, the level the reference's noise explains),
:mod:`.objective_normalised` (seed 000's normalised and hybrid objectives), :mod:`.optimisers` (the SQP, the
registry of global strategies, the global method on a batch callable), :mod:`.evaluate` (tasks,
executors, cache, the bridge to the optimisers), :mod:`.checkpoint` (CSV/JSON, resume),
:mod:`.identifiability`, :mod:`.report`,
:mod:`.spec_rules` and :mod:`.spec_reader` (the TOML spec of the CLI), :mod:`.procedure` (the run),
:mod:`.selection` (variables chosen by the measurement), :mod:`.cases` (several tests at once,
on :mod:`.arrays`, the models-as-one that calibration shares). It sits on top
of CrashModel and metrics; nothing below imports it, and calibration (:mod:`hingebody.calibration`)
builds on it.
"""

from __future__ import annotations

from .optimisers import DEOptions, Options, ScreenOptions, SearchOptions, SurrogateOptions, evolve, register
from .problem import Constraint, Problem, make_problem, split_groups
from .cases import Cases, identify_cases
from .procedure import identify
from .selection import SelectOptions, candidates
from .spec_reader import load_spec, problem_from_spec

__all__ = ["Cases", "Constraint", "DEOptions", "Options", "Problem", "ScreenOptions", "SearchOptions", "SelectOptions",
           "SurrogateOptions", "candidates", "evolve", "identify", "identify_cases", "load_spec", "make_problem",
           "problem_from_spec", "register", "split_groups"]
