"""Can the reference determine each factor? Singular values and Gauss–Newton standard errors.

At the optimum the residual channels r(x) (model − reference, every sample of every
accelerometer) get a forward-difference Jacobian J (n + 1 runs in parallel). Its
singular values say how well the factors are pinned down together; the Gauss–Newton
covariance σ²(JᵀJ)⁻¹ with σ² = |r|²/(m − n) gives each factor's approximate standard
error. A group is flagged when its standard error exceeds ``FLAG_RELATIVE_SE`` of its
value, or when it lies along a singular direction (σ_min/σ_max < ``FLAG_CONDITION``). The
errors are in the user's units; the flags compare them in the optimiser's (an onset's standard
error against 62.5 mm or rad plus its value, :mod:`.variables`). The flags come from the
velocity residuals (seed 001 constrains velocity errors).
"""

from __future__ import annotations

import numpy as np

from .evaluate import Evaluator
from .optimisers.base import fd_points, fd_steps
from .problem import Problem

QUANTITIES = ("acceleration", "velocity", "displacement")
FLAG_RELATIVE_SE = 0.25
FLAG_CONDITION = 1e-3


def identifiability(problem: Problem, evaluator: Evaluator, x: np.ndarray) -> dict:
    """Singular values, Gauss–Newton standard errors and undeterminable groups at the optimum ``x``.

    Parameters
    ----------
    problem : Problem
    evaluator : Evaluator
        Runs the n + 1 forward-difference points of the Jacobian (on the problem's executor).
    x : ndarray
        The optimum, in the optimiser's units.

    Returns
    -------
    dict
        Per quantity (acceleration, velocity, displacement): ``singular values``, ``condition
        number``, ``residual rms``, ``standard error`` {name: σ in the user's units} and ``weakest
        direction``; ``undeterminable groups`` (from the velocity residuals); or ``error`` when a
        Jacobian run failed.
    """
    d = fd_steps(problem.steps, problem.lower, problem.upper, x)
    evs, res = evaluator.residual_traces(fd_points(x, d))
    failed = [ev.status for ev, r in zip(evs, res) if ev.failed or r is None]
    traces = [r for r in res if r is not None]
    if failed:
        return {"error": f"{len(failed)} of the {len(evs)} Jacobian runs failed: {failed[0]}"}
    out: dict = {"fd step (relative)": problem.fd_step, "noise (relative)": problem.noise}
    for q in QUANTITIES:
        r = [np.concatenate([o[a][q] for a in problem.targets]) for o in traces]
        J = np.column_stack([(r[i + 1] - r[0]) / d[i] for i in range(problem.n)])
        _, sv, vt = np.linalg.svd(J, full_matrices=False)
        m = J.shape[0]
        sigma2 = float(r[0] @ r[0]) / max(m - problem.n, 1)
        jtj = J.T @ J
        ok = sv.size and sv[-1] > FLAG_CONDITION * sv[0]
        se = np.sqrt(np.clip(np.diag(sigma2 * np.linalg.inv(jtj)), 0, None)) if ok else np.full(problem.n, np.inf)
        out[q] = {"singular values": sv.tolist(), "condition number": float(sv[0] / sv[-1]) if sv[-1] > 0 else None,
                  "residual rms": float(np.sqrt(r[0] @ r[0] / m)),
                  "standard error": problem.deltas(se), "weakest direction": dict(zip(problem.groups,
                                                                                        vt[-1].tolist()))}
        if q == "velocity":
            se_inner, weak = se, np.abs(vt[-1])
    vel = out["velocity"]
    singular = vel["condition number"] is None or vel["condition number"] > 1 / FLAG_CONDITION
    out["undeterminable groups"] = [g for g, s, xi, w in zip(problem.groups, se_inner, x, weak)
                                    if not s <= FLAG_RELATIVE_SE * xi or (singular and w > 0.5)]
    return out
