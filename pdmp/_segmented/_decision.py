"""Phase decision (thesis 5.3): which phase comes next when one completes.

Offline, the decision data: the phase transitions seen in the demonstrations, the sign of the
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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pdmp._checks import as_matrix, as_vector
from pdmp._segmented._segmentation import PhaseData, Segment, SegmentationCriterion
from pdmp._ties import stable_argmin

__all__ = [
    "DECISION_MODES",
    "NearestCentroid",
    "PhaseDecider",
    "PhaseMonitor",
]

DECISION_MODES = ("centroid", "criterion", "named")


# ---------------------------------------------------------------------------------- decision
class NearestCentroid:
    """Supervised k-means: one centroid per label, the nearest one decides.

    :meth:`fit` normalizes each column by its training spread and sets centroid ``c_j = mean of
    the normalized features labelled j``; :meth:`predict` returns the label
    ``argmin_j |x_n - c_j|``.

    Attributes
    ----------
    labels_ : list of str
        The J labels, in order of first appearance (after :meth:`fit`, as all of these).
    mean_, scale_ : np.ndarray, shape (k,)
        The normalization.
    centroids_ : np.ndarray, shape (J, k)
        The centroids, in normalized units.
    """

    def fit(self, features: np.ndarray, labels: Sequence[str]) -> NearestCentroid:
        """Normalize the features and compute one centroid per label.

        Parameters
        ----------
        features : np.ndarray, shape (M, k)
            Decision features of M labelled samples.
        labels : sequence of str
            The label of each sample (M).

        Returns
        -------
        NearestCentroid
            ``self``, fitted.

        Raises
        ------
        ValueError
            If ``features`` is not finite, or the counts differ or are zero.
        """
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
        """Distance of one feature vector to every centroid, in normalized units.

        Parameters
        ----------
        features : np.ndarray, shape (k,)
            Decision features.

        Returns
        -------
        np.ndarray, shape (J,)
            Euclidean distance to each centroid, in the order of ``labels_``.

        Raises
        ------
        ValueError
            If ``features`` is not a finite vector of length k.
        """
        features = as_vector(features, "decision_features", self.n_features)
        normalized = (features - self.mean_) / self.scale_
        return np.linalg.norm(self.centroids_ - normalized, axis=1)

    def predict(self, features: np.ndarray, allowed: Sequence[str] | None = None) -> str:
        """Label of the nearest centroid, optionally among ``allowed`` labels only.

        Parameters
        ----------
        features : np.ndarray, shape (k,)
            Decision features.
        allowed : sequence of str, optional
            Labels to choose from (None: all).

        Returns
        -------
        str
            The label; near ties go to the first label (:func:`pdmp.stable_argmin`).

        Raises
        ------
        ValueError
            If ``features`` is not a finite vector of length k or no allowed label is known.
        """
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
    mode : str
        ``"centroid"`` (nearest centroid on decision features), ``"criterion"`` (the
        demonstrated successor across a crossing of the segmentation criterion) or ``"named"``
        (the mission names every phase; no decision data needed).
    criterion : SegmentationCriterion, optional
        The segmentation criterion (``"criterion"`` needs a zcv or zcp one).

    Attributes
    ----------
    successors_ : dict of str to list of str
        Phase -> phases that followed it in some demonstration ("" = mission start), after
        :meth:`fit` as all of these.
    signatures_ : dict of str to int
        Phase -> sign (+1/-1) of the criterion quantity during it (0: inconsistent).
    centroids_ : NearestCentroid or None
        The centroids (centroid mode).

    Raises
    ------
    ValueError
        If ``mode`` is unknown, or ``"criterion"`` without a zero-crossing criterion.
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
        """Learn transitions, signatures and (centroid mode) centroids from the segments.

        Parameters
        ----------
        segments : sequence of sequence of Segment
            Each demonstration's segments, in order.
        phase_data : Mapping of str to PhaseData, optional
            Per phase its pooled data; centroid mode needs its ``decision_features``.

        Returns
        -------
        PhaseDecider
            ``self``, fitted.

        Raises
        ------
        ValueError
            In centroid mode, if a phase has no decision features.
        """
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
    ) -> str:
        """The next phase after ``previous``.

        ``centroid``: nearest centroid of ``decision_features`` over all phases (so phases may
        repeat and recombine in orders never demonstrated). ``criterion``: among the demonstrated
        successors of ``previous``, the one whose criterion sign is opposite to ``previous``'s (a
        crossing ended it); a single successor is taken as is.

        Parameters
        ----------
        previous : str or None
            The phase that completed (None at the mission start).
        decision_features : np.ndarray, shape (k,), optional
            What lies ahead (centroid mode).

        Returns
        -------
        str
            The next phase.

        Raises
        ------
        ValueError
            In centroid mode without ``decision_features``; in named mode always (the mission must
            name the phase); in criterion mode when no demonstrated phase follows ``previous`` or
            the signs cannot choose among its successors.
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
        """The decision data as a JSON object (for the model file).

        Returns
        -------
        dict of str to Any
            ``mode``, ``successors``, ``signatures``, ``criterion`` (its fields, or None) and, in
            centroid mode, ``centroid_labels``.
        """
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
        """The centroids' arrays (for the model file).

        Returns
        -------
        dict of str to np.ndarray
            ``mean``, ``scale`` and ``centroids``; empty without centroids.
        """
        if self.centroids_ is None:
            return {}
        return {"mean": self.centroids_.mean_, "scale": self.centroids_.scale_,
                "centroids": self.centroids_.centroids_}

    @classmethod
    def from_json(cls, data: dict[str, Any], arrays: dict[str, np.ndarray]) -> PhaseDecider:
        """Inverse of :meth:`to_json` and :meth:`centroid_arrays`.

        Parameters
        ----------
        data : dict of str to Any
            What :meth:`to_json` wrote.
        arrays : dict of str to np.ndarray
            What :meth:`centroid_arrays` wrote.

        Returns
        -------
        PhaseDecider
            The fitted decider.
        """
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

    :meth:`update` returns the name of the new phase when the watched quantity crosses zero
    (leaves the hysteresis band on the other side), else None.

    Parameters
    ----------
    decider : PhaseDecider
        A fitted decider with a zcv/zcp criterion.
    first_phase : str, optional
        The phase the stream starts in (default: decided from the mission start).

    Attributes
    ----------
    phase : str
        The current phase.
    history : list of str
        Every phase so far, the first included.

    Raises
    ------
    ValueError
        If the decider has no zero-crossing criterion, or as :meth:`PhaseDecider.decide` when
        the first phase is decided.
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
        """Feed one measured state.

        Parameters
        ----------
        q : np.ndarray, shape (N,)
            Measured position.
        qd : np.ndarray, shape (N,)
            Measured velocity [unit/s].

        Returns
        -------
        str or None
            The new phase when this state completes the current one (the criterion's sign flips
            outside its band), else None.

        Raises
        ------
        ValueError
            As :meth:`PhaseDecider.decide` when the next phase is decided.
        """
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
