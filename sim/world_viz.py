"""The sim's Rerun logging of its PyBullet world: link shapes and poses, paths, clearances.

The Rerun sink itself (:class:`viz.Viz`) knows nothing of PyBullet; this module reads the
physics client and logs through it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np

from viz import LinkShapes, Viz

__all__ = ["WorldLog", "pybullet_link_shapes"]

_LINK_POSE_TOLERANCE: Final = 1e-4  # [m] and [quaternion component]: below, a link is at rest
_CLEARANCE_RANGE_M: Final = 10.0  # clearances farther than this are not worth plotting


def pybullet_link_shapes(client_id: int, body_id: int) -> list[LinkShapes]:
    """The visual shapes of a PyBullet body, per link (links without visuals left out).

    PyBullet reports each visual in its link's URDF frame (checked against the URDF origins of
    ``sim/models``), box sizes as full extents, cylinders as (length, radius), spheres by radius.
    Meshes and other geometry are skipped: the models of this repository use none.
    """
    import pybullet as p

    from sim.bodies import link_indices_by_name

    names = {index: name for name, index in link_indices_by_name(client_id, body_id).items()}
    links: dict[int, LinkShapes] = {}
    for visual in p.getVisualShapeData(body_id, physicsClientId=client_id):
        link_index, geometry, dimensions = visual[1], visual[2], visual[3]
        center, quaternion = np.array(visual[5]), np.array(visual[6])
        rgba = tuple(int(round(255 * min(max(c, 0.0), 1.0))) for c in visual[7])
        link = links.setdefault(link_index, LinkShapes(link_index, names.get(
            link_index, f"link_{link_index}")))
        if geometry == p.GEOM_BOX:
            link.boxes.append((center, 0.5 * np.array(dimensions), quaternion, rgba))
        elif geometry == p.GEOM_CYLINDER:
            link.cylinders.append((center, float(dimensions[0]), float(dimensions[1]), quaternion,
                                   rgba))
        elif geometry == p.GEOM_SPHERE:
            link.spheres.append((center, float(dimensions[0]), rgba))
    return [links[index] for index in sorted(links)]


def _link_poses(client_id: int, body_id: int, link_indices: Sequence[int]
                ) -> tuple[tuple[np.ndarray, np.ndarray], dict[int, tuple[Any, Any]]]:
    """The world pose of a body's URDF base frame, and the poses of links in that frame.

    Returns
    -------
    base : (ndarray (3,), ndarray (4,))
        Base-frame position [m] and quaternion ``[x, y, z, w]`` in W.
    links : dict of int to (position (3,), quaternion_xyzw (4,))
        Each link's URDF frame relative to the base frame (the base itself: identity).
    """
    import pybullet as p

    from sim.bodies import base_frame_state

    position, quaternion = base_frame_state(client_id, body_id)[:2]
    inverse = p.invertTransform(position.tolist(), quaternion.tolist())
    relative: dict[int, tuple[Any, Any]] = {-1: ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    joints = [index for index in link_indices if index >= 0]
    if joints:
        states = p.getLinkStates(body_id, joints, computeForwardKinematics=1,
                                 physicsClientId=client_id)
        for index, state in zip(joints, states, strict=True):
            relative[index] = p.multiplyTransforms(*inverse, state[4], state[5])
    return (position, quaternion), relative


def _clearance(world: Any, body_id: int) -> float | None:
    """Smallest distance between a body and any obstacle of the world [m], or None beyond
    :data:`_CLEARANCE_RANGE_M`."""
    import pybullet as p

    best = None
    for obstacle in world.obstacles.values():
        for point in p.getClosestPoints(body_id, obstacle.body_id, _CLEARANCE_RANGE_M,
                                        physicsClientId=world.client_id):
            if best is None or point[8] < best:
                best = float(point[8])
    return best


class WorldLog:
    """Logs a :class:`sim.world.World` through a :class:`viz.Viz` (a no-op when it is off)."""

    def __init__(self, viz: Viz) -> None:
        self.viz = viz
        self._bodies: dict[str, tuple[int, int, str, list[LinkShapes]]] = {}
        self._link_pose_logged: dict[tuple[str, str], np.ndarray] = {}

    def log(self, world: Any, sim_time_s: float) -> None:
        """Log a :class:`sim.world.World` at ``sim_time_s``: every robot and payload link pose
        (their shapes once, with the blueprint), flown paths and per-body clearances."""
        if not self.viz.enabled:
            return
        from sim.payloads import Cloth

        if not self._bodies:
            for name, robot in world.robots.items():
                self._add_body(name, f"world/robots/{name}/body", robot)
            for name, payload in world.payloads.items():
                self._add_body(name, f"world/payloads/{name}/body", payload)
            self.viz.send_blueprint(list(world.robots))
        self.viz.set_time(sim_time_s)
        for name, (client_id, body_id, entity, links) in self._bodies.items():
            (position, quaternion), relative = _link_poses(
                client_id, body_id, [link.link_index for link in links])
            self.viz.pose(entity, position, quaternion)
            # A link is re-logged only when it moved in its body's frame (wheels, arm joints):
            # most of a body is rigid, and every Transform3D costs the lockstep loop ~0.15 ms.
            for link in links:
                pose = np.concatenate(relative[link.link_index])
                last = self._link_pose_logged.get((name, link.name))
                if last is None or np.max(np.abs(pose - last)) > _LINK_POSE_TOLERANCE:
                    self._link_pose_logged[(name, link.name)] = pose
                    self.viz.pose(f"{entity}/{link.name}", pose[:3], pose[3:])
            if name in world.robots:
                self.viz.actual_point(name, position)
        if world.obstacles:
            movers = {**world.robots, **{name: payload for name, payload in world.payloads.items()
                                         if not isinstance(payload, Cloth)}}
            for name, body in movers.items():
                clearance = _clearance(world, body.body_id)
                if clearance is not None:
                    self.viz.scalar(f"sim/clearance_m/{name}", clearance)

    def _add_body(self, name: str, entity: str, body: Any) -> None:
        links = pybullet_link_shapes(body.client_id, body.body_id)
        self._bodies[name] = (body.client_id, body.body_id, entity, links)
        self.viz.body_shapes(entity, links)
