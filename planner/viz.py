"""Rerun logging of the stack: every process logs into one recording.

Every process opens its own :class:`rerun.RecordingStream` with the same application id and
recording id, both passed through the environment by the launcher, so the viewer (or the merged
file) shows one recording. What each process logs, on the ``sim_time`` timeline (seconds of
simulation time):

==========  ==================================================================================
process     entities
==========  ==================================================================================
sim         ``world/robots/<id>`` (Transform3D, the robot pose), ``world/robots/<id>/path``
            (LineStrips3D, actual path so far), ``world/payloads/<name>`` (the bar as a
            Transform3D + line, the cloth as its hinge line), ``world/obstacles`` (Boxes3D,
            Cylinders3D), ``sim/log`` (TextLog: obstacles appearing, contacts)
planner     ``world/plans/<id>`` (LineStrips3D, desired trajectory of each robot),
            ``planner/phases`` (TextLog, one line per phase change), ``planner/phase_index``
            (Scalars: the phase timeline)
agent       ``agents/<id>/tracking_error_m`` (Scalars), ``agents/<id>/log`` (TextLog: status)
==========  ==================================================================================

Sinks (environment, set by the launcher; :meth:`VizConfig.to_environ`):

- ``PDMP_RERUN_MODE=connect`` with ``PDMP_RERUN_URL``: stream to a viewer (``--rerun spawn``
  starts one first, ``--rerun connect URL`` uses a running one);
- ``PDMP_RERUN_MODE=save`` with ``PDMP_RERUN_SAVE_DIR``: each process writes
  ``<dir>/<process>.rrd``; the launcher merges the parts into the requested ``.rrd`` with
  ``rerun rrd merge`` (:func:`merge_parts`);
- unset or ``off``: nothing is logged (every method is a no-op).

Viewer-side rendering is not tested here (headless); tests read the merged file back with
``rerun rrd print``.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

__all__ = [
    "APPLICATION_ID",
    "VIZ_MODES",
    "TIMELINE",
    "VizConfig",
    "Viz",
    "merge_parts",
    "rerun_command",
]

logger = logging.getLogger(__name__)

APPLICATION_ID: Final = "pdmp-stack"
TIMELINE: Final = "sim_time"
VIZ_MODES: Final = ("off", "connect", "save")

ENV_MODE: Final = "PDMP_RERUN_MODE"
ENV_URL: Final = "PDMP_RERUN_URL"
ENV_SAVE_DIR: Final = "PDMP_RERUN_SAVE_DIR"
ENV_APPLICATION_ID: Final = "PDMP_RERUN_APPLICATION_ID"
ENV_RECORDING_ID: Final = "PDMP_RERUN_RECORDING_ID"

_PLAN_COLORS: Final = [(230, 90, 60), (60, 120, 230), (60, 180, 90), (200, 160, 40)]
_OBSTACLE_COLOR: Final = (140, 140, 155)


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
            raise ValueError(f"rerun mode must be one of {list(VIZ_MODES)}, got {self.mode!r}")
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
        """Set the ``sim_time`` timeline [s] for what follows (this thread)."""
        if self._stream is not None:
            self._stream.set_time(TIMELINE, duration=float(sim_time_s))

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
             static: bool = False) -> None:
        """A polyline (T, 3) in the world frame."""
        if self._stream is not None:
            points = np.asarray(points_m, dtype=float)
            self._stream.log(entity, self._rr.LineStrips3D([points], colors=None if color is None
                                                           else [color]), static=static)

    # ------------------------------------------------------------ stack helpers
    def planned_path(self, robot_id: str, index: int, points_m: np.ndarray) -> None:
        """Desired path of one robot (its trajectory's x, y, z; z = 0 for ground robots)."""
        self.line(f"world/plans/{robot_id}", points_m, _PLAN_COLORS[index % len(_PLAN_COLORS)])

    def actual_point(self, robot_id: str, position_m: np.ndarray, every: int = 10) -> None:
        """Append to a robot's actual path; the line is re-logged every ``every`` points."""
        if self._stream is None:
            return
        points = self._paths.setdefault(robot_id, [])
        points.append(np.asarray(position_m, dtype=float).copy())
        if len(points) % every == 1 or every == 1:
            self.line(f"world/robots/{robot_id}/path", np.vstack(points), (40, 40, 40))

    def obstacles(self, specs: Sequence[Mapping[str, Any]]) -> None:
        """Boxes and vertical cylinders of obstacle specs (the ``bus.schema.Obstacles`` format);
        other shapes (the hanger) are drawn as their bar line."""
        if self._stream is None:
            return
        rr = self._rr
        boxes = [spec["box"] for spec in specs if "box" in spec]
        cylinders = [spec["cylinder"] for spec in specs if "cylinder" in spec]
        self._stream.log("world/obstacles/boxes", rr.Boxes3D(
            centers=[box["center"] for box in boxes] or np.zeros((0, 3)),
            half_sizes=[box["half_size"] for box in boxes] or np.zeros((0, 3)),
            colors=[_OBSTACLE_COLOR] * len(boxes) or None,
            fill_mode="solid" if boxes else None))
        self._stream.log("world/obstacles/cylinders", rr.Cylinders3D(
            centers=[[*c["center"], 0.5 * (c["z_min"] + c["z_max"])] for c in cylinders]
            or np.zeros((0, 3)),
            lengths=[c["z_max"] - c["z_min"] for c in cylinders] or np.zeros(0),
            radii=[c["radius"] for c in cylinders] or np.zeros(0),
            colors=[_OBSTACLE_COLOR] * len(cylinders) or None))
        for index, spec in enumerate(s for s in specs if "hanger" in s):
            hanger = spec["hanger"]
            direction = np.array([np.cos(hanger["yaw"]), np.sin(hanger["yaw"]), 0.0])
            centre = np.array([*hanger["center"], hanger["bar_height"]])
            half = 0.5 * hanger["bar_length"] * direction
            self.line(f"world/obstacles/hanger_{index}", np.vstack([centre - half,
                                                                   centre + half]))

    def phase(self, index: int, phase: str, sequence: Sequence[str]) -> None:
        """A phase change: text log and the phase timeline."""
        if self._stream is None:
            return
        self.text(f"phase {index}: {phase}  (sequence {' > '.join(sequence)})",
                  entity="planner/phases")
        self.scalar("planner/phase_index", float(index))

    def close(self) -> None:
        """Flush and disconnect (idempotent)."""
        if self._stream is not None:
            try:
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
