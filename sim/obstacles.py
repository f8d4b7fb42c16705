"""Static obstacles created at runtime from spec dicts: boxes, finite cylinders and the hanger.

Spec formats (world frame, ENU, metres), one shape key per dict plus an optional ``"name"``::

    {"box": {"center": [x, y, z], "half_size": [hx, hy, hz]}}          # axis-aligned
    {"cylinder": {"center": [x, y], "radius": r, "z_min": a, "z_max": b}}  # vertical axis
    {"hanger": {"center": [x, y], "yaw": psi, "bar_length": l, "bar_height": h,
                "bar_radius": rb, "post_radius": rp}}                   # a bar on two posts
    {"pile": {"center": [x, y], "half_size": [hx, hy], "height": h}}    # a pile to lie on

The hanger's bar is horizontal at height ``h``, along the direction ``[cos psi, sin psi, 0]``,
centred above ``center``; its posts stand at the bar's ends from the ground to the bar. A pile is
an axis-aligned box from the ground to its top at ``h``; a cloth may lie on it (that is no
collision, like a cloth on a hanger).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pybullet as p

from bus.frames import quaternion_xyzw_from_yaw
from bus.validation import finite_number, finite_vector, positive_number

OBSTACLE_RGBA = (0.55, 0.55, 0.6, 1.0)
HANGER_RGBA = (0.6, 0.4, 0.2, 1.0)
PILE_RGBA = (0.45, 0.35, 0.3, 1.0)


@dataclass(frozen=True)
class BoxSpec:
    """Axis-aligned box.

    Attributes
    ----------
    center_m : np.ndarray, shape (3,)
    half_size_m : np.ndarray, shape (3,)
        Half extents along x, y, z, each > 0 [m].
    """

    center_m: np.ndarray
    half_size_m: np.ndarray

    kind = "box"


@dataclass(frozen=True)
class CylinderSpec:
    """Finite vertical cylinder.

    Attributes
    ----------
    center_xy_m : np.ndarray, shape (2,)
    radius_m : float
    z_min_m, z_max_m : float
        Bottom and top heights, ``z_min < z_max`` [m].
    """

    center_xy_m: np.ndarray
    radius_m: float
    z_min_m: float
    z_max_m: float

    kind = "cylinder"


@dataclass(frozen=True)
class HangerSpec:
    """A horizontal bar on two posts (the hang-dry target).

    Attributes
    ----------
    center_xy_m : np.ndarray, shape (2,)
        Ground point below the bar's middle [m].
    yaw_rad : float
        Heading of the bar axis [rad].
    bar_length_m, bar_height_m, bar_radius_m, post_radius_m : float
        Sizes [m], all > 0.
    """

    center_xy_m: np.ndarray
    yaw_rad: float
    bar_length_m: float
    bar_height_m: float
    bar_radius_m: float
    post_radius_m: float

    kind = "hanger"


@dataclass(frozen=True)
class PileSpec:
    """A pile of clothes: an axis-aligned box on the ground the cloth lies on.

    Attributes
    ----------
    center_xy_m : np.ndarray, shape (2,)
    half_size_xy_m : np.ndarray, shape (2,)
        Half extents along x and y, each > 0 [m].
    height_m : float
        Its top [m], > 0.
    """

    center_xy_m: np.ndarray
    half_size_xy_m: np.ndarray
    height_m: float

    kind = "pile"


ObstacleSpec = BoxSpec | CylinderSpec | HangerSpec | PileSpec

_SHAPE_FIELDS = {
    "box": ("center", "half_size"),
    "cylinder": ("center", "radius", "z_min", "z_max"),
    "hanger": ("center", "yaw", "bar_length", "bar_height", "bar_radius", "post_radius"),
    "pile": ("center", "half_size", "height"),
}


def parse_obstacle_spec(spec: Mapping) -> tuple[str | None, ObstacleSpec]:
    """Check an obstacle spec dict and turn it into a typed spec.

    Parameters
    ----------
    spec : Mapping
        One of the formats in the module docstring.

    Returns
    -------
    name : str or None
        The optional ``"name"`` entry.
    shape : BoxSpec, CylinderSpec, HangerSpec or PileSpec

    Raises
    ------
    ValueError
        On an unknown or missing key, a wrong-length or non-finite vector, a non-positive size
        or ``z_min >= z_max``; the message names the field.
    """
    if not isinstance(spec, Mapping):
        raise ValueError(f"obstacle spec: must be a mapping, got {type(spec).__name__}")
    unknown = set(spec) - set(_SHAPE_FIELDS) - {"name"}
    if unknown:
        raise ValueError(f"obstacle spec has unknown keys {sorted(unknown)}")
    shapes = [key for key in _SHAPE_FIELDS if key in spec]
    if len(shapes) != 1:
        raise ValueError(f"obstacle spec needs exactly one of {list(_SHAPE_FIELDS)}, got {shapes}")
    kind = shapes[0]
    name = spec.get("name")
    if name is not None and (not isinstance(name, str) or not name):
        raise ValueError(f"obstacle spec 'name': must be a non-empty string, got {name!r}")
    fields = spec[kind]
    if not isinstance(fields, Mapping):
        raise ValueError(f"obstacle spec '{kind}': must be a mapping")
    expected = set(_SHAPE_FIELDS[kind])
    if set(fields) != expected:
        raise ValueError(
            f"obstacle spec '{kind}' needs keys {sorted(expected)}, got {sorted(fields)}"
        )
    if kind == "box":
        half_size = finite_vector(fields["half_size"], 3, "box.half_size")
        if np.any(half_size <= 0.0):
            raise ValueError(f"box.half_size: must be > 0, got {half_size}")
        return name, BoxSpec(finite_vector(fields["center"], 3, "box.center"), half_size)
    if kind == "cylinder":
        z_min = finite_number(fields["z_min"], "cylinder.z_min")
        z_max = finite_number(fields["z_max"], "cylinder.z_max")
        if z_min >= z_max:
            raise ValueError(f"cylinder.z_min: must be below cylinder.z_max {z_max}, got {z_min}")
        return name, CylinderSpec(
            finite_vector(fields["center"], 2, "cylinder.center"),
            positive_number(fields["radius"], "cylinder.radius"),
            z_min,
            z_max,
        )
    if kind == "pile":
        half_size = finite_vector(fields["half_size"], 2, "pile.half_size")
        if np.any(half_size <= 0.0):
            raise ValueError(f"pile.half_size: must be > 0, got {half_size}")
        return name, PileSpec(finite_vector(fields["center"], 2, "pile.center"), half_size,
                              positive_number(fields["height"], "pile.height"))
    return name, HangerSpec(
        finite_vector(fields["center"], 2, "hanger.center"),
        finite_number(fields["yaw"], "hanger.yaw"),
        positive_number(fields["bar_length"], "hanger.bar_length"),
        positive_number(fields["bar_height"], "hanger.bar_height"),
        positive_number(fields["bar_radius"], "hanger.bar_radius"),
        positive_number(fields["post_radius"], "hanger.post_radius"),
    )


def create_obstacle_body(client_id: int, shape: ObstacleSpec) -> int:
    """Create a static (mass 0) PyBullet body for a parsed spec; returns its body id."""
    if isinstance(shape, BoxSpec):
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=shape.half_size_m.tolist(),
                                           physicsClientId=client_id)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=shape.half_size_m.tolist(),
                                     rgbaColor=OBSTACLE_RGBA, physicsClientId=client_id)
        position = shape.center_m
        orientation = np.array([0.0, 0.0, 0.0, 1.0])
    elif isinstance(shape, CylinderSpec):
        height = shape.z_max_m - shape.z_min_m
        collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=shape.radius_m,
                                           height=height, physicsClientId=client_id)
        visual = p.createVisualShape(p.GEOM_CYLINDER, radius=shape.radius_m, length=height,
                                     rgbaColor=OBSTACLE_RGBA, physicsClientId=client_id)
        position = np.array([*shape.center_xy_m, 0.5 * (shape.z_min_m + shape.z_max_m)])
        orientation = np.array([0.0, 0.0, 0.0, 1.0])
    elif isinstance(shape, PileSpec):
        half = [*shape.half_size_xy_m, 0.5 * shape.height_m]
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=PILE_RGBA,
                                     physicsClientId=client_id)
        position = np.array([*shape.center_xy_m, 0.5 * shape.height_m])
        orientation = np.array([0.0, 0.0, 0.0, 1.0])
    elif isinstance(shape, HangerSpec):
        collision, visual = _hanger_shapes(client_id, shape)
        position = np.array([*shape.center_xy_m, 0.0])
        orientation = quaternion_xyzw_from_yaw(shape.yaw_rad)
    else:
        raise TypeError(f"not an obstacle spec: {shape!r}")
    return p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual,
        basePosition=position.tolist(),
        baseOrientation=orientation.tolist(),
        physicsClientId=client_id,
    )


def _hanger_shapes(client_id: int, shape: HangerSpec) -> tuple[int, int]:
    half_length = 0.5 * shape.bar_length_m
    bar_axis_along_x = p.getQuaternionFromEuler([0.0, 0.5 * np.pi, 0.0])
    upright = [0.0, 0.0, 0.0, 1.0]
    radii = [shape.bar_radius_m, shape.post_radius_m, shape.post_radius_m]
    # The bar runs between the posts' axes; the posts end at the bar's axis.
    lengths = [shape.bar_length_m, shape.bar_height_m, shape.bar_height_m]
    positions = [
        [0.0, 0.0, shape.bar_height_m],
        [-half_length, 0.0, 0.5 * shape.bar_height_m],
        [half_length, 0.0, 0.5 * shape.bar_height_m],
    ]
    orientations = [bar_axis_along_x, upright, upright]
    collision = p.createCollisionShapeArray(
        shapeTypes=[p.GEOM_CYLINDER] * 3,
        radii=radii,
        lengths=lengths,
        collisionFramePositions=positions,
        collisionFrameOrientations=orientations,
        physicsClientId=client_id,
    )
    visual = p.createVisualShapeArray(
        shapeTypes=[p.GEOM_CYLINDER] * 3,
        radii=radii,
        lengths=lengths,
        visualFramePositions=positions,
        visualFrameOrientations=orientations,
        rgbaColors=[HANGER_RGBA] * 3,
        physicsClientId=client_id,
    )
    return collision, visual
