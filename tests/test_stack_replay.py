"""Replay of committed recordings (tests/data/replay-*.mcap, made by ``pdmp up --record`` and
trimmed by ``pdmp replay --trim``): a fresh planner process fed the recorded simulator traffic
decides exactly the recorded phases and trajectories, and a planner that behaves differently is
caught."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from bus import schema
from bus.recording import read_recording
from stack.commands.replay import Tolerance, compare, planner_outputs, recorded_stack
from tests.test_stack_support import DATA, derived_stack

TRACKS = DATA / "replay-tracks.mcap"
AERIAL = DATA / "replay-aerial-transport.mcap"


def replay(*arguments: str) -> tuple[int, dict]:
    result = subprocess.run([sys.executable, "-m", "stack.cli", "replay", *arguments,
                             "--json"], capture_output=True, text=True, timeout=240,
                            check=False)
    return result.returncode, json.loads(result.stdout.strip().splitlines()[-1])


def test_committed_recordings_are_small_real_mcap_files():
    for path in (TRACKS, AERIAL):
        assert path.stat().st_size < 5_000_000
        with open(path, "rb") as stream:
            assert stream.read(8) == b"\x89MCAP0\r\n"  # not a Git LFS pointer
        keys = {key for _, key, _ in read_recording(path)}
        assert "pdmp/sim/world/clock" in keys and "pdmp/planner/main/phase" in keys
        assert not any(key.endswith("/command") for key in keys)  # trimmed to what replay needs
    assert recorded_stack(TRACKS) == "tracks"
    assert recorded_stack(AERIAL) == "aerial-transport"


@pytest.mark.slow
@pytest.mark.numerics
def test_a_fresh_planner_reproduces_the_tracks_recording():
    code, report = replay(str(TRACKS))
    assert code == 0, (report.get("mismatch"), report.get("error"), report.get("counts"))
    assert report["match"] is True and report["max_tolerance_ratio"] <= 1.0
    assert report["max_trajectory_diff"] < 1e-9  # another kernel rounds differently, no more
    assert report["phases_recorded"] == report["phases_replayed"] == ["U", "P", "S"]
    assert report["counts"]["trajectory:pioneer"] == {"recorded": 3, "replayed": 3}


AERIAL_ATOL = "1e-5"
"""Absolute tolerance of the aerial replay [m, s, m/s]: the stack's 200-demonstration GP solve
turns another BLAS kernel's round-off into up to 7e-7 m (OPENBLAS_CORETYPE=Prescott), and the
re-plan's rejoin solve (pdmp._classified.RejoinSettings) carries it into up to 1.1e-6 m/s of the
velocities, where a changed decision moves a trajectory by centimetres (the next test fails at
this tolerance too)."""


@pytest.mark.slow
@pytest.mark.numerics
def test_a_fresh_planner_reproduces_the_aerial_recording():
    code, report = replay(str(AERIAL), "--atol", AERIAL_ATOL)
    assert code == 0, (report.get("mismatch"), report.get("error"), report.get("counts"))
    assert report["match"] is True
    # start, the box seen (a new phase sequence), the switch
    assert report["phases_replayed"] == ["avoid-over", "avoid-over", "avoid-left"]
    for robot in ("hexacopter_1", "hexacopter_2"):
        assert report["counts"][f"trajectory:{robot}"] == {"recorded": 3, "replayed": 3}


@pytest.mark.slow
@pytest.mark.numerics
def test_a_planner_that_behaves_differently_fails_the_replay(tmp_path):
    changed = derived_stack(tmp_path, "aerial-transport", obstacle_margin_m=0.15)
    code, report = replay(str(AERIAL), "--stack", str(changed), "--atol", AERIAL_ATOL)
    assert code == 1
    assert report["match"] is False and report["mismatch"]


def test_compare_finds_the_first_difference():
    path = np.column_stack([np.linspace(0, 1, 11), np.zeros((11, 2))])

    def outputs(shift: float = 0.0, phase: str = "U"):
        trajectory = schema.Trajectory(0.0, "pioneer", 0, phase, 0.0, 0.1, ["x", "y", "heading"],
                                       path + shift, np.zeros((11, 3)))
        return planner_outputs([
            ("t", trajectory), ("p", schema.Phase(0.0, "main", phase, 0, [phase])),
            ("s", schema.MissionStatus(0.0, "running", {"phase": phase}))])

    same = compare(outputs(), outputs(), 1e-9)
    assert same["match"] and same["max_trajectory_diff"] == 0.0
    moved = compare(outputs(), outputs(shift=1e-6), 1e-9)
    assert not moved["match"] and "positions differ by 1e-06" in moved["mismatch"]
    assert compare(outputs(), outputs(shift=1e-6), 1e-5)["match"]
    renamed = compare(outputs(), outputs(phase="S"), 1e-9)
    assert not renamed["match"] and "phases" in renamed["mismatch"]
    fewer = planner_outputs([])
    assert "1 recorded, 0 replayed" in compare(outputs(), fewer, 1e-9)["mismatch"]


def test_every_field_of_a_mission_status_is_compared():
    """Discrete fields of the status exactly, its floats within the tolerance; a field an
    older recording leaves out (``recoveries``, ``tracking_error_m``) is not held against the
    replay."""
    base = {"phase": "U", "plan_safe": True, "obstacles_known": 1, "resumed": False,
            "recoveries": 0, "mission_time_s": 2.5, "plan_duration_s": 9.0,
            "goal_error_m": 0.02, "tracking_error_m": {"pioneer": 0.01}}

    def outputs(**changes):
        summary = {key: value for key, value in {**base, **changes}.items() if value != "-"}
        return planner_outputs([("s", schema.MissionStatus(2.5, "running", summary))])

    assert compare(outputs(), outputs())["match"]
    assert compare(outputs(), outputs(goal_error_m=0.02 * (1 + 1e-13)))["match"]
    for change in ({"plan_safe": False}, {"obstacles_known": 2}, {"resumed": True},
                   {"recoveries": 1}, {"goal_error_m": None}, {"goal_error_m": 0.021},
                   {"mission_time_s": 2.6}, {"plan_duration_s": 9.5},
                   {"tracking_error_m": {"pioneer": 0.02}},
                   {"tracking_error_m": {"pioneer": 0.01, "other": 0.0}}):
        report = compare(outputs(), outputs(**change))
        assert not report["match"], change
        assert report["mismatch"].startswith("statuses[0]"), (change, report["mismatch"])
    older = outputs(recoveries="-", tracking_error_m="-")  # recorded before those fields
    assert compare(older, outputs(recoveries=2, tracking_error_m={"pioneer": 0.5}))["match"]
    assert not compare(older, outputs(recoveries=2, plan_safe=False))["match"]


def test_floats_match_within_the_relative_tolerance_and_discrete_fields_exactly():
    """Round-off of another kernel (relative 1e-13 here) passes; a planner change does not."""
    path = np.column_stack([np.linspace(0, 4, 11), np.ones((11, 2))])

    def outputs(scale: float = 1.0, dt: float = 0.1, plan_id: int = 0):
        trajectory = schema.Trajectory(0.5 * scale, "pioneer", plan_id, "U", 0.0, dt,
                                       ["x", "y", "heading"], path * scale, np.zeros((11, 3)))
        return planner_outputs([("t", trajectory),
                                ("p", schema.Phase(0.5 * scale, "main", "U", 0, ["U"]))])

    rounded = compare(outputs(), outputs(scale=1 + 1e-13))
    assert rounded["match"], rounded["mismatch"]
    assert 0.0 < rounded["max_float_diff"] < 1e-12 and rounded["max_tolerance_ratio"] < 1.0
    assert rounded["tolerance"] == {"rtol": 1e-9, "atol": 1e-12}
    changed = compare(outputs(), outputs(scale=1 + 1e-7))
    assert not changed["match"] and changed["max_tolerance_ratio"] > 1.0
    assert "differ by" in changed["mismatch"]
    assert compare(outputs(), outputs(scale=1 + 1e-7), Tolerance(rtol=1e-6))["match"]
    assert not compare(outputs(), outputs(dt=0.1 * (1 + 1e-6)))["match"]  # metadata floats too
    other_plan = compare(outputs(), outputs(plan_id=1))
    assert not other_plan["match"] and "recorded (0," in other_plan["mismatch"]
    with pytest.raises(ValueError, match="--rtol"):
        Tolerance(rtol=-1.0)
