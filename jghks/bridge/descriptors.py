"""Per-vertex descriptors of a mesh for matching, from its spectra: the host convenience over
the pure kernels of :mod:`jghks.kernels.descriptors`."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..kernels import signatures as sig
from ..kernels.descriptors import ghks_descriptor, hks_descriptor, log_transform
from ..options import GHKS_INVARIANTS
from .geometry import face_geometry


def mesh_descriptors(mesh, spec0=None, spec1=None, ts=None, *,
                     invariants: tuple[str, ...] = GHKS_INVARIANTS, scaled_hks: bool = False,
                     log: bool = True, chunk: int | None = sig.DEFAULT_CHUNK
                     ) -> dict[str, jax.Array]:
    """Host-side convenience: ``{"hks": (v, t), "ghks": (v, n_inv * t)}`` for the spectra given
    (either may be None), log-transformed when ``log``. ``ts`` is required."""
    if ts is None:
        raise ValueError("mesh_descriptors: give the time scales ts (shared by every shape)")
    ts = jnp.asarray(ts)
    dtype = ts.dtype
    out = {}
    if spec0 is not None:
        d = hks_descriptor(jnp.asarray(spec0.evals, dtype), jnp.asarray(spec0.evecs, dtype), ts,
                           scaled=scaled_hks)
        out["hks"] = log_transform(d) if log else d
    if spec1 is not None:
        geometry = face_geometry(mesh, dtype)
        vectors = sig.whitney_vectors(jnp.asarray(spec1.evecs, dtype), geometry)
        d = ghks_descriptor(jnp.asarray(spec1.evals, dtype), vectors, geometry.faces,
                            jnp.asarray(mesh.areas, dtype), ts, n_verts=mesh.n_verts,
                            invariants=tuple(invariants), chunk=chunk)
        out["ghks"] = log_transform(d) if log else d
    return out
