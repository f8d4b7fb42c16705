"""Build any driver by name (kept apart from :mod:`drivers.base`, which every driver imports)."""

from __future__ import annotations

from drivers.base import DRIVER_KINDS, Driver

__all__ = ["make_driver"]


def make_driver(kind: str, robot_id: str, **options: object) -> Driver:
    """Create the driver named ``kind`` for ``robot_id``.

    Parameters
    ----------
    kind : str
        ``"sim"``: needs ``bus=`` a :class:`bus.node.Bus`, optional ``namespace=``.
        ``"px4"``: needs ``url=`` a MAVSDK URL (``udpin://127.0.0.1:14540``, ``serial://...``),
        optional ``settings=`` (:class:`drivers.px4.Px4DriverSettings`) and ``arm_link=``.
        ``"pioneer"``: needs ``url=`` (``tcp://HOST[:PORT]`` or ``serial:///dev/ttyUSB0``),
        optional ``settings=`` (:class:`drivers.pioneer.PioneerSettings` or a mapping of its
        fields, e.g. ``origin_pose``) and ``arm_link=``.
    robot_id : str
        The robot.
    **options
        Driver-specific options (above).

    Returns
    -------
    Driver
        Not started: :class:`drivers.px4.Px4Driver` and :class:`drivers.pioneer.PioneerDriver`
        need ``start()`` before set-points.

    Raises
    ------
    ValueError
        Unknown kind, missing or unknown option, or a bad URL.
    """
    if kind not in DRIVER_KINDS:
        raise ValueError(f"driver: must be one of {list(DRIVER_KINDS)}, got {kind!r}")
    allowed = {"sim": {"bus", "namespace"}, "px4": {"url", "settings", "arm_link"},
               "pioneer": {"url", "settings", "arm_link"}}[kind]
    unknown = set(options) - allowed
    if unknown:
        raise ValueError(f"driver {kind!r} takes the options {sorted(allowed)}, "
                         f"got unknown {sorted(unknown)}")
    if kind == "sim":
        from drivers.sim import SimDriver

        bus = options.pop("bus", None)
        if bus is None:
            raise ValueError("driver 'sim' needs bus=<bus.node.Bus>")
        return SimDriver(robot_id, bus, **options)  # type: ignore[arg-type]
    url = options.pop("url", None)
    if url is None:
        example = "udpin://127.0.0.1:14540" if kind == "px4" else "tcp://127.0.0.1:8101"
        raise ValueError(f"driver {kind!r} needs url=<robot URL>, e.g. {example!r}")
    if kind == "px4":
        from drivers.px4 import Px4Driver

        return Px4Driver(robot_id, url, **options)  # type: ignore[arg-type]
    from drivers.pioneer import PioneerDriver

    return PioneerDriver(robot_id, url, **options)  # type: ignore[arg-type]
