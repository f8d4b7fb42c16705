"""Aerial transport: the learned plan's online time, side by side with an earlier revision.

Times the call ``bench/aerial.py`` times (:meth:`ClassifiedPrimitive.plan_learned` from features,
start, goal and the acceptance check, verification included) on ``--envs`` environments of the
family drawn with ``--seed``: the median of ``--repeats`` calls per environment, then p50 and p99
over the environments. With ``--baseline REV`` the same environments are timed with the code of
git revision ``REV`` too (its ``pdmp``, ``planner`` and ``configs`` exported to a temporary
folder), each revision in its own process and the two taking turns environment by environment
(which goes first alternates), so that both see the same load; ``--rounds`` passes over the
environments, per environment the best. The two revisions' results are compared: the decisions
(accepted, class, rank,
number checked, method) must be identical, the margins equal within 1e-9 and the positions and
velocities within 1e-12 relative. The last line is a JSON object (``new``, ``baseline``,
``p50_ratio``, ``p99_ratio``, ``equivalent``).

    nice -n 19 python bench/aerial_learned.py [--config configs/aerial-transport-active-wider.toml]
        [--envs 300] [--seed 7919] [--repeats 5] [--baseline HEAD] [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CONFIG = "configs/aerial-transport-active-wider.toml"


def worker(root: Path, config: str, count: int, seed: int, repeats: int, out: Path) -> None:
    """Time the learned plan with the packages under ``root``: after ``ready``, one environment
    index per line of stdin, its median time (ms) per line of stdout; at end of input, write the
    results of every environment timed to ``out``."""
    sys.path.insert(0, str(root))
    import statistics
    import time

    import numpy as np

    from planner.scenarios import load_scenario

    scenario = load_scenario("aerial-transport", str(root / config))
    primitive = scenario.learn_planner(scenario.demonstrations(None, progress=False))
    classes = scenario.config.classes
    requests = []
    for env in scenario.sample_environments(count, np.random.default_rng(seed)):
        q0, goal = scenario.start_goal(env)
        requests.append((scenario.features(env), q0, goal, scenario.acceptance(env),
                         classes.learned_order, classes.learned_max_rank or None))
    results: dict[int, Any] = {}
    print("ready", flush=True)
    for line in sys.stdin:
        index = int(line)
        results[index] = primitive.plan_learned(*requests[index])
        samples = []
        for _ in range(repeats):
            started = time.perf_counter()
            primitive.plan_learned(*requests[index])
            samples.append(time.perf_counter() - started)
        print(statistics.median(samples) * 1e3, flush=True)
    ordered = [results[index] for index in sorted(results)]
    records = [[bool(r.accepted), r.class_label, int(r.learned_rank), int(r.n_checked), r.method,
                float(r.margin)] for r in ordered]
    np.savez(out, positions=np.stack([r.positions for r in ordered]),
             velocities=np.stack([r.velocities for r in ordered]), records=json.dumps(records))


BASELINE_PATHS = ("pdmp", "planner", "configs")
"""What a worker of another revision imports and reads (``--baseline`` exports these)."""


def timed(roots: dict[str, Path], args: argparse.Namespace, folder: Path
          ) -> dict[str, dict[str, Any]]:
    """Per revision: the best time (ms) per environment over the rounds and the results."""
    import numpy as np

    workers = {}
    for name, root in roots.items():
        workers[name] = subprocess.Popen(
            [sys.executable, __file__, "--worker", str(root), "--out", str(folder / name),
             "--config", args.config, "--envs", str(args.envs), "--seed", str(args.seed),
             "--repeats", str(args.repeats)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True)
    for process in workers.values():
        if process.stdout.readline().strip() != "ready":
            raise RuntimeError("a timing worker failed to start")
    best = {name: np.full(args.envs, np.inf) for name in roots}
    names = list(roots)
    for _ in range(args.rounds):
        for index in range(args.envs):
            for name in (names if index % 2 == 0 else names[::-1]):
                process = workers[name]
                process.stdin.write(f"{index}\n")
                process.stdin.flush()
                best[name][index] = min(best[name][index], float(process.stdout.readline()))
    runs = {}
    for name, process in workers.items():
        process.stdin.close()
        if process.wait() != 0:
            raise RuntimeError(f"timing worker {name!r} failed")
        with np.load(folder / f"{name}.npz") as data:
            runs[name] = {"plan_ms": best[name], "positions": data["positions"],
                          "velocities": data["velocities"],
                          "records": json.loads(str(data["records"]))}
    return runs


def compare(new: dict[str, Any], old: dict[str, Any]) -> dict[str, Any]:
    """Identical decisions, margins within 1e-9, arrays within 1e-12 relative."""
    import numpy as np

    decisions = sum(a[:5] != b[:5] for a, b in zip(new["records"], old["records"], strict=True))
    margin = max(abs(a[5] - b[5]) if np.isfinite(b[5]) else float(a[5] != b[5])
                 for a, b in zip(new["records"], old["records"], strict=True))
    relative = 0.0
    for key in ("positions", "velocities"):
        scale = np.max(np.abs(old[key]), axis=(1, 2), keepdims=True)
        relative = max(relative, float(np.max(np.abs(new[key] - old[key]) / scale)))
    return {"decision_differences": int(decisions), "max_margin_difference": margin,
            "max_relative_array_difference": relative,
            "equivalent": bool(decisions == 0 and margin <= 1e-9 and relative <= 1e-12)}


def figures(run: dict[str, Any]) -> dict[str, float]:
    import numpy as np

    return {"plan_ms_p50": float(np.percentile(run["plan_ms"], 50)),
            "plan_ms_p99": float(np.percentile(run["plan_ms"], 99)),
            "accepted": sum(r[0] for r in run["records"]) / len(run["records"])}


def main() -> None:
    sys.path.insert(0, str(ROOT))  # bench._args (the workers import their own revision's code)
    from bench._args import refuse_bad
    from bench._revision import export

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=CONFIG, help="relative to the repository root")
    parser.add_argument("--envs", type=int, default=300)
    parser.add_argument("--seed", type=int, default=7919)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", default="", help="git revision to compare against")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--worker", default="", help=argparse.SUPPRESS)
    parser.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = parser.parse_args()
    refuse_bad(parser, [("--envs", args.envs, ">= 1"), ("--repeats", args.repeats, ">= 1"),
                        ("--rounds", args.rounds, ">= 1")])
    if args.worker:
        worker(Path(args.worker), args.config, args.envs, args.seed, args.repeats,
               Path(args.out))
        return
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        roots = {"new": ROOT}
        if args.baseline:
            roots["baseline"] = export(args.baseline, folder / "baseline", BASELINE_PATHS)
        runs = timed(roots, args, folder)
        summary: dict[str, Any] = {name: figures(run) for name, run in runs.items()}
        if args.baseline:
            summary["baseline_revision"] = args.baseline
            for level in ("p50", "p99"):
                summary[f"{level}_ratio"] = (summary["baseline"][f"plan_ms_{level}"]
                                             / summary["new"][f"plan_ms_{level}"])
            summary.update(compare(runs["new"], runs["baseline"]))
    summary.update(envs=args.envs, seed=args.seed, repeats=args.repeats, rounds=args.rounds)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
