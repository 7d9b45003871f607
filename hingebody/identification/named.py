"""The result of an identification or a calibration, as scipy reports one: ``x`` an array."""

from __future__ import annotations

import numpy as np
from scipy.optimize import OptimizeResult

from .parameters import Parameters


class NamedResult(OptimizeResult):
    """:class:`scipy.optimize.OptimizeResult` with ``x`` and ``x0`` arrays in the order of ``names``
    (the problem's variables: groups, ``group.onset``, …), and ``x_dict`` / ``x0_dict`` naming them;
    ``params`` (:class:`.parameters.Parameters`, lmfit's shape) holds each variable's identified value,
    start, bounds and standard error, and ``x`` / ``x0`` are read from it. ``result.json`` keeps ``x``
    and ``x0`` as {name: value} and ``params`` as {name: {value, min, max, stderr, …}}; nested records
    (starts, basins, iterations) name their factors too.

    Examples
    --------
    >>> res = NamedResult.of({"body": 0.6, "frame": 1.4}, {"body": 1.0, "frame": 1.0}, fun=0.03)
    >>> res.x, res.names, res.x_dict["frame"]
    (array([0.6, 1.4]), ['body', 'frame'], 1.4)
    """

    @classmethod
    def of(cls, x: dict[str, float], x0: dict[str, float], **fields) -> NamedResult:
        """The result of named ``x`` and ``x0``."""
        names = list(x)
        return cls(x=np.array([x[n] for n in names], dtype=float), x0=np.array([x0[n] for n in names], dtype=float),
                   names=names, **fields)

    @classmethod
    def fitted(cls, params: Parameters, **fields) -> NamedResult:
        """The result of fitted ``params`` (:meth:`.parameters.Parameters.fitted`): ``x`` their values,
        ``x0`` their starts."""
        starts = {n: p.value if p.init_value is None else p.init_value for n, p in params.items()}
        return cls.of(params.valuesdict(), starts, params=params, **fields)

    @property
    def x_dict(self) -> dict[str, float]:
        """``x`` by variable name."""
        return dict(zip(self["names"], map(float, self["x"])))

    @property
    def x0_dict(self) -> dict[str, float]:
        """``x0`` by variable name."""
        return dict(zip(self["names"], map(float, self["x0"])))

    def to_json(self) -> dict:
        """The result as ``result.json`` holds it: ``x`` and ``x0`` as {name: value}, no ``names``."""
        out = {k: v for k, v in self.items() if k != "names"}
        return out | {"x": self.x_dict, "x0": self.x0_dict} | (
            {"params": self["params"].to_json()} if "params" in self else {})
