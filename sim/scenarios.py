"""Scenario set-ups: the robots, payloads and fixed obstacles of each thesis experiment.

- :func:`build_aerial_transport`: two hexacopters with 2-DoF arms holding the bar (thesis 6.1);
- :func:`build_tracks`: one Pioneer-sized ground robot (thesis 5.5);
- :func:`build_hang_dry`: two ground robots with 4-DoF arms holding the cloth, and the hanger
  (thesis 6.2);
- :func:`build_hang_dry_mission`: the whole hang-dry mission's world: the two robots at their
  starts with their arms mounted toward each other, the cloth lying flat on its pile (grasped
  when the grippers reach its ends), the hanger.

Obstacles that change per run are added by the caller (``World.add_obstacle`` or the world's
obstacle timeline).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bus.frames import rotation_about_z
from bus.models import (
    BAR_URDF,
    CLOTH_URDF,
    HEXACOPTER_ARM_URDF,
    PIONEER_ARM_URDF,
    model_path,
    mounted_arm_model,
)
from bus.properties import BarProperties, ClothProperties, HexacopterProperties, arm_tip_offset_m
from bus.robots import AERIAL_TRANSPORT_ROBOTS, HANG_DRY_ROBOTS, TRACKS_ROBOT
from bus.validation import finite_number, finite_vector, non_negative_number
from sim.hexacopter import Hexacopter
from sim.payloads import Bar, Cloth
from sim.pioneer import PioneerArm
from sim.world import Obstacle, World

AERIAL_NAMES = AERIAL_TRANSPORT_ROBOTS
BAR_NAME = "bar"
TRACKS_NAME = TRACKS_ROBOT
HANG_DRY_NAMES = HANG_DRY_ROBOTS
CLOTH_NAME = "cloth"
HANGER_NAME = "hanger"


@dataclass(frozen=True)
class AerialTransportSetup:
    """The aerial-transport system: ``hexacopters[i]`` holds bar end ``i``."""

    hexacopters: tuple[Hexacopter, Hexacopter]
    bar: Bar


@dataclass(frozen=True)
class TracksSetup:
    """The tracks system: one ground robot."""

    robot: PioneerArm


@dataclass(frozen=True)
class HangDrySetup:
    """The hang-dry system: ``robots[i]`` holds cloth end ``i``; the hanger is an obstacle."""

    robots: tuple[PioneerArm, PioneerArm]
    cloth: Cloth
    hanger: Obstacle


def aerial_vehicle_positions(
    bar_pose: Sequence[float],
    arm_joint_positions_rad: Sequence[Sequence[float]],
    vehicle_properties: HexacopterProperties,
    grasp_separation_m: float,
) -> np.ndarray:
    """Vehicle positions that put each gripper on its bar end, vehicles level at the bar's yaw.

    With bar centre ``c``, yaw ``psi``, ``R = R_z(psi)`` and ``s`` the grasp separation:
    ``g_i = c + R [(-1)^(i+1) s / 2, 0, 0]`` and ``p_i = g_i - R p_e(eta_i)``, ``p_e`` from
    :func:`sim.hexacopter.arm_tip_offset_m`.

    Parameters
    ----------
    bar_pose : sequence of 4 float
        ``[x_o, y_o, z_o, psi_o]`` of the bar centre (thesis's q) [m, rad].
    arm_joint_positions_rad : sequence of 2 sequences of 2 float
        ``[[eta_11, eta_12], [eta_21, eta_22]]`` [rad].
    vehicle_properties : HexacopterProperties
    grasp_separation_m : float

    Returns
    -------
    np.ndarray, shape (2, 3)
        Base-frame positions of vehicles 1 and 2, world frame [m].
    """
    pose = finite_vector(bar_pose, 4, "bar_pose")
    arms = np.array(arm_joint_positions_rad, dtype=float)
    if arms.shape != (2, 2) or not np.all(np.isfinite(arms)):
        raise ValueError(f"arm_joint_positions_rad: must be 2 x 2 finite angles, got {arms!r}")
    rotation = rotation_about_z(pose[3])
    half = 0.5 * grasp_separation_m
    positions = []
    for index, side in enumerate((-1.0, 1.0)):
        grasp_point = pose[:3] + rotation @ np.array([side * half, 0.0, 0.0])
        tip = arm_tip_offset_m(vehicle_properties.arm_mount_m,
                               vehicle_properties.arm_link_lengths_m, arms[index])
        positions.append(grasp_point - rotation @ tip)
    return np.array(positions)


def build_aerial_transport(
    world: World,
    start_pose: Sequence[float],
    arm_joint_positions_rad: Sequence[Sequence[float]] = ((0.0, 0.0), (0.0, 0.0)),
) -> AerialTransportSetup:
    """Two hexacopters holding the bar rigidly at its grasp points, 1.5 m apart.

    The vehicles spawn level at the bar's yaw with their grippers on the bar ends, grasp them
    (fixed constraints), and hold their spawn positions; each feeds forward half the bar's mass.
    Vehicle 2's wrist joint (``eta_22``) is unpowered: it follows from the other three arm
    joints through the closed chain, as in the thesis's state ``q``.
    With ``z_o`` equal to the bar radius the bar starts resting on the ground.

    Parameters
    ----------
    world : World
    start_pose : sequence of 4 float
        ``[x_o, y_o, z_o, psi_o]`` of the bar centre [m, rad]; ``z_o`` >= the bar radius.
    arm_joint_positions_rad : 2 x 2 angles
        Initial arm angles of vehicles 1 and 2 [rad].

    Returns
    -------
    AerialTransportSetup
    """
    pose = finite_vector(start_pose, 4, "start_pose")
    bar_properties = BarProperties.from_urdf(model_path(BAR_URDF))
    if pose[2] < bar_properties.radius_m - 1e-9:
        raise ValueError(
            f"start_pose z_o = {pose[2]} m puts the bar (radius {bar_properties.radius_m} m) "
            "into the ground"
        )
    vehicle_properties = HexacopterProperties.from_urdf(model_path(HEXACOPTER_ARM_URDF))
    positions = aerial_vehicle_positions(pose, arm_joint_positions_rad, vehicle_properties,
                                         bar_properties.grasp_separation_m)
    bar = world.add_bar(BAR_NAME, pose[:3], pose[3])
    vehicles = []
    for index, name in enumerate(AERIAL_NAMES):
        # The chain vehicle-arm-bar-arm-vehicle is closed: eta_22 follows from the other
        # three joints (thesis 2.2.2), so vehicle 2's wrist is left unpowered.
        vehicle = world.spawn_hexacopter(name, positions[index], pose[3],
                                         arm_joint_positions_rad[index],
                                         passive_arm_joints=(1,) if index == 1 else ())
        bar.attach(index, vehicle)
        vehicle.payload_mass_kg = 0.5 * bar.properties.mass_kg
        vehicles.append(vehicle)
    return AerialTransportSetup((vehicles[0], vehicles[1]), bar)


def build_tracks(world: World, start_pose: Sequence[float] = (0.0, 0.0, 0.0)) -> TracksSetup:
    """One ground robot at ``start_pose = [x, y, psi]`` [m, m, rad], arm in its zero pose."""
    pose = finite_vector(start_pose, 3, "start_pose")
    return TracksSetup(world.spawn_pioneer(TRACKS_NAME, pose[:2], pose[2]))


def default_hanger_spec(start_x_m: float = 0.0) -> dict:
    """The hanger of :func:`build_hang_dry`: a 1.2 m bar along world y, 0.55 m high, 3 m ahead.

    Returns
    -------
    dict
        An obstacle spec (see :mod:`sim.obstacles`).
    """
    return {
        "name": HANGER_NAME,
        "hanger": {
            "center": [start_x_m + 3.0, 0.0],
            "yaw": 0.5 * np.pi,
            "bar_length": 1.2,
            "bar_height": 0.55,
            "bar_radius": 0.015,
            "post_radius": 0.02,
        },
    }


def build_hang_dry(
    world: World,
    start_x_m: float = 0.0,
    robot_separation_m: float = 1.4,
    hanger_spec: Mapping | None = None,
) -> HangDrySetup:
    """Two ground robots side by side, facing +x, holding the cloth between their grippers.

    ``pioneer_left`` stands at ``y = +separation / 2`` with its arm turned to -y (joint 1 at
    ``-pi/2``), ``pioneer_right`` mirrors it; the cloth hangs between the two grippers
    (pinched at its ends) and the hanger stands ahead.

    Parameters
    ----------
    world : World
    start_x_m : float
        x of both robots [m].
    robot_separation_m : float
        Distance between the two robots' base frames along y [m]; with the default 1.4 m the
        grippers are 0.9 m apart, so the 1.0 m cloth sags (stretch 0.9).
    hanger_spec : Mapping, optional
        Obstacle spec of the hanger; defaults to :func:`default_hanger_spec`.

    Returns
    -------
    HangDrySetup
    """
    start_x = finite_number(start_x_m, "start_x_m")
    separation = finite_number(robot_separation_m, "robot_separation_m")
    # Two footprints (0.38 m wide) must not overlap.
    if separation < 0.4:
        raise ValueError(f"robot_separation_m: must be at least 0.4 m, got {separation}")
    half = 0.5 * np.pi
    left = world.spawn_pioneer(HANG_DRY_NAMES[0], [start_x, 0.5 * separation], 0.0,
                               (-half, 0.0, 0.0, 0.0))
    right = world.spawn_pioneer(HANG_DRY_NAMES[1], [start_x, -0.5 * separation], 0.0,
                                (half, 0.0, 0.0, 0.0))
    cloth = world.add_cloth(CLOTH_NAME, left.end_effector_position_m(),
                            right.end_effector_position_m())
    cloth.attach(0, left)
    cloth.attach(1, right)
    spec = dict(hanger_spec) if hanger_spec is not None else default_hanger_spec(start_x)
    spec.setdefault("name", HANGER_NAME)
    hanger = world.add_obstacle(spec)
    return HangDrySetup((left, right), cloth, hanger)


PILE_NAME = "pile"


def build_hang_dry_mission(
    world: World,
    starts: Sequence[Sequence[float]],
    arm_joints_rad: Sequence[Sequence[float]],
    arm_mount_offset_m: float,
    pile: Mapping,
    cloth_height_m: float,
    hanger: Mapping,
    grasp_tolerance_m: float = 0.04,
) -> HangDrySetup:
    """The hang-dry mission's world (thesis 6.2): robots at their starts, the cloth on its pile.

    ``pioneer_left`` (``starts[0]``) will hold cloth end 0, ``pioneer_right`` end 1. Each arm is
    mounted ``arm_mount_offset_m`` off the middle of its top plate toward the partner
    (:func:`bus.models.mounted_arm_model`: the left robot's to its right, the right robot's to
    its left). The cloth lies flat on the pile across y, its ends at
    ``[x_p, y_p +- rest_length / 2, cloth_height_m]``; each gripper pinches its end when it comes
    within ``grasp_tolerance_m`` (:meth:`sim.payloads.Cloth.offer_grasp`).

    Parameters
    ----------
    world : World
    starts : two base poses ``[x, y, psi]`` [m, m, rad].
    arm_joints_rad : two sets of 4 arm joint angles at the start [rad].
    arm_mount_offset_m : the mounts' offset toward the partner [m], >= 0.
    pile : ``{"center": [x, y], "half_size": [hx, hy], "height": top}`` [m].
    cloth_height_m : the cloth's mid-plane on the pile [m].
    hanger : a hanger obstacle spec (:mod:`sim.obstacles`).
    grasp_tolerance_m : how close a gripper closes on its end [m].
    """
    offset = non_negative_number(arm_mount_offset_m, "arm_mount_offset_m")
    if len(starts) != 2 or len(arm_joints_rad) != 2:
        raise ValueError("starts and arm_joints_rad: need one entry per robot (two)")
    world.add_obstacle({"name": PILE_NAME, "pile": dict(pile)})
    robots = []
    for name, start, joints, side in zip(HANG_DRY_NAMES, starts, arm_joints_rad, (-1.0, 1.0),
                                         strict=True):
        pose = finite_vector(start, 3, f"{name} start")
        model = mounted_arm_model(PIONEER_ARM_URDF, "arm_joint_1", side * offset)
        robots.append(world.add_robot(PioneerArm(world.client_id, name, pose[:2], pose[2],
                                                 joints, urdf_path=model)))
    rest = ClothProperties.from_urdf(model_path(CLOTH_URDF)).rest_length_m
    x, y = finite_vector(pile["center"], 2, "pile.center")
    height = finite_number(cloth_height_m, "cloth_height_m")
    cloth = world.add_cloth(CLOTH_NAME, [x, y + 0.5 * rest, height], [x, y - 0.5 * rest, height])
    for end, robot in enumerate(robots):
        cloth.offer_grasp(end, robot, grasp_tolerance_m)
    spec = dict(hanger)
    spec.setdefault("name", HANGER_NAME)
    return HangDrySetup((robots[0], robots[1]), cloth, world.add_obstacle(spec))
