"""Memory: an up-front estimate of what :func:`jghks.compute_signatures` needs, and what the
machine has, so that a too-large request is refused with numbers instead of being killed.

The estimate is meant to be somewhat on the high side (a refusal can be overridden with
``memory_limit=``; an out-of-memory kill cannot be caught):

- sparse factors: fill of a COLAMD / CHOLMOD factor of a surface mesh grows like n log2 n;
  measured SuperLU (L + U) nonzeros were 4.6 to 8.1 n log2 n on 0.8k-35k unknowns (spot, bob),
  taken as 8 n log2 n at 12 bytes each (value and index), twice per pencil (the shifted factor
  and the inertia-count factorization), plus the grounded cotan matrix of the co-exact solve;
- dense solves (n <= DENSE_MAX): the two dense matrices and LAPACK's workspace, 4 n^2 doubles;
- Lanczos: 1.5 bases of ncv = 2 (k + margin) + 1 vectors, plus the eigenvectors kept;
- signatures: the primary (t, f) and (t, v) arrays of :class:`jghks.Signatures` in float64,
  padded and cut, the four invariants one derived key computes, the Whitney vectors, and the
  chunked kernel's (t, chunk * 4) blocks.

Everything is multiplied by 1.25 for temporaries. Against the measured peaks of the spectra in
``experiments/bench_eigensolvers.py --scaling`` (icospheres, k = 100: 0.91 GiB RSS at 41k
vertices; k = 300: 6.22 GiB at 164k, the interpreter included) this estimate with one time
scale gives 1.7 and 15.1 GiB: 1.9 to 2.4 times high, a margin that errs on the refusing side
(the solver has become leaner than the estimate assumes: the exact-sequence split computes
about half the Delta0 and co-exact pairs that it budgets for).
"""

from __future__ import annotations

import math
import os

from ..bridge.padding import Buckets
from ..kernels.signatures import DEFAULT_CHUNK
from ..spectra.solvers import DENSE_MAX  # below it, a dense solve

SAFETY = 1.25
#: What the first signature computation of a process allocates whatever the mesh: the JAX CPU
#: runtime and the compiled programs (measured: 0.10 GiB of peak-RSS growth for a 42-vertex
#: icosphere and for 1000 disjoint triangles alike; jax 0.10, this 2-core machine).
RUNTIME_BYTES = 0.125 * 2**30


def _factor_bytes(n: int) -> float:
    return 8.0 * n * max(math.log2(max(n, 2)), 1.0) * 12.0


def _solve_bytes(n: int, k: int) -> float:
    if n <= DENSE_MAX:
        return 4.0 * n * n * 8.0
    margin = max(8, k // 5)
    ncv = 2 * (k + margin) + 1
    return 2 * _factor_bytes(n) + 1.5 * n * ncv * 8.0 + n * (k + margin) * 8.0


def estimate_bytes(n_verts: int, n_edges: int, n_faces: int, k: int, n_times: int,
                   chunk: int | None = DEFAULT_CHUNK, buckets: Buckets = Buckets()) -> float:
    """Bytes that :func:`jghks.compute_signatures` is expected to need at its peak: the solves,
    then the kernels on inputs padded to ``buckets`` and their results cut to the real sizes,
    and the JAX runtime (:data:`RUNTIME_BYTES`)."""
    spectra = _solve_bytes(n_verts, k) + _solve_bytes(n_edges, k) + _factor_bytes(n_verts)
    v, e, f = buckets.shape(n_verts, n_edges, n_faces)
    inputs = (v + e) * k * 8.0 + (f * 40 + (v + buckets.extra(f)) * 17) * 8.0  # padded
    # spectra, face geometry and vertex slots
    # the program's primary arrays (jghks.Signatures: 2 per face, 1 per vertex), padded and
    # on the host, and the 4 invariants that one derived key computes at a time
    per_face_outputs = (2 * (f + n_faces) + 4 * n_faces) * n_times * 8.0
    per_vertex_outputs = ((v + n_verts) + 4 * n_verts) * n_times * 8.0
    vectors = k * f * 2 * 8.0 * 2  # the Whitney vectors and their gather
    block = (3 * k + 7 * n_times) * min(chunk or f, f) * 8.0
    kernels = inputs + per_face_outputs + per_vertex_outputs + vectors + block
    return SAFETY * (spectra + kernels + n_edges * k * 8.0) + RUNTIME_BYTES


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
