"""What the benchmarks read of other processes in Linux ``/proc`` (one copy for every script).

The scripts that use it put the repository root on the import path before importing it as
``bench._proc`` (run as ``python bench/<script>.py`` from the root, or loaded by a test).
"""

from __future__ import annotations

import os

__all__ = ["cpu_seconds"]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process so far [s] (Linux ``/proc``)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime
