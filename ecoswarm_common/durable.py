"""Files that survive a power cut: ``write_durably`` replaces a file atomically and durably.

The new content goes to a temporary file in the same directory (a unique name, created
exclusively), is fsynced, renamed over the target, and the directory is fsynced so that the
rename itself is on disk. A kill or a power cut at any point leaves the old file or the new one,
never half of one (and, after the function returns, the new one). A temporary file left by a
cut is named ``<name>.<random>.tmp``; ``remove_temporaries`` clears them at start-up.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

TMP_SUFFIX = ".tmp"


def fsync_directory(directory: Path) -> None:
    """fsync a directory: what was created, renamed or removed in it is on disk."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_durably(path: Path, data: bytes, mode: int = 0o644) -> None:
    """Replace ``path`` with ``data`` (permissions ``mode``): temporary file, fsync, rename,
    fsync of the directory. OSError when the directory cannot be written; the temporary file
    is removed then."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=TMP_SUFFIX)
    try:
        try:
            os.fchmod(fd, mode)
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_directory(path.parent)


def remove_temporaries(directory: Path, name_glob: str = "*") -> int:
    """Remove the ``<name_glob>.tmp`` files in ``directory`` (what cut-short writes left, by
    default every ``*.tmp``); how many."""
    n = 0
    for tmp in directory.glob(name_glob + TMP_SUFFIX):
        tmp.unlink(missing_ok=True)
        n += 1
    return n
