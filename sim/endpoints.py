"""Robot protocol endpoints served by the sim process: a PX4 vehicle or a Pioneer per robot.

With an endpoint, a simulated robot is driven the way the real one is: its agent talks MAVLink
(:mod:`drivers.px4` against :class:`sim.px4_endpoint.Px4Endpoint`) or ARIA/P2OS
(:mod:`drivers.pioneer` against :class:`sim.pioneer_endpoint.PioneerEndpoint`) on a loopback
port, and the sim applies no bus command to that robot's base (its arm still takes ``"arm"``
commands from the bus: the arm is on neither protocol).

An endpoint is named on the sim's command line as ``ROBOT=PROTOCOL:PORT``
(``pdmp sim-node --endpoint hexacopter_1=px4:14540``; ``pdmp up --drivers`` chooses the ports):

- ``px4``: an aerial robot; the vehicle sends MAVLink to ``127.0.0.1:PORT`` as PX4 SITL does,
  and the agent listens there: ``--connect udpin://127.0.0.1:PORT``;
- ``pioneer``: a ground robot; the robot listens on ``127.0.0.1:PORT`` as MobileSim does:
  ``--connect tcp://127.0.0.1:PORT``. Its odometry frame is the robot's spawn pose, which the
  driver's ``origin_pose`` must be.

Time: the endpoints' timers (PX4's offboard loss, the Pioneer's watchdog and SIP period) run on
the time the sim steps them with, which is sim time (plus the wall time the sim spent at its
start gate, where the world stands still but the robots must already answer their hosts).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Final

from sim.hexacopter import Hexacopter
from sim.pioneer import PioneerArm
from sim.pioneer_endpoint import MotionLimits

__all__ = ["PROTOCOLS", "HEXACOPTER_GROUND_Z_M", "SIMULATED_PIONEER_LIMITS", "EndpointSpec",
           "RobotEndpoint", "check_speed"]

PROTOCOLS: Final = ("px4", "pioneer")
"""Protocols an endpoint speaks: ``px4`` for aerial robots, ``pioneer`` for ground robots."""

HEXACOPTER_GROUND_Z_M: Final = 0.525
"""Base height of a simulated hexacopter resting on the ground, arm at (0, 0) [m]."""

SIMULATED_PIONEER_LIMITS: Final = MotionLimits(
    trans_accel_mm_s2=4000.0, trans_decel_mm_s2=20000.0, rot_accel_deg_s2=1400.0,
    rot_decel_deg_s2=1400.0)
"""Firmware acceleration limits of the simulated Pioneer: about what the simulated robot's
wheel motors can do (4 m/s^2 up, 20 m/s^2 down, 25 rad/s^2 turning), so the firmware's ramp is
not tighter than the robot. The tracks plans need it (1.1 m/s within a second, turns at up to
5 rad/s^2, a stop from 1 m/s at the end); a P3-DX's power-on 300 mm/s^2 and 100 deg/s^2 would
leave the robot a metre behind them."""

_SPEC: Final = re.compile(r"^(?P<robot>[^=\s]+)=(?P<protocol>[a-z0-9]+):(?P<port>\d+)$")


@dataclass(frozen=True)
class EndpointSpec:
    """Which protocol serves which robot on which loopback port.

    Attributes
    ----------
    robot_id : str
        The simulated robot.
    protocol : str
        ``"px4"`` or ``"pioneer"``.
    port : int
        PX4: the agent's listening UDP port (the vehicle sends to it); Pioneer: the robot's
        listening TCP port. 1..65535.
    """

    robot_id: str
    protocol: str
    port: int

    def __post_init__(self) -> None:
        if not isinstance(self.robot_id, str) or not self.robot_id:
            raise ValueError(f"endpoint robot id: must be a non-empty str, got {self.robot_id!r}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"endpoint of {self.robot_id!r}: protocol: must be one of "
                             f"{list(PROTOCOLS)}, got {self.protocol!r}")
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not (
                1 <= self.port <= 65535):
            raise ValueError(f"endpoint of {self.robot_id!r}: port: must be an int in 1..65535, "
                             f"got {self.port!r}")

    @classmethod
    def parse(cls, text: str) -> EndpointSpec:
        """Read ``ROBOT=PROTOCOL:PORT`` (e.g. ``hexacopter_1=px4:14540``).

        Raises
        ------
        ValueError
            Naming the option and what is wrong.
        """
        match = _SPEC.match(text.strip()) if isinstance(text, str) else None
        if match is None:
            raise ValueError(f"--endpoint: expected ROBOT=PROTOCOL:PORT (e.g. "
                             f"hexacopter_1=px4:14540), got {text!r}")
        return cls(match["robot"], match["protocol"], int(match["port"]))

    def option(self) -> str:
        """The ``--endpoint`` value of this spec."""
        return f"{self.robot_id}={self.protocol}:{self.port}"

    @property
    def url(self) -> str:
        """The URL an agent's driver connects with (``pdmp agent --connect``)."""
        if self.protocol == "px4":
            return f"udpin://127.0.0.1:{self.port}"
        return f"tcp://127.0.0.1:{self.port}"


class RobotEndpoint:
    """One robot's protocol endpoint inside the sim (see the module docstring).

    Single-threaded: the sim loop creates, steps and closes it.

    Parameters
    ----------
    spec : EndpointSpec
    robot : sim.hexacopter.Hexacopter or sim.pioneer.PioneerArm
        The simulated robot; ``px4`` needs a hexacopter, ``pioneer`` a Pioneer.

    Raises
    ------
    ValueError
        The protocol does not fit the robot, or the port cannot be used.
    """

    def __init__(self, spec: EndpointSpec, robot: Any) -> None:
        self.spec = spec
        self.robot_id = spec.robot_id
        self.protocol = spec.protocol
        self.origin_pose: tuple[float, float, float] | None = None
        if spec.protocol == "px4":
            if not isinstance(robot, Hexacopter):
                raise ValueError(f"endpoint {spec.option()}: PX4 flies aerial robots; "
                                 f"{spec.robot_id!r} is a {type(robot).__name__}")
            from sim.px4_bodies import HexacopterBody
            from sim.px4_endpoint import Px4Endpoint, Px4EndpointSettings

            self.endpoint: Any = Px4Endpoint(
                spec.robot_id, spec.port, HexacopterBody(robot),
                Px4EndpointSettings(ground_z_m=HEXACOPTER_GROUND_Z_M))
        else:
            if not isinstance(robot, PioneerArm):
                raise ValueError(f"endpoint {spec.option()}: the Pioneer protocol drives ground "
                                 f"robots; {spec.robot_id!r} is a {type(robot).__name__}")
            from sim.pioneer_endpoint import PioneerBody, PioneerEndpoint

            body = PioneerBody(robot)
            # The odometry frame is where the robot stands now (its spawn pose), as a robot
            # powered on there; the driver places it in W with the same pose.
            self.origin_pose = tuple(float(v) for v in body.pose())
            try:
                self.endpoint = PioneerEndpoint(body, port=spec.port, name=spec.robot_id,
                                                limits=SIMULATED_PIONEER_LIMITS,
                                                odometry_origin=self.origin_pose)
            except OSError as error:
                raise ValueError(f"endpoint {spec.option()}: cannot listen on "
                                 f"127.0.0.1:{spec.port}: {error}") from None
        self.closed = False

    def step(self, now_s: float) -> None:
        """Serve the host and run the robot's firmware logic at time ``now_s`` [s]."""
        if not self.closed:
            self.endpoint.step(now_s)

    @property
    def ready(self) -> bool:
        """Whether a host is driving the robot: PX4 armed in OFFBOARD; Pioneer open, motors on."""
        if self.closed:
            return False
        if self.protocol == "px4":
            return bool(self.endpoint.armed and self.endpoint.flight_mode == "offboard")
        return self.endpoint.session == "open" and self.endpoint.motors_enabled

    @property
    def released(self) -> bool:
        """Whether the host let go: PX4 disarmed (landed); Pioneer connection closed."""
        if self.closed:
            return True
        if self.protocol == "px4":
            return not self.endpoint.armed
        return not self.endpoint.client_connected

    def status(self) -> dict[str, Any]:
        """What the robot's firmware reports (JSON-able), for the sim's physics report."""
        endpoint = self.endpoint
        status: dict[str, Any] = {"protocol": self.protocol, "port": self.spec.port,
                                  "url": self.spec.url}
        if self.protocol == "px4":
            stats = endpoint.stats
            status.update(mode=endpoint.flight_mode, armed=bool(endpoint.armed),
                          landed=bool(endpoint.landed), setpoints=int(stats["setpoints"]),
                          offboard_losses=int(stats["offboard_losses"]),
                          malformed=int(stats["malformed"]))
        else:
            stats = endpoint.stats
            status.update(session=endpoint.session, connected=endpoint.client_connected,
                          motors_enabled=bool(endpoint.motors_enabled),
                          watchdog_stops=int(stats["watchdog_stops"]),
                          sips_sent=int(stats["sips_sent"]), packets=int(stats["packets"]),
                          odometry_origin=list(self.origin_pose or ()))
        return status

    def close(self) -> None:
        """Close the sockets (idempotent); a Pioneer is stopped."""
        if not self.closed:
            self.closed = True
            self.endpoint.close()


def check_speed(speed: float | None, specs: list[EndpointSpec] | tuple[EndpointSpec, ...]) -> None:
    """Refuse lockstep (``speed=None``) with endpoints: the hosts' timeouts are wall time.

    Raises
    ------
    ValueError
        Naming ``--speed`` and the endpoints.
    """
    if specs and (speed is None or not math.isfinite(speed)):
        robots = ", ".join(spec.robot_id for spec in specs)
        raise ValueError(f"--speed: robots driven through protocol endpoints ({robots}) need a "
                         "real-time factor (e.g. 1), not lockstep: their drivers and firmware "
                         "time out on wall time")
