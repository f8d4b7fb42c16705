"""``pdmp up SCENARIO [--headless] [--speed X|max] [--record FILE] [--rerun ...] [--json]``.

Starts every process of ``configs/stack/SCENARIO.toml`` (simulator, planner, one agent per
robot) as plain OS processes on a Zenoh rendezvous port of their own, waits for the mission to
end, stops them all (no orphan on Ctrl-C or when one of them crashes) and prints a summary:
``success``, the phases, the minimum clearance, sim and wall time.

What the user keeps (by default in ``--out``, ``out/``):

- ``<stack>-<timestamp>.rrd``: the Rerun recording of every process (open it with
  ``rerun FILE``); ``--rerun save FILE.rrd`` (or just ``--rerun FILE.rrd``) names it,
  ``--rerun spawn`` starts a viewer instead, ``--rerun connect URL`` streams to a running one,
  ``--rerun none`` logs nothing;
- ``<stack>-<timestamp>.png`` (beside the ``.rrd``): the run summary of
  :mod:`stack.run_summary`; ``--summary FILE.png`` names it, ``--summary none`` skips it.

JSON keys added to the launcher's report: ``rerun`` (the ``.rrd`` or the viewer url, or null),
``rerun_open`` (the command that opens it), ``summary_png`` (the PNG, or null).

Robot drivers (:mod:`stack.launch_drivers`): ``--drivers px4`` flies every aerial robot
through the PX4 driver (MAVLink) against a PX4 endpoint of the sim, ``--drivers pioneer``
drives every ground robot through the Pioneer driver (ARIA) against a Pioneer endpoint
(``px4,pioneer`` both; ``ROBOT=DRIVER`` items per robot). Such runs need ``--speed`` as a
real-time factor (the default 1), not ``max``. ``--external-agent ROBOT`` leaves that robot's
agent to the user and prints the command that runs it; ``--fixed-ports`` uses PX4 14540 + k and
Pioneer 8101 + k instead of free ports. The report says ``drivers`` (robot -> driver),
``endpoints`` (robot -> URL its driver connects to), ``endpoint_status`` (robot -> what its
endpoint reported at the mission's end: mode, set-points received, offboard losses...),
``external_agents`` (robot -> command), ``driver_events`` (robot -> counts of driver events)
and ``driver_finished`` (robot -> how its driver finished: "landed and disarmed", "stopped").
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

NAME = "up"
HELP = "run a mission with every process of the stack (sim, planner, agents) and summarize"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO",
                        help="stack name (configs/stack/SCENARIO.toml) or path of a stack file")
    parser.add_argument("--headless", action="store_true",
                        help="no GUI at all (the simulator is always headless; refuses "
                             "--rerun spawn)")
    parser.add_argument("--speed", default="1.0",
                        help="real-time factor of the simulator, or 'max' for lockstep as fast "
                             "as possible (default 1.0)")
    parser.add_argument("--record", type=Path, default=None,
                        help="record every message to this MCAP file (JSON, Foxglove-readable)")
    parser.add_argument("--rerun", nargs="+", default=None, metavar="MODE",
                        help="'save FILE.rrd' (or 'FILE.rrd'), 'spawn', 'connect URL' or 'none' "
                             "(default: save OUT/<stack>-<timestamp>.rrd)")
    parser.add_argument("--summary", default=None, metavar="FILE.png",
                        help="PNG summary of the run, or 'none' (default: beside the .rrd, or "
                             "OUT/<stack>-<timestamp>.png)")
    parser.add_argument("--out", type=Path, default=Path("out"), metavar="OUT",
                        help="folder of the default .rrd and .png (default: out)")
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="wall-time limit of the run in seconds (default 600)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="folder for the processes' logs (default: a temporary folder)")
    parser.add_argument("--zenoh-config", type=Path, default=None,
                        help="Zenoh config file for every process, e.g. client mode against a "
                             "zenohd router (default: this run's own loopback router, with "
                             "per-run credentials and access control from the stack file)")
    parser.add_argument("--insecure", action="store_true",
                        help="no router, credentials or access control: router-less loopback "
                             "peers that any local process can join (as before)")
    parser.add_argument("--drivers", default=None, metavar="DRIVERS",
                        help="robot drivers: 'px4' (every aerial robot over MAVLink against a "
                             "PX4 endpoint of the sim), 'pioneer' (every ground robot over "
                             "ARIA), 'px4,pioneer', or ROBOT=DRIVER items (default: the stack "
                             "file's, sim); needs --speed X, not max")
    parser.add_argument("--external-agent", action="append", default=[], metavar="ROBOT",
                        help="do not start ROBOT's agent: print the command that runs it (e.g. "
                             "in a second terminal); repeatable")
    parser.add_argument("--host", default=None, metavar="NAME",
                        help="a stack placed on several hosts: start only the processes of "
                             "this [hosts] entry (with --credentials)")
    parser.add_argument("--credentials", type=Path, default=None, metavar="DIR",
                        help="the folder made by pdmp credentials (several hosts)")
    parser.add_argument("--fixed-ports", action="store_true",
                        help="endpoint ports PX4 14540+k and Pioneer 8101+k (k: that "
                             "protocol's robots in stack order) instead of free ports")


def default_stem(out_dir: Path, stack: str) -> Path:
    """``OUT/<stack>-<YYYYmmdd-HHMMSS>`` (with ``-2``, ``-3``... if a run of the same second
    already used it)."""
    stem = out_dir / f"{stack}-{time.strftime('%Y%m%d-%H%M%S')}"
    candidate, number = stem, 1
    while any(candidate.with_suffix(suffix).exists() for suffix in (".rrd", ".png")):
        number += 1
        candidate = stem.with_name(f"{stem.name}-{number}")
    return candidate


def viz_from_args(values: list[str] | None, headless: bool,
                  default_output: Path | None = None) -> tuple[Any, Path | None]:
    """The :class:`VizConfig` and the merged ``.rrd`` path of ``--rerun``.

    Parameters
    ----------
    values : list of str or None
        The words after ``--rerun``; None for the default (save to ``default_output``).
    headless : bool
        ``--headless`` (refuses ``spawn``).
    default_output : Path, optional
        The ``.rrd`` of the default; without it the default is no logging.
    """
    from viz import VizConfig

    if not values:
        if default_output is None:
            return None, None
        values = ["save", str(default_output)]
    mode = values[0]
    if mode == "none" and len(values) == 1:
        return None, None
    if mode == "spawn" and len(values) == 1:
        if headless:
            raise ValueError("--rerun spawn starts a viewer window; not with --headless "
                             "(use --rerun save FILE.rrd)")
        import rerun as rr

        from bus.session import free_loopback_port

        port = free_loopback_port()
        rr.RecordingStream("pdmp-stack-launcher").spawn(port=port, connect=False)
        return VizConfig.new_run("connect", url=f"rerun+http://127.0.0.1:{port}/proxy"), None
    if mode == "connect" and len(values) == 2:
        return VizConfig.new_run("connect", url=values[1]), None
    if (mode == "save" and len(values) == 2) or (len(values) == 1 and mode.endswith(".rrd")):
        output = Path(values[-1])
        if output.suffix != ".rrd":
            raise ValueError(f"--rerun save: the file must end in .rrd, got {output}")
        parts = Path(tempfile.mkdtemp(prefix="pdmp-rerun-"))
        return VizConfig.new_run("save", save_dir=parts), output
    raise ValueError("--rerun: expected 'save FILE.rrd', 'spawn', 'connect URL' or 'none', got "
                     f"{values}")


def summary_path(value: str | None, rerun_output: Path | None, stem: Path) -> Path | None:
    """The PNG of ``--summary``: beside the ``.rrd`` by default, ``OUT/<stem>.png`` without one.

    Raises
    ------
    ValueError
        A file that does not end in ``.png``.
    """
    if value is not None and value.strip().lower() == "none":
        return None
    if value is None:
        return (rerun_output if rerun_output is not None else stem).with_suffix(".png")
    path = Path(value)
    if path.suffix.lower() != ".png":
        raise ValueError(f"--summary: the file must end in .png (or be 'none'), got {value}")
    return path


def host_credentials(stack: Any, host: str | None, credentials: Path | None) -> Any:
    """``--credentials DIR`` of ``--host NAME``: the whole run's folder or the host's share
    (``DIR/hosts/NAME`` of ``pdmp credentials``), loaded and checked for the users this host
    needs (its processes and ``launcher``); None unless the stack is placed on hosts and both
    are given (the launcher then says what is missing).

    Raises
    ------
    ValueError
        A user without credentials in the folder, naming the user and the folder.
    """
    if not stack.multihost or host is None or credentials is None:
        return None
    from bus.security import RunCredentials

    return RunCredentials.load_for_host(credentials, stack, host)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from stack.launch import Launcher, LaunchOptions, load_stack, parse_speed

    stack = load_stack(args.scenario)
    if args.timeout <= 0:
        raise ValueError(f"--timeout: must be > 0, got {args.timeout}")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise ValueError(f"--zenoh-config: no such file {args.zenoh_config}")
    host_credentials(stack, args.host, args.credentials)  # checked before anything starts
    stem = default_stem(args.out, stack.name)
    viz, rerun_output = viz_from_args(args.rerun, args.headless, stem.with_suffix(".rrd"))
    summary_png = summary_path(args.summary, rerun_output, stem)
    speed = parse_speed(args.speed)
    plan = None
    if args.drivers is not None or args.external_agent or args.fixed_ports:
        from sim.endpoints import check_speed
        from stack.launch_drivers import DriverPlan

        plan = DriverPlan.make(stack, args.drivers, args.fixed_ports, args.external_agent)
        check_speed(speed, list(plan.endpoints.values()))
    options = LaunchOptions(speed=speed, record=args.record, viz=viz,
                            rerun_output=rerun_output, summary_png=summary_png,
                            timeout_s=args.timeout, log_dir=args.log_dir,
                            zenoh_config=args.zenoh_config, drivers=plan,
                            secure=not args.insecure, host=args.host,
                            credentials=args.credentials)
    try:
        launcher = Launcher(stack, options)
        for robot, command in launcher.external_agents().items():
            print(f"pdmp up: the agent of {robot} is yours to run:\n  {command}", file=sys.stderr,
                  flush=True)
        report = launcher.run()
    finally:
        if viz is not None and viz.mode == "save":
            shutil.rmtree(viz.save_dir, ignore_errors=True)  # the parts are merged (or lost)
    if report.get("rerun") is None and viz is not None and viz.mode == "connect":
        report["rerun"] = viz.url
    report["rerun_open"] = None
    if rerun_output is not None and report.get("rerun"):
        report["rerun_open"] = f"rerun {report['rerun']}"
        print(f"pdmp up: Rerun recording {report['rerun']}; open it with: "
              f"{report['rerun_open']}", file=sys.stderr)
    if report.get("summary_png"):
        print(f"pdmp up: run summary {report['summary_png']}", file=sys.stderr)
    if args.record is not None:
        print(f"pdmp up: MCAP recording {args.record} (JSON; Foxglove and the mcap tools read "
              "it; `pdmp replay` re-decides it)", file=sys.stderr)
    report["_exit_code"] = 0 if report["success"] and not report.get("record_error") else 1
    if report.get("record_error"):
        print(f"pdmp up: {report['record_error']}", file=sys.stderr)
    return report
