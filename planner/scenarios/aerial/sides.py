"""Classes that also name the side of each pillar-like unsafe set (``split_by_unsafe_side``).

With a vertical cylinder among the unsafe sets (thesis 4.3.2), "passes the box on the right" is
two homotopy classes: the pillar passed on either side. A regression between a demonstration of
each crosses the pillar, however many demonstrations the management adds between them. With
the option on, every class of the scenario (``over``, ``left``, ``right``, or the cases) is split
by the side its object-centre path passes each pillar, and each side-class is a class like any
other: its own PDMP and GPR, never blended, managed on its own, chosen online like the others.

The pillars (:func:`side_pillars`): the vertical cylinders among the unsafe sets, a
:class:`pdmp._safety.Cylinder` over ``(x_o, y_o[, z_o])`` or a :class:`pdmp._safety.BodyCylinder`
over ``(x_o, y_o, z_o, psi_o)``; their axis ``(x, y)`` and their label (``name``, else the kind).

The side rule (:func:`pillar_side`): the winding of the path's horizontal object-centre
projection about the pillar's axis, ``W = sum_k angle(p_k - c, p_{k+1} - c)`` (each step's signed
angle in ``(-pi, pi]``, counter-clockwise positive seen from above). ``W < 0``: the path went
clockwise round the axis, so the pillar was on its right: it passed the pillar on its ``left``;
``W > 0``: on its ``right`` (``W = 0``, only when the path never turns about the axis at all:
``left``). The winding is the homotopy invariant itself: two paths between the same start and
goal pass the pillar on the same side exactly when their windings are equal, and passing on the
other side changes it by 2 pi (here about -130 and +230 degrees). So the rule has no threshold,
does not depend on where along the travel the pillar stands, and is not fooled by a path that
wanders laterally next to the pillar (the lateral offset's sign at one place would be). The
height is ignored: the generator makes the pillars reach from the floor to the ceiling
(:meth:`.management.ClassDemonstrator.obstacles_for`), so no new demonstration passes over one.

Labels (:func:`side_label`): ``<class>/<pillar>:<side>`` per pillar in the order of the sets,
e.g. ``right/cylinder:left`` or, by case, ``right-noyaw/cylinder:right``; :func:`parse_side_label`
and :func:`base_class` read them back, :func:`direction_of` gives the avoidance direction of any
class label.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pdmp._safety import BodyCylinder, Cylinder, UnsafeSet

__all__ = ["SIDES", "Pillar", "side_pillars", "pillar_side", "winding_angle", "side_label",
           "parse_side_label", "base_class", "direction_of", "opposite_labels"]

#: the two sides a path passes a pillar on (in its own travel direction)
SIDES = ("left", "right")

Pillar = tuple[str, tuple[float, float]]


def side_pillars(unsafe_sets: Sequence[UnsafeSet]) -> list[Pillar]:
    """The pillar-like sets among ``unsafe_sets``: ``(label, (x, y) of the axis)`` each.

    A :class:`pdmp._safety.Cylinder` whose first two states are ``x_o, y_o`` (a vertical
    cylinder of the object centre) or a :class:`pdmp._safety.BodyCylinder` over
    ``x_o, y_o, z_o, psi_o`` (the envelope's parts against a vertical cylinder); other sets do not
    split classes.

    Raises
    ------
    ValueError
        If two pillars share a label (the class labels could not tell them apart).
    """
    pillars: list[Pillar] = []
    for unsafe_set in unsafe_sets:
        states = tuple(unsafe_set.states)
        vertical = ((isinstance(unsafe_set, Cylinder) and states[:2] == ("x_o", "y_o"))
                    or (isinstance(unsafe_set, BodyCylinder)
                        and states == ("x_o", "y_o", "z_o", "psi_o")))
        if not vertical:
            continue
        label = unsafe_set.label
        if any(label == known for known, _ in pillars):
            raise ValueError(f"unsafe_sets: two pillars are both named {label!r}; give each its "
                             "own name (the side-classes name them)")
        pillars.append((label, (float(unsafe_set.center[0]), float(unsafe_set.center[1]))))
    return pillars


def winding_angle(positions: np.ndarray, center: Sequence[float]) -> float:
    """The signed angle (rad) the path's ``(x, y)`` sweeps about ``center``, counter-clockwise
    positive: the sum of each step's angle in ``(-pi, pi]`` (a step from or to the axis itself
    adds 0)."""
    points = np.asarray(positions, dtype=float)[:, :2] - np.asarray(center, dtype=float)
    first, second = points[:-1], points[1:]
    cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
    dot = np.einsum("ij,ij->i", first, second)
    return float(np.sum(np.arctan2(cross, dot)))


def pillar_side(positions: np.ndarray, center: Sequence[float]) -> str:
    """``"left"`` or ``"right"``: the side the path (T, >= 2; object centre ``x, y`` first)
    passes the pillar whose axis is at ``center`` (module docstring: the sign of the winding)."""
    return "right" if winding_angle(positions, center) > 0.0 else "left"


def side_label(label: str, positions: np.ndarray, pillars: Sequence[Pillar]) -> str:
    """``label`` with the side of each pillar appended (``right`` -> ``right/cylinder:left``);
    ``label`` itself without pillars."""
    parts = [label] + [f"{name}:{pillar_side(positions, center)}" for name, center in pillars]
    return "/".join(parts)


def parse_side_label(label: str) -> tuple[str, dict[str, str]]:
    """``"right/cylinder:left"`` -> ``("right", {"cylinder": "left"})``.

    Raises
    ------
    ValueError
        If a side part is not ``<pillar>:left`` or ``<pillar>:right`` or names a pillar twice.
    """
    base, *parts = label.split("/")
    sides: dict[str, str] = {}
    for part in parts:
        name, _, side = part.rpartition(":")
        if not name or side not in SIDES or name in sides:
            raise ValueError(f"label: {label!r}: expected '<class>/<pillar>:left' or "
                             f"'<class>/<pillar>:right' parts, got {part!r}")
        sides[name] = side
    return base, sides


def base_class(label: str) -> str:
    """The class a side-class splits (``right-noyaw/cylinder:left`` -> ``right-noyaw``)."""
    return label.split("/", 1)[0]


def direction_of(label: str) -> str:
    """The avoidance direction of a class label (``right-noyaw/cylinder:left`` -> ``right``)."""
    return base_class(label).partition("-")[0]


def opposite_labels(label: str) -> list[str]:
    """The side-classes that differ from ``label`` in the side of exactly one pillar, in the
    pillars' order."""
    base, sides = parse_side_label(label)
    out = []
    for name in sides:
        flipped: Mapping[str, str] = {**sides, name: "right" if sides[name] == "left" else "left"}
        out.append("/".join([base] + [f"{n}:{s}" for n, s in flipped.items()]))
    return out
