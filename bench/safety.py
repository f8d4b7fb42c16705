"""Benchmark of the style-space safety criterion at aerial-transport size (thesis Table 4.1).

Synthetic but smooth demonstrations stand in for the RRT* ones: N = 7 state variables, M = 24
demonstrations over k = 8 environment parameters, 1001 output steps. The criterion is timed over
2,000 random environments: the GPR's style for each (one batched prediction), then every style
checked exactly at every step against five unsafe sets (a cylinder obstacle over the object's
position, a ball, a floor half-space, joint limits and a yaw-rate limit as bounds), with the exact
style-space margin of every style against every set. The thesis took 23.16 s for its criterion.

Run: ``.venv/bin/python bench/safety.py [--envs 2000] [--repeats 3]``; the last line of output is
one JSON object (``criterion_s`` is the best of the repeats).

BLAS runs single-threaded unless ``OPENBLAS_NUM_THREADS`` says otherwise: the products here are
mid-sized, and on a shared machine OpenBLAS's thread pool makes them several times slower and the
timing erratic; the thread count is part of the report.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

# must precede the first numpy import to take effect
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np  # noqa: E402

from pdmp._primitive import learn_primitive  # noqa: E402
from pdmp._safety import Ball, Bounds, Cylinder, HalfSpace, PrimitiveSafety  # noqa: E402

THESIS_CRITERION_S = 23.16
STATE_NAMES = ("x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21")


def synthetic_demonstrations(
    rng: np.random.Generator, n_demos: int = 24, n_features: int = 8, n_samples: int = 400,
    duration_s: float = 10.0,
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """Smooth 7-D motions whose shape depends smoothly on 8 environment parameters.

    Each variable moves from its start to its goal on a minimum-jerk profile plus three Gaussian
    bumps whose amplitudes are smooth (sinusoidal) functions of the environment parameters.

    Returns times (M,) of (T,), positions (M,) of (T, 7), env params (M, 8), starts and goals
    (M, 7).
    """
    n_dims = len(STATE_NAMES)
    env_params = rng.uniform(0.0, 1.0, (n_demos, n_features))
    mixing = rng.normal(size=(n_dims, 3, n_features))
    phase_shift = rng.uniform(0, np.pi, (n_dims, 3))
    scale = np.array([0.6, 0.6, 0.4, 0.3, 0.4, 0.4, 0.4])
    times = np.linspace(0.0, duration_s, n_samples)
    u = times / duration_s
    blend = 10 * u**3 - 15 * u**4 + 6 * u**5
    centers = np.array([0.3, 0.5, 0.7])
    bumps = np.exp(-0.5 * ((u[:, None] - centers) / 0.09) ** 2) * (u * (1 - u))[:, None] * 4
    starts = np.column_stack([np.full(n_demos, -1.7), np.zeros(n_demos), np.full(n_demos, 1.0),
                              np.zeros((n_demos, 4))]) + rng.normal(0, 0.02, (n_demos, n_dims))
    goals = np.column_stack([np.full(n_demos, 1.7), np.zeros(n_demos), np.full(n_demos, 1.0),
                             np.zeros((n_demos, 4))]) + rng.normal(0, 0.02, (n_demos, n_dims))
    positions = []
    for m in range(n_demos):
        amplitudes = scale[:, None] * np.sin(mixing @ env_params[m] + phase_shift)  # (7, 3)
        path = starts[m] + (goals[m] - starts[m]) * blend[:, None] + bumps @ amplitudes.T
        positions.append(path)
    return [times] * n_demos, positions, env_params, starts, goals


def unsafe_sets() -> list:
    """Five sets placed so that about one environment in eight is unsafe (most styles need the
    full margin computation, the expensive part)."""
    return [
        Cylinder(states=("x_o", "y_o", "z_o"), center=(0.2, 0.6), radius=0.25,
                 axial_range=(0.0, 1.8), name="pillar"),
        Ball(states=("x_o", "y_o", "z_o"), center=(-0.8, -0.75, 1.2), radius=0.25, name="lamp"),
        HalfSpace(states=("z_o",), normal=(-1.0,), offset=-0.55, name="floor"),
        Bounds(states=("eta11", "eta12", "eta21"), lower=(-0.5,) * 3, upper=(0.5,) * 3,
               name="joint-limits"),
        Bounds(states=("psi_o_dot",), lower=(-0.4,), upper=(0.4,), name="yaw-rate"),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    times, positions, env_params, starts, goals = synthetic_demonstrations(rng)
    primitive = learn_primitive(times, positions, env_params, n_steps=1001)
    sets = unsafe_sets()
    queries = rng.uniform(0.0, 1.0, (args.envs, env_params.shape[1]))
    # start and goal per environment, like a scenario whose start/goal move with the environment
    q0 = starts.mean(axis=0) + rng.normal(0, 0.02, (args.envs, len(STATE_NAMES)))
    goal = goals.mean(axis=0) + rng.normal(0, 0.02, (args.envs, len(STATE_NAMES)))
    safety = PrimitiveSafety(primitive, sets, STATE_NAMES)
    safety.evaluate_styles(primitive.pdmp.style_matrix_[:2], primitive.duration_s, q0[:2],
                           goal[:2], margins=True)  # warm-up: closed form and per-set data
    best = {"criterion_s": np.inf}
    for _ in range(args.repeats):
        started = time.perf_counter()
        styles = safety.styles(queries)
        mapped = time.perf_counter()
        membership = safety.evaluate_styles(styles, primitive.duration_s, q0, goal)
        checked = time.perf_counter()
        result = safety.evaluate_styles(styles, primitive.duration_s, q0, goal, margins=True)
        finished = time.perf_counter()
        total = (mapped - started) + (finished - checked)  # styles + check with margins
        if total < best["criterion_s"]:
            best = {
                "criterion_s": total,
                "gpr_s": mapped - started,
                "membership_only_s": checked - mapped,
                "membership_and_margin_s": finished - checked,
            }
    assert np.array_equal(membership.safe, result.safe)
    unsafe_by_set = {s.label: int(np.sum(result.unsafe_step_count[:, k] > 0))
                     for k, s in enumerate(sets)}
    margin = result.margin[result.safe]
    report = {
        **best,
        "thesis_criterion_s": THESIS_CRITERION_S,
        "speedup_vs_thesis": THESIS_CRITERION_S / best["criterion_s"],
        "envs": args.envs,
        "n_dims": len(STATE_NAMES),
        "n_demos": len(positions),
        "n_env_params": env_params.shape[1],
        "n_styles": primitive.pdmp.n_styles,
        "n_steps": primitive.n_steps,
        "unsafe_sets": len(sets),
        "unsafe_envs": int(np.sum(~result.safe)),
        "unsafe_by_set": unsafe_by_set,
        "median_margin_of_safe_styles": float(np.median(margin)) if len(margin) else None,
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
    }
    print(f"safety criterion over {args.envs} environments (N = {report['n_dims']}, "
          f"M = {report['n_demos']}, L = {report['n_styles']}, {report['n_steps']} steps, "
          f"{len(sets)} unsafe sets, exact margins): {best['criterion_s']:.3f} s; thesis "
          f"{THESIS_CRITERION_S} s; ratio {report['speedup_vs_thesis']:.1f}x")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
