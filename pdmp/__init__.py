"""pdmp: parametric dynamic movement primitives learned from optimal demonstrations.

The method of the thesis as a library: numpy arrays in and out, importing nothing of the
stack (no Zenoh, PyBullet, Rerun; only numpy, scipy and qpsolvers). Everything public is
re-exported here; the modules are private::

    import pdmp
    primitive = pdmp.learn_primitive(times, positions, env_params)   # M demos -> PDMP + GPR
    plan = primitive.plan(new_env_params, q0, goal)                   # style params -> motion

Where each idea lives:

- ``_checks``: input checks shared by the method (and the scenarios' settings)
- ``_angles``: the angle-wrap convention, [-pi, pi)
- ``_basis``: Gaussian kernel basis, eq. (2.3)
- ``_dmp``: the DMP, eqs. (2.1)-(2.4)
- ``_parametric``: the PDMP: style parameters from an SVD of the forcing terms, eqs. (3.1)-(3.6)
- ``_rollout``: closed-form and stepped roll-out of a PDMP
- ``_mapping``: env-to-style regression (GPR, eqs. (3.5)-(3.6); linear and LWR baselines)
- ``_demos``: demonstration sets and evaluations
- ``_primitive``: a learned, generalized primitive: learn from demos, plan in a new environment
- ``_classified``: one primitive per avoidance class, chosen by cost (thesis 3.4)
- ``_safety``: the safety criterion in style-parameter space (chapter 4)
- ``_management``: the demonstration-management loop that replaces unsafe demos (4.3)
- ``_segmented``: seg-PDMPs: segmentation, phase decision, per-phase models (chapter 5)
- ``_scp``: sequential convex programming for the demonstration optimizer
- ``_ties``: stable decisions among near-ties
- ``_model_io``: model files
- ``_files``: atomic, crash-safe writes
- ``_config``: typed TOML/JSON configuration with field-naming errors
"""

from pdmp._angles import (  # noqa: F401
    wrap_angle,
)
from pdmp._basis import (  # noqa: F401
    KernelBasis,
)
from pdmp._checks import (  # noqa: F401
    as_matrix,
    as_vector,
    check_finite,
    check_inside,
    check_positive,
    finite_number,
    interval,
    json_number,
    json_vector,
    non_negative_number,
    positive_number,
)
from pdmp._classified import (  # noqa: F401
    DECISIONS,
    ClassifiedPlanResult,
    ClassifiedPrimitive,
    RejoinSettings,
    path_length_cost,
)
from pdmp._config import (  # noqa: F401
    ConfigError,
    config_hash,
    configs_dir,
    from_dict,
    load_toml,
    to_plain,
)
from pdmp._demos import (  # noqa: F401
    DemoSet,
    Evaluation,
)
from pdmp._dmp import (  # noqa: F401
    DMP,
    DMPGains,
    acceleration,
    euler_step,
    phase,
    resample_many,
    resample_uniform,
    spline_target_forcing,
    target_forcing,
)
from pdmp._files import (  # noqa: F401
    FileWriteError,
    check_writable_target,
    finish_interrupted_writes,
    save_npz_atomically,
    write_atomically,
    write_text_atomically,
    write_together,
)
from pdmp._management import (  # noqa: F401
    ORIGINS,
    ManagedDemo,
    ManagedScenario,
    ManagementError,
    ManagementResult,
    ManagementSettings,
    SafetyConfig,
    check_range,
    demonstration_clearance,
    manage_demonstrations,
    obstacle_distances,
    validate_safety,
)
from pdmp._mapping import (  # noqa: F401
    GPRMapping,
    LinearMapping,
    LWRMapping,
    Prediction,
    make_mapping,
)
from pdmp._model_io import (  # noqa: F401
    FORMAT_NAME,
    FORMAT_VERSION,
    ModelFileError,
    arrays_hash,
    load_model,
    read_checked,
    save_model,
)
from pdmp._parametric import (  # noqa: F401
    PDMP,
    styles_for_energy,
)
from pdmp._primitive import (  # noqa: F401
    GeneralizedPrimitive,
    PlanResult,
    PrimitiveSettings,
    learn_primitive,
)
from pdmp._rollout import (  # noqa: F401
    ClosedForm,
    Stepper,
    exact_transition,
    transition,
)
from pdmp._safety import (  # noqa: F401
    UNSAFE_SET_KINDS,
    VELOCITY_SUFFIX,
    Ball,
    BodyCylinder,
    Bounds,
    Box,
    Cylinder,
    HalfSpace,
    NearestStyle,
    PrimitiveSafety,
    SafetyCriterion,
    SafetyResult,
    StyleMargin,
    StyleSafety,
    UnsafeSet,
    nearest_style_to_state,
    parse_unsafe_sets,
    preimage_distance,
    resolve_states,
    trajectory_signed_distances,
    unsafe_sets_to_json,
)
from pdmp._scp import (  # noqa: F401
    ScpResult,
    solve_scp,
)
from pdmp._segmented import (  # noqa: F401
    DECISION_MODES,
    SEGMENTATION_METHODS,
    ClassMappings,
    FrameRule,
    MissionPlan,
    NearestCentroid,
    PhaseData,
    PhaseDecider,
    PhaseModel,
    PhaseMonitor,
    PhasePlan,
    PhasePrediction,
    PhaseRequest,
    PlanarFrame,
    Segment,
    SegmentationCriterion,
    SegmentationError,
    SegModelError,
    SegPDMP,
    SegSettings,
    TranslationFrame,
    WorldFrame,
    collect_phase_data,
    decode_label_runs,
    demonstration_counts,
    encode_label_runs,
    labels_from_runs,
    load_seg_model,
    max_steps,
    save_seg_model,
    segment_demonstration,
    switch_jumps,
    velocity_free_response,
)
from pdmp._ties import (  # noqa: F401
    TIE_ATOL,
    TIE_RTOL,
    stable_argmin,
    stable_order,
    tie_groups,
)

__all__ = [
    "as_vector",
    "as_matrix",
    "check_positive",
    "check_finite",
    "finite_number",
    "positive_number",
    "non_negative_number",
    "interval",
    "check_inside",
    "json_number",
    "json_vector",
    "wrap_angle",
    "KernelBasis",
    "DMPGains",
    "phase",
    "acceleration",
    "euler_step",
    "target_forcing",
    "spline_target_forcing",
    "resample_uniform",
    "resample_many",
    "DMP",
    "PDMP",
    "styles_for_energy",
    "ClosedForm",
    "Stepper",
    "transition",
    "exact_transition",
    "Prediction",
    "GPRMapping",
    "LinearMapping",
    "LWRMapping",
    "make_mapping",
    "DemoSet",
    "Evaluation",
    "PrimitiveSettings",
    "PlanResult",
    "GeneralizedPrimitive",
    "learn_primitive",
    "DECISIONS",
    "ClassifiedPlanResult",
    "ClassifiedPrimitive",
    "RejoinSettings",
    "path_length_cost",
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
    "ManagementSettings",
    "SafetyConfig",
    "ManagedScenario",
    "ManagedDemo",
    "ORIGINS",
    "ManagementError",
    "ManagementResult",
    "manage_demonstrations",
    "check_range",
    "obstacle_distances",
    "demonstration_clearance",
    "validate_safety",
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
    "ScpResult",
    "solve_scp",
    "TIE_RTOL",
    "TIE_ATOL",
    "tie_groups",
    "stable_order",
    "stable_argmin",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ModelFileError",
    "arrays_hash",
    "read_checked",
    "save_model",
    "load_model",
    "FileWriteError",
    "check_writable_target",
    "write_atomically",
    "write_text_atomically",
    "save_npz_atomically",
    "write_together",
    "finish_interrupted_writes",
    "ConfigError",
    "from_dict",
    "load_toml",
    "config_hash",
    "to_plain",
    "configs_dir",
]
