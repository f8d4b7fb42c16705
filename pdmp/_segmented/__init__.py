"""Seg-PDMPs: a mission cut into phases, one PDMP per phase (thesis chapter 5).
Re-exports only:

* :mod:`pdmp._segmented._segmentation` — segmentation (thesis 5.2), label runs, per-phase data;
* :mod:`pdmp._segmented._frames` — the phase frames a phase is learned and planned in;
* :mod:`pdmp._segmented._decision` — the phase decision (thesis 5.3);
* :mod:`pdmp._segmented._model` — :class:`PhaseModel`, :class:`SegPDMP`, plans, the model file;
* :mod:`pdmp._segmented._metrics` — demonstration counts (Table 5.1) and switch continuity.
"""

from pdmp._segmented._decision import DECISION_MODES, NearestCentroid, PhaseDecider, PhaseMonitor
from pdmp._segmented._frames import FrameRule, PlanarFrame, TranslationFrame, WorldFrame
from pdmp._segmented._metrics import demonstration_counts, max_steps, switch_jumps
from pdmp._segmented._model import (
    ClassMappings,
    MissionPlan,
    PhaseModel,
    PhasePlan,
    PhasePrediction,
    PhaseRequest,
    SegModelError,
    SegPDMP,
    SegSettings,
    load_seg_model,
    save_seg_model,
    velocity_free_response,
)
from pdmp._segmented._segmentation import (
    SEGMENTATION_METHODS,
    PhaseData,
    Segment,
    SegmentationCriterion,
    SegmentationError,
    collect_phase_data,
    decode_label_runs,
    encode_label_runs,
    labels_from_runs,
    segment_demonstration,
)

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
