"""tracks (thesis 5.5): a wheeled vehicle drives a P-, an S- and a U-shaped course in sequence.

State and frames
----------------
The vehicle state is ``q = [x, y, heading]`` (m, m, rad; heading unwrapped, counter-clockwise
from the world x axis) in the flat world frame. Each course is expressed in its *course frame*:
the pose where it begins (x forward, y to the left). Seg-PDMP phases are learned and planned in
that frame (:class:`pdmp._segmented.PlanarFrame`), so a course learned once runs after any
other course, in any order and any number of times.

Courses
-------
A course is a straight lead of ``lead_m``, a chain of circular arcs of the course's curvature
``kappa`` (1/m) whose turning angles are ``arcs_deg`` (P: 270; S: 180, -180; U: 180), then a
straight tail of ``tail_m``. Direction ``"left"`` keeps the signs of ``arcs_deg``, ``"right"``
flips them. Each course has two demonstrated curvatures x two directions: 4 *settings*, numbered
``setting = 2 * curvature_index + (0 for left, 1 for right)``. Consecutive courses join with
continuous position and heading (the next one starts where and as the previous one ends).

Demonstrations
--------------
Driven by a vehicle model, not drawn: a unicycle ``xd = v cos(heading)``, ``yd = v sin(heading)``,
``headingd = omega`` whose yaw rate follows the commanded one through a first-order actuator
(time constant ``yaw_rate_time_constant_s``, saturated at ``max_yaw_rate``), integrated by RK4 at
``sim_dt_s`` with the controls held over a step. The controller is the Kanayama trajectory
tracker following the exact course geometry at the time law below (curvature feedforward plus
feedback on the along-track, cross-track and heading errors in the vehicle frame)::

    v     = v_r cos(e_h) + k_x e_x
    omega = omega_r + v_r (k_y e_y + k_h sin(e_h)),   omega_r = kappa(s_r) v_r

The time law of the reference ``s_r(t)`` accelerates from rest over ``accel_time_s``
(smooth-step speed), cruises at ``cruise_speed`` and stops exactly at the mission's end over
``decel_time_s``. The actuator lag makes the demonstrations deviate from the exact course by a
few centimetres where the curvature jumps; that deviation is the floor every method is measured
against. The demonstrator emits the course it is on as a per-sample label (the index of the course
holding ``s_r(t)``), cached as a run-length string; the seg-PDMP segments by these labels.

Environment (the mission) — JSON
--------------------------------
::

    {
      "courses": [                                  # in driving order; any order, any count
        {"course": "P", "curvature": 1.0, "direction": "left"},
        {"course": "S", "curvature": 0.6, "direction": "right"},
        {"course": "U", "curvature": 0.8, "direction": "left"}
      ],
      "start_offset": [0.3, -0.2, 0.1],             # optional: vehicle start - track origin
      "goal_offset": [0.2, 0.3, 0.0],               # optional: mission goal - end of the course
      "via_points": [                                # optional: where course `after` must end
        {"after": 0, "position": [1.2, 5.1], "heading": 3.1}     # heading optional (rad)
      ]
    }

Offsets are ``[dx, dy, dheading]`` in the world frame (m, m, rad). The track itself is laid from the
config's ``track.origin``; an initial offset moves only the vehicle. A via-point re-anchors the
track: the next course begins at it (with its heading, or with the previous course's end heading).
The mission goal is the end of the last course plus ``goal_offset``.

Environment parameters
----------------------
* seg-PDMP, per phase (course): ``r_p = [radius = 1 / curvature (m), direction (+1 left, -1
  right)]``; the direction is a class (its own GPRs), the radius is regressed over.
* phase decision (nearest centroid): the turning profile of the course ahead,
  ``[|net turn| / pi, total |turn| / pi]`` (P: 1.5, 1.5; S: 0, 2; U: 1, 1).
* single PDMP over the whole mission (the baseline, and the generic ``pdmp learn`` workflow):
  ``[radius, direction]`` of every course in the demonstrated order (k = 6); it cannot take
  another order or count.

Workflow
--------
The generic workflow (:mod:`planner.workflow`) fits one whole-mission PDMP from
:meth:`Tracks.features` (the PDMP-4 baseline). The seg-PDMP is reached through the hooks
:meth:`Tracks.learn_planner`, :meth:`Tracks.save_planner`, :meth:`Tracks.load_planner` and
:meth:`Tracks.plan_with`; ``pdmp compare tracks`` (:meth:`Tracks.compare_methods`) runs all
methods side by side.

Quality
-------
Deviation = distance of each trajectory sample (x, y) to the reference course (the exact
geometry, re-anchored at via-points), from a polyline sampled every ``reference_spacing_m``.
The track is a lane of half-width ``lane_half_width_m``; ``clearance_m`` = allowance - max
deviation, the allowance being the lane plus the largest commanded offset (start, goal, via-point).
Success: clearance >= 0, goal error <= ``goal_tolerance_m``, every via-point error (nearest
sample) <= ``via_point_tolerance_m``.

Modules
-------
settings     the configuration sections (``configs/tracks.toml``) as validated dataclasses.
environment  the mission JSON (courses, offsets, via-points): parsing and writing.
geometry     course geometry: pieces of constant curvature, paths, the reference course and
             the quality of a trajectory along it.
vehicle      the demonstrator: the time law and the tracked unicycle model.
scenario     the :class:`Tracks` scenario (generic workflow, seg-PDMP hooks, comparison).
compare      thesis Table 5.2 as text and Fig. 5.3 / 5.4 / 5.6 (matplotlib on demand).
"""

from planner.scenarios.tracks.compare import format_table_5_2, plot_comparison
from planner.scenarios.tracks.environment import (
    CourseSpec,
    Mission,
    ViaPoint,
    mission_to_json,
    parse_mission,
)
from planner.scenarios.tracks.geometry import (
    CoursePath,
    ReferenceCourse,
    TrackMetrics,
    course_elements,
)
from planner.scenarios.tracks.scenario import Tracks, plan_single_pdmp
from planner.scenarios.tracks.settings import (
    COURSE_NAMES,
    DIRECTIONS,
    CompareSettings,
    CourseShape,
    CoursesSettings,
    DemoSettings,
    SegmentationSettings,
    SegPlanSettings,
    TracksConfig,
    TrackSettings,
    ValidationSettings,
    VehicleSettings,
)
from planner.scenarios.tracks.vehicle import simulate_missions, time_law

__all__ = [
    "COURSE_NAMES",
    "DIRECTIONS",
    "TracksConfig",
    "CourseSpec",
    "ViaPoint",
    "Mission",
    "CoursePath",
    "ReferenceCourse",
    "TrackMetrics",
    "Tracks",
    "course_elements",
    "time_law",
    "simulate_missions",
    "plan_single_pdmp",
    "TrackSettings",
    "CourseShape",
    "CoursesSettings",
    "VehicleSettings",
    "DemoSettings",
    "SegmentationSettings",
    "SegPlanSettings",
    "ValidationSettings",
    "CompareSettings",
    "parse_mission",
    "mission_to_json",
    "format_table_5_2",
    "plot_comparison",
]
