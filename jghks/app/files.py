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


def check_outputs(outputs: dict[str, tuple[str | None, str]], inputs: tuple = ()) -> None:
    """Refuse, before any work, outputs that could not be written or would destroy something:
    ``outputs`` maps an option name to (path or None, required suffix). Each path must end in
    its suffix, lie in an existing folder this process may write, not be a folder, and be none
    of the ``inputs`` and no other output (0.2 silently replaced a mesh by a PNG given
    ``--png in.obj``, and a result by its own figure)."""
    seen: dict[str, str] = {}
    for name in inputs:
        if name:
            seen[_identity(name)] = "the input"
    for option, (path, suffix) in outputs.items():
        if not path:
            continue
        if not str(path).lower().endswith(suffix):
            raise ValueError(f"{option} must end in {suffix}, got {path!r}")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise ValueError(f"{path}: the folder {folder} does not exist")
        if os.path.isdir(path):
            raise ValueError(f"{option} {path}: is a folder; give a file name")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise ValueError(f"{option} {path}: the folder {folder} is not writable")
        if os.path.exists(path) and not os.access(path, os.W_OK):
            raise ValueError(f"{option} {path}: the file exists and is not writable")
        key = _identity(path)
        if key in seen:
            raise ValueError(f"{option} {path}: is also {seen[key]}; it would be overwritten")
        seen[key] = f"the {option} output"


def _identity(path) -> str:
    """Two names of one file compare equal (symlinks and relative paths resolved)."""
    return os.path.realpath(os.fspath(path))
