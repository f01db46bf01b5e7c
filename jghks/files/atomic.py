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


def atomic_path(path: str | os.PathLike, suffix: str = "", clean_stale: bool = False):
    """A temporary file beside ``path`` and a function that moves it into place.

    Writers write to the temporary name and call ``commit()``; until then ``path`` is untouched,
    so a failure or Ctrl-C never leaves a half-written file (``discard()`` removes the temporary).
    ``commit()`` flushes the file to disk before the rename (and the folder after it), gives it
    the mode ``0666 & ~umask`` as ``open()`` would, and moves it into place.

    Temporaries are named ``.jghks-<pid>-*``: with ``clean_stale``, those of processes that are
    no longer running (killed with SIGKILL mid-write) are removed from the folder first.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{path}: the folder {folder} does not exist")
    if clean_stale:
        remove_dead_temporaries(folder)
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-", suffix=suffix,
                               dir=folder)
    os.close(fd)

    def commit():
        # mkstemp makes the file private (0600); it gets the mode a plain open() would give
        os.chmod(tmp, 0o666 & ~current_umask())
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())  # the data is on disk before the name points at it
        os.replace(tmp, path)
        _fsync_folder(folder)

    def discard():
        if os.path.exists(tmp):
            os.remove(tmp)

    return tmp, commit, discard


#: How every temporary file of this package begins (then the writer's process id).
TEMP_PREFIX = ".jghks-"


def remove_dead_temporaries(folder: str | os.PathLike) -> list[str]:
    """Remove the ``.jghks-<pid>-*`` temporaries in ``folder`` whose process is gone; returns
    their names. A temporary of a live process (or of a pid in use again) is left alone."""
    removed = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        if not name.startswith(TEMP_PREFIX):
            continue
        pid = name[len(TEMP_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            try:
                os.remove(os.path.join(folder, name))
                removed.append(name)
            except OSError:
                pass
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone else's process, or cannot tell: keep its file
    return True


def _fsync_folder(folder: str) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def check_outputs(outputs: dict[str, tuple[str | None, str]], inputs: tuple = ()) -> None:
    """Refuse, before any work, outputs that could not be written or would destroy something:
    ``outputs`` maps an option name to (path or None, required suffix). Each path must end in
    its suffix, lie in an existing folder this process may write, not be a folder, and be none
    of the ``inputs`` and no other output (``--png in.obj`` must not replace the mesh, nor a
    figure its own result)."""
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
