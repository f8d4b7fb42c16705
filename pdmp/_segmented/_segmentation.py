"""Segmentation of demonstrations into phases (thesis 5.2) and the per-phase
training data in phase frames (thesis 5.4).

**Segmentation** (thesis 5.2) of every demonstration ``q_d(t)`` (T, N) into phases, by one of

* ``"zcv"`` — zero-crossing velocity: a boundary where ``qd_v = dq_v/dt`` of a chosen variable
  ``v`` changes sign, each side exceeding ``threshold`` in magnitude (hysteresis against noise);
* ``"zcp"`` — zero-crossing position: a boundary where ``q_v - level`` changes sign, with the
  same hysteresis;
* ``"labels"`` — explicit per-sample labels emitted by the demonstrator (a boundary where the
  label changes; carried through caches as a run-length string, :func:`encode_label_runs`).

Two consecutive segments share their boundary sample. A segment shorter than ``min_phase_s``
is merged into its neighbour (a crossing that close to another is noise).

:func:`collect_phase_data` groups the segments of all demonstrations by phase, each in its
phase frame (:mod:`pdmp._segmented._frames`), as the :class:`PhaseData` a phase is fitted to.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdmp._checks import as_matrix, as_vector
from pdmp._segmented._frames import FrameRule

__all__ = [
    "SEGMENTATION_METHODS",
    "SegmentationError",
    "encode_label_runs",
    "decode_label_runs",
    "labels_from_runs",
    "SegmentationCriterion",
    "Segment",
    "segment_demonstration",
    "PhaseData",
    "collect_phase_data",
]

SEGMENTATION_METHODS = ("zcv", "zcp", "labels")


class SegmentationError(ValueError):
    """A demonstration that cannot be segmented as asked (no boundary, wrong phase count...)."""


# ---------------------------------------------------------------------------------- labels
def _check_label(label: str, where: str) -> str:
    if not isinstance(label, str) or not label:
        raise SegmentationError(f"{where}: a label must be a non-empty string, got {label!r}")
    if any(c in label for c in ":;"):
        raise SegmentationError(f"{where}: label {label!r} may not contain ':' or ';'")
    return label


def encode_label_runs(labels: Sequence[str]) -> str:
    """Per-sample labels as a run-length string ``"P:812;S:843;U:901"`` (label:count).

    Parameters
    ----------
    labels : sequence of str
        One label per sample, non-empty strings without ``:`` or ``;``.

    Returns
    -------
    str
        The runs, ``;``-separated.

    Raises
    ------
    SegmentationError
        If ``labels`` is empty or a label is not a non-empty string or holds ``:`` or ``;``.
    """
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
    """Inverse of :func:`encode_label_runs`.

    Parameters
    ----------
    text : str
        A run-length string such as ``"A:10;B:5"``.

    Returns
    -------
    list of (str, int)
        ``(label, count)`` of each run, counts >= 1.

    Raises
    ------
    SegmentationError
        If ``text`` is not a non-empty string of ``label:count`` items.
    """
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
    """Per-sample labels from a run-length string.

    Parameters
    ----------
    text : str
        A run-length string (:func:`encode_label_runs`).
    n_samples : int, optional
        The demonstration's sample count T, checked against the runs' total.

    Returns
    -------
    np.ndarray of object (str), shape (T,)
        The label of each sample.

    Raises
    ------
    SegmentationError
        If ``text`` is malformed or its total differs from ``n_samples``.
    """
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

    Attributes
    ----------
    method : str
        ``"zcv"`` (zero-crossing velocity), ``"zcp"`` (zero-crossing position) or ``"labels"``
        (explicit per-sample labels).
    variable : int
        Index (>= 0) of the state variable whose velocity or position is watched.
    level : float
        The position level of ``"zcp"`` (in the variable's unit).
    threshold : float
        Hysteresis (>= 0): the watched quantity must exceed ``threshold`` in magnitude on both
        sides of a crossing (unit of the variable for ``"zcp"``, per second for ``"zcv"``).
    min_phase_s : float
        Segments shorter than this [s] (>= 0) are merged into their neighbour.

    Raises
    ------
    ValueError
        If ``method`` is unknown, ``variable`` is not an integer >= 0, or a number is not finite
        (``threshold`` and ``min_phase_s`` also >= 0).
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
        """The criterion in words, for messages.

        Returns
        -------
        str
            E.g. ``"zero-crossing velocity of variable 1"``, or ``"labels"``.
        """
        if self.method == "zcv":
            return f"zero-crossing velocity of variable {self.variable}"
        if self.method == "zcp":
            return f"zero-crossing position of variable {self.variable} at level {self.level}"
        return "labels"

    def quantity(self, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """The watched quantity: ``qd_v`` for zcv, ``q_v - level`` for zcp.

        Parameters
        ----------
        positions : np.ndarray, shape (T, N)
            States.
        velocities : np.ndarray, shape (T, N)
            Their velocities [unit/s].

        Returns
        -------
        np.ndarray, shape (T,)
            The quantity at each sample.

        Raises
        ------
        ValueError
            For a ``"labels"`` criterion, or when ``variable`` is not a column of the state.
        """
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
        """Sign of the watched quantity at one state, 0 inside the hysteresis band.

        Parameters
        ----------
        q : np.ndarray, shape (N,)
            Position.
        qd : np.ndarray, shape (N,)
            Velocity [unit/s].

        Returns
        -------
        int
            +1 above ``threshold``, -1 below ``-threshold``, else 0.

        Raises
        ------
        ValueError
            As :meth:`quantity`.
        """
        value = float(self.quantity(np.atleast_2d(q), np.atleast_2d(qd))[0])
        if value > self.threshold:
            return 1
        if value < -self.threshold:
            return -1
        return 0

    def crossings(self, times: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Sample indices where the watched quantity changes sign (with hysteresis).

        Velocities are the finite-difference gradient of the samples.

        Parameters
        ----------
        times : np.ndarray, shape (T,)
            Strictly increasing sample times [s].
        positions : np.ndarray, shape (T, N)
            The demonstration.

        Returns
        -------
        np.ndarray of int
            The index (in 1..T-2) of the sample nearest to zero in each crossing, in time order.

        Raises
        ------
        ValueError
            As :meth:`quantity`.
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
    phase : str
        Phase name.
    times : np.ndarray, shape (T_s,)
        Seconds since the segment's start.
    positions : np.ndarray, shape (T_s, N)
        The segment in the demonstration's (world) frame.
    start_velocity, end_velocity : np.ndarray, shape (N,)
        World-frame velocities at the segment's ends [unit/s].
    start_index, end_index : int
        Sample indices in the demonstration (the end sample is shared with the next segment).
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
    times : np.ndarray, shape (T,)
        Strictly increasing sample times [s] (T >= 5).
    positions : np.ndarray, shape (T, N)
        The demonstration.
    criterion : SegmentationCriterion
        The segmentation criterion.
    labels : sequence of str or str, optional
        Per-sample labels (T,) or their run-length string; required for ``"labels"``.
    phase_names : sequence of str, optional
        The phase of each segment in order, required for ``"zcv"``/``"zcp"`` (the count found
        must match); for ``"labels"`` the labels name the phases (checked against
        ``phase_names`` when given).
    name : str
        How errors refer to this demonstration.

    Returns
    -------
    list of Segment
        The segments, in time order.

    Raises
    ------
    SegmentationError
        Bad samples, no boundary detected, a phase count that does not match ``phase_names``,
        missing or mismatched labels, or a phase of fewer than 3 samples.
    ValueError
        If ``times`` or ``positions`` is not finite.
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


# ---------------------------------------------------------------------------------- data
@dataclass
class PhaseData:
    """Training data of one phase, in its phase frames.

    Attributes
    ----------
    times : list of M_p np.ndarray, each shape (T_m,)
        Seconds from each segment's start.
    positions : list of M_p np.ndarray, each shape (T_m, N)
        Each segment in the frame anchored at its first state.
    start_velocities : np.ndarray, shape (M_p, N)
        Velocity at each segment's start, in its phase frame [unit/s].
    env_params : np.ndarray, shape (M_p, k_p)
        Environment parameters of each segment.
    decision_features : np.ndarray, shape (M_p, k_d), or None
        Features for the centroid decision.

    Raises
    ------
    ValueError
        If the counts differ or an array is not finite.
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
    segments : sequence of sequence of Segment
        Per demonstration, its segments (from :func:`segment_demonstration`).
    env_params : sequence of sequence of np.ndarray, each shape (k_p,)
        Per demonstration, one vector per segment (the phase's environment parameters; every
        segment of a phase must have the same k_p).
    frame_rule : FrameRule, optional
        Phase frames (default: world).
    decision_features : sequence of sequence of np.ndarray, each shape (k_d,), optional
        Per demonstration, one vector per segment.

    Returns
    -------
    dict of str to PhaseData
        Phase name -> its data, in order of first appearance.

    Raises
    ------
    ValueError
        If the counts do not match, a vector is not finite, or a phase's segments have
        environment parameters of different lengths.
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
