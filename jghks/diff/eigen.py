"""The k smallest eigenpairs of a pencil given by its values on fixed patterns, differentiable:
the forward solve is the certified host solver (:func:`jghks.spectra.eigenpairs`) through
``jax.pure_callback``; the reverse mode is a ``jax.custom_vjp`` (:func:`pencil_eigh`).

Reverse mode, for ``K phi_i = lam_i M phi_i`` with ``Phi^T M Phi = I`` and cotangents
``gl`` (k,) on the eigenvalues and ``G`` (n, k) on the eigenvectors (dA_i = dK - lam_i dM):

- eigenvalues, exactly: ``d lam_i = phi_i^T dA_i phi_i``;
- eigenvectors, in the computed set: ``d phi_i = sum_j phi_j (phi_j^T dA_i phi_i) /
  (lam_i - lam_j) - 1/2 (phi_i^T dM phi_i) phi_i`` for the pairs of distinct eigenvalues;
  inside a *cluster* (relative gap below :data:`CLUSTER_RTOL` of the largest eigenvalue) the
  eigenvectors are defined only up to a rotation, and only what the normalization fixes is
  kept: ``-1/2 (phi_j^T dM phi_i)`` for every pair of the cluster (the symmetric part of
  ``Phi_C^T M dPhi_C``); the rotation part is dropped;
- eigenvectors, out of the computed set (the adjoint method): ``x_i = P (K - lam_i M)^-1 P^T g_i``
  with ``P = I - Phi Phi^T M``, a shifted sparse solve on the host (one symmetric LU per
  cluster, projection, iterative refinement); it contributes ``-x_i^T dA_i phi_i``.

The cotangents on the K and M values then follow as sums of outer products read at the
pattern's entries. The forward solve computes :data:`EXTRA` pairs more than asked (and drops
them), so that the computed set does not end inside a cluster that the k-th eigenvalue belongs
to.

What is (not) differentiable: eigenvalues always (where simple, and sums over a cluster where
not); eigenvectors of simple eigenvalues; for a cluster of (numerically) equal eigenvalues, the
individual eigenvectors have **no gradient** (any rotation of them is an equally valid output);
what is correct are the gradients of quantities that do not change under rotations within the
cluster and that depend on the cluster's eigenvalues only through their sum or by a common
weight at equal eigenvalues (sums of eigenvalues, heat trace, the mass-weighted sums of HKS or
of GHKS traces, projectors onto the whole cluster, sum_i f(lam) phi_i phi_i^T for a fixed
weight). For functions whose weight f(lam_i) varies with lam_i (the heat kernel at one point)
an exact cluster also has a term f'(lam) phi_i^T dA phi_j (i != j) that the cotangents on
(lam, Phi) cannot express: it is missing (a cluster split by any asymmetry of the mesh, as
real meshes have, is not a cluster and is exact). A :class:`ClusterWarning` says when the
cotangent is not rotation-invariant inside a cluster.
"""

from __future__ import annotations

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ..linalg import factor
from ..spectra.solve import eigenpairs

#: Eigenvalues closer than this times the largest computed one form a cluster.
CLUSTER_RTOL = 1e-8
#: Pairs computed beyond k (and dropped) by the forward solve.
EXTRA = 6
#: Entries of a pattern processed at once when the cotangents are read off (memory bound).
CHUNK = 1 << 16


class ClusterWarning(UserWarning):
    """A cotangent that rotates the eigenvectors of a cluster: their gradient is undefined."""


def n_computed(k: int, n: int) -> int:
    return min(n, k + EXTRA)


@functools.partial(jax.custom_vjp, nondiff_argnums=(2, 3, 4))
def pencil_eigh(kvals, mvals, kpat, mpat, k: int):
    """(evals (k,), evecs (n, k)) of the pencil with values ``kvals`` on ``kpat`` and ``mvals``
    on ``mpat`` (:class:`~jghks.diff.topology.Pattern`), evecs mass-orthonormal, ascending
    eigenvalues (see the module docstring for the gradients)."""
    evals, evecs = _solve(kvals, mvals, kpat, mpat, k)
    return evals[:k], evecs[:, :k]


def _solve(kvals, mvals, kpat, mpat, k):
    n = kpat.n
    kc = n_computed(k, n)
    dtype = jnp.result_type(kvals, mvals)
    out = (jax.ShapeDtypeStruct((kc,), dtype), jax.ShapeDtypeStruct((n, kc), dtype))

    def host(kv, mv):
        return eigenpairs(kpat.csr(kv), mpat.csr(mv), kc)

    return host_call(host, out, kvals, mvals)


def _fwd(kvals, mvals, kpat, mpat, k):
    evals, evecs = _solve(kvals, mvals, kpat, mpat, k)
    return (evals[:k], evecs[:, :k]), (kvals, mvals, evals, evecs)


def _bwd(kpat, mpat, k, res, cts):
    kvals, mvals, evals, evecs = res
    gl, gv = cts
    kc = evals.shape[0]
    gl = jnp.zeros((kc,), evals.dtype).at[:k].set(gl)
    gv = jnp.zeros(evecs.shape, evecs.dtype).at[:, :k].set(gv)
    out = (jax.ShapeDtypeStruct(kvals.shape, kvals.dtype),
           jax.ShapeDtypeStruct(mvals.shape, mvals.dtype))

    def host(kv, mv, lam, phi, g_lam, g_phi):
        return value_cotangents(kpat, mpat, kv, mv, lam, phi, g_lam, g_phi)

    return host_call(host, out, kvals, mvals, evals, evecs, gl, gv)


pencil_eigh.defvjp(_fwd, _bwd)


def host_call(host, out, *args):
    """``jax.pure_callback(host, out, *args)`` (sequential under vmap) with float64 arguments
    and results handed over as raw bytes: under ``jit``, JAX converts a callback's arguments
    and results to the x64 setting of the thread that runs the callback, which a local
    ``jax.enable_x64`` context does not reach (float64 became float32 there)."""
    raw = [np.dtype(o.dtype) == np.float64 for o in out]
    specs = tuple(jax.ShapeDtypeStruct(o.shape + (8,), np.uint8) if r else o
                  for o, r in zip(out, raw))
    wide = [jnp.asarray(a).dtype == jnp.float64 for a in args]
    packed = [jax.lax.bitcast_convert_type(a, jnp.uint8) if w else a for a, w in zip(args, wide)]

    def wrapped(*a):
        a = [np.ascontiguousarray(x).view(np.float64)[..., 0] if w else np.asarray(x)
             for x, w in zip(a, wide)]
        res = host(*a)
        return tuple(np.ascontiguousarray(x, np.float64).view(np.uint8).reshape(o.shape)
                     if r else np.asarray(x, o.dtype) for x, o, r in zip(res, specs, raw))

    res = jax.pure_callback(wrapped, specs, *packed, vmap_method="sequential")
    return tuple(jax.lax.bitcast_convert_type(x, jnp.float64) if r else x
                 for x, r in zip(res, raw))


# ---------------------------------------------------------------------- host side
def clusters(lam: np.ndarray, rtol: float = CLUSTER_RTOL) -> np.ndarray:
    """(k,) cluster label of each (ascending) eigenvalue: a new cluster starts where the gap to
    the previous one exceeds ``rtol`` times the largest |eigenvalue|."""
    tol = rtol * float(np.max(np.abs(lam))) if len(lam) else 0.0
    return np.concatenate([[0], np.cumsum(np.diff(lam) > tol)]).astype(np.int64)


def value_cotangents(kpat, mpat, kv, mv, lam, phi, g_lam, g_phi):
    """(K values cotangent, M values cotangent) of the eigenpairs' cotangents (module docstring)."""
    lam = np.asarray(lam, np.float64)
    phi = np.asarray(phi, np.float64)
    g_lam = np.asarray(g_lam, np.float64)
    g_phi = np.asarray(g_phi, np.float64)
    labels = clusters(lam)
    same = labels[:, None] == labels[None, :]
    F = g_phi.T @ phi  # F[i, j] = g_i^T phi_j
    gap = lam[:, None] - lam[None, :]
    C = np.where(same, 0.0, F / np.where(same, 1.0, gap))  # C[i, j]: coefficient of phi_j (x) phi_i
    _warn_rotation(F, same)
    Ck = np.diag(g_lam) + C.T
    Cm = -np.diag(lam * g_lam) - (lam[:, None] * C).T - 0.5 * np.where(same, F, 0.0).T
    X = None
    if np.any(g_phi):
        K, M = kpat.csr(kv), mpat.csr(mv)
        X = out_of_set(K, M, lam, phi, g_phi, labels)
    kbar = _read(kpat, phi, Ck, phi, None if X is None else -X)
    mbar = _read(mpat, phi, Cm, phi, None if X is None else X * lam)
    return kbar, mbar


def _read(pat, left, C, right, extra):
    """At every entry (r, c): sum_{j,i} left[r, j] C[j, i] right[c, i] + sum_i extra[r, i] right[c, i]."""
    A = left @ C
    if extra is not None:
        A = A + extra
    out = np.empty(pat.nnz)
    rows, cols = pat.rows, pat.indices
    for s in range(0, pat.nnz, CHUNK):
        e = min(s + CHUNK, pat.nnz)
        out[s:e] = np.einsum("pk,pk->p", A[rows[s:e]], right[cols[s:e]])
    return out


def _warn_rotation(F, same):
    off = same & ~np.eye(len(F), dtype=bool)
    if not off.any():
        return
    anti = np.abs(np.where(off, F - F.T, 0.0)).max()
    ref = np.abs(np.where(same, F, 0.0)).max()
    if anti > 1e-6 * max(ref, np.finfo(float).tiny) and ref > 0:
        warnings.warn(
            "the eigenvector cotangent rotates the eigenvectors of a cluster of equal "
            f"eigenvalues (antisymmetric part {anti:.3g} of {ref:.3g}): the eigenvectors of a "
            "cluster have no gradient, only rotation-invariant functions of them do; this part "
            "is dropped.", ClusterWarning, stacklevel=2)


def out_of_set(K, M, lam, phi, g_phi, labels, refine: int = 3):
    """(n, k) x_i = P (K - lam_i M)^-1 P^T g_i for the columns with g_i != 0 (0 elsewhere)."""
    MPhi = M @ phi
    R = g_phi - MPhi @ (phi.T @ g_phi)  # P^T g: free of the computed eigenvectors
    X = np.zeros_like(g_phi)
    scale = max(float(np.max(np.abs(lam))), np.finfo(float).tiny)
    active = np.flatnonzero(np.any(g_phi != 0, axis=0))
    for label in np.unique(labels[active]):
        cols = active[labels[active] == label]
        sigma = float(np.mean(lam[cols]))
        solve = _factor(K, M, sigma, scale)
        B = R[:, cols]
        Y = _project(solve(B), phi, MPhi)
        norm = np.linalg.norm(B) or 1.0
        for _ in range(refine):  # against each column's own lam_i, not the common shift
            res = B - (K @ Y - (M @ Y) * lam[cols])
            res -= MPhi @ (phi.T @ res)
            if np.linalg.norm(res) <= 1e-13 * norm:
                break
            Y += _project(solve(res), phi, MPhi)
        X[:, cols] = Y
    return X


def _project(Y, phi, MPhi):
    return Y - phi @ (MPhi.T @ Y)


def _factor(K, M, sigma, scale):
    """A solve with K - sigma M (symmetric LU), nudged off sigma if that is exactly singular."""
    for nudge in (0.0, 1e-10, 1e-8):
        try:
            lu = factor.symmetric_lu((K - (sigma - nudge * scale) * M).tocsc())
        except factor.FactorizationError:
            continue
        return lambda b: np.asarray(lu.solve(np.ascontiguousarray(b)))
    raise factor.FactorizationError(f"K - {sigma:.6g} M could not be factored")
