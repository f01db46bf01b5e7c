"""Memory: an up-front estimate of what :func:`jghks.compute_signatures` needs, and what the
machine has, so that a too-large request is refused with numbers instead of being killed.

The estimate is the larger of two stages (a refusal can be overridden with ``memory_limit=``;
an out-of-memory kill cannot be caught):

- the solves: dense ones (n <= DENSE_MAX) hold the two matrices and LAPACK's workspace, 4 n^2
  doubles; sparse ones a fixed part and a part per eigenpair for each vertex and edge
  (:data:`SPARSE_FIXED`, :data:`SPARSE_PER_PAIR`, fitted to measured peaks at scale);
- the signatures (float64): the eigenvectors, the padded inputs, the Whitney vectors, one call
  of the program on a block of time scales, the primary arrays of :class:`jghks.Signatures` and
  their float32 copies for the file.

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

#: Headroom for temporaries: with it the estimate was 1.39, 1.17 and 1.04 times the measured
#: growth of ``compute_signatures`` and its ``.npz`` at 41k, 164k and 655k vertices
#: (experiments/bench_scale.py --compute; k = 100, 100 time scales).
SAFETY = 1.15
#: What the first signature computation of a process allocates whatever the mesh: the JAX CPU
#: runtime and the compiled programs (measured: 0.10 GiB of peak-RSS growth for a 42-vertex
#: icosphere and for 1000 disjoint triangles alike; jax 0.10, this 2-core machine).
RUNTIME_BYTES = 0.125 * 2**30


#: Bytes per unknown (vertex + edge) that the sparse solves of both spectra hold at their peak:
#: a part for the factorizations and the counts, and a part per eigenpair for the Lanczos bases
#: and the eigenvectors. Fitted to the peak RSS after ``spectra01`` (k = 100) on the 164k- and
#: 655k-vertex icospheres of ``experiments/bench_scale.py``: 2.52 and 8.73 GiB, that is 3.4 kB
#: per unknown beyond the interpreter's 0.45 GiB.
SPARSE_FIXED, SPARSE_PER_PAIR = 1400.0, 20.0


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
    the process holds already: the larger of the solves and the signature stage (the solves'
    factorizations and bases are freed before the kernels run; their eigenvectors are kept),
    times :data:`SAFETY`, plus the JAX runtime (:data:`RUNTIME_BYTES`).

    The signature stage, in float64: the spectra on the host and padded to the bucket, the face
    geometry and vertex slots, the Whitney vectors and their gather, one program call's arrays
    (its time scales in blocks of at most ``TIME_BLOCK_BYTES``, :func:`jghks.bridge.batching.
    time_block`), the primary arrays of the result and their float32 copies for the file."""
    spectra = _spectra_bytes(n_verts, n_edges, k)
    v, e, f = buckets.shape(n_verts, n_edges, n_faces)
    kept = (n_verts + n_edges) * k * 8.0  # the eigenvectors
    inputs = (v + e) * k * 8.0 + (f * 40 + (v + buckets.extra(f)) * 17) * 8.0
    vectors = k * f * 2 * 8.0 * 2  # the Whitney vectors and their gather
    with x64():  # the float64 program's block, whatever JAX's default type here
        block = time_block((v, e, f), n_times, np.float64)
    program = block * ARRAYS_PER_TIME * (v + f) * 8.0 + (3 * k + 7 * block) * min(
        chunk or f, f) * 8.0
    outputs = n_times * (2 * n_faces + n_verts) * (8.0 + 4.0)  # float64, and float32 copies
    kernels = kept + inputs + vectors + program + outputs
    return SAFETY * max(spectra + kept, kernels) + RUNTIME_BYTES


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
