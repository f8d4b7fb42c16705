"""Online planning and learning speed against the bare matvec floor and movement_primitives.

Model of the aerial-transport size: N = 7 state variables, M = 24 demonstrations over k = 8
environment parameters, 1001 trajectory samples, about 25 style parameters (synthetic smooth
demonstrations: minimum-jerk transfers plus environment-dependent bumps). Everything is measured
side by side in one run; medians of many repetitions. The last line printed is a JSON object.

    python bench/online.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np

from bench.timing import median_ms
from pdmp._mapping import GPRMapping
from pdmp._parametric import PDMP
from pdmp._primitive import GeneralizedPrimitive, learn_primitive

N_DIMS, N_DEMOS, N_ENV, N_STEPS, N_STYLES_TARGET = 7, 24, 8, 1001, 25


def synthetic_demos(rng: np.random.Generator) -> tuple[list, list, np.ndarray]:
    t = np.linspace(0.0, 10.0, N_STEPS)
    u = t / t[-1]
    blend = 10 * u**3 - 15 * u**4 + 6 * u**5
    env = rng.uniform(-1.0, 1.0, size=(N_DEMOS, N_ENV))
    mixing = rng.normal(size=(N_ENV, N_DIMS, 3))
    shapes = np.stack(
        [np.sin(np.pi * u) ** 2, np.sin(2 * np.pi * u) ** 2, np.sin(np.pi * u) ** 2 * u], axis=1
    )  # (T, 3)
    start, goal = rng.normal(size=N_DIMS), rng.normal(size=N_DIMS) + 3.0
    positions = []
    for m in range(N_DEMOS):
        amplitude = np.tanh(np.einsum("k,kns->ns", env[m], mixing))  # (N, 3)
        positions.append(start + (goal - start) * blend[:, None] + shapes @ amplitude.T)
    return [t] * N_DEMOS, positions, env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    times, positions, env = synthetic_demos(rng)

    # energy threshold chosen so the style vector has about 25 entries, like the thesis's model
    threshold = 0.97
    primitive: GeneralizedPrimitive = learn_primitive(
        times, positions, env, energy_threshold=threshold, n_steps=N_STEPS
    )
    closed = primitive.closed_form()
    n_styles = primitive.pdmp.n_styles
    q0, goal = positions[0][0], positions[0][-1]
    query = rng.uniform(-0.8, 0.8, size=N_ENV)
    gp: GPRMapping = primitive.style_mapping  # type: ignore[assignment]

    def online() -> np.ndarray:
        style = gp.predict_mean(query)
        return closed.positions(style, q0, goal)

    matrix = np.ascontiguousarray(rng.normal(size=closed.phi_positions_2d.shape))
    vector = rng.normal(size=n_styles)
    online_ms = median_ms(online, args.repeats)
    matvec_ms = median_ms(lambda: matrix @ vector, args.repeats)
    full_plan_ms = median_ms(lambda: primitive.plan(query, q0, goal), args.repeats)

    def learn_fixed_hyper() -> None:
        pdmp = PDMP(N_DIMS, energy_threshold=threshold).fit(times, positions)
        GPRMapping(optimize=False, lengthscale=2.0).fit(env, pdmp.style_matrix_)

    learn_ms = median_ms(learn_fixed_hyper, max(args.repeats // 10, 10), warmup=1)
    hyper_ms = median_ms(
        lambda: GPRMapping().fit(env, primitive.pdmp.style_matrix_),
        max(args.repeats // 20, 5),
        warmup=1,
    )
    compile_ms = median_ms(
        lambda: type(closed)(primitive.pdmp, closed.duration_s, N_STEPS),
        max(args.repeats // 10, 10),
        warmup=1,
    )

    from movement_primitives.dmp import DMP as MPDMP

    duration = float(times[0][-1])
    mp_dmp = MPDMP(
        n_dims=N_DIMS,
        execution_time=duration,
        dt=duration / (N_STEPS - 1),
        n_weights_per_dim=N_STYLES_TARGET,
    )
    mp_imitate_ms = median_ms(
        lambda: mp_dmp.imitate(times[0], positions[0]), max(args.repeats // 10, 10), warmup=1
    )
    mp_rollout_ms = median_ms(mp_dmp.open_loop, max(args.repeats // 10, 10), warmup=1)

    report = {
        "n_dims": N_DIMS,
        "n_demos": N_DEMOS,
        "n_env_params": N_ENV,
        "n_steps": N_STEPS,
        "n_styles": n_styles,
        "online_ms": online_ms,
        "plan_with_checks_and_variance_ms": full_plan_ms,
        "matvec_ms": matvec_ms,
        "online_over_matvec": online_ms / matvec_ms,
        "mp_rollout_ms": mp_rollout_ms,
        "mp_rollout_over_online": mp_rollout_ms / online_ms,
        "learn_ms": learn_ms,
        "hyperparameter_fit_ms": hyper_ms,
        "closed_form_precompute_ms": compile_ms,
        "mp_imitate_ms": mp_imitate_ms,
        "mp_imitate_over_learn": mp_imitate_ms / learn_ms,
        "thesis_online_ms": 3.91,
        "thesis_learn_ms": 2.63,
        "targets": {
            "online_over_matvec": "<= 3",
            "mp_rollout_over_online": ">= 100",
            "mp_imitate_over_learn": ">= 1",
        },
    }
    for key in (
        "online_ms",
        "matvec_ms",
        "online_over_matvec",
        "mp_rollout_over_online",
        "learn_ms",
        "hyperparameter_fit_ms",
        "mp_imitate_over_learn",
    ):
        print(f"{key:>28}: {report[key]:.4g}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
