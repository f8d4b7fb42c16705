"""The PNG summary of a run (stack/run_summary.py): one planned and one flown line per robot in
both views, the obstacles, the phase bar; collected from bus messages or from a recording."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.patches import Circle, Rectangle

from bus import schema
from stack.run_summary import (
    RunCollector,
    collect_recording,
    planned_path,
    summary_figure,
    write_summary_png,
)
from tests.test_stack_support import DATA


def state(t: float, robot: str, x: float) -> schema.RobotState:
    return schema.RobotState(t, robot, [x, 0.0, 1.0], [0, 0, 0, 1], [1, 0, 0], [0, 0, 0])


def trajectory(t: float, robot: str, plan_id: int, start_x: float) -> schema.Trajectory:
    x = start_x + np.linspace(0.0, 1.0, 11)
    positions = np.column_stack([x, np.zeros((11, 2)), np.zeros((11, 3))])
    positions[:, 2] = 1.0
    return schema.Trajectory(t, robot, plan_id, "go", t, 0.1, ["x", "y", "z", "yaw", "eta_1",
                                                              "eta_2"],
                             positions, np.zeros_like(positions))


def lines_by_gid(axes) -> dict[str, int]:
    counts: dict[str, int] = {}
    for line in axes.get_lines():
        if line.get_gid():
            counts[line.get_gid()] = counts.get(line.get_gid(), 0) + 1
    return counts


def test_collector_keeps_downsampled_states_plans_obstacles_and_phase_switches():
    collector = RunCollector("demo", period_s=0.05)
    for step in range(101):  # 1 s at 100 Hz, two robots
        t = 0.01 * step
        collector.on_message(state(t, "r1", t))
        collector.on_message(state(t, "r2", -t))
    collector.on_message(trajectory(0.0, "r1", 0, 0.0))
    collector.on_message(trajectory(0.5, "r1", 1, 0.5))
    collector.on_message(schema.Obstacles(0.0, [{"name": "wall", "box": {
        "center": [0.5, 0.5, 0.5], "half_size": [0.1, 0.1, 0.5]}}]))
    collector.on_message(schema.Obstacles(0.6, [{"name": "wall", "box": {
        "center": [0.5, 0.5, 0.5], "half_size": [0.1, 0.1, 0.5]}}, {"name": "pole", "cylinder": {
            "center": [1.0, -0.5], "radius": 0.1, "z_min": 0.0, "z_max": 1.5}}]))
    for t, index, phase in ((0.0, 0, "a"), (0.0, 0, "a"), (0.7, 1, "b")):
        collector.on_message(schema.Phase(t, "main", phase, index, ["a", "b"]))
    data = collector.data()
    assert data.stack == "demo" and data.end_s == pytest.approx(1.0)
    assert data.flown["r1"].shape == (21, 4)  # every 0.05 s of sim time
    np.testing.assert_allclose(data.flown["r2"][-1], [1.0, -1.0, 0.0, 1.0])
    assert [stamp for stamp, _ in data.plans["r1"]] == [0.0, 0.5]
    assert sorted(data.obstacles) == ["pole", "wall"]  # the one that appeared is kept
    assert data.phases == [(0.0, 0, "a"), (0.7, 1, "b")]  # repeats are not switches
    # The executed plan: the first up to where the second starts, then the second.
    executed = planned_path(data.plans["r1"])
    assert executed.shape == (6 + 11, 3)
    np.testing.assert_allclose(executed[[0, 5, 6, -1], 0], [0.0, 0.5, 0.5, 1.5])


def test_the_figure_has_a_planned_and_a_flown_line_per_robot_in_both_views(tmp_path):
    collector = RunCollector("demo")
    for robot, sign in (("r1", 1.0), ("r2", -1.0), ("r3", 0.5)):
        for step in range(20):
            collector.on_message(state(0.05 * step, robot, sign * 0.05 * step))
        collector.on_message(trajectory(0.0, robot, 0, 0.0))
    collector.on_message(trajectory(0.4, "r1", 1, 0.2))
    collector.on_message(schema.Obstacles(0.0, [
        {"name": "wall", "box": {"center": [0.5, 0.5, 0.5], "half_size": [0.1, 0.1, 0.5]}},
        {"name": "pole", "cylinder": {"center": [1.0, -0.5], "radius": 0.1, "z_min": 0.0,
                                      "z_max": 1.5}},
        {"name": "rack", "hanger": {"center": [2.0, 0.0], "yaw": 0.3, "bar_length": 1.0,
                                    "bar_height": 1.5, "bar_radius": 0.02, "post_radius": 0.03}}]))
    collector.on_message(schema.Phase(0.0, "main", "a", 0, ["a", "b"]))
    collector.on_message(schema.Phase(0.5, "main", "b", 1, ["a", "b"]))
    figure, info = summary_figure(collector.data())
    top, side, bar = figure.axes
    robots = ["r1", "r2", "r3"]
    expected = {f"{kind}:{robot}": 1 for robot in robots for kind in ("planned", "flown")}
    assert lines_by_gid(top) == expected and lines_by_gid(side) == expected
    assert info["robots"] == robots and info["flown_paths"] == info["planned_paths"] == 3
    assert info["obstacles"] == ["pole", "rack", "wall"] and info["phases"] == ["a", "b"]
    top_patches = top.patches
    assert sum(isinstance(p, Rectangle) for p in top_patches) == 1  # the box
    assert sum(isinstance(p, Circle) for p in top_patches) == 3  # the pole, the rack's posts
    assert len(bar.patches) == 2 and bar.get_xlim() == (0.0, pytest.approx(0.95))
    written = write_summary_png(collector.data(), tmp_path / "deep" / "run.png")
    assert written["path"] == str(tmp_path / "deep" / "run.png")
    assert (tmp_path / "deep" / "run.png").read_bytes()[:4] == b"\x89PNG"
    assert written["size_bytes"] > 20_000 and written["robots"] == robots


def test_a_recording_makes_the_same_summary(tmp_path):
    data = collect_recording(DATA / "replay-aerial-transport.mcap")
    assert data.stack == "aerial-transport"
    assert sorted(data.flown) == sorted(data.plans) == ["hexacopter_1", "hexacopter_2"]
    assert sorted(data.obstacles) == ["low_wall", "tall_box"]
    assert [phase for _, _, phase in data.phases] == ["avoid-over", "avoid-left"]
    info = write_summary_png(data, tmp_path / "aerial.png")
    assert info["flown_paths"] == info["planned_paths"] == 2
