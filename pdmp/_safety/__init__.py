"""Safety criterion in style space (thesis 4.1): which style vectors make the motion
unsafe. Re-exports only:

* :mod:`pdmp._safety._sets` — the unsafe sets, their parsing and JSON;
* :mod:`pdmp._safety._solvers` — the exact one-step margin solvers (private);
* :mod:`pdmp._safety._criterion` — :class:`SafetyCriterion`, :class:`PrimitiveSafety`, margins;
* :mod:`pdmp._safety._nearest` — the thesis's QP (eq. 4.9), :func:`nearest_style_to_state`.
"""

from pdmp._safety._criterion import (
    PrimitiveSafety,
    SafetyCriterion,
    SafetyResult,
    StyleMargin,
    StyleSafety,
    preimage_distance,
    trajectory_signed_distances,
)
from pdmp._safety._nearest import NearestStyle, nearest_style_to_state
from pdmp._safety._sets import (
    UNSAFE_SET_KINDS,
    VELOCITY_SUFFIX,
    Ball,
    BodyCylinder,
    Bounds,
    Box,
    Cylinder,
    HalfSpace,
    UnsafeSet,
    parse_unsafe_sets,
    resolve_states,
    unsafe_sets_to_json,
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
