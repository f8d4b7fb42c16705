"""Robot and payload models of the simulator: URDF constants, mixer, controllers, behaviour."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from bus.frames import matrix_from_quaternion_xyzw, quaternion_xyzw_from_yaw
from bus.models import BAR_URDF, CLOTH_URDF, HEXACOPTER_ARM_URDF, PIONEER_ARM_URDF, model_path
from bus.properties import (
    STANDARD_GRAVITY_MPS2,
    BarProperties,
    ClothProperties,
    HexacopterProperties,
    PioneerProperties,
    arm_tip_offset_m,
)
from sim.hexacopter import (
    CascadedPositionController,
    HexacopterGains,
    HexacopterSetpoint,
    allocate_rotor_thrusts,
    rotor_mixer_matrix,
)
from sim.payloads import hanging_strip_layout
from sim.pioneer import wheel_speeds_from_twist
from sim.world import World


@pytest.fixture
def world():
    with World(physics_hz=400, control_hz=100) as created:
        yield created


def _pybullet_total_mass(client_id: int, body_id: int) -> float:
    return sum(p.getDynamicsInfo(body_id, link, physicsClientId=client_id)[0]
               for link in range(-1, p.getNumJoints(body_id, physicsClientId=client_id)))


# ------------------------------------------------------------------------------ URDF constants
def test_hexacopter_properties_parsed_from_urdf():
    props = HexacopterProperties.from_urdf(model_path(HEXACOPTER_ARM_URDF))
    assert props.rotor_count == 6
    assert props.arm_m == pytest.approx(0.35)
    assert props.kf == pytest.approx(1.0e-5)
    assert props.km == pytest.approx(1.6e-7)
    assert props.max_thrust_per_rotor_n == pytest.approx(10.0)
    assert props.max_rotor_speed_radps == pytest.approx(1000.0)
    assert props.torque_per_thrust_m == pytest.approx(0.016)
    assert props.spin_directions == (1, -1, 1, -1, 1, -1)
    assert props.total_mass_kg == pytest.approx(2.26)
    assert 2.0 <= props.total_mass_kg <= 3.0
    assert props.thrust_to_weight() == pytest.approx(60.0 / (2.26 * STANDARD_GRAVITY_MPS2))
    # Rotors at the arm length, 60 degrees apart, rotor 0 on +x.
    radii = np.linalg.norm(props.rotor_positions_m[:, :2], axis=1)
    np.testing.assert_allclose(radii, 0.35, atol=1e-6)
    angles = np.arctan2(props.rotor_positions_m[:, 1], props.rotor_positions_m[:, 0])
    np.testing.assert_allclose(np.unwrap(angles), np.arange(6) * np.pi / 3, atol=1e-5)
    assert [joint.name for joint in props.arm_joints] == ["arm_joint_1", "arm_joint_2"]
    assert props.arm_joints[0].effort_limit == pytest.approx(8.4)
    assert props.arm_link_lengths_m == pytest.approx((0.25, 0.2))


def test_pioneer_properties_parsed_from_urdf():
    props = PioneerProperties.from_urdf(model_path(PIONEER_ARM_URDF))
    assert props.wheel_radius_m == pytest.approx(0.0975)
    assert props.axle_length_m == pytest.approx(0.33)
    assert (props.footprint_length_m, props.footprint_width_m) == pytest.approx((0.45, 0.38))
    assert props.max_linear_speed_mps == pytest.approx(1.2)
    assert len(props.arm_joints) == 4
    assert [joint.name for joint in props.wheel_joints] == ["left_wheel_joint",
                                                            "right_wheel_joint"]
    assert math.isinf(props.wheel_joints[0].upper_rad)


def test_payload_properties_parsed_from_urdf():
    bar = BarProperties.from_urdf(model_path(BAR_URDF))
    assert bar.grasp_separation_m == pytest.approx(1.5)
    assert bar.radius_m == pytest.approx(0.05)
    assert bar.mass_kg == pytest.approx(0.4)
    cloth = ClothProperties.from_urdf(model_path(CLOTH_URDF))
    assert cloth.rest_length_m == pytest.approx(1.0)
    assert cloth.segment_count == 10
    assert cloth.mass_kg == pytest.approx(0.2)


def test_models_load_and_match_their_parsed_constants(world):
    """The loaded bodies agree with the <properties> tags: masses, wheel size, footprint."""
    client = world.client_id
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 1.0])
    pioneer = world.spawn_pioneer("pioneer", [3.0, 0.0])
    bar = world.add_bar("bar", [0.0, 3.0, 0.05])
    cloth = world.add_cloth("cloth", [0.0, -3.0, 0.5], [0.8, -3.0, 0.5])
    assert _pybullet_total_mass(client, hexacopter.body_id) == pytest.approx(
        hexacopter.properties.total_mass_kg)
    assert _pybullet_total_mass(client, pioneer.body_id) == pytest.approx(
        pioneer.properties.total_mass_kg)
    assert _pybullet_total_mass(client, bar.body_id) == pytest.approx(bar.properties.mass_kg)
    assert _pybullet_total_mass(client, cloth.body_id) == pytest.approx(cloth.properties.mass_kg)

    # Wheels: true cylinders of the parsed radius, the parsed axle length apart.
    shape = p.getCollisionShapeData(pioneer.body_id, pioneer.wheel_joint_indices[0],
                                    physicsClientId=client)[0]
    assert shape[2] == p.GEOM_CYLINDER
    assert shape[3][1] == pytest.approx(pioneer.properties.wheel_radius_m)
    wheel_centres = [np.array(p.getLinkState(pioneer.body_id, index,
                                             physicsClientId=client)[4])
                     for index in pioneer.wheel_joint_indices]
    assert np.linalg.norm(wheel_centres[0] - wheel_centres[1]) == pytest.approx(
        pioneer.properties.axle_length_m)
    # Footprint: the base and wheels seen from above (AABBs carry ~1 mm of collision margin).
    lower = np.full(3, np.inf)
    upper = -lower
    for link in (-1, *pioneer.wheel_joint_indices):
        box_min, box_max = p.getAABB(pioneer.body_id, link, physicsClientId=client)
        lower, upper = np.minimum(lower, box_min), np.maximum(upper, box_max)
    assert upper[0] - lower[0] == pytest.approx(0.45, abs=0.005)
    assert upper[1] - lower[1] == pytest.approx(0.38, abs=0.005)
    # The cloth starts with its ends where it was asked to.
    np.testing.assert_allclose(cloth.end_points_m(), [[0.0, -3.0, 0.5], [0.8, -3.0, 0.5]],
                               atol=1e-6)


def test_missing_properties_tag_is_reported(tmp_path):
    urdf = tmp_path / "bare.urdf"
    urdf.write_text('<robot name="bare"><link name="base_link"/></robot>')
    with pytest.raises(ValueError, match="properties"):
        BarProperties.from_urdf(urdf)
    urdf.write_text('<robot name="bare"><properties grasp_separation_m="-1" radius_m="0.05" '
                    'length_m="1.6"/><link name="base_link"/></robot>')
    with pytest.raises(ValueError, match=r"bare\.urdf: <properties grasp_separation_m>: "
                                         r"must be > 0, got -1\.0$"):
        BarProperties.from_urdf(urdf)
    urdf.write_text('<robot name="bare"><properties grasp_separation_m="wide" radius_m="0.05" '
                    'length_m="1.6"/><link name="base_link"/></robot>')
    with pytest.raises(ValueError, match=r"<properties grasp_separation_m>: must be a number, "
                                         r"got 'wide'$"):
        BarProperties.from_urdf(urdf)


# ------------------------------------------------------------------------------ mixer and control
def _mixer() -> tuple[HexacopterProperties, np.ndarray]:
    props = HexacopterProperties.from_urdf(model_path(HEXACOPTER_ARM_URDF))
    return props, rotor_mixer_matrix(props.rotor_positions_m, props.spin_directions,
                                     props.torque_per_thrust_m)


def test_mixer_maps_thrusts_to_wrench_and_back():
    props, mixer = _mixer()
    assert mixer.shape == (4, 6)
    equal = np.full(6, 3.0)
    np.testing.assert_allclose(mixer @ equal, [18.0, 0.0, 0.0, 0.0], atol=1e-12)
    # Rotor 0 sits on +x: alone it pitches the nose up (negative torque about y) and, turning
    # counter-clockwise, yaws the body clockwise.
    single = np.zeros(6)
    single[0] = 1.0
    np.testing.assert_allclose(mixer @ single, [1.0, 0.0, -0.35, -0.016], atol=1e-12)
    inverse = np.linalg.pinv(mixer)
    wrench = np.array([22.0, 0.3, -0.2, 0.05])
    thrusts = allocate_rotor_thrusts(wrench, inverse, props.max_thrust_per_rotor_n)
    np.testing.assert_allclose(mixer @ thrusts, wrench, atol=1e-9)


def test_allocation_gives_up_yaw_before_thrust():
    props, mixer = _mixer()
    inverse = np.linalg.pinv(mixer)
    thrusts = allocate_rotor_thrusts([24.0, 0.0, 0.0, 5.0], inverse,
                                     props.max_thrust_per_rotor_n)
    wrench = mixer @ thrusts
    assert np.all(thrusts >= 0.0) and np.all(thrusts <= props.max_thrust_per_rotor_n)
    assert wrench[0] == pytest.approx(24.0)  # collective thrust kept
    # 24 N shared by six rotors leaves 4 N of room below each: the largest yaw torque is
    # 4 N x 6 rotors x 0.016 m.
    assert wrench[3] == pytest.approx(4.0 * 6 * 0.016)


def test_controller_hover_and_tilt_direction():
    mass = 2.0
    controller = CascadedPositionController(HexacopterGains(), mass, np.diag([0.07, 0.07, 0.07]),
                                            max_tilt_rad=0.6, gravity_mps2=9.81)
    level = np.eye(3)
    at_target = HexacopterSetpoint(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), 0.0)
    force = controller.thrust_vector(at_target, [0.0, 0.0, 1.0], np.zeros(3), 0.01)
    np.testing.assert_allclose(force, [0.0, 0.0, mass * 9.81], atol=1e-12)
    wrench = controller.attitude_wrench(force, 0.0, level, np.zeros(3))
    np.testing.assert_allclose(wrench, [mass * 9.81, 0.0, 0.0, 0.0], atol=1e-12)

    # A target 1 m ahead (+x): the thrust tilts forward and the torque pitches the nose down
    # (positive about body y); the tilt stays within the bound.
    ahead = HexacopterSetpoint(np.array([1.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), 0.0)
    controller.reset()
    force = controller.thrust_vector(ahead, [0.0, 0.0, 1.0], np.zeros(3), 0.01)
    assert force[0] > 0.0 and force[1] == pytest.approx(0.0)
    assert np.arctan2(force[0], force[2]) <= 0.6 + 1e-12
    wrench = controller.attitude_wrench(force, 0.0, level, np.zeros(3))
    assert wrench[2] > 0.0 and abs(wrench[1]) < 1e-12
    # A heading error turns the body towards the target yaw (positive torque about z).
    wrench = controller.attitude_wrench([0.0, 0.0, mass * 9.81], 0.3, level, np.zeros(3))
    assert wrench[3] > 0.0


# ------------------------------------------------------------------------------ hexacopter
@pytest.mark.parametrize("physics_hz, control_hz", [(400, 100), (240, 48)])
def test_hexacopter_climbs_to_and_holds_one_metre(physics_hz, control_hz):
    with World(physics_hz, control_hz) as world:
        _climb_and_hold(world)


def _climb_and_hold(world: World) -> None:
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 0.6])
    target = np.array([0.0, 0.0, 1.0])
    hexacopter.set_position_target(target, yaw_rad=0.0)
    world.run_for(4.0)  # settle
    errors = []
    for _ in range(2 * world.control_hz):  # then 2 s of hover, sampled every control step
        world.step_control()
        errors.append(np.linalg.norm(hexacopter.state(world.sim_time_s).position_m - target))
    assert max(errors) < 0.05
    state = hexacopter.state(world.sim_time_s)
    assert np.linalg.norm(state.linear_velocity_mps) < 0.05
    assert np.sum(hexacopter.rotor_thrusts_n) == pytest.approx(
        hexacopter.properties.total_mass_kg * world.gravity_mps2, rel=0.02)


def test_hexacopter_flies_to_a_point_one_metre_away(world):
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 1.0])
    world.run_for(0.5)
    target = np.array([0.6, 0.8, 1.0])  # 1 m away
    hexacopter.set_position_target(target, yaw_rad=0.5)
    world.run_for(2.0)
    midway = hexacopter.state(world.sim_time_s)
    assert np.linalg.norm(midway.position_m - target) > 0.01  # it flies there, no jump
    world.run_for(4.0)
    state = hexacopter.state(world.sim_time_s)
    assert np.linalg.norm(state.position_m - target) < 0.05
    assert state.yaw_rad == pytest.approx(0.5, abs=0.02)


def test_hexacopter_tracks_a_velocity_without_a_position(world):
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 1.0])
    hexacopter.set_position_target(None, velocity_mps=[0.5, -0.2, 0.0], yaw_rad=0.0)
    world.run_for(3.0)
    state = hexacopter.state(world.sim_time_s)
    np.testing.assert_allclose(state.linear_velocity_mps, [0.5, -0.2, 0.0], atol=0.02)
    assert state.position_m[2] == pytest.approx(1.0, abs=0.05)
    hexacopter.hold_position()
    held = hexacopter.setpoint.position_m.copy()
    world.run_for(3.0)
    assert np.linalg.norm(hexacopter.state(world.sim_time_s).position_m - held) < 0.1


def test_open_loop_rotor_thrusts_accelerate_as_newton_says(world):
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 2.0])
    weight = hexacopter.properties.total_mass_kg * world.gravity_mps2
    hexacopter.command_rotor_thrusts(np.full(6, 1.2 * weight / 6.0))
    world.run_for(0.5)
    state = hexacopter.state(world.sim_time_s)
    # a = 0.2 g straight up (PyBullet's default 0.04 1/s damping costs ~1 %).
    assert state.linear_velocity_mps[2] == pytest.approx(0.2 * world.gravity_mps2 * 0.5,
                                                         rel=0.03)
    assert np.linalg.norm(state.linear_velocity_mps[:2]) < 1e-3
    np.testing.assert_allclose(hexacopter.rotor_speeds_radps,
                               np.sqrt(1.2 * weight / 6.0 / hexacopter.properties.kf))


def test_hexacopter_arm_reaches_targets_and_gripper_follows_kinematics(world):
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 1.5], yaw_rad=0.3)
    targets = np.array([0.5, -0.4])
    hexacopter.set_arm_targets(targets)
    world.run_for(2.0)
    state = hexacopter.state(world.sim_time_s)
    np.testing.assert_allclose(state.joint_positions_rad, targets, atol=0.03)
    props = hexacopter.properties
    tip = arm_tip_offset_m(props.arm_mount_m, props.arm_link_lengths_m,
                           state.joint_positions_rad)
    expected = state.position_m + state.rotation_matrix @ tip
    np.testing.assert_allclose(hexacopter.end_effector_position_m(), expected, atol=1e-3)


def test_hexacopter_rejects_bad_commands(world):
    hexacopter = world.spawn_hexacopter("hexacopter", [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="position_m"):
        hexacopter.set_position_target([0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="velocity_mps"):
        hexacopter.set_position_target([0.0, 0.0, 1.0], velocity_mps=[1.0, 2.0])
    with pytest.raises(ValueError, match="arm_joint_1"):
        hexacopter.set_arm_targets([2.0, 0.0])
    with pytest.raises(ValueError, match="thrusts_n"):
        hexacopter.command_rotor_thrusts([-1.0] * 6)
    with pytest.raises(ValueError, match="passive_arm_joints"):
        world.spawn_hexacopter("other", [3.0, 0.0, 1.0], passive_arm_joints=(2,))


# ------------------------------------------------------------------------------ ground robot
def test_wheel_speeds_from_twist():
    np.testing.assert_allclose(wheel_speeds_from_twist(0.3, 0.0, 0.0975, 0.33, 12.3),
                               [0.3 / 0.0975] * 2)
    np.testing.assert_allclose(wheel_speeds_from_twist(0.0, 1.0, 0.0975, 0.33, 12.3),
                               [-0.165 / 0.0975, 0.165 / 0.0975])
    # Above the wheel limit both wheels scale down together (curvature kept).
    clipped = wheel_speeds_from_twist(1.0, 4.0, 0.1, 0.5, 10.0)
    np.testing.assert_allclose(clipped, [0.0, 10.0])


def test_pioneer_drives_straight_then_turns(world):
    robot = world.spawn_pioneer("pioneer", [1.0, 2.0], yaw_rad=0.5)
    world.run_for(0.5)  # settle on its wheels
    start = robot.state(world.sim_time_s)
    robot.set_velocity_command(0.3, 0.0)
    world.run_for(2.0)
    moved = robot.state(world.sim_time_s)
    displacement = moved.position_m - start.position_m
    heading = np.array([np.cos(0.5), np.sin(0.5), 0.0])
    assert displacement @ heading == pytest.approx(0.6, abs=0.03)
    assert np.linalg.norm(displacement - (displacement @ heading) * heading) < 0.01
    assert moved.yaw_rad == pytest.approx(0.5, abs=0.02)
    assert moved.linear_velocity_mps @ heading == pytest.approx(0.3, abs=0.01)

    robot.set_velocity_command(0.0, 0.5)
    world.run_for(2.0)
    turned = robot.state(world.sim_time_s)
    assert turned.yaw_rad - moved.yaw_rad == pytest.approx(1.0, abs=0.05)
    assert np.linalg.norm(turned.position_m - moved.position_m) < 0.03  # turns in place
    assert turned.angular_velocity_radps[2] == pytest.approx(0.5, abs=0.02)


def test_pioneer_clips_commands_and_checks_arm_targets(world):
    robot = world.spawn_pioneer("pioneer", [0.0, 0.0])
    robot.set_velocity_command(5.0, -20.0)
    assert robot.velocity_command == pytest.approx((1.2, -5.236))
    with pytest.raises(ValueError, match="linear_mps"):
        robot.set_velocity_command(float("inf"), 0.0)
    with pytest.raises(ValueError, match="arm_joint_3"):
        robot.set_arm_targets([0.0, 0.0, 2.0, 0.0])
    targets = np.array([0.8, 0.3, -0.5, 0.4])
    robot.set_velocity_command(0.0, 0.0)
    robot.set_arm_targets(targets)
    world.run_for(2.0)
    np.testing.assert_allclose(robot.state(world.sim_time_s).joint_positions_rad, targets,
                               atol=0.03)


# ------------------------------------------------------------------------------ cloth layout
def test_hanging_strip_layout_known_case():
    rotation, fold, fold_angle = hanging_strip_layout([0.0, 0.0, 1.0], [0.8, 0.0, 1.0], 0.5, 0.5)
    # 0.8 m apart with 0.5 m halves: the fold hangs sqrt(0.25 - 0.16) = 0.3 m below the middle.
    np.testing.assert_allclose(fold, [0.4, 0.0, 0.7], atol=1e-12)
    np.testing.assert_allclose(rotation[:, 0], [0.8, 0.0, -0.6], atol=1e-12)
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert abs(fold_angle) == pytest.approx(2.0 * np.arctan2(0.6, 0.8))
    with pytest.raises(ValueError, match="strip length"):
        hanging_strip_layout([0.0, 0.0, 1.0], [1.2, 0.0, 1.0], 0.5, 0.5)


def test_quaternion_helpers_agree_with_pybullet():
    quaternion = quaternion_xyzw_from_yaw(0.7)
    np.testing.assert_allclose(quaternion, p.getQuaternionFromEuler([0.0, 0.0, 0.7]), atol=1e-12)
    tilted = p.getQuaternionFromEuler([0.2, -0.3, 0.9])
    np.testing.assert_allclose(matrix_from_quaternion_xyzw(np.array(tilted)),
                               np.reshape(p.getMatrixFromQuaternion(tilted), (3, 3)), atol=1e-12)
