"""Aerial transport (thesis 2.2.2, 3.3.2): two hexacopters with 2-DoF arms carrying a rigid bar.

Modules
-------
settings     the ``[geometry]``, ``[bounds]``, ``[environment_family]`` and ``[demonstrations]``
             sections as validated dataclasses (:func:`load_settings`).
geometry     forward kinematics (grasp points, bodies, end-effectors) and the exact signed
             distance of the collision envelope (capsule + two spheres) to boxes and cylinders.
environment  the JSON environment format, its validation, and the k = 8 features.
family       the seeded random single-box environment family, with held-out exclusion.
planning     OMPL set-up, one-shot demonstration plans, the baseline runner, path existence.
demos        the 24 Table-3.2 demonstration environments, path -> trajectory, avoidance labels,
             parallel generation and the on-disk cache (a committed set lives in ``data/``).
             Also the cache of the managed demonstrations (``aerial-transport-managed-*.npz``).
config       the sections the scenario adds (``[primitive]``, ``[classes]``, ``[validation]``,
             ``[twin]``, ``[cylinder]``) and :class:`AerialConfig`.
collision    the swept-clearance collision model (:func:`swept_clearance`).
sources      where the scenario's demonstrations come from (the committed set, the cache
             directory, planned; the 24 designed or the ``[active]`` set).
mirror       the mirror symmetry behind the time-reversed fallback.
management   per-class demonstration management: the class-walled OMPL generator and its cache.
sides        side-classes: the side a path passes each pillar-like unsafe set, and the labels.
scenario     the :class:`AerialTransport` scenario of the generic workflow: one
             GPR-generalized PDMP per homotopy class, the time-reversed fallback, per-class
             demonstration management, CSV columns and validation figures.
twin         two obstacles in sequence: the style re-computed after the first is passed.
plots        3-D figures (thesis Fig. 3.5, 3.7, 4.9); imported on demand (matplotlib).

Configuration ``q = [x_o, y_o, z_o, psi_o, eta11, eta12, eta21]`` (N = 7).
"""

from planner.scenarios.aerial.collision import swept_clearance
from planner.scenarios.aerial.config import AerialConfig
from planner.scenarios.aerial.demos import (
    AVOIDANCE_CASES,
    DemoSet,
    avoidance_label,
    committed_cache_dir,
    demo_cases,
    generate_demonstrations,
    load_demonstrations,
    time_parameterize,
)
from planner.scenarios.aerial.environment import (
    FEATURE_NAMES,
    features,
    load_environments,
    parse_environments,
)
from planner.scenarios.aerial.family import sample_environments
from planner.scenarios.aerial.geometry import (
    Box,
    Cylinder,
    body_positions,
    clearance,
    end_effectors,
    grasp_points,
    in_collision,
)
from planner.scenarios.aerial.planning import has_path, plan_with_ompl
from planner.scenarios.aerial.scenario import AerialTransport
from planner.scenarios.aerial.settings import AerialSettings, load_settings
from planner.scenarios.aerial.twin import TwinPlan, plan_twin

__all__ = [
    "AVOIDANCE_CASES",
    "FEATURE_NAMES",
    "AerialConfig",
    "AerialSettings",
    "AerialTransport",
    "Box",
    "Cylinder",
    "DemoSet",
    "avoidance_label",
    "body_positions",
    "clearance",
    "committed_cache_dir",
    "demo_cases",
    "end_effectors",
    "features",
    "generate_demonstrations",
    "grasp_points",
    "has_path",
    "in_collision",
    "load_demonstrations",
    "load_environments",
    "load_settings",
    "parse_environments",
    "plan_with_ompl",
    "plan_twin",
    "sample_environments",
    "swept_clearance",
    "time_parameterize",
    "TwinPlan",
]
