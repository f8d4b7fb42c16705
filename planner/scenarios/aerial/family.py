"""The random single-obstacle environment family of the aerial transport (thesis 3.3.2).

One draw (:class:`planner.scenarios.aerial.settings.EnvironmentFamily` gives every range):

* start ``(start_x, y_s, z_s, psi_s)`` and goal ``(goal_x, y_g, z_g, psi_g)`` with y, z, yaw
  uniform in the ``endpoint_*`` ranges;
* one axis-aligned box entirely inside ``obstacle_x x obstacle_y x obstacle_z``: per axis a half
  size uniform in ``[half_size_min, min(half_size_max, extent / 2)]``; the x and y centres uniform
  where the box fits; with probability ``floor_probability`` the box rests on the floor
  (``z_min = obstacle_z[0]``), otherwise its z centre is uniform where it fits (floating).

A draw is rejected, and drawn again, when the start or goal envelope collides, when no path is
found (:func:`planner.scenarios.aerial.planning.has_path`), or when its features lie within
``exclusion_distance`` of an excluded environment (held-out sampling: pass the training
environments as ``exclude``). The random stream is a ``numpy.random.Generator``, so a seed gives
the same environments.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from planner.scenarios.aerial.environment import features, features_matrix, parse_environment
from planner.scenarios.aerial.planning import has_path
from planner.scenarios.aerial.settings import AerialSettings

__all__ = ["draw_environment", "sample_environment", "sample_environments"]


def draw_environment(rng: np.random.Generator, settings: AerialSettings) -> dict:
    """One unchecked draw of the family (module docstring), as an environment dict."""
    family = settings.environment_family
    regions = (family.obstacle_x_m, family.obstacle_y_m, family.obstacle_z_m)
    centre, half_size = [], []
    for axis, (low, high) in enumerate(regions):
        largest = min(family.half_size_max_m[axis], 0.5 * (high - low))
        half = float(rng.uniform(family.half_size_min_m[axis], largest))
        if axis == 2 and rng.random() < family.floor_probability:
            position = low + half
        else:
            position = float(rng.uniform(low + half, high - half))
        centre.append(position)
        half_size.append(half)

    def endpoint(x: float) -> list[float]:
        return [x, float(rng.uniform(*family.endpoint_y_m)),
                float(rng.uniform(*family.endpoint_z_m)),
                float(rng.uniform(*family.endpoint_yaw_rad))]

    return {
        "start": endpoint(family.start_x_m),
        "goal": endpoint(family.goal_x_m),
        "obstacles": [{"box": {"center": centre, "half_size": half_size}}],
    }


def _acceptable(env: dict, settings: AerialSettings) -> bool:
    try:
        parse_environment(env, "env", settings.geometry, settings.bounds)
    except ValueError:
        return False  # start or goal envelope collides (or lies outside the bounds)
    return has_path(env, settings.geometry, settings.bounds,
                    settings.environment_family.feasibility_budget_s,
                    settings.demonstrations.motion_resolution_m)


def sample_environment(
    rng: np.random.Generator,
    settings: AerialSettings,
    exclude: Sequence[Mapping[str, Any]] = (),
    exclusion_distance: float = 1e-6,
) -> dict:
    """One accepted environment of the family.

    Parameters
    ----------
    rng : the random stream (``numpy.random.default_rng(seed)``).
    settings : scenario settings (``environment_family``, ``geometry``, ``bounds``).
    exclude : environments that must not be returned (e.g. the training set).
    exclusion_distance : a draw whose feature vector is within this Euclidean distance of an
        excluded environment's is rejected.

    Raises
    ------
    RuntimeError after ``environment_family.max_draws`` rejected draws.
    """
    excluded = features_matrix(list(exclude))
    for _ in range(settings.environment_family.max_draws):
        env = draw_environment(rng, settings)
        if excluded.shape[0]:
            distance = np.linalg.norm(excluded - features(env), axis=1)
            if np.min(distance) <= exclusion_distance:
                continue
        if _acceptable(env, settings):
            return env
    raise RuntimeError(f"environment_family: no acceptable environment in "
                       f"{settings.environment_family.max_draws} draws")


def sample_environments(
    rng: np.random.Generator,
    count: int,
    settings: AerialSettings,
    exclude: Sequence[Mapping[str, Any]] = (),
    exclusion_distance: float = 1e-6,
) -> list[dict]:
    """``count`` accepted environments (see :func:`sample_environment`)."""
    if count < 0:
        raise ValueError(f"count: must be >= 0, got {count!r}")
    return [sample_environment(rng, settings, exclude, exclusion_distance) for _ in range(count)]
