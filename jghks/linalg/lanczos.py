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

Gram-Schmidt, the largest cost: in exact arithmetic a new block couples only to the previous
one (the three-term recurrence), and after a thick restart to every kept vector. So the first
pass runs against just those (cheap), and one full pass then removes the round-off along the
rest of the basis. Because the first pass already took out the large components, one full pass
is enough; a second one runs only when the full pass removed a sizable part of a column (the
"twice is enough" test of Daniel, Gragg, Kaufman & Stewart 1976, read off the Gram matrix that
the orthonormalization forms anyway). This halves the memory traffic over the basis, which
bounds the speed here, against two full passes.
"""

from __future__ import annotations

import concurrent.futures

import numpy as np
import scipy.linalg
from scipy.linalg import blas


class LanczosNoConvergence(RuntimeError):
    pass


# A full pass that leaves less than this fraction of a column's M-norm is repeated.
REORTH_ETA = 0.5
# Wanted pairs converge to ``tol``; the extra ones (margin) only to this, which places them well
# enough to pick an inertia-check point between clusters.
MARGIN_TOL = 1e-6


def _inv_lower(C: np.ndarray) -> np.ndarray:
    return scipy.linalg.solve_triangular(C, np.eye(len(C)), lower=True, check_finite=False)


def _cholesky(G: np.ndarray) -> np.ndarray | None:
    G = 0.5 * (G + G.T)
    try:
        C = np.linalg.cholesky(G)
    except np.linalg.LinAlgError:
        return None
    d = np.diag(C)
    if np.min(d) <= 1e-10 * np.max(d):
        return None
    return C


def _m_orthonormalize(W, MW, G, out_W, out_MW):
    """Cholesky QR in the M inner product, repeated once unless already orthonormal: writes
    Q = W R^-1 (Q^T M Q = I) into ``out_W`` and M Q into ``out_MW`` (``None`` when M is the
    identity); ``G = W^T M W`` is given. Returns R, or None when W is (numerically) rank
    deficient. W and MW are scratch space afterwards (overwritten by the second pass)."""
    C = _cholesky(G)
    if C is None:
        return None
    Ci = _inv_lower(C)
    np.matmul(W, Ci.T, out=out_W)
    if out_MW is not None:
        np.matmul(MW, Ci.T, out=out_MW)
    R = C.T
    G2 = out_W.T @ (out_W if out_MW is None else out_MW)
    if np.max(np.abs(G2 - np.eye(len(G2)))) > 1e-13:  # CholQR2 (Yamamoto et al. 2015)
        C2 = _cholesky(G2)
        if C2 is None:
            return None
        C2i = _inv_lower(C2)
        np.matmul(out_W, C2i.T, out=W)  # into the scratch: no fresh (n, b) memory
        out_W[...] = W
        if out_MW is not None:
            np.matmul(out_MW, C2i.T, out=MW)
            out_MW[...] = MW
        R = C2.T @ R
    return R


def _rotate_in_place(X, m, Y, rows=2048, pool=None):
    """X[:, :k] = X[:, :m] @ Y (Y is m x k, k <= m) in blocks of rows: the new columns overwrite
    the old ones without a second basis in memory (a block of rows is read whole before it is
    written), and each block is still one matrix product, into a reused buffer (fresh memory
    for each block's product cost more than the product on the VM measured). With a ``pool``
    (one worker thread) every other block runs there: the products are compute bound, so the
    second core halves them."""
    k = Y.shape[1]
    starts = list(range(0, X.shape[0], rows))
    step = 2 if pool is not None and len(starts) > 1 else 1

    def blocks(first):
        buf = np.empty((min(rows, X.shape[0]), k), order="F")
        for r in starts[first::step]:
            part = X[r : r + rows, :m]
            out = buf[: part.shape[0]]
            np.matmul(part, Y, out=out)
            X[r : r + rows, :k] = out

    other = pool.submit(blocks, 1) if step == 2 else None
    try:
        blocks(0)
    finally:
        if other is not None:
            other.result()


def _subtract(W, V, c):
    """W -= V @ c in place (one BLAS call, no temporary)."""
    return blas.dgemm(-1.0, V, c, 1.0, W, overwrite_c=True)


def _project(W, V):
    """V^T W, computed as (W^T V)^T: the same numbers, but BLAS streams the tall V faster in
    this orientation (2.8 against 4.0 ms for an 11533 x 224 basis here)."""
    return (W.T @ V).T


#: A direction of a new block is deficient when its M-norm after orthogonalization is below
#: this fraction of the block's norm before it (what is left is round-off).
DEFLATE_RTOL = 1e-10


def _deflate(W, G, scale2, V, MV, out_W, out_MW, mass, fresh, rng):
    """Column-wise deflation of a rank-deficient new block W (``G = W^T M W``): keep its
    numerically independent directions and replace only the deficient ones by fresh
    directions (``fresh(F)``: the operator applied to random vectors, so they stay in its
    range), M-orthogonal to the basis V and to the kept ones. Writes the new block into
    ``out_W`` / ``out_MW`` and returns the coupling R with W = Q R up to the dropped part, whose
    norm is below DEFLATE_RTOL times the block's: the Lanczos relation, and with it the
    residual estimate, stays valid to that accuracy (replacing the whole block and setting
    R = 0 would break both)."""
    n, b = W.shape
    lam, U = np.linalg.eigh(0.5 * (G + G.T))
    good = lam > DEFLATE_RTOL**2 * scale2
    g = int(good.sum())
    root = np.sqrt(lam[good])
    block = np.empty((n, b), order="F")
    block[:, :g] = W @ (U[:, good] / root)  # M-orthonormal up to round-off
    if g < b:
        F = fresh(rng.standard_normal((n, b - g)))
        for _p in range(2):
            F = _subtract(F, V, MV.T @ F)
            if g:
                F -= block[:, :g] @ (mass(block[:, :g]).T @ F)
        block[:, g:] = F
    Mblock = mass(block)
    R2 = _m_orthonormalize(block, Mblock, block.T @ Mblock, out_W, out_MW)
    if R2 is None:
        raise LanczosNoConvergence("could not extend the Krylov basis")
    # W ~ block[:, :g] diag(root) U_g^T = Q R2[:, :g] diag(root) U_g^T
    return R2[:, :g] @ (root[:, None] * U[:, good].T)


def _extend(solve_op, mass, V, MV, H, start, m, b, rng):
    """Grow the basis from column ``start`` to ``m`` (blocks of b), recording the projections
    in H: each new block is the operator applied to the last one, made M-orthogonal to the
    basis (a local pass, then full passes) and M-orthonormalized, or deflated column-wise."""
    identity = MV is V
    for j in range(start, m, b):
        W = np.asfortranarray(solve_op(MV[:, j : j + b]))
        Vj, MVj = V[:, : j + b], MV[:, : j + b]
        out_W = V[:, j + b : j + 2 * b]
        out_MW = None if identity else MV[:, j + b : j + 2 * b]
        coef = np.zeros((j + b, b))
        # local pass: the previous block, or after a restart everything kept
        lo = 0 if j == start else j - b
        c = _project(W, MVj[:, lo:])
        W = _subtract(W, Vj[:, lo:], c)
        coef[lo:] += c
        removed = np.sum(c * c, axis=0)  # squared norms taken out (Pythagoras)
        R = None
        for _pass in range(3):  # full passes: one, rarely two or three
            c = _project(W, MVj)
            W = _subtract(W, Vj, c)
            coef += c
            removed += np.sum(c * c, axis=0)
            MW = mass(W)
            G = W.T @ MW
            if np.all(np.diag(G) >= REORTH_ETA**2 * (np.diag(G) + np.sum(c * c, axis=0))):
                R = _m_orthonormalize(W, MW, G, out_W, out_MW)
                break
        H[: j + b, j : j + b] = coef
        if R is None:  # (near) invariant subspace in some columns: deflate those only
            scale2 = float(np.max(np.diag(G) + removed))  # the new block's norm before
            R = _deflate(W, G, scale2, Vj, MVj, out_W, out_MW, mass,
                         lambda F: np.asfortranarray(solve_op(mass(F))), rng)
        H[j + b : j + 2 * b, j : j + b] = R


def largest_eigenpairs(solve_op, M, nev, ncv, V0, tol=1e-12, max_restarts=300, nconv=None,
                       on_restart=None, threads=1):
    """The ``nev`` largest eigenpairs (theta descending, X M-orthonormal) of
    ``X -> solve_op(M X)``.

    Args:
        solve_op: B (n, b) -> (K - sigma M)^-1 B (then an M-orthogonal projector, if any).
        M: the mass matrix (sparse, SPD), or None for the identity (a standard problem: then
            the basis is its own M-image and is stored once).
        nev: wanted pairs; ncv: basis size (rounded to a multiple of the block size).
        V0: (n, b) starting block (its width is the block size).
        tol: convergence when the Ritz residual norm <= tol * theta, for the first ``nconv``
            pairs (default all ``nev``); the others to :data:`MARGIN_TOL`.
        on_restart: called with the Ritz values (descending) at each restart, i.e. whenever
            the basis has not yet converged (the caller may start work that needs estimates);
            after the restart's rotation, so that the rotation has both cores.
        threads: 2 runs half of each restart rotation in a worker thread.

    ``solve_op``'s result is consumed before its next call, so it may return the same memory
    each time.
    """
    n, b = V0.shape
    nconv = nev if nconv is None else min(int(nconv), nev)
    nb = max(int(ncv) // b, (nev + b - 1) // b + 2)
    m = nb * b
    if m + b > n:
        raise ValueError(f"a basis of {m} + {b} vectors does not fit n = {n}")
    rng = np.random.default_rng(1)
    # V and M V side by side: Gram-Schmidt then needs no sparse products.
    identity = M is None
    mass = (lambda X: X) if identity else (lambda X: M @ X)
    V = np.empty((n, m + b), order="F")
    MV = V if identity else np.empty_like(V)
    H = np.zeros((m + b, m))
    W0 = np.array(V0, dtype=np.float64)
    MW0 = mass(W0)
    if _m_orthonormalize(W0, MW0, W0.T @ MW0, V[:, :b], None if identity else MV[:, :b]) is None:
        raise ValueError("the starting block is rank deficient")
    tols = np.full(nev, MARGIN_TOL)
    tols[:nconv] = tol
    start = 0  # first column of the block to expand
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1) if threads == 2 else None
    try:
        for _restart in range(max_restarts):
            _extend(solve_op, mass, V, MV, H, start, m, b, rng)
            T = np.triu(H[:m, :m])
            T = T + np.triu(T, 1).T
            theta, Y = np.linalg.eigh(T)  # LAPACK syevd: the fastest full solve at this size
            order = np.argsort(-theta)
            theta, Y = theta[order], Y[:, order]
            Rm = H[m : m + b, m - b : m]  # coupling of the basis to the next block
            resid = np.linalg.norm(Rm @ Y[m - b : m, :], axis=0)
            # relative to each Ritz value, but not below the rounding floor set by the largest one
            # (a zero mode's theta = 1 / |sigma| can exceed the nev-th by 1e5)
            floor = 64 * np.finfo(float).eps * np.abs(theta[0])
            if np.all(resid[:nev] <= np.maximum(tols * np.abs(theta[:nev]), floor)):
                _rotate_in_place(V, m, np.asfortranarray(Y[:, :nev]), pool=pool)  # Ritz vectors
                return theta[:nev], V[:, :nev]
            keep = max(min(m - b, ((nev + m) // 2 // b) * b), ((nev + b - 1) // b) * b)
            Yk = np.asfortranarray(Y[:, :keep])
            for X in (V,) if identity else (V, MV):
                _rotate_in_place(X, m, Yk, pool=pool)
                X[:, keep : keep + b] = X[:, m : m + b]
            if on_restart is not None:
                on_restart(theta)
            H[:] = 0.0
            H[np.arange(keep), np.arange(keep)] = theta[:keep]
            start = keep
        raise LanczosNoConvergence(f"block Lanczos did not converge in {max_restarts} restarts")
    finally:
        if pool is not None:
            pool.shutdown()
