"""JAX's persistent compilation cache: the one implementation that the Python API
(:func:`enable_compile_cache`, opt-in) and the command line (:mod:`jghks.cli.compile_cache`) use.

The signature program of a size bucket takes 0.5-3 s to compile and is the same for every mesh of
that bucket (:mod:`jghks.kernels.program`), so a process that keeps compiled programs in a folder
loads them on its next run instead of compiling again (docs/compile_cache.md has timings).

JAX keys each entry by the program, its version and the device; :data:`MAX_BYTES` bounds the
folder (least recently used entries go first). JAX itself follows links in the folder (it
writes ``<key>-atime`` through one), keeps damaged entries (a warning and a compile on every
run; two swapped entries fail every run inside XLA), stops caching for good at a ``*-cache``
file without its ``-atime`` and waits 10 s per access on a held lock. So before a folder is
handed to JAX, :func:`prepare` holds JAX's own lock (at most :data:`LOCK_WAIT_S`, else the
cache is off for the run) and applies the batch store's rule, never follow a link: links in
the folder are removed (a folder that is itself a link is refused), entries whose bytes no
longer match what was recorded (:data:`MANIFEST`, a SHA-256 per entry) or that do not
decompress are removed, and so are ``-cache`` / ``-atime`` files without their partner; each
removal is reported in one line. An error while the programs of a run came from the cache
clears its entries (:func:`forget_used`), so the next run compiles afresh. Importing
jghks and calling its pipeline never touch JAX's configuration: only
:func:`enable_compile_cache` (a user's explicit call), the ``jghks`` program and ``jghks batch``
workers do. Nothing here imports JAX before it sets something.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from collections.abc import Callable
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


#: How long :func:`prepare` waits for JAX's lock on a folder before going without the cache
#: for the run (JAX waits 10 s at every access of a folder whose lock another process holds).
LOCK_WAIT_S = 2.0
#: jghks's record of each entry (name -> size, mtime, inode, SHA-256), in the folder.
MANIFEST = "jghks-entries.json"
_CACHE, _ATIME, _LOCK = "-cache", "-atime", ".lockfile"
#: The folder prepared in this process and when (ns): entries JAX used since then have a
#: newer ``-atime``.
_ACTIVE: dict[str, int] = {}


class CompileCacheWarning(UserWarning):
    """The compile cache folder was repaired (links, damaged or foreign entries removed) or is
    not used for this run (a link, or locked by another process)."""


def _warn(message: str) -> None:
    warnings.warn(message, CompileCacheWarning, stacklevel=3)


def _decompresses(data: bytes) -> bool:
    """Whether ``data`` is an entry JAX can unpack: compressed (zstandard when installed, as
    JAX does, else zlib) to at least its 8-byte compile time and some executable."""
    try:
        import zstandard
    except ImportError:
        zstandard = None
    try:
        if zstandard is not None:
            out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        else:
            import zlib

            out = zlib.decompress(data)
    except Exception:  # noqa: BLE001 - zlib.error, zstd.ZstdError: damaged
        return False
    return len(out) > 8


def _read_nofollow(path: str) -> bytes:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(fd, "rb") as fh:
        return fh.read()


def _load_manifest(folder: str) -> dict:
    try:
        data = json.loads(_read_nofollow(os.path.join(folder, MANIFEST)))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _save_manifest(folder: str, manifest: dict) -> None:
    tmp = os.path.join(folder, f"{MANIFEST}.{os.getpid()}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                     0o600)
        with os.fdopen(fd, "w") as fh:
            json.dump(manifest, fh)
        os.replace(tmp, os.path.join(folder, MANIFEST))
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _scan(folder: str, manifest: dict) -> dict[str, int]:
    """Remove what JAX must not see (see the module docstring); update ``manifest`` in place.
    Returns the counts of removals by kind."""
    removed = {"links": 0, "damaged entries": 0, "foreign files": 0}
    names = {}
    with os.scandir(folder) as it:
        for entry in it:
            if entry.is_symlink():
                try:
                    os.unlink(entry.path)
                    removed["links"] += 1
                except OSError:
                    pass
            elif entry.is_file(follow_symlinks=False):
                names[entry.name] = entry
    keep = {}
    for name, entry in names.items():
        if name.endswith((_CACHE, _ATIME)):
            suffix, other = (_CACHE, _ATIME) if name.endswith(_CACHE) else (_ATIME, _CACHE)
            if name[: -len(suffix)] + other not in names:  # JAX's eviction fails on these
                _remove(entry.path)
                removed["foreign files"] += 1
                continue
        if name.endswith(_CACHE):
            keep[name] = entry
    for name in set(manifest) - set(keep):
        manifest.pop(name)
    for name, entry in keep.items():
        st = entry.stat(follow_symlinks=False)
        sig = [st.st_size, st.st_mtime_ns, st.st_ino]
        known = manifest.get(name)
        if isinstance(known, list) and len(known) == 4 and known[:3] == sig:
            continue
        try:
            data = _read_nofollow(entry.path)
        except OSError:
            continue
        digest = hashlib.sha256(data).hexdigest()
        bad = (known[3] != digest) if isinstance(known, list) and len(known) == 4 \
            else not _decompresses(data)
        if bad:  # changed since recorded (truncated, swapped) or never a JAX entry
            _remove(entry.path)
            _remove(entry.path[: -len(_CACHE)] + _ATIME)
            manifest.pop(name, None)
            removed["damaged entries"] += 1
        else:
            manifest[name] = [*sig, digest]
    return removed


def _remove(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def prepare(folder: str, report: Callable[[str], None] | None = None) -> bool:
    """Make ``folder`` safe to hand to JAX (the module docstring says how), reporting each
    repair in one line (default: a :class:`CompileCacheWarning`). Returns False when the
    cache must not be used for this run: the folder is a link, cannot be created or written,
    or another process holds its lock beyond :data:`LOCK_WAIT_S`."""
    say = report or _warn
    if os.path.islink(folder):
        say(f"the compile cache folder {folder} is a link, which jghks never follows (as its "
            "batch store); compiling without a cache: point JGHKS_COMPILE_CACHE at a real "
            "folder")
        return False
    if not usable(folder):
        return False
    lock = os.path.join(folder, _LOCK)
    if os.path.islink(lock):
        _remove(lock)
        say(f"compile cache {folder}: removed a link in place of its lock file")
    try:
        import filelock
    except ImportError:  # JAX then keeps no lock either (no size bound)
        filelock = None
    held = filelock.FileLock(lock) if filelock is not None else None
    try:
        if held is not None:
            held.acquire(timeout=LOCK_WAIT_S)
    except filelock.Timeout:
        say(f"the compile cache {folder} is locked by another process (more than "
            f"{LOCK_WAIT_S:g} s); compiling without it for this run")
        return False
    except OSError:
        return False
    try:
        manifest = _load_manifest(folder)
        removed = _scan(folder, manifest)
        _save_manifest(folder, manifest)
    except OSError:
        return False
    finally:
        if held is not None:
            held.release()
    done = [f"{n} {what}" for what, n in removed.items() if n]
    if done:
        say(f"compile cache {folder}: removed {', '.join(done)} (jghks never follows links "
            "there and keeps only entries that match what was written)")
    _ACTIVE.setdefault(folder, time.time_ns())
    return True


def record(folder: str) -> None:
    """After a run: check and record the entries JAX wrote (:data:`MANIFEST`), so that a later
    change to their bytes is found by the next :func:`prepare`."""
    try:
        import filelock

        with filelock.FileLock(os.path.join(folder, _LOCK), timeout=LOCK_WAIT_S):
            manifest = _load_manifest(folder)
            _scan(folder, manifest)
            _save_manifest(folder, manifest)
    except Exception:  # noqa: BLE001 - best effort at exit: the next prepare checks again
        pass


def forget_used(folder: str | None = None) -> list[str]:
    """After an error in a run whose programs came from a cache folder prepared in this
    process (an entry's ``-atime`` is newer than :func:`prepare`): remove every entry of that
    folder, since a wrong one may be among them (two swapped entries: the second is loaded only
    by a later run), so that the next run compiles afresh. Returns the folders cleared."""
    folders = []
    for path, since in list(_ACTIVE.items()):
        if folder is not None and path != folder:
            continue
        try:
            with os.scandir(path) as it:
                entries = [e for e in it if e.is_file(follow_symlinks=False)]
            used = any(e.name.endswith(_ATIME) and e.stat(follow_symlinks=False).st_mtime_ns
                       >= since for e in entries)
        except OSError:
            continue
        if used:
            for entry in entries:
                if entry.name.endswith((_ATIME, _CACHE)) or entry.name == MANIFEST:
                    _remove(entry.path)
            folders.append(path)
    return folders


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
    if folder is None:
        return None
    import atexit

    import jax

    if jax.config.jax_compilation_cache_dir != folder:
        if not prepare(folder):
            return None
        atexit.register(record, folder)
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

    Returns the folder in use (None, with a :class:`CompileCacheWarning`, when the folder is a
    link or another process holds its lock: see :func:`prepare`). Call it once, before the first computation: JAX opens its cache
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
    if not os.path.islink(folder) and not usable(folder):
        raise OSError(f"enable_compile_cache: the folder {folder} cannot be created or written")
    return use(folder)
