"""Writing files so that a failure or Ctrl-C never leaves half of one."""

from __future__ import annotations

import os
import tempfile


def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """A temporary file beside ``path`` and a function that moves it into place.

    Writers write to the temporary name and call ``commit()``; until then ``path`` is untouched,
    so a failure or Ctrl-C never leaves a half-written file (``discard()`` removes the temporary).
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{path}: the folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=".jghks-", suffix=suffix, dir=folder)
    os.close(fd)

    def commit():
        os.replace(tmp, path)

    def discard():
        if os.path.exists(tmp):
            os.remove(tmp)

    return tmp, commit, discard
