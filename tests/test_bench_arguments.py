"""The aerial benchmarks refuse a bad count or budget before any work, one argument per message,
in the project's style (``"--envs: must be >= 1, got 0"``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _refusal(script: str, *arguments: str) -> str:
    run = subprocess.run([sys.executable, str(ROOT / "bench" / script), *arguments],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert run.returncode == 2, run.stderr  # argparse's usage error
    return run.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("arguments, message", [
    (("--budget", "0"), "--budget: must be > 0, got 0.0"),
    (("--budget", "-1.5"), "--budget: must be > 0, got -1.5"),
    (("--envs", "0"), "--envs: must be >= 1, got 0"),
    (("--repeats", "-2"), "--repeats: must be >= 1, got -2"),
    (("--learned-envs", "0"), "--learned-envs: must be >= 1, got 0"),
    (("--envs", "0", "--repeats", "0"), "--envs: must be >= 1, got 0"),  # the first one
])
def test_bench_aerial_names_the_bad_argument(arguments, message):
    assert _refusal("aerial.py", *arguments) == f"aerial.py: error: {message}"


@pytest.mark.parametrize("arguments, message", [
    (("--envs", "0"), "--envs: must be >= 1, got 0"),
    (("--repeats", "0"), "--repeats: must be >= 1, got 0"),
    (("--rounds", "-1"), "--rounds: must be >= 1, got -1"),
    (("--repeats", "0", "--rounds", "0"), "--repeats: must be >= 1, got 0"),
])
def test_bench_aerial_learned_names_the_bad_argument(arguments, message):
    assert _refusal("aerial_learned.py", *arguments) == f"aerial_learned.py: error: {message}"


@pytest.mark.parametrize("script, arguments, message", [
    ("aerial.py", ("--budget", "nan"), "--budget: must be > 0, got nan"),
    ("aerial.py", ("--time-repeats", "0"), "--time-repeats: must be >= 1, got 0"),
    ("drivers.py", ("--agents", "0"), "--agents: must be >= 1, got 0"),
    ("drivers.py", ("--trials", "1"), "--trials: must be >= 2, got 1"),
    ("soak.py", ("--rate", "0"), "--rate: must be > 0, got 0.0"),
    ("soak.py", ("--agents", "2", "--control", "2"),
     "--control: must be >= 0 and < --agents (2), got 2"),
    ("stack.py", ("--duration", "-1"), "--duration: must be > 0, got -1.0"),
    ("faults.py", ("--runs", "0"), "--runs: must be >= 1, got 0"),
    ("seg.py", ("--repeats", "0"), "--repeats: must be >= 1, got 0"),
    ("kernels.py", ("--threads", "0"), "--threads: must be integers >= 1, got '0'"),
])
def test_every_benchmark_names_the_bad_argument(script, arguments, message):
    """The shared check (bench/_args.py): one argument per message, NaN refused as well."""
    assert _refusal(script, *arguments) == f"{script}: error: {message}"
