"""Hang-dry environments: the JSON format, its checks, and the obstacles' order.

JSON (world frame W: x along the mission, y left, z up; metres, radians)::

    {
      "starts": {"left": [x, y, psi], "right": [x, y, psi]},   # base poses at the start
      "pile": {"center": [x, y], "height": h},                 # the cloth lies flat on it at h
      "hanger": {"center": [x, y], "height": h},               # bar along y at height h
      "obstacles": [{"center": [x, y], "half_size": [hx, hy, hz]}, ...]   # 0 or more boxes
    }

Boxes stand on the ground (``z`` from 0 to ``2 hz``). The pile's footprint and the hanger's bar
length come from the config (``[world]``). :func:`parse_environment` checks the types and finite
values (errors name the field); :meth:`planner.scenarios.hangdry.layout.Layout.check` checks that
the mission can be done (pile and hanger within the arms' reach, hanger ahead of the last
obstacle, no obstacle on the pile, on the hanger or too close to the previous one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pdmp._checks import json_number, json_vector

__all__ = ["BoxObstacle", "HangDryEnv", "parse_environment", "environment_to_json"]


@dataclass(frozen=True)
class BoxObstacle:
    """An axis-aligned box on the ground: ``center`` (2,) in W, ``half_size`` (3,) [m]."""

    center: tuple[float, float]
    half_size: tuple[float, float, float]

    @property
    def near_x(self) -> float:
        """x of the face the team meets first."""
        return self.center[0] - self.half_size[0]

    @property
    def far_x(self) -> float:
        """x of the face the team leaves last."""
        return self.center[0] + self.half_size[0]


@dataclass(frozen=True)
class HangDryEnv:
    """One hang-dry environment (see the module docstring).

    Attributes
    ----------
    start_left, start_right : (3,) base poses ``[x, y, psi]`` of the two robots.
    pile_center : (2,) and ``pile_height`` (the cloth's mid-plane height on the pile).
    hanger_center : (2,) and ``hanger_height`` (the bar's axis height).
    obstacles : boxes sorted by their near face (the order the team meets them).
    """

    start_left: tuple[float, float, float]
    start_right: tuple[float, float, float]
    pile_center: tuple[float, float]
    pile_height: float
    hanger_center: tuple[float, float]
    hanger_height: float
    obstacles: tuple[BoxObstacle, ...] = ()

    @property
    def lane_y(self) -> float:
        """y of the lane the cloth is carried along: the pile's."""
        return self.pile_center[1]

    def with_obstacles(self, obstacles: tuple[BoxObstacle, ...]) -> HangDryEnv:
        """The same environment with other obstacles (sorted as met)."""
        return HangDryEnv(self.start_left, self.start_right, self.pile_center, self.pile_height,
                          self.hanger_center, self.hanger_height, sort_obstacles(obstacles))


def sort_obstacles(obstacles: tuple[BoxObstacle, ...]) -> tuple[BoxObstacle, ...]:
    """Boxes in the order the team meets them (near face, then centre y; stable)."""
    return tuple(sorted(obstacles, key=lambda box: (round(box.near_x, 9), box.center[1])))


def _table(value: Any, keys: set[str], where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{where}: expected an object with {sorted(keys)}")
    unknown = set(value) - keys
    if unknown:
        raise ValueError(f"{where}.{sorted(unknown)[0]}: unknown field (known: "
                         f"{', '.join(sorted(keys))})")
    missing = keys - set(value)
    if missing:
        raise ValueError(f"{where}.{sorted(missing)[0]}: missing")
    return value


def parse_environment(item: Any, where: str = "environment") -> HangDryEnv:
    """One environment from its JSON object; errors name the field (``pile.height``...)."""
    if not isinstance(item, dict):
        raise ValueError(f"{where}: expected an object with starts, pile, hanger, obstacles")
    allowed = {"starts", "pile", "hanger", "obstacles"}
    unknown = set(item) - allowed
    if unknown:
        raise ValueError(f"{where}.{sorted(unknown)[0]}: unknown field (known: "
                         f"{', '.join(sorted(allowed))})")
    for key in ("starts", "pile", "hanger"):
        if key not in item:
            raise ValueError(f"{where}.{key}: missing")
    starts = _table(item["starts"], {"left", "right"}, f"{where}.starts")
    pile = _table(item["pile"], {"center", "height"}, f"{where}.pile")
    hanger = _table(item["hanger"], {"center", "height"}, f"{where}.hanger")
    obstacles_json = item.get("obstacles", [])
    if not isinstance(obstacles_json, list):
        raise ValueError(f"{where}.obstacles: expected a list of boxes")
    obstacles = []
    for i, box in enumerate(obstacles_json):
        at = f"{where}.obstacles[{i}]"
        box = _table(box, {"center", "half_size"}, at)
        half = json_vector(box["half_size"], 3, f"{at}.half_size")
        for j, value in enumerate(half):
            if value <= 0.0:
                raise ValueError(f"{at}.half_size[{j}]: must be > 0, got {value}")
        obstacles.append(BoxObstacle(json_vector(box["center"], 2, f"{at}.center"), half))
    pile_height = json_number(pile["height"], f"{where}.pile.height")
    hanger_height = json_number(hanger["height"], f"{where}.hanger.height")
    for key, value in (("pile.height", pile_height), ("hanger.height", hanger_height)):
        if value <= 0.0:
            raise ValueError(f"{where}.{key}: must be > 0, got {value}")
    return HangDryEnv(
        json_vector(starts["left"], 3, f"{where}.starts.left"),
        json_vector(starts["right"], 3, f"{where}.starts.right"),
        json_vector(pile["center"], 2, f"{where}.pile.center"), pile_height,
        json_vector(hanger["center"], 2, f"{where}.hanger.center"), hanger_height,
        sort_obstacles(tuple(obstacles)),
    )


def environment_to_json(env: HangDryEnv) -> dict[str, Any]:
    """The JSON object of an environment (inverse of :func:`parse_environment`)."""
    return {
        "starts": {"left": list(env.start_left), "right": list(env.start_right)},
        "pile": {"center": list(env.pile_center), "height": env.pile_height},
        "hanger": {"center": list(env.hanger_center), "height": env.hanger_height},
        "obstacles": [{"center": list(box.center), "half_size": list(box.half_size)}
                      for box in env.obstacles],
    }


def as_box_arrays(env: HangDryEnv) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle centres (B, 3) (z = hz) and half sizes (B, 3) as arrays."""
    if not env.obstacles:
        return np.zeros((0, 3)), np.zeros((0, 3))
    centres = np.array([[*box.center, box.half_size[2]] for box in env.obstacles])
    halves = np.array([box.half_size for box in env.obstacles])
    return centres, halves
