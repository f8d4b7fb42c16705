"""Hang-dry figures (matplotlib, Agg): thesis Fig. 6.7 (the demonstrations), Fig. 6.8 (the six
phases) and Fig. 6.9 (missions with one and three obstacles, with the phase bar).

Red: the left robot, blue: the right one; dark lines are the bases' paths, light lines the
grippers'. Boxes grey, the pile brown, the hanger's bar and posts dark brown (seen from above).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from planner.scenarios.hangdry.body import end_effectors
from planner.scenarios.hangdry.settings import PHASES

__all__ = ["plot_demonstrations", "plot_phases", "plot_missions", "draw_world"]

_COLOURS = {"base": ("#b2182b", "#2166ac"), "gripper": ("#f4a582", "#92c5de")}
_PHASE_COLOURS = ("#66c2a5", "#fc8d62", "#8da0cb", "#e78ac3", "#a6d854", "#ffd92f")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, title: str, path: Path) -> Path:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def draw_world(ax: Any, scenario: Any, env: Any) -> None:
    """The pile, the boxes and the hanger seen from above."""
    from matplotlib.patches import Rectangle

    centre, half = scenario.layout.pile_box(env)
    ax.add_patch(Rectangle(centre[:2] - half[:2], *(2 * half[:2]), color="#a6761d", alpha=0.5))
    for box in env.obstacles:
        corner = np.array(box.center) - np.array(box.half_size[:2])
        ax.add_patch(Rectangle(corner, 2 * box.half_size[0], 2 * box.half_size[1],
                               color="0.55", alpha=0.8))
    hanger = scenario.layout.hanger(env)
    ax.plot(hanger.bar[:, 0], hanger.bar[:, 1], color="#543005", lw=3)
    ax.plot(hanger.posts[:, 0, 0], hanger.posts[:, 0, 1], "o", color="#543005", ms=4)


def _paths(ax: Any, scenario: Any, positions: np.ndarray, alpha: float = 1.0,
           colours: tuple | None = None) -> None:
    grippers = end_effectors(positions, scenario.layout.body)
    for i in range(2):
        base = colours[i] if colours else _COLOURS["base"][i]
        light = colours[i] if colours else _COLOURS["gripper"][i]
        ax.plot(grippers[:, i, 0], grippers[:, i, 1], color=light, lw=0.8, alpha=alpha)
        ax.plot(positions[:, 7 * i], positions[:, 7 * i + 1], color=base, lw=1.2, alpha=alpha)


def plot_demonstrations(plot_dir: Path, scenario: Any, demos: Any) -> Path:
    """Fig. 6.7: the demonstrations, one panel each."""
    plt = _pyplot()
    columns = 5
    rows = int(np.ceil(len(demos) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 2.4 * rows), dpi=100)
    for m, ax in enumerate(np.atleast_1d(axes).ravel()):
        if m >= len(demos):
            ax.axis("off")
            continue
        draw_world(ax, scenario, demos.envs[m])
        _paths(ax, scenario, demos.positions[m])
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"demonstration {m + 1}", fontsize=8)
        ax.tick_params(labelsize=6)
    return _save(plt, fig, "Fig. 6.7: demonstrations from the trajectory optimizer (casadi/IPOPT)",
                 Path(plot_dir) / "hang-dry_fig6_7_demonstrations.png")


def plot_phases(plot_dir: Path, scenario: Any, demos: Any) -> Path:
    """Fig. 6.8: each phase's segments (coloured) over the rest of the demonstrations (grey)."""
    from pdmp._segmented import SegmentationCriterion, segment_demonstration

    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 6.5), dpi=100)
    criterion = SegmentationCriterion("labels")
    segmented = [segment_demonstration(t, q, criterion, labels=demos.labels[m])
                 for m, (t, q) in enumerate(zip(demos.times, demos.positions, strict=True))]
    for ax, phase in zip(axes.ravel(), PHASES, strict=True):
        for q in demos.positions:
            _paths(ax, scenario, q, alpha=0.25, colours=("0.8", "0.8"))
        for segments in segmented:
            for segment in segments:
                if segment.phase == phase:
                    _paths(ax, scenario, segment.positions)
        ax.set_title(f"phase {PHASES.index(phase) + 1}: {phase}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    return _save(plt, fig, "Fig. 6.8: the six phases of the hang-dry demonstrations",
                 Path(plot_dir) / "hang-dry_fig6_8_phases.png")


def plot_missions(plot_dir: Path, scenario: Any, missions: list[tuple[Any, Any]]) -> Path:
    """Fig. 6.9: planned missions (never demonstrated environments) and their phase bars."""
    plt = _pyplot()
    fig = plt.figure(figsize=(8 * len(missions), 6.5), dpi=100)
    grid = fig.add_gridspec(2, len(missions), height_ratios=[5, 1])
    for j, (env, mission) in enumerate(missions):
        ax = fig.add_subplot(grid[0, j])
        draw_world(ax, scenario, env)
        _paths(ax, scenario, mission.positions)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{len(env.obstacles)} obstacle(s): phases "
                     + "-".join(str(PHASES.index(p) + 1) for p in mission.sequence))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        bar = fig.add_subplot(grid[1, j])
        for planned in mission.phases:
            index = PHASES.index(planned.phase)
            bar.barh(0, planned.times[-1] - planned.times[0], left=planned.times[0],
                     color=_PHASE_COLOURS[index], edgecolor="k")
            bar.text(0.5 * (planned.times[0] + planned.times[-1]), 0, str(index + 1),
                     ha="center", va="center", fontsize=9)
        bar.set_yticks([])
        bar.set_xlabel("time [s]")
        bar.set_title("phase bar", fontsize=9)
    return _save(plt, fig, "Fig. 6.9: missions planned online in environments never demonstrated",
                 Path(plot_dir) / "hang-dry_fig6_9_missions.png")
