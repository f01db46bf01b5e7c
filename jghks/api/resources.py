"""Memory: an up-front estimate of what :func:`jghks.compute_signatures` needs, and what the
machine has, so that a too-large request is refused with numbers instead of being killed.

The estimate is the larger of two stages (a refusal can be overridden with ``memory_limit=``;
an out-of-memory kill cannot be caught):

- the solves: dense ones (n <= DENSE_MAX) hold the two matrices and LAPACK's workspace, 4 n^2
  doubles; sparse ones a fixed part and a part per eigenpair for each vertex and edge
  (:data:`SPARSE_FIXED`, :data:`SPARSE_PER_PAIR`, fitted to measured peaks at scale);
- the signatures (float64): the eigenvectors, the padded inputs, one call of the program on a
  block of time scales and a block of faces, the primary arrays of :class:`jghks.Signatures`
  and one float32 copy at a time for the file.

Each is multiplied by :data:`SAFETY` for temporaries. ``experiments/bench_scale.py --compute``
prints the estimate beside the measured peak of ``compute_signatures`` and its ``.npz``.
"""

from __future__ import annotations

import os

import numpy as np

from .._jax import x64
from ..bridge.batching import ARRAYS_PER_TIME, time_block
from ..bridge.padding import Buckets
from ..kernels.signatures import DEFAULT_CHUNK
from ..spectra.solvers import DENSE_MAX  # below it, a dense solve

#: Headroom for temporaries: with it the estimate was 1.13, 1.10, 0.98 and 1.18 times the
#: measured growth of ``compute_signatures`` and its ``.npz`` (1.03, 2.88, 9.63 and 11.71 GiB)
#: at 41k, 164k and 655k vertices (icospheres) and 1M (a torus): experiments/bench_scale.py
#: --compute, k = 100, 100 time scales.
SAFETY = 1.1
#: What the first signature computation of a process allocates whatever the mesh: the JAX CPU
#: runtime and the compiled programs (measured: 0.10 GiB of peak-RSS growth for a 42-vertex
#: icosphere and for 1000 disjoint triangles alike; jax 0.10, this 2-core machine).
RUNTIME_BYTES = 0.125 * 2**30


#: Bytes per unknown (vertex + edge) that the sparse solves of both spectra hold at their peak,
#: their eigenvectors included: a part for the factorizations and the counts, and a part per
#: eigenpair for the Lanczos bases and the eigenvectors. Fitted to the peak RSS growth of
#: ``spectra01`` (k = 100; experiments/bench_scale.py) on the 164k-vertex icosphere and the
#: 1M-vertex torus: 1.7 and 11.8 GiB, 2.8 and 3.2 kB per unknown (the peak: the co-exact
#: Lanczos iteration beside the Delta0 solve's result).
SPARSE_FIXED, SPARSE_PER_PAIR = 1150.0, 20.0


def _dense_bytes(n: int) -> float:
    """A dense solve (n <= DENSE_MAX): the two matrices and LAPACK's workspace."""
    return 4.0 * n * n * 8.0


def _spectra_bytes(n_verts: int, n_edges: int, k: int) -> float:
    if n_edges <= DENSE_MAX:
        return _dense_bytes(n_verts) + _dense_bytes(n_edges)
    return (n_verts + n_edges) * (SPARSE_FIXED + SPARSE_PER_PAIR * k)


def estimate_bytes(n_verts: int, n_edges: int, n_faces: int, k: int, n_times: int,
                   chunk: int | None = DEFAULT_CHUNK, buckets: Buckets = Buckets()) -> float:
    """Bytes that :func:`jghks.compute_signatures` is expected to need at its peak, beyond what
    the process holds already: the larger of the solves (their eigenvectors included) and the
    signature stage (the solves' factorizations and bases are freed before the kernels run;
    their eigenvectors are kept), times :data:`SAFETY`, plus the JAX runtime
    (:data:`RUNTIME_BYTES`).

    The signature stage, in float64: the spectra on the host and padded to the bucket, the face
    geometry and vertex slots, one program call's arrays (its time scales in blocks of at most
    ``TIME_BLOCK_BYTES``, :func:`jghks.bridge.batching.time_block`; its faces in blocks of
    ``chunk``), the primary arrays of the result and one float32 copy at a time for the file."""
    spectra = _spectra_bytes(n_verts, n_edges, k)
    v, e, f = buckets.shape(n_verts, n_edges, n_faces)
    kept = (n_verts + n_edges) * k * 8.0  # the eigenvectors
    inputs = (v + e) * k * 8.0 + (f * 40 + (v + buckets.extra(f)) * 17) * 8.0
    with x64():  # the float64 program's block, whatever JAX's default type here
        block = time_block((v, e, f), n_times, np.float64)
    # one call's (t, f) and (t, v) arrays, and one block of faces: its edges' rows, Whitney
    # vectors and products (the GHKS is streamed, jghks.kernels.signatures.ghks_normalized)
    program = block * ARRAYS_PER_TIME * (v + f) * 8.0 + (6 * k + 7 * block) * min(
        chunk or f, f) * 8.0
    # the float64 result (views of the padded program outputs) and, as the file is written,
    # one array's float32 copy at a time (jghks.files.contents.write_npz)
    outputs = n_times * (2 * f + v) * 8.0 + n_times * max(n_faces, n_verts) * 4.0
    kernels = kept + inputs + program + outputs
    return SAFETY * max(spectra, kernels) + RUNTIME_BYTES


def available_bytes() -> int | None:
    """Memory this process may still use: MemAvailable from /proc/meminfo, capped by a cgroup
    (container) limit when there is one; None where neither can be read."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = None
    for limit_file, used_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                  ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                   "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_file) as fh:
                text = fh.read().strip()
            if text == "max":
                continue
            limit = int(text)
            with open(used_file) as fh:
                used = int(fh.read().strip())
            if limit < 1 << 60:  # cgroup v1 writes a huge number for "no limit"
                room = max(limit - used, 0)
                avail = room if avail is None else min(avail, room)
        except (OSError, ValueError):
            continue
    return avail


def gib(x: float) -> str:
    return f"{x / 2**30:.2f} GiB"


def check_fits(n_verts: int, n_edges: int, n_faces: int, k: int, n_times: int, *,
               chunk: int | None = DEFAULT_CHUNK, limit: float | None = None,
               name: str = "mesh") -> float:
    """Refuse (ValueError, with the estimate and the memory available) when the computation
    would not fit; return the estimate otherwise. ``limit`` (bytes) overrides the machine's
    available memory; ``limit=float('inf')`` disables the check."""
    if limit is not None and not (isinstance(limit, (int, float)) and limit > 0):
        raise ValueError(f"memory_limit must be a number of bytes > 0 (inf: no check), got "
                         f"{limit!r}")  # nan or a negative limit is refused, not ignored
    need = estimate_bytes(n_verts, n_edges, n_faces, k, n_times, chunk)
    have = available_bytes() if limit is None else limit
    if have is not None and need > have:
        raise ValueError(
            f"{name}: k={k} with {n_times} time scales on {n_verts} vertices / {n_faces} faces "
            f"needs about {gib(need)} but "
            + (f"{gib(have)} is available" if limit is None else
               f"the memory limit given is {gib(have)} (memory_limit= / --memory-limit)")
            + "; lower k or the number of time scales, or simplify the mesh"
            + (" (memory_limit= / --memory-limit overrides)." if limit is None else ".")
        )
    return need
