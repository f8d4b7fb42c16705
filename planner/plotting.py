"""Plots people would rather look at than read (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_plans", "save_figure"]


def save_figure(figure: Any, path: Path, **options: Any) -> Path:
    """Write a matplotlib figure atomically; returns the path written.

    A path without a suffix gets ``.png`` (matplotlib adds it anyway; the path reported must be
    the file that exists); the suffix picks the format. Refuses non-regular targets and keeps
    the previous file on any error (:func:`pdmp._files.write_atomically`).
    """
    from pdmp._files import write_atomically

    path = Path(path)
    if not path.suffix:
        path = path.with_suffix(".png")
    file_format = path.suffix.lstrip(".").lower()
    return write_atomically(path, lambda stream: figure.savefig(stream, format=file_format,
                                                                **options))


def plot_plans(
    path: Path,
    scenario: Any,
    demos: Any,
    planned: Sequence[Any],
    title: str | None = None,
    axes: tuple[int, int] = (0, 1),
) -> Path:
    """Demonstrations (light) and planned trajectories (dark) in a 2-D projection of the state.

    ``scenario.draw_environment(ax, env, color)`` draws each planned environment's obstacles when
    the scenario provides it.
    """
    i, j = axes
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=120)
    for m, positions in enumerate(demos.positions):
        ax.plot(positions[:, i], positions[:, j], color="#9ecae1", lw=2.5, alpha=0.9,
                label="demonstrations" if m == 0 else None, zorder=1)
    colors = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(planned), 1)))
    for item, color in zip(planned, colors, strict=False):
        if hasattr(scenario, "draw_environment"):
            scenario.draw_environment(ax, item.env, color)
        positions = item.result.positions
        style = "-" if item.evaluation.success else "--"
        ax.plot(positions[:, i], positions[:, j], style, color=color, lw=1.6, zorder=3)
    first = demos.positions[0]
    ax.plot(*first[0, [i, j]], "o", color="red", ms=7, label="start", zorder=4)
    ax.plot(*first[-1, [i, j]], "o", color="black", ms=7, label="goal", zorder=4)
    names = scenario.state_names
    ax.set_xlabel(f"{names[i]} [m]")
    ax.set_ylabel(f"{names[j]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"{scenario.name}: generalized trajectories (dashed = failed)")
    fig.tight_layout()
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)
