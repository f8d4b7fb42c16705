"""The stack files (configs/stack/*.toml): each process declared once with the keys it reads
and writes; the declarations agree with the mission adapters, the simulator's world and with
each other; malformed files are refused with the field named."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from bus import keys
from bus.setup import SimSetup
from planner.missions import load_mission
from sim.node import SimSettings, build_world
from stack.launch import load_stack, parse_speed, stack_dir

STACKS = sorted(path.stem for path in stack_dir().glob("*.toml"))


def test_the_three_missions_have_stack_files():
    assert STACKS == ["aerial-transport", "hang-dry", "tracks"]


@pytest.mark.parametrize("name", STACKS)
def test_stack_declarations_agree_with_the_mission_and_the_world(name):
    stack = load_stack(name)
    adapter = load_mission(stack.mission, stack.mission_settings)
    robots = [robot.robot_id for robot in adapter.robots]
    assert stack.agent_robots == robots  # one agent per robot, in the adapter's order
    settings = SimSettings.from_table(stack.sim_settings)
    with build_world(adapter.sim_setup(), settings) as world:
        assert sorted(world.robots) == sorted(robots)
    sim, planner = stack.by_role("sim")[0], stack.by_role("planner")[0]
    assert {f"robot/{robot}/state" for robot in robots} <= set(sim.outputs)
    assert {f"robot/{robot}/trajectory" for robot in robots} <= set(planner.outputs)
    assert f"planner/{stack.planner_id}/heartbeat" in planner.outputs
    for agent in stack.by_role("agent"):
        robot = agent.robot
        assert set(agent.outputs) == {f"robot/{robot}/command", f"robot/{robot}/heartbeat"}
        assert f"robot/{robot}/trajectory" in agent.inputs


@pytest.mark.parametrize("name", STACKS)
def test_every_input_is_some_process_output_and_every_key_has_one_writer(name):
    stack = load_stack(name)
    writers: dict[str, str] = {}
    for process in stack.processes:
        for key in process.outputs:
            assert "*" not in key, f"{process.id} writes a wildcard {key}"
            assert key not in writers, f"{key} written by {writers.get(key)} and {process.id}"
            writers[key] = process.id
    for process in stack.processes:
        for key in process.inputs:
            expression = zenoh.KeyExpr(f"{stack.namespace}/{key}")
            producers = [writer for output, writer in writers.items()
                         if expression.intersects(zenoh.KeyExpr(f"{stack.namespace}/{output}"))]
            assert producers, f"{process.id} reads {key}, which nobody writes"
            assert process.id not in producers or key.endswith("heartbeat"), (
                f"{process.id} reads its own output {key}")


def test_malformed_stack_files_are_refused_naming_the_field(tmp_path):
    good = (stack_dir() / "tracks.toml").read_text()
    cases = [
        (good.replace('id = "planner"', 'id = "sim"'), "duplicate process id 'sim'"),
        (good.replace('"robot/pioneer/command", "robot/pioneer/heartbeat"]',
                      '"robot/pioneer/banana"]'), "stream 'banana' is unknown"),
        (good.replace('command = ["agent", "--robot", "pioneer", "--driver", "sim"]',
                      'command = ["agent", "--driver", "sim"]'), "an agent needs --robot"),
        (good.replace('role = "planner"', 'role = "boss"'), "role: must be one of"),
        (good.replace('name = "tracks"\n', ''), "name: missing"),
        (good.replace('role = "planner"', 'role = "agent"').replace(
            'command = ["planner-node"]', 'command = ["agent", "--robot", "x"]'),
         "exactly one planner"),
        (good + "\ncolour = 1\n", None),
        # the physics report's key before it became a message type of its own
        (good.replace('"sim/world/physics"', '"mission/physics/status"'),
         r"outputs: 'mission/physics/status' is no longer used: .* 'sim/world/physics'"),
    ]
    for index, (text, message) in enumerate(cases):
        path = tmp_path / f"case{index}.toml"
        path.write_text(text)
        with pytest.raises(ValueError, match=message or "unknown"):
            load_stack(path)
    with pytest.raises(ValueError, match="known stacks"):
        load_stack("no-such-stack")
    assert load_stack(stack_dir() / "tracks.toml").name == "tracks"


def test_sim_settings_and_speed_are_checked():
    with pytest.raises(ValueError, match="mocap_hz"):
        SimSettings(control_hz=100, mocap_hz=30)
    with pytest.raises(ValueError, match="unknown key"):
        SimSettings.from_table({"physics": 1})
    with pytest.raises(ValueError, match="obstacle_timeline"):
        SimSettings.from_table({"obstacle_timeline": [{"t": 1.0}]})
    timeline = SimSettings.from_table({"obstacle_timeline": [
        {"t_s": 2.0, "spec": {"box": {"center": [0, 0, 0], "half_size": [1, 1, 1]}}}]})
    assert timeline.obstacle_timeline[0][0] == 2.0
    assert parse_speed("max") is None and parse_speed("0") is None
    assert parse_speed("4") == 4.0
    for bad in ("-1", "fast", "nan"):
        with pytest.raises(ValueError, match=rf"^--speed: must be a number > 0 or 'max', "
                                             rf"got '{bad}'$"):
            parse_speed(bad)


def test_the_sim_setup_refuses_bad_numbers_naming_the_field():
    good = SimSetup("tracks", (0.0, 1.0, 0.5), ((0.1, 0.2),))
    assert SimSetup.from_json(good.to_json()) == good
    with pytest.raises(ValueError, match=r"^s: start_pose: must be a list of finite numbers, "
                                         r"got 3$"):
        SimSetup.from_json('{"builder": "tracks", "start_pose": 3}', "s")
    with pytest.raises(ValueError, match=r"^s: arm_joints_rad\[0\]\[1\]: must be a finite "
                                         r"number, got True$"):
        SimSetup.from_json('{"builder": "tracks", "start_pose": [0, 0, 0], '
                           '"arm_joints_rad": [[0, true]]}', "s")


def test_keys_in_stack_files_are_relative_to_the_namespace():
    stack = load_stack("tracks")
    for process in stack.processes:
        for key in process.inputs + process.outputs:
            entity, entity_id, stream = key.split("/")
            assert stream in keys.STREAMS[entity]
            assert not Path(key).is_absolute()


@pytest.mark.parametrize(("old", "new", "table"), [
    ("physics_hz = 400", 'physics_hz = "fast"', "[sim]"),
    ("settle_timeout_s = 10.0", 'settle_timeout_s = "long"', "[planner]"),
    ("control_hz = 100.0", "control_hz = -5.0", "[agent]"),
])
def test_a_wrong_value_in_a_stack_file_is_named_before_any_process_starts(
        tmp_path, old, new, table):
    """It used to start every process and fail in a child, the reason only in its log."""
    from stack.launch import check_stack_settings

    text = (stack_dir() / "tracks.toml").read_text()
    assert old in text, old
    path = tmp_path / "tracks.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ValueError, match=re.escape(f"{path}: {table}")):
        check_stack_settings(load_stack(path))
    result = subprocess.run([sys.executable, "-m", "stack.cli", "up", str(path), "--headless",
                             "--rerun", "none", "--summary", "none", "--json"],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2 and table in result.stdout
    assert "started" not in result.stderr  # no process was started
