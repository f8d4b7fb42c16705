"""``pdmp record-repair FILE.mcap [--out REPAIRED.mcap]``: finish a recording cut by a crash.

A recording of ``pdmp up --record`` is flushed message by message, so after a SIGKILL or a power
loss it holds every message up to the cut but no summary and footer: the stock ``mcap`` reader
(and Foxglove) refuse it. This rewrites the complete messages into a finished file, in place by
default (the original is replaced only when the copy is complete).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "record-repair"
HELP = "finish an MCAP recording cut by a crash so that standard MCAP tools read it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", type=Path, metavar="FILE", help="MCAP file to repair")
    parser.add_argument("--out", type=Path, default=None,
                        help="write the repaired file here instead of in place")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bus.recording import repair

    count = repair(args.recording, args.out)
    return {"recording": str(args.recording), "repaired": str(args.out or args.recording),
            "messages": count}
