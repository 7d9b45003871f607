"""The optimisers, side by side, on a batch callable (:mod:`.base`) — no simulation inside.

- :mod:`.sqp`: seed 001's SQP from one start, a trust region over the trace model;
- :mod:`.de`: differential evolution (seed 000 §4.5);
- :mod:`.surrogate`: a global phase on a radial-basis model of F (Regis & Shoemaker's MSRS);
- :mod:`.search`: the global phase (a Latin-hypercube screen, DE or the surrogate), the
  distinct candidates the SQP polishes, the basins found and the one rule that keeps the
  better of two results.
"""

from .base import Bound, BudgetExhausted, Point, Traces
from .de import DEOptions, evolve
from .search import SearchOptions, basins, better, distinct, explore, minimize
from .sqp import Options, StartResult, solve

__all__ = ["Bound", "BudgetExhausted", "DEOptions", "Options", "Point", "SearchOptions", "StartResult", "Traces",
           "basins", "better", "distinct", "evolve", "explore", "minimize", "solve"]
