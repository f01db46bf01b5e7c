"""Block thick-restart Lanczos for the shift-inverted generalized eigenproblem.

The operator is ``op(X) = (K - sigma M)^-1 M X`` (applied to a block of vectors), self-adjoint
in the M inner product; its largest eigenvalues theta are the pencil's eigenvalues nearest sigma
from above, lam = sigma + 1 / theta.

Why not ARPACK: its implicit restarts apply each shift as Givens rotations to the whole basis
(BLAS-1), and it orthogonalizes one vector at a time (BLAS-2, memory bound); on these problems
that cost more than the sparse solves. Here a block of ``block`` vectors advances at once: one
multi-right-hand-side solve, Gram-Schmidt against the basis as matrix products (BLAS-3), and a
thick restart that keeps the best Ritz vectors with one matrix product (Wu & Simon 2000;
block form as in Zhou & Saad 2008). The projected matrix is rebuilt from explicit full
re-orthogonalization, so no recurrence has to stay accurate.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


class LanczosNoConvergence(RuntimeError):
    pass


def _m_orthonormalize(W, MW):
    """Cholesky QR, twice, in the M inner product: Q = W R^-1 with Q^T M Q = I, and M Q.
    Returns (None, None, None) when W is (numerically) rank deficient."""
    R = np.eye(W.shape[1])
    for _ in range(2):
        G = W.T @ MW
        G = 0.5 * (G + G.T)
        try:
            C = np.linalg.cholesky(G)
        except np.linalg.LinAlgError:
            return None, None, None
        if np.min(np.diag(C)) <= 1e-10 * np.max(np.diag(C)):
            return None, None, None
        W = scipy.linalg.solve_triangular(C, W.T, lower=True).T
        MW = scipy.linalg.solve_triangular(C, MW.T, lower=True).T
        R = C.T @ R
    return W, MW, R


def largest_eigenpairs(solve_op, M, nev, ncv, V0, tol=1e-12, max_restarts=300):
    """The ``nev`` largest eigenpairs (theta descending, X M-orthonormal) of
    ``X -> solve_op(M X)``.

    Args:
        solve_op: B (n, b) -> (K - sigma M)^-1 B (then an M-orthogonal projector, if any).
        M: the mass matrix (sparse, SPD).
        nev: wanted pairs; ncv: basis size (rounded to a multiple of the block size).
        V0: (n, b) starting block (its width is the block size).
        tol: convergence when the Ritz residual norm <= tol * theta.
    """
    n, b = V0.shape
    nb = max(int(ncv) // b, (nev + b - 1) // b + 2)
    m = nb * b
    if m + b > n:
        raise ValueError(f"a basis of {m} + {b} vectors does not fit n = {n}")
    rng = np.random.default_rng(1)
    # V and M V side by side: Gram-Schmidt then needs no sparse products
    V = np.empty((n, m + b), order="F")
    MV = np.empty((n, m + b), order="F")
    H = np.zeros((m + b, m))
    W0 = np.array(V0, dtype=np.float64)
    Q, MQ, _ = _m_orthonormalize(W0, M @ W0)
    if Q is None:
        raise ValueError("the starting block is rank deficient")
    V[:, :b], MV[:, :b] = Q, MQ
    start = 0  # first column of the block to expand
    for _restart in range(max_restarts):
        for j in range(start, m, b):
            W = solve_op(MV[:, j : j + b])
            Vj, MVj = V[:, : j + b], MV[:, : j + b]
            coef = MVj.T @ W
            W -= Vj @ coef
            # always a second pass: after shift-invert the first one cancels most of W (tried
            # skipping it where it had not: no faster)
            c2 = MVj.T @ W
            W -= Vj @ c2
            coef += c2
            H[: j + b, j : j + b] = coef
            Q, MQ, R = _m_orthonormalize(W, M @ W)
            if Q is None:  # (near) invariant subspace: go on with fresh directions
                W = solve_op(M @ rng.standard_normal((n, b)))
                for _p in range(2):
                    W -= Vj @ (MVj.T @ W)
                Q, MQ, _ = _m_orthonormalize(W, M @ W)
                R = np.zeros((b, b))
            H[j + b : j + 2 * b, j : j + b] = R
            V[:, j + b : j + 2 * b], MV[:, j + b : j + 2 * b] = Q, MQ
        T = np.triu(H[:m, :m])
        T = T + np.triu(T, 1).T
        theta, Y = scipy.linalg.eigh(T)
        order = np.argsort(-theta)
        theta, Y = theta[order], Y[:, order]
        Rm = H[m : m + b, m - b : m]  # coupling of the basis to the next block
        resid = np.linalg.norm(Rm @ Y[m - b : m, :], axis=0)
        # relative to each Ritz value, but not below the rounding floor set by the largest one
        # (a zero mode's theta = 1 / |sigma| can exceed the nev-th by 1e5)
        floor = 64 * np.finfo(float).eps * np.abs(theta[0])
        if np.all(resid[:nev] <= np.maximum(tol * np.abs(theta[:nev]), floor)):
            return theta[:nev], V[:, :m] @ Y[:, :nev]
        keep = max(min(m - b, ((nev + m) // 2 // b) * b), ((nev + b - 1) // b) * b)
        V[:, :keep] = V[:, :m] @ Y[:, :keep]
        MV[:, :keep] = MV[:, :m] @ Y[:, :keep]
        V[:, keep : keep + b] = V[:, m : m + b]
        MV[:, keep : keep + b] = MV[:, m : m + b]
        H[:] = 0.0
        H[np.arange(keep), np.arange(keep)] = theta[:keep]
        start = keep
    raise LanczosNoConvergence(f"block Lanczos did not converge in {max_restarts} restarts")
