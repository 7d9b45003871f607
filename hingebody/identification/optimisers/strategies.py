"""The global phase's strategies by name: the one registry that identification and calibration read.

A strategy is a name, an options dataclass (its settings, with a ``check()`` that raises
ValueError) and a function on the batch callable::

    run(batch, lower, upper, x0, options, *, seed, round, on_generation) -> OptimizeResult

``batch(points) -> [(f, max violation), …]`` evaluates a batch at once (in parallel, for a
simulation); the result has ``x``, ``fun`` and ``maxcv`` of the best point, ``nit`` and
``message``. ``round`` (0 first) asks for the phase with ``2**round`` times its budget, retracing
the shorter one; ``on_generation(row)`` gets {"iteration", "x", "f", "max violation",
"elapsed [s]"} of the best point so far. A strategy must depend only on the values returned
(and ``seed``): then ``--resume`` replays its path from the history, bit for bit.

Adding one is one file that registers it, and one line in docs/identification.md::

    @dataclass  # dataclasses.dataclass, field
    class MyOptions:
        points: int = field(default=100, metadata={"range": (1, 100_000)})
        def check(self) -> None: ...

    @register("mine", MyOptions)
    def mine(batch, lower, upper, x0, options, *, seed=0, round=0, on_generation=None): ...

Then ``[search] strategy = "mine"`` (its options as further ``[search]`` keys), calibration's
``strategy = "mine"`` (its options in a ``[mine]`` table), and the API's
``SearchOptions(strategy="mine")`` or ``SearchOptions(strategy=MyOptions(points=50))`` select it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Strategy:
    """A registered strategy: its name, options class and function (:mod:`.strategies`)."""

    name: str
    options: type
    run: Callable[..., Any]


REGISTRY: dict[str, Strategy] = {}


def register(name: str, options: type) -> Callable:
    """Register the decorated function as strategy ``name`` with options dataclass ``options``."""
    if not dataclasses.is_dataclass(options) or not callable(getattr(options, "check", None)):
        raise TypeError(f"strategy {name!r}: options must be a dataclass with a check() method")

    def decorate(run: Callable) -> Callable:
        REGISTRY[name] = Strategy(name, options, run)
        return run
    return decorate


def names() -> tuple[str, ...]:
    """The names of the registered strategies, in the order they were registered."""
    return tuple(REGISTRY)


def strategy(name: str) -> Strategy:
    """The strategy registered as ``name``; ValueError listing the registered ones."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"strategy {name!r} is not registered; allowed: {', '.join(REGISTRY)}") from None


def of(options: object) -> Strategy:
    """The strategy whose options class ``options`` is an instance of."""
    for s in REGISTRY.values():
        if type(options) is s.options:
            return s
    raise ValueError(f"{type(options).__name__} is not a registered strategy's options; allowed: "
                     + ", ".join(s.options.__name__ for s in REGISTRY.values()))


def fields(name: str) -> dict[str, tuple[Any, Mapping]]:
    """A strategy's settings as a spec writes them, {spec name: (default, metadata)}: the dataclass
    fields, under the names its ``SPEC_NAMES`` ({spec name: field}) gives them; a field's metadata
    may give its ``range`` (lo, hi) and ``above`` (lo excluded), which the spec's check reads."""
    cls = strategy(name).options
    spelled = {f: k for k, f in getattr(cls, "SPEC_NAMES", {}).items()}
    return {spelled.get(f.name, f.name): (getattr(cls(), f.name), f.metadata) for f in dataclasses.fields(cls)}


def options_from(name: str, values: Mapping[str, Any], base: Any = None) -> Any:
    """Strategy ``name``'s options from checked ``{spec name: value}`` (:func:`fields`) over ``base``
    (default: its options' defaults), checked."""
    cls = strategy(name).options
    spec_names = getattr(cls, "SPEC_NAMES", {})
    out: Any = dataclasses.replace(base if base is not None else cls(),
                              **{spec_names.get(k, k): v for k, v in values.items()})
    out.check()
    return out
