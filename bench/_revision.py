"""A git revision's files, for the benchmarks that measure a change side by side with the code
of another revision (``--baseline REV``: ``bench/aerial_learned.py``, ``bench/soak.py``).

The scripts that use it put the repository root on the import path before importing it as
``bench._revision`` (run as ``python bench/<script>.py`` from the root, or loaded by a test).
"""

from __future__ import annotations

import io
import subprocess
import tarfile
from collections.abc import Sequence
from pathlib import Path

__all__ = ["export"]

ROOT = Path(__file__).resolve().parent.parent


def export(revision: str, folder: Path, paths: Sequence[str]) -> Path:
    """The ``paths`` (folders or files of the repository) of git ``revision``, under ``folder``.

    Raises
    ------
    subprocess.CalledProcessError
        ``revision`` (or a path) is not in this repository; its ``stderr`` says which.
    """
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, *paths],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder
