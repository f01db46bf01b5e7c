"""The smallest eigenpairs of a (stiffness, mass) pencil (docs/method.md §4).

The default solver is a block thick-restart Lanczos (:mod:`jghks.linalg.lanczos`; ARPACK on
request) in shift-invert mode around a small negative shift, with one sparse Cholesky
factorization of ``K - sigma M`` (:mod:`jghks.linalg.factor`). Two safeguards that residuals
alone do not give:

- a *margin* of extra eigenpairs is computed and dropped, so that k does not end inside a
  cluster that the iteration resolved only partly;
- a *count check*: the inertia of ``K - tau M`` (Sylvester's law, read off a symmetric LDL^T-like
  factorization) must equal the number of computed eigenvalues below ``tau``; when the
  iteration has skipped an eigenvalue the count disagrees, and the solve is repeated with a
  larger subspace or refused.

The shift and all tolerances are relative to the pencil's own scale, so a mesh in millimetres
and the same mesh in kilometres give eigenvalues that differ by exactly the factor.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import threadpoolctl

from ..linalg import factor, lanczos
from ..operators.pencil import scale_of
from .certify import certify
from .inertia import EarlyCount, cluster_start, count_below, real_gap
from .solvers import (
    Arpack, Auto, Dense, Lanczos, PlainEigsh, ShiftInvert, Solver, as_solver, iteration_tol,
    refuse_removed,
)
from .record import SolveRecord, as_record
from .spectrum import SolverError, check_k

# Eigenvalues in [-ZERO_RTOL * lam_max, 0) are round-off around a zero mode and are set to 0;
# anything more negative means an indefinite pencil and is an error.
ZERO_RTOL = 1e-8


def pencil_scale(K: sp.spmatrix, M: sp.spmatrix) -> float:
    """A typical small eigenvalue of the pencil (K, M), in its units
    (:func:`jghks.operators.pencil.scale_of`, the one definition; a bad mass is a SolverError)."""
    try:
        return scale_of(K, M)
    except ValueError as exc:
        raise SolverError(str(exc)) from None


def canonical_signs(X: np.ndarray) -> np.ndarray:
    """Flip each column (in place) so that its entry of largest magnitude is positive."""
    cols = np.arange(X.shape[1])
    hi, lo = X[X.argmax(axis=0), cols], X[X.argmin(axis=0), cols]
    s = np.where(hi >= -lo, 1.0, -1.0)  # no |X| temporary: fresh pages are slow on some VMs
    X *= s
    return X


def clean(
    evals: np.ndarray, evecs: np.ndarray, M: sp.spmatrix, info: dict, K: sp.spmatrix | None = None
) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(evals, kind="stable")
    if np.any(order != np.arange(len(order))):  # Lanczos returns them sorted: no copy then
        evals, evecs = evals[order], evecs[:, order]
    # Round-off is judged against the largest computed eigenvalue and, when K is given, the
    # pencil's own scale: when every computed eigenvalue is a zero mode (k <= the kernel
    # dimension, e.g. many components), the largest one is itself round-off.
    ref = pencil_scale(K, M) * K.shape[0] if K is not None else 0.0
    top = max(float(np.abs(evals).max()), ref, np.finfo(float).tiny)
    # a NaN or infinite entry makes its column's M-norm NaN or infinite (M is positive
    # definite): checked there, without an (n, k) temporary
    norms = np.sqrt(m_norms2(evecs, M))
    if not (np.all(np.isfinite(evals)) and np.all(np.isfinite(norms))):
        raise SolverError("the eigensolver returned NaN or infinite values.")
    if evals[0] < -ZERO_RTOL * top:
        raise SolverError(
            f"negative eigenvalue {evals[0]:.6g} (largest {top:.6g}): the stiffness matrix is "
            "indefinite. With hodge0='dec' on a mesh with obtuse triangles, use hodge0='auto' "
            "or 'mixed'."
        )
    # what the solver returned, before round-off below zero is set to zero
    info.min_eval_raw = float(evals[0])
    info.min_eval_raw_relative = float(evals[0] / top)
    evals = np.maximum(evals, 0.0)
    evecs /= norms  # in place: the solvers hand over arrays of their own
    return evals, canonical_signs(evecs)


def m_norms2(X: np.ndarray, M: sp.spmatrix) -> np.ndarray:
    """(k,) squared M-norms of the columns of X; for a diagonal M without forming M X."""
    d = diagonal(M)
    if d is not None:
        return np.einsum("ik,ik,i->k", X, X, d)
    return np.einsum("ik,ik->k", X, M @ X)


def dense(K, M, k):
    evals, evecs = scipy.linalg.eigh(K.toarray(), M.toarray(), subset_by_index=[0, k - 1])
    return evals, evecs


def eigenpairs(
    stiffness: sp.spmatrix,
    mass: sp.spmatrix,
    k: int,
    *,
    solver: Solver = Auto(),
    blas_threads: int | None = 1,
    info: SolveRecord | None = None,
    **removed,
) -> tuple[np.ndarray, np.ndarray]:
    """The k smallest eigenpairs of ``stiffness @ x = lam * mass @ x`` (both symmetric, the mass
    positive definite, the stiffness positive semi-definite).

    Args:
        k: number of eigenpairs, 1 <= k <= n.
        solver: a solver object (:mod:`jghks.spectra.solvers`): :class:`Auto` (the default:
            :class:`Dense` up to DENSE_MAX = 400 unknowns or when k + margin >= n - 1, else
            :class:`ShiftInvert`), :class:`ShiftInvert` (a sparse factorization, block Lanczos
            or ARPACK, margin and count check), :class:`Dense` (LAPACK) or :class:`PlainEigsh`
            (plain ``scipy.sparse.linalg.eigsh``, the benchmark baseline). The 0.1 strings
            (``"shift-invert"``, ...) and the keywords beside them (``margin``,
            ``check_count``, ``tol``, ``maxiter``, ``factorization``, ``driver``) were removed
            in 0.3 and are refused with the object to use instead.
        blas_threads: BLAS threads during the solve (None: leave as is). The default 1 is
            deliberate: on a shared 2-core machine 2 threads made some processes' solves 2-40x
            slower for their whole life, while 1 thread costs at most about 1.5x.
        info: a :class:`SolveRecord` that receives what was done (solver, shift, count check, and the
            relative residual of every pair: :mod:`jghks.spectra.certify`).

    Returns:
        ``(evals, evecs)``: (k,) ascending, clipped at 0 within round-off, and (n, k)
        mass-orthonormal with a deterministic sign.
    """
    info = as_record(info)
    if removed:  # only to name where a 0.1 keyword went; anything else is Python's error
        refuse_removed(removed, "eigenpairs")
        raise TypeError(f"eigenpairs() got unexpected keyword arguments {sorted(removed)}")
    solver = as_solver(solver)
    if blas_threads is None:
        evals, evecs = _eigenpairs(stiffness, mass, k, solver, info)
    else:
        with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
            evals, evecs = _eigenpairs(stiffness, mass, k, solver, info)
    # the Lanczos result is a view into its whole basis: keep only the k vectors
    evecs = np.ascontiguousarray(evecs)
    if not isinstance(solver, PlainEigsh):  # the plain baseline stays plain
        certify(info, stiffness.tocsr(), mass.tocsr(), evals, evecs, iteration_tol(solver))
    return evals, evecs


def _eigenpairs(stiffness, mass, k, solver: Solver, info):
    n = stiffness.shape[0]
    if mass.shape != stiffness.shape or stiffness.shape != (n, n):
        raise ValueError(f"stiffness {stiffness.shape} and mass {mass.shape} must be square, equal")
    check_k(k, n)
    K, M = stiffness.tocsr().astype(np.float64), mass.tocsr().astype(np.float64)
    if isinstance(solver, Auto):
        m = default_margin(k, solver.sparse)
        solver = Dense() if (n <= solver.dense_max or k + m >= n - 1) else solver.sparse
    info.solver = {Dense: "dense", PlainEigsh: "scipy", ShiftInvert: "shift-invert"}[
        type(solver)]
    if isinstance(solver, Dense):
        if n > 20000:
            raise ValueError(
                f"a dense solve of n={n} degrees of freedom needs {8 * n * n / 2**30:.1f} GiB "
                "per matrix; ask for fewer eigenpairs (k + margin < n - 1) to use shift-invert."
            )
        evals, evecs = dense(K, M, k)
        info.count_check = "not needed (dense)"
        return clean(evals, evecs, M, info, K)
    sigma = default_shift(K, M)
    if isinstance(solver, PlainEigsh):
        # The baseline: plain eigsh in shift-invert mode, scipy's own factorization, no checks.
        info.sigma, info.count_check = sigma, "skipped (plain scipy)"
        try:
            evals, evecs = spla.eigsh(K, k=k, M=M, sigma=sigma, which="LM", tol=solver.tol,
                                      maxiter=solver.maxiter)
        except (spla.ArpackNoConvergence, RuntimeError) as exc:
            raise SolverError(f"scipy eigsh failed: {exc}") from exc
        return clean(evals, evecs, M, info, K)
    solve = factor_shifted(K, M, sigma, solver.factorization, info)
    return shift_invert(
        K, M, k, sigma, solve, margin=default_margin(k, solver), iteration=solver.iteration,
        info=info, count=(lambda tau: count_below(K, M, tau)) if solver.check_count else None,
        threads=solver.thread_count(),
    )


def default_margin(k: int, solver: ShiftInvert) -> int:
    """The margin of ``solver`` for k pairs (its own, or max(8, k // 10))."""
    return max(8, k // 10) if solver.margin is None else int(solver.margin)


def default_shift(K: sp.spmatrix, M: sp.spmatrix) -> float:
    """The shift for shift-invert: slightly below zero, on the pencil's own scale, so that
    K - sigma M is positive definite and the solve does not depend on the unit of length."""
    scale = pencil_scale(K, M)
    return -1e-2 * scale if scale > 0 else -1.0


def factor_shifted(K, M, sigma, backend, info):
    try:
        solve, used = factor.factorize(K - sigma * M, backend)
    except factor.FactorizationError as exc:
        raise SolverError(
            f"the sparse factorization of K - sigma M failed ({exc}); the mass matrix is "
            "probably singular (zero-area elements or an isolated degree of freedom)."
        ) from exc
    info.sigma = sigma
    info.factorization = used
    return solve


def shift_invert(
    K, M, k, sigma, solve, *, margin, iteration: Lanczos | Arpack = Lanczos(), info=None,
    count=None, project=None, v0=None, nconv=None, threads=1,
):
    """Lanczos (or ARPACK) on ``(K - sigma M)^-1 M`` with a given ``solve``, plus the
    safeguards: ``margin`` extra pairs, and an inertia ``count(tau)`` that must match.

    ``project`` (optional) is applied after every solve: a mass-orthogonal projector onto an
    invariant subspace (the co-exact forms, say), so that Lanczos never leaves it.

    ``iteration``: :class:`Lanczos` (block thick-restart Lanczos, :mod:`jghks.linalg.lanczos`,
    the default) or :class:`Arpack` (scipy's eigsh with the same factorization). ``nconv``: how
    many of the ``k + margin`` pairs must converge fully (default all; the rest loosely).
    ``threads=2``: the second core starts the count at the Lanczos restarts
    (:class:`jghks.spectra.inertia.EarlyCount`) and takes half of each restart rotation.
    """
    info = as_record(info)
    n = K.shape[0]
    nev = k + margin
    if nev >= n - 1:
        raise ValueError(
            f"shift-invert needs k + margin < n - 1 (k={k}, margin={margin}, n={n}); use "
            "solver=jghks.Dense() or a smaller k."
        )
    lanczos_driver = isinstance(iteration, Lanczos)
    driver = "lanczos" if lanczos_driver else "arpack"
    ncv_factor0 = iteration.ncv_factor if lanczos_driver else 2.0
    arpack = iteration if not lanczos_driver else Arpack(
        0.0 if iteration.tol == Lanczos.tol else iteration.tol)  # what takes over on a stall
    if v0 is None:
        v0 = np.random.default_rng(0).standard_normal((n, iteration.block if lanczos_driver
                                                       else 1))
        if project is not None:
            v0 = project(v0)
    scale = pencil_scale(K, M)
    ncv_factor, widened, attempts = 1, [], 0
    while True:
        attempts += 1
        ncv = min(n - 1, max(int(ncv_factor0 * nev) + 1, 20) * ncv_factor)
        used, early = driver, None
        apply = solve if project is None else (lambda b: project(solve(b)))
        if driver == "lanczos" and nev + 3 * v0.shape[1] > n:
            used = "arpack (the Lanczos basis does not fit n)"
        elif driver == "lanczos":
            early = (EarlyCount(count, k, sigma, scale, nev) if threads == 2 and count is not None
                     else None)
            try:
                # a few restarts suffice on real meshes (3-6 seen); tight clusters cut by nev
                # (symmetric meshes) can stall it, and then ARPACK takes over
                theta, evecs = lanczos_pairs(apply, M, nev, min(ncv, n - 2 * v0.shape[1]), v0,
                                             nconv, diagonal_mass=project is None,
                                             iteration=iteration, threads=threads,
                                             on_restart=early.propose if early else None)
                evals = sigma + 1.0 / theta
            except lanczos.LanczosNoConvergence:
                used = "arpack (block Lanczos stalled)"
                if early:
                    early.close()
                    early = None
        if used.startswith("arpack"):
            op = spla.LinearOperator((n, n), matvec=apply, dtype=np.float64)
            try:
                evals, evecs = spla.eigsh(
                    K, k=nev, M=M, sigma=sigma, which="LM", OPinv=op, v0=v0[:, 0],
                    tol=arpack.tol, ncv=ncv, maxiter=arpack.maxiter,
                )
            except spla.ArpackNoConvergence as exc:
                raise SolverError(
                    f"ARPACK did not converge for {nev} eigenpairs ({len(exc.eigenvalues)} "
                    "converged); raise jghks.Arpack(maxiter=...), loosen its tol, or use "
                    "solver=jghks.Dense() on a small mesh."
                ) from exc
        info.driver = used
        evals, evecs = clean(evals, evecs, M, info, K)
        if count is None:
            info.count_check = "skipped"
            return evals[:k], evecs[:, :k]
        # Count at the largest *real* gap at or after index k: one wider than round-off, so
        # that tau lies between clusters and the inertia count cannot split a cluster.
        j = real_gap(evals, k, scale)
        if j is None:  # k .. nev all inside one cluster: compute more pairs and look again
            if early:
                early.close()
            cluster = nev - cluster_start(evals, k, scale)
            if nev >= n - 2 or len(widened) >= 4:
                raise SolverError(
                    f"the {k}th eigenvalue {evals[k - 1]:.6g} lies inside a cluster of at least "
                    f"{cluster} eigenvalues that {nev} pairs do not get past"
                    + (f" (retried with margins {', '.join(map(str, widened))})" if widened
                       else "") + "; use solver=jghks.Dense() on a small mesh, or another k.")
            margin = min(n - 2 - k, max(2 * margin, margin + 2 * cluster))
            nev = k + margin
            widened.append(margin)
            info.count_check = {"widened": (f"tau fell inside a cluster of >= {cluster} "
                                               f"eigenvalues; retried with margin {margin}")}
            continue
        started = early.take(evals) if early else None
        if started is not None and started[1] == started[2]:  # an early count that agrees
            tau, j, found = started
        else:  # a disagreeing early count is counted again at the final point
            tau = 0.5 * (evals[j - 1] + evals[j])
            found = count(tau)
        info.count_check = {"tau": float(tau), "expected": j, "inertia": found}
        if started is not None:
            info.count_check["early"] = started[1] == started[2]
        if widened:
            info.count_check["widened"] = (f"tau fell inside a cluster; retried with margins "
                                              f"{', '.join(map(str, widened))}")
        if found == j:
            return evals[:k], evecs[:, :k]
        info.retried()
        if found < j or ncv_factor >= 3:
            break
        # The iteration skipped some: a cluster of more copies than the block has columns
        # (block Lanczos finds at most that many copies of one eigenvalue). A wider block
        # (fresh random columns) and a larger subspace, computing past the count.
        ncv_factor += 1
        b = v0.shape[1]
        wider = min(max(2 * b, b + found - j), max(b, (n - 2 * nev) // 4))
        if wider > b:
            extra = np.random.default_rng(attempts).standard_normal((n, wider - b))
            v0 = np.concatenate([v0, project(extra) if project is not None else extra], axis=1)
        margin = max(margin, found - k + max(8, k // 10))
        nev = k + margin
        if nev >= n - 2:
            break
    raise SolverError(
        f"the eigensolver ({used}) skipped eigenvalues: the inertia count says {found} lie below "
        f"{tau:.6g}, where it computed {j} (at a gap of relative width "
        f"{(evals[j] - evals[j - 1]) / max(evals[j], scale):.2g}). Raise the margin "
        "(solver=jghks.ShiftInvert(margin=...)), or use solver=jghks.Dense() on a small mesh."
    )


def diagonal(M: sp.spmatrix) -> np.ndarray | None:
    """The diagonal of M when M is diagonal (the lumped or DEC mass of Delta0), else None."""
    M = M.tocsr()
    n = M.shape[0]
    if M.nnz == n and np.array_equal(M.indptr, np.arange(n + 1)) and np.array_equal(
            M.indices, np.arange(n)):
        return M.data.copy()
    return None


def lanczos_pairs(apply, M, nev, ncv, v0, nconv, diagonal_mass=True, iteration=Lanczos(),
                  on_restart=None, threads=1):
    """Block Lanczos on ``apply(M X)``. With a diagonal mass D the problem is solved in standard
    form, y = D^1/2 x and op(y) = D^1/2 (K - sigma M)^-1 D^1/2 y: the same Krylov space, but the
    basis is its own mass image, so half the memory and half the restart work."""
    d = diagonal(M) if diagonal_mass else None
    limits = {"tol": iteration.tol, "max_restarts": iteration.max_restarts,
              "on_restart": on_restart, "threads": threads}
    if d is None:
        return lanczos.largest_eigenpairs(apply, M, nev, ncv, v0, nconv=nconv, **limits)
    s = np.sqrt(d)[:, None]
    theta, Y = lanczos.largest_eigenpairs(_scaled(apply, s), None, nev, ncv, s * v0,
                                          nconv=nconv, **limits)
    Y /= s
    return theta, Y


def _scaled(apply, s):
    """The standard-form operator ``B -> s * apply(s * B)`` (``apply(b, out=)``, as
    :func:`jghks.linalg.factor.factorize` returns), each step into memory kept from the
    previous call of the same width (the Lanczos consumes each result before the next call):
    five fresh (n, b) arrays per block cost about a fifth of the solve on the VM measured."""
    buffers = {}

    def op(B):
        if B.shape not in buffers:
            buffers[B.shape] = (np.empty(B.shape), np.empty(B.shape), np.empty(B.shape, order="F"))
        rhs, x, out = buffers[B.shape]
        np.multiply(s, B, out=rhs)
        x = apply(rhs, out=x)
        return np.multiply(s, x, out=out)

    return op
