"""Thesis Table 5.2 (text) and Fig. 5.3, 5.4, 5.6 of ``pdmp compare tracks``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from planner.scenarios.base import DemoSet
from planner.scenarios.tracks.environment import Mission


def format_table_5_2(report: dict[str, Any]) -> str:
    """Thesis Table 5.2 with this run's numbers (a text table)."""
    methods = report["methods"]
    columns = [("DMP", methods["dmp"]), ("PDMP-4", methods["pdmp4"]),
               ("PDMP-64", methods["pdmp64"]), ("seg-PDMP-4", methods["seg4"])]

    def row(label: str, cells: list[str]) -> str:
        return f"{label:<34}" + "".join(f"{c:>14}" for c in cells)

    def metres(value: float) -> str:
        return f"{value:.3f} m"

    lines = [
        "Table 5.2 (tracks): " + " / ".join(report["courses"]) + ", "
        f"{report['sweep_missions']} settings",
        row("", [c for c, _ in columns]),
        row("demonstrations", [str(m["demos"]) for _, m in columns]),
        row("offsets: other courses' mean dev.",
            [metres(m["offset_other_courses_deviation_m"]) for _, m in columns]),
        row("via-point error (max)", [metres(m["via_point_error_m"]) for _, m in columns]),
        row("generalization: mean deviation", [metres(m["mean_deviation_m"]) for _, m in columns]),
        row("generalization: max deviation", [metres(m["max_deviation_m"]) for _, m in columns]),
        row("generalization: success",
            [f"{100 * m['sweep_success_rate']:.0f} %" for _, m in columns]),
        row("unseen curvatures: mean dev.",
            [metres(m["heldout_curvatures"]["mean_deviation_m"]) for _, m in columns]),
        row("unseen curvatures: success",
            [f"{100 * m['heldout_curvatures']['success_rate']:.0f} %" for _, m in columns]),
        row("re-combination", [
            (f"able {100 * m['recombination']['success_rate']:.0f} %"
             if m["recombination"]["able"] else "unable") for _, m in columns]),
    ]
    return "\n" + "\n".join(lines)


def plot_comparison(plot_dir: Path, scenario: Any, demos: DemoSet, sweep: list[Mission],
                    offsets: dict[str, Mission], recombined: list[Mission],
                    trajectories: dict[str, dict[str, list[np.ndarray]]]) -> list[str]:
    """Thesis Fig. 5.3 (offsets), 5.4 (the settings sweep along z) and 5.6 (recombination)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plot_dir.mkdir(parents=True, exist_ok=True)
    colors = {"pdmp4": "#e377c2", "pdmp64": "#7b4ea3", "seg4": "#1f3d7a", "dmp": "#999999"}
    names = [n for n in trajectories if not n.startswith("seg")] + [
        n for n in trajectories if n.startswith("seg")]
    labels = {n: n.replace("pdmp", "PDMP-").replace("seg", "seg-PDMP-").replace("dmp", "DMP")
              for n in names}
    paths = []

    def draw(ax: Any, env: Mission) -> None:
        scenario.draw_environment(ax, env, "red")
        start, goal = scenario.start_goal(env)
        ax.plot(*start[:2], "o", color="red", ms=6, zorder=6)
        ax.plot(*goal[:2], "o", color="black", ms=6, zorder=6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)

    fig, axes = plt.subplots(1, len(offsets), figsize=(6 * len(offsets), 5.5), dpi=110)
    for ax, (case, env), k in zip(np.atleast_1d(axes), offsets.items(), range(len(offsets)),
                                  strict=True):
        for q in demos.positions:
            ax.plot(q[:, 0], q[:, 1], color="0.85", lw=1, zorder=1)
        draw(ax, env)
        for name in names:
            q = trajectories[name]["offsets"][k]
            ax.plot(q[:, 0], q[:, 1], color=colors.get(name, "C0"), lw=1.5,
                    label=labels[name], zorder=3)
        ax.set_title(case.replace("_", " "))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    paths.append(plot_dir / "tracks_fig5_3_offsets.png")
    fig.savefig(paths[-1])
    plt.close(fig)

    shown = [n for n in names if n != "dmp"]
    fig = plt.figure(figsize=(6 * len(shown), 6), dpi=110)
    for j, name in enumerate(shown):
        ax = fig.add_subplot(1, len(shown), j + 1, projection="3d")
        for z, (env, q) in enumerate(zip(sweep, trajectories[name]["sweep"], strict=True)):
            reference = scenario.reference(env).points[::20]
            ax.plot(reference[:, 0], reference[:, 1], z, color="0.75", lw=2)
            ax.plot(q[:, 0], q[:, 1], z, color=colors.get(name, "C0"), lw=0.8)
        ax.set_title(f"{labels[name]}: all {len(sweep)} settings (z = setting)", pad=2)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("setting")
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.05, wspace=0.05)
    paths.append(plot_dir / "tracks_fig5_4_sweep.png")
    fig.savefig(paths[-1])
    plt.close(fig)

    seg_name = [n for n in names if n.startswith("seg")][0]
    fig, axes = plt.subplots(1, len(recombined), figsize=(5 * len(recombined), 5), dpi=110)
    for ax, env, q in zip(np.atleast_1d(axes), recombined,
                          trajectories[seg_name]["recombined"], strict=True):
        draw(ax, env)
        ax.plot(q[:, 0], q[:, 1], color=colors["seg4"], lw=1.5)
        ax.set_title("order " + "".join(env.order))
        ax.set_xlabel("x [m]")
    fig.tight_layout()
    paths.append(plot_dir / "tracks_fig5_6_recombined.png")
    fig.savefig(paths[-1])
    plt.close(fig)
    return [str(p) for p in paths]
