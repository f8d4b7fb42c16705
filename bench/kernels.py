"""The management loop's outcome under every OpenBLAS kernel and thread count (issue 9).

Runs ``pdmp safety`` as a user does, once per case, OpenBLAS kernel (``OPENBLAS_CORETYPE``) and
thread count (``OPENBLAS_NUM_THREADS``), each in a fresh process, and compares what the loop
decided: ``final_unsafe`` must be 0 everywhere, and the demonstrations removed and added may
differ from the reference run (this machine's own kernel, default threads) by at most one, per
class for the aerial case. Cases:

* ``hurdle-2d-unsafe``: ``pdmp safety hurdle-2d --config configs/hurdle-2d-unsafe.toml``;
* ``hurdle-2d-fig46``: the same with ``configs/hurdle-2d-fig46.toml``;
* ``aerial-cylinder``: ``pdmp safety aerial-transport`` (thesis 4.3.2, the cylinder near the
  start, managed per class; demonstrations it needs and no cache holds are planned by OMPL
  once, then cached: ``planned`` says how many a run planned).

A kernel the CPU cannot run is skipped and said so (``skipped``); the kernel OpenBLAS actually
runs is recorded (``Zen`` runs ``Haswell``'s code, ``Prescott`` reports ``Katmai``).

    python bench/kernels.py [--cases C1,C2] [--kernels K1,K2] [--threads 1,2] [--out FILE.json]

Progress and the table on standard error; the last line printed is a JSON object: ``runs``,
``same_outcome``, ``final_unsafe_max``, ``removed_spread`` and ``added_spread`` (largest
difference from the reference), ``rows`` (one per run: ``case``, ``kernel``, ``threads``,
``corename``, ``final_unsafe``, ``removed``, ``added``, ``iterations``, ``classes``,
``planned``, ``wall_s``) and ``skipped``. Exits 1 unless the outcome is the same everywhere.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Final

ROOT: Final = Path(__file__).resolve().parents[1]
KERNELS: Final = ("Prescott", "Sandybridge", "Haswell", "Zen", "SkylakeX")
THREADS: Final = (1, 2)
CASES: Final = {
    "hurdle-2d-unsafe": ["hurdle-2d", "--config", "configs/hurdle-2d-unsafe.toml"],
    "hurdle-2d-fig46": ["hurdle-2d", "--config", "configs/hurdle-2d-fig46.toml"],
    "aerial-cylinder": ["aerial-transport"],
}
TOLERANCE: Final = 1
"""Demonstrations removed or added may differ from the reference by this many (the issue's)."""
CORENAME: Final = """
import ctypes, glob, os, numpy
a = numpy.ones((64, 64)); assert (a @ a)[0, 0] == 64
found = glob.glob(os.path.join(os.path.dirname(numpy.__file__) + '.libs', '*openblas*'))
name = '?'
for path in found:
    lib = ctypes.CDLL(path)
    for symbol in ('scipy_openblas_get_corename64_', 'openblas_get_corename'):
        if hasattr(lib, symbol):
            function = getattr(lib, symbol)
            function.restype = ctypes.c_char_p
            name = function().decode()
print(name)
"""


def log(text: str) -> None:
    print(f"kernels: {text}", file=sys.stderr, flush=True)


def environment(kernel: str | None, threads: int | None) -> dict[str, str]:
    env = {key: value for key, value in os.environ.items()
           if key not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")}
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = str(threads)
    return env


def corename(kernel: str | None, threads: int | None) -> str | None:
    """The kernel OpenBLAS runs under these settings, or None if the CPU cannot run it."""
    result = subprocess.run([sys.executable, "-c", CORENAME], capture_output=True, text=True,
                            env=environment(kernel, threads), timeout=60, check=False)
    return result.stdout.strip() if result.returncode == 0 else None


def run_case(case: str, kernel: str | None, threads: int | None, work: Path) -> dict[str, Any]:
    """One ``pdmp safety`` run; its decisions."""
    out = work / f"{case}-{kernel or 'default'}-{threads or 'default'}.npz"
    started = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "stack.cli", "safety", *CASES[case], "--out",
                             str(out), "--json"], capture_output=True, text=True, cwd=ROOT,
                            env=environment(kernel, threads), timeout=1800, check=False)
    row: dict[str, Any] = {"case": case, "kernel": kernel or "default", "threads": threads,
                           "exit": result.returncode,
                           "wall_s": round(time.monotonic() - started, 1)}
    lines = [line for line in result.stdout.splitlines() if line.startswith("{")]
    if result.returncode != 0 or not lines:
        row["error"] = (result.stderr.strip().splitlines() or ["no output"])[-1][:300]
        return row
    report = json.loads(lines[-1])
    row.update({key: report.get(key) for key in ("final_unsafe", "removed", "added",
                                                 "iterations", "planned")})
    if "classes" in report:
        row["classes"] = {label: {key: value[key] for key in ("final_unsafe", "removed", "added")}
                          for label, value in report["classes"].items()}
    return row


def _counts(row: dict[str, Any]) -> dict[str, tuple[int, int]]:
    """(removed, added) in total and per class."""
    counts = {"total": (row["removed"], row["added"])}
    for label, value in (row.get("classes") or {}).items():
        counts[label] = (value["removed"], value["added"])
    return counts


def compare(rows: list[dict[str, Any]], reference: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The outcome's spread against each case's reference run."""
    removed_spread = added_spread = final_max = 0
    failures = []
    for row in rows:
        if "error" in row:
            failures.append(f"{row['case']} {row['kernel']}/{row['threads']}: {row['error']}")
            continue
        final_max = max(final_max, row["final_unsafe"])
        base = _counts(reference[row["case"]])
        for label, (removed, added) in _counts(row).items():
            if label not in base:
                failures.append(f"{row['case']} {row['kernel']}/{row['threads']}: class {label}"
                                " is not in the reference")
                continue
            removed_spread = max(removed_spread, abs(removed - base[label][0]))
            added_spread = max(added_spread, abs(added - base[label][1]))
    same = (not failures and final_max == 0 and removed_spread <= TOLERANCE
            and added_spread <= TOLERANCE)
    return {"same_outcome": same, "final_unsafe_max": final_max,
            "removed_spread": removed_spread, "added_spread": added_spread, "failures": failures}


def table(rows: list[dict[str, Any]]) -> str:
    """The runs as a text table (``def``: the machine's own kernel or thread count)."""
    rows = [{**row, "threads": row["threads"] or "def"} for row in rows]
    lines = [f"{'case':18} {'kernel':12} {'thr':>3} {'runs as':12} {'final':>5} {'removed':>7} "
             f"{'added':>5} {'iter':>4} {'planned':>7} {'s':>6}"]
    for row in rows:
        if "error" in row:
            lines.append(f"{row['case']:18} {row['kernel']:12} {row['threads']!s:>3} "
                         f"error: {row['error']}")
            continue
        planned = row.get("planned")
        planned = sum(planned.values()) if isinstance(planned, dict) else planned
        lines.append(f"{row['case']:18} {row['kernel']:12} {row['threads']!s:>3} "
                     f"{row.get('corename', '?'):12} {row['final_unsafe']:>5} {row['removed']:>7} "
                     f"{row['added']:>5} {row['iterations']:>4} {planned!s:>7} {row['wall_s']:>6}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default=",".join(CASES), help=f"subset of {list(CASES)}")
    parser.add_argument("--kernels", default=",".join(KERNELS), help="OPENBLAS_CORETYPE values")
    parser.add_argument("--threads", default=",".join(map(str, THREADS)),
                        help="OPENBLAS_NUM_THREADS values")
    parser.add_argument("--out", default=None, help="write the JSON here too")
    args = parser.parse_args(argv)
    cases = [case.strip() for case in args.cases.split(",") if case.strip()]
    unknown = [case for case in cases if case not in CASES]
    if unknown or not cases:
        parser.error(f"--cases: unknown {unknown}; known: {list(CASES)}")
    kernels = [kernel.strip() for kernel in args.kernels.split(",") if kernel.strip()]
    try:
        threads = [int(value) for value in args.threads.split(",")]
    except ValueError:
        parser.error(f"--threads: integers separated by commas, got {args.threads!r}")
    if not kernels:
        parser.error(f"--kernels: must name at least one kernel, got {args.kernels!r}")
    if not threads or min(threads) < 1:
        parser.error(f"--threads: must be integers >= 1, got {args.threads!r}")
    skipped: dict[str, str] = {}
    settings: list[tuple[str, int]] = []
    names: dict[tuple[str | None, int | None], str] = {(None, None): corename(None, None) or "?"}
    for kernel in kernels:
        for count in threads:
            name = corename(kernel, count)
            if name is None:
                skipped[f"{kernel}/{count}"] = "this CPU cannot run the kernel"
                continue
            names[(kernel, count)] = name
            settings.append((kernel, count))
    started = time.monotonic()
    rows: list[dict[str, Any]] = []
    reference: dict[str, dict[str, Any]] = {}
    total = len(cases) * (1 + len(settings))
    done = 0
    with tempfile.TemporaryDirectory(prefix="pdmp-kernels-") as folder:
        for case in cases:
            for kernel, count in [(None, None), *settings]:
                row = run_case(case, kernel, count, Path(folder))
                row["corename"] = names[(kernel, count)]
                done += 1
                log(f"{done}/{total} {case} {row['kernel']}/{count or 'default'}: "
                    + (row.get("error") or f"final_unsafe {row['final_unsafe']}, removed "
                       f"{row['removed']}, added {row['added']}") + f" ({row['wall_s']} s)")
                if kernel is None:
                    if "error" in row:
                        raise SystemExit(f"{case}: the reference run failed: {row['error']}")
                    reference[case] = row
                else:
                    rows.append(row)
    verdict = compare(rows, reference)
    all_rows = [*reference.values(), *rows]
    print(table(all_rows), file=sys.stderr, flush=True)
    result = {"runs": len(all_rows), **verdict, "tolerance": TOLERANCE,
              "rows": all_rows, "skipped": skipped, "wall_s": round(time.monotonic() - started, 1)}
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result))
    return 0 if verdict["same_outcome"] else 1


if __name__ == "__main__":
    sys.exit(main())
