"""A stamp from the future, or one that jumps, is refused (agents/agent.py, agents/driven.py).

The agent's time is the newest state's stamp (a driven agent's: the stack clock's). A state
stamped before the newest accepted one, or more than ``max_stamp_jump_s`` after it, must not
move that time (else a later far-future trajectory would be believed): it is answered with a
hold at the last accepted pose and counted in ``stamp_jumps``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.agent import Agent, AgentSettings
from agents.driven import DrivenAgentNode
from bus import schema
from bus.reports import AgentDetail
from tests.test_driver_wiring import FakeBus, FakePx4
from tests.test_stack_agent import ground_trajectory, heartbeat, state


def tracking_agent(**settings) -> Agent:
    """An agent tracking a 0.5 m/s line planned at 0, fed states 0.00 .. 0.50 s."""
    agent = Agent(AgentSettings("r1", **settings))
    agent.on_planner_heartbeat(heartbeat(0.0))
    assert agent.on_trajectory(ground_trajectory(0.0, 0))
    for k in range(51):
        t = round(0.01 * k, 2)
        agent.on_planner_heartbeat(heartbeat(t))
        step = agent.on_state(state(t, position=(0.5 * t, 0.0, 0.0)))
        assert step.command.kind == "velocity", agent.reason
    assert agent.stamp_jumps == 0
    return agent


def detail(step) -> dict:
    return json.loads(step.heartbeat.detail)


def test_a_state_that_jumps_forward_is_refused_and_answered_with_a_hold():
    agent = tracking_agent()
    step = agent.on_state(state(1000.0, position=(9.0, 9.0, 0.0)))
    assert agent.stamp_jumps == 1
    assert agent.now_s == 0.5  # the agent's time did not follow
    assert agent.status == "holding" and "more than 1 s after" in agent.reason
    assert step.command.kind == "hold" and step.command.stamp == 1000.0  # answers that state
    np.testing.assert_allclose(step.command.values[:3], [0.25, 0.0, 0.0])  # last accepted pose
    assert step.arm is None
    assert step.heartbeat is not None and step.heartbeat.status == "holding"
    assert step.heartbeat.stamp == 0.5  # the agent's own time, not the forged one
    assert detail(step)["stamp_jumps"] == 1
    assert AgentDetail.from_json(step.heartbeat.detail).stamp_jumps == 1
    # just over the bound is a jump too
    jumpy = tracking_agent(max_stamp_jump_s=0.2)
    assert jumpy.on_state(state(0.71)).command.kind == "hold" and jumpy.stamp_jumps == 1


def test_a_state_that_goes_back_is_refused():
    agent = tracking_agent()
    step = agent.on_state(state(0.2, position=(5.0, 0.0, 0.0)))
    assert agent.stamp_jumps == 1 and agent.now_s == 0.5
    assert step.command.kind == "hold" and "before the last accepted" in agent.reason
    np.testing.assert_allclose(step.command.values[:3], [0.25, 0.0, 0.0])
    # the time source is still the last accepted state: the next real state is accepted
    agent.on_planner_heartbeat(heartbeat(0.51))
    agent.on_state(state(0.51, position=(0.255, 0.0, 0.0)))
    assert agent.stamp_jumps == 1 and agent.now_s == 0.51
    assert "planned after the hold" in agent.reason  # resumes as after any hold ...
    agent.on_trajectory(ground_trajectory(0.51, 1, t0=0.51))
    agent.on_planner_heartbeat(heartbeat(0.52))
    assert agent.on_state(state(0.52)).command.kind == "velocity"  # ... on a new plan
    assert agent.stamp_jumps == 1


def test_normal_sequences_are_accepted():
    # lockstep at 100 Hz with repeats (the start gate re-publishes t = 0), then mocap at 1 Hz
    agent = Agent(AgentSettings("r1"))
    agent.on_planner_heartbeat(heartbeat(0.0))
    agent.on_trajectory(ground_trajectory(0.0, 0))
    stamps = [0.0, 0.0, 0.0] + [k / 100 for k in range(1, 301)] + [3.0, 4.0, 5.0, 6.0]
    statuses = set()
    for t in stamps:
        agent.on_planner_heartbeat(heartbeat(t))
        agent.on_state(state(t, position=(0.5 * min(t, 10.0), 0.0, 0.0)))
        statuses.add(agent.status)
    assert agent.stamp_jumps == 0 and statuses == {"ok"}
    assert agent.now_s == 6.0
    # a restarted agent's first state may be anywhere (any first stamp is accepted)
    late = Agent(AgentSettings("r1"))
    late.on_state(state(4.5))
    late.on_state(state(4.51))
    assert late.stamp_jumps == 0 and late.now_s == 4.51
    # the default never trips on float noise of summed periods
    noisy = Agent(AgentSettings("r1"))
    t = 0.0
    for _ in range(1000):
        t += 0.01
        noisy.on_state(state(t))
    assert noisy.stamp_jumps == 0


def test_a_far_future_trajectory_is_still_refused_after_an_attempted_clock_jump():
    agent = tracking_agent(max_future_s=1.0)
    for forged in (1000.0, 1000.01, 1000.02):  # a forged clock that keeps going
        assert agent.on_state(state(forged)).command.kind == "hold"
    assert agent.stamp_jumps == 3 and agent.now_s == 0.5
    far = ground_trajectory(1000.5, 999, t0=1000.5, speed=-3.0)
    assert not agent.on_trajectory(far)
    assert agent.future_stamps == 1
    agent.on_planner_heartbeat(heartbeat(1000.5))  # nor its heartbeat
    assert agent.planner_stamp == 0.5 and agent.future_stamps == 2
    # the real states go on; the forged plan is never tracked, later real plans are
    for k in range(51, 60):
        t = round(0.01 * k, 2)
        agent.on_planner_heartbeat(heartbeat(t))
        agent.on_trajectory(ground_trajectory(t, k, t0=t))
        agent.on_state(state(t, position=(0.5 * t, 0.0, 0.0)))
    assert agent.buffer.trajectory.plan_id == 59 and agent.status == "ok"
    assert agent.stamp_jumps == 3


def test_the_driven_agent_refuses_a_clock_tick_that_jumps():
    bus = FakeBus()
    agent = Agent(AgentSettings("h1", max_future_s=1.0))
    node = DrivenAgentNode(bus, agent, lambda: FakePx4("h1", None, fail=False))
    for step, t in enumerate((0.0, 0.0, 0.01, 0.02)):
        node._on_clock(schema.Clock(t, step))
    assert agent.stamp_jumps == 0 and node._clock_stamp == 0.02
    node._on_clock(schema.Clock(1000.0, 5))  # ahead
    node._on_clock(schema.Clock(0.01, 6))  # back
    assert agent.stamp_jumps == 2 and node._clock_stamp == 0.02
    node._on_clock(schema.Clock(0.03, 7))
    assert agent.stamp_jumps == 2 and node._clock_stamp == 0.03
    now = node.now()
    assert now == pytest.approx(0.03)
    agent.on_state(state(now, robot="h1"), check_stamp=False)
    far = ground_trajectory(1000.5, 9, t0=1000.5, robot="h1")
    assert not agent.on_trajectory(far) and agent.future_stamps == 1
    detail = AgentDetail.from_json(agent.heartbeat(now).detail)
    assert detail.stamp_jumps == 2


@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, True, "1"])
def test_max_stamp_jump_s_is_validated(value):
    with pytest.raises(ValueError, match="AgentSettings.max_stamp_jump_s"):
        AgentSettings("r1", max_stamp_jump_s=value)
