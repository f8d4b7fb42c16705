"""bench/drivers.py's fleet part: real agent processes at 50 Hz, and none left behind."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process of this bench (an agent or the endpoints child)."""
    try:
        command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z" and ("stack.cli agent" in command or "--child endpoints" in command)


@pytest.mark.slow
def test_two_agent_processes_stream_at_50_hz_and_are_ended():
    run = subprocess.run([sys.executable, str(ROOT / "bench" / "drivers.py"), "--agents", "2",
                          "--duration", "3", "--trials", "20"], cwd=ROOT, capture_output=True,
                         text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    fleet, drivers_only = report["fleet"], report["drivers_only"]
    assert fleet["agents"] == 2 and fleet["started"] == 2
    assert fleet["errors"] == [] and drivers_only["errors"] == []
    assert sorted(fleet["achieved_rate_hz"]) == ["bench_00", "bench_01"]
    for rate in fleet["achieved_rate_hz"].values():
        assert rate == pytest.approx(50.0, rel=0.1)
    assert fleet["cpu_percent_of_one_core"] > 0 and fleet["cpu_percent_per_agent"] > 0
    assert all(cpu > 0 for cpu in fleet["cpu_percent_by_agent"].values())
    assert drivers_only["started"] == 2 and drivers_only["cpu_percent_per_agent"] > 0
    assert report["agent_over_driver_cpu"] > 0
    assert len(fleet["agent_pids"]) == 2
    for pid in [*fleet["agent_pids"], fleet["endpoints_pid"]]:
        assert not _running(pid), f"process {pid} outlived the bench"
