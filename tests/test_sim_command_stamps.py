"""The sim's command table and watchdog against what bench/faults.py injects.

* A base set-point stamped from the future is refused: the newest stamp wins and a command times
  out by its stamp, so one stamped 1e6 s would drive the robot for good and never trip the
  firmware watchdog.
* A team holds together: when the watchdog holds one robot of a payload's team (its commands
  stopped), its team mates hold too instead of dragging the payload along their plan (a stopped
  agent's partner flew on and the bar hit the box)."""

from __future__ import annotations

import numpy as np
import pytest

from bus import keys
from bus.commands import AerialSetpoint, HoldSetpoint, aerial_command, hold_command
from bus.setup import SimSetup
from sim.node import MAX_COMMAND_FUTURE_S, SimNode, SimSettings, build_world
from tests.test_driver_wiring import FakeBus


@pytest.fixture
def node():
    settings = SimSettings(command_timeout_s=0.05)
    world = build_world(SimSetup("aerial_transport", (-3.0, 0.0, 1.0, 0.0),
                                 ((0.0, 0.0), (0.0, 0.0))), settings)
    bus = FakeBus()
    yield SimNode(bus, world, settings, ["hexacopter_1", "hexacopter_2"], speed=1.0), bus, world
    world.close()


def test_a_command_from_the_future_is_refused_and_the_watchdog_still_holds(node):
    sim, bus, world = node
    on_command = bus.callbacks[keys.wildcard("robot", "command")]
    robot = world.robots["hexacopter_1"]
    start = robot.state(0.0).position_m.copy()
    into_the_wall = HoldSetpoint(np.array([-1.4, 0.0, 0.2]), 0.0)
    on_command(hold_command(1.0e6, "hexacopter_1", into_the_wall))
    assert sim.command_errors == 1 and "hexacopter_1" not in sim._commands
    here = HoldSetpoint(start, 0.0)
    on_command(hold_command(0.0, "hexacopter_1", here))  # the agent's own, accepted
    on_command(hold_command(MAX_COMMAND_FUTURE_S, "hexacopter_1", here))  # within the margin
    assert sim.command_errors == 1
    for _ in range(150):  # 1.5 s: the accepted commands time out, the watchdog holds
        sim._apply_commands()
        world.step_control()
    assert sim.watchdog_holds.get("hexacopter_1") == 1
    assert np.linalg.norm(robot.state(world.sim_time_s).position_m - start) < 0.2


def test_a_flood_of_refused_commands_is_counted_not_logged_one_by_one(node, caplog):
    sim, bus, _ = node
    on_command = bus.callbacks[keys.wildcard("robot", "command")]
    forged = hold_command(1.0e6, "hexacopter_2", HoldSetpoint(np.array([-1.4, 0.0, 0.2]), 0.0))
    with caplog.at_level("WARNING", logger="sim.node"):
        for _ in range(3000):
            on_command(forged)
    assert sim.command_errors == 3000
    refusals = [record for record in caplog.records if "command refused" in record.getMessage()]
    assert 20 <= len(refusals) <= 25
    assert "(3000 so far)" in refusals[-1].getMessage()


def _setpoint(position: np.ndarray) -> AerialSetpoint:
    return AerialSetpoint(position, 0.0, np.zeros(3), np.zeros(3), np.zeros(2))


def test_the_partner_of_a_silent_robot_holds_with_it(node):
    sim, bus, world = node
    on_command = bus.callbacks[keys.wildcard("robot", "command")]
    assert set(world.payloads["bar"].holder_names.values()) == {"hexacopter_1", "hexacopter_2"}
    starts = {robot_id: world.robots[robot_id].state(0.0).position_m.copy()
              for robot_id in ("hexacopter_1", "hexacopter_2")}
    on_command(aerial_command(0.0, "hexacopter_2", _setpoint(starts["hexacopter_2"])))
    for _ in range(100):  # 1 s: hexacopter_1's agent keeps asking for 1 m along +x
        now = world.sim_time_s
        on_command(aerial_command(now, "hexacopter_1",
                                  _setpoint(starts["hexacopter_1"] + [1.0, 0.0, 0.0])))
        sim._apply_commands()
        world.step_control()
    assert sim.watchdog_holds == {"hexacopter_2": 1, "hexacopter_1": 1}
    moved = np.linalg.norm(world.robots["hexacopter_1"].state(world.sim_time_s).position_m
                           - starts["hexacopter_1"])
    assert moved < 0.2, moved  # it held near where its partner went silent, not 1 m on


def test_a_robot_whose_partner_is_commanded_is_not_held(node):
    sim, bus, world = node
    on_command = bus.callbacks[keys.wildcard("robot", "command")]
    starts = {robot_id: world.robots[robot_id].state(0.0).position_m.copy()
              for robot_id in ("hexacopter_1", "hexacopter_2")}
    for _ in range(50):
        now = world.sim_time_s
        for robot_id, start in starts.items():
            on_command(aerial_command(now, robot_id, _setpoint(start + [0.3, 0.0, 0.0])))
        sim._apply_commands()
        world.step_control()
    assert sim.watchdog_holds == {}
