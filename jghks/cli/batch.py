"""Batch computation over many meshes: ``jghks batch INPUT... -o STORE``.

Every mesh found in the inputs is computed once, with the options of ``jghks compute``, by local
worker processes (default) or on a Dask cluster (``scheduler="tcp://host:8786"``), into a
:mod:`jghks.files.store` folder. Re-running skips every mesh whose entry holds the same cache key
(mesh content, options, library version); a failure is recorded with its message and the
others go on; the run can be killed at any moment and re-run.

The main process is the only writer of the index; each worker writes the entry of the mesh it
computed (large arrays never travel back), so with Dask the store must be on a file system the
workers share, as on the usual HPC clusters.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .._version import __version__
from ..options import DEFAULT_HODGE0
from ..files import store as st
from .messages import cli_words
from .exits import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED
from .workers import (
    COMPILE_CACHE,
    CONNECT_TIMEOUT,
    Job,
    connect,
    dask_results,
    local_results,
    require_distributed,
)

#: File types searched for in folders (what :func:`jghks.load_mesh` reads).
MESH_SUFFIXES = (".obj", ".off", ".ply", ".stl")


@dataclass
class BatchReport:
    """What a batch run did; ``failed`` maps names to their error messages."""

    store: str
    done: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    seconds: float = 0.0
    interrupted: bool = False
    warned: list[str] = field(default_factory=list)  # computed with warnings (see the index)

    @property
    def exit_status(self) -> int:
        if self.interrupted:
            return EXIT_INTERRUPTED
        return EXIT_FAILED if self.failed else EXIT_OK

    def summary(self) -> str:
        n = len(self.done)
        rate = f", {60 * n / self.seconds:.1f} meshes/min" if n and self.seconds > 0 else ""
        lines = [f"batch: {n} done, {len(self.skipped)} skipped, {len(self.failed)} failed in "
                 f"{self.seconds:.1f} s{rate}{' (interrupted)' if self.interrupted else ''}"
                 f" -> {self.store}"]
        if self.warned:
            lines.append(f"  {len(self.warned)} computed with warnings (e.g. the mixed-star "
                         "fallback): see 'warnings' in index.json")
        lines += [f"  failed {name}: {msg}" for name, msg in sorted(self.failed.items())]
        return "\n".join(lines)


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_batch`; ``.report`` says what was finished (and saved)."""

    def __init__(self, report: BatchReport):
        super().__init__("batch interrupted")
        self.report = report


# ---------------------------------------------------------------------- inputs
def find_meshes(inputs) -> list[tuple[str, Path]]:
    """(name, path) of every mesh in the given files and folders (folders searched recursively,
    hidden files skipped), sorted by name. A file's name is its stem; in a folder, its path
    relative to that folder without the suffix (``sub/cat0``)."""
    found: dict[str, Path] = {}
    if isinstance(inputs, (str, bytes, os.PathLike)):  # one path, not its characters
        inputs = [inputs]
    inputs = [os.fsdecode(item) if isinstance(item, bytes) else item for item in inputs]
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            _warn_symlinked_folders(p)
            files = sorted(f for f in p.rglob("*") if f.is_file()
                           and f.suffix.lower() in MESH_SUFFIXES
                           and not any(part.startswith(".") for part in f.relative_to(p).parts))
            pairs = [(f.relative_to(p).with_suffix("").as_posix(), f) for f in files]
        elif p.is_file():
            pairs = [(p.stem, p)]
        else:
            raise ValueError(f"{item}: no such file or folder")
        for name, f in pairs:
            if name in found and found[name].resolve() != f.resolve():
                raise ValueError(f"two meshes would share the entry name {name!r}: {found[name]} "
                                 f"and {f}; rename one or batch them into separate stores")
            found[name] = f
    if not found:
        raise ValueError(f"no mesh files ({', '.join(MESH_SUFFIXES)}) in "
                         f"{', '.join(map(str, inputs))}")
    return sorted(found.items())


def _warn_symlinked_folders(root: Path) -> None:
    """Warn about the linked sub-folders of an input folder: the search does not follow them
    (a link may lead back up, or out of the input), so their meshes are not in the batch."""
    for folder, dirs, _ in os.walk(root):
        for d in dirs:
            path = Path(folder) / d
            if path.is_symlink() and not d.startswith(".") and path.is_dir():
                warnings.warn(f"{path}: a linked folder, not followed: its meshes are not in the "
                              "batch (give it as an input of its own to include them)",
                              UserWarning, stacklevel=3)


# ---------------------------------------------------------------------- the batch
def _lock(store: Path):
    """An exclusive lock on the store for this run (released by the OS even on SIGKILL).
    POSIX only: where there is no ``fcntl`` (Windows) the store is not locked."""
    path = store / ".lock"
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)  # never through a link:
    try:  # mode "w" would truncate whatever a link there points at
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        raise ValueError(f"{path}: cannot open the store's lock file ({exc.strerror}); a "
                         "symbolic link or another file is in its place: remove it") from None
    f = os.fdopen(fd, "r+")
    try:
        import fcntl
    except ImportError:
        return f
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise ValueError(f"{store}: another `jghks batch` is writing this store; wait for it "
                         "or use another store") from None
    return f


def _remove_stale_temporaries(store: Path) -> None:
    # temporaries of a killed run (atomic_path names them .jghks-*); safe: we hold the lock
    for tmp in list(store.glob(".jghks-*")) + list((store / st.ENTRIES).rglob(".jghks-*")):
        tmp.unlink(missing_ok=True)


def run_batch(inputs, store, *, k: int = 100, ts=None, n_times: int = 100, bc0: str = "neumann",
              bc1: str = "absolute", hodge0: str = DEFAULT_HODGE0,
              hodge1_stiffness: str = "whitney", shared_times: bool = False,
              repair: bool = False, largest_component: bool = False, float64: bool = False,
              workers: int = 2, scheduler=None, threads: int = 1, retry_failed: bool = False,
              progress: bool = True, compile_cache: bool = True,
              connect_timeout: float = CONNECT_TIMEOUT) -> BatchReport:
    """Compute spectra and signatures of every mesh in ``inputs`` (files or folders) into the
    store folder ``store`` (created if needed), with the options of
    :func:`jghks.compute_signatures`; entries hold the primary arrays (float32, or float64 with
    ``float64``; :mod:`jghks.files.contents`), from which :func:`jghks.load_signatures` derives the
    rest. ``repair`` / ``largest_component``: each mesh is loaded with
    ``load_mesh(repair=True)`` / cut to its largest component first, as ``jghks compute
    --repair --largest-component`` does; the changes are kept in the entry's metadata and the
    flags are part of the cache key.

    ``workers`` local processes (0: in this process) unless ``scheduler`` is given: a Dask
    scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``. ``threads``: BLAS and
    XLA threads per worker. Entries already computed with the same mesh content, options and
    jghks version are skipped; failures due to the input or the solver are remembered and
    reported again without recomputing unless ``retry_failed``. Returns a :class:`BatchReport`;
    an interrupt (Ctrl-C) saves the index and raises :class:`BatchInterrupted` (a
    ``KeyboardInterrupt`` carrying the report); a re-run resumes.

    ``compile_cache``: the workers keep JAX's compiled programs in ``STORE/jax-cache``
    (:func:`jghks.cli.compile_cache.use`), so that meshes of one size bucket compile
    once for the whole store, across workers and re-runs. Not with ``workers=0``, which
    leaves this process's JAX configuration alone.
    """
    t_start = time.perf_counter()
    from ..api.compute import check_times

    ts, n_times = check_times(ts, n_times)
    options = {"k": int(k), "ts": None if ts is None else [float(x) for x in ts],
               "n_times": n_times,
               "bc0": bc0, "bc1": bc1, "hodge0": hodge0, "hodge1_stiffness": hodge1_stiffness,
               "shared_times": shared_times}
    for flag, value in (("shared_times", shared_times), ("repair", repair),
                        ("largest_component", largest_component), ("float64", float64)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{flag} must be True or False, got {value!r}")
    prepare = {"repair": bool(repair), "largest_component": bool(largest_component),
               "float64": bool(float64)}
    meshes = find_meshes(inputs)
    if scheduler is not None:
        require_distributed()  # before any work
    store = Path(store)
    if store.exists() and not store.is_dir():
        raise ValueError(f"{store}: exists and is not a folder; give a new or an existing "
                         "store folder")
    (store / st.ENTRIES).mkdir(parents=True, exist_ok=True)
    lock = _lock(store)
    report = BatchReport(store=str(store))
    try:
        _remove_stale_temporaries(store)
        index = st.read_index(store)
        records = index["entries"]
        opt_key = st.options_key(st.keyed_options(options, prepare))
        in_process = scheduler is None and workers == 0
        cache = (str((store / COMPILE_CACHE).resolve()) if compile_cache and not in_process
                 else None)
        jobs = []
        for name, path in meshes:
            try:
                fsha = st.file_sha256(path)
            except OSError as exc:
                report.failed[name] = f"{type(exc).__name__}: {exc}"
                continue
            old = records.get(name, {})
            same = (old.get("file_sha256") == fsha and old.get("options_key") == opt_key
                    and old.get("version") == __version__)
            entry = st.entry_path(store, name)
            intact = old.get("status") == "done" and st.entry_intact(entry, old)  # hashed once
            if same and intact:
                report.skipped.append(name)
            elif same and old.get("status") == "failed" and old.get("remembered") \
                    and not retry_failed:
                report.failed[name] = old["error"] + " (recorded earlier; --retry-failed)"
            else:
                if old.get("status") == "done" and old.get("entry_sha256") and entry.exists() \
                        and not intact:
                    entry.unlink()  # damaged or replaced: recomputed, never trusted (we hold
                    # the lock; a worker would otherwise skip it by its readable key)
                jobs.append(Job(name, str(path.resolve()), str(store.resolve()), options, fsha,
                                threads, cache, prepare))
        if scheduler is not None and jobs:
            client = connect(scheduler, connect_timeout)  # before the progress bar
            try:
                _drain(dask_results(jobs, client), jobs, records, report, store, index,
                       progress)
            finally:
                if client is not scheduler:
                    client.close()
        else:
            _drain(local_results(jobs, workers, threads), jobs, records, report, store, index,
                   progress)
    except KeyboardInterrupt:
        report.interrupted = True
        report.seconds = time.perf_counter() - t_start
        raise BatchInterrupted(report) from None
    finally:
        report.seconds = time.perf_counter() - t_start
        lock.close()
    return report


def _drain(results, jobs, records, report, store, index, progress) -> None:
    """Record results as they arrive, with a progress bar; the index is saved at most once a
    second while running (the entries are the truth; a re-run re-derives what the index lost)
    and always at the end, also on an interrupt."""
    bar = None
    if progress and jobs:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="mesh", file=sys.stderr, dynamic_ncols=True,
                   desc="jghks batch", postfix=_counts(report))
    last_save = time.monotonic()
    try:
        for job, rec in results:
            rec = {"source": job.source, "file_sha256": job.file_sha256,
                   "options_key": st.options_key(job.keyed_options), "version": __version__,
                   **rec,
                   "finished": datetime.now(timezone.utc).isoformat(timespec="seconds")}
            status = rec["status"]
            if status == "failed":
                report.failed[job.name] = rec["error"]
                if rec.get("remembered") or records.get(job.name, {}).get("status") != "done":
                    records[job.name] = rec
            else:
                (report.done if status == "done" else report.skipped).append(job.name)
                if rec.get("warnings"):
                    report.warned.append(job.name)
                rec["status"] = "done"
                if status == "skipped" and job.name in records and "seconds" in records[job.name]:
                    rec["seconds"] = records[job.name]["seconds"]
                records[job.name] = rec
            if bar is not None:
                bar.set_postfix_str(_counts(report), refresh=False)
                bar.update(1)
            if time.monotonic() - last_save > 1.0:
                st.write_index(store, index)
                last_save = time.monotonic()
    finally:
        if bar is not None:
            bar.close()
        st.write_index(store, index)


def _counts(report: BatchReport) -> str:
    return f"done={len(report.done)} skipped={len(report.skipped)} failed={len(report.failed)}"


# ---------------------------------------------------------------------- command line
def add_parser(sub, add_operator_options, add_input_options, add_time_options) -> None:
    """The ``jghks batch`` sub-command (called by :func:`jghks.cli.main.build_parser`)."""
    p = sub.add_parser(
        "batch", help="compute HKS and GHKS of many meshes into a store folder (cached, "
                      "resumable, parallel)",
        description="Compute every mesh in the given files and folders (searched recursively "
                    f"for {', '.join(MESH_SUFFIXES)}) with the options of `jghks compute`, into "
                    "STORE/entries/<name>.npz and STORE/index.json. Re-running skips meshes "
                    "already computed with the same content and options. Exit status: 0 all "
                    "done, 1 some meshes failed (the others are stored; see the summary), 2 usage "
                    "or store error, 130 interrupted (re-run to resume).")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="mesh files or folders")
    p.add_argument("-o", "--output", required=True, metavar="STORE", help="store folder")
    add_operator_options(p)
    add_input_options(p)
    p.add_argument("--shared-times", action="store_true",
                   help="the HKS on the GHKS's time scales (default: its own, from Delta0)")
    p.add_argument("--float64", action="store_true",
                   help="entries' big arrays in float64 (default float32)")
    add_time_options(p)
    p.add_argument("--workers", type=int, default=2,
                   help="local worker processes (default 2; 0 = in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786): run on that cluster instead "
                        "(the store must be on a file system its workers share)")
    p.add_argument("--threads", type=int, default=1,
                   help="BLAS/XLA threads per worker (default 1)")
    p.add_argument("--retry-failed", action="store_true",
                   help="recompute meshes whose failure was recorded by an earlier run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-compile-cache", action="store_true",
                   help=f"do not keep the workers' compiled JAX programs in STORE/{COMPILE_CACHE}")
    p.set_defaults(run=_cmd_batch)


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _cmd_batch(args) -> int:
    import signal
    import threading

    if args.workers < 0 or args.threads < 1:
        raise ValueError("--workers must be >= 0 and --threads >= 1")
    # SIGTERM (a scheduler's kill, `kill PID`) is handled like Ctrl-C: workers stopped, index
    # saved, summary printed, exit 143 (not an instant death that leaves workers computing)
    previous = (signal.signal(signal.SIGTERM, _on_sigterm)
                if threading.current_thread() is threading.main_thread() else None)
    terminated = False
    try:
        report = run_batch(
            args.inputs, args.output, k=args.k, ts=args.ts, n_times=args.times, bc0=args.bc0,
            bc1=args.bc1,
            hodge0=args.hodge0, hodge1_stiffness=args.hodge1_stiffness,
            shared_times=args.shared_times, repair=args.repair,
            largest_component=args.largest_component, float64=args.float64,
            workers=args.workers,
            scheduler=args.scheduler, threads=args.threads, retry_failed=args.retry_failed,
            progress=not args.no_progress, compile_cache=not args.no_compile_cache)
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    except BatchInterrupted as exc:
        report = exc.report
        terminated = isinstance(exc.__context__, _Terminated)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print(cli_words(report.summary()), file=sys.stderr)  # --repair, not repair=True
    return EXIT_TERMINATED if terminated else report.exit_status
