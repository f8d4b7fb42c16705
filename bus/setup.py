"""The sim's set-up of a mission: which robots and payloads it builds, where they start.

The planner's mission adapter makes it (``sim_setup()``); the launcher writes it as JSON and
starts the sim with ``--setup FILE``, so the sim needs nothing of the planner.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from bus.validation import finite_numbers

__all__ = ["BUILDERS", "SimSetup"]

BUILDERS = ("aerial_transport", "tracks", "hang_dry")


@dataclass(frozen=True)
class SimSetup:
    """How the simulator builds the mission's robots and payloads.

    Attributes
    ----------
    builder : str
        ``"aerial_transport"``, ``"tracks"`` or ``"hang_dry"`` (``sim.scenarios.build_*``).
    start_pose : tuple of float
        The builder's start pose (aerial: bar ``[x, y, z, yaw]``; tracks: ``[x, y, heading]``).
    arm_joints_rad : tuple of tuple of float
        Initial arm joints per robot (aerial: relative to a level body), may be empty.
    options : dict
        Keyword arguments of the builder when it needs more than a start pose (hang-dry's
        mission world: ``sim.scenarios.build_hang_dry_mission``), JSON-able; empty by default.
    """

    builder: str
    start_pose: tuple[float, ...]
    arm_joints_rad: tuple[tuple[float, ...], ...] = ()
    options: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        """The set-up as one JSON object (the ``--setup`` file)."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str, source: str = "sim set-up") -> SimSetup:
        """Parse :meth:`to_json` output; errors name ``source`` and the field.

        Raises
        ------
        ValueError
        """
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as error:
            raise ValueError(f"{source}: not valid JSON ({error})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{source}: expected a JSON object")
        unknown = set(data) - {"builder", "start_pose", "arm_joints_rad", "options"}
        if unknown:
            raise ValueError(f"{source}: unknown key(s) {sorted(unknown)}")
        builder = data.get("builder")
        if builder not in BUILDERS:
            raise ValueError(f"{source}: builder: expected one of {list(BUILDERS)}, "
                             f"got {builder!r}")
        start = finite_numbers(data.get("start_pose"), f"{source}: start_pose")
        arms = data.get("arm_joints_rad", [])
        if not isinstance(arms, list):
            raise ValueError(f"{source}: arm_joints_rad: expected a list of lists")
        arm_joints = tuple(finite_numbers(arm, f"{source}: arm_joints_rad[{index}]")
                           for index, arm in enumerate(arms))
        options = data.get("options", {})
        if not isinstance(options, dict):
            raise ValueError(f"{source}: options: expected an object")
        return cls(builder, start, arm_joints, options)

    @classmethod
    def load(cls, path: str | Path) -> SimSetup:
        """Read a ``--setup`` file."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as error:
            raise ValueError(f"--setup {path}: {error.strerror or error}") from None
        return cls.from_json(text, str(path))
