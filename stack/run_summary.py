"""A one-page PNG of a run: top and side view of the world with the obstacles (and lanes), each
robot's planned and flown path, and the phase bar under them.

The data comes from the bus while the run goes (:class:`RunCollector`, which ``pdmp up``'s
launcher subscribes) or from an MCAP recording afterwards (:func:`collect_recording`); the
figure is drawn with matplotlib's Agg backend (no display needed).

Command line (from a recording of ``pdmp up --record``)::

    python -m stack.run_summary run.mcap run.png [--stack NAME]
"""

from __future__ import annotations

import argparse
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

__all__ = [
    "RunData",
    "RunCollector",
    "collect_recording",
    "planned_path",
    "summary_figure",
    "write_summary_png",
    "lanes_for_stack",
]

FLOWN_PERIOD_S: Final = 0.05
"""Sim-time spacing of the flown-path samples kept [s]."""
_PHASE_COLORS: Final = ["#8ecae6", "#ffb703", "#90be6d", "#f28482", "#cdb4db", "#b5e48c"]


@dataclass
class RunData:
    """What the summary shows, in the world frame W [m] and sim time [s].

    Attributes
    ----------
    stack : str
        Stack name (the title).
    obstacles : dict of str to dict
        Every obstacle spec seen during the run, by name (appearing ones included).
    flown : dict of str to ndarray, shape (T, 4)
        Per robot: ``[t, x, y, z]`` samples of its measured base position.
    plans : dict of str to list of (float, ndarray (T, 3))
        Per robot: each plan's stamp and its path.
    phases : list of (float, int, str)
        Phase switches: stamp, index, name.
    lanes : list of viz.Lane
        Lanes of a tracks mission (drawn in the top view).
    end_s : float
        Last sim time seen.
    """

    stack: str = ""
    obstacles: dict[str, dict[str, Any]] = field(default_factory=dict)
    flown: dict[str, np.ndarray] = field(default_factory=dict)
    plans: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)
    phases: list[tuple[float, int, str]] = field(default_factory=list)
    lanes: list[Any] = field(default_factory=list)
    end_s: float = 0.0


class RunCollector:
    """Collect :class:`RunData` from decoded bus messages (thread-safe).

    Parameters
    ----------
    stack : str
        Stack name, for the title.
    period_s : float
        Keep one measured state per robot every ``period_s`` of sim time.
    """

    def __init__(self, stack: str = "", period_s: float = FLOWN_PERIOD_S) -> None:
        self._lock = threading.Lock()
        self._data = RunData(stack=stack)
        self._flown: dict[str, list[list[float]]] = {}
        self._period_s = float(period_s)

    def subscribe(self, bus: Any, namespace: str) -> None:
        """Subscribe to the states, plans, obstacles and phases of a namespace."""
        from bus import keys, schema

        bus.subscribe(keys.wildcard("robot", "state", namespace), self.on_message,
                      schema.RobotState)
        bus.subscribe(keys.wildcard("robot", "trajectory", namespace), self.on_message,
                      schema.Trajectory)
        bus.subscribe(keys.obstacles(namespace), self.on_message, schema.Obstacles)
        bus.subscribe(keys.wildcard("planner", "phase", namespace), self.on_message,
                      schema.Phase)

    def on_message(self, message: Any) -> None:
        """Take one decoded ``bus.schema`` message (others are ignored)."""
        from bus import schema
        from bus.mcap_schemas import trajectory_points

        with self._lock:
            data = self._data
            stamp = float(message.stamp_s)
            data.end_s = max(data.end_s, stamp)
            if isinstance(message, schema.RobotState):
                samples = self._flown.setdefault(message.robot_id, [])
                if not samples or stamp >= samples[-1][0] + self._period_s - 1e-9:
                    samples.append([stamp, *map(float, message.position_m)])
            elif isinstance(message, schema.Trajectory):
                data.plans.setdefault(message.robot_id, []).append(
                    (stamp, trajectory_points(message)))
            elif isinstance(message, schema.Obstacles):
                for index, spec in enumerate(message.obstacles):
                    data.obstacles.setdefault(str(spec.get("name") or f"obstacle_{index}"),
                                              dict(spec))
            elif isinstance(message, schema.Phase):
                if not data.phases or data.phases[-1][1:] != (message.index, message.phase):
                    data.phases.append((stamp, message.index, message.phase))

    def data(self) -> RunData:
        """A snapshot of what was collected."""
        with self._lock:
            data = self._data
            return RunData(data.stack, dict(data.obstacles),
                           {robot: np.array(samples) for robot, samples in self._flown.items()},
                           {robot: list(plans) for robot, plans in data.plans.items()},
                           list(data.phases), list(data.lanes), data.end_s)


def collect_recording(path: str | Path, stack: str = "") -> RunData:
    """:class:`RunData` of an MCAP recording (``pdmp up --record``)."""
    from bus import schema
    from bus.recording import read_recording
    from bus.reports import MissionReport

    collector = RunCollector(stack)
    for _, key, payload in read_recording(path):
        try:
            message = schema.decode(payload)
        except schema.MessageError:
            continue  # garbage recorded on a key draws nothing
        if isinstance(message, schema.MissionStatus) and not stack:
            try:  # the planner's mission report names it (the sim's physics report: "")
                stack = MissionReport.from_dict(message.summary, f"summary on {key}").stack
            except schema.MessageError:
                pass  # a malformed summary names no stack
        collector.on_message(message)
    data = collector.data()
    data.stack = stack
    return data


def planned_path(plans: Sequence[tuple[float, np.ndarray]]) -> np.ndarray:
    """The path the robot was told to follow, shape (T, 3): every plan up to the next one.

    Each plan starts at its stamp; a later plan supersedes the rest of the earlier one, so the
    earlier one is cut where the robot was when the later one was made (its sample nearest to
    the later plan's first point).
    """
    pieces = []
    for index, (_, points) in enumerate(plans):
        if index + 1 < len(plans):
            start = plans[index + 1][1][0]
            cut = int(np.argmin(np.linalg.norm(points - start, axis=1)))
            points = points[: cut + 1]
        pieces.append(points)
    return np.vstack(pieces) if pieces else np.zeros((0, 3))


def _robot_colors(robots: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    from viz import PLAN_COLORS

    return {robot: tuple(c / 255.0 for c in PLAN_COLORS[index % len(PLAN_COLORS)])
            for index, robot in enumerate(robots)}


def _draw_obstacles(top: Any, side: Any, obstacles: Mapping[str, Mapping[str, Any]]) -> None:
    from matplotlib.patches import Circle, Rectangle

    from bus.frames import matrix_from_quaternion_xyzw
    from bus.mcap_schemas import obstacle_primitives

    style = {"facecolor": "#9a9aa5", "edgecolor": "#4a4a55", "alpha": 0.7, "zorder": 1}
    for solid in obstacle_primitives(list(obstacles.values())):
        center, size = solid.center_m, solid.size_m
        axis = matrix_from_quaternion_xyzw(solid.quaternion_xyzw)[:, 2]
        if solid.kind == "box":
            top.add_patch(Rectangle(center[:2] - size[:2] / 2, size[0], size[1], **style))
            side.add_patch(Rectangle(center[[0, 2]] - size[[0, 2]] / 2, size[0], size[2],
                                     **style))
        elif abs(axis[2]) > 0.99:  # a vertical cylinder
            radius = size[0] / 2
            top.add_patch(Circle(center[:2], radius, **style))
            side.add_patch(Rectangle((center[0] - radius, center[2] - size[2] / 2), 2 * radius,
                                     size[2], **style))
        else:  # a horizontal bar (the hanger's): its axis as a thick line
            ends = np.vstack([center - axis * size[2] / 2, center + axis * size[2] / 2])
            for view, (a, b) in ((top, (0, 1)), (side, (0, 2))):
                view.plot(ends[:, a], ends[:, b], color=style["edgecolor"], linewidth=4,
                          solid_capstyle="round", zorder=1)
        top.annotate(solid.name if solid.part in ("body", "bar") else "", center[:2],
                     fontsize=7, ha="center", va="center", zorder=4)


def summary_figure(data: RunData) -> tuple[Any, dict[str, Any]]:
    """The summary figure of a run (not yet saved).

    Parameters
    ----------
    data : RunData

    Returns
    -------
    figure : matplotlib.figure.Figure
        Axes 0 the top view (x, y), 1 the side view (x, z), 2 the phase bar over sim time; each
        path line has the ``gid`` ``planned:<robot>`` or ``flown:<robot>``.
    info : dict
        ``robots`` (the robots drawn), ``flown_paths`` and ``planned_paths`` (path lines per
        view), ``obstacles`` (names), ``phases`` (names in order).
    """
    from matplotlib.figure import Figure  # a bare Figure draws with Agg, never a window
    from matplotlib.patches import Rectangle

    robots = sorted(set(data.flown) | set(data.plans))
    colors = _robot_colors(robots)
    figure = Figure(figsize=(12, 6.5), layout="constrained")
    grid = figure.add_gridspec(2, 2, height_ratios=[5, 1])
    top, side = figure.add_subplot(grid[0, 0]), figure.add_subplot(grid[0, 1])
    bar = figure.add_subplot(grid[1, :])
    for lane in data.lanes:
        for line, width in ((lane.left_m, 1.0), (lane.right_m, 1.0), (lane.centre_m, 0.5)):
            top.plot(line[:, 0], line[:, 1], color="#999999", linewidth=width, zorder=0)
    _draw_obstacles(top, side, data.obstacles)
    counts = {"flown": 0, "planned": 0}
    for robot in robots:
        planned = planned_path(data.plans.get(robot, []))
        if len(planned):
            top.plot(planned[:, 0], planned[:, 1], "--", color=colors[robot], linewidth=1.2,
                     label=f"{robot} planned", gid=f"planned:{robot}", zorder=2)
            side.plot(planned[:, 0], planned[:, 2], "--", color=colors[robot], linewidth=1.2,
                      gid=f"planned:{robot}", zorder=2)
            counts["planned"] += 1
        flown = data.flown.get(robot)
        if flown is not None and len(flown):
            dark = tuple(0.6 * c for c in colors[robot])
            top.plot(flown[:, 1], flown[:, 2], "-", color=dark, linewidth=1.8,
                     label=f"{robot} flown", gid=f"flown:{robot}", zorder=3)
            side.plot(flown[:, 1], flown[:, 3], "-", color=dark, linewidth=1.8,
                      gid=f"flown:{robot}", zorder=3)
            top.plot(*flown[0, 1:3], "o", color=dark, markersize=4, zorder=3)
            counts["flown"] += 1
    top.set(title="top view", xlabel="x [m] (world)", ylabel="y [m]")
    top.set_aspect("equal", adjustable="datalim")
    side.set(title="side view", xlabel="x [m] (world)", ylabel="z [m]")
    for view in (top, side):
        view.autoscale_view()
        view.grid(True, linewidth=0.3)
    # A ground robot's side view is flat: keep at least a metre of height in sight.
    low, high = side.get_ylim()
    side.set_ylim(min(low, -0.1), max(high, 1.0))
    if robots:
        top.legend(fontsize=7, loc="best")
    end = max(data.end_s, data.phases[-1][0] if data.phases else 0.0, 1e-3)
    for number, (stamp, index, phase) in enumerate(data.phases):
        stop = data.phases[number + 1][0] if number + 1 < len(data.phases) else end
        bar.add_patch(Rectangle((stamp, 0.0), max(stop - stamp, 0.0), 1.0,
                                facecolor=_PHASE_COLORS[index % len(_PHASE_COLORS)],
                                edgecolor="white"))
        bar.text(0.5 * (stamp + stop), 0.5, f"{index}: {phase}", ha="center", va="center",
                 fontsize=8)
    for robot in robots:
        for stamp, _ in data.plans.get(robot, [])[1:]:  # re-plans
            bar.axvline(stamp, color="#d0309a", linewidth=1.0)
    bar.set(xlim=(0.0, end), ylim=(0.0, 1.0), yticks=[], xlabel="sim time [s]",
            title="phases (magenta: re-plans)")
    figure.suptitle(f"pdmp up {data.stack}".strip())
    return figure, {"robots": robots, "flown_paths": counts["flown"],
                    "planned_paths": counts["planned"], "obstacles": sorted(data.obstacles),
                    "phases": [phase for _, _, phase in data.phases]}


def write_summary_png(data: RunData, path: str | Path, dpi: int = 110) -> dict[str, Any]:
    """Draw the summary figure of a run (:func:`summary_figure`) and save it as a PNG.

    Parameters
    ----------
    data : RunData
    path : str or Path
        PNG to write (its folder is created).
    dpi : int
        Resolution of the file.

    Returns
    -------
    dict
        :func:`summary_figure`'s info plus ``path`` and ``size_bytes``.
    """
    from planner.plotting import save_figure

    figure, info = summary_figure(data)
    path = save_figure(figure, Path(path), dpi=dpi)
    return {**info, "path": str(path), "size_bytes": path.stat().st_size}


def lanes_for_stack(stack: Any) -> list[Any]:
    """The lanes of a stack's mission (tracks), or none; never fails the summary."""
    from planner.missions import load_mission
    from viz import lanes_of

    try:
        return lanes_of(load_mission(stack.mission, stack.mission_settings))[0]
    except Exception:  # the summary must not fail a run for a drawing detail
        return []


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: the summary PNG of a recording."""
    parser = argparse.ArgumentParser(prog="python -m stack.run_summary", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recording", type=Path)
    parser.add_argument("output", type=Path)
    parser.add_argument("--stack", default=None, help="stack (for its lanes); default: the one "
                                                      "named in the recording")
    arguments = parser.parse_args(argv)
    data = collect_recording(arguments.recording)
    name = arguments.stack or data.stack
    if name:
        from bus.stackfile import load_stack

        try:
            data.lanes = lanes_for_stack(load_stack(name))
        except ValueError:
            pass
    info = write_summary_png(data, arguments.output)
    print(f"wrote {info['path']} ({info['size_bytes']} bytes, robots {info['robots']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
