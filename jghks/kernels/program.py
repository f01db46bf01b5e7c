"""The per-mesh signature program: every signature of one mesh from its (padded) spectra and
face geometry, as one jitted function (:func:`all_signatures`), and :func:`unpad`, which cuts a
padded result back to the real sizes. Inputs come padded to a size bucket
(:mod:`jghks.bridge.padding`), so a data set compiles this program once per bucket; padded
entries contribute exactly zero to every sum.
"""

from __future__ import annotations

from functools import partial
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import signatures as sig
from .frames import FaceGeometry
from .result import Signatures
from .sharding import ghks_normalized_sharded, hks_sharded


@partial(jax.jit, static_argnames=("chunk",))
def all_signatures(spec0, spec1, geometry: FaceGeometry, ts: Float[Array, " t"],
                   hks_ts: Float[Array, " t"] | None = None, *,
                   chunk: int | None = sig.DEFAULT_CHUNK) -> Signatures:
    """HKS and GHKS of one mesh from its (padded or not) spectra and face geometry.

    Args:
        spec0: Delta0 spectrum, evecs (v, k0); spec1: Delta1 spectrum, evecs (e, k1); masks
            (padding) respected.
        geometry: :func:`jghks.face_geometry` (or :func:`pad_geometry` of it).
        ts: (t,) time scales of the GHKS (a count becomes an array by :func:`jghks.time_scales`
            before this program: ``time_scales(spec1.evals, n)``).
        hks_ts: (t,) time scales of the HKS (the Sun et al. rule on the Delta0 spectrum is
            ``time_scales(spec0.evals, n)``, as pyFM does); None: the same ``ts``.
        chunk: faces per block of the GHKS (:func:`jghks.kernels.signatures.ghks_normalized`).

    Pure and shape-polymorphic only through padding: vmap it over stacked padded inputs
    (``jax.vmap(all_signatures, in_axes=(0, 0, 0, None))``) to run a batch as one program.
    """
    hks_ts = ts if hks_ts is None else hks_ts
    dtype = spec1.evecs.dtype
    ts, hks_ts = jnp.asarray(ts, dtype), jnp.asarray(hks_ts, dtype)
    w0, w1 = _weights(spec0), _weights(spec1)
    # Every sum runs on exp(-(lam - lam_min) t), the weights relative to the smallest real
    # eigenvalue, and the raw values are scaled back by exp(-lam_min t) at the end: the ratios
    # (normalized GHKS, scaled HKS) then never divide an underflowed 0 by 0 at large t, where
    # they tend to the first eigenpair's own ratio (not NaN).
    s1, s0 = _smallest(spec1), _smallest(spec0)
    # the normalized invariants straight from the eigenvectors, faces streamed in blocks: no
    # (f, 2, k) Whitney vectors or (4, t, f) invariants are ever held
    rel = ghks_normalized_sharded(spec1.evals - s1, spec1.evecs, geometry, ts, w1, chunk=chunk)
    areas = geometry.areas.astype(dtype)
    h_rel = hks_sharded(spec0.evals - s0, spec0.evecs, hks_ts, w0)
    trace0 = sig.heat_trace(spec0.evals - s0, hks_ts, w0)
    scaled = h_rel / jnp.where(trace0 > 0, trace0, 1.0)[:, None]
    # the primary arrays; every other signature is a property of Signatures (the same kernels)
    return Signatures(ts=ts, hks_ts=hks_ts, hks_scaled=scaled,
                      hks_trace=trace0 * jnp.exp(-s0 * hks_ts),
                      ghks_smaller_normalized=rel.smaller,
                      ghks_larger_normalized=rel.larger,
                      ghks_integrated_trace=rel.integrated_trace * jnp.exp(-s1 * ts),
                      faces=geometry.faces, areas=areas)


def _smallest(spec):
    """The smallest real eigenvalue (padded pairs, mask 0, do not count)."""
    if spec.mask is None:
        return jnp.min(spec.evals)
    return jnp.min(jnp.where(spec.mask > 0, spec.evals, jnp.inf))


def _weights(spec):
    return None if spec.mask is None else spec.mask.astype(spec.evecs.dtype)


def unpad(out: Signatures, n_verts: int, n_faces: int) -> Signatures:
    """The real vertices and faces of a padded :class:`Signatures` (slices of whatever arrays
    it holds: cut host copies, ``jax.device_get(out)``, to compile nothing per mesh)."""
    def cut(x, n):
        return None if x is None else x[..., :n]

    return out.replace(hks_scaled=cut(out.hks_scaled, n_verts),
                       ghks_smaller_normalized=cut(out.ghks_smaller_normalized, n_faces),
                       ghks_larger_normalized=cut(out.ghks_larger_normalized, n_faces),
                       faces=None if out.faces is None else out.faces[:n_faces],
                       areas=cut(out.areas, n_faces))
