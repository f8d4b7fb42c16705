"""Argument checks of the benchmark scripts, in the project's message style: one bad argument
per message, the first in the order given (``"--envs: must be >= 1, got 0"``).

The scripts put the repository root on the import path before importing it as ``bench._args``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

__all__ = ["refuse_bad"]

_RULES = {
    ">= 1": lambda value: value >= 1,
    "> 0": lambda value: value > 0,  # a NaN is refused too
}


def refuse_bad(parser: argparse.ArgumentParser,
               checks: Sequence[tuple[str, float, str]]) -> None:
    """``parser.error`` (exit status 2) for the first ``(flag, value, rule)`` whose value breaks
    its rule.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The script's parser (its usage error is the message's frame).
    checks : sequence of (str, float, str)
        ``(flag, value, rule)`` with ``rule`` ``">= 1"`` (a count) or ``"> 0"`` (a duration,
        a rate, a budget).
    """
    for flag, value, rule in checks:
        if rule not in _RULES:
            raise ValueError(f"rule: must be one of {list(_RULES)}, got {rule!r}")
        if not _RULES[rule](value):
            parser.error(f"{flag}: must be {rule}, got {value!r}")
