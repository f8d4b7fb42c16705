"""bench/stack.py's Zenoh round trip: an echo process that answers, whatever the environment.

(The secured runs broke it once: the echo had no credentials for the run's router, and every
run ended "echo timed out".)
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _bench_stack():
    spec = importlib.util.spec_from_file_location("_bench_stack_for_test",
                                                  ROOT / "bench" / "stack.py")
    module = importlib.util.module_from_spec(spec)
    path = list(sys.path)
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = path  # the script puts the repository root first; leave the path as it was
    return module


def test_the_zenoh_round_trip_has_an_echo(monkeypatch):
    # a secured run's variables in the environment must not leak into the echo's session
    monkeypatch.setenv("PDMP_ZENOH_CONFIG", str(ROOT / "no-such-config.json5"))
    samples = _bench_stack().zenoh_round_trips(5)
    assert len(samples) == 5 and all(0.0 < sample < 5.0 for sample in samples)
