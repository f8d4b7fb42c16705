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
