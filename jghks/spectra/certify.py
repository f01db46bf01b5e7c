"""Explicit residuals of returned eigenpairs: the certificate each solve record carries.

For a pair (lam, x) of ``K x = lam M x`` the relative residual is
``||K x - lam M x||_2 / (||K||_1 ||x||_2)``. It bounds the backward error: (lam, x) is an exact
eigenpair of a pencil within that relative distance of (K, M). ``K`` may be given as a matrix
or as a function ``X -> K X`` with an estimate of ``||K||_1`` (Delta1 on the exact-sequence
path is never assembled).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .spectrum import SolverError

#: Largest relative residual a returned pair may have (the solvers give 1e-16 .. 1e-11).
RESIDUAL_TOL = 1e-8


def norm1(K) -> float:
    """||K||_1 of a sparse matrix (exact), or estimated for a symmetric operator ``X -> K X``
    (scipy's onenormest: a few products with two-column blocks)."""
    if sp.issparse(K):
        return float(abs(K).sum(axis=0).max())
    apply, n = K
    op = spla.LinearOperator((n, n), matvec=apply, matmat=apply, rmatvec=apply, dtype=float)
    return float(spla.onenormest(op))


def residuals(apply_K: Callable[[np.ndarray], np.ndarray], M: sp.spmatrix, evals: np.ndarray,
              X: np.ndarray, norm_K: float) -> np.ndarray:
    """(k,) relative residuals of the columns of X (see the module docstring)."""
    if X.shape[1] == 0:
        return np.zeros(0)
    MX = M @ X
    MX *= evals
    R = apply_K(X)
    if R is X or not R.flags.writeable:  # an operator that hands back its input (K = I)
        R = R - MX
    else:  # in place: two (n, k) arrays, not four (fresh memory is slow on some VMs)
        R -= MX
    scale = max(norm_K, np.finfo(float).tiny) * np.sqrt(np.einsum("ik,ik->k", X, X))
    return np.sqrt(np.einsum("ik,ik->k", R, R)) / scale


def certify(info: dict, K, M: sp.spmatrix, evals: np.ndarray, X: np.ndarray,
            tol: float = 0.0) -> None:
    """Record the residuals of (evals, X) in ``info`` (``residuals``, ``residual_max``) and
    refuse the result when one exceeds :data:`RESIDUAL_TOL` (or 10 x the user's ``tol``)."""
    if sp.issparse(K):
        res = residuals(lambda Y: K @ Y, M, evals, X, norm1(K))
    else:
        apply, _ = K
        res = residuals(apply, M, evals, X, norm1(K))
    info.residuals = [float(r) for r in res]
    info.residual_max = float(res.max()) if len(res) else 0.0
    limit = max(RESIDUAL_TOL, 10.0 * tol)
    if info.residual_max > limit:
        j = int(np.argmax(res))
        raise SolverError(f"pair {j} (eigenvalue {evals[j]:.6g}) has relative residual "
                          f"{res[j]:.2g} > {limit:.0e}: the solve did not converge to it; "
                          "use method='direct' or solver=jghks.Dense(), and please report the "
                          "mesh")
