"""The response of one crash: plain numpy data, picklable, with units in the channel names.

:func:`build_result` turns the raw solver traces into channels, energies and
pulse figures; it is numpy only (the exudyn side is :mod:`hingebody.engine`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import signals
from .errors import SimulationWarning
from .laws import LawBank
from .units import G0
from .vehicle import Scenario, Vehicle

if TYPE_CHECKING:
    from .barriers import Placed


FULL_WALL = {"type": "rigid_wall", "description": "full-width rigid wall"}  # a scenario without a barrier


CRUSH = "CoG displacement x"  # the car's CoG travel along x from t = 0: the force–crush chart's abscissa
BARRIER_CHANNELS = ("barrier force [N]", f"{CRUSH} [m]")  # what a barrier-force chart draws of a run


@dataclass
class RawRun:
    """Traces at every solver step, as the engine recorded them."""

    time: np.ndarray
    body_ke: np.ndarray  # (n, bodies)
    body_pos: np.ndarray  # (n, bodies, 3)
    force: np.ndarray  # (n, dofs) total spring force incl. damping
    disp: np.ndarray  # (n, dofs) deformation
    vel: np.ndarray  # (n, dofs) deformation rate
    acc_global: np.ndarray  # (n, accelerometers, 3)
    acc_local: np.ndarray
    acc_pos: np.ndarray
    acc_vel: np.ndarray
    acc_vel_local: np.ndarray
    contact_pos: np.ndarray  # (n, contacts, 3)
    plastic_offset: np.ndarray  # (n, dofs) state committed after each sample
    damping_applied: np.ndarray  # (n, dofs) viscous coefficient in force at each sample
    structural: np.ndarray  # (dofs,) structural damping coefficients of the run
    broken: np.ndarray
    scale: np.ndarray
    wall_time: float
    cpu_time: float
    steps: int
    update_time: float  # of cpu_time, in the Python hinge state update [s]
    solver_stats: dict  # Newton iterations, Jacobian updates, repeated solves
    body_mass: np.ndarray  # (bodies,) incl. the engine's auxiliary bodies [kg]
    pose_time: np.ndarray  # (poses,) times of the recorded body poses [s]
    pose_pos: np.ndarray  # (poses, vehicle bodies, 3) CoG positions [m]
    pose_rot: np.ndarray  # (poses, vehicle bodies, 3, 3) rotation matrices
    pose_vel: np.ndarray  # (poses, vehicle bodies, 3) CoG velocities [m/s]
    friction: np.ndarray | None = None  # (n, contacts) Coulomb friction force on a fixed barrier [N]
    friction_power: np.ndarray | None = None  # (n, contacts) its dissipated power [W]


@dataclass
class CrashResult:
    """One crash, as :meth:`CrashModel.run` returns it.

    Attributes
    ----------
    vehicle : str
        The vehicle's name.
    barrier : dict
        What it met: ``"type"``, ``"description"`` and, for a fixed barrier, its ``"outline"``.
    scenario : dict
        The scenario it ran (name, speed, duration, step, sample rate …).
    scales : dict of str to float
        The group factors of the run.
    variations : dict
        Per group whose laws the run changed (:class:`~hingebody.laws.Variation`): its onset
        [m or rad], stretch and unloading factor.
    time : ndarray
        The output grid [s]; ``result["time [s]"]`` too.
    channels : dict of str to ndarray
        Accelerometer, barrier and energy traces on ``time``, named with their units:
        ``result["B_pillar_bot: acceleration x CFC60 [g]"]`` reads one.
    hinges : dict
        Per hinge DOF: deformation, rate, force and energies on ``time``.
    cells : ndarray
        Load-cell wall forces [N], shape (samples, rows, columns).
    pulse : dict
        Per accelerometer: peak CFC60 [g], Δv, time to zero velocity [s], dynamic crush [m],
        rebound velocity [m/s], OLC [g].
    summary : dict
        The run's figures: energy balance error, barrier peak, load-path shares, broken hinges,
        steps and timings.
    poses : dict
        Body positions, rotations and velocities over time, for the pictures.
    """

    vehicle: str
    scenario: dict
    scales: dict[str, float]
    time: np.ndarray
    channels: dict[str, np.ndarray]
    hinges: dict[str, dict[str, np.ndarray]]
    cells: np.ndarray  # (n, rows, cols) wall cell forces [N]
    pulse: dict[str, dict[str, float]]
    summary: dict = field(default_factory=dict)
    # "time [s]", "position [m]", "rotation", "velocity [m/s]"
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    variations: dict[str, dict[str, float]] = field(default_factory=dict)
    # what the car met: "type", "description", and for a fixed barrier its "outline" at t = 0 per view
    # ("side": (x, z), "top": (x, y) polygons [m]), for the drawings
    barrier: dict = field(default_factory=lambda: dict(FULL_WALL))

    def __getitem__(self, key: str) -> np.ndarray:
        """A channel by its name with its unit; without the unit, when one channel has that name."""
        if key in ("time [s]", "time"):
            return self.time
        if key in self.channels or not isinstance(key, str):
            return self.channels[key]
        same = [n for n in self.channels if n.rsplit(" [", 1)[0] == key]
        if len(same) == 1:
            return self.channels[same[0]]
        near = same or [n for n in self.channels if n.startswith(key.split(":")[0] + ":")][:12]
        raise KeyError(f"no channel {key!r}; channels are named with their units, e.g. "
                       f"{', '.join(map(repr, near or list(self.channels)[:6]))}")

    def keys(self) -> list[str]:
        """The names it can be indexed with: ``"time [s]"``, then the channels, each with its unit."""
        return ["time [s]", *self.channels]

    def to_pandas(self):
        """The channels as a :class:`pandas.DataFrame`, index ``"time [s]"``, columns named with
        their units as in ``traces.csv``. Needs pandas (``pip install 'hingebody[pandas]'``).

        Examples
        --------
        >>> df = simulate(load_vehicle("vehicles/gcm")).to_pandas()  # doctest: +SKIP
        >>> df["B_pillar_bot: acceleration x CFC60 [g]"].min()  # doctest: +SKIP
        """
        from .trace import pandas
        pd = pandas()
        return pd.DataFrame(self.channels, index=pd.Index(self.time, name="time [s]"))

    @property
    def cell_impulse(self) -> np.ndarray:
        """Wall impulse per load cell [N*s], rows from the bottom, columns from -y to +y."""
        return np.trapezoid(self.cells, self.time, axis=0)

    def acceleration(self, sensor: str, axis: str = "x", cfc: int | None = 60) -> np.ndarray:
        """Acceleration [g]; axis 'x' is global travel, 'local x/y/z' the body's axes."""
        return self.channels[f"{sensor}: acceleration {axis}{f' CFC{cfc}' if cfc else ''} [g]"]


BALANCE_WARNING = 0.01  # energy balance error (fraction of E_kin,0) that earns a warning
PRE_IMPACT = 0.05  # [s] of steady pre-impact motion prepended before filtering


def _filtered(trace: np.ndarray, dt: float, cfc: int, slope: float = 0.0, keep_pre: bool = False) -> np.ndarray:
    """CFC filter with the pre-impact history prepended (constant value plus ``slope``·t),
    as a crash test records it before t = 0, so the filter has no start-up error."""
    n = int(round(PRE_IMPACT / dt))
    before = trace[0] + slope * dt * np.arange(-n, 0)
    y = signals.cfc_filter(np.concatenate([before, trace]), dt, cfc)
    return y if keep_pre else y[n:]


def _cumwork(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    w = np.zeros_like(f)
    w[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(x, axis=0), axis=0)
    return w


def _elastic_traces(bank: LawBank, raw: RawRun) -> tuple[np.ndarray, np.ndarray]:
    """Stored elastic energy and broken flags at every sample's committed state."""
    m = raw.disp.shape[1]
    xp_before = np.vstack([np.zeros((1, m)), raw.plastic_offset[:-1]])
    br_before = np.vstack([np.zeros((1, m), dtype=bool), raw.broken[:-1]])
    xp_after, br_after = raw.plastic_offset.copy(), raw.broken.copy()
    # the last sample is not committed by the solver; commit it here
    over = bank.structural(raw.disp[-1], raw.vel[-1], br_before[-1], raw.scale, raw.structural)
    xp_after[-1], br_after[-1] = bank.commit(raw.disp[-1], xp_before[-1], br_before[-1], over)
    return bank.elastic_energy(raw.disp, xp_after, br_after) * raw.scale, br_after


def _cells(vehicle: Vehicle, sc: Scenario, raw: RawRun, barrier: Placed | None = None,
           ) -> tuple[np.ndarray, np.ndarray]:
    """The contact forces binned into the load cells of the barrier's face (behind a honeycomb: the
    wall it stands on), by where each contact meets it; and what falls outside the grid."""
    rows, cols = sc.cells
    h, w = sc.cell_size
    y0, z0 = sc.cell_origin
    n = len(raw.time)
    contact_force = raw.force[:, -len(vehicle.contacts):] if vehicle.contacts else np.zeros((n, 0))
    grid = np.zeros((n, rows, cols))
    outside = np.zeros(n)
    if barrier is None or barrier.barrier.default:
        lateral, z = raw.contact_pos[..., 1], raw.contact_pos[..., 2]
    else:
        lateral, z = barrier.cells(raw.contact_pos)
    col = np.floor((lateral - (y0 - cols * w / 2)) / w).astype(int)
    row = np.floor((z - z0) / h).astype(int)
    inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    for k in range(contact_force.shape[1]):
        idx = np.flatnonzero(inside[:, k])
        np.add.at(grid, (idx, row[idx, k], col[idx, k]), contact_force[idx, k])
        outside += np.where(inside[:, k], 0.0, contact_force[:, k])
    return grid, outside


def _cell_edges(sc: Scenario) -> dict[str, list[float]]:
    """The load cells' edges across the barrier's face (y, from -y) and up it (z) [mm], as :func:`_cells` bins."""
    rows, cols = sc.cells
    h, w = sc.cell_size
    y0, z0 = sc.cell_origin
    return {"y": [1e3 * (y0 - cols * w / 2 + i * w) for i in range(cols + 1)],
            "z": [1e3 * (z0 + i * h) for i in range(rows + 1)]}


def _impulse_shares(vehicle: Vehicle, dofs: list, raw: RawRun, dt: float) -> dict[str, float]:
    """Share of the wall impulse carried by each contact group (load path) [%]."""
    idx = [i for i, d in enumerate(dofs) if d.contact]
    impulse = np.sum(0.5 * (raw.force[1:, idx] + raw.force[:-1, idx]), axis=0) * dt
    total = impulse.sum()
    shares: dict[str, float] = {}
    for i, j in enumerate(idx):
        shares[dofs[j].group] = shares.get(dofs[j].group, 0.0) + (100 * impulse[i] / total if total > 0 else 0.0)
    return shares


def build_result(vehicle: Vehicle, sc: Scenario, dofs: list, bank: LawBank, wall_x: float,
                 raw: RawRun, *, placed: Placed | None = None, own: Vehicle | None = None) -> CrashResult:
    """The CrashResult of a run's recorded states: channels, hinge traces, energies, pulse figures.
    With a moving barrier or a second car, ``vehicle`` holds its bodies and accelerometers too (their
    channels in its own frame: x its travel direction) and ``own`` is the car itself."""
    own = own or vehicle
    dt = sc.step
    every = max(int(round(1.0 / (sc.sample_rate * dt))), 1)
    out = slice(0, None, every)
    frames = {}
    if placed is not None and placed.bodies:
        frames = {a.name: (placed.heading, placed.barrier.speed) for a in placed.accelerometers}
    ch = _accelerometer_channels(vehicle, sc, raw, out, frames)
    grid, outside = _cells(own, sc, raw, placed)
    barrier = grid.sum(axis=(1, 2)) + outside
    ch["barrier force [N]"] = barrier[out]
    ch["barrier force CFC60 [N]"] = _filtered(barrier, dt, 60)[out]
    mass = np.array([b.mass for b in own.bodies])  # the car's bodies come first
    cog = raw.body_pos[:, :len(mass), 0] @ mass / mass.sum()
    ch[f"{CRUSH} [m]"] = (cog - cog[0])[out]
    ch["barrier force outside cells [N]"] = outside[out]
    if raw.friction is not None:
        ch["barrier friction force [N]"] = raw.friction.sum(axis=1)[out]
    hinges, energies, broken, err, ke0 = _hinges_and_energies(vehicle, sc, dofs, bank, raw, out)
    ch.update(energies)
    # pulse figures integrate the CFC60 pulse from the steady pre-impact motion on
    n_pre = int(round(PRE_IMPACT / dt))
    t_pre = np.concatenate([dt * np.arange(-n_pre, 0), raw.time])
    pulse = {a.name: signals.pulse_figures(
        t_pre, _filtered(_in_frame(raw.acc_global[:, k], frames.get(a.name))[:, 0], dt, 60, keep_pre=True),
        frames.get(a.name, (0.0, sc.speed))[1]) for k, a in enumerate(vehicle.accelerometers)}
    if placed is not None and any(placed.crush):
        ch["energy barrier [J]"] = _barrier_energy(placed, dofs, bank, raw)[out]
    if err > BALANCE_WARNING:
        warnings.warn(f"{vehicle.name}: energy balance error {100 * err:.2f} % of the initial kinetic energy "
                      f"exceeds {100 * BALANCE_WARNING:g} %; the solver step {dt:g} s is too large for the "
                      "stiffest hinge or contact", SimulationWarning, stacklevel=3)
    summary = {
        "vehicle": own.name, "scenario": sc.name, "impact speed [km/h]": sc.speed * 3.6,
        "duration [ms]": sc.duration * 1e3, "mass [kg]": own.mass,
        "initial kinetic energy [J]": ke0,
        "energy balance error [% of initial kinetic energy]": 100 * err,
        "barrier force peak [kN]": float(np.max(barrier)) / 1e3,
        "barrier force peak CFC60 [kN]": float(np.max(ch["barrier force CFC60 [N]"])) / 1e3,
        "barrier impulse [N*s]": float(np.sum(0.5 * (barrier[1:] + barrier[:-1])) * dt),
        "wall impulse share per load path [%]": _impulse_shares(vehicle, dofs, raw, dt),
        "absorbed energy per group [J]": {g[13:-4]: float(ch[g][-1]) for g in ch if g.startswith("energy group ")},
        "broken hinges [s]": {d.name: float(raw.time[np.argmax(broken[:, i])])
                              for i, d in enumerate(dofs) if broken[-1, i]},
        "wall time [s]": raw.wall_time, "CPU time [s]": raw.cpu_time, "hinge update time [s]": raw.update_time,
        "steps": raw.steps, "solver step [s]": dt,
        "Newton iterations per step": raw.solver_stats["Newton iterations"] / raw.steps,
        "Jacobian updates": raw.solver_stats["Jacobian updates"],
        "repeated solves (hinge changed its piece)": raw.solver_stats["repeated solves (hinge changed its piece)"],
        "output sample rate [Hz]": 1.0 / (dt * every), "wall x [m]": wall_x,
        "load cell edges [mm]": _cell_edges(sc),
        "engine": raw.solver_stats.get("engine"),
    }
    if placed is not None and not placed.barrier.default:
        summary["barrier"] = placed.barrier.describe()
        if "energy barrier [J]" in ch:
            summary["barrier energy [J]"] = float(ch["energy barrier [J]"][-1])
    return CrashResult(
        vehicle=own.name, scenario={"name": sc.name, "speed [m/s]": sc.speed, "duration [s]": sc.duration},
        scales={d.group: float(s) for d, s in zip(dofs, raw.scale)}, time=raw.time[out], channels=ch, hinges=hinges,
        cells=grid[out], pulse=pulse, summary=summary,
        poses={"time [s]": raw.pose_time, "position [m]": raw.pose_pos, "rotation": raw.pose_rot,
               "velocity [m/s]": raw.pose_vel}, barrier=_drawn_barrier(placed, own))


def _drawn_barrier(placed: Placed | None, own: Vehicle) -> dict:
    """The result's ``barrier``: type, description and a fixed barrier's outline at t = 0."""
    if placed is None or placed.barrier.default:
        return dict(FULL_WALL)
    out: dict = {"type": placed.barrier.type, "description": placed.barrier.describe()}
    if not placed.barrier.moves:
        y = np.array([c.point[1] for c in own.contacts])
        reach = 0.5 * float(y.max() - y.min()) + 0.5
        out["outline"] = {view: [p.tolist() for p in placed.outline(view, reach)] for view in ("side", "top")}
    return out


def _in_frame(a: np.ndarray, frame: tuple[float, float] | None) -> np.ndarray:
    """Global vectors (samples, 3) in the frame of a body heading ``frame[0]`` [rad] at t = 0."""
    if frame is None:
        return a
    c, s = np.cos(frame[0]), np.sin(frame[0])
    return np.c_[c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1], a[:, 2]]


def _barrier_energy(barrier: Placed, dofs: list, bank: LawBank, raw: RawRun) -> np.ndarray:
    """Energy the honeycomb absorbed: each block's crush force times the stroke it crushed, from the
    contacts' plastic offsets (see :func:`hingebody.laws.crushed`)."""
    from .laws import crushed
    idx = [i for i, d in enumerate(dofs) if d.contact]
    e = np.zeros(len(raw.time))
    for i, crush in zip(idx, barrier.crush):
        if crush:
            e += crushed(bank.laws[i], crush, raw.plastic_offset[:, i]) @ np.array([f for f, _ in crush])
    return np.maximum.accumulate(e)  # a honeycomb never springs back (the last sample's state is not committed)


def _accelerometer_channels(vehicle: Vehicle, sc: Scenario, raw: RawRun, out: slice,
                            frames: dict[str, tuple[float, float]] | None = None) -> dict[str, np.ndarray]:
    """Accelerations (raw and CFC60; global x, local x, y, z) [g], velocities (CFC180) [m/s] and
    displacements (CFC180) [m] of every accelerometer on the output grid; one in ``frames`` (a trolley,
    the other car: heading [rad], speed [m/s]) has its x, velocity and displacement in its own frame."""
    dt, ch = sc.step, {}
    frames = frames or {}
    for k, a in enumerate(vehicle.accelerometers):
        frame = frames.get(a.name)
        speed = frame[1] if frame else sc.speed
        ag = _in_frame(raw.acc_global[:, k, :], frame) / G0
        al = raw.acc_local[:, k, :] / G0
        for label, trace in (("x", ag[:, 0]), ("local x", al[:, 0]), ("local y", al[:, 1]), ("local z", al[:, 2])):
            ch[f"{a.name}: acceleration {label} [g]"] = trace[out]
            ch[f"{a.name}: acceleration {label} CFC60 [g]"] = _filtered(trace, dt, 60)[out]
        ch[f"{a.name}: velocity x [m/s]"] = _filtered(_in_frame(raw.acc_vel[:, k], frame)[:, 0], dt, 180)[out]
        for i, axis in enumerate("xyz"):
            ch[f"{a.name}: velocity local {axis} [m/s]"] = _filtered(raw.acc_vel_local[:, k, i], dt, 180)[out]
        pos = _in_frame(raw.acc_pos[:, k] - raw.acc_pos[0, k], frame)
        for i, axis in enumerate("xyz"):
            slope = speed if i == 0 else 0.0
            ch[f"{a.name}: displacement {axis} [m]"] = _filtered(pos[:, i], dt, 180, slope=slope)[out]
    return ch


def _hinges_and_energies(vehicle: Vehicle, sc: Scenario, dofs: list, bank: LawBank, raw: RawRun, out: slice):
    """Per hinge DOF its traces; the energy channels; the broken flags; the energy balance error
    (a fraction of the initial kinetic energy) and the initial kinetic energy [J]."""
    elastic, broken = _elastic_traces(bank, raw)
    work = _cumwork(raw.force, raw.disp)
    damp_work = _cumwork(raw.damping_applied * raw.vel, raw.disp)
    spring_work = work - damp_work
    hinges = {}
    for i, d in enumerate(dofs):
        u = ("rad", "N*m", "J") if d.rotational else ("m", "N", "J")
        hinges[d.name] = {
            f"deformation [{u[0]}]": raw.disp[out, i], f"force [{u[1]}]": raw.force[out, i],
            "work [J]": work[out, i], "plastic energy [J]": (spring_work - elastic)[out, i],
            "elastic energy [J]": elastic[out, i], "damping energy [J]": damp_work[out, i],
            "broken": broken[out, i],
        }
    ke = raw.body_ke.sum(axis=1)
    pe = (raw.body_pos[..., 2] @ raw.body_mass) * (9.81 if sc.gravity else 0.0)
    is_contact = np.array([d.contact for d in dofs], dtype=bool)
    e_hinge, e_contact = work[:, ~is_contact].sum(axis=1), work[:, is_contact].sum(axis=1)
    friction = np.zeros(len(ke))
    if raw.friction_power is not None:
        p = raw.friction_power.sum(axis=1)
        friction[1:] = np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(raw.time))
    balance = ke[0] - ke - work.sum(axis=1) - friction - (pe - pe[0])
    ch = {"energy kinetic [J]": ke[out], "energy hinges [J]": e_hinge[out], "energy contacts [J]": e_contact[out],
          "energy damping [J]": damp_work.sum(axis=1)[out],
          "energy plastic [J]": (spring_work - elastic).sum(axis=1)[out],
          "energy elastic [J]": elastic.sum(axis=1)[out], "energy gravity [J]": -(pe - pe[0])[out]}
    if raw.friction_power is not None:
        ch["energy friction [J]"] = friction[out]
    for g in sorted({d.group for d in dofs}):
        sel = np.array([d.group == g for d in dofs])
        ch[f"energy group {g} [J]"] = work[:, sel].sum(axis=1)[out]
    ch["energy balance error [J]"] = balance[out]
    err = float(np.max(np.abs(balance)) / ke[0]) if ke[0] > 0 else 0.0
    return hinges, ch, broken, err, float(ke[0])
