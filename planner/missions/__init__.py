"""Mission adapters: one module per scenario run by the stack (see :mod:`planner.missions.base`).

- ``tracks``: :class:`planner.missions.tracks.TracksMission` (one ground robot, seg-PDMP);
- ``aerial-transport``: :class:`planner.missions.aerial.AerialMission` (two hexacopters and a
  bar, one avoidance phase per obstacle);
- ``hang-dry``: :class:`planner.missions.hangdry.HangDryMission` (two ground robots with arms and
  a cloth, six phases decided from the situation, avoid and pass repeated per obstacle).

:mod:`planner.missions.executive` turns an adapter into the planner process's decisions.
Modules are imported on demand (``load_mission``), so ``import planner.missions`` is cheap.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from planner.missions.base import MissionAdapter

__all__ = ["MISSIONS", "load_mission", "MissionAdapter"]

MISSIONS: dict[str, tuple[str, str]] = {
    "tracks": ("planner.missions.tracks", "TracksMission"),
    "aerial-transport": ("planner.missions.aerial", "AerialMission"),
    "hang-dry": ("planner.missions.hangdry", "HangDryMission"),
}
"""Mission name -> (module, adapter class)."""


def load_mission(name: str, settings: Mapping[str, Any]) -> MissionAdapter:
    """The adapter of mission ``name`` configured by its ``[mission]`` table.

    Raises
    ------
    ValueError
        Unknown mission or invalid settings (the message names the field).
    """
    if name not in MISSIONS:
        raise ValueError(f"mission: unknown {name!r}; known: {', '.join(sorted(MISSIONS))}")
    module_name, class_name = MISSIONS[name]
    module = importlib.import_module(module_name)
    return getattr(module, class_name)(settings)
