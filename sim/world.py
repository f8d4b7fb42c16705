"""The PyBullet world: one headless physics client, its robots, payloads and obstacles.

Two rates, kept apart:

- ``physics_hz``: PyBullet's fixed time step, ``dt_phys = 1 / physics_hz``;
- ``control_hz``: the robots' low-level controllers run once per control step, and
  :meth:`World.step_control` then advances ``physics_hz / control_hz`` physics steps with the
  actuation held (re-applying the rotors' external forces before each physics step).

``physics_hz`` must be a multiple of ``control_hz``. The defaults, 400 Hz physics and 100 Hz
control, put one control step on every 10 ms motion-capture sample (the thesis's VICON runs at
100 Hz) and keep the rigid two-vehicle-and-bar loop stiff and stable with a 2.5 ms step.
gym-pybullet-drones' 240/48 also works.

The simulation runs as fast as it can: nothing here sleeps or reads the wall clock.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data

from bus.properties import STANDARD_GRAVITY_MPS2
from bus.validation import finite_number, positive_number
from sim.bodies import BodyState, SimRobot
from sim.hexacopter import Hexacopter, HexacopterGains
from sim.obstacles import ObstacleSpec, create_obstacle_body, parse_obstacle_spec
from sim.payloads import Bar, Cloth
from sim.pioneer import PioneerArm

# Half a physics step of slack when comparing the clock with scheduled times [fraction of dt].
_TIME_SLACK_STEPS = 0.5


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle in the world.

    Attributes
    ----------
    name : str
    body_id : int
    shape : BoxSpec, CylinderSpec or HangerSpec
    """

    name: str
    body_id: int
    shape: ObstacleSpec


@dataclass(frozen=True)
class Contact:
    """One contact point between a moving body (robot or payload) and another body.

    Attributes
    ----------
    body_a, body_b : str
        Names; ``body_a`` is the robot or payload.
    position_on_a_m : np.ndarray, shape (3,)
        Contact point on ``body_a``, world frame [m].
    distance_m : float
        Signed distance, <= 0 (penetration depth) [m].
    """

    body_a: str
    body_b: str
    position_on_a_m: np.ndarray
    distance_m: float


@dataclass(frozen=True)
class Clearance:
    """Closest approach between the moving bodies and the obstacles.

    Attributes
    ----------
    distance_m : float
        Signed distance between the two closest points (negative when penetrating) [m].
    body_a, body_b : str
        The robot or payload, and the obstacle.
    point_on_a_m, point_on_b_m : np.ndarray, shape (3,)
        The closest points, world frame [m].
    """

    distance_m: float
    body_a: str
    body_b: str
    point_on_a_m: np.ndarray
    point_on_b_m: np.ndarray


class World:
    """A headless PyBullet world (``p.DIRECT``) with a ground plane at ``z = 0``.

    Parameters
    ----------
    physics_hz : int
        Physics step rate [Hz].
    control_hz : int
        Low-level control rate [Hz]; must divide ``physics_hz``.
    gravity_mps2 : float
        Gravity magnitude, pointing along -z [m/s^2].
    obstacle_timeline : iterable of (float, Mapping)
        Obstacles that appear during the run: ``(t_s, spec)`` pairs, each added at the end of
        the first control step whose clock reaches ``t_s`` (at creation if ``t_s <= 0``).
    solver_iterations : int
        PyBullet constraint-solver iterations per physics step.

    Raises
    ------
    ValueError
        If a rate is not a positive integer, ``physics_hz % control_hz != 0``, or a timeline
        entry is malformed.
    """

    def __init__(
        self,
        physics_hz: int = 400,
        control_hz: int = 100,
        gravity_mps2: float = STANDARD_GRAVITY_MPS2,
        obstacle_timeline: Iterable[tuple[float, Mapping]] = (),
        solver_iterations: int = 50,
    ) -> None:
        for field_name, rate in (("physics_hz", physics_hz), ("control_hz", control_hz),
                                 ("solver_iterations", solver_iterations)):
            if isinstance(rate, bool) or not isinstance(rate, int | np.integer) or rate <= 0:
                raise ValueError(f"{field_name}: must be a positive integer, got {rate!r}")
        if physics_hz % control_hz != 0:
            raise ValueError(
                f"physics_hz: must be divisible by control_hz ({control_hz}), got {physics_hz}"
            )
        self.gravity_mps2 = positive_number(gravity_mps2, "gravity_mps2")
        self.physics_hz = int(physics_hz)
        self.control_hz = int(control_hz)
        self.physics_steps_per_control = self.physics_hz // self.control_hz
        self._pending_obstacles = self._checked_timeline(obstacle_timeline)

        self.client_id = p.connect(p.DIRECT)
        p.resetSimulation(physicsClientId=self.client_id)
        p.setGravity(0.0, 0.0, -self.gravity_mps2, physicsClientId=self.client_id)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_period_s,
            numSubSteps=0,
            numSolverIterations=int(solver_iterations),
            deterministicOverlappingPairs=1,
            physicsClientId=self.client_id,
        )
        plane = Path(pybullet_data.getDataPath()) / "plane.urdf"
        self.ground_body_id = p.loadURDF(str(plane), physicsClientId=self.client_id)

        self._physics_step_count = 0
        self._robots: dict[str, SimRobot] = {}
        self._payloads: dict[str, Bar | Cloth] = {}
        self._obstacles: dict[str, Obstacle] = {}
        self._add_due_obstacles()

    # ---------------------------------------------------------------- clock and rates
    @property
    def physics_period_s(self) -> float:
        """Physics time step ``1 / physics_hz`` [s]."""
        return 1.0 / self.physics_hz

    @property
    def control_period_s(self) -> float:
        """Control period ``1 / control_hz`` [s]."""
        return 1.0 / self.control_hz

    @property
    def sim_time_s(self) -> float:
        """Simulation clock, ``physics steps taken / physics_hz`` [s] (no drift)."""
        return self._physics_step_count / self.physics_hz

    @property
    def physics_step_count(self) -> int:
        """Physics steps taken since creation."""
        return self._physics_step_count

    # ---------------------------------------------------------------- contents
    @property
    def robots(self) -> dict[str, SimRobot]:
        """Robots by name (a copy)."""
        return dict(self._robots)

    @property
    def payloads(self) -> dict[str, Bar | Cloth]:
        """Payloads by name (a copy)."""
        return dict(self._payloads)

    @property
    def obstacles(self) -> dict[str, Obstacle]:
        """Obstacles by name (a copy), hangers included."""
        return dict(self._obstacles)

    def add_robot(self, robot: SimRobot) -> SimRobot:
        """Register a robot created on this world's client; returns it."""
        if robot.client_id != self.client_id:
            raise ValueError(f"robot {robot.name!r} lives on another physics client")
        self._check_new_name(robot.name)
        self._robots[robot.name] = robot
        return robot

    def spawn_hexacopter(
        self,
        name: str,
        position_m: np.ndarray,
        yaw_rad: float = 0.0,
        arm_joint_positions_rad: np.ndarray = (0.0, 0.0),
        gains: HexacopterGains | None = None,
        passive_arm_joints: tuple[int, ...] = (),
    ) -> Hexacopter:
        """Create a :class:`~sim.hexacopter.Hexacopter` hovering at its spawn pose."""
        self._check_new_name(name)
        robot = Hexacopter(self.client_id, name, position_m, yaw_rad, arm_joint_positions_rad,
                           gains=gains, gravity_mps2=self.gravity_mps2,
                           passive_arm_joints=passive_arm_joints)
        self._robots[name] = robot
        return robot

    def spawn_pioneer(
        self,
        name: str,
        position_xy_m: np.ndarray,
        yaw_rad: float = 0.0,
        arm_joint_positions_rad: np.ndarray = (0.0, 0.0, 0.0, 0.0),
    ) -> PioneerArm:
        """Create a :class:`~sim.pioneer.PioneerArm` standing still on the ground."""
        self._check_new_name(name)
        robot = PioneerArm(self.client_id, name, position_xy_m, yaw_rad, arm_joint_positions_rad)
        self._robots[name] = robot
        return robot

    def add_bar(self, name: str, center_m: np.ndarray, yaw_rad: float = 0.0) -> Bar:
        """Create the rigid bar (not yet grasped)."""
        self._check_new_name(name)
        bar = Bar(self.client_id, name, center_m, yaw_rad)
        self._payloads[name] = bar
        return bar

    def add_cloth(self, name: str, end_a_m: np.ndarray, end_b_m: np.ndarray) -> Cloth:
        """Create the cloth hung between two points (not yet grasped)."""
        self._check_new_name(name)
        cloth = Cloth(self.client_id, name, end_a_m, end_b_m)
        self._payloads[name] = cloth
        return cloth

    def add_obstacle(self, spec: Mapping) -> Obstacle:
        """Create a static obstacle from a spec dict (see :mod:`sim.obstacles`) now.

        Unnamed obstacles are called ``obstacle_<k>``.
        """
        name, shape = parse_obstacle_spec(spec)
        return self._create_obstacle(name, shape)

    def schedule_obstacle(self, time_s: float, spec: Mapping) -> None:
        """Add ``spec`` when the clock reaches ``time_s`` (now if it already has)."""
        self._pending_obstacles.extend(self._checked_timeline([(time_s, spec)]))
        self._pending_obstacles.sort(key=lambda entry: entry[0])
        self._add_due_obstacles()

    # ---------------------------------------------------------------- stepping
    def step_control(self, count: int = 1) -> None:
        """Advance ``count`` control steps.

        Each control step runs every robot's controller once, then takes
        ``physics_steps_per_control`` physics steps (rotor forces re-applied before each), then
        updates the payloads' bookkeeping and adds the obstacles that have come due.
        """
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
            raise ValueError(f"count: must be a non-negative integer, got {count!r}")
        for _ in range(int(count)):
            for robot in self._robots.values():
                robot.update_control(self.control_period_s)
            for _ in range(self.physics_steps_per_control):
                for robot in self._robots.values():
                    robot.apply_physics_step()
                p.stepSimulation(physicsClientId=self.client_id)
                self._physics_step_count += 1
            for payload in self._payloads.values():
                payload.update()
            self._add_due_obstacles()

    def run_for(self, duration_s: float) -> None:
        """Advance by ``duration_s``, a whole number of control periods [s]."""
        duration_s = finite_number(duration_s, "duration_s")
        steps = round(duration_s * self.control_hz)
        if steps < 0 or abs(steps - duration_s * self.control_hz) > 1e-6:
            raise ValueError(
                f"duration_s: must be a non-negative multiple of the control period "
                f"({self.control_period_s} s), got {duration_s}"
            )
        self.step_control(steps)

    # ---------------------------------------------------------------- readouts
    def mocap_states(self) -> dict[str, BodyState]:
        """Ground-truth states of every robot and of the rigid payloads (the bar), now.

        What a motion-capture system would report: pose (position, quaternion xyzw) and twist
        in the world frame, plus each robot's arm joint angles.
        """
        time_s = self.sim_time_s
        states = {name: robot.state(time_s) for name, robot in self._robots.items()}
        for name, payload in self._payloads.items():
            if isinstance(payload, Bar):
                states[name] = payload.state(time_s)
        return states

    def contacts(self) -> list[Contact]:
        """Contact points (from the last physics step) that count as collisions.

        Pairs checked: each robot or payload against each obstacle, robot against robot, and
        each payload against the robots that do not hold it. Not collisions: a payload touching
        its own holders (the grasp), the cloth touching a hanger or lying on a pile (that is the
        task), anything touching the ground.
        """
        found = []
        for name_a, body_a, name_b, body_b in self._collision_pairs(include_robot_pairs=True):
            for point in p.getContactPoints(body_a, body_b, physicsClientId=self.client_id):
                found.append(Contact(name_a, name_b, np.array(point[5]), float(point[8])))
        return found

    def min_clearance(self, max_distance_m: float = 10.0) -> Clearance | None:
        """Closest points between the robots and payloads and the obstacles.

        Uses the collision geometry (``p.getClosestPoints``), pairs as in :meth:`contacts` but
        without robot-robot pairs.

        Parameters
        ----------
        max_distance_m : float
            Search radius [m]; pairs farther apart are ignored.

        Returns
        -------
        Clearance or None
            The closest pair, or ``None`` when no pair is within ``max_distance_m``.
        """
        max_distance_m = positive_number(max_distance_m, "max_distance_m")
        best: Clearance | None = None
        for name_a, body_a, name_b, body_b in self._collision_pairs(include_robot_pairs=False):
            for point in p.getClosestPoints(body_a, body_b, max_distance_m,
                                            physicsClientId=self.client_id):
                if best is None or point[8] < best.distance_m:
                    best = Clearance(float(point[8]), name_a, name_b, np.array(point[5]),
                                     np.array(point[6]))
        return best

    # ---------------------------------------------------------------- lifetime
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client_id is not None and p.isConnected(physicsClientId=self.client_id):
            p.disconnect(physicsClientId=self.client_id)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ---------------------------------------------------------------- internals
    def _check_new_name(self, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"name: must be a non-empty string, got {name!r}")
        if name in self._robots or name in self._payloads or name in self._obstacles:
            raise ValueError(f"name {name!r} is already used in this world")

    def _create_obstacle(self, name: str | None, shape: ObstacleSpec) -> Obstacle:
        if name is None:
            name = f"obstacle_{len(self._obstacles)}"
            while name in self._obstacles:
                name += "_"
        self._check_new_name(name)
        obstacle = Obstacle(name, create_obstacle_body(self.client_id, shape), shape)
        self._obstacles[name] = obstacle
        return obstacle

    def _checked_timeline(
        self, timeline: Iterable[tuple[float, Mapping]]
    ) -> list[tuple[float, str | None, ObstacleSpec]]:
        entries = []
        for index, entry in enumerate(timeline):
            if not isinstance(entry, tuple | list) or len(entry) != 2:
                raise ValueError(f"obstacle_timeline[{index}]: must be a (t_s, spec) pair")
            time_s = finite_number(entry[0], f"obstacle_timeline[{index}] t_s")
            name, shape = parse_obstacle_spec(entry[1])
            entries.append((time_s, name, shape))
        entries.sort(key=lambda item: item[0])
        return entries

    def _add_due_obstacles(self) -> None:
        now = self.sim_time_s + _TIME_SLACK_STEPS * self.physics_period_s
        while self._pending_obstacles and self._pending_obstacles[0][0] <= now:
            _, name, shape = self._pending_obstacles.pop(0)
            self._create_obstacle(name, shape)

    def _collision_pairs(self, include_robot_pairs: bool) -> list[tuple[str, int, str, int]]:
        movers = [(name, robot.body_id) for name, robot in self._robots.items()]
        movers += [(name, payload.body_id) for name, payload in self._payloads.items()]
        pairs = []
        for name_a, body_a in movers:
            for obstacle in self._obstacles.values():
                payload = self._payloads.get(name_a)
                if isinstance(payload, Cloth) and obstacle.shape.kind in ("hanger", "pile"):
                    continue  # a cloth on its hanger or lying on its pile is the task
                pairs.append((name_a, body_a, obstacle.name, obstacle.body_id))
        if include_robot_pairs:
            robots = list(self._robots.items())
            for index, (name_a, robot_a) in enumerate(robots):
                for name_b, robot_b in robots[index + 1:]:
                    pairs.append((name_a, robot_a.body_id, name_b, robot_b.body_id))
            for name_a, payload in self._payloads.items():
                holder_names = {holder.name for holder in payload.holders}
                for name_b, robot in robots:
                    if name_b not in holder_names:
                        pairs.append((name_a, payload.body_id, name_b, robot.body_id))
        return pairs
