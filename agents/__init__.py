"""Robot agents: one process per robot tracks the planner's trajectory and holds when stale.

- ``agents.controllers``: the trajectory buffer, the ground PI controller, aerial set-points;
- ``agents.agent``: the agent's decisions as a pure state machine on sim time;
- ``agents.node``: the agent process on the bus (``pdmp agent``).
"""
