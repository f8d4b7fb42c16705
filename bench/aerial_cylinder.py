"""The thesis 4.3.2 cylinder case checked on the bodies (issue 10).

Runs the per-class demonstration management of ``aerial-transport`` against the ``[safety]``
unsafe sets (the object centre against a 0.6 m cylinder) or ``--unsafe SPEC.json`` (e.g.
``configs/unsafe/aerial-transport-bodies.json``, the envelope's parts) from the managed
demonstrations already cached (the
package's ``data/`` and the cache folder; ``--plan`` plans what is missing with OMPL and writes it
to the cache folder), then checks ``--envs`` environments of the cylinder world drawn with
``--seed``: for every class, the class's *pure* motion (its regression style, no scaling, no
search) against the cylinder alone, on the whole envelope (bar capsule and both vehicle spheres)
with the envelope verifier's certified bound over the whole flown horizon
(:meth:`planner.scenarios.aerial.verify.EnvelopeVerifier.certified_clearance`: no collision hides
between two samples). Counts before management (the 24 original demonstrations) and after.

With ``--config configs/aerial-transport-cylinder-bodies.toml`` the management decides on the
bodies itself (the cylinder + 10 cm), on side-classes (``[classes] split_by_unsafe_side``): the
classes before are those of the original demonstrations, the classes after those the management
kept (``report``: ``seeded`` demonstrations that started a side-class, ``seed_failures``,
``retired`` side-classes with their loop's unsafe environments per iteration). Measured there
(1,000 environments, seed 1000, all from the committed cache): before 813 ``right/cylinder:left``
and 3 ``over/cylinder:left`` motions bring a body into the cylinder, after 0 for every class
(least certified clearance 0.049 m); ``final_unsafe`` 0 after 7 iterations (8 removed, 19 added,
35 demonstrations); ``right/cylinder:right``, seeded by the 4 near-box right originals, retired
at the cap of 10 iterations (36 of 200 unsafe) (docs/scenarios.md, aerial-transport).

Run: ``.venv/bin/python bench/aerial_cylinder.py [--envs 1000] [--seed 1000] [--unsafe FILE]
[--config FILE] [--plan]``; the last line of output is one JSON object: ``before`` and
``after`` (per class, the number of environments whose pure motion brings a body into the
cylinder), ``after_min_clearance_m`` (per class, the least certified clearance), the management
``report`` and ``criterion_unsafe`` (per class, the environments the style-space criterion
itself calls unsafe after management); when the management does not converge, ``error`` and
the unsafe environments of the range per iteration (``history``) instead of the counts after.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np  # noqa: E402

from pdmp._management import ManagementError  # noqa: E402
from pdmp._safety import PrimitiveSafety, parse_unsafe_sets  # noqa: E402
from planner.scenarios import load_scenario  # noqa: E402
from planner.scenarios.aerial.verify import EnvelopeVerifier  # noqa: E402
from planner.scenarios.demo_cache import default_cache_dir  # noqa: E402


def body_entries(world, primitive, envs) -> tuple[dict[str, int], dict[str, float]]:
    """Per class: environments whose pure motion's certified clearance to the cylinder is < 0,
    and the least certified clearance (m)."""
    verifier = EnvelopeVerifier(world.fixed_obstacles, world.geometry, 0.0)
    counts, least = {}, {}
    for label, member in sorted(primitive.primitives.items()):
        values = []
        for env in envs:
            q0, goal = world.start_goal(env)
            positions = member.plan(world.features(env), q0, goal).positions
            values.append(verifier.certified_clearance(positions))
        values = np.array(values)
        counts[label] = int(np.sum(values < 0.0))
        least[label] = float(values.min())
    return counts, least


def criterion_unsafe(world, primitive, unsafe_sets, envs) -> dict[str, int]:
    features = np.array([world.features(env) for env in envs])
    starts = np.array([world.start_goal(env)[0] for env in envs])
    goals = np.array([world.start_goal(env)[1] for env in envs])
    out = {}
    for label, member in sorted(primitive.primitives.items()):
        _, result = PrimitiveSafety(member, unsafe_sets, world.state_names) \
            .evaluate_environments(features, starts, goals)
        out[label] = int(np.sum(~result.safe))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--unsafe", type=Path, default=None, metavar="SPEC.json")
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="aerial-transport config (default configs/aerial-transport.toml)")
    parser.add_argument("--plan", action="store_true",
                        help="plan missing managed demonstrations with OMPL (into the cache)")
    args = parser.parse_args()
    world = load_scenario("aerial-transport", args.config).with_cylinder()
    if args.unsafe is None:
        unsafe_sets = world.unsafe_sets()
    else:
        unsafe_sets = parse_unsafe_sets(json.loads(args.unsafe.read_text()), world.state_names,
                                        source=str(args.unsafe))
    demos = world.demonstrations(None, progress=False)
    started = time.perf_counter()
    cache = default_cache_dir()
    envs = world.sample_environments(args.envs, np.random.default_rng(args.seed))
    before, before_least = body_entries(world, world.learn_planner(demos), envs)
    try:
        managed = world.manage_demonstrations(demos, unsafe_sets, cache_dirs=[cache],
                                              write_dir=cache if args.plan else None,
                                              plan_missing=args.plan)
    except ManagementError as error:
        report = error.report
        print(json.dumps({
            "unsafe_sets": [s.kind for s in unsafe_sets], "envs": args.envs, "seed": args.seed,
            "before": before, "before_min_clearance_m": before_least,
            "error": str(error)[:300],
            "history": [(h["iteration"], h["demos"], h["unsafe_environments"])
                        for h in report["history"]],
            "manage_s": time.perf_counter() - started}))
        sys.exit(1)
    manage_s = time.perf_counter() - started
    after, after_least = body_entries(world, managed.primitive, envs)
    report = managed.report()
    print(json.dumps({
        "unsafe_sets": [s.kind for s in unsafe_sets],
        "envs": args.envs, "seed": args.seed,
        "before": before, "before_min_clearance_m": before_least,
        "after": after, "after_min_clearance_m": after_least,
        "criterion_unsafe": criterion_unsafe(world, managed.primitive, unsafe_sets, envs),
        "report": {key: report[key] for key in ("removed", "added", "seeded", "seed_failures",
                                                "iterations", "initial_unsafe", "final_unsafe",
                                                "final_demos", "planned", "retired")},
        "cache_files": managed.cache_files,
        "manage_s": manage_s,
    }))


if __name__ == "__main__":
    main()
