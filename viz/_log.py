"""Rerun logging of the stack: every process logs into one recording of the world as simulated.

Every process opens its own :class:`rerun.RecordingStream` with the same application id and
recording id, both passed through the environment by the launcher, so the viewer (or the merged
file) shows one recording. Two timelines: ``sim_time`` (seconds of simulation time, a duration)
and ``wall_time`` (when it was logged, a timestamp). World frame W: ENU, metres, z up.

=========  ==========================================  ==========================================
process    entity                                      what
=========  ==========================================  ==========================================
sim        ``world/obstacles/<name>``                  Boxes3D / Cylinders3D (the hanger: its bar
                                                       and posts), logged when the set changes
                                                       and cleared when an obstacle goes
sim        ``world/robots/<id>/body``                  Transform3D: the URDF base frame in W
sim        ``world/robots/<id>/body/<link>``           Transform3D of each URDF link in the base
           ``.../<link>/{boxes,cylinders,spheres}``    frame (logged when it moves), with its
                                                       visual shapes (static, from PyBullet)
sim        ``world/payloads/<name>/body/<link>``       the bar or cloth, the same way
sim        ``world/robots/<id>/path``                  LineStrips3D: the path flown so far
sim        ``sim/clearance_m/<body>``                  Scalars: distance of a robot or the bar to
                                                       the nearest obstacle [m]
sim        ``sim/log``                                 TextLog: obstacles appearing, collisions
planner    ``world/plans/<id>``                        LineStrips3D: the current plan of a robot
planner    ``world/replans/<id>``                      Points3D: where each re-plan started
planner    ``world/lanes/<i>_<course>``                LineStrips3D (static): the tracks' lane
                                                       edges and centre line
planner    ``planner/phases``                          TextLog, one line per phase switch
planner    ``planner/phase_index``                     Scalars: the phase timeline
planner    ``planner/replans``                         TextLog (WARN): plan id and reason
planner    ``planner/lane_clearance_m/<id>``           Scalars: lane allowance minus distance
                                                       to the course centre line [m]
planner    ``planner/mission``                         TextLog: mission state changes
agent      ``agents/<id>/tracking_error_m``            Scalars
agent      ``agents/<id>/log``                         TextLog: plans received, status changes
=========  ==========================================  ==========================================

The sim also sends the blueprint (:func:`blueprint`): a 3-D view of ``world`` beside the phase
and event log and the plots of phase index, tracking error and clearance.

Sinks (environment, set by the launcher; :meth:`VizConfig.to_environ`):

- ``PDMP_RERUN_MODE=connect`` with ``PDMP_RERUN_URL``: stream to a viewer (``--rerun spawn``
  starts one first, ``--rerun connect URL`` uses a running one);
- ``PDMP_RERUN_MODE=save`` with ``PDMP_RERUN_SAVE_DIR``: each process writes
  ``<dir>/<process>.rrd``; the launcher merges the parts into one ``.rrd`` with
  ``rerun rrd merge`` (:func:`merge_parts`);
- unset or ``off``: nothing is logged (every method is a no-op).

Viewer-side rendering is not tested here (headless); tests read the merged file back with
``rerun.chunk.RrdReader``.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import subprocess
import sys
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

__all__ = [
    "APPLICATION_ID",
    "VIZ_MODES",
    "TIMELINE",
    "WALL_TIMELINE",
    "VizConfig",
    "Viz",
    "LinkShapes",
    "Lane",
    "blueprint",
    "lanes_of",
    "merge_parts",
    "rerun_command",
]

logger = logging.getLogger(__name__)

APPLICATION_ID: Final = "pdmp-stack"
TIMELINE: Final = "sim_time"
WALL_TIMELINE: Final = "wall_time"
VIZ_MODES: Final = ("off", "connect", "save")

ENV_MODE: Final = "PDMP_RERUN_MODE"
ENV_URL: Final = "PDMP_RERUN_URL"
ENV_SAVE_DIR: Final = "PDMP_RERUN_SAVE_DIR"
ENV_APPLICATION_ID: Final = "PDMP_RERUN_APPLICATION_ID"
ENV_RECORDING_ID: Final = "PDMP_RERUN_RECORDING_ID"

PLAN_COLORS: Final = [(230, 90, 60), (60, 120, 230), (60, 180, 90), (200, 160, 40)]
"""Colour of robot i's plan (and, darker, of its flown path), by the robot's index."""
_OBSTACLE_COLOR: Final = (140, 140, 155, 200)
_LANE_COLOR: Final = (90, 90, 90)
_LANE_CENTRE_COLOR: Final = (170, 170, 170)
_REPLAN_COLOR: Final = (240, 40, 200)


@dataclass(frozen=True)
class VizConfig:
    """Where a process sends its Rerun data.

    Attributes
    ----------
    mode : str
        ``"off"``, ``"connect"`` or ``"save"``.
    url : str
        gRPC url of the viewer (``connect``), e.g. ``rerun+http://127.0.0.1:9876/proxy``.
    save_dir : str
        Folder of the per-process ``.rrd`` parts (``save``).
    application_id, recording_id : str
        Shared by every process of one run.
    """

    mode: str = "off"
    url: str = ""
    save_dir: str = ""
    application_id: str = APPLICATION_ID
    recording_id: str = ""

    def __post_init__(self) -> None:
        if self.mode not in VIZ_MODES:
            raise ValueError(f"rerun mode: must be one of {list(VIZ_MODES)}, got {self.mode!r}")
        if self.mode == "connect" and not self.url:
            raise ValueError("rerun mode 'connect' needs a url")
        if self.mode == "save" and not self.save_dir:
            raise ValueError("rerun mode 'save' needs a save_dir")
        if self.mode != "off" and not self.recording_id:
            raise ValueError(f"rerun mode {self.mode!r} needs a recording_id")

    @classmethod
    def new_run(cls, mode: str, url: str = "", save_dir: str | Path = "") -> VizConfig:
        """A configuration with a fresh recording id for one run."""
        return cls(mode, url, str(save_dir), APPLICATION_ID, str(uuid.uuid4()))

    @classmethod
    def from_environ(cls, environ: Mapping[str, str] | None = None) -> VizConfig:
        """Read the ``PDMP_RERUN_*`` variables (see the module docstring)."""
        env = os.environ if environ is None else environ
        mode = env.get(ENV_MODE, "off").strip() or "off"
        return cls(mode, env.get(ENV_URL, ""), env.get(ENV_SAVE_DIR, ""),
                   env.get(ENV_APPLICATION_ID, APPLICATION_ID) or APPLICATION_ID,
                   env.get(ENV_RECORDING_ID, ""))

    def to_environ(self) -> dict[str, str]:
        """The environment variables that give a child process this configuration."""
        if self.mode == "off":
            return {ENV_MODE: "off"}
        return {ENV_MODE: self.mode, ENV_URL: self.url, ENV_SAVE_DIR: self.save_dir,
                ENV_APPLICATION_ID: self.application_id, ENV_RECORDING_ID: self.recording_id}


# ---------------------------------------------------------------- geometry helpers


@dataclass(frozen=True)
class LinkShapes:
    """The visual shapes of one link, in the link's URDF frame.

    Attributes
    ----------
    link_index : int
        PyBullet link index (-1: the base).
    name : str
        URDF link name.
    boxes : list of (center (3,), half_size (3,), quaternion_xyzw (4,), rgba (4,) uint8)
    cylinders : list of (center (3,), length, radius, quaternion_xyzw (4,), rgba)
        Axis along the cylinder's own z, as in URDF and Rerun.
    spheres : list of (center (3,), radius, rgba)
    """

    link_index: int
    name: str
    boxes: list[tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]] = field(
        default_factory=list)
    cylinders: list[tuple[np.ndarray, float, float, np.ndarray, tuple[int, ...]]] = field(
        default_factory=list)
    spheres: list[tuple[np.ndarray, float, tuple[int, ...]]] = field(default_factory=list)


@dataclass(frozen=True)
class Lane:
    """One course of a tracks mission, in W.

    Attributes
    ----------
    name : str
        ``<index>_<course>``, e.g. ``0_U``.
    centre_m, left_m, right_m : ndarray, shape (P, 2)
        Centre line and lane edges (the centre offset by the lane half-width) [m].
    """

    name: str
    centre_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray


def lanes_of(adapter: Any, spacing_m: float = 0.05) -> tuple[list[Lane], Any]:
    """The lanes of a mission adapter that has any (the tracks mission), else none.

    Parameters
    ----------
    adapter : planner.missions.base.MissionAdapter
        Duck-typed: lanes exist when it has a ``scenario`` with ``reference(environment)`` and
        a ``config.track.lane_half_width_m`` (:mod:`planner.scenarios.tracks`).
    spacing_m : float
        Sample spacing of the lines [m].

    Returns
    -------
    lanes : list of Lane
    reference : planner.scenarios.tracks.ReferenceCourse or None
        The exact course, for lane clearances.
    """
    scenario = getattr(adapter, "scenario", None)
    environment = getattr(adapter, "environment", None)
    if scenario is None or environment is None or not hasattr(scenario, "reference"):
        return [], None
    reference = scenario.reference(environment)
    half_width = float(scenario.config.track.lane_half_width_m)
    courses = [course.course for course in environment.courses]
    lanes = []
    for index, (path, course) in enumerate(zip(reference.paths, courses, strict=True)):
        count = max(int(math.ceil(path.length / spacing_m)) + 1, 2)
        poses = path.poses(np.linspace(0.0, path.length, count))
        normal = np.column_stack([-np.sin(poses[:, 2]), np.cos(poses[:, 2])])
        lanes.append(Lane(f"{index}_{course}", poses[:, :2], poses[:, :2] + half_width * normal,
                          poses[:, :2] - half_width * normal))
    return lanes, reference


def blueprint(robot_ids: Sequence[str]) -> Any:
    """The layout the recording opens with: the 3-D world (left); the phase and event log, and
    the plots of phase index, tracking error and clearance (right)."""
    import rerun.blueprint as rrb

    robots = list(robot_ids)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="World", origin="/world"),
            rrb.Vertical(
                rrb.TextLogView(name="Phases and events", origin="/",
                                contents=["/planner/**", "/sim/log", "/agents/**"]),
                rrb.TimeSeriesView(name="Phase index", origin="/planner/phase_index"),
                rrb.TimeSeriesView(name="Tracking error [m]", origin="/agents",
                                   contents=[f"/agents/{robot}/tracking_error_m"
                                             for robot in robots]),
                rrb.TimeSeriesView(name="Clearance [m]", origin="/",
                                   contents=["/sim/clearance_m/**",
                                             "/planner/lane_clearance_m/**"]),
                row_shares=[3, 1, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


# ---------------------------------------------------------------- the logger


class Viz:
    """One process's Rerun recording stream, with the stack's logging helpers.

    Parameters
    ----------
    config : VizConfig
    process_name : str
        Name of the process (its part file is ``<save_dir>/<process_name>.rrd``).
    """

    def __init__(self, config: VizConfig, process_name: str) -> None:
        self.config = config
        self.process_name = process_name
        self._stream: Any = None
        self._paths: dict[str, list[np.ndarray]] = {}
        self._obstacles: dict[str, list[Any]] = {}
        self._robot_order: list[str] = []
        self._replans: dict[str, list[np.ndarray]] = {}
        self._reference: Any = None
        self._next_clearance_s: dict[str, float] = {}
        if config.mode == "off":
            return
        import rerun as rr

        self._rr = rr
        stream = rr.RecordingStream(config.application_id, recording_id=config.recording_id)
        if config.mode == "save":
            folder = Path(config.save_dir)
            folder.mkdir(parents=True, exist_ok=True)
            stream.save(str(folder / f"{process_name}.rrd"))
        else:
            stream.connect_grpc(config.url)
        # Warm up now: the first log call imports and builds Rerun's Arrow machinery (about a
        # second), which must not stall a process in the middle of a lockstep run.
        stream.log(f"processes/{process_name}", rr.TextLog(f"{process_name} started"),
                   static=True)
        rr.Scalars(0.0), rr.LineStrips3D([np.zeros((2, 3))]), rr.Transform3D(
            translation=[0.0, 0.0, 0.0])
        self._stream = stream

    @classmethod
    def disabled(cls) -> Viz:
        """A Viz that logs nothing."""
        return cls(VizConfig(), "off")

    @classmethod
    def from_environ(cls, process_name: str, environ: Mapping[str, str] | None = None) -> Viz:
        """The Viz the launcher configured for this process (disabled when unset)."""
        return cls(VizConfig.from_environ(environ), process_name)

    @property
    def enabled(self) -> bool:
        """Whether anything is logged."""
        return self._stream is not None

    # ------------------------------------------------------------ primitives
    def set_time(self, sim_time_s: float) -> None:
        """Set the ``sim_time`` timeline [s] (and ``wall_time`` to now) for what follows (this
        thread)."""
        if self._stream is not None:
            self._stream.set_time(TIMELINE, duration=float(sim_time_s))
            self._stream.set_time(WALL_TIMELINE, timestamp=time.time())

    def text(self, text: str, entity: str = "log", level: str = "INFO") -> None:
        """A line of the text log at ``entity``."""
        if self._stream is not None:
            self._stream.log(entity, self._rr.TextLog(text, level=level))

    def scalar(self, entity: str, value: float) -> None:
        """One point of a time series."""
        if self._stream is not None:
            self._stream.log(entity, self._rr.Scalars(float(value)))

    def pose(self, entity: str, position_m: Sequence[float],
             quaternion_xyzw: Sequence[float]) -> None:
        """A rigid-body pose (world frame) as a Transform3D."""
        if self._stream is not None:
            self._stream.log(entity, self._rr.Transform3D(
                translation=np.asarray(position_m, dtype=float),
                quaternion=self._rr.Quaternion(xyzw=np.asarray(quaternion_xyzw, dtype=float))))

    def line(self, entity: str, points_m: np.ndarray, color: Sequence[int] | None = None,
             static: bool = False, radius_m: float | None = None) -> None:
        """A polyline (T, 3) in the world frame."""
        if self._stream is not None:
            self._stream.log(entity, self._rr.LineStrips3D(
                [np.asarray(points_m, dtype=float)], colors=None if color is None else [color],
                radii=None if radius_m is None else [radius_m]), static=static)

    def _color(self, robot_id: str, shade: float = 1.0) -> tuple[int, int, int]:
        if robot_id not in self._robot_order:
            self._robot_order.append(robot_id)
        base = PLAN_COLORS[self._robot_order.index(robot_id) % len(PLAN_COLORS)]
        return tuple(int(channel * shade) for channel in base)  # type: ignore[return-value]

    # ------------------------------------------------------------ sim
    def obstacles(self, specs: Sequence[Mapping[str, Any]]) -> None:
        """Obstacle specs (the ``bus.schema.Obstacles`` format) as 3-D shapes, one entity per
        obstacle: only what changed is logged, obstacles that went are cleared."""
        if self._stream is None:
            return
        from bus.mcap_schemas import obstacle_primitives

        rr = self._rr
        solids: dict[str, list[Any]] = {}
        for solid in obstacle_primitives(specs):
            solids.setdefault(solid.name, []).append(solid)
        for name in set(self._obstacles) - set(solids):
            self._stream.log(f"world/obstacles/{name}", rr.Clear(recursive=False))  # no children
        for name, parts in solids.items():
            signature = [(s.kind, s.center_m.tolist(), s.size_m.tolist(),
                          s.quaternion_xyzw.tolist()) for s in parts]
            if self._obstacles.get(name) == signature:
                continue
            self._obstacles[name] = signature
            boxes = [s for s in parts if s.kind == "box"]
            cylinders = [s for s in parts if s.kind == "cylinder"]
            entity = f"world/obstacles/{name}"
            if boxes:
                self._stream.log(entity, rr.Boxes3D(
                    centers=[s.center_m for s in boxes], half_sizes=[0.5 * s.size_m for s in boxes],
                    quaternions=[rr.Quaternion(xyzw=s.quaternion_xyzw) for s in boxes],
                    colors=[_OBSTACLE_COLOR] * len(boxes), fill_mode="solid",
                    labels=[name] * len(boxes)))
            if cylinders:
                self._stream.log(entity, rr.Cylinders3D(
                    centers=[s.center_m for s in cylinders],
                    lengths=[s.size_m[2] for s in cylinders],
                    radii=[0.5 * s.size_m[0] for s in cylinders],
                    quaternions=[rr.Quaternion(xyzw=s.quaternion_xyzw) for s in cylinders],
                    colors=[_OBSTACLE_COLOR] * len(cylinders), fill_mode="solid",
                    labels=[name] * len(cylinders)))

    def send_blueprint(self, robot_ids: Sequence[str]) -> None:
        """Make :func:`blueprint` the recording's default layout."""
        if self._stream is None:
            return
        self._stream.send_blueprint(blueprint(list(robot_ids)), make_active=True,
                                    make_default=True)

    def body_shapes(self, entity: str, links: Sequence[LinkShapes]) -> None:
        """Log a body's visual shapes once (static), each under ``<entity>/<link>``."""
        if self._stream is None:
            return
        rr = self._rr
        for link in links:
            path = f"{entity}/{link.name}"
            if link.boxes:
                self._stream.log(f"{path}/boxes", rr.Boxes3D(
                    centers=[b[0] for b in link.boxes], half_sizes=[b[1] for b in link.boxes],
                    quaternions=[rr.Quaternion(xyzw=b[2]) for b in link.boxes],
                    colors=[b[3] for b in link.boxes], fill_mode="solid"), static=True)
            if link.cylinders:
                self._stream.log(f"{path}/cylinders", rr.Cylinders3D(
                    centers=[c[0] for c in link.cylinders], lengths=[c[1] for c in link.cylinders],
                    radii=[c[2] for c in link.cylinders],
                    quaternions=[rr.Quaternion(xyzw=c[3]) for c in link.cylinders],
                    colors=[c[4] for c in link.cylinders], fill_mode="solid"), static=True)
            if link.spheres:
                self._stream.log(f"{path}/spheres", rr.Ellipsoids3D(
                    centers=[s[0] for s in link.spheres],
                    half_sizes=[[s[1]] * 3 for s in link.spheres],
                    colors=[s[2] for s in link.spheres], fill_mode="solid"), static=True)

    def actual_point(self, robot_id: str, position_m: np.ndarray, every: int = 10) -> None:
        """Append to a robot's flown path; the line is re-logged every ``every`` points (and
        whole at :meth:`close`)."""
        if self._stream is None:
            return
        points = self._paths.setdefault(robot_id, [])
        points.append(np.asarray(position_m, dtype=float).copy())
        if len(points) % every == 1 or every == 1:
            self._log_path(robot_id)

    def _log_path(self, robot_id: str) -> None:
        points = self._paths[robot_id]
        if len(points) >= 2:
            self.line(f"world/robots/{robot_id}/path", np.vstack(points),
                      self._color(robot_id, 0.6), radius_m=0.01)

    # ------------------------------------------------------------ planner
    def mission_scene(self, adapter: Any) -> None:
        """What the planner knows of the world that the simulator does not show: the lanes of
        a tracks mission (static), kept for :meth:`robot_state`'s lane clearances."""
        if self._stream is None:
            return
        lanes, self._reference = lanes_of(adapter)
        for lane in lanes:
            edges = [np.column_stack([line, np.full(len(line), 0.005)])
                     for line in (lane.left_m, lane.right_m)]
            centre = np.column_stack([lane.centre_m, np.full(len(lane.centre_m), 0.005)])
            self._stream.log(f"world/lanes/{lane.name}", self._rr.LineStrips3D(
                [*edges, centre], colors=[_LANE_COLOR, _LANE_COLOR, _LANE_CENTRE_COLOR],
                radii=[0.012, 0.012, 0.004], labels=[lane.name, "", ""]), static=True)

    def robot_state(self, robot_id: str, stamp_s: float, position_m: np.ndarray,
                    period_s: float = 0.05) -> None:
        """A measured robot position seen by the planner: its lane clearance (allowance minus
        distance to the course) every ``period_s`` of sim time, when the mission has lanes."""
        if self._stream is None or self._reference is None:
            return
        if stamp_s < self._next_clearance_s.get(robot_id, -math.inf):
            return
        self._next_clearance_s[robot_id] = stamp_s + period_s
        distance, _ = self._reference.deviations(np.asarray(position_m, dtype=float)[None, :2])
        self.set_time(stamp_s)
        self.scalar(f"planner/lane_clearance_m/{robot_id}",
                    self._reference.allowance_m - float(distance[0]))

    def plan(self, trajectory: Any, reason: str = "") -> None:
        """A robot's new plan (``bus.schema.Trajectory``): its path, and for every plan after
        the first a re-plan mark where it starts and a WARN line with ``reason``."""
        if self._stream is None:
            return
        from bus.mcap_schemas import trajectory_points

        robot_id = trajectory.robot_id
        points = trajectory_points(trajectory)
        self.line(f"world/plans/{robot_id}", points, self._color(robot_id), radius_m=0.006)
        if trajectory.plan_id > 0:
            marks = self._replans.setdefault(robot_id, [])
            marks.append(points[0])
            self._stream.log(f"world/replans/{robot_id}", self._rr.Points3D(
                np.vstack(marks), colors=[_REPLAN_COLOR], radii=[0.04]))
            self.text(f"re-plan {trajectory.plan_id} for {robot_id} ({trajectory.phase}): "
                      f"{reason}", entity="planner/replans", level="WARN")

    def phase(self, index: int, phase: str, sequence: Sequence[str]) -> None:
        """A phase switch: a line of the phase log and a point of the phase timeline."""
        if self._stream is None:
            return
        self.text(f"phase {index}: {phase}  (sequence {' > '.join(sequence)})",
                  entity="planner/phases")
        self.scalar("planner/phase_index", float(index))

    def close(self) -> None:
        """Log the whole flown paths, flush and disconnect (idempotent)."""
        if self._stream is not None:
            try:
                for robot_id in self._paths:
                    self._log_path(robot_id)
                self._stream.flush(timeout_sec=5.0)
                self._stream.disconnect()
            except Exception:  # a viewer that went away must not fail the process's exit
                logger.warning("rerun: could not flush the recording stream", exc_info=True)
            self._stream = None


def rerun_command() -> list[str]:
    """The command line of the ``rerun`` CLI installed with rerun-sdk."""
    executable = Path(sys.executable).with_name("rerun")
    if executable.exists():
        return [str(executable)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun_cli"]


def merge_parts(parts_dir: str | Path, output: str | Path) -> Path:
    """Merge every ``*.rrd`` of ``parts_dir`` into one file (``rerun rrd merge``).

    Parts cut short by a killed process are merged as far as they are readable.

    Raises
    ------
    RuntimeError
        If there is no part or the merge fails.
    """
    parts = sorted(Path(parts_dir).glob("*.rrd"))
    if not parts:
        raise RuntimeError(f"no Rerun parts in {parts_dir}")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(
        [*rerun_command(), "rrd", "merge", "--continue-on-error", *map(str, parts),
         "-o", str(output)],
        capture_output=True, text=True, timeout=120, check=False,
    )
    if result.returncode != 0 or not output.exists():
        raise RuntimeError(f"rerun rrd merge failed ({result.returncode}): "
                           f"{result.stderr.strip()[-500:]}")
    return output
