"""What the planner senses: each phase's environment parameters and the situation features.

Environment parameters ``r_p`` of a phase starting at state ``q0`` (14,) (the team's centre
``c = mean of the two base origins``); column 0 is the phase's homotopy class (the side an
obstacle is passed on, +1 left / -1 right; 0 for phases without one), the others are continuous:

==========  ===========================================================================
approach    [0, dx_l, dy_l, dpsi_l, dx_r, dy_r, dpsi_r, h_pile]: each robot's start relative to
            its stance (dy and dpsi positive away from the partner)
grasp       [0, h_pile]
avoid       [side, gap = near face - c_x, shift = beside y - c_y, hx]
pass        [side, hx, back = lane y - c_y]
stretch     [0, x_hanger - c_x, y_hanger - c_y, h_hanger]
hang        [0, h_hanger]
==========  ===========================================================================

Situation features (the phase decision, nearest centroid): what the team senses about the
pile, the obstacles and the hanger from where it stands, ``[pile_ahead, obstacle_ahead,
alongside, straddling]``:

* ``pile_ahead = clip(x_stance - c_x, -1, 1)`` [m]: the pile's stance ahead (1: approach), at
  hand (0: grasp) or behind (-1: the cloth has been taken along);
* ``obstacle_ahead``: 1 when, the pile behind, a box's near face lies between the team and the
  hanger and the team is not alongside a box, else 0;
* ``alongside``: 1 when the team's centre is between a box's near and far faces, else 0;
* ``straddling``: 1 when the two bases stand on the two sides of the hanger's bar, else 0.

Each phase starts in one situation (approach ``[1, 0, 0, 0]``, grasp ``[0, 0, 0, 0]``, avoid
``[-1, 1, 0, 0]``, pass ``[-1, 0, 1, 0]``, stretch ``[-1, 0, 0, 0]``, hang ``[-1, 0, 0, 1]``)
whatever the distances and the number of obstacles, so a mission the demonstrations never showed
(no obstacle, three, one far ahead) is decided like theirs. No label enters: an obstacle that
appears ahead makes the next decision an avoid again.
"""

from __future__ import annotations

import numpy as np

from planner.scenarios.hangdry.environment import BoxObstacle, HangDryEnv
from planner.scenarios.hangdry.layout import Layout

__all__ = ["DECISION_NAMES", "team_centre", "next_obstacle", "situation", "phase_parameters",
           "side_of"]

DECISION_NAMES = ("pile_ahead", "obstacle_ahead", "alongside", "straddling")


def team_centre(q: np.ndarray) -> np.ndarray:
    """Mean of the two base origins (2,) of a pair state (14,)."""
    return 0.5 * (np.asarray(q)[[0, 1]] + np.asarray(q)[[7, 8]])


def next_obstacle(env: HangDryEnv, q: np.ndarray) -> BoxObstacle | None:
    """The first obstacle whose far face is ahead of the team (it is to be met or passed)."""
    x = team_centre(q)[0]
    for box in env.obstacles:
        if box.far_x > x + 1e-6:
            return box
    return None


def side_of(box: BoxObstacle, q: np.ndarray) -> float:
    """The side (+1 left, -1 right) the team is on relative to ``box``'s centre."""
    return 1.0 if team_centre(q)[1] >= box.center[1] else -1.0


def situation(env: HangDryEnv, q: np.ndarray, layout: Layout | None = None
              ) -> np.ndarray:
    """The decision features (4,) of the team at state ``q`` (see the module docstring).

    The pile's stance is the pile's x (the bases' origins stand beside its middle) unless a
    layout is given."""
    q = np.asarray(q, dtype=float)
    x = team_centre(q)[0]
    stance_x = env.pile_center[0] if layout is None else float(team_centre(layout.stance(env))[0])
    pile = float(np.clip(stance_x - x, -1.0, 1.0))
    alongside = any(box.near_x <= x <= box.far_x for box in env.obstacles)
    ahead = (pile < -0.5 and not alongside
             and any(x < box.near_x < env.hanger_center[0] for box in env.obstacles))
    x_h = env.hanger_center[0]
    straddling = (q[0] - x_h) * (q[7] - x_h) < 0.0
    return np.array([pile, float(ahead), float(alongside), float(straddling)])


def phase_parameters(layout: Layout, env: HangDryEnv, phase: str, q0: np.ndarray,
                     side: float = 0.0) -> np.ndarray:
    """The environment parameters ``r_p`` of ``phase`` started at ``q0`` (module docstring).

    ``side`` is the avoidance side for ``avoid`` (for ``pass`` it is sensed from the team's
    position beside the obstacle).
    """
    q0 = np.asarray(q0, dtype=float)
    centre = team_centre(q0)
    if phase == "approach":
        stance = layout.stance(env)
        offsets = []
        for robot, outward in ((0, 1.0), (1, -1.0)):
            delta = q0[7 * robot:7 * robot + 3] - stance[7 * robot:7 * robot + 3]
            offsets += [delta[0], outward * delta[1], outward * delta[2]]
        return np.array([0.0, *offsets, env.pile_height])
    if phase == "grasp":
        return np.array([0.0, env.pile_height])
    if phase in ("avoid", "pass"):
        box = next_obstacle(env, q0)
        if box is None:
            raise ValueError(f"{phase}: no obstacle ahead of the team")
        if phase == "avoid":
            return np.array([side, box.near_x - centre[0], layout.beside_y(box, side) - centre[1],
                             box.half_size[0]])
        return np.array([side_of(box, q0), box.half_size[0], env.lane_y - centre[1]])
    if phase == "stretch":
        return np.array([0.0, env.hanger_center[0] - centre[0], env.hanger_center[1] - centre[1],
                         env.hanger_height])
    if phase == "hang":
        return np.array([0.0, env.hanger_height])
    raise ValueError(f"phase: unknown {phase!r}")
