"""Robot state names on the wire: the variables of a trajectory, per kind of robot.

A :class:`bus.schema.Trajectory` names its variables (``state_names``); the planner writes them
and every agent and the sim read them, so they are fixed here once.
"""

from __future__ import annotations

__all__ = ["GROUND_STATE_NAMES", "GROUND_ARM_STATE_NAMES", "AERIAL_STATE_NAMES",
           "AERIAL_TRANSPORT_ROBOTS", "TRACKS_ROBOT", "HANG_DRY_ROBOTS", "robot_kind_of"]

AERIAL_TRANSPORT_ROBOTS = ("hexacopter_1", "hexacopter_2")
"""Robot ids of the aerial-transport mission: the planner's robots and the sim's bodies."""

TRACKS_ROBOT = "pioneer"
"""Robot id of the tracks mission's one ground robot: the planner's robot and the sim's body."""

HANG_DRY_ROBOTS = ("pioneer_left", "pioneer_right")
"""Robot ids of the hang-dry mission (left and right of the cloth)."""

GROUND_STATE_NAMES = ("x", "y", "heading")
"""Trajectory variables of a ground robot: base position [m] and heading [rad] in W."""

GROUND_ARM_STATE_NAMES = (*GROUND_STATE_NAMES, "q1", "q2", "q3", "q4")
"""Trajectory variables of a ground robot with a 4-DoF arm (hang-dry): the base's, then the arm's
joint position targets [rad]; the agent tracks the base and passes the joints on (``"arm"``)."""

AERIAL_STATE_NAMES = ("x", "y", "z", "yaw", "eta_1", "eta_2")
"""Trajectory variables of an aerial robot: base position [m], heading [rad] and arm joints
relative to a level body [rad]."""


def robot_kind_of(state_names: list[str] | tuple[str, ...]) -> str:
    """``"aerial"`` or ``"ground"`` from a trajectory's variable names.

    Raises
    ------
    ValueError
        If the names are neither :data:`AERIAL_STATE_NAMES` nor :data:`GROUND_STATE_NAMES`
        (or :data:`GROUND_ARM_STATE_NAMES`).
    """
    names = tuple(state_names)
    if names == AERIAL_STATE_NAMES:
        return "aerial"
    if names in (GROUND_STATE_NAMES, GROUND_ARM_STATE_NAMES):
        return "ground"
    raise ValueError(
        f"trajectory state_names {list(names)} are neither aerial {list(AERIAL_STATE_NAMES)} "
        f"nor ground {list(GROUND_STATE_NAMES)}"
    )
