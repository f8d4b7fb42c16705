"""``pdmp replay FILE [--stack NAME|FILE] [--json]``: re-decide a recorded mission.

Starts a fresh planner process (the same entry point as in ``pdmp up``) on a Zenoh port of its
own and feeds it, byte for byte and in recorded order, what the simulator published during the
recorded run (``sim/world/clock``, ``sim/world/obstacles``, ``robot/*/state``), in place of the
simulator and the agents. It then compares the planner's ``Phase``, ``Trajectory`` and
``MissionStatus`` messages with the recorded ones: same count, same stamps, phases and plan ids,
same trajectory samples. Discrete things (counts, order, phases, plan and robot ids, variable
names, shapes, status states) must be equal; floats (stamps, time steps, samples) within
``|a - b| <= atol + rtol max(|a|, |b|)`` (``--atol``/``--tolerance`` default 1e-12, ``--rtol``
default 1e-9), since another CPU or BLAS kernel rounds differently in the last bits. The report
gives the largest difference. The planner decides only from these sim-time-stamped inputs, so a
difference beyond the tolerance means its behaviour changed.

``--trim OUT`` instead writes a copy of the recording holding only what a replay needs (the
simulator's messages and the planner's outputs).
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from bus.reports import MissionReport
from bus.validation import non_negative_number
from planner.node import WAITING_FOR_CLOCK

NAME = "replay"
HELP = "feed a recording to a fresh planner and compare its decisions with the recorded ones"

logger = logging.getLogger(__name__)

INPUT_PATTERNS = ("{ns}/sim/world/clock", "{ns}/sim/world/obstacles", "{ns}/robot/*/state")
OUTPUT_PATTERNS = ("{ns}/robot/*/trajectory", "{ns}/planner/{planner}/phase",
                   "{ns}/mission/{mission}/status")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", type=Path, metavar="FILE", help="MCAP file of `pdmp up`")
    parser.add_argument("--stack", default=None,
                        help="stack name or file (default: the one named in the recording)")
    parser.add_argument("--tolerance", "--atol", dest="atol", type=float, default=1e-12,
                        help="absolute tolerance of every compared float (default 1e-12)")
    parser.add_argument("--rtol", type=float, default=1e-9,
                        help="relative tolerance of every compared float (default 1e-9): "
                             "floats match when |a - b| <= atol + rtol * max(|a|, |b|)")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="wall-time limit in seconds (default 300)")
    parser.add_argument("--trim", type=Path, default=None, metavar="OUT",
                        help="write a copy with only the messages a replay needs, and stop")


def _matches(patterns: list[Any], key: str) -> bool:
    import zenoh

    key_expr = zenoh.KeyExpr(key)
    return any(pattern.intersects(key_expr) for pattern in patterns)


def _patterns(templates: tuple[str, ...], namespace: str, planner: str, mission: str) -> list:
    import zenoh

    return [zenoh.KeyExpr(template.format(ns=namespace, planner=planner, mission=mission))
            for template in templates]


def recorded_stack(path: Path) -> str | None:
    """The stack named in the first planner mission status of a recording."""
    from bus import schema
    from bus.recording import read_recording

    for _, key, payload in read_recording(path):
        if not key.endswith("/status") or "/mission/" not in key or "/physics/" in key:
            continue
        try:
            message = schema.decode(payload)
        except schema.MessageError:
            continue
        if not isinstance(message, schema.MissionStatus):
            continue
        try:
            stack = MissionReport.from_dict(message.summary, "mission status summary").stack
        except schema.MessageError:
            continue
        if stack:
            return stack
    return None


def planner_outputs(messages: list[tuple[str, Any]]) -> dict[str, list]:
    """Group decoded planner outputs: trajectories per robot, phases, statuses."""
    from bus import schema

    grouped: dict[str, list] = {"phases": [], "statuses": []}
    for _key, message in messages:
        if isinstance(message, schema.Trajectory):
            grouped.setdefault(f"trajectory:{message.robot_id}", []).append(message)
        elif isinstance(message, schema.Phase):
            grouped["phases"].append(message)
        elif isinstance(message, schema.MissionStatus):
            grouped["statuses"].append(message)
    return grouped


_NEWER_FIELDS: Final = ("recoveries", "tracking_error_m")
"""Status fields older recordings leave out: compared only where the recording has them."""


def _status_view(message: Any, recorded: Any = None) -> tuple[tuple, list[float | None]]:
    """What a replay compares of a mission status (typed: :class:`bus.reports.MissionReport`;
    a malformed summary raises ``MessageError``, naming the field): the discrete fields, to be
    equal, and the floats, to agree within the tolerance (a None only with a None). With the
    ``recorded`` status beside it, the :data:`_NEWER_FIELDS` that one lacks are left out."""
    report = MissionReport.from_dict(message.summary, f"mission status at {message.stamp} s")
    kept = {name: name in (message if recorded is None else recorded).summary
            for name in _NEWER_FIELDS}
    tracking = (report.tracking_error_m or {}) if kept["tracking_error_m"] else {}
    discrete = (message.state, report.reason, report.plan_id, report.replans, report.phase,
                report.index, tuple(report.sequence), report.resumed,
                report.recoveries if kept["recoveries"] else None, report.plan_safe,
                report.obstacles_known, report.fallbacks, tuple(sorted(tracking)))
    floats = [report.mission_time_s, report.plan_duration_s, report.goal_error_m,
              *(value for _, value in sorted(tracking.items()))]
    return discrete, floats


@dataclass(frozen=True)
class Tolerance:
    """How close two recorded floats must be: ``|a - b| <= atol + rtol * max(|a|, |b|)``.

    Everything discrete (counts, order, phase names and indices, plan and robot ids, variable
    names, shapes, status states and reasons) is compared exactly; floats (stamps, time steps,
    trajectory samples) within this tolerance, because a replay on another CPU or BLAS kernel
    rounds differently in the last bits.
    """

    rtol: float = 1e-9
    atol: float = 1e-12

    def __post_init__(self) -> None:
        for name in ("rtol", "atol"):
            non_negative_number(getattr(self, name), f"--{name}")

    def excess(self, a: Any, b: Any) -> tuple[float, float]:
        """Largest ``|a - b|`` and its ratio to the allowance (> 1: out of tolerance)."""
        left, right = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if left.size == 0:
            return 0.0, 0.0
        with np.errstate(invalid="ignore"):
            diff = np.abs(left - right)
        diff = np.where(np.isnan(left) & np.isnan(right), 0.0, diff)  # NaN matches NaN
        diff = np.where(np.isnan(diff), np.inf, diff)  # NaN against a number never does
        allowed = self.atol + self.rtol * np.maximum(np.abs(left), np.abs(right))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(diff == 0.0, 0.0, diff / allowed)
        return float(np.max(diff)), float(np.max(np.nan_to_num(ratio, nan=np.inf)))


def compare(recorded: dict[str, list], replayed: dict[str, list],
            tolerance: Tolerance | float | None = None) -> dict[str, Any]:
    """Compare grouped planner outputs; returns a report with ``match`` and the first mismatch.

    Parameters
    ----------
    recorded, replayed : the outputs grouped by :func:`planner_outputs`.
    tolerance : a :class:`Tolerance`; a plain number is taken as ``atol`` (with the default
        ``rtol``), as the ``--tolerance`` flag always meant.

    Returns
    -------
    dict with ``match``, ``mismatch`` (the first difference, or None), ``counts`` per group,
    ``max_trajectory_diff`` (largest absolute difference of trajectory samples),
    ``max_float_diff`` (largest absolute difference of any compared float) and
    ``max_tolerance_ratio`` (largest difference over its allowance; <= 1 matches),
    ``tolerance`` (``rtol``, ``atol``).
    """
    if tolerance is None:
        tolerance = Tolerance()
    elif not isinstance(tolerance, Tolerance):
        tolerance = Tolerance(atol=float(tolerance))
    report: dict[str, Any] = {"match": True, "mismatch": None, "max_trajectory_diff": 0.0,
                              "max_float_diff": 0.0, "max_tolerance_ratio": 0.0, "counts": {},
                              "tolerance": {"rtol": tolerance.rtol, "atol": tolerance.atol}}

    def fail(text: str) -> None:
        if report["match"]:
            report["match"] = False
            report["mismatch"] = text

    def close(where: str, what: str, a: Any, b: Any) -> float:
        diff, ratio = tolerance.excess(a, b)
        report["max_float_diff"] = max(report["max_float_diff"], diff)
        report["max_tolerance_ratio"] = max(report["max_tolerance_ratio"], ratio)
        if not ratio <= 1.0:
            fail(f"{where}: {what} differ by {diff:.3g} (allowed {tolerance.atol:g} + "
                 f"{tolerance.rtol:g} x magnitude)")
        return diff

    for group in sorted(set(recorded) | set(replayed)):
        left, right = recorded.get(group, []), replayed.get(group, [])
        report["counts"][group] = {"recorded": len(left), "replayed": len(right)}
        if len(left) != len(right):
            fail(f"{group}: {len(left)} recorded, {len(right)} replayed")
        for index, (a, b) in enumerate(zip(left, right, strict=False)):
            where = f"{group}[{index}]"
            if group == "phases":
                if (a.phase, a.index, list(a.sequence)) != (b.phase, b.index, list(b.sequence)):
                    fail(f"{where}: recorded {a.phase!r}#{a.index} at {a.stamp}, replayed "
                         f"{b.phase!r}#{b.index} at {b.stamp}")
                close(where, "stamps", a.stamp, b.stamp)
            elif group == "statuses":
                discrete_a, floats_a = _status_view(a)
                discrete_b, floats_b = _status_view(b, recorded=a)
                if discrete_a != discrete_b:
                    fail(f"{where}: recorded {discrete_a} at {a.stamp}, replayed {discrete_b} "
                         f"at {b.stamp}")
                close(where, "stamps", a.stamp, b.stamp)
                nones_a = [value is None for value in floats_a]
                if nones_a != [value is None for value in floats_b]:
                    fail(f"{where}: recorded floats {floats_a}, replayed {floats_b}")
                else:
                    close(where, "mission time, plan duration, goal and tracking errors",
                          [v for v in floats_a if v is not None],
                          [v for v in floats_b if v is not None])
            else:
                head_a = (a.plan_id, a.phase, list(a.state_names), a.positions.shape,
                          a.velocities.shape)
                head_b = (b.plan_id, b.phase, list(b.state_names), b.positions.shape,
                          b.velocities.shape)
                if head_a != head_b:
                    fail(f"{where}: recorded {head_a}, replayed {head_b}")
                    continue
                close(where, "stamp, t0_s and dt_s", [a.stamp, a.t0_s, a.dt_s],
                      [b.stamp, b.t0_s, b.dt_s])
                diff = max(close(where, "positions", a.positions, b.positions),
                           close(where, "velocities", a.velocities, b.velocities))
                report["max_trajectory_diff"] = max(report["max_trajectory_diff"], diff)
    return report


def trim(source: Path, output: Path, namespace: str, planner: str, mission: str) -> int:
    """Copy the replay inputs and planner outputs of a recording; returns the message count."""
    from bus.recording import RecordingWriter, read_recording

    patterns = _patterns(INPUT_PATTERNS + OUTPUT_PATTERNS, namespace, planner, mission)
    count = 0
    with RecordingWriter(output) as writer:
        for log_time, key, payload in read_recording(source):
            if _matches(patterns, key):
                writer.write(key, payload, log_time)
                count += 1
    return count


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bus import keys, schema
    from bus.recording import Player, read_recording
    from stack.launch import Launcher, LaunchOptions, load_stack

    if not args.recording.is_file():
        raise ValueError(f"replay: no such recording {args.recording}")
    tolerance = Tolerance(rtol=args.rtol, atol=args.atol)
    stack_name = args.stack or recorded_stack(args.recording)
    if stack_name is None:
        raise ValueError(f"replay: {args.recording} names no stack (no planner mission status); "
                         "give --stack")
    stack = load_stack(stack_name)
    namespace = stack.namespace
    planner_id, mission_id = stack.planner_id, stack.mission_id
    if args.trim is not None:
        count = trim(args.recording, args.trim, namespace, planner_id, mission_id)
        return {"recording": str(args.recording), "trimmed": str(args.trim), "messages": count}

    output_patterns = _patterns(OUTPUT_PATTERNS, namespace, planner_id, mission_id)
    recorded_messages = []
    last_clock = -math.inf
    for _, key, payload in read_recording(args.recording):
        if key == keys.clock(namespace):
            try:
                last_clock = max(last_clock, schema.decode(payload).stamp_s)
            except schema.MessageError:
                pass
        if _matches(output_patterns, key):
            try:
                recorded_messages.append((key, schema.decode(payload)))
            except schema.MessageError:
                continue
    recorded = planner_outputs(recorded_messages)

    planner = stack.by_role("planner")[0]
    # Router-less peers: nothing else joins a replay, and the player feeds the planner as
    # fast as it can without the router's extra hop.
    launcher = Launcher(stack, LaunchOptions(timeout_s=args.timeout, secure=False))
    replayed_messages: list[tuple[str, Any]] = []
    lock = threading.Lock()
    caught_up = threading.Event()
    started = threading.Event()
    started_wall = time.monotonic()
    try:
        launcher.start(only=[planner.id])
        bus = launcher.bus

        def on_output(message: Any, key: str) -> None:
            with lock:
                replayed_messages.append((key, message))

        for template in OUTPUT_PATTERNS:
            expression = template.format(ns=namespace, planner=planner_id, mission=mission_id)
            bus.subscribe(expression, lambda message, key=expression: on_output(message, key))

        def on_heartbeat(message: schema.Heartbeat) -> None:
            # play only once the planner passes clock ticks on (it drops them before)
            if message.status != "starting" or message.detail == WAITING_FOR_CLOCK:
                started.set()
            if message.status != "starting" or message.stamp > 0.0:
                if message.stamp >= last_clock - 1e-9:
                    caught_up.set()

        bus.subscribe(keys.planner_heartbeat(planner_id, namespace), on_heartbeat,
                      schema.Heartbeat)
        deadline = started_wall + args.timeout
        while not started.wait(0.2):
            if launcher.processes[planner.id].poll() is not None:
                raise RuntimeError(f"replay: the planner exited early; see {launcher.log_dir}")
            if time.monotonic() > deadline:
                raise RuntimeError("replay: the planner did not come up")
        # every input the planner subscribes to (three subscriptions, declared one after the
        # other): a message played before the router knows a subscription is lost
        for key in (keys.clock(namespace), keys.obstacles(namespace),
                    *(keys.robot_state(robot, namespace) for robot in stack.agent_robots)):
            if not bus.wait_for_subscribers(key, 30.0):
                raise RuntimeError(f"replay: the planner did not subscribe to {key}")
        inputs = [template.format(ns=namespace) for template in INPUT_PATTERNS]
        played = Player(args.recording, bus, patterns=inputs, speed=None).play()
        if not caught_up.wait(max(1.0, deadline - time.monotonic())):
            raise RuntimeError("replay: the planner did not process the last clock tick")
        time.sleep(0.2)  # outputs published with that last heartbeat are already in
    finally:
        launcher.stop()
    with lock:
        replayed = planner_outputs(list(replayed_messages))
    comparison = compare(recorded, replayed, tolerance)
    return {
        "recording": str(args.recording),
        "stack": stack.name,
        "played": played,
        "last_clock_s": last_clock,
        "phases_recorded": [p.phase for p in recorded["phases"]],
        "phases_replayed": [p.phase for p in replayed["phases"]],
        **comparison,
        "wall_time_s": time.monotonic() - started_wall,
        "log_dir": str(launcher.log_dir),
        "_exit_code": 0 if comparison["match"] else 1,
    }
