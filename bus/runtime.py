"""What every stack process shares at run time: its bus, its signals, its report.

A node is started as ``python -m <package> ... --stack FILE`` (``python -m sim``, ``python -m
planner``, ``python -m agents``) or through ``pdmp``; :func:`node_main` gives each the same
command-line contract as ``pdmp``: a report printed human-readably, or with ``--json`` as one
JSON object on the last line of standard output; exit 2 with the reason on a bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Final

import numpy as np

from bus.validation import positive_number

__all__ = ["ENV_PARENT_PID", "open_bus", "NodeRuntime", "parse_speed", "jsonable",
           "print_report", "node_main"]

logger = logging.getLogger(__name__)

ENV_PARENT_PID: Final = "PDMP_PARENT_PID"
_PR_SET_PDEATHSIG: Final = 1


def open_bus(config: Any) -> Any:
    """A :class:`bus.node.Bus` on ``config``; a session that cannot open (no router reachable
    in client mode, say) raises ``RuntimeError`` with Zenoh's reason instead of ``ZError``, and
    a ``ZENOH_RUNTIME`` that Zenoh cannot read (it panics on it) ``ValueError`` naming it."""
    import zenoh

    from bus.node import Bus
    from bus.session import COMPACT_RUNTIME, ENV_RUNTIME

    try:
        return Bus(config)
    except zenoh.ZError as error:
        raise RuntimeError(f"cannot open a Zenoh session: {error}") from None
    except BaseException as error:  # a Rust panic is a BaseException (pyo3's PanicException)
        if type(error).__name__ != "PanicException" or ENV_RUNTIME not in os.environ:
            raise
        raise ValueError(f"{ENV_RUNTIME}: must be a Zenoh runtime configuration such as "
                         f"{COMPACT_RUNTIME!r}, got {os.environ[ENV_RUNTIME]!r}") from None


class NodeRuntime:
    """Signals and parent-death handling of one stack process.

    ``stop`` is set on SIGTERM, SIGINT and when the launching parent dies. Create it in the main
    thread. The signal handlers only record the signal: they run on the main thread between two
    bytecodes, possibly while it holds a lock (inside ``stop.wait()``, or a logging call), so
    setting an ``Event`` or logging there can deadlock. A daemon thread polls the recorded
    signal and the parent every ``poll_period_s`` and sets ``stop``.

    Parameters
    ----------
    name : str
        Process name for logs.
    poll_period_s : float
        Polling period of the watcher thread [s].
    """

    def __init__(self, name: str, poll_period_s: float = 0.05) -> None:
        self.name = name
        self.stop = threading.Event()
        self.reason = ""
        self._signalled: str | None = None
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, self._on_signal)
        text = os.environ.get(ENV_PARENT_PID, "").strip()
        self._parent = int(text) if text.isdigit() else None
        if self._parent is not None and sys.platform.startswith("linux"):
            with contextlib.suppress(OSError, AttributeError):
                libc = ctypes.CDLL("libc.so.6", use_errno=True)
                libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        self._poll_period_s = float(poll_period_s)
        threading.Thread(target=self._watch, name="node-runtime", daemon=True).start()

    def _on_signal(self, signum: int, _frame: object) -> None:
        # No locks, no logging here (see the class docstring): just a note for the watcher.
        self._signalled = f"{self.name}: {signal.Signals(signum).name}"

    def _watch(self) -> None:
        while not self.stop.is_set():
            reason = self._signalled
            if reason is None and self._parent is not None and os.getppid() != self._parent:
                reason = f"{self.name}: launcher gone"
            if reason is not None:
                self.reason = reason
                logger.info("stopping (%s)", reason)
                self.stop.set()
                return
            time.sleep(self._poll_period_s)


def parse_speed(text: str) -> float | None:
    """``--speed``: a real-time factor > 0, or ``max`` / ``0`` for lockstep as fast as possible.

    Raises
    ------
    ValueError
        Anything else.
    """
    value = text.strip().lower()
    if value in ("max", "0", "0.0", "lockstep"):
        return None
    try:
        return positive_number(float(value), "--speed")
    except ValueError:  # not a number, or not one > 0: the message names the other choice too
        raise ValueError(f"--speed: must be a number > 0 or 'max', got {text!r}") from None


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as plain JSON types (non-finite floats: None)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def print_report(report: dict[str, Any], indent: str = "") -> None:
    """A report, one ``key: value`` per line (nested dicts indented, long lists counted)."""
    for key, value in report.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            print_report(value, indent + "  ")
        elif isinstance(value, float):
            print(f"{indent}{key}: {value:.6g}")
        elif isinstance(value, list) and len(value) > 8:
            print(f"{indent}{key}: [{len(value)} items]")
        else:
            print(f"{indent}{key}: {value}")


def node_main(prog: str, description: str,
              add_arguments: Callable[[argparse.ArgumentParser], None],
              run: Callable[[argparse.Namespace], dict[str, Any]],
              argv: list[str] | None = None) -> int:
    """Parse ``argv``, run, print the report; the exit code (``_exit_code`` in the report, 2
    on ``ValueError``/``RuntimeError``/``OSError``, 130 on Ctrl-C)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    add_arguments(parser)
    parser.add_argument("--json", action="store_true",
                        help="print the report as one JSON object on the last line")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    return finish(prog, args, run)


def finish(prog: str, args: argparse.Namespace,
           run: Callable[[argparse.Namespace], dict[str, Any]]) -> int:
    """Run a parsed command and print its report (see :func:`node_main`)."""
    try:
        report = run(args)
    except (ValueError, RuntimeError, OSError) as error:
        logger.debug("%s failed", prog, exc_info=True)
        if args.json:
            print(json.dumps({"error": str(error)}))
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    report = jsonable(report)
    exit_code = int(report.pop("_exit_code", 0)) if isinstance(report, dict) else 0
    if args.json:
        print(json.dumps(report))
    else:
        print_report(report)
    return exit_code
