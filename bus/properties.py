"""Physical constants of the models, parsed from their URDF files with ElementTree.

Like gym-pybullet-drones, each URDF is the single source of truth: the constants that are not
geometry (thrust coefficients, speed limits, grasp separation...) sit in a custom
``<properties .../>`` tag under ``<robot>``, and the rest (masses, joint limits, rotor positions,
wheel radius) is read from the standard URDF elements.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bus.frames import rotation_about_y
from bus.validation import non_negative_number, positive_number

STANDARD_GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class JointSpec:
    """Limits of one actuated URDF joint.

    Attributes
    ----------
    name : str
        URDF joint name.
    lower_rad, upper_rad : float
        Position limits [rad] (``-inf``/``inf`` for continuous joints).
    effort_limit : float
        Maximum motor torque [N m].
    velocity_limit_radps : float
        Maximum joint speed [rad/s].
    """

    name: str
    lower_rad: float
    upper_rad: float
    effort_limit: float
    velocity_limit_radps: float


@dataclass(frozen=True)
class HexacopterProperties:
    """Constants of the hexacopter with a 2-DoF arm.

    Attributes
    ----------
    rotor_count : int
        Number of rotors (6).
    arm_m : float
        Distance from the fuselage centre to each rotor axis [m].
    kf : float
        Thrust coefficient, ``thrust = kf * omega^2`` [N/(rad/s)^2].
    km : float
        Drag-torque coefficient, ``torque = km * omega^2`` [N m/(rad/s)^2].
    max_thrust_per_rotor_n : float
        Largest thrust one rotor produces [N].
    rotor_radius_m : float
        Propeller radius [m].
    spin_directions : tuple of int
        +1 for a rotor turning counter-clockwise seen from above, -1 otherwise.
    max_tilt_rad : float
        Largest tilt of the thrust axis from vertical the position controller asks for [rad].
    rotor_positions_m : np.ndarray, shape (rotor_count, 3)
        Rotor centres in the body frame [m], from the ``rotor_joint_<i>`` origins.
    total_mass_kg : float
        Sum of all link masses [kg].
    arm_joints : tuple of JointSpec
        The two arm joints, base to tip.
    arm_mount_m : np.ndarray, shape (3,)
        Origin of arm joint 1 in the body frame [m].
    arm_link_lengths_m : tuple of float
        Joint 1 to joint 2 and joint 2 to the grasp point, along -z at zero angles [m].
    """

    rotor_count: int
    arm_m: float
    kf: float
    km: float
    max_thrust_per_rotor_n: float
    rotor_radius_m: float
    spin_directions: tuple[int, ...]
    max_tilt_rad: float
    rotor_positions_m: np.ndarray
    total_mass_kg: float
    arm_joints: tuple[JointSpec, ...]
    arm_mount_m: np.ndarray
    arm_link_lengths_m: tuple[float, float]

    @property
    def torque_per_thrust_m(self) -> float:
        """Rotor drag torque per newton of thrust, ``km / kf`` [m]."""
        return self.km / self.kf

    @property
    def max_rotor_speed_radps(self) -> float:
        """Rotor speed at maximum thrust, ``sqrt(max_thrust / kf)`` [rad/s]."""
        return math.sqrt(self.max_thrust_per_rotor_n / self.kf)

    def thrust_to_weight(self, gravity_mps2: float = STANDARD_GRAVITY_MPS2) -> float:
        """Ratio of the summed maximum thrust to the vehicle's weight (no payload)."""
        return self.rotor_count * self.max_thrust_per_rotor_n / (self.total_mass_kg * gravity_mps2)

    @classmethod
    def from_urdf(cls, urdf_path: Path) -> HexacopterProperties:
        """Parse the constants of a hexacopter URDF (see ``bus/models/hexacopter_arm.urdf``)."""
        root = _parse_robot(urdf_path)
        attributes = _properties_tag(root, urdf_path)
        rotor_count = int(_number(attributes, "rotor_count", urdf_path))
        spin_directions = tuple(int(token) for token in _required(attributes, "spin_directions",
                                                                  urdf_path).split())
        if len(spin_directions) != rotor_count or any(d not in (-1, 1) for d in spin_directions):
            raise ValueError(
                f"{urdf_path}: <properties spin_directions>: must hold {rotor_count} values of "
                f"+1 or -1, got {spin_directions}"
            )
        joint_origins = _joint_origins(root)
        rotor_positions = []
        for index in range(rotor_count):
            name = f"rotor_joint_{index}"
            if name not in joint_origins:
                raise ValueError(f"{urdf_path}: missing fixed joint {name!r}")
            rotor_positions.append(joint_origins[name])
        for name in ("arm_joint_1", "arm_joint_2", "wrist_roll_joint"):
            if name not in joint_origins:
                raise ValueError(f"{urdf_path}: missing joint {name!r}")
        return cls(
            rotor_count=rotor_count,
            arm_m=_number(attributes, "arm_m", urdf_path),
            kf=_number(attributes, "kf", urdf_path),
            km=_number(attributes, "km", urdf_path),
            max_thrust_per_rotor_n=_number(attributes, "max_thrust_per_rotor_n", urdf_path),
            rotor_radius_m=_number(attributes, "rotor_radius_m", urdf_path),
            spin_directions=spin_directions,
            max_tilt_rad=_number(attributes, "max_tilt_rad", urdf_path),
            rotor_positions_m=np.array(rotor_positions),
            total_mass_kg=_total_mass(root),
            arm_joints=_actuated_joints(root, ("arm_joint_1", "arm_joint_2"), urdf_path),
            arm_mount_m=joint_origins["arm_joint_1"],
            arm_link_lengths_m=(
                float(-joint_origins["arm_joint_2"][2]),
                float(-joint_origins["wrist_roll_joint"][2]),
            ),
        )


@dataclass(frozen=True)
class PioneerProperties:
    """Constants of the differential-drive base with a 4-DoF arm.

    Attributes
    ----------
    wheel_radius_m : float
        Drive-wheel radius [m].
    axle_length_m : float
        Distance between the two drive wheels' contact points [m].
    footprint_length_m, footprint_width_m : float
        Outer size of the base seen from above, wheels included [m].
    max_linear_speed_mps : float
        Largest forward speed the base controller passes on [m/s].
    max_angular_speed_radps : float
        Largest turn rate the base controller passes on [rad/s].
    total_mass_kg : float
        Sum of all link masses [kg].
    wheel_joints : tuple of JointSpec
        Left and right wheel joints.
    arm_joints : tuple of JointSpec
        The four arm joints, base to tip.
    """

    wheel_radius_m: float
    axle_length_m: float
    footprint_length_m: float
    footprint_width_m: float
    max_linear_speed_mps: float
    max_angular_speed_radps: float
    total_mass_kg: float
    wheel_joints: tuple[JointSpec, ...]
    arm_joints: tuple[JointSpec, ...]

    @classmethod
    def from_urdf(cls, urdf_path: Path) -> PioneerProperties:
        """Parse the constants of a ground-robot URDF (see ``bus/models/pioneer_arm.urdf``)."""
        root = _parse_robot(urdf_path)
        attributes = _properties_tag(root, urdf_path)
        return cls(
            wheel_radius_m=_number(attributes, "wheel_radius_m", urdf_path),
            axle_length_m=_number(attributes, "axle_length_m", urdf_path),
            footprint_length_m=_number(attributes, "footprint_length_m", urdf_path),
            footprint_width_m=_number(attributes, "footprint_width_m", urdf_path),
            max_linear_speed_mps=_number(attributes, "max_linear_speed_mps", urdf_path),
            max_angular_speed_radps=_number(attributes, "max_angular_speed_radps", urdf_path),
            total_mass_kg=_total_mass(root),
            wheel_joints=_actuated_joints(root, ("left_wheel_joint", "right_wheel_joint"),
                                          urdf_path),
            arm_joints=_actuated_joints(
                root, ("arm_joint_1", "arm_joint_2", "arm_joint_3", "arm_joint_4"), urdf_path
            ),
        )


@dataclass(frozen=True)
class BarProperties:
    """Constants of the carried bar.

    Attributes
    ----------
    grasp_separation_m : float
        Distance between the two grasp points, symmetric about the centre along bar x [m].
    radius_m, length_m : float
        Tube radius and full length [m].
    mass_kg : float
        Bar mass [kg].
    """

    grasp_separation_m: float
    radius_m: float
    length_m: float
    mass_kg: float

    @classmethod
    def from_urdf(cls, urdf_path: Path) -> BarProperties:
        """Parse the constants of the bar URDF (see ``bus/models/bar.urdf``)."""
        root = _parse_robot(urdf_path)
        attributes = _properties_tag(root, urdf_path)
        properties = cls(
            grasp_separation_m=_number(attributes, "grasp_separation_m", urdf_path),
            radius_m=_number(attributes, "radius_m", urdf_path),
            length_m=_number(attributes, "length_m", urdf_path),
            mass_kg=_total_mass(root),
        )
        if properties.grasp_separation_m > properties.length_m:
            raise ValueError(f"{urdf_path}: grasp_separation_m exceeds length_m")
        return properties


@dataclass(frozen=True)
class ClothProperties:
    """Constants of the cloth strip.

    Attributes
    ----------
    rest_length_m : float
        Length of the strip between its two grasp points [m] (the length limit).
    segment_count : int
        Number of plates.
    segment_length_m, width_m, thickness_m : float
        Size of one plate [m].
    fold_friction_nm : float
        Friction torque of each hinge, which damps flapping [N m].
    air_damping_per_s : float
        PyBullet linear and angular damping of the strip [1/s].
    mass_kg : float
        Strip mass [kg].
    """

    rest_length_m: float
    segment_count: int
    segment_length_m: float
    width_m: float
    thickness_m: float
    fold_friction_nm: float
    air_damping_per_s: float
    mass_kg: float

    @classmethod
    def from_urdf(cls, urdf_path: Path) -> ClothProperties:
        """Parse the constants of the cloth URDF (see ``bus/models/cloth.urdf``)."""
        root = _parse_robot(urdf_path)
        attributes = _properties_tag(root, urdf_path)
        properties = cls(
            rest_length_m=_number(attributes, "rest_length_m", urdf_path),
            segment_count=int(_number(attributes, "segment_count", urdf_path)),
            segment_length_m=_number(attributes, "segment_length_m", urdf_path),
            width_m=_number(attributes, "width_m", urdf_path),
            thickness_m=_number(attributes, "thickness_m", urdf_path),
            fold_friction_nm=_number(attributes, "fold_friction_nm", urdf_path,
                                     non_negative_number),
            air_damping_per_s=_number(attributes, "air_damping_per_s", urdf_path,
                                      non_negative_number),
            mass_kg=_total_mass(root),
        )
        chain_length = properties.segment_count * properties.segment_length_m
        if not math.isclose(chain_length, properties.rest_length_m, rel_tol=1e-6):
            raise ValueError(
                f"{urdf_path}: rest_length_m {properties.rest_length_m} differs from "
                f"segment_count * segment_length_m = {chain_length}"
            )
        return properties


def _parse_robot(urdf_path: Path) -> ElementTree.Element:
    root = ElementTree.parse(urdf_path).getroot()
    if root.tag != "robot":
        raise ValueError(f"{urdf_path}: root element is <{root.tag}>, expected <robot>")
    return root


def _properties_tag(root: ElementTree.Element, urdf_path: Path) -> dict[str, str]:
    tag = root.find("properties")
    if tag is None:
        raise ValueError(f"{urdf_path}: no <properties .../> tag under <robot>")
    return dict(tag.attrib)


def _required(attributes: dict[str, str], name: str, urdf_path: Path) -> str:
    if name not in attributes:
        raise ValueError(f"{urdf_path}: <properties> lacks the attribute {name!r}")
    return attributes[name]


def _number(attributes: dict[str, str], name: str, urdf_path: Path,
            check: Callable[[object, str], float] = positive_number) -> float:
    """The attribute ``name`` as a number passed through ``check`` (:mod:`bus.validation`), its
    message naming the URDF file and the attribute."""
    text = _required(attributes, name, urdf_path)
    field_name = f"{urdf_path}: <properties {name}>"
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{field_name}: must be a number, got {text!r}") from None
    return check(value, field_name)


def _total_mass(root: ElementTree.Element) -> float:
    return float(sum(float(mass.attrib["value"]) for mass in root.iter("mass")))


def _joint_origins(root: ElementTree.Element) -> dict[str, np.ndarray]:
    origins = {}
    for joint in root.findall("joint"):
        origin = joint.find("origin")
        xyz = origin.attrib.get("xyz", "0 0 0") if origin is not None else "0 0 0"
        origins[joint.attrib["name"]] = np.array([float(token) for token in xyz.split()])
    return origins


def _actuated_joints(
    root: ElementTree.Element, names: tuple[str, ...], urdf_path: Path
) -> tuple[JointSpec, ...]:
    joints = {joint.attrib["name"]: joint for joint in root.findall("joint")}
    specs = []
    for name in names:
        if name not in joints:
            raise ValueError(f"{urdf_path}: missing joint {name!r}")
        joint = joints[name]
        limit = joint.find("limit")
        if limit is None:
            raise ValueError(f"{urdf_path}: joint {name!r} has no <limit>")
        continuous = joint.attrib.get("type") == "continuous"
        specs.append(
            JointSpec(
                name=name,
                lower_rad=-math.inf if continuous else float(limit.attrib["lower"]),
                upper_rad=math.inf if continuous else float(limit.attrib["upper"]),
                effort_limit=float(limit.attrib["effort"]),
                velocity_limit_radps=float(limit.attrib["velocity"]),
            )
        )
    return tuple(specs)


def arm_tip_offset_m(
    arm_mount_m: np.ndarray, link_lengths_m: tuple[float, float], joint_positions_rad: np.ndarray
) -> np.ndarray:
    """Grasp point of the hanging 2-DoF arm in the body frame.

    ``p_e = p_mount + R_y(eta_1) [0, 0, -l_1] + R_y(eta_1 + eta_2) [0, 0, -l_2]``.

    Parameters
    ----------
    arm_mount_m : np.ndarray, shape (3,)
        Joint-1 origin in the body frame [m].
    link_lengths_m : tuple of float
        ``(l_1, l_2)`` [m].
    joint_positions_rad : np.ndarray, shape (2,)
        ``(eta_1, eta_2)`` [rad].

    Returns
    -------
    np.ndarray, shape (3,)
    """
    eta = np.asarray(joint_positions_rad, dtype=float)
    down = np.array([0.0, 0.0, -1.0])
    return (
        np.asarray(arm_mount_m, dtype=float)
        + rotation_about_y(eta[0]) @ (link_lengths_m[0] * down)
        + rotation_about_y(eta[0] + eta[1]) @ (link_lengths_m[1] * down)
    )
