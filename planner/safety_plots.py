"""Plots of the safety criterion and of demonstration management (matplotlib, Agg, PNG).

* :func:`plot_style_space` — thesis Fig. 4.4: the unsafe region (purple) in a 2-D slice of style
  space, the demonstrations' styles (red points, new ones blue, unsafe ones crossed) and the GPR
  style curve over the environment range (red line). With L = 2 the slice is the whole style
  space; otherwise it is the plane through the curve's mean spanned by the two principal
  directions of the curve and the demonstrations, and points off the plane are projected onto it
  (so a point may appear inside the purple region yet be safe). The region is exact on a grid:
  each grid style's motion is checked at every sampled step (:class:`SafetyCriterion`), for the
  start, goal and duration of the middle environment of the range.
* :func:`plot_trajectories` — thesis Fig. 4.5: demonstrations (light blue) and generalized
  motions over the range (dark blue; dashed red where unsafe), with the unsafe sets drawn in the
  plane of the first two state variables.
* :func:`plot_management` — both, before and after the loop, into a folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from pdmp._primitive import GeneralizedPrimitive  # noqa: E402
from pdmp._safety import (  # noqa: E402
    Ball,
    Bounds,
    Box,
    Cylinder,
    HalfSpace,
    SafetyCriterion,
    UnsafeSet,
    trajectory_signed_distances,
)
from planner.plotting import save_figure  # noqa: E402

__all__ = ["style_slice", "plot_style_space", "plot_trajectories", "draw_unsafe_sets",
           "plot_management"]

_UNSAFE_COLOR = "#8e44ad"


def style_slice(curve: np.ndarray, demo_styles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base point (L,) and two orthonormal directions (2, L) of the plotted plane.

    The identity for L = 2; else the curve's mean and the top two principal directions of the
    curve and the demonstration styles together.
    """
    n_styles = curve.shape[1]
    if n_styles == 2:
        return np.zeros(2), np.eye(2)
    if n_styles == 1:
        raise ValueError("style_slice: a 1-D style space has no 2-D slice")
    base = curve.mean(axis=0)
    stacked = np.vstack([curve, demo_styles]) - base
    _, _, vt = np.linalg.svd(stacked, full_matrices=True)
    return base, vt[:2]


def _axis_labels(primitive: GeneralizedPrimitive, state_names: Sequence[str]) -> list[str]:
    if primitive.pdmp.n_styles != 2:
        return ["style PC 1", "style PC 2"]
    labels = []
    for n, sl in enumerate(primitive.pdmp.style_slices()):
        labels += [f"style of {state_names[n]} ({i + 1})" for i in range(sl.stop - sl.start)]
    return labels


def plot_style_space(
    ax: Any,
    scenario: Any,
    primitive: GeneralizedPrimitive,
    demo_envs: Sequence[Any],
    range_envs: Sequence[Any],
    unsafe_sets: Sequence[UnsafeSet],
    title: str,
    new_demos: Sequence[bool] | None = None,
    resolution: int = 140,
) -> None:
    """Draw Fig. 4.4 for one primitive on ``ax`` (see the module docstring)."""
    features = np.array([scenario.features(env) for env in range_envs], dtype=float)
    curve = np.atleast_2d(primitive.style_mapping.predict(features).mean)
    demo_styles = primitive.pdmp.style_matrix_
    base, axes = style_slice(curve, demo_styles)
    curve_uv = (curve - base) @ axes.T
    demo_uv = (demo_styles - base) @ axes.T
    points = np.vstack([curve_uv, demo_uv])
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.6 * np.maximum(high - low, 0.05 * (1.0 + np.abs(points).max()))
    u = np.linspace(low[0] - pad[0], high[0] + pad[0], resolution)
    v = np.linspace(low[1] - pad[1], high[1] + pad[1], resolution)
    grid_u, grid_v = np.meshgrid(u, v)
    grid_styles = base + grid_u.reshape(-1, 1) * axes[0] + grid_v.reshape(-1, 1) * axes[1]
    middle = range_envs[len(range_envs) // 2]
    q0, goal = scenario.start_goal(middle)
    closed = primitive.closed_form(primitive.duration_for(scenario.features(middle)))
    criterion = SafetyCriterion(closed, unsafe_sets, scenario.state_names)
    unsafe = ~criterion.evaluate(grid_styles, q0, goal).safe.reshape(grid_u.shape)
    ax.pcolormesh(grid_u, grid_v, unsafe.astype(float), shading="auto",
                  cmap=ListedColormap(["white", _UNSAFE_COLOR]), vmin=0, vmax=1, alpha=0.55,
                  rasterized=True)
    demo_q0 = np.array([scenario.start_goal(env)[0] for env in demo_envs])
    demo_goal = np.array([scenario.start_goal(env)[1] for env in demo_envs])
    demo_crit = [SafetyCriterion(primitive.closed_form(float(d)), unsafe_sets,
                                 scenario.state_names) for d in primitive.pdmp.durations_]
    demo_safe = np.array([c.evaluate(s[None], a, b).safe[0] for c, s, a, b in
                          zip(demo_crit, demo_styles, demo_q0, demo_goal, strict=True)])
    ax.plot(curve_uv[:, 0], curve_uv[:, 1], "-", color="red", lw=1.5,
            label="GPR styles over the range")
    new = np.zeros(len(demo_styles), dtype=bool) if new_demos is None else np.asarray(new_demos)
    for mask, color, label in ((~new, "red", "demonstrations"), (new, "#1f77b4", "new")):
        if np.any(mask):
            ax.plot(demo_uv[mask, 0], demo_uv[mask, 1], "o", color=color, ms=6, label=label,
                    zorder=4)
    if np.any(~demo_safe):
        ax.plot(demo_uv[~demo_safe, 0], demo_uv[~demo_safe, 1], "x", color="black", ms=10,
                mew=2, label="unsafe demonstration", zorder=5)
    labels = _axis_labels(primitive, scenario.state_names)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(title, fontsize=10)
    ax.plot([], [], "s", color=_UNSAFE_COLOR, alpha=0.55, label="unsafe styles")
    ax.legend(fontsize=7, loc="best")


def draw_unsafe_sets(ax: Any, unsafe_sets: Sequence[UnsafeSet],
                     axis_names: tuple[str, str]) -> None:
    """Draw the sets that live in the plane ``axis_names`` (balls, boxes, cylinders' disks,
    half-spaces and bounds of those two variables); others are left out."""
    first, second = axis_names
    style = {"facecolor": "red", "edgecolor": "darkred", "alpha": 0.35, "zorder": 3}
    for unsafe_set in unsafe_sets:
        states = list(unsafe_set.states)
        if isinstance(unsafe_set, (Ball, Cylinder)) and states[:2] in ([first, second],
                                                                      [second, first]):
            center = list(unsafe_set.center[:2])
            if states[0] == second:
                center.reverse()
            if isinstance(unsafe_set, Ball) and not unsafe_set.inside:
                ax.add_patch(Circle(tuple(center), unsafe_set.radius, fill=False,
                                    edgecolor="darkred", ls="--", zorder=3))
            elif isinstance(unsafe_set, Cylinder) or len(states) == 2:
                ax.add_patch(Circle(tuple(center), unsafe_set.radius, **style))
        elif isinstance(unsafe_set, Box) and sorted(states) == sorted([first, second]):
            i, j = states.index(first), states.index(second)
            low, high = np.asarray(unsafe_set.lower), np.asarray(unsafe_set.upper)
            ax.add_patch(Rectangle((low[i], low[j]), high[i] - low[i], high[j] - low[j],
                                   **style))
        elif isinstance(unsafe_set, Bounds):
            for k, name in enumerate(states):
                for bound in (unsafe_set.lower[k], unsafe_set.upper[k]):
                    if np.isfinite(bound) and name in (first, second):
                        line = ax.axvline if name == first else ax.axhline
                        line(bound, color="darkred", ls="--", lw=1)
        elif isinstance(unsafe_set, HalfSpace) and sorted(states) == sorted([first, second]):
            normal = np.array([unsafe_set.normal[states.index(first)],
                               unsafe_set.normal[states.index(second)]])
            if abs(normal[1]) > 1e-12:
                xs = np.array(ax.get_xlim())
                ax.plot(xs, (unsafe_set.offset - normal[0] * xs) / normal[1], color="darkred",
                        ls="--", lw=1)
            else:
                ax.axvline(unsafe_set.offset / normal[0], color="darkred", ls="--", lw=1)


def plot_trajectories(
    ax: Any,
    scenario: Any,
    primitive: GeneralizedPrimitive,
    demos: Any,
    envs: Sequence[Any],
    unsafe_sets: Sequence[UnsafeSet],
    title: str,
) -> None:
    """Draw Fig. 4.5 for one primitive on ``ax`` (see the module docstring)."""
    names = tuple(scenario.state_names[:2])
    for m, positions in enumerate(demos.positions):
        ax.plot(positions[:, 0], positions[:, 1], color="#9ecae1", lw=2.5, alpha=0.9,
                label="demonstrations" if m == 0 else None, zorder=1)
    drawn_safe = drawn_unsafe = False
    for env in envs:
        if hasattr(scenario, "draw_environment"):
            scenario.draw_environment(ax, env, "#7f7f7f")
        q0, goal = scenario.start_goal(env)
        plan = primitive.plan(scenario.features(env), q0, goal)
        closed = primitive.closed_form(plan.duration_s)
        safe = SafetyCriterion(closed, unsafe_sets, scenario.state_names).check(
            plan.style, q0, goal).safe
        if hasattr(scenario, "environment_unsafe_sets"):
            distances = trajectory_signed_distances(scenario.environment_unsafe_sets(env),
                                                    scenario.state_names, plan.positions,
                                                    plan.velocities)
            safe = safe and all(bool(np.all(d > 0)) for d in distances.values())
        label = None
        if safe and not drawn_safe:
            label, drawn_safe = "generalized motion", True
        elif not safe and not drawn_unsafe:
            label, drawn_unsafe = "unsafe generalized motion", True
        ax.plot(plan.positions[:, 0], plan.positions[:, 1], "-" if safe else "--",
                color="#08306b" if safe else "red", lw=1.3, zorder=2, label=label)
    draw_unsafe_sets(ax, unsafe_sets, names)
    first = demos.positions[0]
    ax.plot(*first[0, :2], "o", color="red", ms=6, zorder=4)
    ax.plot(*first[-1, :2], "o", color="black", ms=6, zorder=4)
    ax.set_xlabel(f"{names[0]} [m]")
    ax.set_ylabel(f"{names[1]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title, fontsize=10)


def plot_management(out_dir: Path, scenario: Any, result: Any,
                    unsafe_sets: Sequence[UnsafeSet], n_motions: int = 12) -> dict[str, Path]:
    """Fig. 4.4 and 4.5 before and after the loop: ``style_space.png``, ``trajectories.png``.

    Parameters
    ----------
    result : a :class:`pdmp._management.ManagementResult`.
    n_motions : generalized motions drawn per panel, evenly spread over the range.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    range_envs = result.range_envs
    picks = np.linspace(0, len(range_envs) - 1, n_motions).round().astype(int)
    shown = [range_envs[i] for i in picks]
    report = result.report
    before_title = (f"before: {len(result.initial_demos)} demonstrations, "
                    f"{report['initial_unsafe']} of {len(range_envs)} environments unsafe")
    after_title = (f"after: {len(result.demos)} demonstrations (-{report['removed']} "
                   f"+{report['added']}), {report['final_unsafe']} unsafe")
    new = [r.origin != "original" for r in result.records]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), dpi=110)
    plot_style_space(axes[0], scenario, result.initial_primitive, result.initial_demos.envs,
                     range_envs, unsafe_sets, before_title)
    plot_style_space(axes[1], scenario, result.primitive, result.demos.envs, range_envs,
                     unsafe_sets, after_title, new_demos=new)
    fig.suptitle(f"{scenario.name}: unsafe region in style space (thesis Fig. 4.4)")
    fig.tight_layout()
    style_path = save_figure(fig, out_dir / "style_space.png")
    plt.close(fig)
    fig, axes = plt.subplots(2, 1, figsize=(9, 8.5), dpi=110)
    plot_trajectories(axes[0], scenario, result.initial_primitive, result.initial_demos, shown,
                      unsafe_sets, before_title)
    plot_trajectories(axes[1], scenario, result.primitive, result.demos, shown, unsafe_sets,
                      after_title)
    fig.suptitle(f"{scenario.name}: generalized motions (thesis Fig. 4.5)")
    fig.tight_layout()
    trajectory_path = save_figure(fig, out_dir / "trajectories.png")
    plt.close(fig)
    return {"style_space": style_path, "trajectories": trajectory_path}
