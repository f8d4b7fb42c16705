"""Seg-PDMPs: a mission cut into phases, one PDMP per phase (thesis chapter 5, DESIGN.md §1.6).

Offline
-------
1. **Segmentation** (thesis 5.2) of every demonstration ``q_d(t)`` (T, N) into phases, by one of

   * ``"zcv"`` — zero-crossing velocity: a boundary where ``qd_v = dq_v/dt`` of a chosen variable
     ``v`` changes sign, each side exceeding ``threshold`` in magnitude (hysteresis against noise);
   * ``"zcp"`` — zero-crossing position: a boundary where ``q_v - level`` changes sign, with the
     same hysteresis;
   * ``"labels"`` — explicit per-sample labels emitted by the demonstrator (a boundary where the
     label changes; carried through caches as a run-length string, :func:`encode_label_runs`).

   Two consecutive segments share their boundary sample. A segment shorter than ``min_phase_s``
   is merged into its neighbour (a crossing that close to another is noise).
2. **Per phase** ``p`` (thesis 5.4): its segments are expressed in the *phase frame* (a frame
   anchored at the segment's first state, see :class:`FrameRule`; the identity by default), and

   * a :class:`pdmp._parametric.PDMP` is fitted to them,
   * a GPR maps the phase's environment parameters ``r`` (k_p,) to the style vector (L_p,),
   * a GPR maps ``r`` to the execution time ``t_p`` (thesis eq. 5.1-5.2),
   * a GPR maps ``r`` to the regional goal ``g_p`` (N,), the segment's final state (eq. 5.3),

   each ``y_new = mean + K(r_new, R) K(R, R)^-1 (Y - mean)`` (the thesis's eq. 5.2-5.3 print
   ``K(R, r_new)^-1``; the inverse is of ``K(R, R)``), see :class:`pdmp._mapping.GPRMapping`.
   Environment-parameter columns may be declared categorical (``class_columns``: a homotopy
   class such as the side a course turns to): the phase's PDMP basis is shared, but each class
   gets its own three GPRs over the remaining columns, so no regression blends two classes.
3. **Phase decision** data: the phase transitions seen in the demonstrations, the sign of the
   segmentation quantity during each phase, and the centroid of each phase's decision features
   (supervised k-means: the centroid of a class is the mean of its labelled samples).

Online
------
Whenever a phase completes (at ``t_p``) the next one is decided (thesis 5.3), by

* ``"centroid"`` — the phase whose centroid is nearest to the decision features of what lies
  ahead (:class:`NearestCentroid`, inputs normalized by the training spread), or
* ``"criterion"`` — the segmentation criterion: a crossing ended the phase, so the next phase is
  the demonstrated successor whose sign is the opposite one (:meth:`PhaseDecider.decide`); on a
  measured state stream :class:`PhaseMonitor` detects the crossing itself,

or is named by the mission. Phases may repeat and come in orders never demonstrated.

Continuity across a switch
--------------------------
The next phase starts from the previous phase's final state ``(q, qd)`` exactly: the closed form
(:class:`pdmp._rollout.ClosedForm`) is run with ``q_init = q0 = q`` and ``qd_init = qd``. A
demonstration segment that starts moving (velocity ``v0``) would make the target forcing term
(which assumes a start at rest) carry an impulse; instead the free response of the initial
velocity, ``x_k = A^k [0, v0]`` of the discrete system, is subtracted from the segment before the
PDMP is fitted (*velocity compensation*). The trajectory being affine in ``qd_init`` (eq. 4.6), a
rollout with ``qd_init = v0`` gives the demonstrated segment back; with another initial velocity it
blends smoothly from it. The mission is therefore one run of the semi-implicit Euler recursion
whose parameters switch at the phase boundaries: position and velocity are continuous.

Regional goals and via-points
-----------------------------
A phase's target end state is the GPR regional goal ``g_p``, or the via-point given with the
mission for the phase that ends there (the GPR goal is then ignored, thesis 5.5.1); a via-point may
fix only some state variables (a mask). Because the trajectory is affine in the goal ``g``, the
attractor ``g'`` that puts the *last sample* exactly on the target is one division per variable:
``g' = (target - Phi_K s - psi_K,init q_init - psi_K,vel qd_init - psi_K,q0 q0) / psi_K,goal``
(``hit_goal_exactly``; otherwise ``g' = target`` and the DMP's lag leaves about 2.5 % of the
goal offset). The next phase is anchored at the target.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pdmp._checks import as_matrix, as_vector, check_positive
from pdmp._dmp import DMPGains, resample_uniform
from pdmp._files import save_npz_atomically
from pdmp._mapping import GPRMapping
from pdmp._model_io import ModelFileError, arrays_hash, read_checked
from pdmp._parametric import PDMP
from pdmp._rollout import ClosedForm, transition
from pdmp._ties import stable_argmin

__all__ = [
    "SEGMENTATION_METHODS",
    "DECISION_MODES",
    "SegmentationError",
    "encode_label_runs",
    "decode_label_runs",
    "labels_from_runs",
    "SegmentationCriterion",
    "Segment",
    "segment_demonstration",
    "WorldFrame",
    "PlanarFrame",
    "TranslationFrame",
    "FrameRule",
    "PhaseData",
    "collect_phase_data",
    "NearestCentroid",
    "PhaseDecider",
    "PhaseMonitor",
    "SegSettings",
    "PhasePrediction",
    "ClassMappings",
    "PhaseModel",
    "PhaseRequest",
    "PhasePlan",
    "MissionPlan",
    "SegPDMP",
    "velocity_free_response",
    "demonstration_counts",
    "max_steps",
    "switch_jumps",
    "save_seg_model",
    "load_seg_model",
    "SegModelError",
]

SEGMENTATION_METHODS = ("zcv", "zcp", "labels")
DECISION_MODES = ("centroid", "criterion", "named")
SEG_FORMAT_NAME = "pdmp-seg-model"
SEG_FORMAT_VERSION = 1


class SegmentationError(ValueError):
    """A demonstration that cannot be segmented as asked (no boundary, wrong phase count...)."""


class SegModelError(ModelFileError):
    """A seg-PDMP model file that cannot be used (format, version, scenario, config, damage);
    a :class:`pdmp._model_io.ModelFileError`, so callers handle both kinds of model alike."""


# ---------------------------------------------------------------------------------- labels
def _check_label(label: str, where: str) -> str:
    if not isinstance(label, str) or not label:
        raise SegmentationError(f"{where}: a label must be a non-empty string, got {label!r}")
    if any(c in label for c in ":;"):
        raise SegmentationError(f"{where}: label {label!r} may not contain ':' or ';'")
    return label


def encode_label_runs(labels: Sequence[str]) -> str:
    """Per-sample labels as a run-length string ``"P:812;S:843;U:901"`` (label:count)."""
    if len(labels) == 0:
        raise SegmentationError("labels: empty")
    runs: list[list[Any]] = []
    for i, label in enumerate(labels):
        _check_label(label, f"labels[{i}]")
        if runs and runs[-1][0] == label:
            runs[-1][1] += 1
        else:
            runs.append([label, 1])
    return ";".join(f"{label}:{count}" for label, count in runs)


def decode_label_runs(text: str) -> list[tuple[str, int]]:
    """Inverse of :func:`encode_label_runs`: a list of ``(label, count)``."""
    if not isinstance(text, str) or not text:
        raise SegmentationError(f"label runs: expected a string like 'A:10;B:5', got {text!r}")
    runs = []
    for i, item in enumerate(text.split(";")):
        label, sep, count = item.rpartition(":")
        if not sep or not count.isdigit() or int(count) < 1:
            raise SegmentationError(f"label runs: item {i} {item!r} is not 'label:count'")
        runs.append((_check_label(label, f"label runs item {i}"), int(count)))
    return runs


def labels_from_runs(text: str, n_samples: int | None = None) -> np.ndarray:
    """Per-sample labels (T,) from a run-length string; checks the total against ``n_samples``."""
    runs = decode_label_runs(text)
    labels = np.array([label for label, count in runs for _ in range(count)], dtype=object)
    if n_samples is not None and labels.shape[0] != n_samples:
        raise SegmentationError(
            f"label runs: cover {labels.shape[0]} samples but the demonstration has {n_samples}"
        )
    return labels


# ---------------------------------------------------------------------------------- criterion
@dataclass(frozen=True)
class SegmentationCriterion:
    """How demonstrations are cut into phases.

    Parameters
    ----------
    method : ``"zcv"`` (zero-crossing velocity), ``"zcp"`` (zero-crossing position) or
        ``"labels"`` (explicit per-sample labels).
    variable : index of the state variable whose velocity or position is watched.
    level : the position level of ``"zcp"`` (in the variable's unit).
    threshold : hysteresis: the watched quantity must exceed ``threshold`` in magnitude on both
        sides of a crossing (unit of the variable for ``"zcp"``, per second for ``"zcv"``).
    min_phase_s : segments shorter than this (seconds) are merged into their neighbour.
    """

    method: str = "labels"
    variable: int = 0
    level: float = 0.0
    threshold: float = 0.0
    min_phase_s: float = 0.0

    def __post_init__(self) -> None:
        if self.method not in SEGMENTATION_METHODS:
            raise ValueError(
                f"method: expected one of {list(SEGMENTATION_METHODS)}, got {self.method!r}"
            )
        if isinstance(self.variable, bool) or not isinstance(self.variable, int):
            raise ValueError(f"variable: expected an integer index, got {self.variable!r}")
        if self.variable < 0:
            raise ValueError(f"variable: must be >= 0, got {self.variable}")
        if not math.isfinite(self.level):
            raise ValueError(f"level: must be finite, got {self.level!r}")
        if not (math.isfinite(self.threshold) and self.threshold >= 0.0):
            raise ValueError(f"threshold: must be finite and >= 0, got {self.threshold!r}")
        if not (math.isfinite(self.min_phase_s) and self.min_phase_s >= 0.0):
            raise ValueError(f"min_phase_s: must be finite and >= 0, got {self.min_phase_s!r}")

    @property
    def is_physical(self) -> bool:
        """True for a criterion computed from the state (zcv, zcp), not from labels."""
        return self.method != "labels"

    def describe(self) -> str:
        if self.method == "zcv":
            return f"zero-crossing velocity of variable {self.variable}"
        if self.method == "zcp":
            return f"zero-crossing position of variable {self.variable} at level {self.level}"
        return "labels"

    def quantity(self, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """The watched quantity (T,): ``qd_v`` for zcv, ``q_v - level`` for zcp."""
        if not self.is_physical:
            raise ValueError("criterion: 'labels' has no state quantity to watch")
        if self.variable >= positions.shape[1]:
            raise ValueError(
                f"variable: index {self.variable} but the state has {positions.shape[1]} variables"
            )
        if self.method == "zcv":
            return velocities[:, self.variable]
        return positions[:, self.variable] - self.level

    def sign(self, q: np.ndarray, qd: np.ndarray) -> int:
        """Sign (-1, 0, +1) of the watched quantity at one state (N,), 0 inside the hysteresis."""
        value = float(self.quantity(np.atleast_2d(q), np.atleast_2d(qd))[0])
        if value > self.threshold:
            return 1
        if value < -self.threshold:
            return -1
        return 0

    def crossings(self, times: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Sample indices where the watched quantity changes sign (with hysteresis).

        Returns the index (in 1..T-2) of the sample nearest to each zero crossing.
        """
        velocities = np.gradient(positions, times, axis=0)
        value = self.quantity(positions, velocities)
        state = np.where(value > self.threshold, 1, np.where(value < -self.threshold, -1, 0))
        indices = []
        last_sign, last_index = 0, -1
        for k in np.flatnonzero(state):
            sign = int(state[k])
            if last_sign != 0 and sign != last_sign:
                # the crossing lies between last_index and k: take the sample nearest to zero
                window = np.arange(last_index, k + 1)
                indices.append(int(window[np.argmin(np.abs(value[window]))]))
            last_sign, last_index = sign, int(k)
        indices = [i for i in indices if 0 < i < len(times) - 1]
        return np.asarray(indices, dtype=int)


@dataclass(frozen=True)
class Segment:
    """One phase of one demonstration.

    Attributes
    ----------
    phase : phase name.
    times : (T_s,) seconds since the segment's start.
    positions : (T_s, N) in the demonstration's (world) frame.
    start_velocity, end_velocity : (N,) world-frame velocities at the segment's ends.
    start_index, end_index : sample indices in the demonstration (the end sample is shared with
        the next segment).
    """

    phase: str
    times: np.ndarray
    positions: np.ndarray
    start_velocity: np.ndarray
    end_velocity: np.ndarray
    start_index: int
    end_index: int

    @property
    def duration_s(self) -> float:
        return float(self.times[-1] - self.times[0])


def _merge_short(boundaries: list[int], times: np.ndarray, min_phase_s: float) -> list[int]:
    """Drop boundaries that would make a segment shorter than ``min_phase_s``."""
    if min_phase_s <= 0.0:
        return boundaries
    kept: list[int] = []
    start = 0
    for b in boundaries:
        if times[b] - times[start] >= min_phase_s:
            kept.append(b)
            start = b
    if kept and times[-1] - times[kept[-1]] < min_phase_s:
        kept.pop()
    return kept


def segment_demonstration(
    times: np.ndarray,
    positions: np.ndarray,
    criterion: SegmentationCriterion,
    labels: Sequence[str] | str | None = None,
    phase_names: Sequence[str] | None = None,
    name: str = "demonstration",
) -> list[Segment]:
    """Cut one demonstration into phases.

    Parameters
    ----------
    times : (T,) seconds, strictly increasing.
    positions : (T, N).
    criterion : the segmentation criterion.
    labels : per-sample labels (T,) or their run-length string; required for ``"labels"``.
    phase_names : the phase of each segment in order, required for ``"zcv"``/``"zcp"`` (the
        count found must match); for ``"labels"`` the labels name the phases (checked against
        ``phase_names`` when given).
    name : how errors refer to this demonstration.

    Returns
    -------
    segments : list of :class:`Segment`, in time order.

    Raises
    ------
    SegmentationError
        No boundary detected, a phase count that does not match ``phase_names``, missing or
        mismatched labels.
    """
    times = as_vector(times, f"{name} times")
    positions = as_matrix(positions, f"{name} positions")
    if positions.shape[0] != times.shape[0]:
        raise SegmentationError(
            f"{name}: {positions.shape[0]} position samples but {times.shape[0]} times"
        )
    if times.shape[0] < 5:
        raise SegmentationError(f"{name}: needs at least 5 samples to be segmented")
    if np.any(np.diff(times) <= 0.0):
        raise SegmentationError(f"{name} times: must be strictly increasing")
    if criterion.method == "labels":
        if labels is None:
            raise SegmentationError(
                f"{name}: segmentation by labels but the demonstration carries no labels"
            )
        sample_labels = (labels_from_runs(labels, len(times)) if isinstance(labels, str)
                         else np.asarray(list(labels), dtype=object))
        if sample_labels.shape[0] != times.shape[0]:
            raise SegmentationError(
                f"{name}: {sample_labels.shape[0]} labels for {times.shape[0]} samples"
            )
        for i, label in enumerate(sample_labels):
            _check_label(label, f"{name} labels[{i}]")
        boundaries = [int(k) for k in np.flatnonzero(sample_labels[1:] != sample_labels[:-1]) + 1]
        boundaries = [b for b in boundaries if b < len(times) - 1]
        starts = [0, *boundaries]
        names = [str(sample_labels[k]) for k in starts]
        if len(starts) < 2:
            raise SegmentationError(
                f"{name}: no boundary detected (every sample is labelled {names[0]!r}); a "
                "seg-PDMP needs at least two phases per demonstration"
            )
        if phase_names is not None and list(phase_names) != names:
            raise SegmentationError(
                f"{name}: labels give phases {names}, expected {list(phase_names)}"
            )
    else:
        if criterion.variable >= positions.shape[1]:
            raise SegmentationError(
                f"{name}: criterion variable {criterion.variable} but the state has "
                f"{positions.shape[1]} variables"
            )
        crossings = [int(b) for b in criterion.crossings(times, positions)]
        boundaries = _merge_short(crossings, times, criterion.min_phase_s)
        if not boundaries:
            raise SegmentationError(
                f"{name}: no boundary detected by {criterion.describe()} (threshold "
                f"{criterion.threshold}); check the variable, level and threshold"
            )
        if phase_names is None:
            raise SegmentationError(
                f"{name}: segmentation by {criterion.method} needs phase_names for its segments"
            )
        if len(phase_names) != len(boundaries) + 1:
            raise SegmentationError(
                f"{name}: {criterion.describe()} found {len(boundaries) + 1} phases, "
                f"phase_names lists {len(phase_names)} ({list(phase_names)})"
            )
        names = [str(p) for p in phase_names]
    velocities = np.gradient(positions, times, axis=0)
    edges = [0, *boundaries, len(times) - 1]
    segments = []
    for phase_name, start, end in zip(names, edges[:-1], edges[1:], strict=True):
        if end - start < 2:
            raise SegmentationError(
                f"{name}: phase {phase_name!r} spans only {end - start + 1} samples; "
                "raise min_phase_s or the threshold"
            )
        segments.append(Segment(
            phase=phase_name,
            times=times[start:end + 1] - times[start],
            positions=positions[start:end + 1].copy(),
            start_velocity=velocities[start].copy(),
            end_velocity=velocities[end].copy(),
            start_index=int(start),
            end_index=int(end),
        ))
    return segments


# ---------------------------------------------------------------------------------- frames
class WorldFrame:
    """The identity phase frame: phases are learned and planned in world coordinates."""

    def positions_to_local(self, positions: np.ndarray) -> np.ndarray:
        return np.asarray(positions, dtype=float).copy()

    def positions_to_world(self, positions: np.ndarray) -> np.ndarray:
        return np.asarray(positions, dtype=float).copy()

    def velocities_to_local(self, velocities: np.ndarray) -> np.ndarray:
        return np.asarray(velocities, dtype=float).copy()

    def velocities_to_world(self, velocities: np.ndarray) -> np.ndarray:
        return np.asarray(velocities, dtype=float).copy()


class PlanarFrame:
    """A planar pose frame anchored at a state: translate by ``(x0, y0)``, rotate by ``theta0``.

    For a state with planar position ``(x, y)`` at indices ``x_index, y_index`` and heading
    ``theta`` (rad) at ``heading_index`` (other variables pass through unchanged)::

        [x_l, y_l] = R(-theta0) [x - x0, y - y0],   theta_l = theta - theta0
        [xd_l, yd_l] = R(-theta0) [xd, yd],          thetad_l = thetad

    Parameters
    ----------
    anchor : (N,) the world state whose pose becomes the origin of the frame.
    """

    def __init__(self, anchor: np.ndarray, x_index: int = 0, y_index: int = 1,
                 heading_index: int = 2) -> None:
        anchor = as_vector(anchor, "anchor")
        for value, label in ((x_index, "x_index"), (y_index, "y_index"),
                             (heading_index, "heading_index")):
            if not 0 <= value < anchor.shape[0]:
                raise ValueError(f"{label}: {value} outside a state of {anchor.shape[0]} variables")
        self.x_index, self.y_index, self.heading_index = x_index, y_index, heading_index
        self.origin = anchor[[x_index, y_index]].copy()
        self.heading = float(anchor[heading_index])
        cos, sin = math.cos(self.heading), math.sin(self.heading)
        self._to_world = np.array([[cos, -sin], [sin, cos]])

    def _rotate(self, values: np.ndarray, matrix: np.ndarray) -> np.ndarray:
        out = np.array(values, dtype=float, copy=True)
        flat = out.reshape(-1, out.shape[-1])
        xy = flat[:, [self.x_index, self.y_index]] @ matrix.T
        flat[:, self.x_index], flat[:, self.y_index] = xy[:, 0], xy[:, 1]
        return out

    def positions_to_local(self, positions: np.ndarray) -> np.ndarray:
        out = np.array(positions, dtype=float, copy=True)
        flat = out.reshape(-1, out.shape[-1])
        flat[:, self.x_index] -= self.origin[0]
        flat[:, self.y_index] -= self.origin[1]
        flat[:, self.heading_index] -= self.heading
        return self._rotate(out, self._to_world.T)

    def positions_to_world(self, positions: np.ndarray) -> np.ndarray:
        out = self._rotate(positions, self._to_world)
        flat = out.reshape(-1, out.shape[-1])
        flat[:, self.x_index] += self.origin[0]
        flat[:, self.y_index] += self.origin[1]
        flat[:, self.heading_index] += self.heading
        return out

    def velocities_to_local(self, velocities: np.ndarray) -> np.ndarray:
        return self._rotate(velocities, self._to_world.T)

    def velocities_to_world(self, velocities: np.ndarray) -> np.ndarray:
        return self._rotate(velocities, self._to_world)


class TranslationFrame:
    """A frame translated to the centroid of several planar positions of an anchor state.

    For a state holding R planar positions ``(x_r, y_r)`` at the index pairs ``xy_pairs`` (a team
    of R robots), the origin is their mean ``o = mean_r anchor[(x_r, y_r)]`` and every pair moves
    by it, ``(x_r, y_r)_l = (x_r, y_r) - o``; headings, joints and velocities are unchanged (the
    team keeps the world's orientation, so a phase learned once runs wherever the team stands).

    Parameters
    ----------
    anchor : (N,) the world state whose position centroid becomes the origin.
    xy_pairs : R pairs of indices ``(x_index, y_index)``.
    """

    def __init__(self, anchor: np.ndarray, xy_pairs: Sequence[Sequence[int]]) -> None:
        anchor = as_vector(anchor, "anchor")
        pairs = np.asarray(xy_pairs, dtype=int).reshape(-1, 2)
        if pairs.size == 0 or pairs.min() < 0 or pairs.max() >= anchor.shape[0]:
            raise ValueError(f"xy_pairs: {pairs.tolist()} outside a state of "
                             f"{anchor.shape[0]} variables")
        self.x_indices, self.y_indices = pairs[:, 0], pairs[:, 1]
        self.origin = np.array([anchor[self.x_indices].mean(), anchor[self.y_indices].mean()])

    def _shift(self, positions: np.ndarray, sign: float) -> np.ndarray:
        out = np.array(positions, dtype=float, copy=True)
        flat = out.reshape(-1, out.shape[-1])
        flat[:, self.x_indices] += sign * self.origin[0]
        flat[:, self.y_indices] += sign * self.origin[1]
        return out

    def positions_to_local(self, positions: np.ndarray) -> np.ndarray:
        return self._shift(positions, -1.0)

    def positions_to_world(self, positions: np.ndarray) -> np.ndarray:
        return self._shift(positions, 1.0)

    def velocities_to_local(self, velocities: np.ndarray) -> np.ndarray:
        return np.asarray(velocities, dtype=float).copy()

    def velocities_to_world(self, velocities: np.ndarray) -> np.ndarray:
        return np.asarray(velocities, dtype=float).copy()


@dataclass(frozen=True)
class FrameRule:
    """Which frame a phase is learned and planned in.

    ``kind = "world"``: the identity (phases keep world coordinates; an arm in a fixed workcell).
    ``kind = "planar"``: a :class:`PlanarFrame` anchored at the phase's start pose, so a phase
    learned once runs from wherever the previous one ended (a vehicle's course, recombined).
    ``kind = "translation"``: a :class:`TranslationFrame` at the centroid of the ``xy_pairs``
    positions of the phase's start state (a team of robots moving along a fixed mission axis).
    """

    kind: str = "world"
    x_index: int = 0
    y_index: int = 1
    heading_index: int = 2
    xy_pairs: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("world", "planar", "translation"):
            raise ValueError(f"frame: expected 'world' or 'planar' (or 'translation' with "
                             f"xy_pairs), got {self.kind!r}")
        object.__setattr__(self, "xy_pairs",
                           tuple((int(x), int(y)) for x, y in self.xy_pairs))
        if self.kind == "translation" and not self.xy_pairs:
            raise ValueError("xy_pairs: a translation frame needs at least one (x, y) pair")

    def at(self, anchor: np.ndarray) -> WorldFrame | PlanarFrame | TranslationFrame:
        """The frame anchored at a world state (N,)."""
        if self.kind == "world":
            return WorldFrame()
        if self.kind == "translation":
            return TranslationFrame(anchor, self.xy_pairs)
        return PlanarFrame(anchor, self.x_index, self.y_index, self.heading_index)


# ---------------------------------------------------------------------------------- data
@dataclass
class PhaseData:
    """Training data of one phase, in its phase frames.

    Attributes
    ----------
    times : M_p arrays (T_m,) seconds from the segment's start.
    positions : M_p arrays (T_m, N), each in the frame anchored at its first state.
    start_velocities : (M_p, N) velocity at each segment's start, in its phase frame.
    env_params : (M_p, k_p) environment parameters of each segment.
    decision_features : (M_p, k_d) features for the centroid decision, or None.
    """

    times: list[np.ndarray]
    positions: list[np.ndarray]
    start_velocities: np.ndarray
    env_params: np.ndarray
    decision_features: np.ndarray | None = None

    def __post_init__(self) -> None:
        count = len(self.positions)
        if len(self.times) != count:
            raise ValueError(f"times: {len(self.times)} segments but positions has {count}")
        self.start_velocities = as_matrix(self.start_velocities, "start_velocities")
        self.env_params = as_matrix(self.env_params, "env_params")
        if self.start_velocities.shape[0] != count:
            raise ValueError(
                f"start_velocities: {self.start_velocities.shape[0]} rows for {count} segments"
            )
        if self.env_params.shape[0] != count:
            raise ValueError(
                f"env_params: {self.env_params.shape[0]} rows for {count} segments; every "
                "segment of a phase needs its own environment parameters"
            )
        if self.decision_features is not None:
            self.decision_features = as_matrix(self.decision_features, "decision_features")
            if self.decision_features.shape[0] != count:
                raise ValueError(
                    f"decision_features: {self.decision_features.shape[0]} rows for {count} "
                    "segments"
                )


def collect_phase_data(
    segments: Sequence[Sequence[Segment]],
    env_params: Sequence[Sequence[np.ndarray]],
    frame_rule: FrameRule | None = None,
    decision_features: Sequence[Sequence[np.ndarray]] | None = None,
) -> dict[str, PhaseData]:
    """Group the segments of all demonstrations by phase, in their phase frames.

    Parameters
    ----------
    segments : per demonstration, its segments (from :func:`segment_demonstration`).
    env_params : per demonstration, one (k_p,) vector per segment (the phase's environment
        parameters; every segment of a phase must have the same k_p).
    frame_rule : phase frames (default: world).
    decision_features : per demonstration, one (k_d,) vector per segment, or None.

    Returns
    -------
    phases : phase name -> :class:`PhaseData`, in order of first appearance.
    """
    frame_rule = frame_rule or FrameRule()
    if len(env_params) != len(segments):
        raise ValueError(
            f"env_params: given for {len(env_params)} demonstrations, segments for {len(segments)}"
        )
    if decision_features is not None and len(decision_features) != len(segments):
        raise ValueError(
            f"decision_features: given for {len(decision_features)} demonstrations, segments "
            f"for {len(segments)}"
        )
    grouped: dict[str, dict[str, list]] = {}
    for m, demo_segments in enumerate(segments):
        if len(env_params[m]) != len(demo_segments):
            raise ValueError(
                f"demonstration {m}: {len(demo_segments)} phases but {len(env_params[m])} "
                "environment-parameter vectors (mismatched counts)"
            )
        if decision_features is not None and len(decision_features[m]) != len(demo_segments):
            raise ValueError(
                f"demonstration {m}: {len(demo_segments)} phases but "
                f"{len(decision_features[m])} decision-feature vectors (mismatched counts)"
            )
        for i, segment in enumerate(demo_segments):
            frame = frame_rule.at(segment.positions[0])
            entry = grouped.setdefault(
                segment.phase, {"times": [], "positions": [], "velocities": [], "env": [],
                                "decision": []}
            )
            entry["times"].append(segment.times)
            entry["positions"].append(frame.positions_to_local(segment.positions))
            entry["velocities"].append(frame.velocities_to_local(segment.start_velocity))
            entry["env"].append(as_vector(env_params[m][i],
                                          f"demonstration {m} phase {i} env_params"))
            if decision_features is not None:
                entry["decision"].append(as_vector(
                    decision_features[m][i], f"demonstration {m} phase {i} decision_features"
                ))
    phases = {}
    for name, entry in grouped.items():
        widths = {len(e) for e in entry["env"]}
        if len(widths) != 1:
            raise ValueError(
                f"phase {name!r}: its segments have environment parameters of different "
                f"lengths {sorted(widths)}"
            )
        phases[name] = PhaseData(
            entry["times"], entry["positions"], np.vstack(entry["velocities"]),
            np.vstack(entry["env"]),
            np.vstack(entry["decision"]) if decision_features is not None else None,
        )
    return phases


# ---------------------------------------------------------------------------------- decision
class NearestCentroid:
    """Supervised k-means: one centroid per label, the nearest one decides.

    ``fit(features (M, k), labels (M,))`` normalizes each column by its training spread and sets
    centroid ``c_j = mean of the normalized features labelled j``; ``predict(x (k,))`` returns the
    label ``argmin_j |x_n - c_j|`` and the distances (J,).
    """

    def fit(self, features: np.ndarray, labels: Sequence[str]) -> NearestCentroid:
        features = as_matrix(features, "decision_features")
        labels = [str(label) for label in labels]
        if len(labels) != features.shape[0]:
            raise ValueError(
                f"labels: {len(labels)} labels for {features.shape[0]} decision-feature rows"
            )
        if len(set(labels)) < 1:
            raise ValueError("labels: need at least one labelled sample")
        self.mean_ = features.mean(axis=0)
        std = features.std(axis=0)
        self.scale_ = np.where(std > 1e-12 * (1.0 + np.abs(self.mean_)), std, 1.0)
        normalized = (features - self.mean_) / self.scale_
        self.labels_ = list(dict.fromkeys(labels))
        self.centroids_ = np.vstack([
            normalized[[i for i, label in enumerate(labels) if label == name]].mean(axis=0)
            for name in self.labels_
        ])
        return self

    @property
    def n_features(self) -> int:
        return int(self.centroids_.shape[1])

    def distances(self, features: np.ndarray) -> np.ndarray:
        """Distance (J,) of one feature vector (k,) to every centroid, normalized units."""
        features = as_vector(features, "decision_features", self.n_features)
        normalized = (features - self.mean_) / self.scale_
        return np.linalg.norm(self.centroids_ - normalized, axis=1)

    def predict(self, features: np.ndarray, allowed: Sequence[str] | None = None) -> str:
        """Label of the nearest centroid, optionally among ``allowed`` labels only."""
        distances = self.distances(features)
        if allowed is not None:
            mask = np.array([label in allowed for label in self.labels_])
            if not mask.any():
                raise ValueError(f"allowed: none of {list(allowed)} is a known phase")
            distances = np.where(mask, distances, np.inf)
        return self.labels_[stable_argmin(distances)]


class PhaseDecider:
    """Chooses the next phase whenever one completes (thesis 5.3).

    Parameters
    ----------
    mode : ``"centroid"`` (nearest centroid on decision features), ``"criterion"`` (the
        demonstrated successor across a crossing of the segmentation criterion) or ``"named"``
        (the mission names every phase; no decision data needed).
    criterion : the segmentation criterion (``"criterion"`` needs a zcv or zcp one).

    Attributes (after :meth:`fit`)
    ------------------------------
    successors_ : phase -> phases that followed it in some demonstration ("" = mission start).
    signatures_ : phase -> sign (+1/-1) of the criterion quantity during it (0: inconsistent).
    centroids_ : the :class:`NearestCentroid` (centroid mode).
    """

    def __init__(self, mode: str = "named", criterion: SegmentationCriterion | None = None
                 ) -> None:
        if mode not in DECISION_MODES:
            raise ValueError(f"decision: expected one of {list(DECISION_MODES)}, got {mode!r}")
        if mode == "criterion" and (criterion is None or not criterion.is_physical):
            raise ValueError(
                "decision: 'criterion' needs a zero-crossing (zcv or zcp) segmentation criterion"
            )
        self.mode = mode
        self.criterion = criterion
        self.successors_: dict[str, list[str]] = {}
        self.signatures_: dict[str, int] = {}
        self.centroids_: NearestCentroid | None = None

    def fit(
        self,
        segments: Sequence[Sequence[Segment]],
        phase_data: Mapping[str, PhaseData] | None = None,
    ) -> PhaseDecider:
        """Learn transitions, signatures and (centroid mode) centroids from the segments."""
        successors: dict[str, list[str]] = {}
        for demo_segments in segments:
            previous = ""
            for segment in demo_segments:
                following = successors.setdefault(previous, [])
                if segment.phase not in following:
                    following.append(segment.phase)
                previous = segment.phase
        self.successors_ = successors
        if self.criterion is not None and self.criterion.is_physical:
            signs: dict[str, set[int]] = {}
            for demo_segments in segments:
                for segment in demo_segments:
                    velocities = np.gradient(segment.positions, segment.times, axis=0)
                    value = self.criterion.quantity(segment.positions, velocities)
                    signs.setdefault(segment.phase, set()).add(int(np.sign(np.median(value))))
            self.signatures_ = {p: (s.pop() if len(s) == 1 else 0) for p, s in signs.items()}
        if self.mode == "centroid":
            if phase_data is None or any(d.decision_features is None for d in phase_data.values()):
                raise ValueError(
                    "decision: 'centroid' needs decision features for every phase's segments"
                )
            features = np.vstack([d.decision_features for d in phase_data.values()])
            labels = [p for p, d in phase_data.items() for _ in range(len(d.positions))]
            self.centroids_ = NearestCentroid().fit(features, labels)
        return self

    def decide(
        self,
        previous: str | None,
        decision_features: np.ndarray | None = None,
        known: Sequence[str] | None = None,
    ) -> str:
        """The next phase after ``previous`` (None at the mission start).

        ``centroid``: nearest centroid of ``decision_features`` over all phases (so phases may
        repeat and recombine in orders never demonstrated). ``criterion``: among the
        demonstrated successors of ``previous``, the one whose criterion sign is opposite to
        ``previous``'s (a crossing ended it); a single successor is taken as is.
        """
        if self.mode == "centroid":
            if decision_features is None:
                raise ValueError("decision_features: needed by the centroid phase decision")
            assert self.centroids_ is not None
            return self.centroids_.predict(decision_features)
        if self.mode == "named":
            raise ValueError("phase: the mission must name every phase (decision mode 'named')")
        key = "" if previous is None else previous
        candidates = self.successors_.get(key, [])
        if not candidates:
            raise ValueError(
                f"phase decision: no demonstrated phase follows {previous!r}; name the phase"
            )
        if len(candidates) == 1:
            return candidates[0]
        wanted = -self.signatures_.get(key, 0)
        matching = [p for p in candidates if wanted != 0 and self.signatures_.get(p) == wanted]
        if len(matching) != 1:
            raise ValueError(
                f"phase decision: after {previous!r} the criterion cannot choose among "
                f"{candidates}; name the phase"
            )
        return matching[0]

    def to_json(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "mode": self.mode,
            "successors": self.successors_,
            "signatures": self.signatures_,
            "criterion": None if self.criterion is None else {
                "method": self.criterion.method, "variable": self.criterion.variable,
                "level": self.criterion.level, "threshold": self.criterion.threshold,
                "min_phase_s": self.criterion.min_phase_s,
            },
        }
        if self.centroids_ is not None:
            data["centroid_labels"] = self.centroids_.labels_
        return data

    def centroid_arrays(self) -> dict[str, np.ndarray]:
        if self.centroids_ is None:
            return {}
        return {"mean": self.centroids_.mean_, "scale": self.centroids_.scale_,
                "centroids": self.centroids_.centroids_}

    @classmethod
    def from_json(cls, data: dict[str, Any], arrays: dict[str, np.ndarray]) -> PhaseDecider:
        criterion = None if data.get("criterion") is None else SegmentationCriterion(
            **data["criterion"])
        decider = cls(data["mode"], criterion)
        decider.successors_ = {str(k): list(v) for k, v in data["successors"].items()}
        decider.signatures_ = {str(k): int(v) for k, v in data["signatures"].items()}
        if "centroid_labels" in data:
            centroids = NearestCentroid()
            centroids.labels_ = list(data["centroid_labels"])
            centroids.mean_ = np.asarray(arrays["mean"], dtype=float)
            centroids.scale_ = np.asarray(arrays["scale"], dtype=float)
            centroids.centroids_ = np.asarray(arrays["centroids"], dtype=float)
            decider.centroids_ = centroids
        return decider


class PhaseMonitor:
    """Online phase tracking on a stream of measured states by the segmentation criterion.

    ``update(q, qd)`` returns the name of the new phase when the watched quantity crosses zero
    (leaves the hysteresis band on the other side), else None.

    Parameters
    ----------
    decider : a fitted :class:`PhaseDecider` with a zcv/zcp criterion.
    first_phase : the phase the stream starts in (default: decided from the mission start).
    """

    def __init__(self, decider: PhaseDecider, first_phase: str | None = None) -> None:
        if decider.criterion is None or not decider.criterion.is_physical:
            raise ValueError("PhaseMonitor: needs a zero-crossing segmentation criterion")
        self.decider = decider
        self.criterion = decider.criterion
        self.phase = first_phase if first_phase is not None else decider.decide(None)
        self._sign = 0
        self.history: list[str] = [self.phase]

    def update(self, q: np.ndarray, qd: np.ndarray) -> str | None:
        """Feed one measured state (N,), (N,); returns the new phase on a completed phase."""
        sign = self.criterion.sign(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        if sign == 0:
            return None
        if self._sign == 0 or sign == self._sign:
            self._sign = sign
            return None
        self._sign = sign
        self.phase = self.decider.decide(self.phase)
        self.history.append(self.phase)
        return self.phase


# ---------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class SegSettings:
    """Learning and planning settings shared by every phase.

    Parameters
    ----------
    n_phase_points, energy_threshold, n_kernels, basis_fit : the per-phase PDMP (see
        :class:`pdmp._parametric.PDMP`).
    velocity_compensation : subtract each segment's initial-velocity free response before fitting
        (see the module docstring); off, a segment that starts moving is fitted as if at rest.
    hit_goal_exactly : solve the attractor so that each phase's last sample is on its target.
    min_duration_fraction : a predicted ``t_p`` is clipped below at this fraction of the
        shortest demonstrated one.
    """

    n_phase_points: int = 201
    energy_threshold: float = 0.9
    n_kernels: int = 50
    basis_fit: str = "lwr"
    velocity_compensation: bool = True
    hit_goal_exactly: bool = True
    min_duration_fraction: float = 0.25

    def __post_init__(self) -> None:
        if self.n_phase_points < 3:
            raise ValueError("n_phase_points: must be at least 3")
        if not 0.0 < self.energy_threshold <= 1.0:
            raise ValueError("energy_threshold: must be in (0, 1]")
        if self.n_kernels < 2:
            raise ValueError("n_kernels: must be at least 2")
        if self.basis_fit not in ("lwr", "least_squares"):
            raise ValueError("basis_fit: expected 'lwr' or 'least_squares'")
        if not 0.0 < self.min_duration_fraction <= 1.0:
            raise ValueError("min_duration_fraction: must be in (0, 1]")


def velocity_free_response(duration_s: float, n_samples: int, start_velocity: np.ndarray,
                           gains: DMPGains) -> np.ndarray:
    """Position part of the free response ``x_k = A^k [0, v0]`` on a uniform grid.

    Parameters
    ----------
    duration_s : ``tau``; the grid is ``n_samples`` points over ``[0, tau]``.
    start_velocity : (N,) ``v0``.

    Returns
    -------
    positions : (n_samples, N), zero at k = 0.
    """
    check_positive(duration_s, "duration_s")
    start_velocity = as_vector(start_velocity, "start_velocity")
    dt = duration_s / (n_samples - 1)
    matrix, _ = transition(dt, duration_s, gains)
    state = np.array([0.0, 1.0])
    response = np.empty(n_samples)
    for k in range(n_samples):
        response[k] = state[0]
        state = matrix @ state
    return response[:, None] * start_velocity[None, :]


@dataclass(frozen=True)
class PhasePrediction:
    """GPR outputs for one phase in one environment: style (L_p,), ``t_p`` (s), ``g_p`` (N,)
    in the phase frame, and the normalized GP variance of the style prediction."""

    style: np.ndarray
    duration_s: float
    goal: np.ndarray
    variance: float


class ClassMappings(NamedTuple):
    """The three GPRs of one class of a phase (from the continuous environment parameters)."""

    style: GPRMapping
    time: GPRMapping
    goal: GPRMapping


def _class_key(values: np.ndarray) -> tuple[float, ...]:
    return tuple(float(round(v, 9)) for v in values)


class PhaseModel:
    """One phase: its PDMP and the GPRs for style, execution time and regional goal.

    Environment-parameter columns listed in ``class_columns`` are categorical (a homotopy class,
    such as the side a course turns to): the PDMP basis is shared by the whole phase, but each
    class has its own three GPRs over the remaining (continuous) columns, so a regression never
    blends two classes (DESIGN.md §1.3: decide the class first, then regress within it).

    Parameters
    ----------
    pdmp : fitted on the phase's (velocity-compensated) segments, in the phase frame.
    mappings : class key (values of the class columns) -> :class:`ClassMappings`, each fitted
        from the continuous columns ``r_c`` to the style (L_p,), ``t_p`` (1,) and ``g_p`` (N,).
    env_params_train : (M_p, k_p) all columns.
    class_columns : indices of the categorical columns (empty: one class).
    min_duration_s : lower clip of predicted execution times.
    """

    def __init__(self, pdmp: PDMP, mappings: Mapping[tuple[float, ...], ClassMappings],
                 env_params_train: np.ndarray, class_columns: Sequence[int],
                 min_duration_s: float) -> None:
        self.pdmp = pdmp
        self.mappings = dict(mappings)
        self.env_params_train = as_matrix(env_params_train, "env_params_train")
        self.class_columns = tuple(int(c) for c in class_columns)
        self.continuous_columns = tuple(c for c in range(self.env_params_train.shape[1])
                                        if c not in self.class_columns)
        self.min_duration_s = float(min_duration_s)

    @property
    def n_env_params(self) -> int:
        return int(self.env_params_train.shape[1])

    @classmethod
    def fit(cls, data: PhaseData, settings: SegSettings, name: str = "phase",
            class_columns: Sequence[int] = ()) -> PhaseModel:
        """Fit the phase's PDMP (after velocity compensation) and its GPRs per class."""
        count = len(data.positions)
        if count < 2:
            raise ValueError(
                f"phase {name!r}: has {count} demonstration segment(s); a PDMP needs at least 2"
            )
        n_env = data.env_params.shape[1]
        class_columns = tuple(int(c) for c in class_columns)
        if any(not 0 <= c < n_env for c in class_columns):
            raise ValueError(f"class_columns: {list(class_columns)} outside the phase's {n_env} "
                             f"environment parameters")
        continuous = [c for c in range(n_env) if c not in class_columns]
        if not continuous:
            raise ValueError(f"phase {name!r}: needs at least one continuous environment "
                             "parameter besides the class columns")
        n_dims = as_matrix(data.positions[0], f"phase {name!r} segment 0").shape[1]
        pdmp = PDMP(n_dims, settings.n_phase_points, settings.energy_threshold,
                    settings.n_kernels, settings.basis_fit)
        grid_times, grid_positions, durations, goals = [], [], [], []
        for m, (seg_times, seg_positions) in enumerate(zip(data.times, data.positions,
                                                           strict=True)):
            seg_times = as_vector(seg_times, f"phase {name!r} segment {m} times")
            seg_positions = as_matrix(seg_positions, f"phase {name!r} segment {m} positions",
                                      n_cols=n_dims)
            duration = float(seg_times[-1] - seg_times[0])
            check_positive(duration, f"phase {name!r} segment {m} duration")
            resampled = resample_uniform(seg_times, seg_positions, settings.n_phase_points)
            if settings.velocity_compensation:
                resampled = resampled - velocity_free_response(
                    duration, settings.n_phase_points, data.start_velocities[m], pdmp.gains
                )
            grid_times.append(np.linspace(0.0, duration, settings.n_phase_points))
            grid_positions.append(resampled)
            durations.append(duration)
            goals.append(seg_positions[-1])
        pdmp.fit(grid_times, grid_positions)
        env = data.env_params
        durations_column = np.asarray(durations)[:, None]
        goals_matrix = np.vstack(goals)
        keys = [_class_key(row[list(class_columns)]) for row in env]
        mappings = {}
        for key in dict.fromkeys(keys):
            rows = [i for i, k in enumerate(keys) if k == key]
            label = f"phase {name!r}" + (f" class {key}" if class_columns else "")
            if len(rows) < 2:
                raise ValueError(f"{label}: has {len(rows)} demonstration segment; its GPRs "
                                 "need at least 2")
            inputs = env[np.ix_(rows, continuous)]
            try:
                mappings[key] = ClassMappings(
                    GPRMapping().fit(inputs, pdmp.style_matrix_[rows]),
                    GPRMapping().fit(inputs, durations_column[rows]),
                    GPRMapping().fit(inputs, goals_matrix[rows]),
                )
            except ValueError as error:
                raise ValueError(f"{label}: {error}") from None
        return cls(pdmp, mappings, env, class_columns,
                   settings.min_duration_fraction * float(np.min(durations)))

    def mappings_for(self, env_params: np.ndarray) -> tuple[ClassMappings, np.ndarray]:
        """The class's GPRs and the continuous inputs for environment parameters (k_p,)."""
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        key = _class_key(env_params[list(self.class_columns)])
        if key not in self.mappings:
            raise ValueError(
                f"env_params: class {key} (columns {list(self.class_columns)}) was never "
                f"demonstrated for this phase; known classes {sorted(self.mappings)}"
            )
        return self.mappings[key], env_params[list(self.continuous_columns)]

    def predict(self, env_params: np.ndarray) -> PhasePrediction:
        """Style, ``t_p`` (eq. 5.2) and ``g_p`` (eq. 5.3) for environment parameters (k_p,)."""
        mappings, inputs = self.mappings_for(env_params)
        style = mappings.style.predict(inputs)
        duration = float(mappings.time.predict_mean(inputs)[0])
        goal = mappings.goal.predict_mean(inputs)
        return PhasePrediction(np.asarray(style.mean, dtype=float),
                               max(duration, self.min_duration_s), goal, float(style.variance))

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {f"pdmp.{k}": v for k, v in self.pdmp.to_arrays().items()}
        keys = list(self.mappings)
        arrays["class_keys"] = np.array(keys, dtype=float).reshape(len(keys), -1)
        arrays["class_columns"] = np.array(self.class_columns, dtype=np.int64)
        for j, key in enumerate(keys):
            for prefix, mapping in zip(("style_map", "time_map", "goal_map"), self.mappings[key],
                                       strict=True):
                arrays.update({f"class{j}.{prefix}.{k}": v for k, v in mapping.to_arrays().items()})
        arrays["env_params_train"] = self.env_params_train
        arrays["min_duration_s"] = np.array([self.min_duration_s])
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> PhaseModel:
        def part(prefix: str) -> dict[str, np.ndarray]:
            return {k[len(prefix) + 1:]: v for k, v in arrays.items()
                    if k.startswith(prefix + ".")}

        pdmp = PDMP.from_arrays(part("pdmp"))
        mappings = {}
        for j, row in enumerate(np.asarray(arrays["class_keys"], dtype=float)):
            maps = ClassMappings(*(GPRMapping.from_arrays(part(f"class{j}.{prefix}"))
                                   for prefix in ("style_map", "time_map", "goal_map")))
            if maps.style.alpha_.shape[1] != pdmp.n_styles:
                raise ValueError("style mapping outputs do not match the PDMP's style length")
            mappings[_class_key(row)] = maps
        return cls(pdmp, mappings, arrays["env_params_train"],
                   [int(c) for c in arrays["class_columns"]],
                   float(arrays["min_duration_s"][0]))


@dataclass(frozen=True)
class PhaseRequest:
    """One step of a mission.

    Attributes
    ----------
    env_params : (k_p,) environment parameters of this phase.
    phase : the phase name, or None to decide it online.
    decision_features : (k_d,) for the centroid decision (when ``phase`` is None).
    goal : (N,) world-frame target end state overriding the GPR regional goal (a via-point or
        the mission goal), or None.
    goal_mask : (N,) bools, which entries of ``goal`` apply (default: all).
    """

    env_params: np.ndarray
    phase: str | None = None
    decision_features: np.ndarray | None = None
    goal: np.ndarray | None = None
    goal_mask: np.ndarray | None = None


@dataclass(frozen=True)
class PhasePlan:
    """One planned phase of a mission (world frame).

    Attributes
    ----------
    phase : name.
    start_index, end_index : its first and last sample in the mission arrays.
    duration_s : ``t_p`` used.
    target : (N,) world-frame end state aimed at (GPR regional goal or override).
    used_override : whether the target came from the request (via-point or mission goal).
    style : (L_p,).
    gp_variance : normalized GP variance of the style prediction.
    plan_time_ms, decision_time_ms : wall time of the phase's plan and of its decision.
    """

    phase: str
    start_index: int
    end_index: int
    duration_s: float
    target: np.ndarray
    used_override: bool
    style: np.ndarray
    gp_variance: float
    plan_time_ms: float
    decision_time_ms: float


@dataclass(frozen=True)
class MissionPlan:
    """A whole mission on one uniform time grid (world frame).

    Attributes
    ----------
    times : (T,) seconds from the mission start.
    positions, velocities : (T, N).
    phases : the planned phases in order.
    plan_time_ms : wall time of the whole plan (decisions included).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    phases: list[PhasePlan]
    plan_time_ms: float

    @property
    def switch_indices(self) -> list[int]:
        """Sample index of every phase switch (the last sample of each phase but the last)."""
        return [p.end_index for p in self.phases[:-1]]

    @property
    def phase_names(self) -> list[str]:
        return [p.phase for p in self.phases]

    def phase_column(self) -> np.ndarray:
        """(T,) index of the phase each sample belongs to (a switch sample ends its phase)."""
        column = np.zeros(len(self.times))
        for i, item in enumerate(self.phases):
            column[item.start_index + (1 if i else 0):item.end_index + 1] = i
        return column


class SegPDMP:
    """Seg-PDMP: one :class:`PhaseModel` per phase plus the phase decision.

    Parameters
    ----------
    phases : phase name -> fitted model.
    decider : the phase decision.
    frame_rule : the phase frames the models were learned in.
    settings : the settings they were learned with.
    """

    def __init__(self, phases: Mapping[str, PhaseModel], decider: PhaseDecider,
                 frame_rule: FrameRule, settings: SegSettings) -> None:
        if not phases:
            raise ValueError("phases: a seg-PDMP needs at least one phase")
        dims = {model.pdmp.n_dims for model in phases.values()}
        if len(dims) != 1:
            raise ValueError(f"phases: different state dimensions {sorted(dims)}")
        self.phases = dict(phases)
        self.decider = decider
        self.frame_rule = frame_rule
        self.settings = settings
        self.n_dims = dims.pop()

    @classmethod
    def fit(
        cls,
        segments: Sequence[Sequence[Segment]],
        env_params: Sequence[Sequence[np.ndarray]],
        settings: SegSettings | None = None,
        frame_rule: FrameRule | None = None,
        decider: PhaseDecider | None = None,
        decision_features: Sequence[Sequence[np.ndarray]] | None = None,
        class_columns: Sequence[int] = (),
    ) -> SegPDMP:
        """Learn every phase from segmented demonstrations.

        Parameters
        ----------
        segments : per demonstration, its segments.
        env_params : per demonstration, one (k_p,) vector per segment.
        settings : learning settings (defaults of :class:`SegSettings`).
        frame_rule : phase frames (default: world).
        decider : the (unfitted) phase decision (default: the mission names the phases).
        decision_features : per demonstration, one (k_d,) vector per segment (centroid mode).
        class_columns : categorical environment-parameter columns of every phase (see
            :class:`PhaseModel`).
        """
        settings = settings or SegSettings()
        frame_rule = frame_rule or FrameRule()
        decider = decider or PhaseDecider("named")
        if not segments:
            raise ValueError("segments: no demonstrations")
        data = collect_phase_data(segments, env_params, frame_rule, decision_features)
        models = {name: PhaseModel.fit(d, settings, name, class_columns)
                  for name, d in data.items()}
        decider.fit(segments, data)
        return cls(models, decider, frame_rule, settings)

    def summary(self) -> dict[str, Any]:
        """Per phase: demonstrations, styles per variable, classes; and the decision mode."""
        return {
            "phases": {name: {"demos": model.pdmp.n_demos,
                              "styles_per_dim": list(model.pdmp.styles_per_dim_),
                              "classes": len(model.mappings)}
                       for name, model in self.phases.items()},
            "phase_decision": self.decider.mode,
            "frame": self.frame_rule.kind,
        }

    # ------------------------------------------------------------------ online
    def _phase_model(self, phase: str) -> PhaseModel:
        if phase not in self.phases:
            raise ValueError(
                f"phase: unknown {phase!r}; this seg-PDMP knows {', '.join(self.phases)}"
            )
        return self.phases[phase]

    def plan_phase(
        self,
        phase: str,
        env_params: np.ndarray,
        q_init: np.ndarray,
        qd_init: np.ndarray,
        dt_s: float,
        target: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, PhasePrediction, np.ndarray]:
        """Plan one phase in its phase frame.

        Parameters
        ----------
        phase : its name.
        env_params : (k_p,).
        q_init, qd_init : (N,) initial state in the phase frame (``q0 = q_init``).
        dt_s : sample period; the phase has ``round(t_p / dt_s) + 1`` samples.
        target : (N,) end state in the phase frame; default the GPR regional goal ``g_p``.

        Returns
        -------
        positions, velocities : (K + 1, N) in the phase frame.
        prediction : the GPR outputs.
        target : (N,) the end state aimed at.
        """
        model = self._phase_model(phase)
        return self._rollout(model, model.predict(env_params), q_init, qd_init, dt_s, target)

    def _rollout(
        self,
        model: PhaseModel,
        prediction: PhasePrediction,
        q_init: np.ndarray,
        qd_init: np.ndarray,
        dt_s: float,
        target: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, PhasePrediction, np.ndarray]:
        """:meth:`plan_phase` after the GPR prediction."""
        q_init = as_vector(q_init, "q_init", self.n_dims)
        qd_init = as_vector(qd_init, "qd_init", self.n_dims)
        check_positive(dt_s, "dt_s")
        target = prediction.goal if target is None else as_vector(target, "target", self.n_dims)
        n_steps = max(int(round(prediction.duration_s / dt_s)) + 1, 3)
        closed = ClosedForm(model.pdmp, prediction.duration_s, n_steps,
                            end_time_s=(n_steps - 1) * dt_s)
        attractor = target
        if self.settings.hit_goal_exactly:
            psi_end = closed.psi_positions[-1]  # coefficients of [q_init, qd_init, q0, goal]
            forced_end = closed.phi_positions_2d[-self.n_dims:] @ prediction.style
            attractor = (target - forced_end - (psi_end[0] + psi_end[2]) * q_init
                         - psi_end[1] * qd_init) / psi_end[3]
        positions = closed.positions(prediction.style, q_init, attractor, q_init, qd_init)
        velocities = closed.velocities(prediction.style, q_init, attractor, q_init, qd_init)
        return positions, velocities, prediction, target

    def plan_mission(
        self,
        requests: Sequence[PhaseRequest],
        q_init: np.ndarray,
        qd_init: np.ndarray | None = None,
        anchor: np.ndarray | None = None,
        dt_s: float = 0.02,
    ) -> MissionPlan:
        """Plan a sequence of phases, each from the previous one's final state.

        Parameters
        ----------
        requests : the mission's steps (a phase may repeat; any order).
        q_init, qd_init : (N,) world-frame initial state (velocity default: rest).
        anchor : (N,) world state the first phase frame is anchored at (default ``q_init``; a
            start offset is an anchor on the nominal start and ``q_init`` beside it).
        dt_s : sample period of the whole mission (s).

        Returns
        -------
        MissionPlan on a uniform grid; consecutive phases share their switch sample.
        """
        started = time.perf_counter()
        check_positive(dt_s, "dt_s")
        if not requests:
            raise ValueError("requests: a mission needs at least one phase")
        state_q = as_vector(q_init, "q_init", self.n_dims)
        state_qd = (np.zeros(self.n_dims) if qd_init is None
                    else as_vector(qd_init, "qd_init", self.n_dims))
        anchor = state_q if anchor is None else as_vector(anchor, "anchor", self.n_dims)
        pieces_q, pieces_v, phases = [], [], []
        n_samples, previous = 0, None
        for i, request in enumerate(requests):
            decided = time.perf_counter()
            try:
                if request.phase is None:
                    phase = self.decider.decide(previous, request.decision_features)
                else:
                    phase = request.phase
                    self._phase_model(phase)
            except ValueError as error:
                raise ValueError(f"requests[{i}]: {error}") from None
            decision_ms = (time.perf_counter() - decided) * 1e3
            planned = time.perf_counter()
            model = self.phases[phase]
            try:
                prediction = model.predict(request.env_params)
            except ValueError as error:
                raise ValueError(f"requests[{i}] (phase {phase!r}): {error}") from None
            frame = self.frame_rule.at(anchor)
            target_local = None
            if request.goal is not None:
                goal = as_vector(request.goal, f"requests[{i}].goal", self.n_dims)
                mask = (np.ones(self.n_dims, dtype=bool) if request.goal_mask is None
                        else np.asarray(request.goal_mask, dtype=bool))
                if mask.shape != (self.n_dims,):
                    raise ValueError(f"requests[{i}].goal_mask: expected {self.n_dims} flags")
                target_world = frame.positions_to_world(prediction.goal[None])[0]
                target_world[mask] = goal[mask]
                target_local = frame.positions_to_local(target_world[None])[0]
            local_q = frame.positions_to_local(state_q[None])[0]
            local_qd = frame.velocities_to_local(state_qd[None])[0]
            try:
                positions, velocities, prediction, target = self._rollout(
                    model, prediction, local_q, local_qd, dt_s, target_local
                )
            except ValueError as error:
                raise ValueError(f"requests[{i}] (phase {phase!r}): {error}") from None
            world_q = frame.positions_to_world(positions)
            world_v = frame.velocities_to_world(velocities)
            target_world = frame.positions_to_world(target[None])[0]
            skip = 0 if i == 0 else 1  # the switch sample is the previous phase's last one
            pieces_q.append(world_q[skip:])
            pieces_v.append(world_v[skip:])
            start_index = 0 if i == 0 else n_samples - 1
            n_samples += len(world_q) - skip
            phases.append(PhasePlan(
                phase=phase, start_index=start_index, end_index=n_samples - 1,
                duration_s=prediction.duration_s, target=target_world,
                used_override=request.goal is not None, style=prediction.style,
                gp_variance=prediction.variance,
                plan_time_ms=(time.perf_counter() - planned) * 1e3, decision_time_ms=decision_ms,
            ))
            state_q, state_qd = world_q[-1], world_v[-1]
            anchor = target_world
            previous = phase
        positions = np.vstack(pieces_q)
        velocities = np.vstack(pieces_v)
        times = np.arange(len(positions)) * dt_s
        return MissionPlan(times, positions, velocities, phases,
                           (time.perf_counter() - started) * 1e3)

    # ------------------------------------------------------------------ persistence
    def to_arrays(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(JSON-able description, named arrays) of the whole model."""
        arrays: dict[str, np.ndarray] = {}
        names = list(self.phases)
        for i, name in enumerate(names):
            for key, value in self.phases[name].to_arrays().items():
                arrays[f"phase{i}.{key}"] = value
        for key, value in self.decider.centroid_arrays().items():
            arrays[f"decider.{key}"] = value
        description = {
            "phases": names,
            "decider": self.decider.to_json(),
            "frame_rule": {"kind": self.frame_rule.kind, "x_index": self.frame_rule.x_index,
                           "y_index": self.frame_rule.y_index,
                           "heading_index": self.frame_rule.heading_index,
                           "xy_pairs": [list(pair) for pair in self.frame_rule.xy_pairs]},
            "settings": {f: getattr(self.settings, f) for f in SegSettings.__dataclass_fields__},
        }
        return description, arrays

    @classmethod
    def from_arrays(cls, description: dict[str, Any], arrays: dict[str, np.ndarray]) -> SegPDMP:
        phases = {}
        for i, name in enumerate(description["phases"]):
            prefix = f"phase{i}."
            phases[name] = PhaseModel.from_arrays(
                {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
            )
        decider_arrays = {k[len("decider."):]: v for k, v in arrays.items()
                          if k.startswith("decider.")}
        decider = PhaseDecider.from_json(description["decider"], decider_arrays)
        return cls(phases, decider, FrameRule(**description["frame_rule"]),
                   SegSettings(**description["settings"]))


# ---------------------------------------------------------------------------------- files
def save_seg_model(path: str | Path, model: SegPDMP, scenario: str, config_hash: str,
                   extra: dict[str, Any] | None = None) -> Path:
    """Write a seg-PDMP to an ``.npz`` (arrays + JSON ``meta``) atomically; returns the path."""
    path = Path(path)
    description, arrays = model.to_arrays()
    meta = {
        "format": SEG_FORMAT_NAME,
        "format_version": SEG_FORMAT_VERSION,
        "scenario": scenario,
        "config_hash": config_hash,
        "model": description,
        "arrays_sha256": arrays_hash(arrays),
        "extra": extra or {},
    }
    arrays = dict(arrays)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    return save_npz_atomically(path, arrays)


def load_seg_model(path: str | Path, scenario: str | None = None,
                   config_hash: str | None = None) -> tuple[SegPDMP, dict[str, Any]]:
    """Read a seg-PDMP model file; checks format, version, checksum, scenario and config."""
    path = Path(path)
    meta, arrays = read_checked(path, SEG_FORMAT_NAME, SEG_FORMAT_VERSION, scenario, config_hash,
                                error=SegModelError)
    try:
        model = SegPDMP.from_arrays(meta["model"], arrays)
    except (KeyError, ValueError, IndexError, TypeError) as error:
        raise SegModelError(f"{path}: incomplete seg-PDMP model ({error})") from None
    return model, meta


# ---------------------------------------------------------------------------------- analysis
def demonstration_counts(per_phase_counts: Sequence[int]) -> dict[str, int]:
    """Thesis Table 5.1 for sub-tasks needing ``M_1 .. M_L`` demonstrations each.

    Returns ``pdmp_fixed_order = prod M_i``, ``pdmp_free_order = prod M_i * L!`` and
    ``seg_pdmp = max M_i``.
    """
    counts = [int(c) for c in per_phase_counts]
    if not counts or any(c < 1 for c in counts):
        raise ValueError(f"per_phase_counts: need positive counts, got {list(per_phase_counts)}")
    fixed = math.prod(counts)
    return {"sub_tasks": len(counts), "pdmp_fixed_order": fixed,
            "pdmp_free_order": fixed * math.factorial(len(counts)), "seg_pdmp": max(counts)}


def max_steps(positions: Sequence[np.ndarray], times: Sequence[np.ndarray], dt_s: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Largest per-sample position and velocity steps (N,) of trajectories resampled at ``dt_s``.

    The reference of :func:`switch_jumps`: how much a variable moves, and its velocity changes,
    in one sample period anywhere in (say) the demonstrations.
    """
    position_steps, velocity_steps = [], []
    for t, q in zip(times, positions, strict=True):
        t = as_vector(t, "times")
        count = max(int(round((t[-1] - t[0]) / dt_s)) + 1, 3)
        resampled = resample_uniform(t, q, count)
        velocity = np.diff(resampled, axis=0) / dt_s
        position_steps.append(np.abs(np.diff(resampled, axis=0)).max(axis=0))
        velocity_steps.append(np.abs(np.diff(velocity, axis=0)).max(axis=0))
    return np.max(position_steps, axis=0), np.max(velocity_steps, axis=0)


def switch_jumps(
    plan: MissionPlan,
    reference_position_step: np.ndarray | None = None,
    reference_velocity_step: np.ndarray | None = None,
) -> list[dict[str, float]]:
    """Continuity at every phase switch of a mission, per state variable.

    For the switch sample ``b`` and each variable ``n``: the position step
    ``|q_n[b+1] - q_n[b]|`` and the velocity step ``|qd_n[b+1] - qd_n[b]|``, each divided by a
    reference step of that variable: given (e.g. :func:`max_steps` of the demonstrations at the
    plan's period), else the largest step over the plan's samples away from any switch (which a
    badly restarted phase also inflates, so prefer a reference). Returns per switch the sample
    ``index``, ``position_ratio`` and ``velocity_ratio`` (the worst variable; near or below 1:
    the switch is as smooth as the reference motion) and the raw steps (N,) as lists.
    """
    dq = np.abs(np.diff(plan.positions, axis=0))  # (T - 1, N)
    dv = np.abs(np.diff(plan.velocities, axis=0))
    switches = plan.switch_indices
    interior = np.ones(len(dq), dtype=bool)
    for b in switches:
        interior[max(b - 1, 0):b + 2] = False
    if (reference_position_step is None or reference_velocity_step is None) and not interior.any():
        raise ValueError("plan: too short to compare its switches with its interior")
    dq_ref = (dq[interior].max(axis=0) if reference_position_step is None
              else as_vector(reference_position_step, "reference_position_step", dq.shape[1]))
    dv_ref = (dv[interior].max(axis=0) if reference_velocity_step is None
              else as_vector(reference_velocity_step, "reference_velocity_step", dv.shape[1]))
    dq_ref, dv_ref = np.maximum(dq_ref, 1e-12), np.maximum(dv_ref, 1e-12)
    return [{
        "index": float(b),
        "position_ratio": float(np.max(dq[b] / dq_ref)),
        "velocity_ratio": float(np.max(dv[b] / dv_ref)),
        "position_step": dq[b].tolist(),
        "velocity_step": dv[b].tolist(),
    } for b in switches]
