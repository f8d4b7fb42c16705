"""Payloads held by the robots: the rigid bar (aerial transport) and the cloth (hang-dry).

Grasping is physical: a held payload is tied to the gripper link by a PyBullet constraint, so it
is carried by the forces the robots exert, never moved by resetting its pose.

- The bar is grasped rigidly (``JOINT_FIXED``) at both ends, as in thesis 2.2.2 (rigid object).
- The cloth is pinched (``JOINT_POINT2POINT``, rotation free) at the middle of its free edges;
  it is a hinged strip that cannot stretch, so the distance between its grasp points is limited
  by its rest length (thesis 2.2.2, elastic object). Its *stretch* is the largest distance
  between the grasp points divided by the rest length: 1.0 is taut, above 1.0 the robots pull
  harder than the cloth allows.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from bus.frames import matrix_from_quaternion_xyzw, quaternion_xyzw_from_yaw
from bus.models import BAR_URDF, CLOTH_URDF, model_path
from bus.properties import BarProperties, ClothProperties
from bus.validation import finite_number, finite_vector, positive_number
from sim.bodies import (
    URDF_LOAD_FLAGS,
    BodyState,
    Grasper,
    base_frame_state,
    create_grasp_constraint,
    joint_indices_by_name,
    link_indices_by_name,
    set_collisions_between,
)

# Largest force a grasp constraint applies [N]; PyBullet's own default, well above any load here.
GRASP_MAX_FORCE_N = 500.0
# A released gripper collides with the payload again once it is this far from the grasp point
# [m]; re-enabling contacts while they still overlap would fling the payload away.
RELEASE_CLEARANCE_M = 0.1


class Bar:
    """The rigid bar, grasped at ``x = -s/2`` (end 0) and ``x = +s/2`` (end 1) of its frame.

    Parameters
    ----------
    client_id : int
        PyBullet physics client.
    name : str
        Payload name.
    center_m : array-like, shape (3,)
        Initial centre, world frame [m].
    yaw_rad : float
        Initial heading of the bar axis [rad].
    urdf_path : Path, optional
        Model file; defaults to ``bus/models/bar.urdf``.
    """

    def __init__(
        self,
        client_id: int,
        name: str,
        center_m: np.ndarray,
        yaw_rad: float = 0.0,
        urdf_path: Path | None = None,
    ) -> None:
        center = finite_vector(center_m, 3, "center_m")
        yaw_rad = finite_number(yaw_rad, "yaw_rad")
        self.client_id = client_id
        self.name = name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else model_path(BAR_URDF)
        self.properties = BarProperties.from_urdf(self.urdf_path)
        self.body_id = p.loadURDF(
            str(self.urdf_path),
            basePosition=center.tolist(),
            baseOrientation=quaternion_xyzw_from_yaw(yaw_rad).tolist(),
            flags=URDF_LOAD_FLAGS,
            physicsClientId=client_id,
        )
        half = 0.5 * self.properties.grasp_separation_m
        self._grasp_points_local = np.array([[-half, 0.0, 0.0], [half, 0.0, 0.0]])
        self._constraints: dict[int, int] = {}
        self._holders: dict[int, Grasper] = {}
        self._released: list[tuple[int, Grasper]] = []

    @property
    def holder_names(self) -> dict[int, str]:
        """Which robot holds which end, ``{end_index: robot name}``."""
        return {end: holder.name for end, holder in self._holders.items()}

    @property
    def holders(self) -> tuple[Grasper, ...]:
        """The robots holding the bar."""
        return tuple(self._holders.values())

    def grasp_points_m(self) -> np.ndarray:
        """World positions of the two grasp points, shape (2, 3) [m]."""
        position, orientation, _, _ = base_frame_state(self.client_id, self.body_id)
        rotation = matrix_from_quaternion_xyzw(orientation)
        return position + self._grasp_points_local @ rotation.T

    def attach(self, end_index: int, holder: Grasper, tolerance_m: float = 0.02) -> None:
        """Grasp end ``end_index`` rigidly with ``holder``'s gripper, where both are now.

        Raises
        ------
        ValueError
            If the end is already held, or the gripper is farther than ``tolerance_m`` from it.
        """
        _check_end_index(end_index)
        if end_index in self._constraints:
            raise ValueError(f"{self.name}: end {end_index} is already held")
        gripper = holder.end_effector_position_m()
        gap = float(np.linalg.norm(gripper - self.grasp_points_m()[end_index]))
        if gap > tolerance_m:
            raise ValueError(
                f"{self.name}: {holder.name}'s gripper is {gap:.3f} m from end {end_index}, "
                f"more than tolerance_m={tolerance_m}"
            )
        set_collisions_between(self.client_id, self.body_id, [-1], holder.body_id,
                               list(holder.arm_link_indices), enabled=False)
        self._released = [entry for entry in self._released if entry[0] != end_index]
        self._constraints[end_index] = create_grasp_constraint(
            self.client_id, holder.body_id, holder.end_effector_link_index, self.body_id, -1,
            gripper, p.JOINT_FIXED, GRASP_MAX_FORCE_N,
        )
        self._holders[end_index] = holder

    def release(self, end_index: int) -> None:
        """Let go of end ``end_index`` (no-op if it is free).

        The gripper and the bar collide again once they are ``RELEASE_CLEARANCE_M`` apart.
        """
        _check_end_index(end_index)
        if end_index in self._constraints:
            p.removeConstraint(self._constraints.pop(end_index), physicsClientId=self.client_id)
            self._released.append((end_index, self._holders.pop(end_index)))

    def update(self) -> None:
        """Per-control-step bookkeeping: restore contacts with grippers that have moved away."""
        self._released = _restore_released_contacts(
            self._released, self.grasp_points_m(), self.client_id, self.body_id,
            lambda end_index: [-1])

    def state(self, time_s: float) -> BodyState:
        """Ground-truth pose and twist of the bar frame (no joints), stamped ``time_s``."""
        position, orientation, velocity, angular_velocity = base_frame_state(self.client_id,
                                                                            self.body_id)
        return BodyState(
            name=self.name,
            time_s=float(time_s),
            position_m=position,
            quaternion_xyzw=orientation,
            linear_velocity_mps=velocity,
            angular_velocity_radps=angular_velocity,
            joint_positions_rad=np.zeros(0),
            joint_velocities_radps=np.zeros(0),
        )


def hanging_strip_layout(
    end_a_m: np.ndarray, end_b_m: np.ndarray, first_part_length_m: float,
    second_part_length_m: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Pose of a strip hung between two points as two straight parts (a "V" in a vertical plane).

    With ``d = |B - A|``, ``u = (B - A) / d`` and ``s`` the unit downward direction normal to
    ``u`` in the vertical plane through ``u``, the fold lies at
    ``A + l_1 (cos a u + sin a s)`` where ``cos a = (l_1^2 + d^2 - l_2^2) / (2 l_1 d)``.

    Parameters
    ----------
    end_a_m, end_b_m : np.ndarray, shape (3,)
        The two ends, world frame [m].
    first_part_length_m, second_part_length_m : float
        ``l_1`` (from A to the fold) and ``l_2`` (from the fold to B) [m].

    Returns
    -------
    rotation_first : np.ndarray, shape (3, 3)
        Frame of the first part: x from A towards the fold, y the fold (hinge) axis.
    fold_point_m : np.ndarray, shape (3,)
        World position of the fold [m].
    fold_angle_rad : float
        Hinge angle at the fold, about the frame's y axis [rad].
    """
    end_a = np.asarray(end_a_m, dtype=float)
    end_b = np.asarray(end_b_m, dtype=float)
    separation = float(np.linalg.norm(end_b - end_a))
    total = first_part_length_m + second_part_length_m
    if separation < 1e-6:
        raise ValueError("the two ends coincide")
    if separation > total * (1.0 + 1e-9):
        raise ValueError(
            f"the ends are {separation:.4f} m apart, more than the strip length {total:.4f} m"
        )
    along = (end_b - end_a) / separation
    up = np.array([0.0, 0.0, 1.0])
    vertical_part = up - (up @ along) * along
    if np.linalg.norm(vertical_part) < 1e-6:
        raise ValueError("the two ends are vertically above each other")
    sag = -vertical_part / np.linalg.norm(vertical_part)
    cos_angle = (first_part_length_m**2 + separation**2 - second_part_length_m**2) / (
        2.0 * first_part_length_m * separation
    )
    angle = float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))
    first_direction = np.cos(angle) * along + np.sin(angle) * sag
    fold_point = end_a + first_part_length_m * first_direction
    second_direction = (end_b - fold_point) / second_part_length_m
    hinge_axis = np.cross(along, sag)
    rotation_first = np.column_stack(
        [first_direction, hinge_axis, np.cross(first_direction, hinge_axis)]
    )
    second_local = rotation_first.T @ second_direction
    # A child x axis rotated by q about y is (cos q, 0, -sin q) in the parent frame.
    fold_angle = float(np.arctan2(-second_local[2], second_local[0]))
    return rotation_first, fold_point, fold_angle


class Cloth:
    """The cloth strip, hung between two points at creation and pinched there when grasped.

    End 0 is the free edge of ``segment_0``, end 1 the free edge of the last segment. The strip
    starts as two straight parts folded at its middle hinge (or flat when the ends are a rest
    length apart) and then settles under gravity.

    Parameters
    ----------
    client_id : int
        PyBullet physics client.
    name : str
        Payload name.
    end_a_m, end_b_m : array-like, shape (3,)
        Initial positions of ends 0 and 1, world frame; at most the rest length apart [m].
    urdf_path : Path, optional
        Model file; defaults to ``bus/models/cloth.urdf``.
    """

    def __init__(
        self,
        client_id: int,
        name: str,
        end_a_m: np.ndarray,
        end_b_m: np.ndarray,
        urdf_path: Path | None = None,
    ) -> None:
        end_a = finite_vector(end_a_m, 3, "end_a_m")
        end_b = finite_vector(end_b_m, 3, "end_b_m")
        self.client_id = client_id
        self.name = name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else model_path(CLOTH_URDF)
        self.properties = ClothProperties.from_urdf(self.urdf_path)
        count = self.properties.segment_count
        segment = self.properties.segment_length_m
        fold_segments = count // 2
        rotation_first, _, fold_angle = hanging_strip_layout(
            end_a, end_b, fold_segments * segment, (count - fold_segments) * segment
        )
        self.body_id = p.loadURDF(
            str(self.urdf_path),
            basePosition=end_a.tolist(),
            baseOrientation=Rotation.from_matrix(rotation_first).as_quat().tolist(),
            flags=URDF_LOAD_FLAGS,
            physicsClientId=client_id,
        )
        joints = joint_indices_by_name(client_id, self.body_id)
        links = link_indices_by_name(client_id, self.body_id)
        self.fold_joint_indices = [joints[f"fold_{k}"] for k in range(1, count)]
        self.segment_link_indices = [links[f"segment_{k}"] for k in range(count)]
        fold_joint = self.fold_joint_indices[fold_segments - 1]
        lower, upper = p.getJointInfo(self.body_id, fold_joint, physicsClientId=client_id)[8:10]
        if not lower <= fold_angle <= upper:
            p.removeBody(self.body_id, physicsClientId=client_id)
            raise ValueError(
                f"{name}: ends {np.linalg.norm(end_b - end_a):.3f} m apart need a fold of "
                f"{fold_angle:.2f} rad, beyond the hinge limits [{lower}, {upper}]"
            )
        p.resetJointState(self.body_id, fold_joint, fold_angle, physicsClientId=client_id)
        # A weak velocity motor on every hinge acts as cloth friction and damps flapping.
        p.setJointMotorControlArray(
            self.body_id,
            self.fold_joint_indices,
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(self.fold_joint_indices),
            forces=[self.properties.fold_friction_nm] * len(self.fold_joint_indices),
            physicsClientId=client_id,
        )
        p.changeDynamics(self.body_id, -1, linearDamping=self.properties.air_damping_per_s,
                         angularDamping=self.properties.air_damping_per_s,
                         physicsClientId=client_id)
        self._constraints: dict[int, int] = {}
        self._holders: dict[int, Grasper] = {}
        self._released: list[tuple[int, Grasper]] = []
        self._offers: dict[int, tuple[Grasper, float]] = {}
        self._insets: dict[int, float] = {}
        self._max_stretch = self.stretch()
        self._max_held_stretch_m = -np.inf

    @property
    def holder_names(self) -> dict[int, str]:
        """Which robot holds which end, ``{end_index: robot name}``."""
        return {end: holder.name for end, holder in self._holders.items()}

    @property
    def holders(self) -> tuple[Grasper, ...]:
        """The robots holding the cloth."""
        return tuple(self._holders.values())

    @property
    def held_length_m(self) -> float | None:
        """Strip length between the two pinch points (None unless both ends are held): the rest
        length less, at each end, how far inside its edge the gripper pinched (along the strip)."""
        if len(self._insets) < 2:
            return None
        return self.properties.rest_length_m - sum(self._insets.values())

    @property
    def max_held_stretch_m(self) -> float:
        """Largest ``|g_0 - g_1| - held_length`` while both ends were held [m] (<= 0: never
        over-stretched; ``-inf`` if never held by both)."""
        return self._max_held_stretch_m

    @property
    def max_stretch(self) -> float:
        """Largest :meth:`stretch` seen at creation or at any :meth:`update` since."""
        return self._max_stretch

    def hinge_points_m(self) -> np.ndarray:
        """Polyline of the strip's centre line, end 0 to end 1, shape (segment_count + 1, 3)."""
        points = []
        for link_index in self.segment_link_indices:
            if link_index == -1:
                position, orientation, _, _ = base_frame_state(self.client_id, self.body_id)
            else:
                state = p.getLinkState(self.body_id, link_index, computeForwardKinematics=1,
                                       physicsClientId=self.client_id)
                position, orientation = np.array(state[4]), np.array(state[5])
            points.append(position)
        last_rotation = matrix_from_quaternion_xyzw(orientation)
        points.append(points[-1] + last_rotation[:, 0] * self.properties.segment_length_m)
        return np.array(points)

    def end_points_m(self) -> np.ndarray:
        """World positions of the strip's two grasp points (its edge midpoints), shape (2, 3)."""
        points = self.hinge_points_m()
        return np.array([points[0], points[-1]])

    def grasp_points_m(self) -> np.ndarray:
        """Where the cloth is held: each end's gripper if grasped, else the strip's own end.

        Returns
        -------
        np.ndarray, shape (2, 3)
        """
        points = self.end_points_m()
        for end_index, holder in self._holders.items():
            points[end_index] = holder.end_effector_position_m()
        return points

    def stretch(self) -> float:
        """``max_{i<j} |g_i - g_j| / rest_length`` over the grasp points ``g`` (1.0 = taut)."""
        points = self.grasp_points_m()
        largest = max(float(np.linalg.norm(a - b)) for a, b in itertools.combinations(points, 2))
        return largest / self.properties.rest_length_m

    def attach(self, end_index: int, holder: Grasper, tolerance_m: float = 0.03) -> None:
        """Pinch end ``end_index`` with ``holder``'s gripper, where both are now.

        Raises
        ------
        ValueError
            If the end is already held, or the gripper is farther than ``tolerance_m`` from it.
        """
        _check_end_index(end_index)
        tolerance_m = positive_number(tolerance_m, "tolerance_m")
        if end_index in self._constraints:
            raise ValueError(f"{self.name}: end {end_index} is already held")
        gripper = holder.end_effector_position_m()
        gap = float(np.linalg.norm(gripper - self.end_points_m()[end_index]))
        if gap > tolerance_m:
            raise ValueError(
                f"{self.name}: {holder.name}'s gripper is {gap:.3f} m from end {end_index}, "
                f"more than tolerance_m={tolerance_m}"
            )
        set_collisions_between(self.client_id, self.body_id, self._end_segments(end_index),
                               holder.body_id, list(holder.arm_link_indices), enabled=False)
        self._released = [entry for entry in self._released if entry[0] != end_index]
        segment = self.segment_link_indices[0 if end_index == 0 else -1]
        edge = self.end_points_m()[end_index]
        axis = self.hinge_points_m()[1 if end_index == 0 else -2] - edge
        axis /= max(float(np.linalg.norm(axis)), 1e-9)
        self._insets[end_index] = max(float((gripper - edge) @ axis), 0.0)
        self._constraints[end_index] = create_grasp_constraint(
            self.client_id, holder.body_id, holder.end_effector_link_index, self.body_id,
            segment, gripper, p.JOINT_POINT2POINT, GRASP_MAX_FORCE_N,
        )
        self._holders[end_index] = holder

    def release(self, end_index: int) -> None:
        """Let go of end ``end_index`` (no-op if it is free).

        The gripper and the cloth collide again once they are ``RELEASE_CLEARANCE_M`` apart.
        """
        _check_end_index(end_index)
        if end_index in self._constraints:
            p.removeConstraint(self._constraints.pop(end_index), physicsClientId=self.client_id)
            self._released.append((end_index, self._holders.pop(end_index)))
            self._insets.pop(end_index, None)

    def offer_grasp(self, end_index: int, holder: Grasper, tolerance_m: float = 0.04) -> None:
        """Let ``holder``'s gripper pinch end ``end_index`` as soon as it comes within
        ``tolerance_m`` of it (checked at every :meth:`update`: the gripper closes when it is
        there, as a robot's grasp routine would)."""
        _check_end_index(end_index)
        self._offers[end_index] = (holder, positive_number(tolerance_m, "tolerance_m"))

    def touching(self, body_id: int) -> bool:
        """Whether the strip touches the body ``body_id`` (contacts of the last physics step)."""
        return bool(p.getContactPoints(self.body_id, body_id, physicsClientId=self.client_id))

    def update(self) -> None:
        """Per-control-step bookkeeping: close offered grasps whose gripper has arrived; track
        the largest stretch (while held by both); restore contacts with grippers that have moved
        away."""
        ends = self.end_points_m()
        for end_index, (holder, tolerance) in list(self._offers.items()):
            gap = float(np.linalg.norm(holder.end_effector_position_m() - ends[end_index]))
            if end_index not in self._constraints and gap <= tolerance:
                self.attach(end_index, holder, tolerance)
                del self._offers[end_index]
        self._max_stretch = max(self._max_stretch, self.stretch())
        held = self.held_length_m
        if held is not None:
            grippers = self.grasp_points_m()
            self._max_held_stretch_m = max(self._max_held_stretch_m,
                                           float(np.linalg.norm(grippers[0] - grippers[1])) - held)
        self._released = _restore_released_contacts(
            self._released, self.end_points_m(), self.client_id, self.body_id,
            self._end_segments)

    def _end_segments(self, end_index: int) -> list[int]:
        # The two plates next to a held edge can touch the gripper's links.
        return self.segment_link_indices[:2] if end_index == 0 else self.segment_link_indices[-2:]


def _restore_released_contacts(
    released: list[tuple[int, Grasper]],
    grasp_points_m: np.ndarray,
    client_id: int,
    payload_body_id: int,
    payload_links_of_end: Callable[[int], list[int]],
) -> list[tuple[int, Grasper]]:
    """Re-enable gripper-payload collisions for released ends the gripper has left.

    Returns
    -------
    list of (int, Grasper)
        The released ends still waiting.
    """
    waiting = []
    for end_index, holder in released:
        gap = np.linalg.norm(holder.end_effector_position_m() - grasp_points_m[end_index])
        if gap > RELEASE_CLEARANCE_M:
            set_collisions_between(client_id, payload_body_id, payload_links_of_end(end_index),
                                   holder.body_id, list(holder.arm_link_indices), enabled=True)
        else:
            waiting.append((end_index, holder))
    return waiting


def _check_end_index(end_index: int) -> None:
    if end_index not in (0, 1):
        raise ValueError(f"end_index: must be 0 or 1, got {end_index!r}")
