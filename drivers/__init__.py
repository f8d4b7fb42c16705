"""Drivers: the small interface between an agent and its robot (``drivers.base``).

``drivers.sim`` sends set-points to the simulator process; MAVSDK (PX4) and ARIA (Pioneer)
drivers are to come behind the same interface.
"""
