"""Heat kernel signatures as pure, jit-compiled JAX kernels (METHOD.md sections 5 to 8).

Every function here takes and returns JAX arrays, is free of side effects and works under
``jax.jit``, ``jax.vmap`` and ``jax.grad``. The dtype follows the inputs: float32 in, float32
out; float64 needs JAX's x64 mode, which this library never switches on for you
(``jax.config.update("jax_enable_x64", True)``, or locally ``with jax.enable_x64(True):``;
before jax 0.8 ``jax.experimental.enable_x64()``).

Shapes: k eigenpairs, t time scales, f faces, v vertices, d = 2 (face frame) or 3 (ambient).

The heat-kernel sums are written as one matrix product over the (t, k) weights
``exp(-lam_i t) * w_i``: (t, k) @ (k, f * d * d). This is the fastest way to evaluate them; an
``einsum`` over (t, k, f) runs at a small fraction of the machine's speed.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .frames import FaceGeometry, face_geometry


class Invariants(NamedTuple):
    """Frame-independent invariants of symmetric 2x2 tensors, each of shape (t, f)."""

    smaller: jax.Array
    larger: jax.Array
    trace: jax.Array
    det: jax.Array


#: The invariants of K1 in the order the files, figures and descriptors use.
GHKS_INVARIANTS: tuple[str, ...] = Invariants._fields


# ---------------------------------------------------------------------- heat weights
def heat_weights(evals, ts, weights=None):
    """(t, k) exp(-lam_i t), times optional per-eigenpair weights w_i (k,)."""
    W = jnp.exp(-jnp.outer(ts, evals))
    return W if weights is None else W * weights


@jax.jit
def heat_trace(evals, ts, weights=None):
    """(t,) sum_i w_i exp(-lam_i t): the heat trace of the truncated spectrum."""
    return heat_weights(evals, ts, weights).sum(axis=-1)


@partial(jax.jit, static_argnames=("n",))
def time_scales(evals, n: int = 100, rtol: float = 1e-8):
    """(n,) time scales log-spaced between 4 ln 10 / lam_max and 4 ln 10 / lam_min (Sun et al.
    2009), lam_min the smallest eigenvalue above ``rtol * lam_max`` (zero modes are skipped),
    lam_max the largest given. Units L^2."""
    lam_max = jnp.max(evals)
    lam_min = jnp.min(jnp.where(evals > rtol * lam_max, evals, jnp.inf))
    c = 4.0 * jnp.log(jnp.asarray(10.0, dtype=jnp.result_type(evals)))
    return jnp.exp(jnp.linspace(jnp.log(c / lam_max), jnp.log(c / lam_min), n))


# ---------------------------------------------------------------------- Whitney vectors
def _whitney_at_barycenter(coef, grads):
    """One 1-form on one face: coef (3,) local edge values a_{j, j+1}, grads (3, 2) -> (2,).

    (I alpha)(barycenter) = 1/3 sum_j a_{j, j+1} (grad phi_{j+1} - grad phi_j).
    """
    return coef @ (jnp.roll(grads, -1, axis=0) - grads) / 3.0


@jax.jit
def whitney_vectors(evecs, geometry: FaceGeometry):
    """(k, f, 2) Whitney interpolants of the k 1-forms ``evecs`` (e, k) at the barycenters, in
    each face's frame (units: the 1-form's units times L^-1)."""
    dtype = evecs.dtype
    coef = evecs[geometry.face_edges] * geometry.face_signs.astype(dtype)[..., None]  # (f, 3, k)
    per_face = jax.vmap(_whitney_at_barycenter, in_axes=(0, 0))  # over faces
    per_form = jax.vmap(per_face, in_axes=(2, None))  # over eigenforms
    return per_form(coef, geometry.grads.astype(dtype))


@jax.jit
def to_ambient(vectors, geometry: FaceGeometry):
    """(k, f, 2) face-frame vectors -> (k, f, 3) ambient vectors (tangent to each face)."""
    return jnp.einsum("kfa,fad->kfd", vectors, geometry.frames.astype(vectors.dtype))


# ---------------------------------------------------------------------- kernels
@jax.jit
def ghks(evals, vectors, ts, weights=None):
    """(t, f, d, d) generalized heat kernel K1(t)_f = sum_i w_i exp(-lam_i t) v_i(f) v_i(f)^T.

    Args:
        evals: (k,) Delta1 eigenvalues.
        vectors: (k, f, d) eigenforms at the barycenters (:func:`whitney_vectors`).
        ts: (t,) time scales.
        weights: optional (k,) per-eigenpair weights (differentiable).
    """
    k, f, d = vectors.shape
    W = heat_weights(evals, ts, weights).astype(vectors.dtype)
    outer = (vectors[..., :, None] * vectors[..., None, :]).reshape(k, f * d * d)
    return (W @ outer).reshape(len(ts), f, d, d)


def _safe_sqrt(x):
    # sqrt with a finite (zero) gradient at 0, where the two eigenvalues coincide
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


@jax.jit
def invariants(K) -> Invariants:
    """Smaller and larger eigenvalue, trace and determinant of symmetric 2x2 tensors (..., 2, 2).

    Closed form: with m = tr/2 and r = hypot((a - c)/2, b), the eigenvalues are m -/+ r. r is
    computed from the entries directly (not as sqrt(m^2 - det)), so it stays accurate when the
    two eigenvalues are close, as on round surfaces.
    """
    a, c = K[..., 0, 0], K[..., 1, 1]
    b = 0.5 * (K[..., 0, 1] + K[..., 1, 0])
    half = 0.5 * (a - c)
    r = _safe_sqrt(half * half + b * b)
    m = 0.5 * (a + c)
    return Invariants(smaller=m - r, larger=m + r, trace=a + c, det=a * c - b * b)


@partial(jax.jit, static_argnames=("chunk",))
def ghks_invariants(evals, vectors, ts, weights=None, chunk: int | None = None) -> Invariants:
    """The invariants of K1(t) for every face, (t, f) each, without ever holding the whole
    (t, f, 2, 2) tensor when ``chunk`` is given: faces are processed ``chunk`` at a time with
    ``lax.map`` (one compiled loop, no Python loop over faces or time scales). Peak memory is
    then about ``8 * (3 k + 4 t) * chunk`` bytes besides the inputs and outputs (float64)."""
    k, f, d = vectors.shape
    if d != 2:
        raise ValueError("ghks_invariants needs face-frame vectors (k, f, 2)")
    if chunk is None or chunk >= f:
        return invariants(ghks(evals, vectors, ts, weights))
    n_chunks = -(-f // chunk)
    padded = jnp.pad(vectors, ((0, 0), (0, n_chunks * chunk - f), (0, 0)))
    blocks = padded.reshape(k, n_chunks, chunk, 2).transpose(1, 0, 2, 3)
    out = jax.lax.map(lambda v: jnp.stack(invariants(ghks(evals, v, ts, weights))), blocks)
    out = out.transpose(1, 2, 0, 3).reshape(4, len(ts), n_chunks * chunk)[:, :, :f]
    return Invariants(*out)


@jax.jit
def hks(evals, evecs, ts, weights=None):
    """(t, v) heat kernel signature k0(t, x) = sum_i w_i exp(-lam_i t) phi_i(x)^2.

    Args:
        evals: (k,) Delta0 eigenvalues; evecs: (v, k) mass-orthonormal eigenfunctions.
    """
    W = heat_weights(evals, ts, weights).astype(evecs.dtype)
    return W @ (evecs * evecs).T


# ---------------------------------------------------------------------- normalizations
@jax.jit
def hks_scaled(evals, evecs, ts, weights=None):
    """(t, v) HKS divided by the heat trace (Sun, Ovsjanikov & Guibas 2009)."""
    return hks(evals, evecs, ts, weights) / heat_trace(evals, ts, weights)[:, None]


@jax.jit
def integrated_trace(trace, areas):
    """(t,) int_M tr K1(t) ~ sum_f area_f tr K1(t)_f (barycenter quadrature)."""
    return trace @ areas.astype(trace.dtype)


@jax.jit
def normalize_by_trace(invariants_: Invariants, areas) -> Invariants:
    """Every invariant divided by int_M tr K1(t), as the paper plots them (METHOD.md section 6)."""
    total = integrated_trace(invariants_.trace, areas)[:, None]
    return Invariants(*(x / total for x in invariants_))


@partial(jax.jit, static_argnames=("n_verts",))
def face_to_vertex(values, faces, areas, n_verts: int):
    """(..., f) per-face values -> (..., v) area-weighted averages over each vertex's faces."""
    w = areas.astype(values.dtype)
    corner_vertex = faces.reshape(-1)
    weighted = jnp.repeat(values * w, 3, axis=-1)  # each face counted at its three corners
    num = jax.ops.segment_sum(jnp.moveaxis(weighted, -1, 0), corner_vertex, n_verts)
    den = jax.ops.segment_sum(jnp.repeat(w, 3), corner_vertex, n_verts)
    return jnp.moveaxis(num, 0, -1) / den


# ---------------------------------------------------------------------- from a mesh
def whitney_barycenter(mesh, spec1, ambient: bool = False, dtype=None):
    """(k, f, 2) Whitney interpolants of the Delta1 eigenforms of ``spec1`` at the barycenter of
    every face of ``mesh``, in each face's frame (:func:`jghks.face_frames`); with
    ``ambient=True``, (k, f, 3) vectors in the mesh's coordinates.

    ``dtype`` defaults to JAX's default float type (float32 unless x64 is enabled).
    """
    if spec1.degree != 1:
        raise ValueError("whitney_barycenter needs a Delta1 spectrum (spectrum1)")
    geometry = face_geometry(mesh)
    evecs = jnp.asarray(spec1.evecs, dtype=dtype)
    vectors = whitney_vectors(evecs, geometry)
    return to_ambient(vectors, geometry) if ambient else vectors
