"""Nothing unsafe is flown or reported as success, through every process (issue 15)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from stack.launch import stack_dir


@pytest.mark.slow
def test_a_course_the_planner_cannot_keep_is_refused_not_flown(tmp_path):
    """curvature = 80: the planner's own check fails (lane clearance about -1.9 m). It used to
    fly it and report success; now the robot holds and the run ends unsafe with exit 1."""
    text = (stack_dir() / "tracks.toml").read_text()
    assert 'course = "P", curvature = 0.7' in text
    stack = tmp_path / "tracks.toml"
    stack.write_text(text.replace('course = "P", curvature = 0.7', 'course = "P", curvature = 80'))
    result = subprocess.run(
        [sys.executable, "-m", "stack.cli", "up", str(stack), "--headless", "--speed", "max",
         "--rerun", "none", "--summary", "none", "--log-dir", str(tmp_path / "logs"), "--json"],
        capture_output=True, text=True, timeout=240, check=False)
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert result.returncode == 1, report
    assert report["success"] is False and report["mission_state"] == "unsafe"
    # either the plan is made and fails the check, or the phase decision (from the lane's
    # geometry) cannot even make one: both end unsafe with the reason, nothing flown
    assert ("fails the planner's own check" in report["failure"]
            or "no plan could be made" in report["failure"]), report["failure"]
    assert report["phases"] == []  # no phase started: no trajectory was ever published
    assert report["collision_free"] is True


@pytest.mark.slow
def test_a_box_seen_too_late_is_flown_around_by_the_online_fallback_from_the_hold(tmp_path):
    """The tall box appears at 5.8 s instead of 2 s: the mission's own plan cannot avoid it any
    more. With the active config's [online] the robots hold while the planner node plans online
    from where they are (on its worker thread), then fly that plan: success, one fallback, no
    collision. Without a fallback the same run ends unsafe (tests/test_stack_missions.py)."""
    from pdmp._config import configs_dir

    text = (stack_dir() / "aerial-transport.toml").read_text()
    late = text.replace('{ t_s = 2.0, spec = { name = "tall_box"',
                        '{ t_s = 5.8, spec = { name = "tall_box"')
    active = configs_dir() / "aerial-transport-active.toml"
    late = late.replace('scenario_config = "aerial-transport-active-wider.toml"',
                        f"scenario_config = {str(active)!r}")
    assert late.count("t_s = 5.8") == 1 and late.count(f"scenario_config = {str(active)!r}") == 1
    stack = tmp_path / "aerial-transport.toml"
    stack.write_text(late)
    logs = tmp_path / "logs"
    result = subprocess.run(
        [sys.executable, "-m", "stack.cli", "up", str(stack), "--headless", "--speed", "max",
         "--rerun", "none", "--summary", "none", "--log-dir", str(logs), "--json"],
        capture_output=True, text=True, timeout=400, check=False)
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert result.returncode == 0, report
    assert report["success"] is True and report["fallbacks"] == 1
    assert report["collision_free"] is True and report["min_clearance_m"] > 0.0
    planner_log = (logs / "planner.log").read_text()
    assert "fallback 1 answered" in planner_log and "(safe)" in planner_log
