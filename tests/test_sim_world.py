"""The simulator world: rates and clock, obstacles and clearance, scenario set-ups."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from sim.obstacles import BoxSpec, CylinderSpec, parse_obstacle_spec
from sim.scenarios import (
    aerial_vehicle_positions,
    build_aerial_transport,
    build_hang_dry,
    build_tracks,
    default_hanger_spec,
)
from sim.world import World


@pytest.fixture
def world():
    with World() as created:
        yield created


# ------------------------------------------------------------------------------ rates and clock
def test_physics_rate_must_be_a_multiple_of_the_control_rate():
    with pytest.raises(ValueError, match="divisible"):
        World(physics_hz=240, control_hz=100)
    with pytest.raises(ValueError, match="control_hz"):
        World(physics_hz=240, control_hz=0)
    with pytest.raises(ValueError, match="physics_hz"):
        World(physics_hz=240.0, control_hz=48)
    with World(physics_hz=240, control_hz=48) as gym_rates:
        assert gym_rates.physics_steps_per_control == 5


def test_world_is_headless_and_keeps_a_drift_free_clock(world):
    assert p.getConnectionInfo(physicsClientId=world.client_id)["connectionMethod"] == p.DIRECT
    assert (world.physics_hz, world.control_hz, world.physics_steps_per_control) == (400, 100, 4)
    world.step_control()
    assert world.sim_time_s == pytest.approx(0.01)
    assert world.physics_step_count == 4
    world.run_for(0.99)
    assert world.sim_time_s == 1.0
    assert world.physics_step_count == 400
    with pytest.raises(ValueError, match="multiple of the control period"):
        world.run_for(0.015)


def test_mocap_states_cover_robots_and_bar():
    with World() as world:
        setup = build_aerial_transport(world, [0.0, 0.0, 1.0, 0.3])
        build_tracks(world, [5.0, 5.0, 0.0])
        world.run_for(0.1)
        states = world.mocap_states()
        assert set(states) == {"hexacopter_1", "hexacopter_2", "bar", "pioneer"}
        for state in states.values():
            assert state.time_s == pytest.approx(0.1)
            assert state.position_m.shape == (3,) and state.linear_velocity_mps.shape == (3,)
            assert np.linalg.norm(state.quaternion_xyzw) == pytest.approx(1.0)
        assert states["pioneer"].joint_positions_rad.shape == (4,)
        assert states["hexacopter_1"].joint_positions_rad.shape == (2,)
        assert states["bar"].yaw_rad == pytest.approx(0.3, abs=0.01)
        np.testing.assert_allclose(states["bar"].position_m, [0.0, 0.0, 1.0], atol=0.01)
        assert setup.bar.holder_names == {0: "hexacopter_1", 1: "hexacopter_2"}
        with pytest.raises(ValueError, match="already used"):
            world.spawn_pioneer("pioneer", [9.0, 9.0])


# ------------------------------------------------------------------------------ obstacles
def test_obstacle_specs_are_checked():
    name, box = parse_obstacle_spec({"box": {"center": [1, 2, 3], "half_size": [0.1, 0.2, 0.3]}})
    assert name is None and isinstance(box, BoxSpec)
    np.testing.assert_allclose(box.half_size_m, [0.1, 0.2, 0.3])
    name, cylinder = parse_obstacle_spec(
        {"name": "post", "cylinder": {"center": [1, 2], "radius": 0.2, "z_min": 0, "z_max": 2}})
    assert name == "post" and isinstance(cylinder, CylinderSpec)
    bad_specs = [
        ({"box": {"center": [1, 2], "half_size": [1, 1, 1]}}, "box.center"),
        ({"box": {"center": [1, 2, 3], "half_size": [1, -1, 1]}}, "half_size"),
        ({"box": {"center": [1, 2, 3]}}, "needs keys"),
        ({"cylinder": {"center": [0, 0], "radius": 0.2, "z_min": 2, "z_max": 1}}, "z_min"),
        ({"cylinder": {"center": [0, 0], "radius": 0.0, "z_min": 0, "z_max": 1}}, "radius"),
        ({"sphere": {"center": [0, 0, 0]}}, "unknown keys"),
        ({"box": {"center": [0, 0, 0], "half_size": [1, 1, 1]},
          "cylinder": {"center": [0, 0], "radius": 1, "z_min": 0, "z_max": 1}}, "exactly one"),
    ]
    for spec, message in bad_specs:
        with pytest.raises(ValueError, match=message):
            parse_obstacle_spec(spec)


def test_clearance_against_hand_computed_distances():
    """A ground robot at the origin, heading +x: chassis front face at x = 0.18 m, top plate
    edges at y = +-0.19 m (base frame); no stepping, so the robot is exactly where it spawned."""
    with World() as world:
        world.spawn_pioneer("pioneer", [0.0, 0.0])
        # Box face at x = 0.8 m, low enough (top at 0.2 m) that the chassis is the closest part.
        world.add_obstacle({"name": "box",
                            "box": {"center": [1.0, 0.0, 0.1], "half_size": [0.2, 0.5, 0.1]}})
        clearance = world.min_clearance()
        assert clearance.body_a == "pioneer" and clearance.body_b == "box"
        assert clearance.distance_m == pytest.approx(0.8 - 0.18, abs=0.003)
        assert clearance.point_on_b_m[0] == pytest.approx(0.8, abs=0.003)
    with World() as world:
        world.spawn_pioneer("pioneer", [0.0, 0.0])
        # Cylinder axis 1 m to the right, radius 0.1 m: 1.0 - 0.1 - 0.19 = 0.71 m.
        world.add_obstacle({"cylinder": {"center": [0.0, -1.0], "radius": 0.1,
                                         "z_min": 0.0, "z_max": 0.5}})
        clearance = world.min_clearance()
        assert clearance.distance_m == pytest.approx(0.71, abs=0.003)
        assert clearance.body_b == "obstacle_0"
        assert world.contacts() == []
        assert world.min_clearance(max_distance_m=0.5) is None


def test_penetrating_obstacle_shows_up_as_contact(world):
    world.spawn_pioneer("pioneer", [0.0, 0.0])
    world.add_obstacle({"name": "crate",
                        "box": {"center": [0.3, 0.0, 0.1], "half_size": [0.15, 0.1, 0.1]}})
    assert world.min_clearance().distance_m < 0.0
    world.step_control()
    contacts = world.contacts()
    assert contacts and {contact.body_b for contact in contacts} == {"crate"}
    assert all(contact.distance_m <= 1e-6 for contact in contacts)


def test_obstacle_timeline_adds_obstacles_at_their_time():
    box = {"name": "late_box", "box": {"center": [3.0, 0.0, 0.5], "half_size": [0.2, 0.2, 0.5]}}
    cylinder = {"cylinder": {"center": [0.0, 3.0], "radius": 0.2, "z_min": 0.0, "z_max": 1.0}}
    with World(obstacle_timeline=[(0.5, box), (0.0, cylinder)]) as world:
        assert list(world.obstacles) == ["obstacle_0"]  # t = 0 entries appear at creation
        world.run_for(0.49)
        assert "late_box" not in world.obstacles
        world.step_control()
        assert "late_box" in world.obstacles
        world.schedule_obstacle(0.2, {"box": {"center": [9, 9, 1], "half_size": [1, 1, 1]}})
        assert len(world.obstacles) == 3  # already due: added at once
    with pytest.raises(ValueError, match="obstacle_timeline"):
        World(obstacle_timeline=[(float("nan"), box)])


# ------------------------------------------------------------------------------ scenarios
def test_aerial_transport_lifts_and_carries_the_bar_by_physics():
    with World() as world:
        setup = build_aerial_transport(world, [0.0, 0.0, 0.05, 0.0])  # bar resting on the ground
        vehicles = setup.hexacopters
        bar = setup.bar

        def grasp_gap() -> float:
            grippers = [vehicle.end_effector_position_m() for vehicle in vehicles]
            return float(np.linalg.norm(grippers[0] - grippers[1]))

        start = bar.state(world.sim_time_s).position_m
        assert grasp_gap() == pytest.approx(1.5, abs=1e-6)
        travelled = np.zeros(3)  # integral of the bar's own velocity
        gaps, attach_errors = [], []

        def fly(offset: np.ndarray, duration_s: float) -> None:
            nonlocal travelled
            for vehicle in vehicles:
                vehicle.set_position_target(vehicle.setpoint.position_m + offset)
            for _ in range(round(duration_s * world.control_hz)):
                world.step_control()
                travelled = travelled + bar.state(world.sim_time_s).linear_velocity_mps \
                    * world.control_period_s
                gaps.append(grasp_gap())
                grippers = np.array([vehicle.end_effector_position_m() for vehicle in vehicles])
                attach_errors.append(np.max(np.linalg.norm(grippers - bar.grasp_points_m(),
                                                           axis=1)))

        fly(np.array([0.0, 0.0, 1.0]), 5.0)  # lift 1 m
        lifted = bar.state(world.sim_time_s).position_m
        assert lifted[2] - start[2] == pytest.approx(1.0, abs=0.05)
        fly(np.array([0.0, 1.0, 0.0]), 6.0)  # carry 1 m sideways
        end = bar.state(world.sim_time_s)
        np.testing.assert_allclose(end.position_m - start, [0.0, 1.0, 1.0], atol=0.05)
        assert abs(end.yaw_rad) < 0.02
        # Held all the way: grippers 1.5 m +- 1 cm apart and on the bar's grasp points.
        assert max(abs(gap - 1.5) for gap in gaps) < 0.01
        assert max(attach_errors) < 0.01
        # Moved by forces, not teleported: its own velocity integrates to its displacement.
        np.testing.assert_allclose(travelled, end.position_m - start, atol=0.03)
        assert world.contacts() == []


def test_aerial_vehicle_positions_put_grippers_on_the_bar_ends():
    with World() as world:
        arms = [[0.3, -0.3], [-0.2, 0.2]]
        setup = build_aerial_transport(world, [1.0, -0.5, 1.2, 0.4], arms)
        expected = aerial_vehicle_positions([1.0, -0.5, 1.2, 0.4], arms,
                                            setup.hexacopters[0].properties, 1.5)
        for vehicle, position in zip(setup.hexacopters, expected, strict=True):
            np.testing.assert_allclose(vehicle.state(0.0).position_m, position, atol=1e-9)
        np.testing.assert_allclose(
            [vehicle.end_effector_position_m() for vehicle in setup.hexacopters],
            setup.bar.grasp_points_m(), atol=1e-6)
        world.run_for(2.0)  # and they hover holding it there
        np.testing.assert_allclose(setup.bar.state(world.sim_time_s).position_m,
                                   [1.0, -0.5, 1.2], atol=0.03)
    with World() as world, pytest.raises(ValueError, match="into the ground"):
        build_aerial_transport(world, [0.0, 0.0, 0.0, 0.0])


def test_tracks_setup_is_one_ground_robot(world):
    setup = build_tracks(world, [1.0, -1.0, 0.5])
    state = setup.robot.state(world.sim_time_s)
    np.testing.assert_allclose(state.position_m[:2], [1.0, -1.0], atol=1e-9)
    assert state.yaw_rad == pytest.approx(0.5)
    assert list(world.robots) == ["pioneer"]


def test_hang_dry_cloth_stretch_is_reported_and_limited():
    with World() as world:
        setup = build_hang_dry(world)
        left, right = setup.robots
        cloth = setup.cloth
        # Hand-computed: bases at y = +-0.7 m, arms turned inwards reach 0.25 m, so the grippers
        # are 0.9 m apart; the cloth is 1.0 m long.
        assert cloth.stretch() == pytest.approx(0.9, abs=1e-3)
        assert cloth.holder_names == {0: "pioneer_left", 1: "pioneer_right"}
        assert setup.hanger.name == "hanger" and "hanger" in world.obstacles
        world.run_for(1.0)
        assert cloth.stretch() == pytest.approx(0.9, abs=0.005)
        assert np.min(cloth.hinge_points_m()[:, 2]) < 0.3  # it sags between the grippers
        grippers_start = cloth.grasp_points_m()
        left_start = left.state(world.sim_time_s).position_m

        # Drive one robot 0.6 m ahead. Without the cloth the grippers would end
        # sqrt(0.9^2 + 0.6^2) = 1.08 m apart; the cloth cannot stretch, so it goes taut and the
        # robots give way (the held one is pulled over onto its nose).
        left.set_velocity_command(0.3, 0.0)
        world.run_for(2.0)
        left.set_velocity_command(0.0, 0.0)
        world.run_for(1.0)
        driven = left.state(world.sim_time_s).position_m - left_start
        assert driven[0] > 0.5
        free_gap = np.linalg.norm(grippers_start[0] + driven - grippers_start[1])
        assert free_gap > 1.05
        assert 0.99 < cloth.stretch() < 1.02
        assert cloth.max_stretch >= cloth.stretch()
        assert cloth.max_stretch < 1.02
        # Still held at both ends.
        np.testing.assert_allclose(cloth.end_points_m(), cloth.grasp_points_m(), atol=0.01)


def test_cloth_dropped_across_the_hanger_drapes_over_its_bar():
    with World() as world:
        hanger = world.add_obstacle(default_hanger_spec(0.0))  # bar along y at x = 3 m, 0.55 m
        spec = hanger.shape
        # Flat, 5 cm above the bar, its middle hinge 2 cm past the bar's axis.
        cloth = world.add_cloth("cloth", [2.52, 0.0, 0.6], [3.52, 0.0, 0.6])
        assert cloth.stretch() == pytest.approx(1.0)
        world.run_for(4.0)
        points = cloth.hinge_points_m()
        top = spec.bar_height_m + spec.bar_radius_m
        # Resting on the bar, halves hanging on either side, ends above the ground.
        assert np.max(points[:, 2]) == pytest.approx(top + 0.5 * cloth.properties.thickness_m,
                                                     abs=0.02)
        assert points[0, 2] < top - 0.3 and points[-1, 2] < top - 0.3
        assert np.all(points[[0, -1], 2] > 0.05)
        assert points[0, 0] < 3.0 < points[-1, 0]
        assert world.contacts() == []  # the cloth touching its hanger is not a collision


def test_same_commands_give_the_same_run():
    def run() -> np.ndarray:
        with World() as world:
            setup = build_aerial_transport(world, [0.0, 0.0, 1.0, 0.0])
            for vehicle in setup.hexacopters:
                vehicle.set_position_target(vehicle.setpoint.position_m + [0.3, 0.2, 0.1])
            world.run_for(1.0)
            return np.concatenate([state.position_m
                                   for state in world.mocap_states().values()])

    np.testing.assert_array_equal(run(), run())


def test_released_bar_falls_freely_and_a_far_grasp_is_refused():
    with World() as world:
        setup = build_aerial_transport(world, [0.0, 0.0, 1.5, 0.0])
        bar = setup.bar
        bar.release(0)
        bar.release(1)
        assert bar.holder_names == {}
        start = bar.state(world.sim_time_s).position_m
        world.run_for(0.3)
        fallen = start - bar.state(world.sim_time_s).position_m
        assert fallen[2] == pytest.approx(0.5 * world.gravity_mps2 * 0.3**2, rel=0.03)
        with pytest.raises(ValueError, match="tolerance_m"):
            bar.attach(0, setup.hexacopters[0])
        with pytest.raises(ValueError, match="end_index"):
            bar.release(2)
