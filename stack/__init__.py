"""The stack: the ``pdmp`` command line, the launcher of every process and the run summary.

It imports every other package and nothing imports it:

- :mod:`stack.cli` and :mod:`stack.commands`: ``pdmp <command>`` (offline learning, safety,
  validation; ``up``, ``replay``; thin wrappers of the node processes);
- :mod:`stack.launch`: :class:`~stack.launch.Launcher`, which starts the processes of a stack file
  as ``python -m sim|planner|agents`` and supervises them;
- :mod:`stack.launch_drivers`: robots driven through PX4 or Pioneer endpoints;
- :mod:`stack.run_summary`: the report and figure of a run.
"""
