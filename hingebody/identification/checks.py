"""The checks every value of a spec, a flag or an options object goes through: a number in a
range, an integer; a value that does not fit raises :class:`Bad` saying what is allowed.
:mod:`.spec_rules` builds the spec's sections from them, the optimiser's ``Options`` checks itself
with them, so that a rule is written once."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

Check = Callable[[object], Any]  # returns the value checked (and converted)


class Bad(ValueError):
    """A value that does not fit its key; ``path`` the keys below the one being checked."""

    def __init__(self, message: str, path: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.message, self.path = message, path


def _show(v: object) -> str:
    """A value as the spec writes it (true, not True), cut to 60 characters."""
    text = str(v).lower() if isinstance(v, bool) else repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def integer(lo: int = 0, hi: int = 2 ** 31 - 1) -> Check:
    """An integer (not a bool, not 1.5) in [lo, hi]."""
    allowed = f"an integer from {lo} to {hi}" if hi < 2 ** 31 - 1 else f"an integer >= {lo}"

    def check(v: object) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise Bad(f"{_show(v)} is not an integer; allowed: {allowed}")
        if not lo <= v <= hi:
            raise Bad(f"{v} is out of range; allowed: {allowed}")
        return int(v)
    return check


def number(lo: float = -math.inf, hi: float = math.inf, *, above: bool = False, below: bool = False) -> Check:
    """A finite number (int or float, not a bool) from ``lo`` to ``hi``; ``above``/``below``
    exclude the ends."""
    ends = [f"{'>' if above else '>='} {lo:g}" if lo > -math.inf else "",
            f"{'<' if below else '<='} {hi:g}" if hi < math.inf else ""]
    allowed = "a finite number" + (" " + " and ".join(e for e in ends if e) if any(ends) else "")

    def check(v: object) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise Bad(f"{_show(v)} is not a number; allowed: {allowed}")
        f = float(v)
        if not (math.isfinite(f) and (lo < f if above else lo <= f) and (f < hi if below else f <= hi)):
            raise Bad(f"{_show(v)} is out of range; allowed: {allowed}")
        return f
    return check
