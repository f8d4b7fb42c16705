"""Files written so that a crash never leaves a half-written one behind."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

__all__ = ["write_atomically", "save_npz_atomically"]


def write_atomically(path: Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(stream)`` on a temporary sibling of ``path``, then rename it into place.

    The file is made world-readable (``mkstemp`` makes it private; models and caches are shared).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            write(stream)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def save_npz_atomically(
    path: Path, arrays: dict[str, np.ndarray], compressed: bool = False
) -> Path:
    """``np.savez`` (or ``savez_compressed``) of ``arrays`` to ``path``, atomically."""
    save = np.savez_compressed if compressed else np.savez
    return write_atomically(path, lambda stream: save(stream, **arrays))
