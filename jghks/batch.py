"""Batch computation over many meshes: ``jghks batch INPUT... -o STORE``.

Every mesh found in the inputs is computed once, with the options of ``jghks compute``, by local
worker processes (default) or on a Dask cluster (``scheduler="tcp://host:8786"``), into a
:mod:`jghks.store` folder. Re-running skips every mesh whose entry holds the same cache key
(mesh content, options, library version); a failure is recorded with its message and the
others go on; the run can be killed at any moment and re-run.

The main process is the only writer of the index; each worker writes the entry of the mesh it
computed (large arrays never travel back), so with Dask the store must be on a file system the
workers share, as on the usual HPC clusters.
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import __version__, store as st

#: File types searched for in folders (what :func:`jghks.load_mesh` reads).
MESH_SUFFIXES = (".obj", ".off", ".ply", ".stl")

#: Exit statuses of ``jghks batch``.
EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 130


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
    for item in inputs:
        p = Path(item)
        if p.is_dir():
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


# ---------------------------------------------------------------------- worker side
#: XLA flag that keeps XLA's CPU kernels (the signature products) on one thread.
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false"


def init_worker(threads: int) -> None:
    """Start-up of a local worker process: keep it to ``threads`` BLAS/OpenMP/XLA threads.

    N workers each running BLAS and XLA thread pools as wide as the machine oversubscribe it
    N-fold (on 2 shared cores, a second BLAS thread made solves several times slower). The
    environment variables reach libraries that read them when loaded and any subprocess;
    threadpoolctl caps the BLAS pools numpy/scipy already started (the worker imported them to
    unpickle this function); XLA reads XLA_FLAGS when its CPU backend starts, at the first JAX
    computation rather than at import, so setting it here, before any job, takes effect.
    Dask workers get the same from the cluster: its nannies set OMP/MKL/OPENBLAS_NUM_THREADS=1
    by default (``distributed.nanny.pre-spawn-environ``); pass XLA_FLAGS in the workers'
    environment (``LocalCluster(env=...)``, or exported before ``dask worker``).
    """
    from threadpoolctl import threadpool_limits

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    # and the eigensolver's two parts one after the other (spectra.default_threads)
    os.environ["JGHKS_SOLVER_THREADS"] = "2" if threads >= 2 else "1"
    flags = os.environ.get("XLA_FLAGS", "")
    if threads == 1 and "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {XLA_ONE_THREAD}".strip()
    threadpool_limits(threads)


@dataclass(frozen=True)
class Job:
    """One mesh to compute (picklable: sent to a worker process or a Dask worker)."""

    name: str
    source: str
    store: str
    options: dict
    file_sha256: str
    threads: int = 1


def run_job(job: Job) -> dict:
    """Compute one mesh and write its entry; never raises for a bad mesh: returns the record
    (``status`` done, skipped or failed, ``error``, ``remembered`` for failures that a re-run
    would repeat: input and solver errors)."""
    from threadpoolctl import threadpool_limits

    from .mesh import load_mesh
    from .pipeline import compute_signatures, mesh_hash
    from .spectra import SolverError

    t = time.perf_counter()
    record = {"source": job.source, "file_sha256": job.file_sha256, "version": __version__,
              "options_key": st.options_key(job.options)}
    try:  # BLAS limit also where no init_worker ran (Dask), restored afterwards (workers=0)
        with warnings.catch_warnings(record=True) as caught, threadpool_limits(job.threads):
            warnings.simplefilter("always")
            mesh = load_mesh(job.source)
            mesh_sha = mesh_hash(mesh)
            key = st.cache_key(mesh_sha, job.options, __version__)
            record.update(key=key, mesh_sha256=mesh_sha, n_verts=mesh.n_verts,
                          n_faces=mesh.n_faces)
            path = st.entry_path(job.store, job.name)
            if st.entry_key(path) == key:  # same content under a new file, or index lost
                return {**record, "status": "skipped", "seconds": 0.0}
            result = compute_signatures(mesh, **job.options)
            meta = json.loads(str(result["metadata"]))
            meta["batch"] = {"key": key, "name": job.name, "source": job.source,
                             "file_sha256": job.file_sha256}
            result["metadata"] = np.array(json.dumps(meta, default=str))
            st.write_entry(job.store, job.name, result)
        record["warnings"] = sorted({str(w.message) for w in caught})
        return {**record, "status": "done", "seconds": time.perf_counter() - t}
    except Exception as exc:  # noqa: BLE001 - one bad mesh must not stop the batch
        msg = " ".join(str(exc).split()) or type(exc).__name__
        return {**record, "status": "failed", "seconds": time.perf_counter() - t,
                "error": f"{type(exc).__name__}: {msg}",
                "remembered": isinstance(exc, (ValueError, SolverError))}


# ---------------------------------------------------------------------- executors
#: Pool breaks a mesh may be in flight for before it is reported as failed (not remembered).
MAX_CRASHES = 2


def _local_results(jobs, workers: int, threads: int):
    """Yield (job, record) as local worker processes finish them (spawned, not forked: a forked
    JAX runtime can deadlock).

    A worker that dies (out of memory, killed) breaks the whole pool: then a fresh pool takes the
    unfinished jobs. The executor hands jobs out in order, at most ``workers + 1`` at a time, so
    the first ``workers + 1`` unfinished ones are the suspects; a job suspected ``MAX_CRASHES``
    times is reported as failed (not remembered: a re-run retries it) and the others go on.
    """
    import multiprocessing

    if workers == 0:  # in this process: for debugging
        for job in jobs:
            yield job, run_job(job)
        return
    ctx = multiprocessing.get_context("spawn")
    crashes: dict[str, int] = {}
    pending = list(jobs)
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=init_worker,
                                   initargs=(threads,))
        try:
            futures = {pool.submit(run_job, job): job for job in pending}
            finished, broken = set(), False
            for fut in as_completed(futures):
                try:
                    record = fut.result()
                except BrokenProcessPool:
                    broken = True
                    continue
                finished.add(futures[fut].name)
                yield futures[fut], record
        except BaseException:
            # Ctrl-C or an error here: stop the workers now, or they would go on through the
            # jobs already queued to them after this process has saved the index (what a killed
            # worker was writing is a temporary file, removed by the next run)
            terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
            if terminate is not None:
                terminate()
            else:
                for proc in list((getattr(pool, "_processes", None) or {}).values()):
                    proc.terminate()
            raise
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
        pending = [job for job in pending if job.name not in finished] if broken else []
        for job in pending[:workers + 1]:
            crashes[job.name] = crashes.get(job.name, 0) + 1
        for job in [j for j in pending if crashes.get(j.name, 0) >= MAX_CRASHES]:
            pending.remove(job)
            yield job, {"status": "failed", "remembered": False,
                        "error": f"the worker process died {MAX_CRASHES} times while this mesh "
                                 "was being computed (out of memory?); re-run to retry"}


def _require_distributed():
    """dask.distributed, or an ImportError that says how to install it (an optional extra)."""
    try:
        import distributed
    except ImportError:
        raise ImportError("--scheduler needs dask's distributed scheduler, which is not "
                          "installed: pip install 'jghks[dask]'") from None
    return distributed


def _connect(scheduler):
    """A ``distributed.Client`` for an address (or the client given)."""
    distributed = _require_distributed()
    if not isinstance(scheduler, str):
        return scheduler
    try:
        return distributed.Client(scheduler)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"cannot reach a Dask scheduler at {scheduler} ({exc}); start one "
                         "(`dask scheduler`, then `dask worker ADDRESS`) or fix "
                         "--scheduler") from None


def _dask_results(jobs, client):
    """Yield (job, record) as a Dask cluster finishes them."""
    distributed = _require_distributed()
    run = uuid.uuid4().hex[:8]  # task keys unique to this run: a key the scheduler still
    # remembers from an earlier run would hand back that run's result
    futures = []
    try:
        futures = [client.submit(run_job, job, pure=False, key=f"jghks-{run}-{i}-{job.name}")
                   for i, job in enumerate(jobs)]
        by_key = {f.key: job for f, job in zip(futures, jobs)}
        for fut in distributed.as_completed(futures):
            job = by_key[fut.key]
            try:
                yield job, fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: retried next run
                yield job, {"status": "failed", "remembered": False,
                            "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
            fut.release()
    except BaseException:
        client.cancel(futures)  # Ctrl-C: nothing left running on the cluster for this run
        raise


# ---------------------------------------------------------------------- the batch
def _lock(store: Path):
    """An exclusive lock on the store for this run (released by the OS even on SIGKILL).
    POSIX only: where there is no ``fcntl`` (Windows) the store is not locked."""
    f = open(store / ".lock", "w")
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


def run_batch(inputs, store, *, k: int = 100, times=100, bc0: str = "neumann",
              bc1: str = "absolute", hodge0: str = "auto", stiffness_star1: str = "whitney",
              workers: int = 2, scheduler=None, threads: int = 1, retry_failed: bool = False,
              progress: bool = True) -> BatchReport:
    """Compute spectra and signatures of every mesh in ``inputs`` (files or folders) into the
    store folder ``store`` (created if needed), with the options of
    :func:`jghks.compute_signatures` (``times`` is its ``ts``).

    ``workers`` local processes (0: in this process) unless ``scheduler`` is given: a Dask
    scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``. ``threads``: BLAS and
    XLA threads per worker. Entries already computed with the same mesh content, options and
    jghks version are skipped; failures due to the input or the solver are remembered and
    reported again without recomputing unless ``retry_failed``. Returns a :class:`BatchReport`;
    an interrupt (Ctrl-C) saves the index and raises :class:`BatchInterrupted` (a
    ``KeyboardInterrupt`` carrying the report); a re-run resumes.
    """
    t_start = time.perf_counter()
    options = {"k": int(k),
               "ts": int(times) if np.ndim(times) == 0 else [float(x) for x in np.ravel(times)],
               "bc0": bc0, "bc1": bc1, "hodge0": hodge0, "stiffness_star1": stiffness_star1}
    meshes = find_meshes(inputs)
    if scheduler is not None:
        _require_distributed()  # before any work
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
        opt_key = st.options_key(options)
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
            if same and old.get("status") == "done" and \
                    st.entry_key(st.entry_path(store, name)) == old.get("key"):
                report.skipped.append(name)
            elif same and old.get("status") == "failed" and old.get("remembered") \
                    and not retry_failed:
                report.failed[name] = old["error"] + " (recorded earlier; --retry-failed)"
            else:
                jobs.append(Job(name, str(path.resolve()), str(store.resolve()), options, fsha,
                                threads))
        if scheduler is not None and jobs:
            client = _connect(scheduler)  # before the progress bar: a wrong address says so
            try:
                _drain(_dask_results(jobs, client), jobs, records, report, store, index,
                       progress)
            finally:
                if client is not scheduler:
                    client.close()
        else:
            _drain(_local_results(jobs, workers, threads), jobs, records, report, store, index,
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
                   "options_key": st.options_key(job.options), "version": __version__, **rec,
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
def add_parser(sub, add_operator_options, parse_times) -> None:
    """The ``jghks batch`` sub-command (called by :func:`jghks.cli.build_parser`)."""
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
    p.add_argument("--times", type=parse_times, default=100,
                   help="number of time scales or a comma-separated list (default 100)")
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
    p.set_defaults(run=_cmd_batch)


def _cmd_batch(args) -> int:
    if args.workers < 0 or args.threads < 1:
        raise ValueError("--workers must be >= 0 and --threads >= 1")
    try:
        report = run_batch(
            args.inputs, args.output, k=args.k, times=args.times, bc0=args.bc0, bc1=args.bc1,
            hodge0=args.hodge0, stiffness_star1=args.stiffness_star1, workers=args.workers,
            scheduler=args.scheduler, threads=args.threads, retry_failed=args.retry_failed,
            progress=not args.no_progress)
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    except BatchInterrupted as exc:
        report = exc.report
    print(report.summary(), file=sys.stderr)
    return report.exit_status
