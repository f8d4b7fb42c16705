"""The direct simulator driver: set-points go to the sim process as ``Command`` messages.

The sim process (:mod:`sim.node`) subscribes to ``<ns>/robot/<id>/command`` and applies the
latest command of each robot before its next control step (an ``"arm"`` command moves only the
arm's servo targets). Commands are published with blocking congestion control: in lockstep the
simulator waits for every agent's command of a step, so a dropped command would cost a timeout.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bus import keys, schema
from bus.node import Bus
from drivers.base import Driver

__all__ = ["SimDriver"]

_ENCODERS_MAX = 16
"""Encoders kept per driver (one per command kind and length: a few)."""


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
        self._encoders: dict[tuple[str, int], schema.FlatEncoder] = {}

    def send_values(self, stamp: float, kind: str, values: Sequence[float]) -> None:
        """:meth:`drivers.base.Driver.send_values` without a message: the first set-point of
        each kind and length goes the long way (every check of :meth:`send`), and its
        :class:`bus.schema.FlatEncoder` then encodes the next ones (the same bytes; the
        stamp's and the values' checks are the encoder's, the rest holds by construction)."""
        encoder = self._encoders.get((kind, len(values)))
        if encoder is None or self._closed:
            command = schema.Command(stamp, self.robot_id, kind, np.array(values, dtype=float))
            self.send(command)  # raises what send raises
            if len(self._encoders) < _ENCODERS_MAX:
                self._encoders[(kind, len(values))] = schema.FlatEncoder(command)
            return
        self._bus.publish_raw(self.key, encoder.encode(stamp, values), block=True)
        self.sent += 1

    def _send(self, command: schema.Command) -> None:
        self._bus.publish(self.key, command, block=True)
        self.sent += 1
