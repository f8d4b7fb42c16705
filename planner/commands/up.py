"""``pdmp up SCENARIO [--headless] [--speed X|max] [--record FILE] [--rerun ...] [--json]``.

Starts every process of ``configs/stack/SCENARIO.toml`` (simulator, planner, one agent per
robot) as plain OS processes on a Zenoh rendezvous port of their own, waits for the mission to
end, stops them all (no orphan on Ctrl-C or when one of them crashes) and prints a summary:
``success``, the phases, the minimum clearance, sim and wall time.

``--rerun spawn`` starts a viewer; ``--rerun connect URL`` streams to a running one;
``--rerun save FILE.rrd`` (or just ``--rerun FILE.rrd``) writes one recording file.
"""

from __future__ import annotations

import argparse
import tempfile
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
                        help="record every message to this MCAP file")
    parser.add_argument("--rerun", nargs="+", default=None, metavar="MODE",
                        help="'spawn', 'connect URL', or 'save FILE.rrd' (or 'FILE.rrd')")
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="wall-time limit of the run in seconds (default 600)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="folder for the processes' logs (default: a temporary folder)")
    parser.add_argument("--zenoh-config", type=Path, default=None,
                        help="Zenoh config file for every process, e.g. client mode against a "
                             "zenohd router (default: router-less loopback peers on a port of "
                             "this run)")


def viz_from_args(values: list[str] | None, headless: bool) -> tuple[Any, Path | None]:
    """The :class:`VizConfig` and the merged ``.rrd`` path of ``--rerun``."""
    from planner.viz import VizConfig

    if not values:
        return None, None
    mode = values[0]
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
    raise ValueError(f"--rerun: expected 'spawn', 'connect URL' or 'save FILE.rrd', got {values}")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from planner.launch import Launcher, LaunchOptions, load_stack, parse_speed

    stack = load_stack(args.scenario)
    viz, rerun_output = viz_from_args(args.rerun, args.headless)
    if args.timeout <= 0:
        raise ValueError(f"--timeout: must be > 0, got {args.timeout}")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise ValueError(f"--zenoh-config: no such file {args.zenoh_config}")
    options = LaunchOptions(speed=parse_speed(args.speed), record=args.record, viz=viz,
                            rerun_output=rerun_output, timeout_s=args.timeout,
                            log_dir=args.log_dir, zenoh_config=args.zenoh_config)
    report = Launcher(stack, options).run()
    report["_exit_code"] = 0 if report["success"] else 1
    return report
