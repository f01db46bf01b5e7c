"""The command line's persistent JAX compilation cache (the implementation, shared with
:func:`jghks.enable_compile_cache`, is :mod:`jghks.bridge.compile_cache`):

- ``jghks batch`` workers: ``STORE/jax-cache`` (:data:`STORE_FOLDER`), shared by every worker
  and re-run of that store, set in each worker with :func:`use`;
- the ``jghks`` process itself: :func:`user_folder`, i.e. ``$JGHKS_COMPILE_CACHE`` when set
  (``off`` / ``0`` / empty turns the cache off), else ``$XDG_CACHE_HOME/jghks/jax-cache``
  (``~/.cache/jghks/jax-cache``), set before JAX is imported by :func:`configure_environment`
  (from :func:`jghks.cli.main.main` with no ``argv``).
"""

from __future__ import annotations

import os

from ..bridge.compile_cache import FOLDER as STORE_FOLDER
from ..bridge.compile_cache import SETTINGS, usable, use, user_folder

__all__ = ["STORE_FOLDER", "configure_environment", "use", "user_folder"]


def configure_environment(environ=os.environ) -> str | None:
    """The ``jghks`` program's cache, set up before JAX is imported (so that ``--help`` and
    commands without JAX import nothing): JAX's own ``JAX_COMPILATION_CACHE_DIR`` and the
    :data:`~jghks.bridge.compile_cache.SETTINGS` in ``environ``, where the user has not set
    them. Returns the folder in use, or None (off, no home folder, or a folder that cannot be
    created or written: the programs then compile as without a cache)."""
    folder = user_folder(environ)
    if folder is None:
        return None
    if "JAX_COMPILATION_CACHE_DIR" in environ:  # the user's own JAX setting wins
        return environ["JAX_COMPILATION_CACHE_DIR"]
    if not usable(folder):
        return None
    environ["JAX_COMPILATION_CACHE_DIR"] = folder
    for name, value in SETTINGS.items():
        environ.setdefault(name.upper(), str(value))
    return folder
