"""Parse CalculiX ``.dat``/``.log`` output of the reference decks into small SI traces."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from hingebody.signals import cfc_filter

_HEAD = re.compile(r"^\s*(displacements|velocities|total force|forces|total internal energy|"
                   r"total kinetic energy)\b.*for set (\S+) and time\s+(\S+)")
_NUM = re.compile(r"^\s*[-+0-9.Ee]+(\s+[-+0-9.Ee]+)*\s*$")


def read_dat(path: Path) -> dict[tuple[str, str], tuple[np.ndarray, list[np.ndarray]]]:
    """{(quantity, set): (times, [rows per time])}; each row array is (nodes, cols)."""
    out: dict = {}
    key, rows = None, []

    def flush():
        if key is not None and rows:
            out.setdefault(key[:2], ([], []))
            out[key[:2]][0].append(key[2])
            out[key[:2]][1].append(np.array(rows, dtype=float))

    for line in Path(path).read_text().splitlines():
        m = _HEAD.match(line)
        if m:
            flush()
            key, rows = (m.group(1), m.group(2), float(m.group(3))), []
        elif key is not None and _NUM.match(line):
            rows.append([float(v) for v in line.split()])
    flush()
    # a run stopped mid-frame leaves the last frame short: keep only complete frames
    res = {}
    for k, (t, r) in out.items():
        n = max(len(x) for x in r)
        keep = [i for i, x in enumerate(r) if len(x) == n]
        res[k] = (np.array(t)[keep], [r[i] for i in keep])
    return res


def read_log_energies(path: Path) -> dict[str, np.ndarray]:
    """Energy lines ccx writes at each output increment (N*mm), keyed by their label."""
    labels = {"actual total time": "time", "internal energy": "internal", "kinetic energy": "kinetic",
              "elastic contact energy": "contact", "initial energy (at start of step)": "initial",
              "energy balance (absolute)": "balance"}
    rec: dict[str, list[float]] = {v: [] for v in labels.values()}
    for line in Path(path).read_text(errors="replace").splitlines():
        if "=" not in line:
            continue
        lab, val = (s.strip() for s in line.split("=", 1))
        if lab in labels:
            try:
                rec[labels[lab]].append(float(val.split()[0]))
            except (ValueError, IndexError):   # a line still being written
                pass
    n = min(len(v) for v in rec.values())
    return {k: np.array(v[:n]) for k, v in rec.items()}


def read_deck_nodes(path: Path, nset: str) -> tuple[dict[int, np.ndarray], list[int]]:
    """Node coordinates and the members of ``nset`` from a deck written by deck.py."""
    nodes, members, mode = {}, [], None
    for line in Path(path).read_text().splitlines():
        if line.startswith("*"):
            up = line.upper().replace(" ", "")
            mode = "node" if up.startswith("*NODE,") else ("set" if up == f"*NSET,NSET={nset}" else None)
            continue
        if mode == "node":
            p = line.split(",")
            nodes[int(p[0])] = np.array([float(v) for v in p[1:4]])
        elif mode == "set":
            members += [int(v) for v in line.split(",") if v.strip()]
    return nodes, members


def _common(dat: dict, *keys) -> np.ndarray:
    t = None
    for k in keys:
        tk = dat[k][0]
        t = tk if t is None else np.intersect1d(t, tk)
    return t


def _at(dat, key, t):
    tk, rows = dat[key]
    idx = {v: i for i, v in enumerate(tk)}
    return np.array([rows[idx[v]] for v in t])


def resample(t: np.ndarray, y: np.ndarray, rate: float, t_end: float, average: bool = False):
    """Samples at ``rate`` from 0 to ``t_end``; ``average`` takes the mean over each sample's
    interval (impulse-preserving, for forces), else linear interpolation."""
    dt = 1.0 / rate
    tn = np.arange(0.0, t_end + 1e-12, dt)
    if not average:
        return tn, np.interp(tn, t, y)
    c = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    lo, hi = np.clip(tn - dt / 2, t[0], t[-1]), np.clip(tn + dt / 2, t[0], t[-1])
    return tn, (np.interp(hi, t, c) - np.interp(lo, t, c)) / np.maximum(hi - lo, 1e-30)


def axial_traces(run: Path, name: str, rate: float = 20e3, until: float | None = None, symmetry: int = 1
                 ) -> tuple[dict[str, np.ndarray], dict]:
    """Axial crush: wall force, mass velocity/displacement (positive towards the wall), crush,
    CFC60 acceleration from dV/dt, energies (SI); with ``until`` [s] only the prints up to it.
    ``symmetry``: the deck models 1/symmetry of the tube; forces and energies are scaled up."""
    dat = read_dat(run / f"{name}.dat")
    kd, kv, kf = ("displacements", "RP"), ("velocities", "RP"), ("total force", "NWALL")
    ki, kk = ("total internal energy", "STRUCT"), ("total kinetic energy", "STRUCT")
    log = read_log_energies(run / "ccx.log")
    t = _common(dat, kd, kv, kf, ki, kk)
    t = t[t <= log["time"][-1] * (1 + 1e-9)]   # the contact energy is only in the log
    if until is not None:
        t = t[t <= until * (1 + 1e-9)]
    u = -_at(dat, kd, t)[:, :, 3].mean(axis=1) * 1e-3       # node lines: id, ux, uy, uz
    v = -_at(dat, kv, t)[:, :, 3].mean(axis=1) * 1e-3
    f = _at(dat, kf, t)[:, 0, 2] * symmetry
    ie, ke = _at(dat, ki, t)[:, 0, 0] * 1e-3 * symmetry, _at(dat, kk, t)[:, 0, 0] * 1e-3 * symmetry
    ec = np.interp(t, log["time"], log["contact"]) * 1e-3 * symmetry
    e0 = float(log["initial"][0]) * 1e-3 * symmetry
    t = np.concatenate([[0.0], t])          # t = 0: touching the wall, unloaded, at the first
    u, v, f = np.r_[0.0, u], np.r_[v[0], v], np.r_[0.0, f]  # print's speed (the initial one)
    ie, ke, ec = np.r_[0.0, ie], np.r_[e0, ke], np.r_[0.0, ec]
    t_end = t[-1] - (t[-1] % (1.0 / rate))
    tr = {"time [s]": resample(t, u, rate, t_end)[0]}
    tr["wall force [N]"] = resample(t, f, rate, t_end, average=True)[1]
    tr["mass velocity [m/s]"] = resample(t, v, rate, t_end)[1]
    tr["mass displacement [m]"] = resample(t, u, rate, t_end)[1]
    tr["crush [m]"] = tr["mass displacement [m]"].copy()
    # acceleration: dV/dt on the fine print grid, CFC60 with 10 ms of pre-impact rest prepended
    tf = np.arange(0.0, t[-1], np.median(np.diff(t[1:])))
    vf = np.interp(tf, t, v)
    a = -np.gradient(vf, tf)                   # deceleration positive
    pre = round(0.01 / (tf[1] - tf[0]))
    a60 = cfc_filter(np.r_[np.zeros(pre), a], tf[1] - tf[0], 60)[pre:]
    tr["mass acceleration CFC60 [g]"] = np.interp(tr["time [s]"], tf, a60) / 9.80665
    for key, y in (("internal energy [J]", ie), ("kinetic energy [J]", ke), ("contact energy [J]", ec)):
        tr[key] = resample(t, y, rate, t_end)[1]
    bal = ie + ke + ec - e0
    facts = {"initial kinetic energy [J]": e0, "end time [s]": float(t[-1]),
             "energy balance error max [% of E0]": float(100 * np.max(np.abs(bal)) / e0),
             "print interval [s]": float(np.median(np.diff(t[1:])))}
    return tr, facts


def bending_traces(run: Path, name: str, rate: float = 20e3) -> tuple[dict[str, np.ndarray], dict]:
    """Cantilever bending: rotation and angular velocity of the tip ring's centre about the root
    (y axis), root moment (sum of x * RF_z over the clamped nodes), root shear, energies (SI)."""
    dat = read_dat(run / f"{name}.dat")
    kd, kv, kf = ("displacements", "RP"), ("velocities", "RP"), ("forces", "ROOT")
    ki, kk = ("total internal energy", "STRUCT"), ("total kinetic energy", "STRUCT")
    t = _common(dat, kd, kv, kf, ki, kk)
    nodes, _ = read_deck_nodes(run / f"{name}.inp", "ROOT")
    _, rp = read_deck_nodes(run / f"{name}.inp", "RP")
    x0 = np.array([nodes[n] for n in rp])
    U, V = _at(dat, kd, t), _at(dat, kv, t)
    ids = U[0, :, 0].astype(int)
    order = [int(np.flatnonzero(ids == n)[0]) for n in rp]
    # the four RP nodes sit symmetric about the ring's axis: their mean is a point on it
    pos = (x0[None] + U[:, order, 1:4]).mean(axis=1)
    vel = V[:, order, 1:4].mean(axis=1)
    r2 = pos[:, 0] ** 2 + pos[:, 2] ** 2
    theta = np.arctan2(pos[:, 0], pos[:, 2])                  # tip rotation about the root (y)
    omega = (vel[:, 0] * pos[:, 2] - vel[:, 2] * pos[:, 0]) / r2
    RF = _at(dat, kf, t)
    rid = RF[0, :, 0].astype(int)
    xr = np.array([nodes[n][0] for n in rid]) * 1e-3
    moment = (RF[:, :, 3] * xr[None]).sum(axis=1)              # N*m (forces N, x in m)
    shear = -RF[:, :, 1].sum(axis=1)
    ie, ke = _at(dat, ki, t)[:, 0, 0] * 1e-3, _at(dat, kk, t)[:, 0, 0] * 1e-3
    log = read_log_energies(run / "ccx.log")
    e0 = float(log["initial"][0]) * 1e-3
    t = np.r_[0.0, t]                       # t = 0: unstrained, in rigid rotation
    theta, omega, moment, shear = np.r_[0.0, theta], np.r_[omega[0], omega], np.r_[0.0, moment], np.r_[0.0, shear]
    ie, ke = np.r_[0.0, ie], np.r_[e0, ke]
    t_end = t[-1] - (t[-1] % (1.0 / rate))
    tr = {"time [s]": resample(t, theta, rate, t_end)[0]}
    tr["rotation [rad]"] = resample(t, theta, rate, t_end)[1]
    tr["angular velocity [rad/s]"] = resample(t, omega, rate, t_end)[1]
    tr["root moment [N*m]"] = resample(t, moment, rate, t_end, average=True)[1]
    tr["root shear [N]"] = resample(t, shear, rate, t_end, average=True)[1]
    tr["internal energy [J]"] = resample(t, ie, rate, t_end)[1]
    tr["kinetic energy [J]"] = resample(t, ke, rate, t_end)[1]
    bal = ie + ke - e0
    work = np.r_[0.0, np.cumsum(0.5 * (moment[1:] + moment[:-1]) * np.diff(theta))]
    facts = {"initial kinetic energy [J]": e0, "end time [s]": float(t[-1]),
             "energy balance error max [% of E0]": float(100 * np.max(np.abs(bal)) / e0),
             "kinetic energy loss minus root-moment work, max [% of E0]":
                 float(100 * np.max(np.abs(e0 - ke - work)) / e0),
             "print interval [s]": float(np.median(np.diff(t[1:])))}
    return tr, facts


def write_csv(path: Path, traces: dict[str, np.ndarray], header: str) -> None:
    cols = list(traces)
    data = np.column_stack([traces[c] for c in cols])
    with open(path, "w") as fh:
        fh.writelines(f"# {line}\n" for line in header.strip().splitlines())
        fh.write(",".join(cols) + "\n")
        fh.writelines(",".join(f"{v:.7g}" for v in row) + "\n" for row in data)
