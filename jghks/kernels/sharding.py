"""The signature kernels split over several JAX devices (GPUs, or CPU devices forced with
``XLA_FLAGS=--xla_force_host_platform_device_count=N``).

Every face's heat kernel depends only on that face's Whitney vectors and on the (replicated)
spectrum and time scales, so the face axis splits across devices with no communication at all:
``shard_map`` runs the ordinary kernel (:func:`jghks.ghks_invariants`, chunked) on each device's
block of faces. The HKS splits the same way along the vertex axis. With one device these
functions are the plain kernels. They are pure and work inside ``jax.jit``; nothing here
changes JAX's configuration.
"""

from __future__ import annotations

from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P

from .._jax import shard_map
from . import signatures as sig


def _devices(devices) -> tuple:
    return tuple(jax.local_devices() if devices is None else devices)


# Padding, cutting and unstacking happen inside the jitted function, so the results stay split
# over the devices (eager indexing would gather them onto one).
@lru_cache(maxsize=None)
def _ghks_fn(devices: tuple, chunk: int | None, face_axis: int):
    mesh = Mesh(np.array(devices), ("faces",))
    kernel = sig.ghks_invariants if face_axis == 1 else sig.ghks_invariants_by_face
    spec = P(None, "faces", None) if face_axis == 1 else P("faces", None, None)

    def block(evals, vectors, ts, weights):  # one device's faces
        return jnp.stack(kernel(evals, vectors, ts, weights, chunk=chunk))

    split = shard_map(block, mesh=mesh, in_specs=(P(), spec, P(), P()),
                      out_specs=P(None, None, "faces"))

    def run(evals, vectors, ts, weights):
        f = vectors.shape[face_axis]
        padded = _pad(vectors, face_axis, len(devices))
        return sig.Invariants(*split(evals, padded, ts, weights)[:, :, :f])

    return jax.jit(run)


@lru_cache(maxsize=None)
def _normalized_fn(devices: tuple, chunk: int | None):
    mesh = Mesh(np.array(devices), ("faces",))
    faces = P("faces")

    def block(evals, evecs, grads, signs, edges, areas, ts, weights):  # one device's faces
        return sig._ghks_normalized(evals, evecs, grads, signs, edges, areas, ts, weights, chunk,
                                    total=lambda q: jax.lax.psum(q, "faces"))

    split = shard_map(block, mesh=mesh,
                      in_specs=(P(), P(), faces, faces, faces, faces, P(), P()),
                      out_specs=sig.NormalizedGHKS(P(None, "faces"), P(None, "faces"), P()))

    def run(evals, evecs, geometry, ts, weights):
        f, n = geometry.n_faces, len(devices)
        # padded faces: zero gradients, signs and area (zero vectors), edge 0 (in bounds)
        arrays = [_pad(x, 0, n) for x in (geometry.grads, geometry.face_signs,
                                          geometry.face_edges, geometry.areas)]
        out = split(evals, evecs, *arrays, ts, weights)
        return sig.NormalizedGHKS(out.smaller[:, :f], out.larger[:, :f], out.integrated_trace)

    return jax.jit(run)


def ghks_normalized_sharded(evals, evecs, geometry, ts, weights=None, *,
                            chunk: int | None = sig.DEFAULT_CHUNK,
                            devices=None) -> sig.NormalizedGHKS:
    """:func:`jghks.kernels.signatures.ghks_normalized` with the faces split evenly over
    ``devices`` (each device builds its faces' Whitney vectors from the replicated
    eigenvectors; the per-eigenform sums of the trace integral are added across devices, the
    one communication)."""
    devices = _devices(devices)
    if len(devices) == 1:
        return sig.ghks_normalized(evals, evecs, geometry, ts, weights, chunk=chunk)
    w = jnp.ones_like(evals) if weights is None else weights
    return _normalized_fn(devices, chunk)(evals, evecs, geometry, ts, w)


@lru_cache(maxsize=None)
def _hks_fn(devices: tuple):
    mesh = Mesh(np.array(devices), ("verts",))
    split = shard_map(sig.hks, mesh=mesh, in_specs=(P(), P("verts", None), P(), P()),
                      out_specs=P(None, "verts"))

    def run(evals, evecs, ts, weights):
        return split(evals, _pad(evecs, 0, len(devices)), ts, weights)[:, :evecs.shape[0]]

    return jax.jit(run)


def _pad(x, axis: int, n: int):
    """Pad ``axis`` with zeros to a multiple of n (zero vectors give zero kernels, cut off)."""
    widths = [(0, 0)] * x.ndim
    widths[axis] = (0, (-x.shape[axis]) % n)
    return jnp.pad(x, widths)


def ghks_invariants_sharded(evals, vectors, ts, weights=None, *, chunk: int | None = None,
                            devices=None, by_face: bool = False) -> sig.Invariants:
    """:func:`jghks.ghks_invariants` (or, with ``by_face``, :func:`ghks_invariants_by_face` of
    (f, 2, k) vectors) with the faces split evenly over ``devices`` (default: all local devices
    of the default backend); ``chunk`` bounds the memory on each device. Equal to the
    unsharded kernel (the same arithmetic per face)."""
    devices = _devices(devices)
    if len(devices) == 1:
        kernel = sig.ghks_invariants_by_face if by_face else sig.ghks_invariants
        return kernel(evals, vectors, ts, weights, chunk=chunk)
    w = jnp.ones_like(evals) if weights is None else weights  # x * 1 is exact
    return _ghks_fn(devices, chunk, 0 if by_face else 1)(evals, vectors, ts, w)


def hks_sharded(evals, evecs, ts, weights=None, *, devices=None):
    """:func:`jghks.hks` with the vertices split evenly over ``devices``."""
    devices = _devices(devices)
    if len(devices) == 1:
        return sig.hks(evals, evecs, ts, weights)
    w = jnp.ones_like(evals) if weights is None else weights
    return _hks_fn(devices)(evals, evecs, ts, w)
