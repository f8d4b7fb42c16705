"""``pdmp planner-node``: the planner process (:mod:`planner.main`)."""

from planner.main import HELP, add_arguments, run

NAME = "planner-node"
__all__ = ["NAME", "HELP", "add_arguments", "run"]
