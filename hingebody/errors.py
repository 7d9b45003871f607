"""The one error a user's mistake produces: where (file, row, key) and what is allowed."""

from __future__ import annotations


def _one_line(text: str) -> str:
    return text.replace("\r", "\\r").replace("\n", "\\n")


class InputError(ValueError):
    """Bad vehicle or reference input; ``str(err)`` is one line naming file, row and key."""

    def __init__(self, message: str, *, file: str | None = None, row: int | None = None,
                 key: str | None = None) -> None:
        # one line whatever the input held (a stray quote can make a CSV field span lines)
        self.file, self.row, self.key, self.message = file, row, key, _one_line(message)
        where = ":".join(p for p in (file, f"row {row}" if row is not None else None) if p)
        field = f"{key}: " if key else ""
        super().__init__(_one_line(f"{where}: {field}{message}" if where else f"{field}{message}"))


def expect(value: object, kind: type | tuple[type, ...], name: str, *, none: bool = False) -> None:
    """The Python API's type check: TypeError saying what ``name`` should be unless ``value`` is a ``kind``."""
    if isinstance(value, kind) or (none and value is None):
        return
    kinds = kind if isinstance(kind, tuple) else (kind,)
    want = " or ".join(k.__name__ for k in kinds) + (" or None" if none else "")
    shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
    raise TypeError(f"{name}: expected {want}, got {type(value).__name__} {shown}")


class InputWarning(UserWarning):
    """Input that is read but looks wrong (e.g. a table that seems cut off); one line naming the place."""


class SimulationError(RuntimeError):
    """A solve that diverged or produced NaN; the message names time and hinges."""


class SimulationWarning(UserWarning):
    """A run that finished but whose energy balance does not close: the step is too large."""


class ReaderWarning(UserWarning):
    """A reference read in part: channels that could not be read were skipped (the message says which)."""
