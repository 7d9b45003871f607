"""The design variables as lmfit shapes them: a :class:`Parameter` (value, bounds, the FD step, the
standard error after the fit) and :class:`Parameters`, the ordered set a problem, a result and
``result.json`` read.

Values and bounds are in the user's units: a factor, an onset in m or rad (:mod:`.variables`);
the optimisers' arrays (:attr:`Parameters.lower`, ``upper``, :meth:`Parameters.inner`) are in theirs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..laws import Variation
from .variables import Variable, inner, outer


@dataclass(frozen=True)
class Parameter:
    """One design variable of an identification.

    Attributes
    ----------
    name : str
        Its label: the group for a force factor, else ``group.kind`` (``"frame.onset"``).
    value : float
        In a problem the raw model's (factor 1, onset 0), where :func:`.identify` starts by default;
        in a result the identified value.
    min, max : float
        The bounds.
    group, kind : str
        The hinge group and the kind of variable: force, onset [m or rad], stretch or unloading.
    fd_step : float
        The relative forward-difference step of its gradient (in the optimiser's units).
    stderr : float or None
        After an identification: the Gauss–Newton standard error from the acceleration residuals
        (the quantity F measures, :mod:`.identifiability`); None before, or where the Jacobian is
        singular (inf).
    init_value : float or None
        After an identification: the start the best point was reached from.
    """

    name: str
    value: float
    min: float
    max: float
    group: str
    kind: str = "force"
    fd_step: float = 1e-2
    stderr: float | None = None
    init_value: float | None = None

    @property
    def variable(self) -> Variable:
        """The group and kind as the laws read them."""
        return Variable(self.group, self.kind)


class Parameters(dict[str, Parameter]):
    """The design variables by name, in the problem's order (lmfit's ``Parameters``).

    Examples
    --------
    >>> from hingebody.identification.variables import Variable
    >>> p = Parameters.of([Variable("frame"), Variable("frame", "onset")], [0.1, -0.03125], [2.0, 0.05],
    ...                   [0.01, 0.01])
    >>> list(p), p["frame.onset"].min, p.lower.tolist(), p.valuesdict()
    (['frame', 'frame.onset'], -0.03125, [0.1, 0.5], {'frame': 1.0, 'frame.onset': 0.0})
    """

    @classmethod
    def of(cls, variables: list[Variable], lower, upper, steps) -> Parameters:
        """The parameters of ``variables`` at the raw model's values, bounds in the user's units."""
        neutral = Variation()  # the raw model's value of every kind
        return cls((v.label, Parameter(v.label, getattr(neutral, v.kind), float(lo), float(hi), v.group, v.kind,
                                       float(s)))
                   for v, lo, hi, s in zip(variables, lower, upper, steps))

    @property
    def variables(self) -> list[Variable]:
        """The group and kind of each, in order."""
        return [p.variable for p in self.values()]

    @property
    def lower(self) -> np.ndarray:
        """The lower bounds in the optimiser's units."""
        return inner(self.variables, [p.min for p in self.values()])

    @property
    def upper(self) -> np.ndarray:
        """The upper bounds in the optimiser's units."""
        return inner(self.variables, [p.max for p in self.values()])

    @property
    def steps(self) -> np.ndarray:
        """The relative FD step of each."""
        return np.array([p.fd_step for p in self.values()])

    def valuesdict(self) -> dict[str, float]:
        """{name: value}."""
        return {n: p.value for n, p in self.items()}

    def inner(self) -> np.ndarray:
        """The values in the optimiser's units."""
        return inner(self.variables, [p.value for p in self.values()])

    def subset(self, names: list[str]) -> Parameters:
        """Those of ``names``, in that order."""
        return Parameters((n, self[n]) for n in names)

    def fitted(self, x, x0, stderr: dict[str, float] | None = None) -> Parameters:
        """A copy at the identified ``x`` from the start ``x0`` (optimiser's units), with the standard
        errors by name (user's units)."""
        best, start = outer(self.variables, x), outer(self.variables, x0)
        return Parameters((n, replace(p, value=b, init_value=s, stderr=None if stderr is None else stderr.get(n)))
                          for (n, p), b, s in zip(self.items(), best, start))

    def to_json(self) -> dict[str, dict]:
        """{name: {value, min, max, kind, group, fd step, stderr, init value}}, as ``result.json`` holds it."""
        return {n: {"value": p.value, "min": p.min, "max": p.max, "kind": p.kind, "group": p.group,
                    "fd step (relative)": p.fd_step, "stderr": p.stderr, "init value": p.init_value}
                for n, p in self.items()}

    def pretty_print(self) -> None:
        """Print :meth:`pretty` (lmfit's name)."""
        print(self.pretty())

    def pretty(self) -> str:
        """A table for a person: name, value, min, max, stderr, init value and kind of each."""
        rows = [("name", "value", "min", "max", "stderr", "init value", "kind")]
        for n, p in self.items():
            rows.append((n, f"{p.value:.6g}", f"{p.min:g}", f"{p.max:g}",
                         "" if p.stderr is None else f"{p.stderr:.3g}",
                         "" if p.init_value is None else f"{p.init_value:.6g}", p.kind))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
