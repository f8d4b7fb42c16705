"""Where the team stands at the end of each phase: the mission's via-points, from the world.

The demonstration optimizer ends every phase on these states, and the online planner aims every
phase at them (thesis 5: via-points are the regional goals of the phases they end), so they
are computed from what is sensed (the pile, the obstacles, the hanger) and never learned.

Formation
---------
While carrying, the two bases stand side by side at ``c +- [0, B/2]`` (headings 0, along the
mission), ``B = d_c + 2 (delta + rho_c)``: each gripper reaches ``rho_c`` from its mount toward the
partner, so the grippers are ``d_c`` apart at height ``z_c``. ``c``, the mean of the two base
origins, is the team's position; its outline reaches ``W = B/2 + R`` to each side (``R`` the base
disc radius).

Via-points (all states (14,), W frame)
--------------------------------------
* ``start``: the given base poses, arms stowed (grippers ``stow_reach`` toward the partner);
* ``stance`` (end of approach): each robot beside the pile, heading 0, gripper ``hover`` above
  its grasp point ``[x_p, y_p +- (L/2 - inset), h_p]``, reached ``stance_reach`` from the mount;
* ``lift`` (inside the grasp): the grippers ``lift_height`` higher, 1 cm closer;
* ``exit`` (end of grasp): the carry formation at ``c = [x_p + exit_distance, y_p]``;
* ``beside(box, side)`` (end of avoid): the formation at ``x = x_box`` with its outline
  ``side_margin`` clear of the box, on the left (side +1) or the right (side -1);
* ``past(box)`` (end of pass): the formation ``pass_distance`` past the box's far face, on the lane;
* ``stretch``: the right robot before the bar (heading 0), the left robot behind it facing back
  (heading -pi: it drove around the bar's left post), grippers ``stretch_gap`` from the bar at
  ``stretch_height``, both arms straight ahead;
* ``hang``: the bases roll toward the bar, the grippers ``hang_gap`` from it and ``hang_drop``
  below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.scenarios.hangdry.body import (
    SIDES,
    ClothBody,
    RobotBody,
    arm_joints_for,
)
from planner.scenarios.hangdry.environment import BoxObstacle, HangDryEnv, sort_obstacles
from planner.scenarios.hangdry.settings import HangDryConfig

__all__ = ["Layout", "HangerGeometry", "cloth_sag"]


def cloth_sag(held_length_m: float, gripper_distance_m: np.ndarray) -> np.ndarray:
    """Lowest point of a held cloth below its grippers' midpoint, ``sqrt((L/2)^2 - (d/2)^2)``.

    The cloth cannot stretch, so it lies within the ellipse with foci at the grippers; hanging,
    its lowest point is at most this far below their chord (0 when taut).
    """
    half = 0.5 * np.asarray(gripper_distance_m, dtype=float)
    return np.sqrt(np.maximum((0.5 * held_length_m) ** 2 - half**2, 0.0))


@dataclass(frozen=True)
class HangerGeometry:
    """The hanger: ``bar`` (2, 3) the bar axis's ends (along W's y), ``posts`` (2, 2, 3) the posts'
    axes from the ground to the bar, radii, and the bar's top height."""

    bar: np.ndarray
    posts: np.ndarray
    bar_radius_m: float
    post_radius_m: float

    @property
    def top_m(self) -> float:
        return float(self.bar[0, 2] + self.bar_radius_m)


class Layout:
    """The via-points and the feasibility checks of hang-dry environments.

    Parameters
    ----------
    config : the scenario's settings.
    body : the robots' body model (:func:`~planner.scenarios.hangdry.body.read_robot_body`).
    cloth : the cloth (:func:`~planner.scenarios.hangdry.body.read_cloth`).
    """

    def __init__(self, config: HangDryConfig, body: RobotBody, cloth: ClothBody) -> None:
        self.config = config
        self.body = body
        self.cloth = cloth
        formation = config.formation
        self.held_length_m = cloth.rest_length_m - 2.0 * config.cloth.grasp_inset_m
        """Cloth length between the two pinches."""
        self.base_separation_m = formation.carry_gripper_distance_m + 2.0 * (
            body.mount_offset_m + formation.carry_reach_m)
        """``B``, distance between the two carrying bases."""
        self.half_width_m = 0.5 * self.base_separation_m + body.base_radius_m
        """``W``, the carrying team's outline to each side of its centre."""
        self._margin = config.robot.joint_limit_margin_rad

    # ------------------------------------------------------------ one robot
    def _joints(self, gripper_base: np.ndarray, side: float, what: str) -> np.ndarray:
        try:
            return arm_joints_for(gripper_base, self.body, side, self._margin,
                                  self.config.formation.nominal_joints_rad)
        except ValueError as error:
            raise ValueError(f"{what}: {error}") from None

    def _robot(self, base_xy: np.ndarray, heading: float, gripper_base: np.ndarray,
               side: float, what: str) -> np.ndarray:
        joints = self._joints(gripper_base, side, what)
        return np.array([base_xy[0], base_xy[1], heading, *joints])

    def _base_for_gripper(self, gripper_xy: np.ndarray, heading: float,
                          gripper_base: np.ndarray) -> np.ndarray:
        """Base origin (2,) that puts a gripper at ``gripper_base`` (base frame) on a world xy."""
        cos, sin = math.cos(heading), math.sin(heading)
        offset = np.array([cos * gripper_base[0] - sin * gripper_base[1],
                           sin * gripper_base[0] + cos * gripper_base[1]])
        return np.asarray(gripper_xy, dtype=float) - offset

    # ------------------------------------------------------------ via-points
    def carry(self, x: float, y: float) -> np.ndarray:
        """The carry formation with its centre at ``(x, y)`` (14,)."""
        f = self.config.formation
        half = 0.5 * self.base_separation_m
        mount = self.body.mount_m
        parts = []
        for side, base_y in zip(SIDES, (y + half, y - half), strict=True):
            gripper = np.array([mount[0], side * (self.body.mount_offset_m + f.carry_reach_m),
                                f.carry_height_m])
            parts.append(self._robot(np.array([x, base_y]), 0.0, gripper, side, "carry pose"))
        return np.concatenate(parts)

    def start(self, env: HangDryEnv) -> np.ndarray:
        """Start state (14,): the given base poses, arms stowed toward the partner."""
        f = self.config.formation
        mount = self.body.mount_m
        parts = []
        for side, pose, label in zip(SIDES, (env.start_left, env.start_right),
                                     ("starts.left", "starts.right"), strict=True):
            gripper = np.array([mount[0], side * (self.body.mount_offset_m + f.stow_reach_m),
                                f.stow_height_m])
            parts.append(self._robot(np.array(pose[:2]), pose[2], gripper, side, label))
        return np.concatenate(parts)

    def grasp_points(self, env: HangDryEnv) -> np.ndarray:
        """Where the grippers pinch the cloth on the pile (2, 3): left robot's, right robot's."""
        half = 0.5 * self.held_length_m
        x, y = env.pile_center
        return np.array([[x, y + half, env.pile_height], [x, y - half, env.pile_height]])

    def _at_pile(self, env: HangDryEnv, inward_m: float, above_m: float) -> np.ndarray:
        f = self.config.formation
        points = self.grasp_points(env)
        mount = self.body.mount_m
        parts = []
        for i, side in enumerate(SIDES):
            # the base stays at the stance; the gripper moves inward and up from the grasp point
            gripper_stance = np.array([mount[0], side * (self.body.mount_offset_m
                                                         + f.stance_reach_m), 0.0])
            base = self._base_for_gripper(points[i, :2], 0.0, gripper_stance)
            gripper = gripper_stance + np.array(
                [0.0, side * inward_m, points[i, 2] + self.config.cloth.hover_m + above_m])
            parts.append(self._robot(base, 0.0, gripper, side, "pile.height"))
        return np.concatenate(parts)

    def stance(self, env: HangDryEnv) -> np.ndarray:
        """End of the approach (14,): grippers ``hover`` above the grasp points."""
        return self._at_pile(env, 0.0, 0.0)

    def lift(self, env: HangDryEnv) -> np.ndarray:
        """Inside the grasp (14,): the grippers ``lift_height`` up and 1 cm inward."""
        return self._at_pile(env, 0.01, self.config.formation.lift_height_m)

    def exit(self, env: HangDryEnv) -> np.ndarray:
        """End of the grasp (14,): the carry formation ``exit_distance`` past the pile."""
        return self.carry(env.pile_center[0] + self.config.formation.exit_distance_m, env.lane_y)

    def beside_y(self, box: BoxObstacle, side: float) -> float:
        """Team centre y that keeps ``side_margin`` between its outline and ``box``."""
        reach = box.half_size[1] + self.half_width_m + self.config.formation.side_margin_m
        return box.center[1] + side * reach

    def beside(self, box: BoxObstacle, side: float) -> np.ndarray:
        """End of the avoid phase (14,): the team alongside ``box`` on ``side`` (+1 left)."""
        return self.carry(box.center[0], self.beside_y(box, side))

    def past(self, env: HangDryEnv, box: BoxObstacle) -> np.ndarray:
        """End of the pass phase (14,): ``pass_distance`` past ``box``, back on the lane."""
        return self.carry(box.far_x + self.config.formation.pass_distance_m, env.lane_y)

    def stretch(self, env: HangDryEnv) -> np.ndarray:
        """End of the stretch (14,): one robot on each side of the bar, the cloth taut above it."""
        f = self.config.formation
        return self._across_bar(env, f.stretch_gap_m, f.stretch_height_m, f.stretch_reach_m,
                                "hanger.height")

    def hang(self, env: HangDryEnv) -> np.ndarray:
        """End of the hang (14,): both bases closer to the bar, grippers lowered beside it."""
        f = self.config.formation
        return self._across_bar(env, f.hang_gap_m, env.hanger_height - f.hang_drop_m,
                                f.stretch_reach_m, "hanger.height")

    def _across_bar(self, env: HangDryEnv, gap: float, height: float, reach: float,
                    what: str) -> np.ndarray:
        x_h, y_h = env.hanger_center
        mount = self.body.mount_m
        parts = []
        # left robot behind the bar facing back (-pi), right robot before it facing +x
        for side, heading, sign in ((SIDES[0], -math.pi, 1.0), (SIDES[1], 0.0, -1.0)):
            gripper = np.array([mount[0] + reach, side * self.body.mount_offset_m, height])
            base = self._base_for_gripper(np.array([x_h + sign * gap, y_h]), heading, gripper)
            parts.append(self._robot(base, heading, gripper, side, what))
        return np.concatenate(parts)

    # ------------------------------------------------------------ the world's things
    def pile_box(self, env: HangDryEnv) -> tuple[np.ndarray, np.ndarray]:
        """The pile as a box: centre (3,) and half size (3,); its top is just under the cloth."""
        top = env.pile_height - 0.5 * self.cloth.thickness_m
        half_x, half_y = self.config.world.pile_half_size_m
        return (np.array([*env.pile_center, 0.5 * top]), np.array([half_x, half_y, 0.5 * top]))

    def hanger(self, env: HangDryEnv) -> HangerGeometry:
        """The hanger's bar and posts (bar along W's y)."""
        w = self.config.world
        x_h, y_h = env.hanger_center
        half = 0.5 * w.hanger_bar_length_m
        h = env.hanger_height
        bar = np.array([[x_h, y_h - half, h], [x_h, y_h + half, h]])
        posts = np.array([[[x_h, y_h + s * half, 0.0], [x_h, y_h + s * half, h]]
                          for s in (-1.0, 1.0)])
        return HangerGeometry(bar, posts, w.hanger_bar_radius_m, w.hanger_post_radius_m)

    def phase_ends(self, env: HangDryEnv, sides: list[float]) -> list[np.ndarray]:
        """The via-points of a whole mission in order, one avoidance side per obstacle."""
        ends = [self.stance(env), self.exit(env)]
        for box, side in zip(env.obstacles, sides, strict=True):
            ends += [self.beside(box, side), self.past(env, box)]
        return ends + [self.stretch(env), self.hang(env)]

    # ------------------------------------------------------------ feasibility
    def check(self, env: HangDryEnv, where: str = "environment") -> None:
        """Raise ``ValueError`` naming the field when the mission cannot be done in ``env``.

        Checks: the grasp and the hang within the arms' reach (``pile.height``,
        ``hanger.height``), the stretched cloth above the bar, the robots' starts clear of each
        other and of the pile, no obstacle on the pile or on the hanger, each obstacle far enough
        past the previous one for the team to get back on the lane, and the hanger reachable
        (far enough past the last obstacle or the pile, near the lane).
        """
        f = self.config.formation
        for label, value, build in (("pile.height", env.pile_height, self.stance),
                                    ("pile.height", env.pile_height, self.lift),
                                    ("hanger.height", env.hanger_height, self.stretch),
                                    ("hanger.height", env.hanger_height, self.hang)):
            try:
                build(env)
            except ValueError as error:
                raise ValueError(f"{where}.{label}: {value} m is out of the arms' reach "
                                 f"({error})") from None
        hanger = self.hanger(env)
        lowest = f.stretch_height_m - float(cloth_sag(self.held_length_m, 2.0 * f.stretch_gap_m))
        if lowest < hanger.top_m + self.config.optimizer.margin_m:
            raise ValueError(
                f"{where}.hanger.height: {env.hanger_height} m is too high: the stretched cloth "
                f"hangs down to {lowest:.3f} m, it must clear the bar's top {hanger.top_m:.3f} m "
                f"by {self.config.optimizer.margin_m} m")
        radius = self.body.base_radius_m
        pile_centre, pile_half = self.pile_box(env)
        starts = self.start(env)
        centres = []
        for i, label in enumerate(("starts.left", "starts.right")):
            x, y, psi = starts[7 * i:7 * i + 3]
            cx, cy = self.body.footprint_centre_m
            centre = np.array([x + math.cos(psi) * cx - math.sin(psi) * cy,
                               y + math.sin(psi) * cx + math.cos(psi) * cy])
            gap = np.abs(centre - pile_centre[:2]) - pile_half[:2]
            if np.all(gap < radius):
                raise ValueError(f"{where}.{label}: the robot starts on the pile")
            if centre[0] > pile_centre[0] - pile_half[0]:
                raise ValueError(f"{where}.{label}: the robot must start before the pile "
                                 f"(x < {pile_centre[0] - pile_half[0]:.2f} m)")
            centres.append(centre)
        if np.linalg.norm(centres[0] - centres[1]) < 2.0 * radius:
            raise ValueError(f"{where}.starts.right: the two robots overlap at the start")
        if starts[1] <= starts[8]:
            raise ValueError(f"{where}.starts.left: the left robot must start left of the right "
                             "one (greater y)")
        free_from = env.pile_center[0] + f.exit_distance_m + radius
        pile_zone_y = pile_half[1] + 2.0 * radius
        x_h, y_h = env.hanger_center
        hanger_zone = (x_h - f.stretch_gap_m - f.stretch_reach_m - 3.0 * radius,
                       0.5 * self.config.world.hanger_bar_length_m + 3.0 * radius)
        for i, box in enumerate(env.obstacles):
            at = f"{where}.obstacles[{i}].center"
            if box.near_x < free_from and abs(box.center[1] - env.lane_y) < (
                    box.half_size[1] + pile_zone_y):
                raise ValueError(f"{at}: the box stands on the pile (it must start past "
                                 f"x = {free_from:.2f} m, where the team has left the pile)")
            if box.far_x > hanger_zone[0] and abs(box.center[1] - y_h) < (
                    box.half_size[1] + hanger_zone[1]):
                raise ValueError(f"{at}: the box stands on the hanger (the stretch needs the "
                                 f"area past x = {hanger_zone[0]:.2f} m free)")
            if box.near_x < free_from:
                raise ValueError(f"{at}: the box's near face x = {box.near_x:.2f} m is before "
                                 f"where the team leaves the pile ({free_from:.2f} m)")
            if i > 0:
                previous = env.obstacles[i - 1]
                resume = previous.far_x + f.pass_distance_m + radius
                if box.near_x < resume:
                    raise ValueError(
                        f"{at}: only {box.near_x - previous.far_x:.2f} m after obstacles[{i - 1}]"
                        f"; the team needs {f.pass_distance_m + radius:.2f} m to get back on "
                        "the lane before the next box")
        last = (env.obstacles[-1].far_x + f.pass_distance_m if env.obstacles
                else env.pile_center[0] + f.exit_distance_m)
        low, _ = self.config.family.hanger_gap
        if x_h - last < low:
            raise ValueError(
                f"{where}.hanger.center: the hanger is unreachable: it stands "
                f"{x_h - last:.2f} m past where the team gets back on the lane "
                f"(x = {last:.2f} m); the stretch needs at least {low} m")
        _, high_y = self.config.family.hanger_y
        if abs(y_h - env.lane_y) > 2.0 * high_y + 1e-9:
            raise ValueError(f"{where}.hanger.center: {abs(y_h - env.lane_y):.2f} m off the lane "
                             f"(the pile's y); at most {2.0 * high_y} m")

    # ------------------------------------------------------------ environments
    def demonstration_environments(self) -> list[HangDryEnv]:
        """The configured demonstration environments (see :class:`DemoSettings`)."""
        demos = self.config.demonstrations
        stance = self.stance(HangDryEnv((0, 0, 0), (0, 0, 0), (0.0, 0.0),
                                        demos.pile_heights[0], (9.0, 0.0), 0.25))
        envs = []
        for i in range(demos.count):
            start = demos.starts[i % len(demos.starts)]
            height = demos.pile_heights[i % len(demos.pile_heights)]
            gap, offset, hx, hy, hz = demos.obstacles[i]
            exit_x = self.config.formation.exit_distance_m
            box = BoxObstacle((exit_x + gap + hx, offset), (hx, hy, hz))
            hanger_gap, hanger_y, hanger_height = demos.hangers[i % len(demos.hangers)]
            hanger_x = box.far_x + self.config.formation.pass_distance_m + hanger_gap
            envs.append(HangDryEnv(
                self._start_pose(stance, 0, start[:3]), self._start_pose(stance, 1, start[3:]),
                (0.0, 0.0), height, (hanger_x, hanger_y), hanger_height, (box,)))
        return envs

    @staticmethod
    def _start_pose(stance: np.ndarray, robot: int, offset: tuple[float, ...]
                    ) -> tuple[float, float, float]:
        """A start pose ``[dx, dy away from the partner, dpsi]`` from a robot's stance."""
        outward = 1.0 if robot == 0 else -1.0
        x, y, psi = stance[7 * robot:7 * robot + 3]
        return (float(x + offset[0]), float(y + outward * offset[1]),
                float(psi + outward * offset[2]))

    def sample(self, count: int, rng: np.random.Generator,
               n_obstacles: int | list[int] | None = None) -> list[HangDryEnv]:
        """``count`` random environments of the family (``[family]``).

        Parameters
        ----------
        n_obstacles : obstacles per environment: one count, one per environment, or None for
            ``k = i mod (max_obstacles + 1)`` (0, 1, 2, 3, 0, ...).
        """
        fam = self.config.family
        f = self.config.formation
        envs = []
        for i in range(count):
            if n_obstacles is None:
                k = i % (fam.max_obstacles + 1)
            elif isinstance(n_obstacles, int):
                k = n_obstacles
            else:
                k = int(n_obstacles[i])
            pile = rng.uniform(*fam.pile_xy, size=2)
            height = rng.uniform(*fam.pile_height)
            probe = HangDryEnv((0, 0, 0), (0, 0, 0), (float(pile[0]), float(pile[1])),
                               float(height), (pile[0] + 9.0, pile[1]), 0.25)
            stance = self.stance(probe)
            starts = [self._start_pose(stance, robot, (rng.uniform(*fam.start_dx),
                                                       rng.uniform(*fam.start_dy),
                                                       rng.uniform(*fam.start_dpsi)))
                      for robot in range(2)]
            cursor = pile[0] + f.exit_distance_m
            boxes = []
            for _ in range(k):
                half = (rng.uniform(*fam.obstacle_half_x), rng.uniform(*fam.obstacle_half_y),
                        rng.uniform(*fam.obstacle_half_z))
                near = cursor + rng.uniform(*fam.obstacle_gap)
                offset = rng.uniform(*fam.obstacle_offset) * (1.0 if rng.random() < 0.5
                                                              else -1.0)
                box = BoxObstacle((float(near + half[0]), float(pile[1] + offset)),
                                  tuple(float(v) for v in half))
                boxes.append(box)
                cursor = box.far_x + f.pass_distance_m
            hanger_x = cursor + rng.uniform(*fam.hanger_gap)
            hanger_y = pile[1] + rng.uniform(*fam.hanger_y)
            envs.append(HangDryEnv(starts[0], starts[1], (float(pile[0]), float(pile[1])),
                                   float(height), (float(hanger_x), float(hanger_y)),
                                   float(rng.uniform(*fam.hanger_height)),
                                   sort_obstacles(tuple(boxes))))
        return envs
