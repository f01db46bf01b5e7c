"""A mesh's spectra and geometry padded to its size bucket (:class:`jghks.Buckets`) and run
through the one per-mesh program :func:`jghks.all_signatures`, compiled once per bucket and
dtype (what :func:`jghks.compute_signatures` and :func:`jghks.signatures_batch` do)."""

from __future__ import annotations

from typing import NamedTuple

import jax

from ..kernels import padded
from ..kernels.frames import FaceGeometry, face_geometry
from ..kernels.padded import Buckets, Signatures
from ..kernels.signatures import DEFAULT_CHUNK, time_scales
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
    v, e, f = buckets.shape(mesh.n_verts, mesh.n_edges, mesh.n_faces)
    return Padded(
        spec0=padded.pad_spectrum(spec0, v, k, dtype),
        spec1=padded.pad_spectrum(spec1, e, k, dtype),
        geometry=face_geometry(mesh, dtype, n_faces=f, n_verts=v),
        n_verts=mesh.n_verts, n_faces=mesh.n_faces,
    )


def signatures_padded(item: Padded, ts=None, *, n_times: int | None = None,
                      chunk: int | None = DEFAULT_CHUNK) -> Signatures:
    """Run the bucket's program on one padded item; the result comes to the host (NumPy) and
    is cut to the real mesh there (a cut on the device would compile per mesh size)."""
    if ts is None:  # the rule runs on its own: its program is one for every bucket (shape k)
        ts = time_scales(item.spec1.evals, n_times)
    out = padded.all_signatures(item.spec0, item.spec1, item.geometry, ts, chunk=chunk)
    return padded.unpad(jax.device_get(out), item.n_verts, item.n_faces)
