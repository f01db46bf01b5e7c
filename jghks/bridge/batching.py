"""A mesh's spectra and geometry padded to its size bucket (:class:`jghks.Buckets`) and run
through the one per-mesh program :func:`jghks.all_signatures`, compiled once per bucket and
dtype (what :func:`jghks.compute_signatures` and :func:`jghks.signatures_batch` do)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from ..kernels import program
from ..kernels.frames import FaceGeometry
from ..kernels.result import TIME_FIELDS, Signatures
from ..kernels.signatures import DEFAULT_CHUNK, time_scales_rule
from ..mesh import Mesh
from ..mesh.container import takes_mesh
from ..spectra import Spectrum
from .geometry import SLOT_WIDTH, face_geometry, host_dtype, n_extra_slots
from .padding import Buckets, pad_spectrum


class Padded(NamedTuple):
    """One mesh's inputs padded to its bucket (a pytree: stack several with
    ``jax.tree_util.tree_map(lambda *x: jnp.stack(x), *items)``), and its real sizes."""

    spec0: Spectrum
    spec1: Spectrum
    geometry: FaceGeometry
    n_verts: int
    n_faces: int


@takes_mesh
def pad_inputs(mesh: Mesh, spec0: Spectrum, spec1: Spectrum, *, k: int | None = None,
               buckets: Buckets = Buckets(), dtype=None) -> Padded:
    """Pad ``mesh``'s spectra and face geometry to its bucket (:meth:`jghks.Buckets.shape`),
    and both spectra to ``k`` pairs (default: the larger of the two k), on the host: the
    device sees only the bucket's shapes."""
    if spec0.degree != 0 or spec1.degree != 1:
        raise ValueError("pad_inputs needs a Delta0 and a Delta1 spectrum, in that order")
    if spec0.evecs.shape[0] != mesh.n_verts or spec1.evecs.shape[0] != mesh.n_edges:
        raise ValueError(
            f"the spectra ({spec0.evecs.shape[0]} vertex rows, {spec1.evecs.shape[0]} edge rows) "
            f"are not of this mesh ({mesh.n_verts} vertices, {mesh.n_edges} edges)")
    k = max(spec0.k, spec1.k) if k is None else k
    v, e, f = bucket_shape(mesh, buckets)
    return Padded(
        spec0=pad_spectrum(spec0, v, k, dtype),
        spec1=pad_spectrum(spec1, e, k, dtype),
        geometry=face_geometry(mesh, dtype, n_faces=f, n_verts=v, n_extra=buckets.extra(f)),
        n_verts=mesh.n_verts, n_faces=mesh.n_faces,
    )


def bucket_shape(mesh: Mesh, buckets: Buckets) -> tuple[int, int, int]:
    """The padded (vertices, edges, faces) of ``mesh`` (:meth:`jghks.Buckets.shape`, counting
    its extra vertex slots)."""
    return buckets.shape(mesh.n_verts, mesh.n_edges, mesh.n_faces,
                         n_extra_slots(mesh.faces, mesh.n_verts))


class Warmer:
    """Compiles the programs of the coming buckets in a background thread while the host
    solves the spectra (the eigensolve runs its BLAS on one thread, so the second core is
    free): a mesh's program is then ready, or nearly, when its spectra are. The bucket of a
    mesh is known from its sizes before anything is solved. Each program is compiled ahead
    of time from its input shapes, without running it (JAX's jit reuses that compile, so the
    real call is a hit); :meth:`wait` blocks until a mesh's program is compiled. A ``with``
    block: leaving it waits for the thread (no compile outlives the call)."""

    def __init__(self, meshes, *, k: int, n_times: int, buckets: Buckets, dtype=None,
                 chunk: int | None = DEFAULT_CHUNK, x64: bool = False):
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="jghks-compile")
        self._futures = {}
        self._shape = lambda m: bucket_shape(m, buckets)
        for mesh in meshes:
            shape = self._shape(mesh)
            if shape not in self._futures:
                self._futures[shape] = self._pool.submit(_warm, shape, buckets.extra(shape[2]),
                                                         k, n_times, dtype, chunk, x64)

    def wait(self, mesh) -> None:
        future = self._futures.get(self._shape(mesh))
        if future is not None:
            future.result()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._pool.shutdown(wait=True, cancel_futures=True)


def _warm(shape, n_extra: int, k: int, n_times: int, dtype, chunk, use_x64: bool) -> None:
    """Compile (never run) the bucket's programs from their input shapes: JAX's jit reuses
    an ahead-of-time compile for a later call with arrays of those shapes, so nothing is
    computed here on the core that the eigensolve shares."""
    from .._jax import x64

    with x64(use_x64):
        dt = host_dtype(dtype)
        v, e, f = shape
        like = lambda *s_, kind=dt: jax.ShapeDtypeStruct(s_, kind)  # noqa: E731
        spec = lambda n, degree: Spectrum(like(k), like(n, k), degree, mask=like(k))  # noqa: E731
        geometry = FaceGeometry(like(f, 2, 3), like(f, 3, 2), like(f, 3, kind=np.int32),
                                like(f, 3), like(f), like(f, 3, kind=np.int32), like(v),
                                like(SLOT_WIDTH, v + n_extra, kind=np.int32),
                                like(SLOT_WIDTH, v + n_extra), like(n_extra, kind=np.int32))
        time_scales_rule.lower(like(k), n_times, 1e-8, like()).compile()  # the count rule
        ts = like(time_block(shape, n_times, dtype))
        program.all_signatures.lower(spec(v, 0), spec(e, 1), geometry, ts, ts,
                                    chunk=chunk).compile()


#: Bytes that one program call's (t, faces) and (t, vertices) arrays may take together: more
#: time scales than that are run in blocks of time scales (each t is independent, so the numbers
#: do not change), and the host result is filled block by block. Without it the float64 program
#: on the 655k-vertex icosphere (k = 100, 100 t) was killed for memory on a 24 GiB machine.
TIME_BLOCK_BYTES = 1 << 30
#: The program's arrays per time scale and per face + vertex: its two normalized invariants
#: per face (the GHKS is streamed by blocks of faces, nothing else of size (t, f) is held), the
#: HKS and its ratio per vertex.
ARRAYS_PER_TIME = 2


def time_block(shape: tuple[int, int, int], n_times: int, dtype) -> int:
    """Time scales per program call for a bucket of (vertices, edges, faces) ``shape``: all
    ``n_times`` unless their arrays pass :data:`TIME_BLOCK_BYTES` (at least 1)."""
    v, _, f = shape
    per_time = ARRAYS_PER_TIME * (v + f) * np.dtype(host_dtype(dtype)).itemsize
    return int(max(1, min(n_times, TIME_BLOCK_BYTES // per_time)))


def signatures_padded(item: Padded, ts, hks_ts=None, *, chunk: int | None = DEFAULT_CHUNK
                      ) -> Signatures:
    """Run the bucket's program on one padded item with the (t,) time scales ``ts`` of the GHKS
    and ``hks_ts`` of the HKS (None: ``ts``); the result comes to the host (NumPy) and is cut
    to the real mesh there (a cut on the device would compile per mesh size). Many time scales
    on a large mesh run in blocks (:func:`time_block`), each block's arrays written into the
    host result as it comes."""
    hks_ts = ts if hks_ts is None else hks_ts
    dtype = item.spec1.evecs.dtype
    shape = (item.spec0.evecs.shape[0], item.spec1.evecs.shape[0], item.geometry.n_faces)
    n_times = int(np.shape(ts)[0])
    block = time_block(shape, n_times, dtype)
    if block >= n_times:
        out = program.all_signatures(item.spec0, item.spec1, item.geometry, ts, hks_ts,
                                     chunk=chunk)
        return program.unpad(jax.device_get(out), item.n_verts, item.n_faces)
    ts_host, hks_host = np.asarray(ts), np.asarray(hks_ts)
    result, fields = None, None
    for start in range(0, n_times, block):
        # the last block repeats its final time scale: every call has the compiled shape
        idx = np.minimum(np.arange(start, start + block), n_times - 1)
        n = min(block, n_times - start)
        part = program.all_signatures(item.spec0, item.spec1, item.geometry,
                                      jax.device_put(ts_host[idx]),
                                      jax.device_put(hks_host[idx]), chunk=chunk)
        part = program.unpad(jax.device_get(part), item.n_verts, item.n_faces)
        if result is None:
            fields = [name for name in TIME_FIELDS if getattr(part, name) is not None]
            result = {name: np.empty((n_times, *np.shape(getattr(part, name))[1:]),
                                     np.asarray(getattr(part, name)).dtype) for name in fields}
            rest = {"faces": part.faces, "areas": part.areas}
        for name in fields:
            result[name][start:start + n] = np.asarray(getattr(part, name))[:n]
        del part
    return Signatures(**result, **rest)

