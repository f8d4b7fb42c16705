"""The hang-dry robots' body model, read from the simulator's URDF files, and its kinematics.

One source of dimensions: :func:`read_robot_body` and :func:`read_cloth` parse the same URDF files
the simulator loads (``bus/models/pioneer_arm.urdf``, ``bus/models/cloth.urdf``): joint origins and
limits, the top plate's collision box and the ``<properties .../>`` tag, with ElementTree as
:mod:`bus.properties` does (this package does not import the simulator).

State of one robot ``q_i = [x_b, y_b, psi_b, q1, q2, q3, q4]`` (world frame W: base origin on the
ground below the drive axle, heading psi counter-clockwise from x; arm joints), of the pair
``q = [q_left; q_right]`` (N = 14). The arm's joint 1 yaws about the base z axis at the mount
``m_i = [m_x, s_i delta, m_z]`` (base frame; ``delta`` the offset toward the partner, ``s_i = -1``
for the left robot, whose partner is on its right, ``+1`` for the right one); joints 2-4 pitch
(positive tilts link 2 forward, bends links 3-4 down). In the arm's vertical plane (``r`` along
``[cos q1, sin q1]`` of the base frame, ``z`` up), from the shoulder ``S = m + [0, 0, h_s]``::

    elbow   P3 = S  + l2 [sin q2,            cos q2]
    wrist   P4 = P3 + l3 [cos(q2 + q3),     -sin(q2 + q3)]
    gripper E  = P4 + l4 [cos(q2 + q3 + q4), -sin(q2 + q3 + q4)]

and the base frame maps to W by ``p_W = [x_b, y_b, 0] + R_z(psi) p_B``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._checks import positive_number

__all__ = [
    "RobotBody",
    "ClothBody",
    "read_robot_body",
    "read_cloth",
    "arm_points",
    "end_effectors",
    "footprint_centres",
    "arm_joints_for",
    "gripper_of",
    "ROBOT_STATE_NAMES",
    "STATE_NAMES",
    "SIDES",
]

#: variables of one robot's state, in order
ROBOT_STATE_NAMES = ("x", "y", "heading", "q1", "q2", "q3", "q4")
#: the pair's state: left robot then right robot
STATE_NAMES = tuple(f"{robot}_{name}" for robot in ("left", "right") for name in ROBOT_STATE_NAMES)
#: sign of each robot's mount offset along its own y axis (toward the partner in the carry)
SIDES = (-1.0, 1.0)

_ARM_JOINTS = ("arm_joint_1", "arm_joint_2", "arm_joint_3", "arm_joint_4")
#: link 4 elevations the inverse kinematics tries, -80 .. +80 degrees by 5
_PITCHES = np.radians(np.arange(-80.0, 81.0, 5.0))


@dataclass(frozen=True)
class RobotBody:
    """Dimensions of one mobile manipulator (base frame B, metres, radians).

    Attributes
    ----------
    footprint_centre_m : (2,) centre of the top plate seen from above, in B.
    footprint_half_m : (2,) its half length and half width.
    base_radius_m : radius of the disc around the footprint centre that covers the footprint.
    base_height_m : height of the top plate's upper face.
    mount_m : (3,) origin of arm joint 1 in B before the offset toward the partner.
    mount_offset_m : that offset, ``delta`` (along B's y, signed by :data:`SIDES`).
    shoulder_height_m : joint 2 above joint 1.
    link_lengths_m : (3,) ``l2, l3, l4`` (joint 2 -> 3 -> 4 -> gripper).
    joint_lower_rad, joint_upper_rad, joint_speed_rad_s : (4,) arm joint limits.
    link_radius_m : radius of the capsules around the arm's links.
    gripper_radius_m : radius of the gripper sphere.
    max_speed_m_s, max_turn_rate_rad_s : the base's hardware limits.
    """

    footprint_centre_m: np.ndarray
    footprint_half_m: np.ndarray
    base_radius_m: float
    base_height_m: float
    mount_m: np.ndarray
    mount_offset_m: float
    shoulder_height_m: float
    link_lengths_m: np.ndarray
    joint_lower_rad: np.ndarray
    joint_upper_rad: np.ndarray
    joint_speed_rad_s: np.ndarray
    link_radius_m: float
    gripper_radius_m: float
    max_speed_m_s: float
    max_turn_rate_rad_s: float

    def mount(self, side: float) -> np.ndarray:
        """The arm mount (3,) in B for a robot on ``side`` (-1 left robot, +1 right robot)."""
        return self.mount_m + np.array([0.0, side * self.mount_offset_m, 0.0])

    @property
    def reach_m(self) -> float:
        """Largest distance from the shoulder to the gripper, ``l2 + l3 + l4``."""
        return float(self.link_lengths_m.sum())


@dataclass(frozen=True)
class ClothBody:
    """The cloth strip: ``rest_length_m`` between its free edges, ``width_m`` across,
    ``thickness_m``."""

    rest_length_m: float
    width_m: float
    thickness_m: float


def _root(path: Path) -> ElementTree.Element:
    try:
        root = ElementTree.parse(path).getroot()
    except FileNotFoundError:
        raise ValueError(f"{path}: no such URDF file") from None
    if root.tag != "robot":
        raise ValueError(f"{path}: root element is <{root.tag}>, expected <robot>")
    return root


def _numbers(text: str | None, count: int, where: str) -> np.ndarray:
    values = np.array([float(v) for v in (text or "").split()])
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{where}: expected {count} finite numbers, got {text!r}")
    return values


def _joint(root: ElementTree.Element, name: str, path: Path) -> ElementTree.Element:
    for joint in root.findall("joint"):
        if joint.attrib.get("name") == name:
            return joint
    raise ValueError(f"{path}: missing joint {name!r}")


def _origin(element: ElementTree.Element, where: str) -> np.ndarray:
    origin = element.find("origin")
    return _numbers(origin.attrib.get("xyz", "0 0 0") if origin is not None else "0 0 0", 3,
                    f"{where} origin xyz")


def _collision(root: ElementTree.Element, link: str, name: str | None, path: Path
               ) -> ElementTree.Element:
    for element in root.findall("link"):
        if element.attrib.get("name") != link:
            continue
        for collision in element.findall("collision"):
            if name is None or collision.attrib.get("name") == name:
                return collision
    raise ValueError(f"{path}: link {link!r} has no collision {name or ''!r}")


def _attribute(root: ElementTree.Element, name: str, path: Path) -> float:
    tag = root.find("properties")
    if tag is None or name not in tag.attrib:
        raise ValueError(f"{path}: <properties> lacks the attribute {name!r}")
    return positive_number(float(tag.attrib[name]), f"{path}: <properties {name}>")


def read_robot_body(urdf_path: str | Path, mount_offset_m: float) -> RobotBody:
    """The body model of ``pioneer_arm.urdf`` with the arm mounted ``mount_offset_m`` toward the
    partner.

    Raises
    ------
    ValueError
        A missing joint, link, collision box or property (the message names it and the file).
    """
    path = Path(urdf_path)
    root = _root(path)
    plate = _collision(root, "base_link", "top_plate", path)
    plate_origin = _origin(plate, f"{path} top_plate")
    box = plate.find("geometry/box")
    if box is None:
        raise ValueError(f"{path}: top_plate collision is not a box")
    plate_size = _numbers(box.attrib.get("size"), 3, f"{path} top_plate size")
    origins = {name: _origin(_joint(root, name, path), f"{path} joint {name}")
               for name in (*_ARM_JOINTS, "end_effector_joint")}
    limits = []
    for name in _ARM_JOINTS:
        limit = _joint(root, name, path).find("limit")
        if limit is None:
            raise ValueError(f"{path}: joint {name!r} has no <limit>")
        limits.append([float(limit.attrib[k]) for k in ("lower", "upper", "velocity")])
    limits_array = np.array(limits)
    gripper = _collision(root, "end_effector", None, path).find("geometry/sphere")
    link = _collision(root, "arm_link_3", None, path).find("geometry/box")
    if gripper is None or link is None:
        raise ValueError(f"{path}: end_effector needs a sphere and arm_link_3 a box collision")
    link_size = _numbers(link.attrib.get("size"), 3, f"{path} arm_link_3 size")
    half = plate_size[:2] / 2.0
    return RobotBody(
        footprint_centre_m=plate_origin[:2].copy(),
        footprint_half_m=half,
        base_radius_m=float(np.hypot(*half)),
        base_height_m=float(plate_origin[2] + plate_size[2] / 2.0),
        mount_m=origins["arm_joint_1"].copy(),
        mount_offset_m=float(mount_offset_m),
        shoulder_height_m=float(origins["arm_joint_2"][2]),
        link_lengths_m=np.array([origins["arm_joint_3"][2], origins["arm_joint_4"][0],
                                 origins["end_effector_joint"][0]]),
        joint_lower_rad=limits_array[:, 0].copy(),
        joint_upper_rad=limits_array[:, 1].copy(),
        joint_speed_rad_s=limits_array[:, 2].copy(),
        link_radius_m=float(np.hypot(link_size[1], link_size[2]) / 2.0),
        gripper_radius_m=float(gripper.attrib["radius"]),
        max_speed_m_s=_attribute(root, "max_linear_speed_mps", path),
        max_turn_rate_rad_s=_attribute(root, "max_angular_speed_radps", path),
    )


def read_cloth(urdf_path: str | Path) -> ClothBody:
    """Rest length, width and thickness from the cloth URDF's ``<properties>`` tag."""
    path = Path(urdf_path)
    root = _root(path)
    return ClothBody(_attribute(root, "rest_length_m", path), _attribute(root, "width_m", path),
                     _attribute(root, "thickness_m", path))


# ---------------------------------------------------------------------------------- kinematics
def _robot_state(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 7:
        raise ValueError(f"q: expected 7 state variables per robot, got shape {q.shape}")
    return q


def arm_points(q: np.ndarray, body: RobotBody, side: float) -> np.ndarray:
    """World positions of the arm's joints and gripper.

    Parameters
    ----------
    q : (..., 7) one robot's states ``[x_b, y_b, psi_b, q1, q2, q3, q4]``.
    body : the body model.
    side : -1 for the left robot, +1 for the right one (:data:`SIDES`).

    Returns
    -------
    (..., 5, 3) mount, shoulder S, elbow P3, wrist P4, gripper E (see the module docstring).
    """
    q = _robot_state(q)
    l2, l3, l4 = body.link_lengths_m
    q2, q3, q4 = q[..., 4], q[..., 5], q[..., 6]
    radial = np.stack([np.zeros_like(q2), l2 * np.sin(q2), l2 * np.sin(q2)
                       + l3 * np.cos(q2 + q3), l2 * np.sin(q2) + l3 * np.cos(q2 + q3)
                       + l4 * np.cos(q2 + q3 + q4)], axis=-1)
    height = np.stack([np.zeros_like(q2), l2 * np.cos(q2), l2 * np.cos(q2)
                       - l3 * np.sin(q2 + q3), l2 * np.cos(q2) - l3 * np.sin(q2 + q3)
                       - l4 * np.sin(q2 + q3 + q4)], axis=-1) + body.shoulder_height_m
    radial = np.concatenate([np.zeros_like(radial[..., :1]), radial], axis=-1)
    height = np.concatenate([np.zeros_like(height[..., :1]), height], axis=-1)
    mount = body.mount(side)
    yaw = q[..., 3:4]
    local_x = mount[0] + radial * np.cos(yaw)
    local_y = mount[1] + radial * np.sin(yaw)
    local_z = mount[2] + height
    psi = q[..., 2:3]
    cos, sin = np.cos(psi), np.sin(psi)
    world_x = q[..., 0:1] + cos * local_x - sin * local_y
    world_y = q[..., 1:2] + sin * local_x + cos * local_y
    return np.stack([world_x, world_y, local_z], axis=-1)


def gripper_of(q: Any, body: RobotBody, side: float, cos: Callable = math.cos,
               sin: Callable = math.sin) -> tuple[Any, Any, Any]:
    """The gripper's world position ``(x, y, z)`` of one robot state, for any scalar algebra.

    ``q`` is indexable by 0..6 (floats, numpy arrays, or casadi symbols with their ``cos`` and
    ``sin``); the expression is the module docstring's, gripper only. The demonstration
    optimizer uses it symbolically; :func:`arm_points` is the vectorized numpy form.
    """
    x, y, psi, q1, q2, q3, q4 = (q[i] for i in range(7))
    l2, l3, l4 = (float(v) for v in body.link_lengths_m)
    radial = l2 * sin(q2) + l3 * cos(q2 + q3) + l4 * cos(q2 + q3 + q4)
    height = body.shoulder_height_m + l2 * cos(q2) - l3 * sin(q2 + q3) - l4 * sin(q2 + q3 + q4)
    mount = body.mount(side)
    local_x = float(mount[0]) + radial * cos(q1)
    local_y = float(mount[1]) + radial * sin(q1)
    return (x + cos(psi) * local_x - sin(psi) * local_y,
            y + sin(psi) * local_x + cos(psi) * local_y, float(mount[2]) + height)


def end_effectors(q: np.ndarray, body: RobotBody) -> np.ndarray:
    """Grippers of both robots (..., 2, 3) from pair states (..., 14)."""
    q = np.asarray(q, dtype=float)
    return np.stack([arm_points(q[..., 7 * i:7 * i + 7], body, side)[..., -1, :]
                     for i, side in enumerate(SIDES)], axis=-2)


def footprint_centres(q: np.ndarray, body: RobotBody) -> np.ndarray:
    """Footprint centres (..., 2, 2) in W of both robots from pair states (..., 14)."""
    q = np.asarray(q, dtype=float)
    centres = []
    for i in range(2):
        x, y, psi = q[..., 7 * i], q[..., 7 * i + 1], q[..., 7 * i + 2]
        cx, cy = body.footprint_centre_m
        centres.append(np.stack([x + np.cos(psi) * cx - np.sin(psi) * cy,
                                 y + np.sin(psi) * cx + np.cos(psi) * cy], axis=-1))
    return np.stack(centres, axis=-2)


def arm_joints_for(gripper_base_m: np.ndarray, body: RobotBody, side: float,
                   margin_rad: float = 0.1, nominal_rad: np.ndarray | None = None
                   ) -> np.ndarray:
    """Inverse kinematics: arm joints (4,) that put the gripper at a point of the base frame.

    ``q1 = atan2`` of the point seen from the mount; then, for the link-4 elevation ``phi`` among
    ``-80 .. +80`` degrees, the wrist ``W = E - l4 [cos phi, sin phi]`` and the elbow-up two-link
    solution from the shoulder; among the ``phi`` whose joints lie ``margin_rad`` inside the
    limits, the one whose ``q2, q3, q4`` are nearest to ``nominal_rad`` (3,) wins (so the arm
    keeps one posture from via-point to via-point), or without it the one whose ``|W - S|`` is
    nearest to 70 % of ``l2 + l3`` (the well-conditioned middle of the workspace).

    Raises
    ------
    ValueError
        The point is out of reach within the joint limits.
    """
    point = np.asarray(gripper_base_m, dtype=float) - body.mount(side)
    l2, l3, l4 = body.link_lengths_m
    q1 = math.atan2(point[1], point[0])
    radial = math.hypot(point[0], point[1])
    height = point[2] - body.shoulder_height_m
    phi = _PITCHES
    wr, wz = radial - l4 * np.cos(phi), height - l4 * np.sin(phi)
    reach = np.hypot(wr, wz)
    ok = (reach > abs(l2 - l3)) & (reach < l2 + l3)
    phi, wr, wz, reach = phi[ok], wr[ok], wz[ok], reach[ok]
    # elbow angle between links 2 and 3 (law of cosines), elbow up: link 2's elevation is the
    # direction to the wrist plus the angle at the shoulder
    elbow = np.arccos(np.clip((l2**2 + l3**2 - reach**2) / (2.0 * l2 * l3), -1.0, 1.0))
    shoulder = np.arctan2(wz, wr) + np.arcsin(np.clip(l3 * np.sin(elbow) / reach, -1.0, 1.0))
    q2 = 0.5 * math.pi - shoulder
    q3 = -(shoulder - (math.pi - elbow)) - q2
    joints = np.column_stack([np.full(len(phi), q1), q2, q3, -phi - q2 - q3])
    inside = np.all((joints >= body.joint_lower_rad + margin_rad)
                    & (joints <= body.joint_upper_rad - margin_rad), axis=1)
    if inside.any():
        joints, phi, reach = joints[inside], phi[inside], reach[inside]
        if nominal_rad is None:
            rank = np.abs(reach - 0.7 * (l2 + l3))
        else:
            rank = np.sum((joints[:, 1:] - np.asarray(nominal_rad, dtype=float)) ** 2, axis=1)
        best = min(range(len(rank)), key=lambda i: (round(float(rank[i]), 12), float(phi[i])))
        return joints[best].copy()
    raise ValueError(f"gripper target {np.round(gripper_base_m, 3).tolist()} (base frame) is out "
                     "of the arm's reach within its joint limits")
