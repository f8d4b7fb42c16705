"""Safety criterion in style space (thesis 4.1): which style vectors make the motion unsafe.

Unsafe sets
-----------
An unsafe set lives in a *projection* of the state: a named subset of the state variables and of
their velocities (``"x"``, ``"y"``, ``"x_dot"`` ...; ``<name>_dot`` is the velocity of ``<name>``).
Five kinds, each a frozen dataclass validated when built (:func:`parse_unsafe_sets` reads them from
parsed JSON/TOML; errors name the field, ``unsafe_sets[1].radius: must be > 0, got -0.1``):

* :class:`Ball` — ``||z - c|| <= r`` (``unsafe="inside"``), or its outside ``||z - c|| >= r``
  (``unsafe="outside"``: a workspace to stay in, a speed limit on velocities);
* :class:`Box` — axis-aligned, ``lower <= z <= upper``;
* :class:`Cylinder` — a disk over the first two states, optionally times an interval
  ``axial_range`` of a third one (a vertical cylinder obstacle over ``x, y, z``);
* :class:`HalfSpace` — ``normal . z >= offset`` (a ceiling, a wall);
* :class:`Bounds` — the outside of ``[lower, upper]`` per variable (joint or speed limits),
  a union of half-spaces; a bound may be infinite (none on that side).

Every set is closed: its boundary counts as unsafe.

Exact safety of a style vector
------------------------------
With the closed form of :mod:`pdmp._rollout` the projected state at step ``t`` is affine in the
style vector ``s`` (L,):

.. math::

    z_t(s) = \\Theta \\bar q_t = A_t s + b_t, \\qquad A_t = \\Theta \\Phi_t \\; (m \\times L),
    \\quad b_t = \\Theta \\Psi_t(q_0, g)

(``Theta`` picks the projected positions and velocities). The motion of ``s`` is unsafe exactly
when ``z_t(s)`` lies in a set for some sampled step ``t`` of the closed form (the primitive's output
grid, the samples a robot receives): :meth:`SafetyCriterion.evaluate` computes all ``z_t`` of
many styles with one matrix product per set and tests membership, naming the unsafe steps.

The unsafe region in style space is the union over ``t`` of the preimages
``{s : A_t s + b_t in U}``. For a convex ``U`` (ball inside, box, cylinder, half-space) each
preimage is convex; bounds are a union of half-spaces, so their preimages are unions of half-spaces.
A ball's outside is not convex and is handled exactly as it stands (below), not approximated.

Safety margin
-------------
The margin of a safe style ``s0`` is the smallest change of ``s`` that makes its motion unsafe,

.. math::

    d(s_0) = \\min_t \\min_s \\{ \\|s - s_0\\| : A_t s + b_t \\in U \\},

0 for an unsafe style. With ``z0 = A_t s0 + b_t`` and ``Delta = s - s0`` each step's problem is
solved exactly:

* half-space ``n.z >= c``: ``(c - n.z0) / ||A_t^T n||`` (projection onto a half-space);
  bounds: the least of these over the finite bounds;
* ball inside, a second-order cone: by the Lagrange conditions ``Delta = -mu A^T z`` with
  ``z = (I + mu A A^T)^-1 z0`` and ``mu >= 0`` the root of the secular equation
  ``||z(mu) - c|| = r``, written in the eigenbasis of ``A_t A_t^T`` (m x m) and found by bisection
  on a proven bracket: exact to round-off, no polyhedral approximation;
* ball outside (non-convex): one quadratic constraint, so the S-lemma applies and the same
  conditions hold with ``Delta = +nu A^T z``, ``nu in [0, 1 / sigma_max^2)`` (the trust-region
  "hard case" — an offset orthogonal to the top singular direction — is handled);
* cylinder (disk x slab): if the disk's projection meets the slab it is the optimum; else the
  optimum lies on the face that projection crosses (convexity), and is the disk's projection
  inside that hyperplane, again a secular equation;
* box: a QP with ``2 m`` linear inequalities. For ``m <= 3`` and a well-conditioned ``A_t A_t^T``
  it is solved exactly in ``z`` by enumerating the box's ``3^m`` faces (vectorized); otherwise by
  proxsuite through qpsolvers (with active-set polishing to round-off).

Speed: ``Phi`` is block diagonal (variable n depends on its own styles only); the positions and
velocities any set needs are computed once per block of styles by one dense product and shared by
the sets; signed distances and the secular iterations work on per-coordinate arrays. The margin is
solved only for styles that are safe (an unsafe style's margin is 0). Per step a cheap lower bound
(the distance to the tangent half-space of the ball at its point nearest ``z0``; ``gap /
sigma_max`` for a ball's outside; one violated face of a box) orders the steps; they are solved
exactly in rounds of growing size in that order, and after each round every step whose bound is
not below the best exact distance so far is dropped; it cannot hold the minimum. For half-spaces
and bounds the bound is the exact distance itself. All of it is vectorized over styles and steps.

The thesis's QP (eq. 4.9)
-------------------------
:func:`nearest_style_to_state` finds the style whose motion comes nearest a given unsafe state
``q_us``: ``J = 1/2 s^T H s + h^T s`` with ``H = 2 Phi^T Theta^T Theta Phi`` and
``h = 2 Phi^T Theta^T (Psi - q_us)``, summed over the chosen steps, solved by proxsuite.
"""

from __future__ import annotations

import abc
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pdmp._checks import as_matrix, as_vector
from pdmp._rollout import ClosedForm

if TYPE_CHECKING:
    from pdmp._primitive import GeneralizedPrimitive

__all__ = [
    "VELOCITY_SUFFIX",
    "UnsafeSet",
    "Ball",
    "Box",
    "Cylinder",
    "HalfSpace",
    "Bounds",
    "UNSAFE_SET_KINDS",
    "parse_unsafe_sets",
    "unsafe_sets_to_json",
    "resolve_states",
    "SafetyResult",
    "StyleSafety",
    "StyleMargin",
    "SafetyCriterion",
    "PrimitiveSafety",
    "preimage_distance",
    "NearestStyle",
    "nearest_style_to_state",
    "trajectory_signed_distances",
]

#: ``"<name>_dot"`` names the velocity of state variable ``<name>``.
VELOCITY_SUFFIX = "_dot"

_NEWTON_STEPS = 60
_EIGEN_FLOOR = 1e-12  # eigenvalues of A A^T below this share of the largest count as zero


# ----------------------------------------------------------------------------- validation helpers
def _numbers(values: Any, where: str, length: int | None = None,
             allow_infinite: bool = False) -> tuple[float, ...]:
    """A tuple of finite floats (or +-inf / None as inf when ``allow_infinite``)."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray):
        raise ValueError(f"{where}: expected a list of numbers, got {values!r}")
    out = []
    for i, value in enumerate(values):
        out.append(_number(value, f"{where}[{i}]", allow_infinite))
    if length is not None and len(out) != length:
        raise ValueError(f"{where}: expected {length} values (one per state), got {len(out)}")
    return tuple(out)


def _number(value: Any, where: str, allow_infinite: bool = False) -> float:
    if value is None and allow_infinite:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if math.isnan(value):
        raise ValueError(f"{where}: must be a number, got NaN")
    if math.isinf(value) and not allow_infinite:
        raise ValueError(f"{where}: must be finite, got {value!r}")
    return value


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
    states : m names, each a state variable or ``<name>_dot``.
    state_names : the N state variables of the scenario, in order.

    Returns
    -------
    columns : (m,) int, the state variable of each projected coordinate.
    is_velocity : (m,) bool.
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

    Parameters
    ----------
    states : m state names (``"x"``, ``"x_dot"``); the set's coordinates ``z`` (m,).
    name : label used in reports (defaults to the kind and index when parsed).
    clearance : how far a demonstration generator keeps from this set, in the set's units (m,
        m/s, rad); None: the scenario's ``generator_clearance``. Not part of the set itself.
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
            clearance = _number(self.clearance, "clearance")
            if clearance < 0:
                raise ValueError(f"clearance: must be >= 0, got {clearance!r}")
            object.__setattr__(self, "clearance", clearance)

    @property
    def dims(self) -> int:
        """m, the number of projected coordinates."""
        return len(self.states)

    @property
    def label(self) -> str:
        return self.name or self.kind

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) of points (..., m) to the set: <= 0 inside (unsafe)."""
        points = np.asarray(points, dtype=float)
        return self.signed_distance_of([points[..., i] for i in range(self.dims)])

    @abc.abstractmethod
    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        """:meth:`signed_distance` from the m coordinates as separate arrays of one shape (fast:
        no reduction over a short trailing axis)."""

    @abc.abstractmethod
    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        """Gradient (P, m) of :meth:`signed_distance` at points (P, m) (a sub-gradient on kinks)."""

    @abc.abstractmethod
    def _prepare(self, jac: np.ndarray) -> _Prepared:
        """Style-independent data for the margin at every step, from ``A_t`` (T, m, L)."""

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Bool (...,): points (..., m) inside the closed set."""
        return self.signed_distance(points) <= 0.0

    def to_json(self) -> dict[str, Any]:
        data: dict[str, Any] = {"type": self.kind, "states": list(self.states)}
        if self.name:
            data["name"] = self.name
        if self.clearance is not None:
            data["clearance"] = self.clearance
        return data


def _vector_field(instance: Any, name: str, length: int | None,
                  allow_infinite: bool = False) -> tuple[float, ...]:
    values = _numbers(getattr(instance, name), name, length, allow_infinite)
    object.__setattr__(instance, name, values)
    return values


@dataclass(frozen=True)
class Ball(UnsafeSet):
    """``||z - center|| <= radius`` is unsafe (``unsafe="inside"``), or ``>= radius``."""

    center: tuple[float, ...] = ()
    radius: float = 0.0
    unsafe: str = "inside"
    kind: ClassVar[str] = "ball"

    def __post_init__(self) -> None:
        super().__post_init__()
        _vector_field(self, "center", self.dims)
        radius = _number(self.radius, "radius")
        if radius <= 0:
            raise ValueError(f"radius: must be > 0, got {radius!r}")
        object.__setattr__(self, "radius", radius)
        if self.unsafe not in ("inside", "outside"):
            raise ValueError(f"unsafe: expected 'inside' or 'outside', got {self.unsafe!r}")

    @property
    def inside(self) -> bool:
        return self.unsafe == "inside"

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        dist = np.sqrt(_sum_of_squares(c - m for c, m in zip(coordinates, self.center,
                                                              strict=True)))
        return dist - self.radius if self.inside else self.radius - dist

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        offset = np.asarray(points, dtype=float) - np.asarray(self.center)
        norm = np.linalg.norm(offset, axis=-1, keepdims=True)
        unit = offset / np.maximum(norm, 1e-12)
        return unit if self.inside else -unit

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedBall(jac, np.asarray(self.center), self.radius, self.inside)

    def to_json(self) -> dict[str, Any]:
        return {**super().to_json(), "center": list(self.center), "radius": self.radius,
                "unsafe": self.unsafe}


def _sum_of_squares(values: Any) -> np.ndarray:
    total = None
    for value in values:
        total = value * value if total is None else total + value * value
    return total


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
    """Axis-aligned box ``lower <= z <= upper`` (each (m,), finite, ``lower < upper``)."""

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
        return _rectangle_of([np.abs(c - 0.5 * (low + high)) - 0.5 * (high - low)
                              for c, low, high in zip(coordinates, self.lower, self.upper,
                                                      strict=True)])

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        return _box_gradient(points, np.asarray(self.lower), np.asarray(self.upper))

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedBox(jac, np.asarray(self.lower), np.asarray(self.upper))

    def to_json(self) -> dict[str, Any]:
        return {**super().to_json(), "lower": list(self.lower), "upper": list(self.upper)}


@dataclass(frozen=True)
class Cylinder(UnsafeSet):
    """Disk ``||z[:2] - center|| <= radius``, times ``axial_range[0] <= z[2] <= axial_range[1]``.

    ``states`` has 2 names (an infinite cylinder: a disk in the plane) or 3 (the third is the axis;
    ``axial_range`` is then required, finite, increasing).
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
        radius = _number(self.radius, "radius")
        if radius <= 0:
            raise ValueError(f"radius: must be > 0, got {radius!r}")
        object.__setattr__(self, "radius", radius)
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
        radial = np.sqrt((coordinates[0] - self.center[0]) ** 2
                         + (coordinates[1] - self.center[1]) ** 2) - self.radius
        if self.dims == 2:
            return radial
        low, high = self.axial_range
        return _rectangle_of([radial, np.abs(coordinates[2] - 0.5 * (low + high))
                              - 0.5 * (high - low)])

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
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
        data = {**super().to_json(), "center": list(self.center), "radius": self.radius}
        if self.axial_range is not None:
            data["axial_range"] = list(self.axial_range)
        return data


@dataclass(frozen=True)
class HalfSpace(UnsafeSet):
    """``normal . z >= offset`` is unsafe (``normal`` (m,) nonzero)."""

    normal: tuple[float, ...] = ()
    offset: float = 0.0
    kind: ClassVar[str] = "half_space"

    def __post_init__(self) -> None:
        super().__post_init__()
        normal = _vector_field(self, "normal", self.dims)
        if not any(normal):
            raise ValueError("normal: must not be all zeros")
        object.__setattr__(self, "offset", _number(self.offset, "offset"))

    def signed_distance_of(self, coordinates: Sequence[np.ndarray]) -> np.ndarray:
        projection = sum(n * c for n, c in zip(self.normal, coordinates, strict=True))
        return (self.offset - projection) / float(np.linalg.norm(self.normal))

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
        normal = np.asarray(self.normal)
        return np.broadcast_to(-normal / np.linalg.norm(normal), np.shape(points)).copy()

    def _prepare(self, jac: np.ndarray) -> _Prepared:
        return _PreparedHalfSpaces(jac, np.asarray(self.normal)[None, :],
                                   np.array([self.offset]))

    def to_json(self) -> dict[str, Any]:
        return {**super().to_json(), "normal": list(self.normal), "offset": self.offset}


@dataclass(frozen=True)
class Bounds(UnsafeSet):
    """Outside ``lower <= z <= upper`` is unsafe; ``-inf``/``inf`` (or JSON ``null``): no bound.

    A union of half-spaces ``z_i >= upper_i`` and ``z_i <= lower_i``; the boundary is unsafe.
    """

    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    kind: ClassVar[str] = "bounds"

    def __post_init__(self) -> None:
        super().__post_init__()
        lower = _vector_field(self, "lower", self.dims, allow_infinite=True)
        upper = _vector_field(self, "upper", self.dims, allow_infinite=True)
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
        # room to each bound, < 0 where it is broken (inf for a missing bound)
        rooms = [np.minimum(c - low, high - c)
                 for c, low, high in zip(coordinates, self.lower, self.upper, strict=True)]
        smallest = rooms[0]
        for room in rooms[1:]:
            smallest = np.minimum(smallest, room)
        broken = np.sqrt(_sum_of_squares(np.minimum(room, 0.0) for room in rooms))
        return np.where(smallest > 0, smallest, -broken)

    def signed_distance_gradient(self, points: np.ndarray) -> np.ndarray:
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
        def plain(values: tuple[float, ...]) -> list[float | None]:
            return [None if math.isinf(v) else v for v in values]

        return {**super().to_json(), "lower": plain(self.lower), "upper": plain(self.upper)}


UNSAFE_SET_KINDS: dict[str, type[UnsafeSet]] = {
    cls.kind: cls for cls in (Ball, Box, Cylinder, HalfSpace, Bounds)
}

_FIELDS = {
    "ball": ("center", "radius", "unsafe"),
    "box": ("lower", "upper"),
    "cylinder": ("center", "radius", "axial_range"),
    "half_space": ("normal", "offset"),
    "bounds": ("lower", "upper"),
}
_REQUIRED = {
    "ball": ("center", "radius"),
    "box": ("lower", "upper"),
    "cylinder": ("center", "radius"),
    "half_space": ("normal", "offset"),
    "bounds": ("lower", "upper"),
}


def parse_unsafe_sets(
    data: Any, state_names: Sequence[str] | None = None, source: str = "unsafe_sets"
) -> list[UnsafeSet]:
    """Unsafe sets from parsed JSON/TOML.

    Parameters
    ----------
    data : a list of objects, or an object with key ``"unsafe_sets"`` holding that list. Each
        object has ``type`` (``ball``, ``box``, ``cylinder``, ``half_space``, ``bounds``),
        ``states`` and the fields of its kind (see the classes); ``name`` is optional.
    state_names : the scenario's state variables; when given, every state name is checked.
    source : prefix of error messages (a file name, a config field).

    Raises
    ------
    ValueError naming the field, e.g. ``unsafe_sets[0].radius: must be > 0, got -1.0``.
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
    """The JSON object (``{"unsafe_sets": [...]}``) that :func:`parse_unsafe_sets` reads back."""
    return {"unsafe_sets": [s.to_json() for s in unsafe_sets]}


# ----------------------------------------------------------------------------- exact step solvers
class _Prepared(abc.ABC):
    """Per-step data of one set for the margin; ``offsets`` below are ``z0`` (P, m)."""

    #: the lower bounds are the exact per-step distances (no exact pass needed)
    exact_bounds = False

    @abc.abstractmethod
    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        """A lower bound (B, T) on each step's distance, from ``z0`` (B, T, m); cheap."""

    @abc.abstractmethod
    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Exact distances (P,) for pairs of ``z0`` (P, m) and step indices (P,)."""

    @abc.abstractmethod
    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        """The style change (L,) of the nearest unsafe style at one step."""


def _eigen(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (T, m) (small ones set to 0) and eigenvectors (T, m, m) of ``A_t A_t^T``."""
    gram = np.einsum("tml,tnl->tmn", jac, jac)
    values, vectors = np.linalg.eigh(gram)
    scale = max(float(values.max(initial=0.0)), 1e-300)
    values = np.where(values > _EIGEN_FLOOR * scale, values, 0.0)
    return values, vectors


def _safeguarded_newton(
    phi: Any, low: np.ndarray, high: np.ndarray, start: np.ndarray, increasing: bool,
    tolerance: float,
) -> np.ndarray:
    """Root (P,) of a monotone ``phi`` on brackets ``[low, high]`` by Newton with bisection.

    ``phi(x, rows)`` returns the value and derivative at ``x`` for the rows ``rows``; a Newton step
    that leaves the bracket is replaced by the bracket's geometric mean (``high / 16`` while
    ``low = 0``), so the bracket always shrinks and convergence is quadratic near the root (the
    secular functions here are smooth and nearly linear there). ``low >= 0`` is required. A row
    stops when ``|phi| <= tolerance`` or its step is at round-off.
    """
    out = start.copy()
    rows = np.arange(len(out))  # rows still iterating, with their x and bracket compacted
    x, low, high = start.copy(), low.copy(), high.copy()
    for _ in range(_NEWTON_STEPS):
        value, slope = phi(x, rows)
        # a bracket collapsing onto the root would push the next step off it: stop there
        going = np.abs(value) > tolerance
        below = (value < 0) if increasing else (value > 0)
        low = np.where(below, x, low)
        high = np.where(below, high, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = x - value / slope
        inside = (step > low) & (step < high) & np.isfinite(step)
        # fallback: bisect in log scale (roots span many decades), from 0 by shrinking the top
        fallback = np.where(low > 0, np.sqrt(low * high), high / 16.0)
        new = np.where(inside, step, fallback)
        # ||z||^-1 is linear in the multiplier for one component: a few steps suffice
        going &= np.abs(new - x) > 1e-13 * np.maximum(np.abs(new), 1e-300)
        out[rows] = np.where(np.abs(value) > tolerance, new, x)
        rows, x, low, high = rows[going], new[going], low[going], high[going]
        if len(rows) == 0:
            break
    return out


def _secular_inside(w: np.ndarray, lam: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Least ``||Delta||`` with ``||z0 + A Delta|| <= r``, in the eigenbasis of ``A A^T``.

    ``w`` (P, m) is ``U^T z0`` (offset from the centre), ``lam`` (P, m) the eigenvalues. Returns
    the distances (P,) (0 if already inside, inf if unreachable) and the multipliers ``mu`` (P,)
    of ``Delta = -mu A^T z``, ``z = (I + mu A A^T)^-1 z0``: the root of
    ``phi(mu) = ||z(mu)||^-1 - r^-1`` (increasing; ``mu`` lies in ``[0, mu_max]`` with
    ``mu_max = sqrt(sum w_i^2 / lam_i^2 / (r^2 - fixed))``).
    """
    w2 = w**2
    columns = range(w.shape[1])
    fixed = sum(np.where(lam[:, i] > 0, 0.0, w2[:, i]) for i in columns)  # offset the style
    total = sum(w2[:, i] for i in columns)  # cannot change, and the whole offset
    r2 = radius**2
    inside = total <= r2
    solve = ~inside & (fixed < r2)
    mu = np.zeros(len(w))
    distance = np.where(inside, 0.0, np.inf)
    if not np.any(solve):
        return distance, mu
    ws, ls, fs = w2[solve], lam[solve], fixed[solve]
    safe_l = np.where(ls > 0, ls, 1.0)
    bound = np.sqrt(sum(np.where(ls[:, i] > 0, ws[:, i] / safe_l[:, i] ** 2, 0.0)
                        for i in columns) / (r2 - fs))

    w_cols = [np.ascontiguousarray(ws[:, i]) for i in range(ws.shape[1])]
    l_cols = [np.ascontiguousarray(ls[:, i]) for i in range(ls.shape[1])]

    def phi(x: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # component by component (m <= 3): no reduction over a short axis
        value = np.zeros(len(rows))
        slope = np.zeros(len(rows))
        for w_i, l_i in zip(w_cols, l_cols, strict=True):
            weight, gain = w_i[rows], l_i[rows]
            inverse = 1.0 / (1.0 + x * gain)  # 1 for the fixed components
            term = weight * inverse * inverse
            value += term
            slope -= 2.0 * gain * term * inverse
        root = np.sqrt(value)
        return 1.0 / root - 1.0 / radius, -0.5 * slope / (value * root)

    mu_s = _safeguarded_newton(phi, np.zeros(len(ws)), bound, np.zeros(len(ws)), increasing=True,
                               tolerance=1e-14 / radius)
    cost = sum(mu_s**2 * ls[:, i] * ws[:, i] / (1.0 + mu_s * ls[:, i]) ** 2 for i in columns)
    mu[solve] = mu_s
    distance[solve] = np.sqrt(cost)
    return distance, mu


def _secular_outside(
    w: np.ndarray, lam: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least ``||Delta||`` with ``||z0 + A Delta|| >= r`` (the non-convex outside of a ball).

    ``Delta = nu A^T z`` with ``z = (I - nu A A^T)^-1 z0`` and ``nu in [0, 1 / lam_max)`` (the
    S-lemma's global optimality condition ``I - nu A^T A >= 0``), the root of
    ``phi(nu) = ||z(nu)||^-1 - r^-1`` (decreasing). In the hard case (``z0`` has no component on
    the top eigenvector and ``||z||`` stays below ``r`` as ``nu -> 1 / lam_max``) the rest of the
    way is a move ``tau`` along the top singular direction.

    Returns distances (P,), ``eps = 1 - nu lam_max`` (P,) and ``tau`` (P,) (0 outside the hard
    case).
    """
    w2 = w**2
    r2 = radius**2
    total = np.sum(w2, axis=1)
    top = lam[:, -1]
    already = total >= r2
    distance = np.where(already, 0.0, np.inf)
    pole = np.ones(len(w))
    tau = np.zeros(len(w))
    solve = ~already & (top > 0)
    if not np.any(solve):
        return distance, pole, tau
    ws, ls, tops = w2[solve], lam[solve], top[solve]
    is_top = ls >= tops[:, None] * (1.0 - 1e-10)
    top_weight = np.sum(np.where(is_top, ws, 0.0), axis=1)
    # ||z||^2 as nu -> 1 / lam_max without the top components (finite only in the hard case)
    ratio = np.where(is_top, 0.0, ls / tops[:, None])
    limit = np.sum(np.where(is_top, 0.0, ws / (1.0 - ratio) ** 2), axis=1)
    hard = (top_weight <= 1e-24 * np.maximum(total[solve], 1e-300)) & (limit <= r2)

    # solve in eps = 1 - nu lam_max, the distance to the pole, where the root often sits:
    # 1 - nu lam_i = 1 - rho_i + eps rho_i with rho_i = lam_i / lam_max
    rho = ls / tops[:, None]

    w_cols = [np.ascontiguousarray(ws[:, i]) for i in range(ws.shape[1])]
    rho_cols = [np.ascontiguousarray(rho[:, i]) for i in range(rho.shape[1])]

    def phi(x: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value = np.zeros(len(rows))
        slope = np.zeros(len(rows))
        for w_i, rho_i in zip(w_cols, rho_cols, strict=True):
            weight, share = w_i[rows], rho_i[rows]
            inverse = 1.0 / np.maximum(1.0 - share + x * share, 1e-300)
            term = weight * inverse * inverse
            value += term
            slope -= 2.0 * share * term * inverse
        root = np.sqrt(value)
        return 1.0 / root - 1.0 / radius, -0.5 * slope / (value * root)

    ones = np.ones(len(ws))
    eps = _safeguarded_newton(phi, np.zeros(len(ws)), ones, ones, increasing=True,
                              tolerance=1e-14 / radius)
    eps = np.where(hard, 0.0, eps)
    nu_s = (1.0 - eps) / tops
    keep = ~(hard[:, None] & is_top)  # in the hard case the top components are moved apart
    denominator = np.where(keep, np.maximum(1.0 - rho + eps[:, None] * rho, 1e-150), 1.0)
    cost = np.sum(np.where(keep, nu_s[:, None] ** 2 * ls * ws / denominator**2, 0.0), axis=1)
    extra = np.where(hard, np.sqrt(np.maximum(r2 - limit, 0.0)), 0.0)
    cost = cost + extra**2 / tops
    distance[solve] = np.sqrt(cost)
    pole[solve] = eps
    tau[solve] = extra
    return distance, pole, tau


class _PreparedBall(_Prepared):
    def __init__(self, jac: np.ndarray, center: np.ndarray, radius: float, inside: bool) -> None:
        self.jac = jac
        self.center = center
        self.radius = radius
        self.inside = inside
        self.gram = np.einsum("tml,tnl->tmn", jac, jac)
        self.lam, self.vectors = _eigen(jac)
        self.sigma_max = np.sqrt(self.lam[:, -1])

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        """Inside: the distance to the tangent half-space at the ball point nearest ``z0``,
        ``gap / ||A^T u||`` with ``u = (z0 - c) / ||z0 - c||``; outside: ``gap / sigma_max``."""
        rel = [offsets[..., i] - self.center[i] for i in range(offsets.shape[-1])]
        dist = np.sqrt(_sum_of_squares(rel))
        if self.inside:
            gap = np.maximum(dist - self.radius, 0.0)
            # ||A^T u||^2 = u^T G u, component by component (G (T, m, m) per step)
            quadratic = np.zeros_like(dist)
            for i, rel_i in enumerate(rel):
                for j, rel_j in enumerate(rel):
                    quadratic += rel_i * rel_j * self.gram[:, i, j]
            gain = np.sqrt(np.maximum(quadratic, 0.0)) / np.maximum(dist, 1e-300)
        else:
            gap = np.maximum(self.radius - dist, 0.0)
            gain = np.broadcast_to(self.sigma_max, gap.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(gap > 0, gap / gain, 0.0)
        return np.where(np.isnan(bound), np.inf, bound)

    def _rotated(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        return np.einsum("pmk,pm->pk", self.vectors[steps], offsets - self.center)

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        w = self._rotated(offsets, steps)
        if self.inside:
            return _secular_inside(w, self.lam[steps], self.radius)[0]
        return _secular_outside(w, self.lam[steps], self.radius)[0]

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        steps = np.array([step])
        w = self._rotated(offset[None, :], steps)
        lam, vectors, jac = self.lam[step], self.vectors[step], self.jac[step]
        if self.inside:
            distance, mu = _secular_inside(w, lam[None, :], self.radius)
            if not np.isfinite(distance[0]) or distance[0] == 0:
                return np.zeros(jac.shape[1])
            z_eig = w[0] / (1.0 + mu[0] * lam)
            return -mu[0] * jac.T @ (vectors @ z_eig)
        distance, eps, tau = _secular_outside(w, lam[None, :], self.radius)
        if not np.isfinite(distance[0]) or distance[0] == 0:
            return np.zeros(jac.shape[1])
        is_top = lam >= lam[-1] * (1.0 - 1e-10)
        rho = lam / lam[-1]
        denominator = np.maximum(1.0 - rho + eps[0] * rho, 1e-300)
        z_eig = np.where(is_top & (tau[0] > 0), 0.0, w[0] / denominator)
        move = (1.0 - eps[0]) / lam[-1] * jac.T @ (vectors @ z_eig)
        if tau[0] > 0:  # hard case: the rest along the top singular direction
            top_dir = jac.T @ vectors[:, -1] / math.sqrt(lam[-1])
            move = move + tau[0] / math.sqrt(lam[-1]) * top_dir
        return move


class _PreparedHalfSpaces(_Prepared):
    """Union of half-spaces ``n_j . z >= c_j`` (one for a half-space, one per finite bound)."""

    exact_bounds = True

    def __init__(self, jac: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> None:
        self.jac = jac
        self.normals = normals  # (J, m)
        self.offsets = offsets  # (J,)
        self.rows = np.einsum("jm,tml->tjl", normals, jac)  # A_t^T n_j as (T, J, L)
        self.row_norms = np.linalg.norm(self.rows, axis=2)  # (T, J)

    def _piece_distances(self, offsets: np.ndarray, norms: np.ndarray) -> np.ndarray:
        room = self.offsets - offsets @ self.normals.T  # (..., J): > 0 where the piece is not met
        with np.errstate(divide="ignore", invalid="ignore"):
            dist = np.where(room > 0, room / norms, 0.0)
        return np.where(np.isnan(dist), np.inf, dist)

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        """Exact per-step distances (B, T), piece by piece (no short trailing axes)."""
        coordinates = [offsets[..., i] for i in range(offsets.shape[-1])]
        out = None
        for j, (normal, limit) in enumerate(zip(self.normals, self.offsets, strict=True)):
            room = limit - sum(n * c for n, c in zip(normal, coordinates, strict=True) if n)
            with np.errstate(divide="ignore", invalid="ignore"):
                piece = np.where(room > 0, room / self.row_norms[:, j], 0.0)
            piece = np.where(np.isnan(piece), np.inf, piece)
            out = piece if out is None else np.minimum(out, piece)
        return out

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        return np.min(self._piece_distances(offsets, self.row_norms[steps]), axis=-1)

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        pieces = self._piece_distances(offset[None, :], self.row_norms[step][None])[0]
        j = int(np.argmin(pieces))
        if not np.isfinite(pieces[j]) or pieces[j] == 0:
            return np.zeros(self.jac.shape[2])
        row = self.rows[step, j]
        return row * (self.offsets[j] - offset @ self.normals[j]) / (row @ row)


class _PreparedBox(_Prepared):
    """Box inside: the QP ``min ||Delta||, lower <= z0 + A Delta <= upper`` at each step.

    Where ``G = A A^T`` (m x m) is well conditioned and ``m <= 3`` the QP is solved exactly in
    ``z``: the optimum is ``Delta = A^T G^-1 d`` with ``d = z - z0`` minimizing ``d^T G^-1 d``
    over the box, which lies in the relative interior of one face; the minimizer on each face's
    affine hull is closed form, so the least feasible one over the ``3^m`` faces is the optimum
    (vectorized over styles and steps). Elsewhere proxsuite (through qpsolvers) solves it, with
    active-set polishing. A violated face gives the lower bound.
    """

    _MAX_ENUMERATED_DIMS = 3

    def __init__(self, jac: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        self.jac = jac
        self.lower = lower
        self.upper = upper
        self.row_norms = np.linalg.norm(jac, axis=2)  # (T, m)
        gram = np.einsum("tml,tnl->tmn", jac, jac)
        values = np.linalg.eigvalsh(gram)
        self.well_posed = (values[:, 0] > 1e-10 * np.maximum(values[:, -1], 1e-300)) & (
            jac.shape[1] <= self._MAX_ENUMERATED_DIMS)
        self.metric = np.zeros_like(gram)  # G^-1 where well posed
        if np.any(self.well_posed):
            self.metric[self.well_posed] = np.linalg.inv(gram[self.well_posed])
        dims = jac.shape[1]
        self.patterns = np.array(list(itertools.product((0, 1, 2), repeat=dims)))  # free/low/up

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        violation = np.maximum(np.maximum(self.lower - offsets, offsets - self.upper), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            faces = np.where(violation > 0, violation / self.row_norms[None], 0.0)
        faces = np.where(np.isnan(faces), np.inf, faces)
        return np.max(faces, axis=-1)

    def _enumerate(self, offsets: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, ...]:
        """Exact distances (P,) and moves ``d`` (P, m) in z over the faces of the box."""
        metric = self.metric[steps]  # (P, m, m)
        best = np.full(len(offsets), np.inf)
        best_move = np.zeros_like(offsets)
        tolerance = 1e-12 * (1.0 + np.abs(self.lower) + np.abs(self.upper))
        for pattern in self.patterns:
            fixed = pattern > 0
            if not np.any(fixed):
                continue  # the interior: only when z0 is inside, handled by the caller
            target = np.where(pattern == 1, self.lower, self.upper)
            move = np.zeros_like(offsets)
            move[:, fixed] = target[fixed] - offsets[:, fixed]
            free = ~fixed
            if np.any(free):
                block = metric[:, free][:, :, free]  # (P, u, u)
                coupling = metric[:, free][:, :, fixed] @ move[:, fixed, None]  # (P, u, 1)
                move[:, free] = -np.linalg.solve(block, coupling)[:, :, 0]
            after = offsets + move
            ok = np.all((after >= self.lower - tolerance) & (after <= self.upper + tolerance),
                        axis=1)
            cost = np.sqrt(np.maximum(np.einsum("pm,pmn,pn->p", move, metric, move), 0.0))
            better = ok & (cost < best)
            best = np.where(better, cost, best)
            best_move[better] = move[better]
        return best, best_move

    def _solve(self, offset: np.ndarray, step: int) -> np.ndarray | None:
        """``argmin ||Delta||^2`` s.t. ``lower <= z0 + A Delta <= upper`` by proxsuite, or None."""
        from qpsolvers import solve_qp

        jac = self.jac[step]
        n_styles = jac.shape[1]
        inequalities = np.vstack([jac, -jac])
        limits = np.concatenate([self.upper - offset, offset - self.lower])
        solution = solve_qp(np.eye(n_styles), np.zeros(n_styles), inequalities, limits,
                            solver="proxqp", eps_abs=1e-10, eps_rel=0.0)
        if solution is None:
            return None
        return _polish(solution, inequalities, limits)

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        out = np.empty(len(steps))
        inside = np.all((offsets >= self.lower) & (offsets <= self.upper), axis=1)
        out[inside] = 0.0
        fast = ~inside & self.well_posed[steps]
        if np.any(fast):
            out[fast] = self._enumerate(offsets[fast], steps[fast])[0]
        for p in np.flatnonzero(~inside & ~fast):
            solution = self._solve(offsets[p], int(steps[p]))
            out[p] = np.inf if solution is None else float(np.linalg.norm(solution))
        return out

    def delta(self, offset: np.ndarray, step: int, use_solver: bool = False) -> np.ndarray:
        """Nearest unsafe style change (L,); ``use_solver`` forces proxsuite (for checks)."""
        if np.all((offset >= self.lower) & (offset <= self.upper)):
            return np.zeros(self.jac.shape[2])
        if self.well_posed[step] and not use_solver:
            distance, move = self._enumerate(offset[None, :], np.array([step]))
            if not np.isfinite(distance[0]):
                return np.zeros(self.jac.shape[2])
            return self.jac[step].T @ (self.metric[step] @ move[0])
        solution = self._solve(offset, step)
        return np.zeros(self.jac.shape[2]) if solution is None else solution


def _polish(solution: np.ndarray, inequalities: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Exact optimum of ``min ||x||^2, G x <= h`` on the active set of an approximate solution.

    An augmented-Lagrangian solver stops with the active faces only nearly met; on the faces it
    identified, ``x = G_a^T nu`` with ``G_a G_a^T nu = h_a`` is the exact optimum when it is
    feasible and its multipliers ``-nu`` are >= 0 (KKT); otherwise the solver's ``x`` is kept.
    """
    scale = 1.0 + np.abs(limits)
    slack = inequalities @ solution - limits
    for threshold in (1e-8, 1e-6, 1e-4, 1e-3):  # any KKT point found is the optimum (convex)
        active = slack >= -threshold * scale
        if not np.any(active):
            continue
        rows, targets = inequalities[active], limits[active]
        nu, *_ = np.linalg.lstsq(rows @ rows.T, targets, rcond=None)
        candidate = rows.T @ nu
        feasible = np.all(inequalities @ candidate - limits <= 1e-10 * scale)
        on_faces = np.allclose(rows @ candidate, targets, atol=1e-10, rtol=1e-9)
        if feasible and on_faces and np.all(nu <= 1e-12):
            return candidate
    return solution


class _PreparedCylinder(_Prepared):
    def __init__(self, jac: np.ndarray, center: np.ndarray, radius: float,
                 axial_range: tuple[float, ...] | None) -> None:
        self.jac = jac
        self.center = center
        self.radius = radius
        self.disk = _PreparedBall(jac[:, :2], center, radius, inside=True)
        self.axial_range = axial_range
        if axial_range is None:
            return
        axis = jac[:, 2]  # (T, L), A_t^T e_axial
        self.axis = axis
        self.axis_norm2 = np.einsum("tl,tl->t", axis, axis)
        self.coupling = np.einsum("tml,tl->tm", jac[:, :2], axis)  # A_disk a (T, 2)
        safe = np.where(self.axis_norm2 > 0, self.axis_norm2, 1.0)
        # the disk rows restricted to the face hyperplane: A_disk (I - a a^T / |a|^2)
        face_jac = jac[:, :2] - self.coupling[:, :, None] * axis[:, None, :] / safe[:, None, None]
        self.face = _PreparedBall(face_jac, center, radius, inside=True)

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        bound = self.disk.lower_bounds(offsets[..., :2])
        if self.axial_range is None:
            return bound
        low, high = self.axial_range
        axial = offsets[..., 2]
        violation = np.maximum(np.maximum(low - axial, axial - high), 0.0)
        norm = np.sqrt(self.axis_norm2)
        with np.errstate(divide="ignore", invalid="ignore"):
            face = np.where(violation > 0, violation / norm, 0.0)
        return np.maximum(bound, np.where(np.isnan(face), np.inf, face))

    def _solve(self, offsets: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances (P,) and the case of each (0: slab inactive, 1: lower face, 2: upper face).

        If the disk-only projection meets the slab it is the optimum (the slab only removes
        points). Otherwise the optimum lies on the face the projection crosses: were it below
        that face, moving toward the projection would stay feasible and lower the cost.
        """
        low, high = self.axial_range
        w = self.disk._rotated(offsets[:, :2], steps)
        lam = self.disk.lam[steps]
        free, mu = _secular_inside(w, lam, self.radius)
        # axial coordinate after the disk-only move: a . Delta = -mu (A_disk a)^T z(mu)
        coupling_eig = np.einsum("pmk,pm->pk", self.disk.vectors[steps], self.coupling[steps])
        z_eig = w / (1.0 + mu[:, None] * lam)
        moved = coupling_eig[:, 0] * z_eig[:, 0] + coupling_eig[:, 1] * z_eig[:, 1]
        axial_after = np.where(free == 0, offsets[:, 2], offsets[:, 2] - mu * moved)
        tolerance = 1e-12 * (1.0 + abs(low) + abs(high))
        above = axial_after > high + tolerance
        below = axial_after < low - tolerance
        distance = np.where(above | below, np.inf, free)
        case = np.zeros(len(steps), dtype=int)
        norm2 = self.axis_norm2[steps]
        for face, rows, label in ((low, below, 1), (high, above, 2)):
            rows = np.flatnonzero(rows & np.isfinite(free) & (norm2 > 0))
            if len(rows) == 0:
                continue
            shift = (face - offsets[rows, 2]) / norm2[rows]  # Delta_p = a * shift
            face_offsets = offsets[rows, :2] + self.coupling[steps[rows]] * shift[:, None]
            face_distance = self.face.distances(face_offsets, steps[rows])
            distance[rows] = np.sqrt(shift**2 * norm2[rows] + face_distance**2)
            case[rows] = label
        return distance, case

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        if self.axial_range is None:
            return self.disk.distances(offsets[:, :2], steps)
        return self._solve(offsets, steps)[0]

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        if self.axial_range is None:
            return self.disk.delta(offset[:2], step)
        distance, case = self._solve(offset[None, :], np.array([step]))
        if not np.isfinite(distance[0]) or distance[0] == 0:
            return np.zeros(self.jac.shape[2])
        if case[0] == 0:
            return self.disk.delta(offset[:2], step)
        face = self.axial_range[case[0] - 1]
        shift = (face - offset[2]) / self.axis_norm2[step]
        face_offset = offset[:2] + self.coupling[step] * shift
        return self.axis[step] * shift + self.face.delta(face_offset, step)


def preimage_distance(unsafe_set: UnsafeSet, jac: np.ndarray,
                      offset: np.ndarray) -> tuple[float, np.ndarray]:
    """The one-step problem: least ``||Delta||`` with ``offset + jac Delta`` in ``unsafe_set``.

    Parameters
    ----------
    jac : (m, L) ``A_t = Theta Phi_t``, how the set's coordinates move with the style.
    offset : (m,) ``z0 = A_t s0 + b_t``, the coordinates of the current style's motion.

    Returns
    -------
    distance : 0 if ``offset`` is already inside, inf if no style reaches the set at this step.
    delta : (L,) the change of style that reaches it (zeros when the distance is 0 or inf).
    """
    jac = np.asarray(jac, dtype=float)
    offset = as_vector(offset, "offset", unsafe_set.dims)
    if jac.ndim != 2 or jac.shape[0] != unsafe_set.dims:
        raise ValueError(f"jac: expected shape ({unsafe_set.dims}, L), got {jac.shape}")
    prepared = unsafe_set._prepare(jac[None])
    distance = float(prepared.distances(offset[None], np.array([0]))[0])
    delta = prepared.delta(offset, 0) if np.isfinite(distance) else np.zeros(jac.shape[1])
    return distance, delta


# ----------------------------------------------------------------------------- the criterion
@dataclass(frozen=True)
class SafetyResult:
    """Safety of B style vectors against S unsafe sets.

    Attributes
    ----------
    safe : (B,) bool, no sampled step in any set.
    unsafe_step_count : (B, S) int, steps inside each set.
    first_unsafe_step : (B, S) int, first step inside each set, -1 if none.
    signed_distance : (B, S), least signed distance to each set over the steps (< 0: depth
        inside, in the set's units).
    margin : (B,) smallest change of the style (Euclidean, style units) that makes the motion
        unsafe; 0 for unsafe styles; None when not computed.
    margin_set : (B,) int, set of the margin (for an unsafe style: the first set it enters; -1 if
        no set is reachable); None when not computed.
    margin_step : (B,) int, step of the margin (for an unsafe style: its first unsafe step in
        that set); None when not computed.
    """

    safe: np.ndarray
    unsafe_step_count: np.ndarray
    first_unsafe_step: np.ndarray
    signed_distance: np.ndarray
    margin: np.ndarray | None = None
    margin_set: np.ndarray | None = None
    margin_step: np.ndarray | None = None

    @property
    def depth(self) -> np.ndarray:
        """(B,) how deep the motion gets into any set (>= 0; 0 when safe)."""
        return np.maximum(-np.min(self.signed_distance, axis=1), 0.0)


@dataclass(frozen=True)
class StyleSafety:
    """Safety of one style: ``unsafe_steps`` maps each set's label to its unsafe step indices."""

    safe: bool
    unsafe_steps: dict[str, np.ndarray]
    signed_distance: dict[str, float]
    times: np.ndarray

    def unsafe_times(self) -> dict[str, np.ndarray]:
        """Times in seconds (from the primitive's start) of the unsafe steps of each set."""
        return {name: self.times[steps] for name, steps in self.unsafe_steps.items()}


@dataclass(frozen=True)
class StyleMargin:
    """The margin of one style and the nearest style whose motion touches an unsafe set."""

    distance: float
    set_name: str | None
    step: int | None
    nearest_style: np.ndarray | None


@dataclass
class _SetData:
    unsafe_set: UnsafeSet
    jac: np.ndarray  # (T, m, L)
    tracks: list[tuple[int, bool]]  # (state variable, is velocity) of each coordinate
    prepared: _Prepared | None = field(default=None)




class SafetyCriterion:
    """Exact safety and margin of style vectors for one closed form and a list of unsafe sets.

    Parameters
    ----------
    closed_form : the primitive's closed form for one duration and output grid.
    unsafe_sets : the sets; each set's states are resolved against ``state_names``.
    state_names : the N state variables of the primitive, in order.
    """

    def __init__(
        self,
        closed_form: ClosedForm,
        unsafe_sets: Sequence[UnsafeSet],
        state_names: Sequence[str],
    ) -> None:
        if len(state_names) != closed_form.pdmp.n_dims:
            raise ValueError(
                f"state_names: {len(state_names)} names for a {closed_form.pdmp.n_dims}-D PDMP"
            )
        self.closed_form = closed_form
        self.unsafe_sets = list(unsafe_sets)
        self.state_names = tuple(state_names)
        self.n_styles = closed_form.pdmp.n_styles
        self.n_dims = closed_form.pdmp.n_dims
        self._sets: list[_SetData] = []
        keys: list[tuple[int, bool]] = []  # the (variable, velocity) tracks any set needs
        for index, unsafe_set in enumerate(self.unsafe_sets):
            if not isinstance(unsafe_set, UnsafeSet):
                raise ValueError(f"unsafe_sets[{index}]: not an unsafe set ({unsafe_set!r})")
            columns, velocity = resolve_states(unsafe_set.states, self.state_names,
                                               f"unsafe_sets[{index}].states")
            jac = np.where(velocity[None, :, None],
                           closed_form.phi_velocities[:, columns, :],
                           closed_form.phi_positions[:, columns, :])
            tracks = [(int(c), bool(v)) for c, v in zip(columns, velocity, strict=True)]
            keys += [key for key in tracks if key not in keys]
            self._sets.append(_SetData(unsafe_set, jac, tracks))
        # every track of a block of styles in one dense product: (B, L) @ (L, K T); cheaper here
        # than K small products on the (block-diagonal) style slices
        self._track_index = {key: k for k, key in enumerate(keys)}
        self._track_columns = np.array([c for c, _ in keys], dtype=int)
        phi = [(closed_form.phi_velocities if v else closed_form.phi_positions)[:, c, :].T
               for c, v in keys]  # each (L, T)
        self._track_phi = np.ascontiguousarray(np.hstack(phi)) if keys else np.zeros((0, 0))
        self._track_psi = np.stack([(closed_form.psi_velocities if v
                                     else closed_form.psi_positions).T for c, v in keys]
                                   ) if keys else np.zeros((0, 4, 0))  # (K, 4, T)
        # per-style starts and goals: [s, inputs] @ [Phi; Psi] in the same product, with the
        # input rows (j, n) of track k holding psi_k[j] where track k is state variable n
        n_tracks = len(keys)
        psi_rows = np.zeros((4, self.n_dims, n_tracks, self.n_steps))
        for k, (column, _) in enumerate(keys):
            psi_rows[:, column, k, :] = self._track_psi[k]
        self._track_phi_psi = np.ascontiguousarray(np.vstack(
            [self._track_phi, psi_rows.reshape(4 * self.n_dims, -1)])) if keys else None

    @property
    def n_steps(self) -> int:
        return self.closed_form.n_steps

    def _inputs(self, q0: np.ndarray, goal: np.ndarray, count: int) -> np.ndarray:
        """(B, 4, N) ``[q_init, qd_init, q0, goal]`` of fresh starts at rest."""
        q0 = np.broadcast_to(np.asarray(q0, dtype=float), (count, self.n_dims))
        goal = np.broadcast_to(np.asarray(goal, dtype=float), (count, self.n_dims))
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(goal))):
            raise ValueError("q0, goal: NaN or inf")
        return np.stack([q0, np.zeros_like(q0), q0, goal], axis=1)

    def _check_styles(self, styles: np.ndarray) -> np.ndarray:
        styles = np.asarray(styles, dtype=float)
        if styles.ndim != 2 or styles.shape[1] != self.n_styles:
            raise ValueError(
                f"styles: expected shape (B, {self.n_styles}), got {styles.shape}"
            )
        if not np.all(np.isfinite(styles)):
            raise ValueError("styles: NaN or inf")
        return styles

    def projected_states(self, styles: np.ndarray, q0: np.ndarray, goal: np.ndarray,
                         set_index: int) -> np.ndarray:
        """``z_t`` (B, T, m) of set ``set_index`` for styles (B, L) and starts/goals (N,)/(B, N)."""
        styles = self._check_styles(styles)
        tracks = self._tracks(styles, self._inputs(q0, goal, len(styles)))
        return self._project(tracks, set_index)

    def _tracks(self, styles: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """(B, K, T) every needed position/velocity track of a block of styles."""
        count, n_tracks = len(styles), len(self._track_columns)
        selected = inputs[:, :, self._track_columns]  # (B, 4, K)
        if np.all(selected == selected[:1]):  # one start and goal for all: one offset
            values = (styles @ self._track_phi).reshape(count, n_tracks, self.n_steps)
            values += np.einsum("kjt,jk->kt", self._track_psi, selected[0])[None]
            return values
        augmented = np.hstack([styles, inputs.reshape(count, -1)])  # (B, L + 4 N)
        return (augmented @ self._track_phi_psi).reshape(count, n_tracks, self.n_steps)

    def _project(self, tracks: np.ndarray, set_index: int) -> np.ndarray:
        rows = [self._track_index[key] for key in self._sets[set_index].tracks]
        return np.ascontiguousarray(tracks[:, rows, :].transpose(0, 2, 1))

    def _prepared(self, set_index: int) -> _Prepared:
        data = self._sets[set_index]
        if data.prepared is None:
            data.prepared = data.unsafe_set._prepare(data.jac)
        return data.prepared

    def evaluate(
        self,
        styles: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        margins: bool = False,
        chunk: int = 256,
    ) -> SafetyResult:
        """Safety (and optionally the margin) of B styles.

        Parameters
        ----------
        styles : (B, L).
        q0, goal : (N,) shared, or (B, N) per style.
        margins : also compute the exact margin of every style.
        chunk : styles per block (bounds the memory to about ``chunk * T * m`` floats per set).
        """
        styles = self._check_styles(styles)
        count, n_sets = len(styles), len(self._sets)
        q0 = np.asarray(q0, dtype=float)
        goal = np.asarray(goal, dtype=float)
        unsafe_count = np.zeros((count, n_sets), dtype=int)
        first = np.full((count, n_sets), -1, dtype=int)
        signed = np.full((count, n_sets), np.inf)
        margin = np.full(count, np.inf) if margins else None
        margin_set = np.full(count, -1, dtype=int) if margins else None
        margin_step = np.full(count, -1, dtype=int) if margins else None
        for start in range(0, count, chunk):
            block = slice(start, min(start + chunk, count))
            q0_block = q0[block] if q0.ndim == 2 else q0
            goal_block = goal[block] if goal.ndim == 2 else goal
            inputs = self._inputs(q0_block, goal_block, block.stop - block.start)
            tracks = self._tracks(styles[block], inputs)  # shared by the sets
            for k, data in enumerate(self._sets):
                coordinates = [tracks[:, self._track_index[key]] for key in data.tracks]
                distance = data.unsafe_set.signed_distance_of(coordinates)  # (b, T)
                inside = distance <= 0.0
                unsafe_count[block, k] = inside.sum(axis=1)
                first[block, k] = np.where(inside.any(axis=1), inside.argmax(axis=1), -1)
                signed[block, k] = distance.min(axis=1)
            if not margins:
                continue
            # an unsafe style's margin is 0 whichever set it enters: only safe styles are solved
            unsafe_block = np.any(unsafe_count[block] > 0, axis=1)
            margin[block] = np.where(unsafe_block, 0.0, np.inf)
            for k in range(n_sets):
                first_unsafe = first[block, k]
                margin_set[block] = np.where(unsafe_block & (margin_set[block] < 0)
                                             & (first_unsafe >= 0), k, margin_set[block])
                margin_step[block] = np.where(unsafe_block & (margin_set[block] == k),
                                              first_unsafe, margin_step[block])
            rows = np.flatnonzero(~unsafe_block)
            if len(rows) == 0:
                continue
            for k in range(n_sets):
                states = self._project(tracks[rows], k)
                value, step = self._block_margin(k, states, np.zeros(len(rows), dtype=bool))
                index = start + rows
                better = value < margin[index]
                margin[index] = np.where(better, value, margin[index])
                margin_set[index] = np.where(better, k, margin_set[index])
                margin_step[index] = np.where(better, step, margin_step[index])
        safe = ~np.any(unsafe_count > 0, axis=1)
        return SafetyResult(safe, unsafe_count, first, signed, margin, margin_set, margin_step)

    def _block_margin(self, set_index: int, states: np.ndarray,
                      unsafe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact margin (b,) and its step (b,) of one set for a block of styles."""
        prepared = self._prepared(set_index)
        count = len(states)
        value = np.where(unsafe, 0.0, np.inf)
        step = np.zeros(count, dtype=int)
        todo = np.flatnonzero(~unsafe)
        if len(todo) == 0:
            return value, step
        bounds = prepared.lower_bounds(states[todo])  # (n, T)
        if prepared.exact_bounds:
            value[todo] = bounds.min(axis=1)
            step[todo] = bounds.argmin(axis=1)
            return value, step
        n_todo, n_steps = bounds.shape
        everyone = np.arange(n_todo)
        # first: exact at the few steps of least lower bound of each style
        n_first = min(4, n_steps)
        first = np.argpartition(bounds, n_first - 1, axis=1)[:, :n_first]
        exact = prepared.distances(states[todo[np.repeat(everyone, n_first)], first.ravel()],
                                   first.ravel()).reshape(n_todo, n_first)
        best = exact.min(axis=1)
        best_step = first[everyone, exact.argmin(axis=1)]
        # then every step whose lower bound is below the best so far (it might hold the
        # minimum; the others cannot), in increasing bound per style and in rounds of growing
        # size, dropping after each round the steps the improved best rules out
        candidate = bounds < best[:, None]
        candidate[everyone[:, None], first] = False
        rows, cols = np.nonzero(candidate)
        if len(rows):
            order = np.lexsort((bounds[rows, cols], rows))
            rows, cols = rows[order], cols[order]
            lows = bounds[rows, cols]
            row_start = np.r_[0, np.flatnonzero(np.diff(rows)) + 1]
            rank = np.arange(len(rows)) - np.repeat(row_start, np.diff(np.r_[row_start,
                                                                              len(rows)]))
            low_rank, width = 0, 8
            while low_rank <= rank.max():
                chosen = np.flatnonzero((rank >= low_rank) & (rank < low_rank + width)
                                        & (lows < best[rows]))
                low_rank, width = low_rank + width, width * 2
                if len(chosen) == 0:
                    if not np.any((rank >= low_rank) & (lows < best[rows])):
                        break
                    continue
                exact = prepared.distances(states[todo[rows[chosen]], cols[chosen]],
                                           cols[chosen])
                improved = np.full(n_todo, np.inf)
                np.minimum.at(improved, rows[chosen], exact)
                hit = exact == improved[rows[chosen]]
                better = improved < best
                best = np.where(better, improved, best)
                best_step[rows[chosen][hit & better[rows[chosen]]]] = cols[chosen][
                    hit & better[rows[chosen]]]
        value[todo] = best
        step[todo] = best_step
        return value, step

    def check(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> StyleSafety:
        """Safety of one style (L,), with the unsafe steps of every set."""
        style = as_vector(style, "style", self.n_styles)
        unsafe_steps, signed = {}, {}
        for k, data in enumerate(self._sets):
            states = self.projected_states(style[None, :], q0, goal, k)[0]
            distance = data.unsafe_set.signed_distance(states)
            unsafe_steps[data.unsafe_set.label] = np.flatnonzero(distance <= 0.0)
            signed[data.unsafe_set.label] = float(distance.min())
        safe = not any(len(steps) for steps in unsafe_steps.values())
        return StyleSafety(safe, unsafe_steps, signed, self.closed_form.times.copy())

    def margin(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> StyleMargin:
        """Margin of one style and the nearest style (L,) whose motion touches an unsafe set."""
        style = as_vector(style, "style", self.n_styles)
        result = self.evaluate(style[None, :], q0, goal, margins=True)
        distance = float(result.margin[0])
        k = int(result.margin_set[0])
        if k < 0 or not np.isfinite(distance):
            return StyleMargin(math.inf, None, None, None)
        step = int(result.margin_step[0])
        if distance == 0.0:
            return StyleMargin(0.0, self._sets[k].unsafe_set.label, step, style.copy())
        states = self.projected_states(style[None, :], q0, goal, k)[0]
        delta = self._prepared(k).delta(states[step], step)
        return StyleMargin(distance, self._sets[k].unsafe_set.label, step, style + delta)


class PrimitiveSafety:
    """The criterion for a generalizing primitive: styles from its mapping, one closed form per
    duration (:meth:`GeneralizedPrimitive.closed_form`), one :class:`SafetyCriterion` each.

    Parameters
    ----------
    primitive : the PDMP with its environment-to-style mapping.
    unsafe_sets : the unsafe sets.
    state_names : the primitive's N state variables.
    """

    def __init__(self, primitive: GeneralizedPrimitive, unsafe_sets: Sequence[UnsafeSet],
                 state_names: Sequence[str]) -> None:
        self.primitive = primitive
        self.unsafe_sets = list(unsafe_sets)
        self.state_names = tuple(state_names)
        self._criteria: dict[float, SafetyCriterion] = {}

    def criterion(self, duration_s: float | None = None) -> SafetyCriterion:
        """The (cached) criterion of the closed form for ``duration_s`` (default: the constant)."""
        closed = self.primitive.closed_form(duration_s)
        key = closed.duration_s
        if key not in self._criteria:
            self._criteria[key] = SafetyCriterion(closed, self.unsafe_sets, self.state_names)
        return self._criteria[key]

    def styles(self, env_params: np.ndarray) -> np.ndarray:
        """Generalized styles (B, L) for environment parameters (B, k)."""
        env_params = as_matrix(env_params, "env_params", self.primitive.n_env_params)
        return np.atleast_2d(self.primitive.style_mapping.predict(env_params).mean)

    def evaluate_styles(self, styles: np.ndarray, durations_s: np.ndarray, q0: np.ndarray,
                        goal: np.ndarray, margins: bool = False) -> SafetyResult:
        """Safety of styles (B, L) run for durations (B,) from starts (B, N) to goals (B, N)."""
        styles = np.asarray(styles, dtype=float)
        count = len(styles)
        durations = np.broadcast_to(np.asarray(durations_s, dtype=float), (count,))
        q0 = np.broadcast_to(np.asarray(q0, dtype=float), (count, self.primitive.pdmp.n_dims))
        goal = np.broadcast_to(np.asarray(goal, dtype=float), (count, self.primitive.pdmp.n_dims))
        keys = np.round(durations, 4)
        parts: list[tuple[np.ndarray, SafetyResult]] = []
        for key in np.unique(keys):
            rows = np.flatnonzero(keys == key)
            result = self.criterion(float(key)).evaluate(styles[rows], q0[rows], goal[rows],
                                                         margins=margins)
            parts.append((rows, result))
        return _merge(parts, count, len(self.unsafe_sets), margins)

    def evaluate_environments(self, env_params: np.ndarray, q0: np.ndarray, goal: np.ndarray,
                              margins: bool = False) -> tuple[np.ndarray, SafetyResult]:
        """Generalized styles (B, L) for env params (B, k) and their safety."""
        env_params = as_matrix(env_params, "env_params", self.primitive.n_env_params)
        styles = self.styles(env_params)
        durations = np.array([self.primitive.duration_for(r) for r in env_params])
        return styles, self.evaluate_styles(styles, durations, q0, goal, margins)


def _merge(parts: list[tuple[np.ndarray, SafetyResult]], count: int, n_sets: int,
           margins: bool) -> SafetyResult:
    safe = np.zeros(count, dtype=bool)
    unsafe_count = np.zeros((count, n_sets), dtype=int)
    first = np.full((count, n_sets), -1, dtype=int)
    signed = np.full((count, n_sets), np.inf)
    margin = np.full(count, np.inf) if margins else None
    margin_set = np.full(count, -1, dtype=int) if margins else None
    margin_step = np.full(count, -1, dtype=int) if margins else None
    for rows, result in parts:
        safe[rows] = result.safe
        unsafe_count[rows] = result.unsafe_step_count
        first[rows] = result.first_unsafe_step
        signed[rows] = result.signed_distance
        if margins:
            margin[rows] = result.margin
            margin_set[rows] = result.margin_set
            margin_step[rows] = result.margin_step
    return SafetyResult(safe, unsafe_count, first, signed, margin, margin_set, margin_step)


# ----------------------------------------------------------------------------- thesis eq. 4.9
@dataclass(frozen=True)
class NearestStyle:
    """Result of the thesis's QP: the style whose motion comes nearest an unsafe state.

    Attributes
    ----------
    style : (L,).
    step_distances : (S,) distance of the motion to the unsafe state at each chosen step.
    steps : (S,) the chosen step indices.
    objective : ``J`` at the optimum plus the constant ``||Psi - q_us||^2`` (the sum of squares).
    """

    style: np.ndarray
    step_distances: np.ndarray
    steps: np.ndarray
    objective: float

    @property
    def nearest_step(self) -> int:
        return int(self.steps[int(np.argmin(self.step_distances))])

    @property
    def distance(self) -> float:
        return float(np.min(self.step_distances))


def nearest_style_to_state(
    closed_form: ClosedForm,
    state_names: Sequence[str],
    states: Sequence[str],
    unsafe_state: np.ndarray,
    q0: np.ndarray,
    goal: np.ndarray,
    steps: Sequence[int] | np.ndarray | None = None,
    reference_style: np.ndarray | None = None,
    regularization: float = 1e-9,
    style_lower: np.ndarray | None = None,
    style_upper: np.ndarray | None = None,
) -> NearestStyle:
    """The thesis's QP (eq. 4.9): the style whose motion comes nearest an unsafe state.

    Minimizes, over the style ``s`` (L,),

    .. math::

        J(s) = \\sum_{t \\in steps} \\|\\Theta(\\Phi_t s + \\Psi_t) - q_{us,t}\\|^2
             + \\epsilon \\|s - s_{ref}\\|^2
             = \\tfrac12 s^T H s + h^T s + const,

    ``H = 2 Phi^T Theta^T Theta Phi + 2 eps I``, ``h = 2 Phi^T Theta^T (Psi - q_us) - 2 eps s_ref``
    (``Theta`` selects ``states``), solved by proxsuite through qpsolvers. The small ``eps`` picks,
    among equally near styles (``H`` is singular when fewer projected values than styles are
    constrained), the one nearest ``reference_style`` (default 0).

    Parameters
    ----------
    states : m projected state names (positions and/or ``<name>_dot``).
    unsafe_state : (m,) the same unsafe state at every chosen step, or (S, m) one per step.
    q0, goal : (N,) start and goal of the motion.
    steps : step indices (default: every step, as in the thesis).
    style_lower, style_upper : optional (L,) bounds on the style.
    """
    n_styles = closed_form.pdmp.n_styles
    columns, velocity = resolve_states(states, state_names, "states")
    chosen = np.arange(closed_form.n_steps) if steps is None else np.asarray(steps, dtype=int)
    if chosen.ndim != 1 or len(chosen) == 0:
        raise ValueError("steps: expected a non-empty list of step indices")
    if chosen.min() < 0 or chosen.max() >= closed_form.n_steps:
        raise ValueError(f"steps: indices must be in [0, {closed_form.n_steps - 1}]")
    target = np.asarray(unsafe_state, dtype=float)
    if target.shape == (len(columns),):
        target = np.broadcast_to(target, (len(chosen), len(columns)))
    if target.shape != (len(chosen), len(columns)):
        raise ValueError(
            f"unsafe_state: expected ({len(columns)},) or ({len(chosen)}, {len(columns)}), "
            f"got {np.shape(unsafe_state)}"
        )
    if not np.all(np.isfinite(target)):
        raise ValueError("unsafe_state: NaN or inf")
    if regularization < 0 or not math.isfinite(regularization):
        raise ValueError(f"regularization: must be a finite number >= 0, got {regularization!r}")
    reference = (np.zeros(n_styles) if reference_style is None
                 else as_vector(reference_style, "reference_style", n_styles))
    psi_q, psi_v = closed_form.psi(q0, goal)
    jac = np.where(velocity[None, :, None], closed_form.phi_velocities[chosen][:, columns, :],
                   closed_form.phi_positions[chosen][:, columns, :])  # (S, m, L)
    psi = np.where(velocity[None, :], psi_v[chosen][:, columns], psi_q[chosen][:, columns])
    stacked = jac.reshape(-1, n_styles)  # Theta Phi
    residual = (psi - target).ravel()  # Theta Psi - q_us
    hessian = 2.0 * stacked.T @ stacked + 2.0 * regularization * np.eye(n_styles)
    linear = 2.0 * stacked.T @ residual - 2.0 * regularization * reference
    from qpsolvers import solve_qp

    lower = None if style_lower is None else as_vector(style_lower, "style_lower", n_styles)
    upper = None if style_upper is None else as_vector(style_upper, "style_upper", n_styles)
    style = solve_qp(hessian, linear, lb=lower, ub=upper, solver="proxqp",
                     eps_abs=1e-12, eps_rel=0.0)
    if style is None:
        raise RuntimeError("nearest_style_to_state: the QP solver found no solution")
    motion = (jac @ style) + psi  # (S, m)
    distances = np.linalg.norm(motion - target, axis=1)
    return NearestStyle(style, distances, chosen, float(np.sum(distances**2)))


def trajectory_signed_distances(
    unsafe_sets: Sequence[UnsafeSet],
    state_names: Sequence[str],
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Signed distance (T,) of a sampled trajectory to each set, by label.

    Parameters
    ----------
    positions : (T, N) in the scenario's frame.
    velocities : (T, N), needed only by sets over velocities.
    """
    positions = np.asarray(positions, dtype=float)
    out = {}
    for index, unsafe_set in enumerate(unsafe_sets):
        columns, velocity = resolve_states(unsafe_set.states, state_names,
                                           f"unsafe_sets[{index}].states")
        if velocity.any() and velocities is None:
            raise ValueError(f"velocities: needed by unsafe set {unsafe_set.label!r}")
        source = np.where(velocity[None, :], 0.0 if velocities is None else
                          np.asarray(velocities, dtype=float)[:, columns], positions[:, columns])
        out[unsafe_set.label] = unsafe_set.signed_distance(source)
    return out
