"""Files written so that a crash, a full disk or a wrong path never loses or clobbers anything.

Every file the project writes (models, demonstration caches, CSVs, JSON reports) goes through
:func:`write_atomically`: the content goes to a temporary sibling, is flushed to disk, and only
then renamed over the target. So

- a crash (or SIGKILL) mid-write leaves the previous file, never a half-written one;
- a full disk or any other error keeps the previous file, removes the temporary one and raises
  :class:`FileWriteError` naming the path and the cause;
- the target must be a regular file or not exist yet: a device (``/dev/null``), FIFO, socket,
  directory or symbolic link is refused, since renaming over it would replace that node.

:func:`write_together` writes several files as one unit (a model and its demonstrations): all
temporaries are written first, a journal names the renames, and the renames are replayed from the
journal by :func:`finish_interrupted_writes` if a crash came between two of them.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import BinaryIO

import numpy as np

__all__ = [
    "FileWriteError",
    "check_writable_target",
    "write_atomically",
    "write_text_atomically",
    "save_npz_atomically",
    "write_together",
    "finish_interrupted_writes",
]

_JOURNAL_SUFFIX = ".commit.json"


class FileWriteError(OSError):
    """A file could not be written; the previous one (if any) is unchanged."""


def check_writable_target(path: Path) -> Path:
    """``path`` if it is a regular file or does not exist; else :class:`FileWriteError`.

    A symbolic link is refused even when it points at a regular file: the rename would replace
    the link, not what it points to, which is never what the user meant.

    Parameters
    ----------
    path : Path
        The target to write.

    Returns
    -------
    Path
        ``path`` as a :class:`pathlib.Path`.

    Raises
    ------
    FileWriteError
        If ``path`` is a symbolic link, a directory, a device, a FIFO or a socket, or cannot be
        inspected.
    """
    path = Path(path)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        return path
    except OSError as error:
        raise FileWriteError(error.errno, f"cannot write {path}: {error.strerror}") from None
    if stat.S_ISLNK(info.st_mode):
        raise FileWriteError(errno.EINVAL, f"refusing to write {path}: it is a symbolic link; "
                                           "give the path of a regular file")
    if not stat.S_ISREG(info.st_mode):
        kind = ("a directory" if stat.S_ISDIR(info.st_mode) else "a device" if (
            stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode)) else "a FIFO" if (
            stat.S_ISFIFO(info.st_mode)) else "a socket" if stat.S_ISSOCK(info.st_mode)
            else "not a regular file")
        raise FileWriteError(errno.EINVAL, f"refusing to write {path}: it is {kind}; give the "
                                           "path of a regular file")
    return path


def _temporary_for(path: Path, write: Callable[[BinaryIO], None]) -> Path:
    """Write ``write``'s bytes to a flushed, world-readable temporary sibling of ``path``."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                             suffix=".tmp")
    except OSError as error:
        raise FileWriteError(error.errno, f"cannot write {path}: {error.strerror}") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)  # mkstemp makes it private; models and caches are shared
    except BaseException as error:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(error, OSError) and not isinstance(error, FileWriteError):
            reason = "the disk is full" if error.errno == errno.ENOSPC else error.strerror
            raise FileWriteError(error.errno, f"cannot write {path}: {reason}; the previous "
                                              "file is kept") from None
        raise
    return Path(temporary)


def write_atomically(path: Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(stream)`` on a temporary sibling of ``path``, then rename it into place.

    Parameters
    ----------
    path : Path
        The target (a regular file or none yet; its directory is made if missing).
    write : callable
        Writes the content to the binary stream it is given.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileWriteError
        The target is not a regular file, or writing failed (e.g. a full disk); nothing changed.
    """
    path = check_writable_target(Path(path))
    temporary = _temporary_for(path, write)
    try:
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise FileWriteError(error.errno, f"cannot write {path}: {error.strerror}") from None
    return path


def write_text_atomically(path: Path, text: str) -> Path:
    """:func:`write_atomically` of UTF-8 ``text``.

    Parameters
    ----------
    path : Path
        The target.
    text : str
        The content.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileWriteError
        As :func:`write_atomically`.
    """
    return write_atomically(path, lambda stream: stream.write(text.encode("utf-8")))


def save_npz_atomically(
    path: Path, arrays: dict[str, np.ndarray], compressed: bool = False
) -> Path:
    """``np.savez`` (or ``savez_compressed``) of ``arrays`` to ``path``, atomically.

    Parameters
    ----------
    path : Path
        The target ``.npz``.
    arrays : dict of str to np.ndarray
        The arrays, by name.
    compressed : bool
        Use ``np.savez_compressed``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileWriteError
        As :func:`write_atomically`.
    """
    save = np.savez_compressed if compressed else np.savez
    return write_atomically(path, lambda stream: save(stream, **arrays))


def _journal_path(first: Path) -> Path:
    return first.with_name(f".{first.name}{_JOURNAL_SUFFIX}")


def write_together(writes: Mapping[Path, Callable[[BinaryIO], None]]) -> list[Path]:
    """Write several files so that a reader sees all new ones or all old ones.

    Every temporary file is written first (an error removes them all and changes nothing);
    then a journal beside the first target lists the renames, the renames are done, and the
    journal is removed. A crash between two renames leaves the journal: the next
    :func:`finish_interrupted_writes` (called by the readers of such groups) completes them.

    Parameters
    ----------
    writes : Mapping of Path to callable
        Each target and the function that writes its content to a binary stream.

    Returns
    -------
    list of Path
        The target paths, in the order given (empty for no writes).

    Raises
    ------
    FileWriteError
        If a target is not a regular file or a write fails; nothing changed.
    """
    targets = [check_writable_target(Path(path)) for path in writes]
    if not targets:
        return []
    temporaries: list[Path] = []
    try:
        for path, write in zip(targets, writes.values(), strict=True):
            temporaries.append(_temporary_for(path, write))
        journal = _journal_path(targets[0])
        plan = [[str(t), str(p)] for t, p in zip(temporaries, targets, strict=True)]
        write_text_atomically(journal, json.dumps({"renames": plan}))
    except BaseException:
        for temporary in temporaries:
            temporary.unlink(missing_ok=True)
        raise
    finish_interrupted_writes(targets[0])
    return targets


def finish_interrupted_writes(first: Path) -> bool:
    """Complete the renames of an interrupted :func:`write_together`.

    Parameters
    ----------
    first : Path
        The group's first target (its journal lies beside it).

    Returns
    -------
    bool
        Whether there was a group to complete (a journal cut short is removed: False).
    """
    journal = _journal_path(Path(first))
    try:
        plan = json.loads(journal.read_text())["renames"]
    except FileNotFoundError:
        return False
    except (OSError, ValueError, KeyError, TypeError):
        journal.unlink(missing_ok=True)  # a journal cut short: its renames never started
        return False
    for temporary, target in plan:
        if Path(temporary).exists():
            os.replace(temporary, target)
    journal.unlink(missing_ok=True)
    return True
