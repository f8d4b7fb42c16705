"""Drivers: the small interface between an agent and its robot (``drivers.base``).

``drivers.sim`` sends set-points to the simulator process, ``drivers.px4`` flies a PX4 vehicle
in offboard mode through MAVSDK, ``drivers.pioneer`` drives a Pioneer 3-DX over ARIA/P2OS.
"""
