"""The planner node reads its mission status through the typed report; `pdmp sim-node` loads
its stack file once."""

import argparse
from types import SimpleNamespace

import pytest

import bus.stackfile
import sim.node
from bus import schema
from planner.node import PlannerNode
from stack.commands import sim_node


def test_the_planner_log_line_reads_the_reason_through_the_mission_report(caplog):
    status = schema.MissionStatus(1.0, "failed", {"state": "failed", "reason": "bar hit a post"})
    assert PlannerNode._reason(status) == "bar hit a post"
    assert PlannerNode._reason(schema.MissionStatus(1.0, "running", {})) == ""
    # a malformed report never reaches the planner as a message: the bus refuses it ...
    with pytest.raises(schema.MessageError, match="MissionStatus.summary.reason"):
        schema.MissionStatus(1.0, "running", {"reason": 3})
    # ... and the log line would not raise on one that came some other way
    assert PlannerNode._reason(SimpleNamespace(stamp=1.0, summary={"reason": 3})) == ""
    assert "reason" in caplog.text


class _Built(Exception):
    """Raised in place of building the world: the test stops there."""


def test_sim_node_loads_the_stack_file_once(monkeypatch):
    calls = []
    load = bus.stackfile.load_stack

    def counting(name):
        calls.append(name)
        return load(name)

    def no_world(setup, settings):
        assert setup.builder == "tracks"  # made from the stack's mission
        raise _Built

    monkeypatch.setattr(bus.stackfile, "load_stack", counting)
    monkeypatch.setattr(sim.node, "build_world", no_world)
    args = argparse.Namespace(stack="tracks", setup=None, speed="max", connect=None, endpoint=[])
    with pytest.raises(_Built):
        sim_node.run(args)
    assert calls == ["tracks"]
