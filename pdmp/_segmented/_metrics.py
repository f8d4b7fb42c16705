"""Analysis of seg-PDMPs (thesis 5, Table 5.1): demonstrations needed, and the
continuity of a planned mission at its phase switches.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pdmp._checks import as_vector
from pdmp._dmp import resample_uniform

if TYPE_CHECKING:
    from pdmp._segmented._model import MissionPlan

__all__ = [
    "demonstration_counts",
    "max_steps",
    "switch_jumps",
]


# ---------------------------------------------------------------------------------- analysis
def demonstration_counts(per_phase_counts: Sequence[int]) -> dict[str, int]:
    """Thesis Table 5.1 for sub-tasks needing ``M_1 .. M_L`` demonstrations each.

    Parameters
    ----------
    per_phase_counts : sequence of int
        ``M_i``, the demonstrations each of the L sub-tasks needs (>= 1).

    Returns
    -------
    dict of str to int
        ``sub_tasks = L``, ``pdmp_fixed_order = prod M_i``, ``pdmp_free_order = prod M_i * L!``
        and ``seg_pdmp = max M_i``.

    Raises
    ------
    ValueError
        If the list is empty or a count is < 1.
    """
    counts = [int(c) for c in per_phase_counts]
    if not counts or any(c < 1 for c in counts):
        raise ValueError(f"per_phase_counts: need positive counts, got {list(per_phase_counts)}")
    fixed = math.prod(counts)
    return {"sub_tasks": len(counts), "pdmp_fixed_order": fixed,
            "pdmp_free_order": fixed * math.factorial(len(counts)), "seg_pdmp": max(counts)}


def max_steps(positions: Sequence[np.ndarray], times: Sequence[np.ndarray], dt_s: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Largest per-sample position and velocity steps of trajectories resampled at ``dt_s``.

    The reference of :func:`switch_jumps`: how much a variable moves, and its velocity changes,
    in one sample period anywhere in (say) the demonstrations.

    Parameters
    ----------
    positions : sequence of np.ndarray, each shape (T_m, N)
        The trajectories.
    times : sequence of np.ndarray, each shape (T_m,)
        Their strictly increasing sample times [s].
    dt_s : float
        The sample period to resample at [s].

    Returns
    -------
    position_step : np.ndarray, shape (N,)
        Largest ``|q[k+1] - q[k]|`` of each variable.
    velocity_step : np.ndarray, shape (N,)
        Largest ``|qd[k+1] - qd[k]|`` of each variable [unit/s].

    Raises
    ------
    ValueError
        If a trajectory cannot be resampled (:func:`pdmp.resample_uniform`).
    """
    position_steps, velocity_steps = [], []
    for t, q in zip(times, positions, strict=True):
        t = as_vector(t, "times")
        count = max(int(round((t[-1] - t[0]) / dt_s)) + 1, 3)
        resampled = resample_uniform(t, q, count)
        velocity = np.diff(resampled, axis=0) / dt_s
        position_steps.append(np.abs(np.diff(resampled, axis=0)).max(axis=0))
        velocity_steps.append(np.abs(np.diff(velocity, axis=0)).max(axis=0))
    return np.max(position_steps, axis=0), np.max(velocity_steps, axis=0)


def switch_jumps(
    plan: MissionPlan,
    reference_position_step: np.ndarray | None = None,
    reference_velocity_step: np.ndarray | None = None,
) -> list[dict[str, float | list[float]]]:
    """Continuity at every phase switch of a mission, per state variable.

    For the switch sample ``b`` and each variable ``n``: the position step
    ``|q_n[b+1] - q_n[b]|`` and the velocity step ``|qd_n[b+1] - qd_n[b]|``, each divided by a
    reference step of that variable: given (e.g. :func:`max_steps` of the demonstrations at the
    plan's period), else the largest step over the plan's samples away from any switch (which a
    badly restarted phase also inflates, so prefer a reference).

    Parameters
    ----------
    plan : MissionPlan
        The planned mission.
    reference_position_step : np.ndarray, shape (N,), optional
        Reference position step of each variable.
    reference_velocity_step : np.ndarray, shape (N,), optional
        Reference velocity step of each variable [unit/s].

    Returns
    -------
    list of dict of str to float or list of float
        Per switch, floats: the sample ``index`` (a whole number), ``position_ratio`` and
        ``velocity_ratio`` (the worst variable; near or below 1: the switch is as smooth as the
        reference motion); lists of N floats: the raw steps ``position_step`` and
        ``velocity_step``.

    Raises
    ------
    ValueError
        If a reference is missing and the plan has no sample away from a switch, or a given
        reference is not a finite vector of length N.
    """
    dq = np.abs(np.diff(plan.positions, axis=0))  # (T - 1, N)
    dv = np.abs(np.diff(plan.velocities, axis=0))
    switches = plan.switch_indices
    interior = np.ones(len(dq), dtype=bool)
    for b in switches:
        interior[max(b - 1, 0):b + 2] = False
    if (reference_position_step is None or reference_velocity_step is None) and not interior.any():
        raise ValueError("plan: too short to compare its switches with its interior")
    dq_ref = (dq[interior].max(axis=0) if reference_position_step is None
              else as_vector(reference_position_step, "reference_position_step", dq.shape[1]))
    dv_ref = (dv[interior].max(axis=0) if reference_velocity_step is None
              else as_vector(reference_velocity_step, "reference_velocity_step", dv.shape[1]))
    dq_ref, dv_ref = np.maximum(dq_ref, 1e-12), np.maximum(dv_ref, 1e-12)
    return [{
        "index": float(b),
        "position_ratio": float(np.max(dq[b] / dq_ref)),
        "velocity_ratio": float(np.max(dv[b] / dv_ref)),
        "position_step": dq[b].tolist(),
        "velocity_step": dv[b].tolist(),
    } for b in switches]
