"""The small interface between an agent and its robot: set-points in, nothing else.

An agent computes a set-point at the control rate and hands it to a :class:`Driver`. The driver
turns it into whatever its robot speaks: a ``Command`` message to the simulator
(:mod:`drivers.sim`), MAVSDK offboard set-points for a PX4 vehicle (:mod:`drivers.px4`), or
ARIA ``VEL``/``RVEL`` packets for a Pioneer (:mod:`drivers.pioneer`);
:func:`drivers.factory.make_driver` builds any of them by name.

Set-points travel as :class:`bus.schema.Command`; their layouts are fixed once, for every
driver, in :mod:`bus.commands` (re-exported here).

"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Final

import numpy as np

from bus import schema
from bus.commands import (
    AERIAL_POSITION_LENGTH,
    ARM_LENGTHS,
    GROUND_VELOCITY_LENGTH,
    HOLD_LENGTH,
    AerialSetpoint,
    ArmSetpoint,
    GroundSetpoint,
    HoldSetpoint,
    Setpoint,
    aerial_command,
    arm_command,
    ground_command,
    hold_command,
    parse_command,
)

__all__ = [
    "DRIVER_KINDS",
    "AERIAL_POSITION_LENGTH",
    "GROUND_VELOCITY_LENGTH",
    "HOLD_LENGTH",
    "ARM_LENGTHS",
    "DriverError",
    "DriverUnavailable",
    "AerialSetpoint",
    "GroundSetpoint",
    "HoldSetpoint",
    "ArmSetpoint",
    "Setpoint",
    "Driver",
    "aerial_command",
    "ground_command",
    "hold_command",
    "arm_command",
    "parse_command",
]

DRIVER_KINDS: Final = ("sim", "px4", "pioneer")

_LAYOUT_SHAPES: Final = {
    "position": ((AERIAL_POSITION_LENGTH,),),
    "velocity": ((GROUND_VELOCITY_LENGTH,),),
    "hold": ((HOLD_LENGTH,),),
    "arm": tuple((length,) for length in ARM_LENGTHS),
}
"""The shape of ``values`` each command kind has (:mod:`bus.commands`)."""


class DriverError(RuntimeError):
    """A driver could not do what it was asked (not connected, closed, wrong set-point)."""


class DriverUnavailable(DriverError):
    """A part of a driver is not there: an arm link that was not given, pyserial missing."""


class Driver(abc.ABC):
    """One robot's actuator link, used by exactly one agent.

    Subclasses implement :meth:`send` (non-blocking: a set-point replaces the previous one) and
    :meth:`close`. ``command_kinds`` lists the set-point kinds the robot accepts: a MAVSDK
    offboard driver takes ``("position", "hold")``, an ARIA driver ``("velocity", "hold")``.

    Parameters
    ----------
    robot_id : str
        The robot this driver talks to.
    """

    name: str = ""
    command_kinds: tuple[str, ...] = ("position", "velocity", "hold")

    def __init__(self, robot_id: str) -> None:
        if not isinstance(robot_id, str) or not robot_id:
            raise ValueError(f"robot_id: must be a non-empty str, got {robot_id!r}")
        self.robot_id = robot_id
        self._closed = False

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def send(self, command: schema.Command) -> None:
        """Hand one set-point to the robot.

        Raises
        ------
        DriverError
            If the driver is closed, the command is for another robot or of a kind the robot
            does not accept.
        """
        if self._closed:
            raise DriverError(f"{self.name} driver of {self.robot_id!r} is closed")
        if command.robot_id != self.robot_id:
            raise DriverError(
                f"{self.name} driver of {self.robot_id!r} got a command for {command.robot_id!r}"
            )
        if command.kind not in self.command_kinds:
            raise DriverError(
                f"{self.name} driver of {self.robot_id!r} does not accept {command.kind!r} "
                f"set-points (accepts {list(self.command_kinds)})"
            )
        # layout check before anything leaves the process: the number of values of the kind
        # (a Command's values are finite by construction); parse_command names any mismatch
        if command.values.shape not in _LAYOUT_SHAPES.get(command.kind, ()):
            parse_command(command)
        self._send(command)

    def send_values(self, stamp: float, kind: str, values: Sequence[float]) -> None:
        """:meth:`send` of the set-point ``kind`` with ``values`` (its layout in
        :mod:`bus.commands`) stamped ``stamp`` [s, sim time], given as plain floats (the agent
        node's flat path, :class:`agents.agent.AgentStep`). A driver may send it without
        building the command (:class:`drivers.sim.SimDriver`); the checks are the same.

        Raises
        ------
        DriverError
            As :meth:`send`.
        bus.schema.MessageError
            A value that is not finite, or a stamp < 0.
        """
        self.send(schema.Command(stamp, self.robot_id, kind, np.array(values, dtype=float)))

    @abc.abstractmethod
    def _send(self, command: schema.Command) -> None:
        """Deliver a checked command."""

    def close(self) -> None:
        """Release the link (idempotent)."""
        self._closed = True

    def __enter__(self) -> Driver:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
