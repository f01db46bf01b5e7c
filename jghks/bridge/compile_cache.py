"""JAX's persistent compilation cache: the one implementation that the Python API
(:func:`enable_compile_cache`, opt-in) and the command line (:mod:`jghks.cli.compile_cache`) use.

The signature program of a size bucket takes 0.5-3 s to compile and is the same for every mesh of
that bucket (:mod:`jghks.kernels.program`), so a process that keeps compiled programs in a folder
loads them on its next run instead of compiling again (docs/compile_cache.md has timings).

JAX keys each entry by the program, its version and the device, and treats an unreadable entry
as a miss (it warns and compiles), so a stale or damaged folder costs a compile, never a wrong
result; :data:`MAX_BYTES` bounds the folder (least recently used entries go first). Importing
jghks and calling its pipeline never touch JAX's configuration: only
:func:`enable_compile_cache` (a user's explicit call), the ``jghks`` program and ``jghks batch``
workers do. Nothing here imports JAX before it sets something.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Name of a cache folder: ``~/.cache/jghks/jax-cache``, a ``jghks batch`` store's ``jax-cache``.
FOLDER = "jax-cache"
#: Upper bound on a cache folder's size (JAX evicts the least recently used entries).
MAX_BYTES = 1 << 30
#: Environment variable: the folder of the default cache, or off / 0 / empty.
ENV = "JGHKS_COMPILE_CACHE"
#: JAX's settings of a cache (besides its folder): keep every program, however quick to compile
#: or small, and bound the folder. Set with ``jax.config.update`` (:func:`use`) or, before JAX
#: is imported, as the environment variables of the same names in capitals
#: (:func:`jghks.cli.compile_cache.configure_environment`).
SETTINGS = {"jax_persistent_cache_min_compile_time_secs": 0,
            "jax_persistent_cache_min_entry_size_bytes": 0,
            "jax_compilation_cache_max_size": MAX_BYTES}


def user_folder(environ=os.environ) -> str | None:
    """The default cache folder: ``$JGHKS_COMPILE_CACHE`` when set (None when it says off / 0 /
    empty), else ``$XDG_CACHE_HOME/jghks/jax-cache`` (``~/.cache/jghks/jax-cache``); None
    without a home folder."""
    value = environ.get(ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "0", "off", "no", "false") else value
    base = environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = str(Path.home() / ".cache")
        except (RuntimeError, KeyError):  # no home folder (HOME unset, no passwd entry)
            return None
    return str(Path(base) / "jghks" / FOLDER)


def usable(folder: str) -> bool:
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
    if folder is None or not usable(folder):
        return None
    import jax

    if jax.config.jax_compilation_cache_dir != folder:
        jax.config.update("jax_compilation_cache_dir", folder)
        for name, value in SETTINGS.items():
            jax.config.update(name, value)
    return folder


def enable_compile_cache(path: str | os.PathLike | None = None) -> str | None:
    """Keep JAX's compiled programs in a folder, so that the next Python process that computes
    on meshes of the same size buckets loads them instead of compiling (off by default: a
    library does not change JAX's configuration unasked).

    ``path``: the folder (created if missing). None: the command line's folder,
    ``$JGHKS_COMPILE_CACHE`` or ``~/.cache/jghks/jax-cache`` (``$XDG_CACHE_HOME``), unless
    ``JGHKS_COMPILE_CACHE=off`` (then nothing changes and None is returned) or JAX already has
    a cache folder of the user's own (``JAX_COMPILATION_CACHE_DIR``, kept and returned).

    Returns the folder in use. Call it once, before the first computation: JAX opens its cache
    at its first compile with a folder set, and programs compiled earlier in the process are
    not written. Raises OSError when the folder cannot be created or written. Only trust a
    folder that no one else can write: JAX loads what it finds there as compiled code.

    >>> import jghks
    >>> folder = jghks.enable_compile_cache()  # doctest: +SKIP
    """
    if path is None:
        import jax

        if jax.config.jax_compilation_cache_dir:  # the user's own JAX setting wins
            return jax.config.jax_compilation_cache_dir
        folder = user_folder()
        if folder is None:
            return None
    else:
        folder = os.fspath(path)
    folder = str(Path(folder).expanduser().absolute())
    if use(folder) is None:
        raise OSError(f"enable_compile_cache: the folder {folder} cannot be created or written")
    return folder
