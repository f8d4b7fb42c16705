"""bench/kernels.py's verdict: the same management outcome on every kernel, or exit 1."""

from __future__ import annotations

import importlib.util
import platform
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _kernels():
    spec = importlib.util.spec_from_file_location("bench_kernels", ROOT / "bench" / "kernels.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _row(case, kernel, final=0, removed=4, added=4, classes=None):
    return {"case": case, "kernel": kernel, "threads": 1, "final_unsafe": final,
            "removed": removed, "added": added, "iterations": 2, "classes": classes,
            "wall_s": 1.0}


def test_the_outcome_may_differ_by_one_demonstration_and_no_more():
    kernels = _kernels()
    reference = {"hurdle": _row("hurdle", "default")}
    same = kernels.compare([_row("hurdle", "Haswell", removed=5, added=3)], reference)
    assert same["same_outcome"] and same["removed_spread"] == 1 and same["added_spread"] == 1
    two_more = kernels.compare([_row("hurdle", "Haswell", added=6)], reference)
    assert not two_more["same_outcome"] and two_more["added_spread"] == 2
    unsafe = kernels.compare([_row("hurdle", "Zen", final=1)], reference)
    assert not unsafe["same_outcome"] and unsafe["final_unsafe_max"] == 1
    failed = kernels.compare([{"case": "hurdle", "kernel": "Zen", "threads": 2,
                               "error": "ManagementError: did not converge"}], reference)
    assert not failed["same_outcome"] and "did not converge" in failed["failures"][0]
    assert "Zen            2 error: ManagementError" in kernels.table(
        [{"case": "hurdle", "kernel": "Zen", "threads": 2, "error": "ManagementError: x"}])


def test_per_class_counts_are_held_to_the_reference_too():
    kernels = _kernels()
    classes = {"over": {"final_unsafe": 0, "removed": 0, "added": 0},
               "right": {"final_unsafe": 0, "removed": 4, "added": 4}}
    reference = {"aerial": _row("aerial", "default", classes=classes)}
    # the totals agree, but one class swapped two demonstrations for the other's
    moved = {"over": {"final_unsafe": 0, "removed": 2, "added": 2},
             "right": {"final_unsafe": 0, "removed": 2, "added": 2}}
    verdict = kernels.compare([_row("aerial", "Haswell", classes=moved)], reference)
    assert not verdict["same_outcome"] and verdict["removed_spread"] == 2
    extra = {**classes, "left": {"final_unsafe": 0, "removed": 0, "added": 0}}
    verdict = kernels.compare([_row("aerial", "Haswell", classes=extra)], reference)
    assert not verdict["same_outcome"] and "class left" in verdict["failures"][0]


def test_a_kernel_the_cpu_runs_reports_its_name_and_bad_options_are_refused(capsys):
    kernels = _kernels()
    assert kernels.corename(None, None)  # this machine's own, whatever it is
    if platform.machine() in ("x86_64", "AMD64"):
        assert kernels.corename("Prescott", 1) in ("Prescott", "Katmai")  # runs on any x86-64
    for bad in (["--cases", "nope"], ["--threads", "x"], ["--threads", "0"]):
        try:
            kernels.main(bad)
        except SystemExit as stop:
            assert stop.code == 2
        else:
            raise AssertionError(f"{bad} was accepted")
