"""bench/soak.py end to end, briefly: real agent processes through the run's secured router,
the ``--control`` agents on Zenoh's default runtime reported apart."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

from bus.session import COMPACT_RUNTIME

ROOT = Path(__file__).resolve().parents[1]


def test_a_short_soak_reports_the_agents_and_the_control_apart():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "soak.py"), "--agents", "2",
                           "--control", "1", "--duration", "3", "--warmup", "1"],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["agents"] == 2 and report["states_sent"] > 0
    assert report["agents_exited"] == [] and report["malformed"] == 0
    assert report["achieved_rate_fraction"] > 0.5  # a gross failure, not the 99 % target
    assert report["zenoh_runtime"] == COMPACT_RUNTIME  # as the measured agent itself reported
    control = report["control"]
    assert control["agents"] == 1
    assert control["zenoh_runtime"] == "()"  # the control agent kept the value it was given
    for value in (report["agent_cycle_cpu_ms"], control["agent_cycle_cpu_ms"],
                  control["runtime_cycle_ratio"], report["transport_floor_cycle_cpu_ms"]):
        assert math.isfinite(value) and value > 0.0
    assert control["agent_path_cycle_cpu_ms"]["mean"] > 0.0
    assert report["agent_path_cycle_cpu_ms"]["mean"] > 0.0
    assert set(report["target"]) == {"achieved_rate_fraction", "dropped", "rss_growth_fraction",
                                     "agent_cycle_cpu_ms"}
