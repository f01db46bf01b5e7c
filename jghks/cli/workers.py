"""The worker side of ``jghks batch``: one mesh per job (:func:`run_job`), run by local spawned
processes (:func:`local_results`) or on a Dask cluster (:func:`dask_results`).

Each worker writes the entry of the mesh it computed; only records travel back to the main
process (:mod:`jghks.cli.batch`), which alone writes the index.
"""

from __future__ import annotations

import json
import os
import time
import uuid
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np

from .._version import __version__
from . import compile_cache
from ..files import contents as results
from ..files import store as st

#: XLA flag that keeps XLA's CPU kernels (the signature products) on one thread.
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false"


def init_worker(threads: int, parent: int | None = None) -> None:
    """Start-up of a local worker process: end with ``parent`` (the pid of the process that
    started the pool; :func:`_die_with_parent`), and keep to ``threads`` BLAS/OpenMP/XLA threads.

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
    _die_with_parent(os.getppid() if parent is None else parent)
    from threadpoolctl import threadpool_limits

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    # and the eigensolver's independent parts one after the other
    # (jghks.spectra.solvers.default_threads)
    os.environ["JGHKS_SOLVER_THREADS"] = "2" if threads >= 2 else "1"
    flags = os.environ.get("XLA_FLAGS", "")
    if threads == 1 and "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {XLA_ONE_THREAD}".strip()
    threadpool_limits(threads)


def _die_with_parent(parent: int, every: float = 0.5) -> None:
    """A worker ends when its parent dies (SIGKILL of the main process included: an orphaned
    worker would go on writing entries without the lock, then sit idle forever): at once
    on Linux (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), elsewhere within ``every`` seconds (a
    daemon thread that sees the parent pid change). Nothing of a half-done job is written;
    its temporary is removed by the next run.

    ``parent`` comes from the parent itself: a parent killed while this process was still
    starting (importing what unpickles the initializer, seconds) has already been replaced by
    init or a subreaper, and ``os.getppid()`` here would take that one for the parent."""
    import threading

    try:  # Linux: the kernel kills this process the moment its parent dies
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # it died before that took effect
        os._exit(1)

    def watch():  # elsewhere (and as a second line): poll
        while True:
            time.sleep(every)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="jghks-parent-watch").start()


@dataclass(frozen=True)
class Job:
    """One mesh to compute (picklable: sent to a worker process or a Dask worker)."""

    name: str
    source: str
    store: str
    options: dict
    file_sha256: str
    threads: int = 1
    compile_cache: str | None = None  # JAX's persistent compilation cache folder, or None
    prepare: dict | None = None  # {"repair", "largest_component", "float64"}: bools

    @property
    def keyed_options(self) -> dict:
        """What the cache key is made of: the options, and the preparation where there is one."""
        return st.keyed_options(self.options, self.prepare or {})


#: Folder of the store that holds JAX's persistent compilation cache (``jghks batch``).
COMPILE_CACHE = compile_cache.STORE_FOLDER


def run_job(job: Job) -> dict:
    """Compute one mesh and write its entry; never raises for a bad mesh: returns the record
    (``status`` done, skipped or failed, ``error``, ``remembered`` for failures that a re-run
    would repeat: input and solver errors)."""
    from threadpoolctl import threadpool_limits

    from ..mesh import largest_component, load_mesh
    from ..spectra import SolverError
    from ..api.compute import compute_signatures, mesh_hash

    t = time.perf_counter()
    record = {"source": job.source, "file_sha256": job.file_sha256, "version": __version__,
              "options_key": st.options_key(job.keyed_options)}
    try:  # BLAS limit also where no init_worker ran (Dask), restored afterwards (workers=0)
        with warnings.catch_warnings(record=True) as caught, threadpool_limits(job.threads):
            warnings.simplefilter("always")
            prepare = job.prepare or {}
            mesh = load_mesh(job.source, repair=prepare.get("repair", False))
            if prepare.get("largest_component"):
                mesh = largest_component(mesh)
            mesh_sha = mesh_hash(mesh)
            key = st.cache_key(mesh_sha, job.keyed_options, __version__)
            record.update(key=key, mesh_sha256=mesh_sha, n_verts=mesh.n_verts,
                          n_faces=mesh.n_faces)
            path = st.entry_path(job.store, job.name)
            compile_cache.use(job.compile_cache)
            if st.entry_key(path) == key:  # same content under a new file, or index lost
                return {**record, "status": "skipped", "seconds": 0.0,
                        "entry_sha256": st.file_sha256(path)}
            result = compute_signatures(mesh, **job.options)
            meta = result.info | {"batch": {"key": key, "name": job.name, "source": job.source,
                                            "file_sha256": job.file_sha256}}
            result = result.replace(metadata=json.dumps(meta, default=str))
            dtype = np.float64 if prepare.get("float64") else np.float32
            written = st.write_entry(job.store, job.name,
                                     results.compact_items(result, results.PRIMARY, dtype))
            record["entry_sha256"] = st.file_sha256(written)  # verified on skip and on load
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


def local_results(jobs, workers: int, threads: int):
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
                                   initargs=(threads, os.getpid()))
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


def require_distributed():
    """dask.distributed, or an ImportError that says how to install it (an optional extra)."""
    try:
        import distributed
    except ImportError:
        raise ImportError("--scheduler needs dask's distributed scheduler, which is not "
                          "installed: pip install 'jghks[dask]'") from None
    return distributed


#: Seconds to wait for a Dask scheduler to answer (``run_batch(connect_timeout=)``).
CONNECT_TIMEOUT = 10.0


def connect(scheduler, timeout: float = CONNECT_TIMEOUT):
    """A ``distributed.Client`` for an address (or the client given), within ``timeout``
    seconds or a ValueError that says what was found there: nothing listening, or something
    that accepts connections but does not answer as a Dask scheduler (an HTTP server, a silent
    port, where ``Client(timeout=)`` alone waits forever)."""
    import threading

    distributed = require_distributed()
    if not isinstance(scheduler, str):
        return scheduler
    hint = ("start one (`dask scheduler`, then `dask worker ADDRESS`) or fix --scheduler")
    listening = _probe(scheduler, timeout, hint)
    result: dict = {}

    def attempt():  # in a daemon thread: a handshake that never ends cannot hold the exit
        try:
            result["client"] = distributed.Client(scheduler, timeout=timeout)
        except BaseException as exc:  # noqa: BLE001 - reported below
            result["error"] = exc

    thread = threading.Thread(target=attempt, daemon=True, name="jghks-connect")
    thread.start()
    thread.join(timeout + 2.0)
    if thread.is_alive():
        raise ValueError(f"{scheduler}: something accepts connections there but did not answer "
                         f"as a Dask scheduler within {timeout + 2.0:.0f} s (another kind of "
                         f"server, or a silent port); {hint}")
    exc = result.get("error")
    if exc is not None:
        msg = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        if listening:  # garbage read as Dask's frames gives e.g. MemoryError: say what it is
            raise ValueError(f"{scheduler}: something listens there but its answer is not "
                             f"Dask's protocol ({msg[:200]}); it is not a Dask scheduler, {hint}"
                             ) from None
        raise ValueError(f"cannot reach a Dask scheduler at {scheduler} ({msg}); {hint}"
                         ) from None
    return result["client"]


def _probe(address: str, timeout: float, hint: str) -> bool:
    """A plain TCP connection first (for tcp:// addresses): nothing listening is said at once,
    without the Dask client's retries. True where something accepted the connection."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp" or parts.hostname is None or parts.port is None:
        return False  # other transports: the client reports
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=timeout).close()
    except OSError as exc:
        raise ValueError(f"cannot reach a Dask scheduler at {address} (nothing answers: "
                         f"{exc.strerror or exc}); {hint}") from None
    return True


def dask_results(jobs, client):
    """Yield (job, record) as a Dask cluster finishes them."""
    distributed = require_distributed()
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
