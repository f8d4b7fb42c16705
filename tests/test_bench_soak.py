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


def test_a_baseline_revision_runs_on_the_control_agents():
    """--baseline REV: the control agents run REV's code (exported), on the same runtime."""
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "soak.py"), "--agents", "2",
                           "--control", "1", "--baseline", "HEAD", "--duration", "2",
                           "--warmup", "1"], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    control = report["control"]
    assert control["revision"] == "HEAD" and "runtime_cycle_ratio" not in control
    assert control["zenoh_runtime"] == report["zenoh_runtime"] == COMPACT_RUNTIME
    assert math.isfinite(control["baseline_cycle_ratio"]) and control["baseline_cycle_ratio"] > 0
    assert report["agents_exited"] == [] and report["achieved_rate_fraction"] > 0.5


def test_a_baseline_needs_control_agents_and_a_revision():
    for arguments, message in [(["--baseline", "HEAD"], "--baseline: needs --control"),
                               (["--control", "1", "--baseline", "no-such-revision-x"],
                                "--baseline: no git revision 'no-such-revision-x'")]:
        done = subprocess.run([sys.executable, str(ROOT / "bench" / "soak.py"), "--agents", "2",
                               "--duration", "1", *arguments], capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 2 and message in done.stderr, done.stderr[-2000:]


def test_the_baseline_export_holds_the_agents_packages(tmp_path):
    import importlib.util

    saved = list(sys.path)  # bench/soak.py sets sys.path[0] to the repository root
    try:
        spec = importlib.util.spec_from_file_location("bench_soak", ROOT / "bench" / "soak.py")
        soak = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(soak)
    finally:
        sys.path[:] = saved
    folder = soak.export("HEAD", tmp_path / "baseline", soak.AGENT_PACKAGES)
    for package in soak.AGENT_PACKAGES:
        assert (folder / package / "__init__.py").is_file()
    assert not (folder / "planner").exists()  # only what an agent process imports
    found = subprocess.run([sys.executable, "-c",
                            "import agents.agent; print(agents.agent.__file__)"],
                           cwd=folder, capture_output=True, text=True, timeout=60)
    assert found.stdout.strip().startswith(str(folder))  # -m agents there runs that code
