"""The optimisers, side by side, on a batch callable (:mod:`.base`) — no simulation inside.

- :mod:`.sqp`: seed 001's SQP from one start, a trust region over the trace model;
- :mod:`.strategies`: the registry of the global phase's strategies, by name:
  :mod:`.screen` (a Latin hypercube), :mod:`.de` (differential evolution, seed 000 §4.5),
  :mod:`.surrogate` (a radial-basis model of F, Regis & Shoemaker's MSRS);
- :mod:`.global_method`: the global method: the phase, the distinct candidates the SQP polishes, the
  basins found and the one rule that keeps the better of two results.
"""

from .base import Bound, BudgetExhausted, Point, Traces
from .de import DEOptions, evolve
from .screen import ScreenOptions
from .global_method import SearchOptions, basins, better, distinct, explore, minimize
from .sqp import Options, StartResult, solve
from .strategies import Strategy, register
from .surrogate import SurrogateOptions

__all__ = ["Bound", "BudgetExhausted", "DEOptions", "Options", "Point", "ScreenOptions", "SearchOptions",
           "StartResult", "Strategy", "SurrogateOptions", "Traces", "basins", "better", "distinct", "evolve",
           "explore", "minimize", "register", "solve"]
