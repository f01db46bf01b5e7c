"""Heat kernel signatures as pure, jit-compiled JAX kernels (docs/method.md §5 to §8).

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

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxtyping import Array, Float

from ..options import GHKS_INVARIANTS as GHKS_INVARIANTS  # the order of Invariants' fields
from .frames import FaceGeometry


class Invariants(NamedTuple):
    """Frame-independent invariants of symmetric 2x2 tensors, each of shape (t, f)."""

    smaller: jax.Array
    larger: jax.Array
    trace: jax.Array
    det: jax.Array


# ---------------------------------------------------------------------- heat weights
def heat_weights(evals: Float[Array, " k"], ts: Float[Array, " t"],
                 weights: Float[Array, " k"] | None = None) -> Float[Array, "t k"]:
    """(t, k) exp(-lam_i t), times optional per-eigenpair weights w_i (k,)."""
    W = jnp.exp(-jnp.outer(ts, evals))
    return W if weights is None else W * weights


@jax.jit
def heat_trace(evals: Float[Array, " k"], ts: Float[Array, " t"],
               weights: Float[Array, " k"] | None = None) -> Float[Array, " t"]:
    """(t,) sum_i w_i exp(-lam_i t): the heat trace of the truncated spectrum."""
    return heat_weights(evals, ts, weights).sum(axis=-1)


@partial(jax.jit, static_argnames=("n",))
def time_scales_rule(evals: Float[Array, " k"], n: int = 100, rtol: float = 1e-8,
                     scale: Float[Array, ""] | float | None = None) -> Float[Array, " n"]:
    """:func:`time_scales` without the check on concrete inputs (the pure, traceable rule).

    An all-zero spectrum (no eigenvalue above ``rtol * scale``) gives n NaN: the rule has no
    time scale to give, and NaN is what a traced caller can check (``jnp.isnan(ts).any()``)."""
    lam_top = jnp.max(evals)
    zero = rtol * (lam_top if scale is None else jnp.asarray(scale, lam_top.dtype))
    nonzero = evals > zero
    lam_max = jnp.max(jnp.where(nonzero, evals, -jnp.inf))
    lam_min = jnp.min(jnp.where(nonzero, evals, jnp.inf))
    c = 4.0 * jnp.log(jnp.asarray(10.0, dtype=jnp.result_type(evals)))
    ts = jnp.exp(jnp.linspace(jnp.log(c / lam_max), jnp.log(c / lam_min), n))
    return jnp.where(jnp.any(nonzero), ts, jnp.nan)


def time_scales(evals: Float[Array, " k"], n: int = 100, rtol: float = 1e-8,
                scale: Float[Array, ""] | float | None = None) -> Float[Array, " n"]:
    """(n,) time scales log-spaced between 4 ln 10 / lam_max and 4 ln 10 / lam_min (Sun et al.
    2009), over the nonzero eigenvalues: zero modes, those at or below ``rtol * scale``, are
    skipped. ``scale`` is the pencil's own (:attr:`jghks.operators.pencil.Pencil.scale`, about
    the first nonzero eigenvalue; the spectra record it as ``Spectrum.info.scale``); without
    it, the largest eigenvalue given, which is itself round-off when every pair is a zero
    mode (k <= beta0), so give it where known. Units L^2.

    An all-zero spectrum has no time scale to give: on concrete inputs that is a ValueError;
    under ``jax.jit``/``vmap`` (traced inputs, nothing can be raised) the result is all NaN,
    which the caller can check (:func:`time_scales_rule`)."""
    out = time_scales_rule(evals, n, rtol, scale)
    # checked on the host (device_get): no device program compiled for the check
    if not isinstance(out, jax.core.Tracer) and n > 0 and math.isnan(jax.device_get(out)[0]):
        if any(math.isnan(e) for e in jax.device_get(evals).ravel().tolist()):
            raise ValueError("time_scales: the eigenvalues contain NaN")
        raise ValueError(
            f"time_scales: all {jnp.shape(evals)[0]} eigenvalues are zero modes (none above "
            f"{rtol:g} times the {'given scale' if scale is not None else 'largest'}): the "
            "time-scale rule needs a nonzero eigenvalue; compute more eigenpairs than the "
            "kernel dimension (beta0 for Delta0, beta1 for Delta1) or give time scales.")
    return out


# ---------------------------------------------------------------------- Whitney vectors
def whitney_coefficients(geometry: FaceGeometry, dtype=None) -> Float[Array, "f 3 2"]:
    """(f, 3, 2) D[f, j] = s_j (grad phi_{j+1} - grad phi_j) / 3, s_j the sign of edge j of face f:
    the Whitney interpolant of a 1-form a at the barycenter is sum_j a[edge j] D[f, j]
    (docs/method.md §5, (I alpha)(b) = 1/3 sum_j a_{j, j+1} (grad phi_{j+1} - grad phi_j))."""
    g = geometry.grads if dtype is None else geometry.grads.astype(dtype)
    return _coefficients(g, geometry.face_signs)


def _coefficients(grads, face_signs):
    """:func:`whitney_coefficients` of (f, 3, 2) gradients and (f, 3) edge signs."""
    s = face_signs.astype(grads.dtype)
    return (jnp.roll(grads, -1, axis=1) - grads) * (s[..., None] / 3.0)


def _whitney_rows(evecs, grads, face_signs, face_edges):
    """(f, 2, k) :func:`whitney_by_face` of the faces whose (f, 3, 2) gradients, (f, 3) signs
    and (f, 3) edge ids are given (all faces, or one block of them)."""
    D = _coefficients(grads.astype(evecs.dtype), face_signs)  # (f, 3, 2)
    rows = evecs.at[face_edges].get(mode="promise_in_bounds")  # (f, 3, k); edge ids are in
    # bounds by construction (face_geometry), so no clamping code
    return sum(rows[:, j, None, :] * D[:, j, :, None] for j in range(3))


@jax.jit
def whitney_by_face(evecs: Float[Array, "e k"], geometry: FaceGeometry) -> Float[Array, "f 2 k"]:
    """(f, 2, k) Whitney interpolants of the k 1-forms ``evecs`` (e, k) at the barycenters, in
    each face's frame, face-major: the fastest layout to build and to read here (a gather of
    each face's three edge rows of ``evecs``, k contiguous values each, and a 3 x 2 product
    per face; no transpose anywhere)."""
    return _whitney_rows(evecs, geometry.grads, geometry.face_signs, geometry.face_edges)


@jax.jit
def whitney_vectors(evecs: Float[Array, "e k"], geometry: FaceGeometry) -> Float[Array, "k f 2"]:
    """(k, f, 2) Whitney interpolants of the k 1-forms ``evecs`` (e, k) at the barycenters, in
    each face's frame (units: the 1-form's units times L^-1): :func:`whitney_by_face`
    transposed to one vector per (form, face)."""
    return jnp.transpose(whitney_by_face(evecs, geometry), (2, 0, 1))


@jax.jit
def to_ambient(vectors: Float[Array, "k f 2"], geometry: FaceGeometry) -> Float[Array, "k f 3"]:
    """(k, f, 2) face-frame vectors -> (k, f, 3) ambient vectors (tangent to each face)."""
    return jnp.einsum("kfa,fad->kfd", vectors, geometry.frames.astype(vectors.dtype))


# ---------------------------------------------------------------------- kernels
@jax.jit
def ghks(evals: Float[Array, " k"], vectors: Float[Array, "k f d"], ts: Float[Array, " t"],
         weights: Float[Array, " k"] | None = None) -> Float[Array, "t f d d"]:
    """(t, f, d, d) generalized heat kernel K1(t)_f = sum_i w_i exp(-lam_i t) v_i(f) v_i(f)^T.

    Args:
        evals: (k,) Delta1 eigenvalues.
        vectors: (k, f, d) eigenforms at the barycenters (:func:`whitney_vectors`).
        ts: (t,) time scales.
        weights: optional (k,) per-eigenpair weights (differentiable; 0 drops a pair).
    """
    k, f, d = vectors.shape
    W = heat_weights(evals, ts, weights).astype(vectors.dtype)
    iu, ju = jnp.triu_indices(d)  # the d (d + 1) / 2 distinct entries of a symmetric tensor
    upper = (vectors[:, :, iu] * vectors[:, :, ju]).reshape(k, -1)
    S = (W @ upper).reshape(len(ts), f, len(iu))
    K = jnp.zeros((len(ts), f, d, d), S.dtype).at[:, :, iu, ju].set(S)
    return K.at[:, :, ju, iu].set(S)


def _safe_sqrt(x):
    # sqrt with a finite (zero) gradient at 0, where the two eigenvalues coincide
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def _invariants3(a, b, c, terms: int = 1) -> Invariants:
    """Invariants of [[a, b], [b, c]] (closed form: see :func:`invariants`), its entries each a
    sum of ``terms`` products (the heat kernel's k eigenpairs).

    The larger eigenvalue m + r has no cancellation (m, r >= 0 for a PSD tensor); the smaller is
    det / larger, not m - r, which cancels when the tensor is nearly rank one (large t) and went
    below zero in float32. The determinant a c - b^2 of a PSD tensor is >= 0, but its computed
    entries each carry round-off of up to about ``terms`` eps of their size, so a c - b^2 can
    come out slightly negative. A value in [-tol, 0) with

        tol = (terms + 2) eps (|a c| + b^2)    (eps of the dtype: 1.2e-7 in float32)

    is round-off of a zero and is set to 0 (then so is the smaller eigenvalue); anything more
    negative is a tensor that is truly indefinite (negative weights) and is kept as computed,
    as are m -/+ r for it."""
    half = 0.5 * (a - c)
    r = _safe_sqrt(half * half + b * b)
    m = 0.5 * (a + c)
    larger = m + r
    raw_det = a * c - b * b
    eps = jnp.finfo(jnp.result_type(raw_det)).eps
    tol = (terms + 2) * eps * (jnp.abs(a * c) + b * b)
    det = jnp.where((raw_det < 0) & (raw_det >= -tol), 0.0, raw_det).astype(raw_det.dtype)
    psd = (det >= 0) & (larger > 0)
    smaller = jnp.where(psd, det / jnp.where(psd, larger, 1.0), m - r)
    return Invariants(smaller=smaller, larger=larger, trace=a + c, det=det)


@jax.jit
def invariants(K: Float[Array, "... 2 2"]) -> Invariants:
    """Smaller and larger eigenvalue, trace and determinant of symmetric 2x2 tensors (..., 2, 2).

    Closed form: with m = tr/2 and r = hypot((a - c)/2, b), the larger eigenvalue is m + r and
    the smaller det / (m + r) (equal to m - r, without its cancellation when the tensor is
    nearly rank one). r is computed from the entries directly (not as sqrt(m^2 - det)), so it
    stays accurate when the two eigenvalues are close, as on round surfaces. A determinant
    below zero by no more than round-off is 0 (the bound: :func:`_invariants3`), so a PSD
    tensor's invariants are >= 0 in float32 too.
    """
    return _invariants3(K[..., 0, 0], 0.5 * (K[..., 0, 1] + K[..., 1, 0]), K[..., 1, 1])


#: Faces per block of :func:`ghks_invariants` when no ``chunk`` is given.
DEFAULT_CHUNK = 16384


@partial(jax.jit, static_argnames=("chunk",))
def ghks_invariants(evals: Float[Array, " k"], vectors: Float[Array, "k f 2"],
                    ts: Float[Array, " t"], weights: Float[Array, " k"] | None = None,
                    chunk: int | None = DEFAULT_CHUNK) -> Invariants:
    """The invariants of K1(t) for every face, (t, f) each, from (k, f, 2) vectors
    (:func:`whitney_vectors`); :func:`ghks_invariants_by_face` takes the face-major layout.

    Never holds the (t, f, 2, 2) tensor: faces are processed ``chunk`` at a time in one
    compiled loop, each block one matrix product (t, k) @ (k, 3 chunk) over the three distinct
    entries of v v^T followed by the closed-form invariants while the block is in cache,
    written in place into the (4, t, f) result. Besides inputs and outputs, memory is about
    ``(3 k + 7 t) * chunk`` floats. ``chunk=None`` does all faces in one product."""
    if vectors.shape[-1] != 2:
        raise ValueError("ghks_invariants needs face-frame vectors (k, f, 2)")
    return _invariant_blocks(heat_weights(evals, ts, weights), vectors, chunk, face_axis=1)


@partial(jax.jit, static_argnames=("chunk",))
def ghks_invariants_by_face(evals: Float[Array, " k"], vectors: Float[Array, "f 2 k"],
                            ts: Float[Array, " t"], weights: Float[Array, " k"] | None = None,
                            chunk: int | None = DEFAULT_CHUNK) -> Invariants:
    """:func:`ghks_invariants` of face-major vectors (f, 2, k) (:func:`whitney_by_face`)."""
    if vectors.shape[1] != 2:
        raise ValueError("ghks_invariants_by_face needs face-major vectors (f, 2, k)")
    return _invariant_blocks(heat_weights(evals, ts, weights), vectors, chunk, face_axis=0)


@partial(jax.jit, static_argnames=("chunk", "by_face"))
def spectral_invariants(W: Float[Array, "t k"], vectors, chunk: int | None = DEFAULT_CHUNK,
                        by_face: bool = False) -> Invariants:
    """The invariants of sum_i W[t, i] v_i(f) v_i(f)^T for any (t, k) spectral weights ``W``
    (the heat kernel's are exp(-lam_i t); the wave kernel's band-pass filters in log lam,
    :mod:`jghks.kernels.wave`), from (k, f, 2) vectors or, ``by_face``, (f, 2, k)."""
    return _invariant_blocks(W.astype(vectors.dtype), vectors, chunk, face_axis=0 if by_face else 1)


def _face_major_invariants(W, v) -> Invariants:
    """The invariants, (t, c) each, of sum_i W[t, i] v_i v_i^T on a block of c faces whose
    vectors are face-major (c, 2, k): one product (t, k) @ (3c, k)^T over the three distinct
    entries, then the closed form."""
    x, y = v[:, 0], v[:, 1]
    P = jnp.concatenate([x * x, x * y, y * y], axis=0)
    S = jax.lax.dot_general(W, P, (((1,), (1,)), ((), ())))
    c = x.shape[0]
    return _invariants3(S[:, :c], S[:, c:2 * c], S[:, 2 * c:], terms=W.shape[1])


def _invariant_blocks(W, vectors, chunk, face_axis: int) -> Invariants:
    """The loop of :func:`ghks_invariants` for (t, k) weights ``W``, for vectors (k, f, 2)
    (``face_axis=1``) or (f, 2, k) (``face_axis=0``)."""
    f = vectors.shape[face_axis]
    W = W.astype(vectors.dtype)
    nt = W.shape[0]

    def block(v):  # a block of c faces -> (4, t, c)
        if face_axis == 0:
            return jnp.stack(_face_major_invariants(W, v))
        x, y = v[..., 0], v[..., 1]  # (k, c, 2): (t, k) @ (k, 3c)
        S = W @ jnp.concatenate([x * x, x * y, y * y], axis=1)
        c = x.shape[1]
        return jnp.stack(_invariants3(S[:, :c], S[:, c:2 * c], S[:, 2 * c:], terms=W.shape[1]))

    if chunk is None or chunk >= f:
        return Invariants(*block(vectors))
    n, rest = divmod(f, chunk)  # n whole blocks in the loop, then the rest (no padded copy)

    def body(i, out):
        v = jax.lax.dynamic_slice_in_dim(vectors, i * chunk, chunk, axis=face_axis)
        return jax.lax.dynamic_update_slice_in_dim(out, block(v), i * chunk, axis=2)

    out = jax.lax.fori_loop(0, n, body, jnp.zeros((4, nt, f), vectors.dtype))
    if rest:
        tail = jax.lax.slice_in_dim(vectors, n * chunk, f, axis=face_axis)
        out = jax.lax.dynamic_update_slice_in_dim(out, block(tail), n * chunk, axis=2)
    return Invariants(*out)


class NormalizedGHKS(NamedTuple):
    """The GHKS's primary arrays (:func:`ghks_normalized`)."""

    smaller: jax.Array  # (t, f) smaller eigenvalue of K1(t) over int_M tr K1(t)
    larger: jax.Array  # (t, f) larger eigenvalue of K1(t) over int_M tr K1(t)
    integrated_trace: jax.Array  # (t,) int_M tr K1(t)


@partial(jax.jit, static_argnames=("chunk",))
def ghks_normalized(evals: Float[Array, " k"], evecs: Float[Array, "e k"],
                    geometry: FaceGeometry, ts: Float[Array, " t"],
                    weights: Float[Array, " k"] | None = None,
                    chunk: int | None = DEFAULT_CHUNK) -> NormalizedGHKS:
    """The normalized smaller and larger invariants of K1(t) on every face and int_M tr K1(t),
    straight from the (e, k) Delta1 eigenvectors: what the signature program stores.

    Equal to :func:`whitney_by_face`, :func:`ghks_invariants_by_face`, :func:`integrated_trace`
    and the division, without their intermediate arrays: faces are processed ``chunk`` at a
    time, each block's Whitney vectors built from its edges' rows of ``evecs`` and dropped
    after its product, so besides the inputs and the two (t, f) outputs the memory is about
    ``(6 k + 7 t) * chunk`` floats (no (f, 2, k) vectors, no (4, t, f) invariants). The trace
    integral comes first, from per-eigenform sums (int tr K1(t) = sum_i w_i exp(-lam_i t)
    sum_f area_f |v_i(f)|^2), so the second pass divides each block as it is made. Where the
    integral is 0 (every pair padding) the invariants are divided by 1."""
    return _ghks_normalized(evals, evecs, geometry.grads, geometry.face_signs,
                            geometry.face_edges, geometry.areas, ts, weights, chunk)


def _ghks_normalized(evals, evecs, grads, signs, edges, areas, ts, weights, chunk,
                     total=lambda x: x) -> NormalizedGHKS:
    """The body of :func:`ghks_normalized` on the face arrays; ``total`` completes the
    per-eigenform sums (a sum over devices when the faces are split)."""
    dtype = evecs.dtype
    W = heat_weights(evals, ts, weights).astype(dtype)
    areas = areas.astype(dtype)
    f, nt = areas.shape[0], W.shape[0]
    if f == 0:  # no faces: no block to trace (the loops below trace their body even for n = 0)
        return NormalizedGHKS(jnp.zeros((nt, 0), dtype), jnp.zeros((nt, 0), dtype),
                              jnp.zeros(nt, dtype))
    step = f if chunk is None or chunk >= f else chunk
    n, rest = divmod(f, step)

    def block(lo, size):
        sl = lambda x: jax.lax.dynamic_slice_in_dim(x, lo, size, axis=0)  # noqa: E731
        return _whitney_rows(evecs, sl(grads), sl(signs), sl(edges)), sl(areas)

    def norms(v, a):  # (k,) sum over the block's faces of area |v_i|^2
        return jnp.einsum("f,fak->k", a, v * v)

    def add_norms(i, q):
        return q + norms(*block(i * step, step))

    q = jax.lax.fori_loop(0, n, add_norms, jnp.zeros(evecs.shape[1], dtype))
    if rest:
        q = q + norms(*block(n * step, rest))
    integral = W @ total(q)
    safe = jnp.where(integral > 0, integral, 1.0)[:, None]

    def invariants_of(v):  # (c, 2, k) -> two (t, c), divided by the integral
        inv = _face_major_invariants(W, v)
        return inv.smaller / safe, inv.larger / safe

    def put(out, lo, size):  # the two outputs are separate loop carries, updated in place
        v, _ = block(lo, size)
        return tuple(jax.lax.dynamic_update_slice_in_dim(o, b, lo, axis=1)
                     for o, b in zip(out, invariants_of(v)))

    out = jax.lax.fori_loop(0, n, lambda i, out: put(out, i * step, step),
                            (jnp.zeros((nt, f), dtype), jnp.zeros((nt, f), dtype)))
    if rest:
        out = put(out, n * step, rest)
    return NormalizedGHKS(*out, integral)


@jax.jit
def hks(evals: Float[Array, " k"], evecs: Float[Array, "v k"], ts: Float[Array, " t"],
        weights: Float[Array, " k"] | None = None) -> Float[Array, "t v"]:
    """(t, v) heat kernel signature k0(t, x) = sum_i w_i exp(-lam_i t) phi_i(x)^2.

    Args:
        evals: (k,) Delta0 eigenvalues; evecs: (v, k) mass-orthonormal eigenfunctions.
    """
    W = heat_weights(evals, ts, weights).astype(evecs.dtype)
    return W @ (evecs * evecs).T


# ---------------------------------------------------------------------- normalizations
@jax.jit
def hks_scaled(evals: Float[Array, " k"], evecs: Float[Array, "v k"], ts: Float[Array, " t"],
               weights: Float[Array, " k"] | None = None) -> Float[Array, "t v"]:
    """(t, v) HKS divided by the heat trace (Sun, Ovsjanikov & Guibas 2009).

    Both sums run on exp(-(lam - lam_min) t) (the ratio is unchanged), so at large t, where
    each underflows, the ratio tends to the first eigenfunctions' own instead of 0 / 0."""
    rel = evals - jnp.min(evals)
    return hks(rel, evecs, ts, weights) / heat_trace(rel, ts, weights)[:, None]


@jax.jit
def integrated_trace(trace: Float[Array, "t f"], areas: Float[Array, " f"]) -> Float[Array, " t"]:
    """(t,) int_M tr K1(t) ~ sum_f area_f tr K1(t)_f (barycenter quadrature)."""
    return trace @ areas.astype(trace.dtype)


@jax.jit
def normalize_by_trace(invariants_: Invariants, areas: Float[Array, " f"]) -> Invariants:
    """Every invariant divided by int_M tr K1(t), as the paper plots them (docs/method.md §6).

    At time scales where K1 underflows (exp(-lam_1 t) below the float range) the ratio is 0 / 0
    here; :func:`jghks.all_signatures` (and ``compute_signatures``) compute it relative to the
    smallest eigenvalue and stay finite there."""
    total = integrated_trace(invariants_.trace, areas)[:, None]
    return Invariants(*(x / total for x in invariants_))


def face_to_vertex(values: Float[Array, "... f"], faces_or_geometry,
                   areas: Float[Array, " f"] | None = None,
                   n_verts: int | None = None) -> Float[Array, "... v"]:
    """(..., f) per-face values -> (..., v) area-weighted averages over each vertex's faces
    (0 at a vertex with no face of positive area, such as a padded one).

    ``face_to_vertex(values, geometry)`` with a :class:`jghks.FaceGeometry` reads its vertex
    slots (:func:`jghks.bridge.geometry.vertex_slots`): a gather per slot row, 4x faster on
    XLA's CPU backend than ``face_to_vertex(values, faces, areas, n_verts)``, the scatter-add
    of every face corner (for faces and areas without a geometry). Same numbers, to round-off."""
    if isinstance(faces_or_geometry, FaceGeometry):
        if areas is not None or n_verts is not None:
            raise TypeError("face_to_vertex(values, geometry) takes no areas or n_verts")
        return _slot_average(values, faces_or_geometry)
    if areas is None or n_verts is None:
        raise TypeError("face_to_vertex(values, faces, areas, n_verts): give areas and n_verts "
                        "(or a FaceGeometry in place of the faces)")
    return _corner_average(values, faces_or_geometry, areas, n_verts)


@partial(jax.jit, static_argnames=("n_verts",))
def _corner_average(values, faces, areas, n_verts: int):
    """:func:`face_to_vertex` by a scatter-add of every face corner."""
    w = areas.astype(values.dtype)
    corner_vertex = faces.reshape(-1)
    weighted = jnp.repeat(values * w, 3, axis=-1)  # each face counted at its three corners
    num = jax.ops.segment_sum(jnp.moveaxis(weighted, -1, 0), corner_vertex, n_verts)
    den = jax.ops.segment_sum(jnp.repeat(w, 3), corner_vertex, n_verts)
    safe = jnp.where(den > 0, den, 1.0)
    return jnp.where(den > 0, jnp.moveaxis(num, 0, -1) / safe, 0.0)


@jax.jit
def _slot_average(values, geometry: FaceGeometry):
    """:func:`face_to_vertex` from the geometry's vertex slots: one gather per slot row and a
    weighted sum, then the few extra slots of vertices of degree > 8 added to their vertex
    (3-4x faster than the scatter-add of every corner on XLA's CPU backend; padded slots
    weigh 0).

    The two sets of slots are gathered apart: one gather over all of them, sliced afterwards,
    made XLA's scatter of the extra ones 7x slower (measured)."""
    v = geometry.n_verts
    index, weight = geometry.slot_faces, geometry.slot_weights.astype(values.dtype)

    def rows(i, w):  # (width, n) slots -> (..., n) weighted sums; the indices are in bounds
        # by construction (no clamping code: faster to compile and to run)
        return sum(values.at[..., i[j]].get(mode="promise_in_bounds") * w[j]
                   for j in range(i.shape[0]))

    out = rows(index[:, :v], weight[:, :v])
    if geometry.slot_owner.shape[0]:
        out = out.at[..., geometry.slot_owner].add(rows(index[:, v:], weight[:, v:]),
                                                   mode="promise_in_bounds")
    return out


