"""The typed reports inside messages (bus/reports.py): the planner's mission summary, the sim's
physics report and an agent's heartbeat detail round-trip, the writers' real output parses
(old recordings included), a wrong type in any field is refused naming it, and nothing but
MessageError ever comes out of ``from_dict``."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus import schema
from bus.recording import read_recording
from bus.reports import (
    AgentDetail,
    ClothReport,
    DriverDetail,
    DriverEvent,
    MissionReport,
    PayloadReport,
    PhysicsReport,
)
from bus.schema import MessageError
from tests.test_stack_support import DATA, SyntheticMission

MISSION = {
    "stack": "tracks", "mission": "tracks", "state": "succeeded", "reason": "at the goal",
    "plan_id": 2, "replans": 2, "resumed": False, "recoveries": 1, "phase": "S", "index": 2,
    "sequence": ["U", "P", "S"], "mission_time_s": 25.58, "plan_duration_s": 25.52,
    "plan_safe": True, "obstacles_known": 0, "goal_error_m": 0.019,
    "plan_info": {"lane_clearance_m": 0.157, "segments": [{"class": "over"}]},
    "evaluation": {"lane_clearance_m": 0.156, "max_deviation_m": 0.093, "success": True},
}
PHYSICS = {
    "state": "succeeded", "collision_free": False, "contacts": 3,
    "contact_pairs": {"bar|pole": 4.25}, "min_clearance_m": 0.12,
    "min_clearance_pair": ["bar", "pole"], "max_cloth_stretch": None,
    "cloth": {"towel": {"held_by": ["r1", "r2"], "held_length_m": 0.8,
                        "max_held_stretch_m": None, "on_hanger": True}},
    "payloads": {"bar": {"position_m": [1.0, 2.0, 1.5], "held_by": ["h1", "h2"],
                         "max_grasp_gap_m": 0.004}},
    "sim_time_s": 14.3, "steps": 1430, "wall_time_s": 15.0, "real_time_factor": 0.95,
    "lockstep": False, "speed": 1.0, "paused_wall_s": 0.2, "absences": {"h1": 1},
    "watchdog_holds": {}, "command_errors": 0,
    "endpoints": {"h1": {"protocol": "px4", "port": 14540, "armed": False}},
    "dropped": 0, "mission_state": "succeeded",
}
AGENT = {
    "reason": "tracking", "plan_id": 3, "plan_stamp": 2.5, "phase": "b",
    "tracking_error_m": 0.01, "max_tracking_error_m": 0.05, "hold_since_s": None,
    "rejected": 0, "future_stamps": 0, "stamp_jumps": 0, "dropped": 0,
    "driver": {"name": "px4", "url": "udp://:14540", "link_ok": True, "events": {"hold": 1},
               "last_event": {"kind": "hold", "reason": "planner late", "stamp": 3.0},
               "failsafe_landing": False, "finished": None, "mode": "OFFBOARD",
               "armed": True},
    "driver_event": {"kind": "hold", "reason": "planner late", "stamp": 3.0},
}
TYPES = ((MissionReport, MISSION), (PhysicsReport, PHYSICS), (AgentDetail, AGENT))


# ------------------------------------------------------------------ round trips


@pytest.mark.parametrize(("cls", "data"), TYPES, ids=lambda item: getattr(item, "__name__", ""))
def test_each_report_round_trips_and_keeps_unknown_keys(cls, data):
    report = cls.from_dict({**data, "scenario_number": 1.5})
    assert report.extra == {"scenario_number": 1.5}
    assert report.to_dict() == {**data, "scenario_number": 1.5}
    assert list(report.to_dict())[:len(data)] == list(data)  # the writer's key order
    assert cls.from_dict(report.to_dict()) == report


def test_fields_are_typed_values_and_missing_keys_take_defaults():
    mission = MissionReport.from_dict(MISSION)
    assert mission.sequence == ["U", "P", "S"] and mission.goal_error_m == 0.019
    assert mission.evaluation_passed
    assert not MissionReport.from_dict({"evaluation": {"success": False}}).evaluation_passed
    assert MissionReport().evaluation_passed and MissionReport().recoveries is None
    assert "evaluation" not in MissionReport().to_dict()  # as the executive wrote it
    assert "plan_info" not in MissionReport().to_dict()
    physics = PhysicsReport.from_dict(PHYSICS)
    assert physics.payloads["bar"] == PayloadReport([1.0, 2.0, 1.5], ["h1", "h2"], 0.004)
    assert physics.cloth["towel"].on_hanger is True
    assert isinstance(physics.cloth["towel"], ClothReport)
    agent = AgentDetail.from_dict(AGENT)
    assert isinstance(agent.driver, DriverDetail) and agent.driver.events == {"hold": 1}
    assert agent.driver_event == DriverEvent("hold", "planner late", 3.0)
    assert AgentDetail.from_json(agent.to_json()) == agent
    assert AgentDetail.from_json("") == AgentDetail()
    pioneer = DriverDetail(name="pioneer", link_ok=True)
    assert "mode" not in pioneer.to_dict() and "armed" not in pioneer.to_dict()
    assert MissionReport.from_dict({"mission_time_s": 3}).mission_time_s == 3.0  # int is a float


# ------------------------------------------------------------------ the writers' output


class _Evaluated(SyntheticMission):
    def evaluate_path(self, robot_paths: Any) -> dict[str, Any]:
        path = np.asarray(robot_paths["g1"])
        return {"max_x_m": float(path[:, 0].max()), "success": True, "unused": None}


def test_the_executives_mission_statuses_parse():
    from planner.missions.executive import ExecutiveSettings, MissionExecutive
    from tests.test_stack_missions import run_mission

    executive = MissionExecutive(_Evaluated(), ExecutiveSettings(stack="demo",
                                                                 settle_timeout_s=2.0))
    outputs = run_mission(executive, [round(0.01 * k, 2) for k in range(460)], obstacles_at=2.5)
    statuses = [message for _, message in outputs if isinstance(message, schema.MissionStatus)]
    assert statuses[0].state == "running" and statuses[-1].state == "succeeded"
    for status in statuses:
        wire = schema.decode(schema.encode(status))  # as the launcher receives it
        report = MissionReport.from_dict(wire.summary)
        assert report.to_dict() == wire.summary and not report.extra
    final = MissionReport.from_dict(statuses[-1].summary)
    assert final.stack == "demo" and final.sequence == ["a", "b", "detour"]
    assert final.replans == 2 and final.evaluation["success"] is True
    assert final.plan_info == {"obstacles": 1} and final.goal_error_m == pytest.approx(0.0,
                                                                                       abs=1e-9)
    assert executive.summary() == executive.report().to_dict()


@pytest.mark.parametrize("name", ["replay-aerial-transport.mcap", "replay-tracks.mcap"])
def test_mission_statuses_of_old_recordings_parse(name):
    summaries = [message.summary for _, _, payload in read_recording(DATA / name)
                 if isinstance(message := schema.decode(payload), schema.MissionStatus)]
    assert summaries
    for summary in summaries:
        assert MissionReport.from_dict(summary).to_dict() == summary
    final = MissionReport.from_dict(summaries[-1])
    assert final.state == "succeeded" and final.sequence and final.evaluation_passed


def test_the_sims_physics_report_parses():
    from bus.setup import SimSetup
    from sim.node import SimNode, SimSettings, build_world
    from tests.test_driver_wiring import FakeBus

    settings = SimSettings()
    world = build_world(SimSetup("aerial_transport", (-3.0, 0.0, 1.0, 0.0),
                                 ((0.0, 0.0), (0.0, 0.0))), settings)
    try:
        node = SimNode(FakeBus(), world, settings, [], speed=None)
        for _ in range(5):
            world.step_control()
        node._check_physics(world.sim_time_s, True)
        for state, wall_s in (("running", 0.0), ("succeeded", 0.5)):
            sent = node.report(state, wall_s)
            wire = schema.decode(schema.encode(schema.PhysicsStatus(1.0, sent)))
            report = wire.report  # typed by the message itself
            assert isinstance(report, PhysicsReport) and wire.state == state
            assert report.to_dict() == sent and not report.extra
            assert report.state == state and report.lockstep is True and report.payloads
        assert report.real_time_factor == pytest.approx(world.sim_time_s / 0.5)
        assert all(len(payload.position_m) == 3 for payload in report.payloads.values())
    finally:
        world.close()


def test_an_agents_heartbeat_details_parse():
    from agents.agent import Agent, AgentSettings

    heartbeat = Agent(AgentSettings(robot_id="r1")).heartbeat(0.0, dropped=2)
    detail = AgentDetail.from_json(heartbeat.detail)
    assert detail.dropped == 2 and detail.max_tracking_error_m == 0.0 and not detail.extra
    assert detail.to_json() == heartbeat.detail  # the same compact JSON
    stale = AgentDetail(reason="no state for 2.0 s of wall time")  # agents/node.py
    assert AgentDetail.from_json(stale.to_json()).reason.startswith("no state")
    # agents/driven.py: the agent's detail with its driver's and the event announced
    event = DriverEvent(kind="link_lost", reason="no heartbeat", stamp=1.25)
    driven = AgentDetail(**{**{f.name: getattr(detail, f.name) for f in fields(detail)},
                            "driver": DriverDetail(name="px4", url="udp://:14540",
                                                   events={"link_lost": 1}, last_event=event,
                                                   mode="HOLD", armed=True),
                            "driver_event": event})
    parsed = AgentDetail.from_json(driven.to_json())
    assert parsed == driven and parsed.driver.last_event.kind == "link_lost"


# ------------------------------------------------------------------ refusals


def _wrong_values(value: Any) -> list[Any]:
    """Values of another type than ``value`` (for a field whose good value it is)."""
    if isinstance(value, bool):
        return ["yes", 1]
    if isinstance(value, int | float):
        return ["1", True, [1.0]]
    if isinstance(value, str):
        return [1, ["a"]]
    if isinstance(value, list):
        return ["a", 1, {"a": 1}]
    if isinstance(value, dict):
        return ["a", [1], 1.0]
    return []


CASES = [(cls.__name__, cls, data, name, wrong) for cls, data in TYPES for name, value in
         data.items() for wrong in _wrong_values(value)]


@pytest.mark.parametrize(("cls", "data", "name", "wrong"), [case[1:] for case in CASES],
                         ids=[f"{case[0]}.{case[3]}={case[4]!r}" for case in CASES])
def test_a_wrong_type_in_any_field_is_refused_naming_it(cls, data, name, wrong):
    with pytest.raises(MessageError, match=rf"\.{name}\b"):
        cls.from_dict({**data, name: wrong}, "report")


@pytest.mark.parametrize(("cls", "data", "name", "value", "where"), [
    (MissionReport, MISSION, "goal_error_m", math.nan, r"goal_error_m: must be finite"),
    (MissionReport, MISSION, "mission_time_s", math.inf, r"mission_time_s: must be finite"),
    (MissionReport, MISSION, "evaluation", {"success": 1.0}, r"evaluation\['success'\]"),
    (MissionReport, MISSION, "evaluation", {"x": "far"}, r"evaluation\['x'\]"),
    (MissionReport, MISSION, "sequence", ["a", 2], r"sequence\[1\]"),
    (PhysicsReport, PHYSICS, "contact_pairs", {"a|b": math.inf}, r"contact_pairs\['a\|b'\]"),
    (PhysicsReport, PHYSICS, "min_clearance_pair", ["a"], r"min_clearance_pair: must hold 2"),
    (PhysicsReport, PHYSICS, "payloads", {"bar": {"position_m": [1.0, 2.0]}},
     r"payloads\['bar'\]\.position_m"),
    (PhysicsReport, PHYSICS, "cloth", {"towel": {"on_hanger": "no"}},
     r"cloth\['towel'\]\.on_hanger"),
    (PhysicsReport, PHYSICS, "absences", {"h1": 1.5}, r"absences\['h1'\]"),
    (AgentDetail, AGENT, "driver", {"events": {"hold": "1"}}, r"driver\.events\['hold'\]"),
    (AgentDetail, AGENT, "driver_event", {"stamp": math.nan}, r"driver_event\.stamp"),
])
def test_nested_and_non_finite_values_are_refused_naming_the_field(cls, data, name, value,
                                                                    where):
    with pytest.raises(MessageError, match=where):
        cls.from_dict({**data, name: value})


def test_what_is_no_report_is_refused():
    for cls in (MissionReport, PhysicsReport, AgentDetail):
        with pytest.raises(MessageError, match="must be a dict"):
            cls.from_dict(["not", "a", "dict"], "x")
        with pytest.raises(MessageError, match="must have str keys"):
            cls.from_dict({1: 2}, "x")
    with pytest.raises(MessageError, match="not JSON"):
        AgentDetail.from_json("holding: no plan")
    with pytest.raises(MessageError, match="must be a dict"):
        AgentDetail.from_json(json.dumps([1, 2]))
    with pytest.raises(MessageError, match=r"extra_key"):
        MissionReport.from_dict({"extra_key": object()})


# ------------------------------------------------------------------ fuzz

_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12)
_FIELD_NAMES = sorted({name for _, data in TYPES for name in data}
                      | {"position_m", "held_by", "on_hanger", "events", "kind", "stamp"})
_DATA = (st.dictionaries(st.sampled_from(_FIELD_NAMES) | st.text(max_size=6), _JSON,
                         max_size=8)
         | _JSON)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=_DATA, base=st.sampled_from(TYPES))
def test_from_dict_raises_nothing_but_message_error(data, base):
    cls, good = base
    for candidate in (data, {**good, **data} if isinstance(data, dict) else data):
        try:
            report = cls.from_dict(candidate, "fuzz")
        except MessageError:
            continue
        assert cls.from_dict(report.to_dict()) == report  # what parses round-trips


_DETAIL_VALUES = {
    "reason": st.text(max_size=20),
    "plan_id": st.none() | st.integers(-(2**40), 2**40),
    "plan_stamp": st.none() | st.floats(allow_nan=False, allow_infinity=False),
    "phase": st.none() | st.text(max_size=5),
    "tracking_error_m": st.none() | st.floats(0.0, 10.0),
    "hold_since_s": st.none() | st.floats(0.0, 1e6),
    "rejected": st.none() | st.integers(0, 10**6),
    "stamp_jumps": st.integers(0, 10**6),
}


@settings(max_examples=100, deadline=None)
@given(values=st.fixed_dictionaries({}, optional=_DETAIL_VALUES))
def test_agent_detail_json_of_writes_the_text_to_json_writes(values):
    assert AgentDetail.json_of(**values) == AgentDetail(**values).to_json()


def test_agent_detail_json_of_takes_the_long_way_for_other_values():
    for values in ({"rejected": True}, {"tracking_error_m": np.float64(0.25)},
                   {"driver": DriverDetail()}):
        assert AgentDetail.json_of(**values) == AgentDetail(**values).to_json()
    with pytest.raises(TypeError, match=r"unknown fields \['nonsense'\]"):
        AgentDetail.json_of(nonsense=1)
