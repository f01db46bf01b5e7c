"""Signatures of many meshes from a few compiled programs: each mesh's spectra and geometry are
padded to a size bucket (:class:`jghks.Buckets`) and run through the one per-mesh program
:func:`jghks.all_signatures`, compiled once per bucket and dtype."""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from ..kernels import padded
from ..kernels.frames import FaceGeometry, face_geometry
from ..kernels.padded import Buckets, Signatures
from ..kernels.signatures import DEFAULT_CHUNK
from ..mesh import Mesh
from ..spectra import Spectrum


class Padded(NamedTuple):
    """One mesh's inputs padded to its bucket (a pytree: stack several with
    ``jax.tree_util.tree_map(lambda *x: jnp.stack(x), *items)``), and its real sizes."""

    spec0: Spectrum
    spec1: Spectrum
    geometry: FaceGeometry
    n_verts: int
    n_faces: int


def pad_inputs(mesh: Mesh, spec0: Spectrum, spec1: Spectrum, *, k: int | None = None,
               buckets: Buckets = Buckets(), dtype=None) -> Padded:
    """Pad ``mesh``'s spectra and face geometry to the buckets of its vertex, edge and face
    counts, and both spectra to ``k`` pairs (default: the larger of the two k)."""
    if spec0.degree != 0 or spec1.degree != 1:
        raise ValueError("pad_inputs needs a Delta0 and a Delta1 spectrum, in that order")
    if spec0.evecs.shape[0] != mesh.n_verts or spec1.evecs.shape[0] != mesh.n_edges:
        raise ValueError(
            f"the spectra ({spec0.evecs.shape[0]} vertex rows, {spec1.evecs.shape[0]} edge rows) "
            f"are not of this mesh ({mesh.n_verts} vertices, {mesh.n_edges} edges)")
    k = max(spec0.k, spec1.k) if k is None else k
    v, e, f = (buckets.size(n) for n in (mesh.n_verts, mesh.n_edges, mesh.n_faces))
    return Padded(
        spec0=padded.pad_spectrum(spec0, v, k, dtype),
        spec1=padded.pad_spectrum(spec1, e, k, dtype),
        geometry=padded.pad_geometry(face_geometry(mesh, dtype), f, v),
        n_verts=mesh.n_verts, n_faces=mesh.n_faces,
    )


def signatures_padded(item: Padded, ts=None, *, n_times: int | None = None,
                      chunk: int | None = DEFAULT_CHUNK) -> Signatures:
    """Run the bucket's program on one padded item and cut the result to the real mesh."""
    out = padded.all_signatures(item.spec0, item.spec1, item.geometry, ts, n_times=n_times,
                            chunk=chunk)
    return padded.unpad(out, item.n_verts, item.n_faces)


def signatures_batch(items: Iterable, ts=100, *, k: int = 100, buckets: Buckets = Buckets(),
                     chunk: int | None = DEFAULT_CHUNK, dtype=None, **spectra_options
                     ) -> list[Signatures]:
    """HKS and GHKS of many meshes, one :class:`jghks.kernels.padded.Signatures` each (JAX
    arrays, real sizes), with one compiled program per size bucket instead of one per mesh.

    Args:
        items: :class:`jghks.Mesh` objects (their spectra are solved here, k pairs each, with
            ``spectra_options`` as in :func:`jghks.app.pipeline.spectra`), or
            ``(mesh, spectrum0, spectrum1)`` triples.
        ts: a count (each mesh gets that many time scales by the Sun et al. rule on its own
            Delta1 spectrum) or one (t,) array shared by every mesh (what matching needs).
        k: eigenpairs per spectrum; spectra with fewer (tiny meshes) are padded to k.
        buckets: the size buckets (:class:`jghks.Buckets`).
        dtype: float type of the computation (default: JAX's default, float32 unless x64).
    """
    from .pipeline import spectra  # the host solve, only when meshes are given

    n_times = None
    if np.ndim(ts) == 0:
        n_times, ts = int(ts), None
    out = []
    for item in items:
        if isinstance(item, Mesh):
            mesh, (s0, s1) = item, spectra(item, k, **spectra_options)
        else:
            mesh, s0, s1 = item
        inputs = pad_inputs(mesh, s0, s1, k=max(k, s0.k, s1.k), buckets=buckets, dtype=dtype)
        out.append(signatures_padded(inputs, ts, n_times=n_times, chunk=chunk))
    return out
