"""Unsafe sets (thesis 4.1): closed sets in a projection of the state.

Unsafe sets
-----------
An unsafe set lives in a *projection* of the state: a named subset of the state variables and of
their velocities (``"x"``, ``"y"``, ``"x_dot"`` ...; ``<name>_dot`` is the velocity of ``<name>``).
Six kinds, each a frozen dataclass validated when built (:func:`parse_unsafe_sets` reads them from
parsed JSON/TOML; errors name the field, ``unsafe_sets[1].radius: must be > 0, got -0.1``):

* :class:`Ball` — ``||z - c|| <= r`` (``unsafe="inside"``), or its outside ``||z - c|| >= r``
  (``unsafe="outside"``: a workspace to stay in, a speed limit on velocities);
* :class:`Box` — axis-aligned, ``lower <= z <= upper``;
* :class:`Cylinder` — a disk over the first two states, optionally times an interval
  ``axial_range`` of a third one (a vertical cylinder obstacle over ``x, y, z``);
* :class:`BodyCylinder` — a rigid body placed by the state (spheres and horizontal capsules at
  offsets from a reference point ``x, y, z``, turned by the yaw ``psi``) meeting a vertical
  cylinder: the robots' bodies rather than one point; exact in sign, its margin a Lipschitz
  lower bound (the yaw is not affine in the style);
* :class:`HalfSpace` — ``normal . z >= offset`` (a ceiling, a wall);
* :class:`Bounds` — the outside of ``[lower, upper]`` per variable (joint or speed limits),
  a union of half-spaces; a bound may be infinite (none on that side; JSON ``null``).

Every set is closed: its boundary counts as unsafe.

Each set prepares its exact one-step margin solver (:mod:`pdmp._safety._solvers`) from ``A_t``.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pdmp._checks import finite_number, non_negative_number, positive_number
from pdmp._safety._solvers import (
    _Prepared,
    _PreparedBall,
    _PreparedBody,
    _PreparedBox,
    _PreparedCylinder,
    _PreparedHalfSpaces,
    _sum_of_squares,
)

__all__ = [
    "VELOCITY_SUFFIX",
    "UnsafeSet",
    "Ball",
    "Box",
    "Cylinder",
    "BodyCylinder",
    "HalfSpace",
    "Bounds",
    "UNSAFE_SET_KINDS",
    "parse_unsafe_sets",
    "unsafe_sets_to_json",
    "resolve_states",
]

#: ``"<name>_dot"`` names the velocity of state variable ``<name>``.
VELOCITY_SUFFIX = "_dot"


# ----------------------------------------------------------------------------- validation helpers
def _numbers(values: Any, where: str, length: int | None = None,
             unbounded: float | None = None) -> tuple[float, ...]:
    """A tuple of finite floats (:func:`finite_number`), a bad entry named ``where[i]``; a list,
    a tuple or an array, checked entry by entry (a bool or a string is never a number), then its
    length. With ``unbounded`` (``-inf`` or ``inf``), the entries are bounds (:func:`_bound`):
    infinite ones are taken and None reads as ``unbounded``."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray):
        raise ValueError(f"{where}: must be a list of numbers, got {values!r}")
    if unbounded is None:
        out = tuple(finite_number(value, f"{where}[{i}]") for i, value in enumerate(values))
    else:
        out = tuple(_bound(value, f"{where}[{i}]", unbounded) for i, value in enumerate(values))
    if length is not None and len(out) != length:
        raise ValueError(f"{where}: must have {length} values (one per state), got {len(out)}")
    return out


def _bound(value: Any, where: str, unbounded: float) -> float:
    """A bound of :class:`Bounds`: a finite float, ``-inf`` or ``inf``, or None (JSON ``null``)
    read as ``unbounded`` (``-inf`` for a lower bound, ``inf`` for an upper one: no bound on that
    side); NaN, a bool or a string is refused."""
    if value is None:
        return unbounded
    if isinstance(value, (float, np.floating)) and math.isinf(value):
        return float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or math.isnan(value):
        raise ValueError(f"{where}: must be a number, -inf, inf or null (no bound), "
                         f"got {value!r}")
    return float(value)


def _check_states(states: Any, where: str) -> tuple[str, ...]:
    if isinstance(states, str) or not isinstance(states, Sequence):
        raise ValueError(f"{where}: expected a list of state names, got {states!r}")
    if not states:
        raise ValueError(f"{where}: needs at least one state name")
    for i, name in enumerate(states):
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}[{i}]: expected a state name, got {name!r}")
    if len(set(states)) != len(states):
        raise ValueError(f"{where}: a state is named twice in {list(states)}")
    return tuple(states)


def resolve_states(
    states: Sequence[str], state_names: Sequence[str], where: str = "states"
) -> tuple[np.ndarray, np.ndarray]:
    """Column index and velocity flag of each projected state.

    Parameters
    ----------
    states : sequence of str
        m names, each a state variable or ``<name>_dot`` (its velocity).
    state_names : sequence of str
        The N state variables of the scenario, in order.
    where : str
        The field's name in error messages; entry i is ``where[i]``.

    Returns
    -------
    columns : np.ndarray of int, shape (m,)
        The state variable of each projected coordinate.
    is_velocity : np.ndarray of bool, shape (m,)
        Whether the coordinate is that variable's velocity.

    Raises
    ------
    ValueError
        If a name is neither a state variable nor one's velocity (the message lists the known
        names).
    """
    known = list(state_names)
    columns, velocity = [], []
    for i, name in enumerate(states):
        if name in known:
            columns.append(known.index(name))
            velocity.append(False)
        elif name.endswith(VELOCITY_SUFFIX) and name[: -len(VELOCITY_SUFFIX)] in known:
            columns.append(known.index(name[: -len(VELOCITY_SUFFIX)]))
            velocity.append(True)
        else:
            choices = known + [n + VELOCITY_SUFFIX for n in known]
            raise ValueError(
                f"{where}[{i}]: unknown state {name!r}; known: {', '.join(choices)}"
            )
    return np.array(columns, dtype=int), np.array(velocity, dtype=bool)


# ----------------------------------------------------------------------------- the unsafe sets
@dataclass(frozen=True)
class UnsafeSet(abc.ABC):
    """A closed unsafe set in the projection ``states`` of the state.

    Attributes
    ----------
    states : tuple of str
        m state names (``"x"``, ``"x_dot"``): the set's coordinates ``z`` (m,), distinct.
    name : str
        Label used in reports (defaults to the kind and index when parsed).
    clearance : float or None
        How far a demonstration generator keeps from this set, in the set's units (m, m/s,
        rad), >= 0; None: the scenario's ``generator_clearance``. Not part of the set itself.

    Raises
    ------
    ValueError
        If ``states`` is not a non-empty list of distinct names, ``name`` is not a string, or
        ``clearance`` is not a finite number >= 0.
    """

    states: tuple[str, ...]
    name: str = ""
    clearance: float | None = None
    kind: ClassVar[str] = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", _check_states(self.states, "states"))
        if not isinstance(self.name, str):
            raise ValueError(f"name: expected a string, got {self.name!r}")
        if self.clearance is not None:
            object.__setattr__(self, "clearance",
                               non_negative_number(self.clearance, "clearance"))

    @property
    def dims(self) -> int:
        """m, the number of projected coordinates."""
        return len(self.states)

    @property
    def label(self) -> str:
        return self.name or self.kind

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of points to the set.

        Parameters
        ----------
        points : np.ndarray, shape (..., m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (...)
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """
        points = np.asarray(points, dtype=float)
        return self.signed_distance_of([points[..., i] for i in range(self.dims)])

    @abc.abstractmethod
    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """:meth:`signed_distance` from the m coordinates as separate arrays of one shape.

        Fast: no reduction over a short trailing axis.

        Parameters
        ----------
        coordinates : sequence of m np.ndarray, all of one shape
            The set's m coordinates ``z``, each as its own array (in the order of ``states``).

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """

    @abc.abstractmethod
    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """Gradient of :meth:`signed_distance` at points (a sub-gradient on kinks).

        Parameters
        ----------
        points : np.ndarray, shape (P, m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (P, m)
            The gradient of :meth:`signed_distance` at each point.
        """

    @abc.abstractmethod
    def _prepare(self, jac: np.ndarray) -> _Prepared:
        """Style-independent data for the margin at every step, from ``A_t`` (T, m, L)."""

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether points lie inside the closed set.

        Parameters
        ----------
        points : np.ndarray, shape (..., m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray of bool, shape (...)
            ``signed_distance(points) <= 0``.
        """
        return self.signed_distance(points) <= 0.0

    def to_json(self) -> dict[str, Any]:
        """The set as a JSON object.

        Returns
        -------
        dict of str to Any
            ``type`` (the kind), ``states``, and ``name`` and ``clearance`` when set.
        """
        data: dict[str, Any] = {"type": self.kind, "states": list(self.states)}
        if self.name:
            data["name"] = self.name
        if self.clearance is not None:
            data["clearance"] = self.clearance
        return data


def _vector_field(instance: Any, name: str, length: int | None,
                  unbounded: float | None = None) -> tuple[float, ...]:
    values = _numbers(getattr(instance, name), name, length, unbounded)
    object.__setattr__(instance, name, values)
    return values


@dataclass(frozen=True)
class Ball(UnsafeSet):
    """``||z - center|| <= radius`` is unsafe (``unsafe="inside"``), or ``>= radius``.

    The fields of :class:`UnsafeSet` (``states``, ``name``, ``clearance``) come first.

    Attributes
    ----------
    center : tuple of float
        The centre (m,), in the set's units.
    radius : float
        The radius (> 0).
    unsafe : str
        ``"inside"`` (an obstacle) or ``"outside"`` (a workspace to stay in, a speed limit).

    Raises
    ------
    ValueError
        If ``center`` is not m finite numbers, ``radius`` is not > 0 or ``unsafe`` is unknown.
    """

    center: tuple[float, ...] = ()
    radius: float = 0.0
    unsafe: str = "inside"
    kind: ClassVar[str] = "ball"

    def __post_init__(self) -> None:
        super().__post_init__()
        _vector_field(self, "center", self.dims)
        object.__setattr__(self, "radius", positive_number(self.radius, "radius"))
        if self.unsafe not in ("inside", "outside"):
            raise ValueError(f"unsafe: expected 'inside' or 'outside', got {self.unsafe!r}")

    @property
    def inside(self) -> bool:
        return self.unsafe == "inside"

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """``||z - c|| - r`` (inside unsafe) or ``r - ||z - c||`` (outside unsafe).

        Parameters
        ----------
        coordinates : sequence of m np.ndarray, all of one shape
            The set's m coordinates ``z``, each as its own array (in the order of ``states``).

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """
        dist = np.sqrt(_sum_of_squares(c - m for c, m in zip(coordinates, self.center,
                                                              strict=True)))
        return dist - self.radius if self.inside else self.radius - dist

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """The unit vector from the centre (inside unsafe), or towards it (outside unsafe).

        Parameters
        ----------
        points : np.ndarray, shape (P, m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (P, m)
            The gradient of :meth:`signed_distance` at each point.
        """
        offset = np.asarray(points, dtype=float) - np.asarray(self.center)
        norm = np.linalg.norm(offset, axis=-1, keepdims=True)
        unit = offset / np.maximum(norm, 1e-12)
        return unit if self.inside else -unit

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedBall(jac, np.asarray(self.center), self.radius, self.inside)

    def to_json(self) -> dict[str, Any]:
        """The ball as a JSON object (``center``, ``radius``, ``unsafe``).

        Returns
        -------
        dict of str to Any
            ``type``, ``states``, ``name`` and ``clearance`` when set, and this kind's fields, as
            plain JSON values (:func:`parse_unsafe_sets` reads it back).
        """
        return {**super().to_json(), "center": list(self.center), "radius": self.radius,
                "unsafe": self.unsafe}


def _rectangle_of(offsets: Sequence[np.ndarray]) -> np.ndarray:
    """Signed distance of a box from the per-axis offsets ``|z - middle| - half``."""
    outside = np.sqrt(_sum_of_squares(np.maximum(o, 0.0) for o in offsets))
    largest = offsets[0]
    for offset in offsets[1:]:
        largest = np.maximum(largest, offset)
    return outside + np.minimum(largest, 0.0)


def _box_gradient(points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    middle, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    rel = np.asarray(points, dtype=float) - middle
    offset = np.abs(rel) - half
    sign = np.where(rel >= 0, 1.0, -1.0)
    positive = np.maximum(offset, 0.0)
    norm = np.linalg.norm(positive, axis=-1, keepdims=True)
    grad_out = positive / np.maximum(norm, 1e-12)
    grad_in = np.zeros_like(offset)
    grad_in[np.arange(len(offset)), np.argmax(offset, axis=-1)] = 1.0
    inside = np.all(offset <= 0, axis=-1, keepdims=True)
    return sign * np.where(inside, grad_in, grad_out)


@dataclass(frozen=True)
class Box(UnsafeSet):
    """Axis-aligned box ``lower <= z <= upper``.

    The fields of :class:`UnsafeSet` (``states``, ``name``, ``clearance``) come first.

    Attributes
    ----------
    lower : tuple of float
        The lower corner (m,), finite.
    upper : tuple of float
        The upper corner (m,), finite, ``lower < upper`` in every coordinate.

    Raises
    ------
    ValueError
        If a corner is not m finite numbers or ``upper`` does not exceed ``lower``.
    """

    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    kind: ClassVar[str] = "box"

    def __post_init__(self) -> None:
        super().__post_init__()
        lower = _vector_field(self, "lower", self.dims)
        upper = _vector_field(self, "upper", self.dims)
        for i, (low, high) in enumerate(zip(lower, upper, strict=True)):
            if not low < high:
                raise ValueError(f"upper[{i}]: must exceed lower[{i}] = {low!r}, got {high!r}")

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """The exact signed distance to the box (outside: to its surface; inside: minus the depth).

        Parameters
        ----------
        coordinates : sequence of m np.ndarray, all of one shape
            The set's m coordinates ``z``, each as its own array (in the order of ``states``).

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """
        return _rectangle_of([np.abs(c - 0.5 * (low + high)) - 0.5 * (high - low)
                              for c, low, high in zip(coordinates, self.lower, self.upper,
                                                      strict=True)])

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """Outside, the unit vector from the box's nearest point; inside, the outward normal of
        the nearest face.

        Parameters
        ----------
        points : np.ndarray, shape (P, m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (P, m)
            The gradient of :meth:`signed_distance` at each point.
        """
        return _box_gradient(points, np.asarray(self.lower), np.asarray(self.upper))

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedBox(jac, np.asarray(self.lower), np.asarray(self.upper))

    def to_json(self) -> dict[str, Any]:
        """The box as a JSON object (``lower``, ``upper``).

        Returns
        -------
        dict of str to Any
            ``type``, ``states``, ``name`` and ``clearance`` when set, and this kind's fields, as
            plain JSON values (:func:`parse_unsafe_sets` reads it back).
        """
        return {**super().to_json(), "lower": list(self.lower), "upper": list(self.upper)}


@dataclass(frozen=True)
class Cylinder(UnsafeSet):
    """Disk ``||z[:2] - center|| <= radius``, times ``axial_range[0] <= z[2] <= axial_range[1]``.

    ``states`` has 2 names (an infinite cylinder: a disk in the plane) or 3 (the third is the
    axis; ``axial_range`` is then required, finite, increasing).

    The fields of :class:`UnsafeSet` (``states``, ``name``, ``clearance``) come first.

    Attributes
    ----------
    center : tuple of float
        The axis's position in the first two coordinates (2,).
    radius : float
        The radius (> 0).
    axial_range : tuple of float or None
        ``(low, high)`` of the third coordinate, ``low < high``; None with 2 states.

    Raises
    ------
    ValueError
        If there are not 2 or 3 states, ``center`` is not 2 finite numbers, ``radius`` is not
        > 0, or ``axial_range`` is missing with 3 states, given with 2, or not increasing.
    """

    center: tuple[float, ...] = ()
    radius: float = 0.0
    axial_range: tuple[float, ...] | None = None
    kind: ClassVar[str] = "cylinder"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dims not in (2, 3):
            raise ValueError(f"states: a cylinder needs 2 or 3 states, got {self.dims}")
        _vector_field(self, "center", 2)
        object.__setattr__(self, "radius", positive_number(self.radius, "radius"))
        if self.dims == 3:
            if self.axial_range is None:
                raise ValueError("axial_range: required with a third (axial) state")
            low, high = _vector_field(self, "axial_range", 2)
            if not low < high:
                raise ValueError(f"axial_range[1]: must exceed axial_range[0] = {low!r}")
        elif self.axial_range is not None:
            raise ValueError("axial_range: only with a third (axial) state")

    def _offsets(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        radial = np.linalg.norm(points[..., :2] - np.asarray(self.center), axis=-1) - self.radius
        if self.dims == 2:
            return radial[..., None]
        low, high = self.axial_range
        axial = np.abs(points[..., 2] - 0.5 * (low + high)) - 0.5 * (high - low)
        return np.stack([radial, axial], axis=-1)

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """The exact signed distance to the solid cylinder (to the disk with 2 states).

        Parameters
        ----------
        coordinates : sequence of m np.ndarray, all of one shape
            The set's m coordinates ``z``, each as its own array (in the order of ``states``).

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """
        radial = np.sqrt((coordinates[0] - self.center[0]) ** 2
                         + (coordinates[1] - self.center[1]) ** 2) - self.radius
        if self.dims == 2:
            return radial
        low, high = self.axial_range
        return _rectangle_of([radial, np.abs(coordinates[2] - 0.5 * (low + high))
                              - 0.5 * (high - low)])

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """Gradient of the exact signed distance: radial, axial, or both at an edge (m = 2 or 3).

        Parameters
        ----------
        points : np.ndarray, shape (P, m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (P, m)
            The gradient of :meth:`signed_distance` at each point.
        """
        points = np.asarray(points, dtype=float)
        rel = points[:, :2] - np.asarray(self.center)
        radial_dir = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-12)
        offset = self._offsets(points)
        positive = np.maximum(offset, 0.0)
        norm = np.linalg.norm(positive, axis=1, keepdims=True)
        weights = positive / np.maximum(norm, 1e-12)
        inside = np.all(offset <= 0, axis=1)
        weights[inside] = 0.0
        weights[inside, np.argmax(offset[inside], axis=1)] = 1.0
        grad = np.zeros_like(points)
        grad[:, :2] = weights[:, :1] * radial_dir
        if self.dims == 3:
            low, high = self.axial_range
            grad[:, 2] = weights[:, 1] * np.where(points[:, 2] >= 0.5 * (low + high), 1.0, -1.0)
        return grad

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedCylinder(jac, np.asarray(self.center), self.radius, self.axial_range)

    def to_json(self) -> dict[str, Any]:
        """The cylinder as a JSON object (``center``, ``radius``, ``axial_range`` when set).

        Returns
        -------
        dict of str to Any
            ``type``, ``states``, ``name`` and ``clearance`` when set, and this kind's fields, as
            plain JSON values (:func:`parse_unsafe_sets` reads it back).
        """
        data = {**super().to_json(), "center": list(self.center), "radius": self.radius}
        if self.axial_range is not None:
            data["axial_range"] = list(self.axial_range)
        return data


def _part_offset(values: Any, where: str) -> tuple[float, float, float]:
    return _numbers(values, where, 3)  # type: ignore[return-value]


def _part_fields(item: Any, where: str, fields: tuple[str, ...]) -> tuple[Any, ...]:
    """The fields of one body part, from an object (JSON/TOML) or a tuple in field order."""
    if isinstance(item, Mapping):
        unknown = set(item) - set(fields)
        if unknown:
            raise ValueError(f"{where}: unknown field '{sorted(unknown)[0]}' "
                             f"(known: {', '.join(fields)})")
        for name in fields:
            if name not in item:
                raise ValueError(f"{where}.{name}: missing")
        return tuple(item[name] for name in fields)
    if isinstance(item, (str, bytes)) or not isinstance(item, Sequence) \
            or len(item) != len(fields):
        raise ValueError(f"{where}: expected an object with {', '.join(fields)}, got {item!r}")
    return tuple(item)


@dataclass(frozen=True)
class BodyCylinder(UnsafeSet):
    """A rigid body placed by the state, against a vertical cylinder: unsafe where any part of the
    body meets the disk ``||p[:2] - center|| <= radius`` (times ``axial_range`` of ``p[2]``).

    ``states`` names 4 positions: the body's reference point ``q = (x, y, z)`` and its yaw
    ``psi`` (about the vertical). A body point with offset ``o`` in the body frame sits at
    ``p(q, psi) = q + R_z(psi) o``. The parts:

    * ``spheres`` — ``{"offset": [ox, oy, oz], "radius": r}``, the ball of radius ``r`` at
      ``p(o)``;
    * ``capsules`` — ``{"start": [..], "end": [..], "radius": r}``, the points within ``r`` of the
      segment between the two offsets; ``start[2] == end[2]``: horizontal in the body frame, so
      horizontal at every yaw.

    Without ``axial_range`` the cylinder is infinite (``z`` is then not used).

    Signed distance: the least over the parts of the part's clearance to the cylinder, exact: a
    ball's is ``sd(p) - r`` (``sd`` the exact signed distance of a point to the solid cylinder);
    a horizontal segment's nearest point to the cylinder is its point nearest the axis (the
    cylinder's signed distance grows with the horizontal distance at a fixed height), so its
    clearance is exact too. The sign is therefore exact at every sampled step: a style is called
    safe only if every part is clear of the cylinder there.

    Margin: the parts' positions are not affine in the style (the yaw enters through
    ``cos psi``, ``sin psi``), so the style-space margin is a Lipschitz *lower bound*, not the
    exact distance: a style change moves every point of part ``j`` by at most
    ``|d q| + rho_j |d psi|`` (``rho_j`` the part's largest horizontal offset), see
    :class:`pdmp._safety._solvers._PreparedBody`. Conservative: the reported margin never exceeds
    the true one; the nearest style it reports touches the set (its distance is an upper bound).

    The fields of :class:`UnsafeSet` (``states``, ``name``, ``clearance``) come first.

    Attributes
    ----------
    center : tuple of float
        The cylinder's axis ``(x, y)`` [m].
    radius : float
        The cylinder's radius [m] (> 0).
    axial_range : tuple of float or None
        ``(z_low, z_high)`` of the cylinder [m], increasing; None: infinite.
    spheres : tuple of ((float, float, float), float)
        Each sphere's body-frame offset [m] and radius [m] (>= 0); read from objects
        ``{"offset", "radius"}`` or pairs.
    capsules : tuple of ((float, float, float), (float, float, float), float)
        Each capsule's body-frame start and end [m] (same height, different ends) and radius
        [m] (>= 0); read from objects ``{"start", "end", "radius"}`` or triples.

    Raises
    ------
    ValueError
        If there are not 4 states, a number is out of range, a capsule is not horizontal or
        has equal ends, or the body has no part.
    """

    center: tuple[float, ...] = ()
    radius: float = 0.0
    axial_range: tuple[float, ...] | None = None
    spheres: tuple[tuple[tuple[float, float, float], float], ...] = ()
    capsules: tuple[tuple[tuple[float, float, float], tuple[float, float, float], float], ...] = ()
    kind: ClassVar[str] = "body_cylinder"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dims != 4:
            raise ValueError("states: a body needs 4 states (x, y, z and yaw of its reference "
                             f"point), got {self.dims}")
        _vector_field(self, "center", 2)
        object.__setattr__(self, "radius", positive_number(self.radius, "radius"))
        if self.axial_range is not None:
            low, high = _vector_field(self, "axial_range", 2)
            if not low < high:
                raise ValueError(f"axial_range[1]: must exceed axial_range[0] = {low!r}")
        for name in ("spheres", "capsules"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
                raise ValueError(f"{name}: expected a list of parts, got {value!r}")
        spheres = []
        for i, item in enumerate(self.spheres):
            offset, part_radius = _part_fields(item, f"spheres[{i}]", ("offset", "radius"))
            spheres.append((_part_offset(offset, f"spheres[{i}].offset"),
                            non_negative_number(part_radius, f"spheres[{i}].radius")))
        capsules = []
        for i, item in enumerate(self.capsules):
            start, end, part_radius = _part_fields(item, f"capsules[{i}]",
                                                   ("start", "end", "radius"))
            start = _part_offset(start, f"capsules[{i}].start")
            end = _part_offset(end, f"capsules[{i}].end")
            if end[2] != start[2]:
                raise ValueError(f"capsules[{i}].end[2]: must equal start[2] = {start[2]!r} "
                                 "(a capsule is horizontal in the body frame)")
            if end[:2] == start[:2]:
                raise ValueError(f"capsules[{i}].end: must differ from start (else a sphere)")
            capsules.append((start, end,
                             non_negative_number(part_radius, f"capsules[{i}].radius")))
        if not spheres and not capsules:
            raise ValueError("spheres: the body needs at least one sphere or capsule")
        object.__setattr__(self, "spheres", tuple(spheres))
        object.__setattr__(self, "capsules", tuple(capsules))

    @property
    def pillar(self) -> Cylinder:
        """The cylinder itself, over the points' ``x, y`` (and ``z`` with ``axial_range``)."""
        states = ("x", "y", "z") if self.axial_range is not None else ("x", "y")
        return Cylinder(states=states, center=self.center, radius=self.radius,
                        axial_range=self.axial_range)

    @property
    def reaches(self) -> np.ndarray:
        """(J,) each part's largest horizontal offset (spheres first, then capsules)."""
        spheres = [math.hypot(o[0], o[1]) for o, _ in self.spheres]
        capsules = [max(math.hypot(a[0], a[1]), math.hypot(b[0], b[1]))
                    for a, b, _ in self.capsules]
        return np.array(spheres + capsules)

    def _nearest_points(self, coordinates: Sequence[np.ndarray]) -> list[tuple[np.ndarray, ...]]:
        """Per part the point nearest the cylinder ``(px, py, pz)``, its rotated offset from the
        reference point ``(wx, wy)`` and the part's radius."""
        x, y, z, yaw = (np.asarray(c, dtype=float) for c in coordinates)
        cos, sin = np.cos(yaw), np.sin(yaw)
        out = []
        for offset, part_radius in self.spheres:
            wx, wy = cos * offset[0] - sin * offset[1], sin * offset[0] + cos * offset[1]
            out.append((x + wx, y + wy, z + offset[2], wx, wy, part_radius))
        for start, end, part_radius in self.capsules:
            ax, ay = cos * start[0] - sin * start[1], sin * start[0] + cos * start[1]
            dx, dy = end[0] - start[0], end[1] - start[1]
            ex, ey = cos * dx - sin * dy, sin * dx + cos * dy  # rotated segment, |e| = |d|
            # the segment point nearest the axis, in the horizontal plane
            along = ((self.center[0] - x - ax) * ex + (self.center[1] - y - ay) * ey) \
                / (dx * dx + dy * dy)
            along = np.clip(along, 0.0, 1.0)
            wx, wy = ax + along * ex, ay + along * ey
            out.append((x + wx, y + wy, z + start[2], wx, wy, part_radius))
        return out

    def _point_distance(self, px: np.ndarray, py: np.ndarray, pz: np.ndarray) -> np.ndarray:
        pillar = self.pillar
        return pillar.signed_distance_of([px, py, pz] if self.axial_range is not None
                                         else [px, py])

    def part_clearances(self, coordinates: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Each part's exact clearance to the cylinder.

        Parameters
        ----------
        coordinates : sequence of 4 np.ndarray, all of one shape
            ``x``, ``y``, ``z`` [m] of the body's reference point and its yaw ``psi`` [rad].

        Returns
        -------
        list of J np.ndarray, the shape of the coordinates
            The clearance of each part [m] (spheres first, then capsules): <= 0 touching.
        """
        return [self._point_distance(px, py, pz) - r
                for px, py, pz, _, _, r in self._nearest_points(coordinates)]

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """The least clearance over the body's parts (:meth:`part_clearances`), exact in sign.

        Parameters
        ----------
        coordinates : sequence of 4 np.ndarray, all of one shape
            ``x``, ``y``, ``z`` [m] of the body's reference point and its yaw ``psi`` [rad].

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance [m]: <= 0 where a part meets the cylinder (unsafe).
        """
        parts = self.part_clearances(coordinates)
        out = parts[0]
        for part in parts[1:]:
            out = np.minimum(out, part)
        return out

    def _point_gradients(self, points: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per part the gradient (P, 3) of the cylinder's distance at its nearest point and the
        rotated offset (P, 2) of that point."""
        coordinates = [points[:, i] for i in range(4)]
        pillar = self.pillar
        out = []
        for px, py, pz, wx, wy, _ in self._nearest_points(coordinates):
            if self.axial_range is not None:
                grad = pillar.signed_distance_gradient(np.column_stack([px, py, pz]))
            else:
                grad = np.column_stack([pillar.signed_distance_gradient(
                    np.column_stack([px, py])), np.zeros(len(px))])
            out.append((grad, np.column_stack([wx, wy])))
        return out

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """Gradient with respect to ``(x, y, z, psi)`` of the part with the least clearance.

        ``d/dq = grad sd`` and ``d/dpsi = grad sd . (e_z x R_z(psi) o)`` at its nearest point (the
        nearest point of a capsule moves along it, which leaves the first-order change unchanged).

        Parameters
        ----------
        points : np.ndarray, shape (P, 4)
            States ``(x, y, z, psi)`` of the body's reference point [m, m, m, rad].

        Returns
        -------
        np.ndarray, shape (P, 4)
            The gradient [1, 1, 1, m/rad].
        """
        points = np.asarray(points, dtype=float)
        parts = self.part_clearances([points[:, i] for i in range(4)])
        binding = np.argmin(np.stack(parts, axis=1), axis=1)
        grad = np.zeros((len(points), 4))
        for j, (point_grad, rotated) in enumerate(self._point_gradients(points)):
            rows = binding == j
            grad[rows, :3] = point_grad[rows]
            grad[rows, 3] = (-point_grad[rows, 0] * rotated[rows, 1]
                             + point_grad[rows, 1] * rotated[rows, 0])
        return grad

    def touching_translation(self, offset: np.ndarray, part: int) -> np.ndarray:
        """The translation after which one part of the body touches the cylinder.

        ``-c grad sd`` at the part's nearest point, ``c`` its clearance.

        Parameters
        ----------
        offset : np.ndarray, shape (4,)
            The body's state ``(x, y, z, psi)`` [m, m, m, rad].
        part : int
            Index of the part (spheres first, then capsules).

        Returns
        -------
        np.ndarray, shape (3,)
            The translation [m].
        """
        offset = np.asarray(offset, dtype=float)[None, :]
        clearance = self.part_clearances([offset[:, i] for i in range(4)])[part][0]
        point_grad, _ = self._point_gradients(offset)[part]
        return -float(clearance) * point_grad[0]

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedBody(jac, self.part_clearances, self.reaches, self.touching_translation)

    def to_json(self) -> dict[str, Any]:
        """The body and cylinder as a JSON object (``center``, ``radius``, ``axial_range`` when set,
        ``spheres``, ``capsules``).

        Returns
        -------
        dict of str to Any
            ``type``, ``states``, ``name`` and ``clearance`` when set, and this kind's fields, as
            plain JSON values (:func:`parse_unsafe_sets` reads it back).
        """
        data = {**super().to_json(), "center": list(self.center), "radius": self.radius}
        if self.axial_range is not None:
            data["axial_range"] = list(self.axial_range)
        data["spheres"] = [{"offset": list(o), "radius": r} for o, r in self.spheres]
        data["capsules"] = [{"start": list(a), "end": list(b), "radius": r}
                            for a, b, r in self.capsules]
        return data


@dataclass(frozen=True)
class HalfSpace(UnsafeSet):
    """``normal . z >= offset`` is unsafe.

    The fields of :class:`UnsafeSet` (``states``, ``name``, ``clearance``) come first.

    Attributes
    ----------
    normal : tuple of float
        The normal (m,), not all zeros; need not be a unit vector.
    offset : float
        The threshold on ``normal . z``.

    Raises
    ------
    ValueError
        If ``normal`` is not m finite numbers or is all zeros, or ``offset`` is not finite.
    """

    normal: tuple[float, ...] = ()
    offset: float = 0.0
    kind: ClassVar[str] = "half_space"

    def __post_init__(self) -> None:
        super().__post_init__()
        normal = _vector_field(self, "normal", self.dims)
        if not any(normal):
            raise ValueError("normal: must not be all zeros")
        object.__setattr__(self, "offset", finite_number(self.offset, "offset"))

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """``(offset - normal . z) / ||normal||``, the Euclidean distance to the boundary plane.

        Parameters
        ----------
        coordinates : sequence of m np.ndarray, all of one shape
            The set's m coordinates ``z``, each as its own array (in the order of ``states``).

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """
        projection = sum(n * c for n, c in zip(self.normal, coordinates, strict=True))
        return (self.offset - projection) / float(np.linalg.norm(self.normal))

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """``-normal / ||normal||`` at every point.

        Parameters
        ----------
        points : np.ndarray, shape (P, m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (P, m)
            The gradient of :meth:`signed_distance` at each point.
        """
        normal = np.asarray(self.normal)
        return np.broadcast_to(-normal / np.linalg.norm(normal), np.shape(points)).copy()

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedHalfSpaces(jac, np.asarray(self.normal)[None, :],
                                   np.array([self.offset]))

    def to_json(self) -> dict[str, Any]:
        """The half-space as a JSON object (``normal``, ``offset``).

        Returns
        -------
        dict of str to Any
            ``type``, ``states``, ``name`` and ``clearance`` when set, and this kind's fields, as
            plain JSON values (:func:`parse_unsafe_sets` reads it back).
        """
        return {**super().to_json(), "normal": list(self.normal), "offset": self.offset}


@dataclass(frozen=True)
class Bounds(UnsafeSet):
    """Outside ``lower <= z <= upper`` is unsafe; ``-inf``/``inf``: no bound.

    A union of half-spaces ``z_i >= upper_i`` and ``z_i <= lower_i``; the boundary is unsafe.

    The fields of :class:`UnsafeSet` (``states``, ``name``, ``clearance``) come first.

    Attributes
    ----------
    lower : tuple of float
        Lower bounds (m,), finite or ``-inf``; None (JSON ``null``) reads as ``-inf``.
    upper : tuple of float
        Upper bounds (m,), finite or ``inf``; None (JSON ``null``) reads as ``inf``. Each
        above its lower bound.

    In JSON (:meth:`to_json`, :func:`parse_unsafe_sets`) ``null`` means "no bound on that
    side", ``-inf`` in ``lower`` and ``inf`` in ``upper``, in both directions, so that a round
    trip gives the same set back.

    Raises
    ------
    ValueError
        If a bound is NaN or not a number, a lower bound is ``+inf``, an upper bound is
        ``-inf``, an upper bound does not exceed its lower one, or every bound is infinite.
    """

    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    kind: ClassVar[str] = "bounds"

    def __post_init__(self) -> None:
        super().__post_init__()
        lower = _vector_field(self, "lower", self.dims, unbounded=-math.inf)
        upper = _vector_field(self, "upper", self.dims, unbounded=math.inf)
        for i, (low, high) in enumerate(zip(lower, upper, strict=True)):
            if low == math.inf:
                raise ValueError(f"lower[{i}]: must not be +inf")
            if high == -math.inf:
                raise ValueError(f"upper[{i}]: must not be -inf")
            if not low < high:
                raise ValueError(f"upper[{i}]: must exceed lower[{i}] = {low!r}, got {high!r}")
        if all(math.isinf(v) for v in lower + upper):
            raise ValueError("lower: every bound is infinite; the set would be empty")

    def _half_spaces(self) -> tuple[np.ndarray, np.ndarray]:
        normals, offsets = [], []
        for i, (low, high) in enumerate(zip(self.lower, self.upper, strict=True)):
            if math.isfinite(high):
                normals.append(np.eye(self.dims)[i])
                offsets.append(high)
            if math.isfinite(low):
                normals.append(-np.eye(self.dims)[i])
                offsets.append(-low)
        return np.array(normals), np.array(offsets)

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """Room to the nearest bound where all hold; minus the violations' norm where one breaks.

        Parameters
        ----------
        coordinates : sequence of m np.ndarray, all of one shape
            The set's m coordinates ``z``, each as its own array (in the order of ``states``).

        Returns
        -------
        np.ndarray, the shape of the coordinates
            The signed distance, in the set's units: <= 0 inside (unsafe).
        """
        # room to each bound, < 0 where it is broken (inf for a missing bound)
        rooms = [np.minimum(c - low, high - c)
                 for c, low, high in zip(coordinates, self.lower, self.upper, strict=True)]
        smallest = rooms[0]
        for room in rooms[1:]:
            smallest = np.minimum(smallest, room)
        broken = np.sqrt(_sum_of_squares(np.minimum(room, 0.0) for room in rooms))
        return np.where(smallest > 0, smallest, -broken)

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """Where every bound holds, the unit vector away from the nearest bound; where one breaks,
        the gradient of minus the violations' norm.

        Parameters
        ----------
        points : np.ndarray, shape (P, m)
            Points ``z`` of the projection.

        Returns
        -------
        np.ndarray, shape (P, m)
            The gradient of :meth:`signed_distance` at each point.
        """
        points = np.asarray(points, dtype=float)
        lower, upper = np.asarray(self.lower), np.asarray(self.upper)
        to_low, to_high = points - lower, upper - points
        room = np.minimum(to_low, to_high)
        direction = np.where(to_low <= to_high, 1.0, -1.0)  # d(room)/dz per coordinate
        grad = np.zeros_like(points)
        safe = np.min(room, axis=1) > 0
        rows = np.arange(len(points))
        nearest = np.argmin(room, axis=1)
        grad[rows[safe], nearest[safe]] = direction[rows[safe], nearest[safe]]
        # sdf = -||min(room, 0)|| where a bound is broken
        broken = np.minimum(room, 0.0)
        norm = np.linalg.norm(broken, axis=1, keepdims=True)
        grad_broken = -direction * broken / np.maximum(norm, 1e-12)
        grad[~safe] = grad_broken[~safe]
        return grad

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        normals, offsets = self._half_spaces()
        return _PreparedHalfSpaces(jac, normals, offsets)

    def to_json(self) -> dict[str, Any]:
        """The bounds as a JSON object (``lower``, ``upper``; an infinite bound, ``-inf`` in
        ``lower`` or ``inf`` in ``upper``, as ``null``, which parsing reads back as that bound).

        Returns
        -------
        dict of str to Any
            ``type``, ``states``, ``name`` and ``clearance`` when set, and this kind's fields, as
            plain JSON values (:func:`parse_unsafe_sets` reads it back).
        """
        def plain(values: tuple[float, ...]) -> list[float | None]:
            return [None if math.isinf(v) else v for v in values]

        return {**super().to_json(), "lower": plain(self.lower), "upper": plain(self.upper)}


UNSAFE_SET_KINDS: dict[str, type[UnsafeSet]] = {
    cls.kind: cls for cls in (Ball, Box, Cylinder, BodyCylinder, HalfSpace, Bounds)
}

_FIELDS = {
    "ball": ("center", "radius", "unsafe"),
    "box": ("lower", "upper"),
    "cylinder": ("center", "radius", "axial_range"),
    "body_cylinder": ("center", "radius", "axial_range", "spheres", "capsules"),
    "half_space": ("normal", "offset"),
    "bounds": ("lower", "upper"),
}
_REQUIRED = {
    "ball": ("center", "radius"),
    "box": ("lower", "upper"),
    "cylinder": ("center", "radius"),
    "body_cylinder": ("center", "radius"),
    "half_space": ("normal", "offset"),
    "bounds": ("lower", "upper"),
}


def parse_unsafe_sets(
    data: Any, state_names: Sequence[str] | None = None, source: str = "unsafe_sets"
) -> list[UnsafeSet]:
    """Unsafe sets from parsed JSON/TOML.

    Parameters
    ----------
    data : list of dict, or dict
        A list of objects, or an object with the one key ``"unsafe_sets"`` holding that list.
        Each object has ``type`` (``ball``, ``box``, ``cylinder``, ``body_cylinder``,
        ``half_space``, ``bounds``), ``states`` and the fields of its kind (see the classes);
        ``name`` (default ``<type>-<index>``) and ``clearance`` are optional.
    state_names : sequence of str, optional
        The scenario's state variables; when given, every state name is checked.
    source : str
        Prefix of error messages (a file name, a config field).

    Returns
    -------
    list of UnsafeSet
        The sets, in order; their labels are unique.

    Raises
    ------
    ValueError
        Naming the field, e.g. ``unsafe_sets[0].radius: must be > 0, got -1.0``: an unknown
        or missing field or type, a bad value, an unknown state, or a label used twice.
    """
    if isinstance(data, Mapping):
        unknown = set(data) - {"unsafe_sets"}
        if unknown:
            raise ValueError(f"{source}: unknown field '{sorted(unknown)[0]}'")
        if "unsafe_sets" not in data:
            raise ValueError(f"{source}: missing field 'unsafe_sets'")
        data, source = data["unsafe_sets"], f"{source}.unsafe_sets"
    if isinstance(data, (str, bytes)) or not isinstance(data, Sequence):
        raise ValueError(f"{source}: expected a list of unsafe sets, got {data!r}")
    sets: list[UnsafeSet] = []
    for index, item in enumerate(data):
        where = f"{source}[{index}]"
        if not isinstance(item, Mapping):
            raise ValueError(f"{where}: expected an object with 'type' and 'states'")
        kind = item.get("type")
        if kind not in UNSAFE_SET_KINDS:
            raise ValueError(
                f"{where}.type: expected one of {', '.join(UNSAFE_SET_KINDS)}, got {kind!r}"
            )
        allowed = {"type", "states", "name", "clearance", *_FIELDS[kind]}
        unknown = set(item) - allowed
        if unknown:
            raise ValueError(
                f"{where}: unknown field '{sorted(unknown)[0]}' for a {kind} "
                f"(known: {', '.join(sorted(allowed))})"
            )
        for name in ("states", *_REQUIRED[kind]):
            if name not in item:
                raise ValueError(f"{where}.{name}: missing")
        states = item["states"]
        if isinstance(states, (list, tuple)):
            states = tuple(states)
        kwargs = {k: (tuple(v) if isinstance(v, list) else v)
                  for k, v in item.items() if k != "type"}
        kwargs["states"] = states
        kwargs.setdefault("name", f"{kind}-{index}")
        try:
            unsafe_set = UNSAFE_SET_KINDS[kind](**kwargs)
        except ValueError as error:
            raise ValueError(f"{where}.{error}") from None
        except TypeError as error:
            raise ValueError(f"{where}: {error}") from None
        if state_names is not None:
            resolve_states(unsafe_set.states, state_names, f"{where}.states")
        sets.append(unsafe_set)
    names = [s.label for s in sets]
    for index, name in enumerate(names):
        if names.index(name) != index:
            raise ValueError(f"{source}[{index}].name: {name!r} is used twice")
    return sets


def unsafe_sets_to_json(unsafe_sets: Sequence[UnsafeSet]) -> dict[str, Any]:
    """The JSON object that :func:`parse_unsafe_sets` reads back.

    Parameters
    ----------
    unsafe_sets : sequence of UnsafeSet
        The sets.

    Returns
    -------
    dict of str to Any
        ``{"unsafe_sets": [set.to_json(), ...]}``.
    """
    return {"unsafe_sets": [s.to_json() for s in unsafe_sets]}
