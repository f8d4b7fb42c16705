"""The direct simulator driver: set-points go to the sim process as ``Command`` messages.

The sim process (:mod:`sim.node`) subscribes to ``<ns>/robot/<id>/command`` and applies the
latest command of each robot before its next control step (an ``"arm"`` command moves only the
arm's servo targets). Commands are published with blocking congestion control: in lockstep the
simulator waits for every agent's command of a step, so a dropped command would cost a timeout.
"""

from __future__ import annotations

from bus import keys, schema
from bus.node import Bus
from drivers.base import Driver

__all__ = ["SimDriver"]


class SimDriver(Driver):
    """Publish an agent's set-points to the simulator.

    Parameters
    ----------
    robot_id : str
        The simulated robot.
    bus : bus.node.Bus
        The agent's bus (shared; not closed by the driver).
    namespace : str
        Key namespace of the stack.
    """

    name = "sim"
    command_kinds = ("position", "velocity", "hold", "arm")

    def __init__(self, robot_id: str, bus: Bus, namespace: str = keys.DEFAULT_NAMESPACE) -> None:
        super().__init__(robot_id)
        self._bus = bus
        self.key = keys.robot_command(robot_id, namespace)
        self.sent = 0

    def _send(self, command: schema.Command) -> None:
        self._bus.publish(self.key, command, block=True)
        self.sent += 1
