"""What a run is compared with: the reference of each accelerometer on the model's grid, and constraints.

The reference of each accelerometer is reduced once to three arrays on the model's
output grid over the common window (seed 001 §2.1): acceleration CFC60 [m/s²],
velocity and displacement CFC180 [m/s, m], filtered exactly as the model's own
channels are. A reference that has only an acceleration channel (a crash test)
gets its velocity and displacement by integration from the impact speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import signals
from ..errors import InputError
from ..metrics import pick_channel
from ..trace import Trace
from ..units import G0
from ..vehicle import Scenario

SMOOTHING = 0.02  # ε of the optimiser's rounded |r|: this fraction of the reference's RMS acceleration
CONSTRAINT_KINDS = ("velocity error", "displacement error", "peak acceleration [g]", "dynamic crush [m]")


@dataclass(frozen=True)
class Target:
    """One accelerometer's reference on the model grid: ``index`` selects the model samples of
    the common window; ``acc`` [m/s²] CFC60 (or the objective's ``cfc``), ``vel`` [m/s] and ``disp``
    [m] CFC180."""

    accelerometer: str
    reference: str  # the reference channel (or channel prefix) it came from
    index: np.ndarray
    acc: np.ndarray
    vel: np.ndarray
    disp: np.ndarray
    derived: bool  # velocity and displacement integrated from the reference acceleration
    cfc: int = 60  # the class of ``acc`` (the objective's; seed 001's CFC60 by default)
    acc60: np.ndarray | None = None  # the reference at CFC60 where ``cfc`` is another class (for the ratings)

    @property
    def standard(self) -> np.ndarray:
        """The reference acceleration at CFC60 [m/s²], as crash signals are rated."""
        return self.acc if self.acc60 is None else self.acc60

    @property
    def smoothing(self) -> float:
        """ε [m/s²] of the optimiser's rounded |r| (:func:`.objective_l1.smoothed`)."""
        return SMOOTHING * float(np.sqrt(np.mean(np.square(self.acc))))


@dataclass(frozen=True)
class Constraint:
    """``lower <= value <= upper`` of one accelerometer's measure (``kind`` in CONSTRAINT_KINDS);
    a bound of "raw" is replaced by the raw model's own value when the problem is solved."""

    kind: str
    accelerometer: str
    lower: float | str | None = None
    upper: float | str | None = None

    @property
    def name(self) -> str:
        """The measure it bounds, ``"KIND: ACCELEROMETER"`` (a key of the run's measures)."""
        return f"{self.kind}: {self.accelerometer}"


def model_time(scenario: Scenario) -> np.ndarray:
    """The output grid a :class:`~hingebody.engine.CrashModel` run records (``CrashResult.time``)."""
    n_steps = round(scenario.duration / scenario.step)
    every = max(round(1.0 / (scenario.sample_rate * scenario.step)), 1)
    return scenario.step * np.arange(0, n_steps + 1, every)


def _is_hingebody_run(tr: Trace) -> bool:
    """Channels of a ``hingebody simulate --out`` folder: velocities/displacements are CFC180 already."""
    return tr.source.get("vehicle") is not None or tr.source.get("format") == "CrashResult"


def _find(traces: dict[str, Trace], names: list[str]) -> Trace | None:
    for n in names:
        if n in traces:
            return traces[n]
    return None


def _filtered(tr: Trace, cfc: int) -> Trace:
    """SI, model frame, valid part, filtered with CFC ``cfc`` unless it carries that class or a lower
    one already."""
    tr = tr.valid().to_si().in_model_frame()
    if tr.filter_class is None and not (cfc == 180 and _is_hingebody_run(tr) and tr.quantity != "acceleration"):
        tr = tr.filtered(cfc)
    elif tr.cfc is not None and cfc < tr.cfc:
        tr = tr.filtered(cfc)
    return tr


def model_acceleration(result, target: Target, cfc: int | None = None) -> np.ndarray:
    """The model's acceleration [m/s²] at class ``cfc`` (default the target's) on its samples: the
    CFC60 channel, or the unfiltered one filtered at the class as a reference trace is
    (:meth:`.Trace.filtered`)."""
    a, cfc = target.accelerometer, cfc or target.cfc
    if cfc == 60:
        return np.asarray(result[f"{a}: acceleration x CFC60 [g]"])[target.index] * G0
    raw = np.asarray(result[f"{a}: acceleration x [g]"]) * G0
    return signals.cfc_filter(raw, float(result.time[1] - result.time[0]), cfc)[target.index]


def _derive(acc: Trace, v0: float) -> tuple[Trace, Trace]:
    """Velocity and displacement [m/s, m] CFC180 from an acceleration trace and the impact speed."""
    a = acc.valid().to_si()
    t = a.time
    v = signals.integrate(a.values, a.dt, v0)
    d = signals.integrate(v, a.dt)
    if t[0] < 0:
        d = d - np.interp(0.0, t, d)
    mk: dict[str, Any] = {"sample_rate": a.sample_rate, "source": dict(a.source), "valid_until": None}
    vel = Trace(f"{a.name} (integrated)", "velocity", "m/s", t, v, **mk).filtered(180)
    disp = Trace(f"{a.name} (integrated twice)", "displacement", "m", t, d, **mk).filtered(180)
    return vel, disp


def make_target(accelerometer: str, reference: dict[str, Trace], channel: str | None, t_model: np.ndarray,
                v0: float, cfc: int = 60) -> Target:
    """The reference of one model accelerometer: by name (a simulate folder's ``NAME: acceleration x
    CFC60``, ``NAME: velocity x``, ``NAME: displacement x``) or, with ``channel``, one mapped
    acceleration channel (EV5 number, ISO-MME code or name) whose velocity and displacement are
    integrated from ``v0`` (the reference's own impact speed when it records one). ``cfc``: the
    class of the objective's accelerations (60, or a lower one for a real test)."""
    vel = disp = None
    if channel is None:
        acc = _find(reference, [f"{accelerometer}: acceleration x CFC60", f"{accelerometer}: acceleration x"])
        if acc is None:
            raise InputError(f"the reference has no channel '{accelerometer}: acceleration x'; map one with "
                             f"--map {accelerometer}=CHANNEL", key=accelerometer)
        vel = _find(reference, [f"{accelerometer}: velocity x"])
        disp = _find(reference, [f"{accelerometer}: displacement x"])
        label = accelerometer
    else:
        acc = pick_channel(reference, channel, "reference")
        label = acc.name
    if acc.quantity != "acceleration":
        raise InputError(f"reference channel {acc.name!r} is a {acc.quantity}; map an acceleration channel",
                         key=accelerometer)
    derived = vel is None or disp is None
    if vel is None or disp is None:
        vel, disp = _derive(acc, float(acc.source.get("impact speed [m/s]") or v0))
    raw = _find(reference, [f"{accelerometer}: acceleration x"]) if channel is None else None
    low = _filtered(raw or acc, cfc) if cfc != 60 else None  # the unfiltered channel where there is one
    acc, vel, disp = _filtered(acc, 60), _filtered(vel, 180), _filtered(disp, 180)
    start = max(t_model[0], acc.time[0], vel.time[0], disp.time[0])
    end = min(t_model[-1], acc.time[-1], vel.time[-1], disp.time[-1])
    eps = 1e-9
    index = np.flatnonzero((t_model >= start - eps) & (t_model <= end + eps))
    if index.size < 10:
        raise InputError(f"model (0 to {t_model[-1]:g} s) and reference ({acc.time[0]:g} to {acc.time[-1]:g} s) "
                         "share fewer than 10 samples", key=accelerometer)
    t = t_model[index]
    a60 = np.interp(t, acc.time, acc.values)
    return Target(accelerometer, label, index, a60 if low is None else np.interp(t, low.time, low.values),
                  np.interp(t, vel.time, vel.values), np.interp(t, disp.time, disp.values), derived, cfc,
                  None if low is None else a60)
