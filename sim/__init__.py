"""The PyBullet world of the stack, as a library (headless, no networking).

- :class:`~sim.world.World`: one ``p.DIRECT`` physics client with named physics and control
  rates, obstacles (boxes, cylinders, the hanger, and a timeline of obstacles that appear),
  ground-truth "motion-capture" states, contacts and clearance;
- robot models: :class:`~sim.hexacopter.Hexacopter` (hexacopter with a 2-DoF arm, cascaded
  position controller over a body-wrench rotor model) and :class:`~sim.pioneer.PioneerArm`
  (Pioneer-3-DX-sized differential drive with a 4-DoF arm);
- payloads: :class:`~sim.payloads.Bar` (grasped rigidly) and :class:`~sim.payloads.Cloth`
  (hinged strip with a length limit and a stretch readout);
- scenario set-ups: :func:`~sim.scenarios.build_aerial_transport`,
  :func:`~sim.scenarios.build_tracks`, :func:`~sim.scenarios.build_hang_dry`.

Frames: world ENU (x east/forward, y north/left, z up), metres, radians, quaternions x, y, z, w.
The URDF models live in ``sim/models/``; their physical constants are parsed by
:mod:`bus.properties`.
"""

from sim.bodies import BodyState
from sim.hexacopter import Hexacopter, HexacopterGains
from sim.payloads import Bar, Cloth
from sim.pioneer import PioneerArm
from sim.scenarios import (
    AerialTransportSetup,
    HangDrySetup,
    TracksSetup,
    build_aerial_transport,
    build_hang_dry,
    build_tracks,
)
from sim.world import Clearance, Contact, Obstacle, World

__all__ = [
    "AerialTransportSetup",
    "Bar",
    "BodyState",
    "Clearance",
    "Cloth",
    "Contact",
    "HangDrySetup",
    "Hexacopter",
    "HexacopterGains",
    "Obstacle",
    "PioneerArm",
    "TracksSetup",
    "World",
    "build_aerial_transport",
    "build_hang_dry",
    "build_tracks",
]
