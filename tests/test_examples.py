"""Smoke tests of examples/: each script runs headless, exits 0 and prints its result."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def run(name: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, str(EXAMPLES / name)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_every_example_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(
        ["learn_from_demos.py", "plan_new_environment.py", "safety_check.py", "seg_pdmp.py"])


def test_learn_from_demos_prints_one_style_per_demonstration():
    out = run("learn_from_demos.py")
    assert "demonstrations: 4" in out
    assert len(re.findall(r"^h = 0\.\d m: style = \[", out, re.MULTILINE)) == 4


def test_plan_new_environment_reaches_the_goal():
    out = run("plan_new_environment.py")
    error = float(re.search(r"goal error: ([0-9.]+) m", out).group(1))
    assert error < 0.05
    peak = float(re.search(r"peak height: ([0-9.]+) m", out).group(1))
    assert 0.4 < peak < 0.7  # between the demonstrations of 0.4 and 0.6 m (goal moved up 0.1)


def test_safety_check_finds_the_middle_environment_unsafe():
    out = run("safety_check.py")
    verdicts = re.findall(r"^h = (0\.\d) m: (safe|UNSAFE)", out, re.MULTILINE)
    assert verdicts == [("0.1", "safe"), ("0.5", "UNSAFE"), ("0.9", "safe")]


def test_seg_pdmp_cuts_four_phases_at_the_velocity_zeros():
    out = run("seg_pdmp.py")
    assert "phases: 4" in out
    bounds = re.findall(r"^phase (\w+): ([0-9.]+) s to ([0-9.]+) s", out, re.MULTILINE)
    assert [b[0] for b in bounds] == ["out", "back", "out", "back"]
    assert [float(b[2]) for b in bounds] == pytest.approx([1.0, 2.0, 3.0, 4.0], abs=0.05)
