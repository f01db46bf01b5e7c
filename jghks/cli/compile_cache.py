"""JAX's persistent compilation cache for the command line's own process and its workers.

The signature program of a size bucket takes 0.5-3 s to compile and is the same for every mesh of
that bucket (:mod:`jghks.kernels.padded`), so ``jghks compute`` / ``demo`` / ``batch`` keep
compiled programs in a folder and load them on the next run instead of compiling again:

- ``jghks batch`` workers: ``STORE/jax-cache`` (:data:`STORE_FOLDER`), shared by every worker
  and re-run of that store;
- the ``jghks`` process itself: :func:`user_folder`, i.e. ``$JGHKS_COMPILE_CACHE`` when set
  (``off`` / ``0`` / empty turns the cache off), else ``$XDG_CACHE_HOME/jghks/jax-cache``
  (``~/.cache/jghks/jax-cache``).

JAX keys each entry by the program, its version and the device, and treats an unreadable entry
as a miss (it warns and compiles), so a stale or damaged folder costs a compile, never a wrong
result; :data:`MAX_BYTES` bounds the folder (least recently used entries go first). Library
calls (``import jghks``) never touch JAX's configuration: only the ``jghks`` program
(:func:`jghks.cli.main.main` with no ``argv``, through :func:`configure_environment`) and batch
worker processes (:func:`use`) do.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Folder of a ``jghks batch`` store that holds its workers' compiled programs.
STORE_FOLDER = "jax-cache"
#: Upper bound on a cache folder's size (JAX evicts the least recently used entries).
MAX_BYTES = 1 << 30
#: Environment variable: the folder of the command line's cache, or off / 0 / empty.
ENV = "JGHKS_COMPILE_CACHE"


def user_folder(environ=os.environ) -> str | None:
    """The command line's cache folder, or None when :data:`ENV` turns it off."""
    value = environ.get(ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "0", "off", "no", "false") else value
    base = environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = str(Path.home() / ".cache")
        except (RuntimeError, KeyError):  # no home folder (HOME unset, no passwd entry)
            return None
    return str(Path(base) / "jghks" / STORE_FOLDER)


#: JAX's settings of a cache (besides its folder): keep every program, however quick to compile
#: or small, and bound the folder. Set with ``jax.config.update`` (:func:`use`) or, before JAX
#: is imported, as the environment variables of the same names in capitals
#: (:func:`configure_environment`).
SETTINGS = {"jax_persistent_cache_min_compile_time_secs": 0,
            "jax_persistent_cache_min_entry_size_bytes": 0,
            "jax_compilation_cache_max_size": MAX_BYTES}


def _usable(folder: str) -> bool:
    """Whether ``folder`` exists (created here) and can be written: JAX would warn at every
    compile in a folder it cannot write."""
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK | os.X_OK)


def use(folder: str | None) -> str | None:
    """Point this process's JAX at a persistent compilation cache in ``folder``. Returns the
    folder in use, or None when ``folder`` is None or not usable (then nothing changes: the
    programs compile as without a cache)."""
    if folder is None or not _usable(folder):
        return None
    import jax

    if jax.config.jax_compilation_cache_dir != folder:
        jax.config.update("jax_compilation_cache_dir", folder)
        for name, value in SETTINGS.items():
            jax.config.update(name, value)
    return folder


def configure_environment(environ=os.environ) -> str | None:
    """The ``jghks`` program's cache, set up before JAX is imported (so that ``--help`` and
    commands without JAX import nothing): JAX's own ``JAX_COMPILATION_CACHE_DIR`` and the
    :data:`SETTINGS` in ``environ``, where the user has not set them. Returns the folder in use,
    or None (off, no home folder, or a folder that cannot be created or written: the programs
    then compile as without a cache)."""
    folder = user_folder(environ)
    if folder is None:
        return None
    if "JAX_COMPILATION_CACHE_DIR" in environ:  # the user's own JAX setting wins
        return environ["JAX_COMPILATION_CACHE_DIR"]
    if not _usable(folder):
        return None
    environ["JAX_COMPILATION_CACHE_DIR"] = folder
    for name, value in SETTINGS.items():
        environ.setdefault(name.upper(), str(value))
    return folder
