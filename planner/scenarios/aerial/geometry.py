"""Kinematics and exact collision geometry of two hexacopters carrying a rigid bar (thesis 2.2.2).

Configuration ``q = [x_o, y_o, z_o, psi_o, eta11, eta12, eta21]`` (world frame, metres and
radians): the object (bar) centre, its yaw, and three arm joints. The bar is horizontal, so its
unit direction is ``u = [cos psi_o, sin psi_o, 0]`` and the grasp points are

    c_1 = p_o - (L/2) u,    c_2 = p_o + (L/2) u.

Arm model. Each vehicle carries a planar 2-DoF arm in the vertical plane through the bar; its
*inward* direction ``w_i`` points along the bar towards the object centre (``w_1 = u``,
``w_2 = -u``). Directions in that plane are written ``d_i(phi) = sin(phi) w_i - cos(phi) z``
(``phi = 0`` straight down, ``phi = pi/2`` horizontal inward). Vehicle i's body is tilted towards
``w_i`` by ``theta_i`` (its pitch, which differential flatness makes a function of the motion); the
shoulder sits ``d_m`` below the body centre along the body's down axis, joint angles ``eta_i1``
(shoulder, from the body's down axis) and ``eta_i2`` (elbow) are measured in the body frame:

    shoulder_i = body_i + d_m d_i(-theta_i)
    elbow_i    = shoulder_i + l_1 d_i(eta_i1 - theta_i)
    gripper_i  = elbow_i + l_2 d_i(eta_i1 + eta_i2 - theta_i).

Grasp constraints. The gripper holds the horizontal bar rigidly, so the last link is horizontal:
``eta_i1 + eta_i2 - theta_i = pi/2``, i.e. ``theta_i = eta_i1 + eta_i2 - pi/2``. The vehicles and
the bar form one rigid combined system with one attitude; in the common frame vehicle 2's inward
direction is opposite, so ``theta_2 = -theta_1``, which gives the joint that ``q`` omits:

    eta22 = pi - eta11 - eta12 - eta21.

With ``gripper_i = c_i`` the body positions follow: ``body_i = c_i - (gripper_i - body_i)``.
The tilt about the bar axis (roll) leaves the symmetric bar unchanged and is not modelled.

Collision envelope: a capsule of radius ``r_c`` around the segment ``[c_1, c_2]`` plus a sphere of
radius ``r_s`` centred at each grasp point (it encloses that vehicle and its arm). Obstacles are
axis-aligned boxes and vertical finite cylinders; signed distances are exact (closest points):
negative inside. The floor is not an obstacle (the object-centre bound ``z >= 0.3`` keeps the bar
above it).

Every function is vectorized over time steps: ``q`` is (T, 7) (or (T, 4) where only the pose
matters); a single (7,) or (4,) configuration is treated as T = 1.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

import numpy as np

from pdmp import path_length_cost
from pdmp._checks import finite_number, positive_number
from planner.scenarios.aerial.settings import AerialGeometry

__all__ = [
    "centre_lengths",
    "Box",
    "Cylinder",
    "Obstacle",
    "bar_direction",
    "grasp_points",
    "arm_joints",
    "body_tilts",
    "arm_chains",
    "body_positions",
    "end_effectors",
    "flat_body_tilt",
    "arm_joints_for_tilt",
    "point_box_signed_distance",
    "segment_box_signed_distance",
    "point_cylinder_signed_distance",
    "segment_cylinder_signed_distance",
    "obstacle_signed_distances",
    "envelope_clearance",
    "clearance",
    "in_collision",
]

_DEFAULT_GEOMETRY = AerialGeometry()


@dataclasses.dataclass(frozen=True)
class Box:
    """Axis-aligned box (world frame): ``center`` (3,) and positive ``half_size`` (3,), metres."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.center) != 3:
            raise ValueError(f"center: must be three finite numbers, got {self.center!r}")
        for i, value in enumerate(self.center):
            finite_number(value, f"center[{i}]")
        if len(self.half_size) != 3:
            raise ValueError(f"half_size: must be three numbers > 0, got {self.half_size!r}")
        for i, value in enumerate(self.half_size):
            positive_number(value, f"half_size[{i}]")

    @property
    def lower(self) -> np.ndarray:
        """(3,) minimum corner."""
        return np.asarray(self.center) - np.asarray(self.half_size)

    @property
    def upper(self) -> np.ndarray:
        """(3,) maximum corner."""
        return np.asarray(self.center) + np.asarray(self.half_size)


@dataclasses.dataclass(frozen=True)
class Cylinder:
    """Vertical finite cylinder: axis through ``center`` (x, y), ``radius``, ``z_min < z_max``."""

    center: tuple[float, float]
    radius: float
    z_min: float
    z_max: float

    def __post_init__(self) -> None:
        if len(self.center) != 2:
            raise ValueError(f"center: must be two finite numbers, got {self.center!r}")
        for i, value in enumerate(self.center):
            finite_number(value, f"center[{i}]")
        positive_number(self.radius, "radius")
        finite_number(self.z_min, "z_min")
        finite_number(self.z_max, "z_max")
        if self.z_max <= self.z_min:
            raise ValueError(f"z_max: must exceed z_min ({self.z_min!r}), got {self.z_max!r}")

    @property
    def lower(self) -> np.ndarray:
        """(3,) minimum corner of the bounding box."""
        return np.array([self.center[0] - self.radius, self.center[1] - self.radius, self.z_min])

    @property
    def upper(self) -> np.ndarray:
        """(3,) maximum corner of the bounding box."""
        return np.array([self.center[0] + self.radius, self.center[1] + self.radius, self.z_max])


Obstacle = Box | Cylinder


def _as_configurations(q: np.ndarray, min_cols: int, name: str = "q") -> np.ndarray:
    array = np.asarray(q, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] < min_cols:
        raise ValueError(f"{name}: expected shape (T, >= {min_cols}), got {np.shape(q)}")
    return array


def bar_direction(yaw: np.ndarray) -> np.ndarray:
    """Unit bar direction ``u = [cos psi, sin psi, 0]``, shape (T, 3), from yaw (T,)."""
    yaw = np.atleast_1d(np.asarray(yaw, dtype=float))
    return np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)


def grasp_points(q: np.ndarray, geometry: AerialGeometry = _DEFAULT_GEOMETRY) -> np.ndarray:
    """Grasp points ``c_1 = p_o - (L/2) u`` and ``c_2 = p_o + (L/2) u``.

    Parameters
    ----------
    q : (T, 7) or (T, 4) configurations (only x, y, z, yaw are used).

    Returns
    -------
    (T, 2, 3) world positions; index 0 is vehicle 1, index 1 vehicle 2.
    """
    q = _as_configurations(q, 4)
    offset = geometry.half_length_m * bar_direction(q[:, 3])
    return np.stack([q[:, :3] - offset, q[:, :3] + offset], axis=1)


def arm_joints(q: np.ndarray) -> np.ndarray:
    """All four arm joints, with ``eta22 = pi - eta11 - eta12 - eta21`` (grasp constraint).

    Returns
    -------
    (T, 2, 2): ``[[eta11, eta12], [eta21, eta22]]`` per time step, radians.
    """
    q = _as_configurations(q, 7)
    eta22 = math.pi - q[:, 4] - q[:, 5] - q[:, 6]
    return np.stack([q[:, 4:6], np.stack([q[:, 6], eta22], axis=-1)], axis=1)


def body_tilts(q: np.ndarray) -> np.ndarray:
    """Body pitch towards the inward direction, ``theta_i = eta_i1 + eta_i2 - pi/2``, (T, 2)."""
    joints = arm_joints(q)
    return joints.sum(axis=-1) - 0.5 * math.pi


def _inward_directions(q: np.ndarray) -> np.ndarray:
    u = bar_direction(q[:, 3])
    return np.stack([u, -u], axis=1)  # (T, 2, 3)


def _plane_direction(angle: np.ndarray, inward: np.ndarray) -> np.ndarray:
    # d_i(phi) = sin(phi) w_i - cos(phi) z, angle (T, 2), inward (T, 2, 3) -> (T, 2, 3)
    down = np.array([0.0, 0.0, -1.0])
    return np.sin(angle)[..., None] * inward + np.cos(angle)[..., None] * down


def arm_chains(q: np.ndarray, geometry: AerialGeometry = _DEFAULT_GEOMETRY) -> np.ndarray:
    """Forward kinematics of both arms from their bodies to their grippers.

    The body is placed so that the gripper meets the grasp point (module docstring), then the chain
    body -> shoulder -> elbow -> gripper is evaluated link by link.

    Parameters
    ----------
    q : (T, 7) configurations.

    Returns
    -------
    (T, 2, 4, 3): for each vehicle the world positions of body centre, shoulder, elbow, gripper.
    """
    q = _as_configurations(q, 7)
    joints = arm_joints(q)
    tilt = joints.sum(axis=-1) - 0.5 * math.pi
    inward = _inward_directions(q)
    link_1, link_2 = geometry.arm_link_lengths_m
    mount = geometry.arm_mount_offset_m * _plane_direction(-tilt, inward)
    upper_arm = link_1 * _plane_direction(joints[..., 0] - tilt, inward)
    forearm = link_2 * _plane_direction(joints.sum(axis=-1) - tilt, inward)
    body = grasp_points(q, geometry) - (mount + upper_arm + forearm)
    shoulder = body + mount
    elbow = shoulder + upper_arm
    gripper = elbow + forearm
    return np.stack([body, shoulder, elbow, gripper], axis=2)


def body_positions(q: np.ndarray, geometry: AerialGeometry = _DEFAULT_GEOMETRY) -> np.ndarray:
    """Vehicle body centres (above and outboard of the grasp points), (T, 2, 3)."""
    return arm_chains(q, geometry)[:, :, 0]


def end_effectors(q: np.ndarray, geometry: AerialGeometry = _DEFAULT_GEOMETRY) -> np.ndarray:
    """Gripper positions by forward kinematics from the bodies, (T, 2, 3); equal to the grasp
    points whenever the grasp constraint holds (it does by construction of ``eta22``)."""
    return arm_chains(q, geometry)[:, :, 3]


def flat_body_tilt(
    acceleration: np.ndarray, yaw: np.ndarray, geometry: AerialGeometry = _DEFAULT_GEOMETRY
) -> np.ndarray:
    """Pitch of vehicle 1 towards ``+u`` implied by differential flatness.

    The thrust of a multirotor points along ``a + g z``; its component along the bar tilts the
    bodies in the arm plane: ``theta = atan2(a . u, g + a_z)`` (vehicle 2 tilts by ``-theta`` in its
    own frame).

    Parameters
    ----------
    acceleration : (T, 3) object-centre acceleration, m/s^2, world frame.
    yaw : (T,) object yaw.

    Returns
    -------
    (T,) tilt, radians.
    """
    acceleration = np.atleast_2d(np.asarray(acceleration, dtype=float))
    along_bar = np.sum(acceleration * bar_direction(yaw), axis=-1)
    return np.arctan2(along_bar, geometry.gravity_m_s2 + acceleration[:, 2])


def arm_joints_for_tilt(
    tilt: np.ndarray, geometry: AerialGeometry = _DEFAULT_GEOMETRY
) -> np.ndarray:
    """The arm rule of the demonstrations: the shoulders absorb the body tilt.

    ``eta11 = eta1_nom + theta``, ``eta12 = eta2_nom``, ``eta21 = eta1_nom - theta``, so the upper
    arms keep their world orientation, the grippers stay horizontal and ``eta22 = eta2_nom``.

    Parameters
    ----------
    tilt : (T,) tilt of vehicle 1 towards ``+u`` (see :func:`flat_body_tilt`).

    Returns
    -------
    (T, 3): ``[eta11, eta12, eta21]``.
    """
    tilt = np.atleast_1d(np.asarray(tilt, dtype=float))
    shoulder, elbow = geometry.arm_nominal_joints_rad
    return np.stack([shoulder + tilt, np.full_like(tilt, elbow), shoulder - tilt], axis=-1)


# ---------------------------------------------------------------------------------------------
# Exact signed distances


def point_box_signed_distance(points: np.ndarray, box: Box) -> np.ndarray:
    """Signed distance of points to a box: ``|max(d, 0)| + min(max_k d_k, 0)``,
    ``d = |p - center| - half_size``. Points (..., 3) -> (...)."""
    points = np.asarray(points, dtype=float)
    excess = np.abs(points - np.asarray(box.center)) - np.asarray(box.half_size)
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=-1)
    inside = np.minimum(np.max(excess, axis=-1), 0.0)
    return outside + inside


def _segment_box_candidates(start: np.ndarray, delta: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Segment parameters where the minimum of the box signed distance along ``start + t delta``
    can lie (box centred at the origin). ``start``/``delta`` (T, 3) -> (T, C) in [0, 1].

    Outside the box the squared distance ``sum_k max(|p_k(t)| - h_k, 0)^2`` is a convex piecewise
    quadratic with breakpoints where ``p_k(t) = +-h_k``; its minimum is a breakpoint, an end or the
    clipped vertex of one of the quadratic pieces. Inside, the distance ``max_k(|p_k| - h_k)`` is
    convex piecewise linear: its minimum is an end, a zero of some ``p_k`` or a point where two
    pieces ``s_j p_j - h_j = s_k p_k - h_k`` cross.
    """
    n_steps = start.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        breakpoints = np.concatenate(
            [(half - start) / delta, (-half - start) / delta], axis=1
        )  # (T, 6)
        zeros = -start / delta  # (T, 3)
        crossings = []
        for j, k in ((0, 1), (0, 2), (1, 2)):
            for sign_j in (1.0, -1.0):
                for sign_k in (1.0, -1.0):
                    numerator = half[j] - half[k] - sign_j * start[:, j] + sign_k * start[:, k]
                    crossings.append(numerator / (sign_j * delta[:, j] - sign_k * delta[:, k]))
        crossings = np.stack(crossings, axis=1)  # (T, 12)
    ends = np.tile(np.array([0.0, 1.0]), (n_steps, 1))
    knots = np.concatenate([ends, breakpoints], axis=1)
    knots = np.where(np.isfinite(knots), np.clip(knots, 0.0, 1.0), 0.0)
    knots.sort(axis=1)
    # vertex of the quadratic on every interval between consecutive knots
    low, high = knots[:, :-1], knots[:, 1:]
    middle = 0.5 * (low + high)
    position = start[:, None, :] + middle[..., None] * delta[:, None, :]  # (T, 7, 3)
    side = np.where(position > half, 1.0, np.where(position < -half, -1.0, 0.0))
    active = side != 0.0
    offset = start[:, None, :] - side * half  # p_k - s_k h_k at t = 0
    slope = np.where(active, delta[:, None, :], 0.0)
    curvature = np.sum(slope * slope, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = -np.sum(slope * offset, axis=-1) / curvature
    vertex = np.where(curvature > 0.0, np.clip(vertex, low, high), low)
    inner = np.concatenate([zeros, crossings], axis=1)
    inner = np.where(np.isfinite(inner), np.clip(inner, 0.0, 1.0), 0.0)
    return np.concatenate([knots, vertex, inner], axis=1)


def segment_box_signed_distance(
    start: np.ndarray, end: np.ndarray, box: Box
) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimum over a segment of the box signed distance, with the closest point.

    Parameters
    ----------
    start, end : (T, 3) segment end points, world frame.
    box : the obstacle.

    Returns
    -------
    distance : (T,) ``min_t sd_box(start + t (end - start))``; negative is the depth of the
        deepest segment point inside the box.
    parameter : (T,) the minimizing ``t`` in [0, 1] (closest segment point).
    """
    start = np.atleast_2d(np.asarray(start, dtype=float))
    end = np.atleast_2d(np.asarray(end, dtype=float))
    center = np.asarray(box.center)
    half = np.asarray(box.half_size)
    local_start = start - center
    delta = end - start
    candidates = _segment_box_candidates(local_start, delta, half)  # (T, C)
    points = local_start[:, None, :] + candidates[..., None] * delta[:, None, :]
    values = point_box_signed_distance(points + center, box)
    best = np.argmin(values, axis=1)
    rows = np.arange(start.shape[0])
    return values[rows, best], candidates[rows, best]


def point_cylinder_signed_distance(points: np.ndarray, cylinder: Cylinder) -> np.ndarray:
    """Signed distance of points (..., 3) to a vertical finite cylinder, (...).

    With radial excess ``e_r = rho - R`` and axial excess ``e_z = max(z_min - z, z - z_max)``:
    ``sd = |max([e_r, e_z], 0)| + min(max(e_r, e_z), 0)``.
    """
    points = np.asarray(points, dtype=float)
    radial = np.hypot(points[..., 0] - cylinder.center[0], points[..., 1] - cylinder.center[1])
    excess_r = radial - cylinder.radius
    excess_z = np.maximum(cylinder.z_min - points[..., 2], points[..., 2] - cylinder.z_max)
    outside = np.hypot(np.maximum(excess_r, 0.0), np.maximum(excess_z, 0.0))
    inside = np.minimum(np.maximum(excess_r, excess_z), 0.0)
    return outside + inside


def segment_cylinder_signed_distance(
    start: np.ndarray, end: np.ndarray, cylinder: Cylinder
) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimum over a horizontal segment of the cylinder signed distance.

    At constant height the signed distance grows with the distance ``rho`` to the axis, so the
    minimum is at the segment point closest to the axis in the xy plane:
    ``t* = clip(((c - a) . d) / (d . d), 0, 1)``. The bar of this scenario is always horizontal;
    a non-horizontal segment raises ``ValueError``.

    Parameters
    ----------
    start, end : (T, 3) segment end points with equal z.

    Returns
    -------
    distance : (T,) signed distance; parameter : (T,) the minimizing ``t``.
    """
    start = np.atleast_2d(np.asarray(start, dtype=float))
    end = np.atleast_2d(np.asarray(end, dtype=float))
    if np.any(np.abs(end[:, 2] - start[:, 2]) > 1e-9):
        raise ValueError("segment_cylinder_signed_distance: segments must be horizontal")
    delta = end[:, :2] - start[:, :2]
    to_axis = np.asarray(cylinder.center) - start[:, :2]
    length_sq = np.sum(delta * delta, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        parameter = np.sum(to_axis * delta, axis=-1) / length_sq
    parameter = np.where(length_sq > 0.0, np.clip(parameter, 0.0, 1.0), 0.0)
    closest = start + parameter[:, None] * (end - start)
    return point_cylinder_signed_distance(closest, cylinder), parameter


def obstacle_signed_distances(
    centre: np.ndarray,
    yaw: np.ndarray,
    obstacle: Obstacle,
    geometry: AerialGeometry = _DEFAULT_GEOMETRY,
) -> np.ndarray:
    """Signed distances of the three envelope parts to one obstacle.

    Parameters
    ----------
    centre : (T, 3) object centre; yaw : (T,) object yaw.

    Returns
    -------
    (T, 3): sphere at ``c_1``, sphere at ``c_2``, capsule ``[c_1, c_2]``; each is the exact signed
    distance of the primitive (its surface) to the obstacle.
    """
    centre = np.atleast_2d(np.asarray(centre, dtype=float))
    offset = geometry.half_length_m * bar_direction(yaw)
    end_1, end_2 = centre - offset, centre + offset
    if isinstance(obstacle, Box):
        sphere_1 = point_box_signed_distance(end_1, obstacle)
        sphere_2 = point_box_signed_distance(end_2, obstacle)
        capsule, _ = segment_box_signed_distance(end_1, end_2, obstacle)
    elif isinstance(obstacle, Cylinder):
        sphere_1 = point_cylinder_signed_distance(end_1, obstacle)
        sphere_2 = point_cylinder_signed_distance(end_2, obstacle)
        capsule, _ = segment_cylinder_signed_distance(end_1, end_2, obstacle)
    else:
        raise TypeError(f"obstacle: expected Box or Cylinder, got {type(obstacle).__name__}")
    return np.stack(
        [
            sphere_1 - geometry.sphere_radius_m,
            sphere_2 - geometry.sphere_radius_m,
            capsule - geometry.capsule_radius_m,
        ],
        axis=-1,
    )


def envelope_clearance(
    centre: np.ndarray,
    yaw: np.ndarray,
    obstacles: Iterable[Obstacle],
    geometry: AerialGeometry = _DEFAULT_GEOMETRY,
) -> np.ndarray:
    """Signed distance of the whole envelope to the nearest obstacle, (T,); +inf without
    obstacles. ``centre`` (T, 3), ``yaw`` (T,)."""
    centre = np.atleast_2d(np.asarray(centre, dtype=float))
    result = np.full(centre.shape[0], np.inf)
    for obstacle in obstacles:
        distances = obstacle_signed_distances(centre, yaw, obstacle, geometry)
        result = np.minimum(result, distances.min(axis=-1))
    return result


def clearance(
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    geometry: AerialGeometry = _DEFAULT_GEOMETRY,
) -> np.ndarray:
    """Signed distance of the collision envelope to the nearest obstacle.

    Parameters
    ----------
    q : (T, 7) or (T, 4) configurations.
    obstacles : boxes and cylinders.

    Returns
    -------
    (T,) metres; negative means penetration (its depth), +inf when there are no obstacles.
    """
    q = _as_configurations(q, 4)
    return envelope_clearance(q[:, :3], q[:, 3], obstacles, geometry)


def in_collision(
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    geometry: AerialGeometry = _DEFAULT_GEOMETRY,
    margin_m: float = 0.0,
) -> np.ndarray:
    """(T,) bool: clearance below ``margin_m`` (with 0: the envelope enters an obstacle)."""
    return clearance(q, obstacles, geometry) < margin_m


def centre_lengths(positions: np.ndarray) -> np.ndarray:
    """Object-centre path lengths of a batch (B, K + 1, >= 3) -> (B,) metres."""
    return path_length_cost(np.asarray(positions, dtype=float)[..., :3])
