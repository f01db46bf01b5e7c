"""Per-vertex point descriptors for matching, from a Delta0 / Delta1 spectrum pair (pure JAX).

A descriptor is a (v, c) array: one row per vertex, one channel per (signature, time scale).

- :func:`hks_descriptor`: the HKS k0(t, x), (v, t); ``scaled`` divides by the heat trace.
- :func:`ghks_descriptor`: the invariants of K1(t) (smaller, larger, trace, det, or a subset)
  moved from faces to vertices by area-weighted averaging, (v, n_invariants * t), invariant-major.
- :func:`log_transform` and :func:`standardize`: the usual normalizations. Heat-kernel values
  span orders of magnitude across t, so matching on raw values lets the small-t channels
  dominate; ``log`` then per-channel standardization (with statistics from training shapes,
  applied unchanged to every shape) puts every channel on one footing.

:func:`mesh_descriptors` is the host-side convenience that builds them from a mesh and spectra.
Shapes must be on a common scale for their descriptors to be comparable (e.g. unit area).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import signatures as sig
from .signatures import GHKS_INVARIANTS


@partial(jax.jit, static_argnames=("scaled",))
def hks_descriptor(evals0, evecs0, ts, scaled: bool = False):
    """(v, t) HKS per vertex (divided by the heat trace when ``scaled``)."""
    h = sig.hks_scaled(evals0, evecs0, ts) if scaled else sig.hks(evals0, evecs0, ts)
    return h.T


@partial(jax.jit, static_argnames=("n_verts", "invariants", "chunk"))
def ghks_descriptor(evals1, vectors, faces, areas, ts, n_verts: int,
                    invariants: tuple[str, ...] = GHKS_INVARIANTS, chunk: int | None = None):
    """(v, len(invariants) * t) GHKS invariants of K1(t) averaged from faces to vertices.

    ``vectors`` are the (k, f, 2) Whitney barycenter vectors (:func:`jghks.whitney_vectors`).
    """
    inv = sig.ghks_invariants(evals1, vectors, ts, chunk=chunk)
    per_face = jnp.concatenate([getattr(inv, name) for name in invariants], axis=0)
    return sig.face_to_vertex(per_face, faces, areas, n_verts).T


@jax.jit
def log_transform(D, floor: float = 1e-12):
    """log of a non-negative descriptor, each channel floored at ``floor`` times its mean (the
    smaller eigenvalue and determinant of K1 can reach zero)."""
    scale = jnp.mean(jnp.abs(D), axis=0, keepdims=True)
    return jnp.log(jnp.maximum(D, floor * scale))


class ChannelStats(NamedTuple):
    """Per-channel mean and standard deviation (c,) each, for :func:`standardize`."""

    mean: jax.Array
    std: jax.Array


def channel_stats(descriptors) -> ChannelStats:
    """Statistics over the rows of one (v, c) array or a list of them (e.g. training shapes)."""
    if isinstance(descriptors, (list, tuple)):
        descriptors = jnp.concatenate([jnp.asarray(d) for d in descriptors], axis=0)
    mean = jnp.mean(descriptors, axis=0)
    std = jnp.std(descriptors, axis=0)
    return ChannelStats(mean, jnp.where(std > 0, std, 1.0))


@jax.jit
def standardize(D, stats: ChannelStats):
    """(D - mean) / std per channel."""
    return (D - stats.mean) / stats.std


def channel_labels(kind: str, n_times: int, invariants: tuple[str, ...] = GHKS_INVARIANTS
                   ) -> list[tuple[str, int]]:
    """(signature name, time index) of every channel of a descriptor kind, in column order."""
    if kind == "hks":
        return [("hks", i) for i in range(n_times)]
    if kind == "ghks":
        return [(f"ghks_{name}", i) for name in invariants for i in range(n_times)]
    raise ValueError(f"unknown descriptor kind {kind!r} (use 'hks' or 'ghks')")


def concat(*descriptors) -> jax.Array:
    """Channel-wise concatenation of (v, c_i) descriptors of the same shape."""
    return jnp.concatenate(descriptors, axis=1)


def to_numpy(d: dict) -> dict[str, np.ndarray]:
    return {key: np.asarray(val) for key, val in d.items()}
