"""Writing files so that a failure or Ctrl-C never leaves half of one."""

from __future__ import annotations

import os
import tempfile


def current_umask() -> int:
    """The process's umask, read without changing it where /proc says it (Linux >= 4.7);
    elsewhere set and restored at once."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """A temporary file beside ``path`` and a function that moves it into place.

    Writers write to the temporary name and call ``commit()``; until then ``path`` is untouched,
    so a failure or Ctrl-C never leaves a half-written file (``discard()`` removes the temporary).
    The committed file has the mode ``0666 & ~umask``, as ``open()`` would create it.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{path}: the folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=".jghks-", suffix=suffix, dir=folder)
    os.close(fd)

    def commit():
        # mkstemp makes the file private (0600); it gets the mode a plain open() would give
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)

    def discard():
        if os.path.exists(tmp):
            os.remove(tmp)

    return tmp, commit, discard
