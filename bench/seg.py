"""Seg-PDMP online speed on the tracks mission against a movement_primitives DMP rollout.

Measured side by side in one run (medians of many repetitions), on the tracks scenario's
configuration and its four vehicle-model demonstrations:

* per-phase online plan time (GPR style / ``t_p`` / ``g_p``, closed form, frame transform) for P,
  S and U, against the thesis's 0.54-5.25 ms per phase (hang-dry, its hardware);
* phase-decision time (nearest centroid on the course ahead);
* the whole three-course mission (decisions included) and
  ``seg_mission_over_mp_rollout``: that time over one ``movement_primitives`` ``DMP.open_loop()``
  (3 dimensions, the mission's duration and sample period) — the target is < 1.

The last line printed is a JSON object.

    python bench/seg.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np

from bench._args import refuse_bad
from bench.timing import median_ms
from pdmp._dmp import resample_uniform
from planner.scenarios import load_scenario

THESIS_PER_PHASE_MS = (0.54, 5.25)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    refuse_bad(parser, [("--repeats", args.repeats, ">= 1")])

    scenario = load_scenario("tracks")
    demos = scenario.demonstrations(None, progress=False)
    started = time.perf_counter()
    seg = scenario.learn_planner(demos)
    learn_ms = (time.perf_counter() - started) * 1e3

    mission = scenario.mission_from_settings(scenario.config.demonstrations.settings[0])
    requests = scenario.phase_requests(mission)
    reference = scenario.reference(mission)
    dt = scenario.config.seg.plan_dt_s

    def plan() -> object:
        return seg.plan_mission(requests, reference.start, anchor=scenario.origin, dt_s=dt)

    for _ in range(5):
        plan()
    per_phase: dict[str, list[float]] = {name: [] for name in mission.order}
    decisions: list[float] = []
    mission_ms: list[float] = []
    for _ in range(args.repeats):
        started = time.perf_counter()
        result = plan()
        mission_ms.append((time.perf_counter() - started) * 1e3)
        for item in result.phases:
            per_phase[item.phase].append(item.plan_time_ms)
            decisions.append(item.decision_time_ms)
    n_samples = len(result.times)
    duration_s = float(result.times[-1])

    from movement_primitives.dmp import DMP

    n_weights = scenario.config.primitive.n_kernels
    dmp = DMP(n_dims=3, execution_time=duration_s, dt=dt, n_weights_per_dim=n_weights)
    demo_times = np.linspace(0.0, duration_s, n_samples)
    demo_positions = resample_uniform(demos.times[0], demos.positions[0], n_samples)
    dmp.imitate(demo_times, demo_positions)
    dmp.configure(start_y=reference.start, goal_y=reference.goal)
    mp_ms = median_ms(dmp.open_loop, max(args.repeats // 4, 5))

    mission_median = statistics.median(mission_ms)
    phase_medians = {name: statistics.median(values) for name, values in per_phase.items()}
    report = {
        "benchmark": "seg",
        "repeats": args.repeats,
        "mission": "".join(mission.order),
        "mission_samples": n_samples,
        "mission_duration_s": duration_s,
        "dt_s": dt,
        "seg_learn_ms": learn_ms,
        "per_phase_plan_ms": phase_medians,
        "per_phase_plan_ms_range": [min(phase_medians.values()), max(phase_medians.values())],
        "thesis_per_phase_ms_range": list(THESIS_PER_PHASE_MS),
        "phase_decision_ms": statistics.median(decisions),
        "seg_mission_ms": mission_median,
        "seg_mission_ms_p90": float(np.percentile(mission_ms, 90)),
        "mp_open_loop_ms": mp_ms,
        "mp_n_weights_per_dim": n_weights,
        "seg_mission_over_mp_rollout": mission_median / mp_ms,
        "target_seg_mission_over_mp_rollout": 1.0,
    }
    for name, value in phase_medians.items():
        print(f"phase {name}: {value:.3f} ms per online plan")
    print(f"phase decision: {report['phase_decision_ms']:.4f} ms")
    print(f"mission {report['mission']} ({n_samples} samples, {duration_s:.1f} s): "
          f"{mission_median:.3f} ms; movement_primitives open_loop: {mp_ms:.2f} ms; ratio "
          f"{report['seg_mission_over_mp_rollout']:.3f}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
