"""Figures of the aerial transport (matplotlib 3-D, Agg backend, PNG files).

* :func:`plot_demonstrations` — the demonstrations, one panel each (thesis Fig. 3.5);
* :func:`plot_generalized` — generalized motions for single and twin obstacles (Fig. 3.7);
* :func:`plot_management` — the same environments before and after demonstration management
  with the cylinder (Fig. 4.9).

Colours follow the thesis: the object centre black, vehicle 1 red, vehicle 2 blue, the
demonstrations' object centres grey, obstacles translucent.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from planner.scenarios.aerial.geometry import Box, Cylinder, Obstacle, body_positions  # noqa: E402
from planner.scenarios.aerial.settings import AerialGeometry  # noqa: E402

__all__ = ["draw_obstacle", "draw_motion", "plot_demonstrations", "plot_generalized",
           "plot_management", "write_figures"]

_BODY_COLORS = ("#d62728", "#1f77b4")


def draw_obstacle(ax: Any, obstacle: Obstacle, color: str = "#8c8c8c", alpha: float = 0.3) -> None:
    """Draw a box (six faces) or a vertical cylinder (side surface) on a 3-D axis."""
    if isinstance(obstacle, Box):
        low, high = obstacle.lower, obstacle.upper
        corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                            for z in (low[2], high[2])])
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
                 [1, 3, 7, 5]]
        ax.add_collection3d(Poly3DCollection([corners[f] for f in faces], facecolor=color,
                                             edgecolor="#555555", linewidth=0.3, alpha=alpha))
    elif isinstance(obstacle, Cylinder):
        angle, height = np.meshgrid(np.linspace(0.0, 2.0 * np.pi, 24),
                                    np.array([obstacle.z_min, obstacle.z_max]))
        ax.plot_surface(obstacle.center[0] + obstacle.radius * np.cos(angle),
                        obstacle.center[1] + obstacle.radius * np.sin(angle), height,
                        color=color, alpha=alpha, linewidth=0)
    else:
        raise TypeError(f"obstacle: expected Box or Cylinder, got {type(obstacle).__name__}")


def draw_motion(ax: Any, positions: np.ndarray, geometry: AerialGeometry, bodies: bool = True,
                color: str = "black", linewidth: float = 1.6, linestyle: str = "-") -> None:
    """Object-centre path (and with ``bodies`` both vehicles' body paths) of (T, 7) states."""
    positions = np.asarray(positions, dtype=float)
    ax.plot(positions[:, 0], positions[:, 1], positions[:, 2], color=color, lw=linewidth,
            ls=linestyle)
    if bodies:
        body = body_positions(positions, geometry)
        for i, body_color in enumerate(_BODY_COLORS):
            ax.plot(body[:, i, 0], body[:, i, 1], body[:, i, 2], color=body_color,
                    lw=0.8 * linewidth, ls=linestyle)


def _frame(ax: Any, title: str) -> None:
    ax.set_xlim(-3.5, 3.5)
    ax.set_ylim(-2.5, 2.5)
    ax.set_zlim(0.0, 3.0)
    ax.set_box_aspect((7.0, 5.0, 3.0))
    ax.view_init(elev=28, azim=-60)
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=5, pad=0)
    ax.set_xlabel("x [m]", fontsize=6, labelpad=-6)
    ax.set_ylabel("y [m]", fontsize=6, labelpad=-6)
    ax.set_zlabel("z [m]", fontsize=6, labelpad=-6)


def _save(fig: Any, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_demonstrations(
    path: Path,
    scenario: Any,
    envs: Sequence[Mapping[str, Any]],
    positions: Sequence[np.ndarray],
    labels: Sequence[str] = (),
    columns: int = 6,
    unsafe: Sequence[bool] = (),
) -> Path:
    """One 3-D panel per demonstration with its obstacles (thesis Fig. 3.5 / 4.7).

    Parameters
    ----------
    path : PNG file.
    scenario : the aerial scenario (geometry, fixed obstacles).
    envs, positions : M environments and their (T_m, 7) demonstrations.
    labels : M titles (e.g. the avoidance cases).
    unsafe : M flags; a flagged panel gets a red background (Fig. 4.7a).
    """
    if len(envs) != len(positions) or len(envs) == 0:
        raise ValueError("envs, positions: need the same non-zero number of demonstrations")
    rows = int(np.ceil(len(envs) / columns))
    fig = plt.figure(figsize=(2.4 * columns, 2.0 * rows), dpi=110)
    for m, (env, states) in enumerate(zip(envs, positions, strict=True)):
        ax = fig.add_subplot(rows, columns, m + 1, projection="3d")
        if m < len(unsafe) and unsafe[m]:
            ax.set_facecolor("#f6c9c9")
        for obstacle in scenario.obstacles(env):
            draw_obstacle(ax, obstacle, "#d62728" if isinstance(obstacle, Cylinder) else
                          "#8c8c8c")
        draw_motion(ax, states, scenario.geometry, linewidth=1.0)
        _frame(ax, labels[m] if m < len(labels) else f"demo {m}")
    fig.tight_layout()
    return _save(fig, path)


def plot_generalized(
    path: Path,
    scenario: Any,
    demo_positions: Sequence[np.ndarray],
    panels: Sequence[tuple[Mapping[str, Any], np.ndarray, str]],
) -> Path:
    """Generalized motions over the demonstrations' object-centre paths (thesis Fig. 3.7).

    Parameters
    ----------
    demo_positions : the demonstrations (T_m, 7), drawn in grey.
    panels : ``(env, positions (T, 7), title)`` per panel: single and twin-obstacle plans.
    """
    if not panels:
        raise ValueError("panels: nothing to plot")
    columns = min(2, len(panels))
    rows = int(np.ceil(len(panels) / columns))
    fig = plt.figure(figsize=(5.2 * columns, 3.8 * rows), dpi=110)
    for index, (env, positions, title) in enumerate(panels):
        ax = fig.add_subplot(rows, columns, index + 1, projection="3d")
        for states in demo_positions:
            ax.plot(states[:, 0], states[:, 1], states[:, 2], color="#b0b0b0", lw=0.6)
        for obstacle in scenario.obstacles(env):
            draw_obstacle(ax, obstacle)
        draw_motion(ax, positions, scenario.geometry)
        _frame(ax, title)
    fig.tight_layout()
    return _save(fig, path)


def plot_management(
    path: Path,
    scenario: Any,
    envs: Sequence[Mapping[str, Any]],
    before: Sequence[np.ndarray],
    after: Sequence[np.ndarray],
    titles: Sequence[str] = ("without management", "with management"),
) -> Path:
    """The same environments without (top row) and with (bottom row) management (Fig. 4.9).

    ``before``/``after`` hold one (T, 7) motion per environment; the scenario's fixed obstacles
    (the cylinder) are drawn in red.
    """
    if not (len(envs) == len(before) == len(after)) or not envs:
        raise ValueError("envs, before, after: need the same non-zero length")
    fig = plt.figure(figsize=(5.0 * len(envs), 7.4), dpi=110)
    for row, motions in enumerate((before, after)):
        for column, (env, positions) in enumerate(zip(envs, motions, strict=True)):
            ax = fig.add_subplot(2, len(envs), row * len(envs) + column + 1, projection="3d")
            for obstacle in scenario.obstacles(env):
                draw_obstacle(ax, obstacle, "#d62728" if isinstance(obstacle, Cylinder) else
                              "#8c8c8c")
            draw_motion(ax, positions, scenario.geometry)
            _frame(ax, f"{titles[row]} ({chr(ord('a') + row * len(envs) + column)})")
    fig.tight_layout()
    return _save(fig, path)


def write_figures(out_dir: Path, scenario: Any, seed: int = 3) -> dict[str, Path]:
    """The thesis's aerial figures from the committed data (nothing is re-planned by OMPL).

    ``fig3_5_demonstrations.png`` (the 24 demonstrations), ``fig3_7_generalized.png`` (two
    seeded single-obstacle environments and two twin-obstacle ones), ``fig4_7_managed_demos.png``
    (the demonstrations after management with the cylinder, the removed ones were flagged red in
    the original set: ``fig4_7_unsafe_demos.png``) and ``fig4_9_management.png`` (two
    environments without and with management).
    """
    from planner.scenarios.aerial.twin import example_twin_environments, plan_twin

    out_dir = Path(out_dir)
    demos = scenario.demonstrations(None, progress=False)
    primitive = scenario.learn_planner(demos)
    paths = {"demonstrations": plot_demonstrations(out_dir / "fig3_5_demonstrations.png",
                                                   scenario, demos.envs, demos.positions,
                                                   demos.labels)}
    panels = []
    for env in scenario.sample_environments(2, np.random.default_rng(seed)):
        result = scenario.plan_with(primitive, env)
        panels.append((env, result.positions, f"single obstacle ({result.class_label})"))
    twins = example_twin_environments()
    for name in ("over-then-left", "over-then-right"):
        (env,) = scenario.parse_environments(twins[name])
        panels.append((env, plan_twin(scenario, primitive, env).positions,
                       f"twin obstacles ({name})"))
    paths["generalized"] = plot_generalized(out_dir / "fig3_7_generalized.png", scenario,
                                            demos.positions, panels)

    world = scenario.with_cylinder()
    managed = world.manage_demonstrations(demos, world.unsafe_sets(), plan_missing=False)
    unsafe = {env["name"] for env in managed.results["right"].report["initial_unsafe_demos"]}
    paths["unsafe_demos"] = plot_demonstrations(
        out_dir / "fig4_7_unsafe_demos.png", world, demos.envs, demos.positions, demos.labels,
        unsafe=[env.get("name") in unsafe for env in demos.envs])
    new = managed.demos
    paths["managed_demos"] = plot_demonstrations(out_dir / "fig4_7_managed_demos.png", world,
                                                 new.envs, new.positions, new.labels)
    envs = [env for env in demos.envs if env.get("name") in ("right-noyaw-m1-d1",
                                                             "right-yaw-m1-d1")]
    before, after = [], []
    for env in envs:
        q0, goal = world.start_goal(env)
        features = world.features(env)
        before.append(primitive.primitives["right"].plan(features, q0, goal).positions)
        after.append(managed.primitive.primitives["right"].plan(features, q0, goal).positions)
    paths["management"] = plot_management(out_dir / "fig4_9_management.png", world, envs,
                                          before, after)
    return paths
