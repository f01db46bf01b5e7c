"""The smallest eigenpairs of a (stiffness, mass) pencil, and the Delta0 / Delta1 spectra.

This module is the hand-off between the host (numpy/scipy, float64) and the JAX kernels: a
:class:`Spectrum` is a JAX pytree whose leaves are ``evals`` and ``evecs``.

The default solver is a block thick-restart Lanczos (:mod:`jghks.lanczos`; ARPACK on request)
in shift-invert mode around a small negative shift, with one sparse Cholesky factorization of
``K - sigma M`` (:mod:`jghks.factor`). Two safeguards that residuals alone do not give
(METHOD.md section 4):

- a *margin* of extra eigenpairs is computed and dropped, so that k does not end inside a
  cluster that the iteration resolved only partly;
- a *count check*: the inertia of ``K - tau M`` (Sylvester's law, read off a symmetric LDL^T-like
  factorization) must equal the number of computed eigenvalues below ``tau``; when the
  iteration has skipped an eigenvalue the count disagrees, and the solve is repeated with a
  larger subspace or refused.

Delta1 with the Whitney stars goes through the exact sequence (:func:`spectrum1`): the spectrum
is split at a point tau where inertia counts say how many exact and how many co-exact
eigenvalues lie below it, and each part computes exactly that many.

The shift and all tolerances are relative to the pencil's own scale, so a mesh in millimetres
and the same mesh in kilometres give eigenvalues that differ by exactly the factor.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
from typing import Any

import jax
import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import threadpoolctl

from . import factor, lanczos, laplacians
from .mesh import Mesh

# Below this many degrees of freedom a dense generalized eigensolve is cheap and exact.
DENSE_MAX = 1500
# Vectors per block in the Lanczos driver: 8 was fastest on 10k-30k unknowns (4 and 12 slower).
LANCZOS_BLOCK = 8
LANCZOS_MAX_RESTARTS = 30
# Ritz residual of the shift-inverted operator, relative to theta, for the wanted pairs.
LANCZOS_TOL = 1e-12
# The co-exact part on faces (coexact.FaceProblem); False: on edges with the projector (tests).
FACES = True
# Krylov basis size over wanted pairs: larger means fewer restarts but more Gram-Schmidt work.
NCV_FACTOR = 2.0
# Eigenvalues in [-ZERO_RTOL * lam_max, 0) are round-off around a zero mode and are set to 0;
# anything more negative means an indefinite pencil and is an error.
ZERO_RTOL = 1e-8


class SolverError(RuntimeError):
    """The eigensolver failed or its result did not pass a check; the message says what to do."""


@dataclasses.dataclass(frozen=True, eq=False)
class Spectrum:
    """k smallest eigenpairs of a Laplacian.

    Attributes:
        evals: (k,) ascending eigenvalues, >= 0, in L^-2.
        evecs: (n, k) eigenvectors as columns, one row per vertex (degree 0) or edge (degree 1),
            mass-orthonormal (``evecs.T @ mass @ evecs = I``), zero on the degrees of freedom
            that the boundary condition removes. Sign: the entry of largest magnitude of each
            column is positive (eigenvectors of repeated eigenvalues are any orthonormal basis).
        degree: 0 (functions on vertices) or 1 (1-forms on edges).
        info: how it was computed (boundary condition, Hodge stars actually used, solver, checks).
    """

    evals: Any
    evecs: Any
    degree: int = 0
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def k(self) -> int:
        return int(np.shape(self.evals)[0])

    def n_zero(self, rtol: float = 1e-6) -> int:
        """Number of eigenvalues below ``rtol`` times the largest one: the computed kernel
        dimension (beta0 for Delta0, beta1 for Delta1)."""
        ev = np.asarray(self.evals)
        return int(np.sum(ev <= rtol * ev.max()))


class _StaticInfo:
    """Hashable wrapper so that ``info`` can ride along as static pytree metadata."""

    def __init__(self, info: dict):
        self.info = info

    def __eq__(self, other):
        return isinstance(other, _StaticInfo) and repr(self.info) == repr(other.info)

    def __hash__(self):
        return hash(repr(self.info))


jax.tree_util.register_pytree_node(
    Spectrum,
    lambda s: ((s.evals, s.evecs), (s.degree, _StaticInfo(s.info))),
    lambda aux, leaves: Spectrum(leaves[0], leaves[1], aux[0], aux[1].info),
)


# ---------------------------------------------------------------------------- helpers
def _scale(K: sp.spmatrix, M: sp.spmatrix) -> float:
    """A typical small eigenvalue of the pencil, in its units: trace(K) / trace(M) / n.

    trace(K)/trace(M) is of the order of the mean eigenvalue, about lam_n / 2, and by Weyl's law
    lam_j grows linearly in j, so dividing by n gives roughly the first nonzero eigenvalue.
    """
    tk, tm = float(K.diagonal().sum()), float(M.diagonal().sum())
    if not (tm > 0 and np.isfinite(tk) and np.isfinite(tm)):
        raise SolverError("the mass matrix has a non-positive or non-finite trace.")
    return max(tk, 0.0) / tm / K.shape[0]


def count_below(K: sp.spmatrix, M: sp.spmatrix, tau: float) -> int:
    """Number of eigenvalues of ``K x = lam M x`` strictly below ``tau`` (M positive definite).

    By Sylvester's law of inertia it equals the number of negative pivots of a symmetric
    factorization ``P (K - tau M) P^T = L D L^T``. SuperLU with symmetric ordering and diagonal
    pivoting only (no row exchanges) computes ``U = D L^T``, so the signs of ``diag(U)`` are the
    signs of D.
    """
    try:
        lu = factor.symmetric_lu(K - tau * M)
    except factor.FactorizationError as exc:  # an exactly zero pivot: tau hit an eigenvalue
        raise SolverError(f"inertia count at tau={tau:.6g} failed: {exc}") from exc
    if not np.array_equal(lu.perm_r, lu.perm_c):
        raise SolverError("inertia count: the factorization was not symmetric.")
    return int(np.sum(lu.U.diagonal() < 0))


def _canonical_signs(X: np.ndarray) -> np.ndarray:
    """Flip each column (in place) so that its entry of largest magnitude is positive."""
    cols = np.arange(X.shape[1])
    hi, lo = X[X.argmax(axis=0), cols], X[X.argmin(axis=0), cols]
    s = np.where(hi >= -lo, 1.0, -1.0)  # no |X| temporary: fresh pages are slow on some VMs
    X *= s
    return X


def _clean(
    evals: np.ndarray, evecs: np.ndarray, M: sp.spmatrix, info: dict, K: sp.spmatrix | None = None
) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(evals, kind="stable")
    if np.any(order != np.arange(len(order))):  # Lanczos returns them sorted: no copy then
        evals, evecs = evals[order], evecs[:, order]
    # Round-off is judged against the largest computed eigenvalue and, when K is given, the
    # pencil's own scale: when every computed eigenvalue is a zero mode (k <= the kernel
    # dimension, e.g. many components), the largest one is itself round-off.
    ref = _scale(K, M) * K.shape[0] if K is not None else 0.0
    top = max(float(np.abs(evals).max()), ref, np.finfo(float).tiny)
    if np.any(~np.isfinite(evals)) or np.any(~np.isfinite(evecs)):
        raise SolverError("the eigensolver returned NaN or infinite values.")
    if evals[0] < -ZERO_RTOL * top:
        raise SolverError(
            f"negative eigenvalue {evals[0]:.6g} (largest {top:.6g}): the stiffness matrix is "
            "indefinite. With hodge0='dec' on a mesh with obtuse triangles, use hodge0='auto' "
            "or 'mixed'."
        )
    # what the solver returned, before round-off below zero is set to zero
    info["min_eval_raw"] = float(evals[0])
    info["min_eval_raw_relative"] = float(evals[0] / top)
    evals = np.maximum(evals, 0.0)
    norms = np.sqrt(np.einsum("ik,ik->k", evecs, M @ evecs))
    evecs /= norms  # in place: the solvers hand over arrays of their own
    return evals, _canonical_signs(evecs)


def _dense(K, M, k):
    evals, evecs = scipy.linalg.eigh(K.toarray(), M.toarray(), subset_by_index=[0, k - 1])
    return evals, evecs


def eigenpairs(
    stiffness: sp.spmatrix,
    mass: sp.spmatrix,
    k: int,
    *,
    solver: str = "auto",
    margin: int | None = None,
    check_count: bool = True,
    tol: float = 0.0,
    maxiter: int | None = None,
    blas_threads: int | None = 1,
    factorization: str = "auto",
    driver: str = "lanczos",
    info: dict | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The k smallest eigenpairs of ``stiffness @ x = lam * mass @ x`` (both symmetric, the mass
    positive definite, the stiffness positive semi-definite).

    Args:
        k: number of eigenpairs, 1 <= k <= n.
        solver: ``"shift-invert"`` (ARPACK with a sparse factorization, margin and count
            check), ``"dense"`` (LAPACK, for small problems), ``"scipy"`` (plain
            ``scipy.sparse.linalg.eigsh`` in shift-invert mode with scipy's own SuperLU and no
            checks: the benchmark baseline) or ``"auto"`` (dense when n <= 1500 or
            k + margin >= n - 1, else shift-invert).
        margin: extra eigenpairs computed and dropped (default max(8, k // 10)); they converge
            only loosely and place the inertia check between clusters.
        check_count: verify with an inertia count that no eigenvalue was skipped.
        tol: ARPACK's relative tolerance (0: machine precision).
        maxiter: ARPACK's iteration limit.
        blas_threads: BLAS threads during the solve (None: leave as is). The default 1 is
            deliberate: on a shared 2-core machine 2 threads made some processes' solves 2-40x
            slower for their whole life, while 1 thread costs at most about 1.5x.
        factorization: ``"auto"`` (CHOLMOD when cholespy is installed, else SuperLU),
            ``"cholmod"`` or ``"superlu"``; see :mod:`jghks.factor`.
        driver: the iteration on the factorization: ``"lanczos"`` (block thick-restart,
            :mod:`jghks.lanczos`; default) or ``"arpack"``.
        info: a dict that receives what was done (solver, shift, count check).

    Returns:
        ``(evals, evecs)``: (k,) ascending, clipped at 0 within round-off, and (n, k)
        mass-orthonormal with a deterministic sign.
    """
    info = {} if info is None else info
    if blas_threads is None:
        evals, evecs = _eigenpairs(stiffness, mass, k, solver, margin, check_count, tol,
                                   maxiter, factorization, driver, info)
    else:
        with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
            evals, evecs = _eigenpairs(stiffness, mass, k, solver, margin, check_count, tol,
                                       maxiter, factorization, driver, info)
    # the Lanczos result is a view into its whole basis: keep only the k vectors
    return evals, np.ascontiguousarray(evecs)


def _eigenpairs(stiffness, mass, k, solver, margin, check_count, tol, maxiter, factorization,
                driver, info):
    n = stiffness.shape[0]
    if mass.shape != stiffness.shape or stiffness.shape != (n, n):
        raise ValueError(f"stiffness {stiffness.shape} and mass {mass.shape} must be square, equal")
    if not (isinstance(k, (int, np.integer)) and 1 <= k <= n):
        raise ValueError(
            f"k must be an integer in [1, {n}] (the number of degrees of freedom), got {k!r}"
        )
    K, M = stiffness.tocsr().astype(np.float64), mass.tocsr().astype(np.float64)
    margin = max(8, k // 10) if margin is None else int(margin)
    if solver == "auto":
        solver = "dense" if (n <= DENSE_MAX or k + margin >= n - 1) else "shift-invert"
    info["solver"] = solver
    if solver == "dense":
        if n > 20000:
            raise ValueError(
                f"a dense solve of n={n} degrees of freedom needs {8 * n * n / 2**30:.1f} GiB "
                "per matrix; ask for fewer eigenpairs (k + margin < n - 1) to use shift-invert."
            )
        evals, evecs = _dense(K, M, k)
        info["count_check"] = "not needed (dense)"
        return _clean(evals, evecs, M, info, K)
    if solver not in ("shift-invert", "scipy"):
        raise ValueError(
            f"solver must be 'auto', 'shift-invert', 'dense' or 'scipy', got {solver!r}"
        )

    sigma = _shift(K, M)
    if solver == "scipy":
        # The baseline: plain eigsh in shift-invert mode, scipy's own factorization, no checks.
        info.update(sigma=sigma, count_check="skipped (plain scipy)")
        try:
            evals, evecs = spla.eigsh(K, k=k, M=M, sigma=sigma, which="LM", tol=tol,
                                      maxiter=maxiter)
        except (spla.ArpackNoConvergence, RuntimeError) as exc:
            raise SolverError(f"scipy eigsh failed: {exc}") from exc
        return _clean(evals, evecs, M, info, K)
    solve = _factor_shifted(K, M, sigma, factorization, info)
    return shift_invert(
        K, M, k, sigma, solve, margin=margin, tol=tol, maxiter=maxiter, info=info,
        count=(lambda tau: count_below(K, M, tau)) if check_count else None, driver=driver,
    )


def _shift(K: sp.spmatrix, M: sp.spmatrix) -> float:
    """The shift for shift-invert: slightly below zero, on the pencil's own scale, so that
    K - sigma M is positive definite and the solve does not depend on the unit of length."""
    scale = _scale(K, M)
    return -1e-2 * scale if scale > 0 else -1.0


def _factor_shifted(K, M, sigma, backend, info):
    try:
        solve, used = factor.factorize(K - sigma * M, backend)
    except factor.FactorizationError as exc:
        raise SolverError(
            f"the sparse factorization of K - sigma M failed ({exc}); the mass matrix is "
            "probably singular (zero-area elements or an isolated degree of freedom)."
        ) from exc
    info["sigma"] = sigma
    info["factorization"] = used
    return solve


def shift_invert(
    K, M, k, sigma, solve, *, margin, tol=0.0, maxiter=None, info=None, count=None,
    project=None, v0=None, driver="lanczos", nconv=None,
):
    """Lanczos (or ARPACK) on ``(K - sigma M)^-1 M`` with a given ``solve``, plus the
    safeguards: ``margin`` extra pairs, and an inertia ``count(tau)`` that must match.

    ``project`` (optional) is applied after every solve: a mass-orthogonal projector onto an
    invariant subspace (the co-exact forms, say), so that Lanczos never leaves it.

    ``driver``: ``"lanczos"`` (block thick-restart Lanczos, :mod:`jghks.lanczos`, the default)
    or ``"arpack"`` (scipy's eigsh with the same factorization). ``nconv``: how many of the
    ``k + margin`` pairs must converge fully (default all; the rest only loosely).
    """
    info = {} if info is None else info
    n = K.shape[0]
    nev = k + margin
    if nev >= n - 1:
        raise ValueError(
            f"shift-invert needs k + margin < n - 1 (k={k}, margin={margin}, n={n}); use "
            "solver='dense' or a smaller k."
        )
    if v0 is None:
        v0 = np.random.default_rng(0).standard_normal((n, LANCZOS_BLOCK if driver == "lanczos"
                                                       else 1))
        if project is not None:
            v0 = project(v0)
    scale = _scale(K, M)
    for attempt in range(3):
        ncv = min(n - 1, max(int(NCV_FACTOR * nev) + 1, 20) * (attempt + 1))
        used = driver
        apply = solve if project is None else (lambda b: project(solve(b)))
        if driver == "lanczos":
            try:
                # a few restarts suffice on real meshes (3-6 seen); tight clusters cut by nev
                # (symmetric meshes) can stall it, and then ARPACK takes over
                theta, evecs = _lanczos(apply, M, nev, min(ncv, n - 2 * v0.shape[1]), v0,
                                        nconv, diagonal_mass=project is None)
                evals = sigma + 1.0 / theta
            except lanczos.LanczosNoConvergence:
                used = "arpack (block Lanczos stalled)"
        elif driver != "arpack":
            raise ValueError(f"driver must be 'lanczos' or 'arpack', got {driver!r}")
        if used.startswith("arpack"):
            op = spla.LinearOperator((n, n), matvec=apply, dtype=np.float64)
            try:
                evals, evecs = spla.eigsh(
                    K, k=nev, M=M, sigma=sigma, which="LM", OPinv=op, v0=v0[:, 0], tol=tol,
                    ncv=ncv, maxiter=maxiter,
                )
            except spla.ArpackNoConvergence as exc:
                raise SolverError(
                    f"ARPACK did not converge for {nev} eigenpairs ({len(exc.eigenvalues)} "
                    "converged); raise maxiter, loosen tol, or use solver='dense' on a small "
                    "mesh."
                ) from exc
        info["driver"] = used
        evals, evecs = _clean(evals, evecs, M, info, K)
        if count is None:
            info["count_check"] = "skipped"
            return evals[:k], evecs[:, :k]
        # Check at the largest relative gap at or after index k, so tau sits between clusters.
        gaps = (evals[k:] - evals[k - 1 : -1]) / np.maximum(evals[k:], scale)
        j = k + int(np.argmax(gaps))
        tau = 0.5 * (evals[j - 1] + evals[j])
        found = count(tau)
        info["count_check"] = {"tau": float(tau), "expected": j, "inertia": found}
        if found == j:
            return evals[:k], evecs[:, :k]
        info["retries"] = info.get("retries", 0) + 1
        if found < j:
            break
    raise SolverError(
        f"ARPACK skipped eigenvalues: {found} lie below {tau:.6g} but {j} were computed there. "
        "Raise margin, or use solver='dense' on a small mesh."
    )


def _diagonal(M: sp.spmatrix) -> np.ndarray | None:
    """The diagonal of M when M is diagonal (the lumped or DEC mass of Delta0), else None."""
    M = M.tocsr()
    n = M.shape[0]
    if M.nnz == n and np.array_equal(M.indptr, np.arange(n + 1)) and np.array_equal(
            M.indices, np.arange(n)):
        return M.data.copy()
    return None


def _lanczos(apply, M, nev, ncv, v0, nconv, diagonal_mass=True):
    """Block Lanczos on ``apply(M X)``. With a diagonal mass D the problem is solved in standard
    form, y = D^1/2 x and op(y) = D^1/2 (K - sigma M)^-1 D^1/2 y: the same Krylov space, but the
    basis is its own mass image, so half the memory and half the restart work."""
    d = _diagonal(M) if diagonal_mass else None
    if d is None:
        return lanczos.largest_eigenpairs(apply, M, nev, ncv, v0, tol=LANCZOS_TOL,
                                          max_restarts=LANCZOS_MAX_RESTARTS, nconv=nconv)
    s = np.sqrt(d)[:, None]
    theta, Y = lanczos.largest_eigenpairs(lambda B: s * apply(s * B), None, nev, ncv, s * v0,
                                          tol=LANCZOS_TOL, max_restarts=LANCZOS_MAX_RESTARTS,
                                          nconv=nconv)
    Y /= s
    return theta, Y


# ---------------------------------------------------------------------------- spectra
def _embed(evecs: np.ndarray, keep: np.ndarray, n: int) -> np.ndarray:
    if len(keep) == n:  # every degree of freedom kept (keep is sorted): at most one copy
        return np.ascontiguousarray(evecs)
    full = np.zeros((n, evecs.shape[1]))
    full[keep] = evecs
    return full


def spectrum0(
    mesh: Mesh,
    k: int,
    *,
    bc: str = "neumann",
    hodge0: str = "auto",
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta0 (Laplace-Beltrami), see :func:`laplacians.laplacian0`."""
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    K, M = laplacians.laplacian0(mesh, bc=bc, hodge0=kind)
    keep = laplacians.free_dofs(mesh, 0, bc)
    info = {"operator": "Delta0", "bc": bc, "hodge0": kind, "hodge0_requested": hodge0}
    evals, evecs = eigenpairs(K, M, k, info=info, **solver_options)
    return Spectrum(evals, _embed(evecs, keep, mesh.n_verts), 0, info)


def spectrum1(
    mesh: Mesh,
    k: int,
    *,
    bc: str = "absolute",
    hodge1_stiffness: str = "whitney",
    hodge0: str = "auto",
    method: str = "auto",
    spectrum0_hint: Spectrum | None = None,
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta1 on 1-forms, see :func:`laplacians.laplacian1`.

    ``method``:

    - ``"exact-sequence"`` (the default for ``hodge1_stiffness="whitney"`` beyond small meshes):
      the exact part from Delta0 and the harmonic and co-exact part from a much sparser problem
      (:mod:`jghks.coexact`), split at a point counted by inertia (see ``_exact_sequence``); the
      same eigenvalues as the direct solve, about ten times faster. ``spectrum0_hint`` may pass
      a Delta0 spectrum with the matching boundary condition and star (Neumann for absolute,
      Dirichlet for relative) to reuse it where it holds every Delta0 eigenvalue below the
      split. ``threads`` (1 or 2; default 2 on a machine with 2 or more cores) runs the two
      parts side by side.
    - ``"direct"``: shift-invert on the assembled Delta1 (any ``hodge1_stiffness``).
    """
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    keep = laplacians.free_dofs(mesh, 1, bc)
    info = {
        "operator": "Delta1", "bc": bc, "hodge0": kind, "hodge0_requested": hodge0,
        "hodge1_stiffness": hodge1_stiffness, "hodge1_mass": "whitney",
    }
    if method not in ("auto", "exact-sequence", "direct"):
        raise ValueError(f"method must be 'auto', 'exact-sequence' or 'direct', got {method!r}")
    plain = solver_options.get("solver", "auto") in ("dense", "scipy")
    if method == "auto":
        method = ("exact-sequence" if hodge1_stiffness == "whitney" and not plain
                  and len(keep) > DENSE_MAX else "direct")
    if method == "exact-sequence" and hodge1_stiffness != "whitney":
        raise ValueError("method='exact-sequence' needs hodge1_stiffness='whitney' (with the DEC "
                         "star the exact forms are not eigenvectors); use method='direct'.")
    info["method"] = method
    threads = solver_options.pop("threads", None)
    if method == "direct":
        K, M = laplacians.laplacian1(mesh, bc=bc, hodge1_stiffness=hodge1_stiffness, hodge0=kind)
        evals, evecs = eigenpairs(K, M, k, info=info, **solver_options)
    else:
        blas_threads = solver_options.pop("blas_threads", 1)
        with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
            evals, evecs, _ = _exact_sequence(mesh, k, bc, kind, spectrum0_hint, info,
                                              threads=threads, **solver_options)
    return Spectrum(evals, _embed(evecs, keep, mesh.n_edges), 1, info)


def spectra01(mesh: Mesh, k0: int, k1: int, *, bc: str = "absolute", hodge0: str = "auto",
              threads: int | None = None, blas_threads: int | None = 1,
              **solver_options) -> tuple[Spectrum, Spectrum]:
    """Delta0 (k0 pairs) and Delta1 (k1 pairs, Whitney stars, exact sequence) in one solve.

    Delta0 has the boundary condition that pairs with ``bc`` (Neumann with absolute,
    Dirichlet with relative), so its eigenpairs are Delta1's exact part: it is computed once,
    in a thread of its own beside the co-exact part when ``threads=2`` (the default on a
    machine with 2 or more cores). The result equals ``spectrum0`` and ``spectrum1`` called
    one after the other.
    """
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    bc0 = "neumann" if bc == "absolute" else "dirichlet"
    keep = laplacians.free_dofs(mesh, 1, bc)
    n0_dofs = len(laplacians.free_dofs(mesh, 0, bc0))
    if not (isinstance(k0, (int, np.integer)) and 1 <= k0 <= n0_dofs):
        raise ValueError(f"k0 must be an integer in [1, {n0_dofs}], got {k0!r}")
    if len(keep) <= DENSE_MAX:  # small: the plain paths are as fast
        s0 = spectrum0(mesh, k0, bc=bc0, hodge0=kind, blas_threads=blas_threads,
                       **solver_options)
        return s0, spectrum1(mesh, k1, bc=bc, hodge0=kind, spectrum0_hint=s0,
                             blas_threads=blas_threads, threads=threads, **solver_options)
    info = {"operator": "Delta1", "bc": bc, "hodge0": kind, "hodge0_requested": hodge0,
            "hodge1_stiffness": "whitney", "hodge1_mass": "whitney", "method": "exact-sequence"}
    with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
        evals, evecs, s0 = _exact_sequence(mesh, k1, bc, kind, None, info, threads=threads,
                                           delta0_k=k0, **solver_options)
    s0 = Spectrum(np.asarray(s0.evals)[:k0], np.asarray(s0.evecs)[:, :k0], 0, s0.info)
    return s0, Spectrum(evals, _embed(evecs, keep, mesh.n_edges), 1, info)


def _exact_sequence(mesh, k, bc, kind, spec0, info, margin=None, tol=0.0, maxiter=None,
                    check_count=True, factorization="auto", solver="auto", driver="lanczos",
                    threads=None, delta0_k=None):
    """Delta1's k smallest eigenpairs as the union of two smaller problems, split at a point tau.

    Inertia counts (Sylvester) say how many eigenvalues of each part lie below tau: the nonzero
    Delta0 eigenvalues (the exact forms) and the harmonic + co-exact ones (``S``, minus the
    known kernel rank(d0)). tau is chosen, from Weyl's law and then the counts, so that the two
    together hold at least k; each part then computes exactly its own count, no more, and must
    find all of them below tau, which is the completeness check. So nothing is computed twice
    and no guess of the exact/co-exact split is needed (``check_count`` has no effect here:
    the counts are how the work is divided).

    The two parts are independent, so with ``threads=2`` the Delta0 part runs in a second
    thread beside the co-exact one (each BLAS call stays single-threaded; numpy, CHOLMOD and
    SuperLU release the GIL). ``delta0_k``: also return that many Delta0 pairs (the HKS needs
    them), computed in the same job.

    Returns ``(evals, evecs, spectrum0)`` with the Delta0 spectrum that was used or computed.
    """
    from . import coexact

    if solver not in ("auto", "shift-invert"):
        raise ValueError(f"method='exact-sequence' runs shift-invert; got solver={solver!r}")
    threads = default_threads() if threads is None else int(threads)
    if threads not in (1, 2):
        raise ValueError(f"threads must be 1 or 2, got {threads!r}")
    info["threads"] = threads
    bc0 = "neumann" if bc == "absolute" else "dirichlet"
    keep = laplacians.free_dofs(mesh, 1, bc)
    keep0 = laplacians.free_dofs(mesh, 0, bc0)
    n = len(keep)
    if not (isinstance(k, (int, np.integer)) and 1 <= k <= n):
        raise ValueError(f"k must be an integer in [1, {n}] (the number of degrees of freedom), "
                         f"got {k!r}")
    prob = coexact.CoexactProblem(mesh, bc, factorization)
    K0, M0 = laplacians.laplacian0(mesh, bc=bc0, hodge0=kind)
    beta0 = K0.shape[0] - prob.rank_d0  # zero modes of that Delta0
    harmonic = coexact.kernel_dimension_of_S(mesh, bc) - prob.rank_d0
    info["harmonic_expected"] = harmonic

    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        run = pool.submit if threads == 2 else _run_now

        def counts(tau):
            c0 = run(count_below, K0, M0, tau)
            c1 = count_below(prob.S, prob.M, tau) - prob.rank_d0
            return c0.result() - beta0, c1

        tau, (n_exact, n_other) = _split_point(k, counts, mesh.total_area)
        info["split"] = {"tau": float(tau), "exact": n_exact, "harmonic+coexact": n_other}
        n0 = n_exact + beta0

        def delta0_part():
            """Every nonzero Delta0 eigenpair below tau (and ``delta0_k`` pairs when asked),
            reused from the hint when it has them."""
            if _prefix_below(spec0, bc0, kind, n0, tau, delta0_k):
                return spec0, True
            opts = dict(margin=margin, tol=tol, maxiter=maxiter, factorization=factorization,
                        driver=driver)
            if delta0_k is not None and delta0_k > n0:
                s = spectrum0(mesh, int(delta0_k), bc=bc0, hodge0=kind, blas_threads=None,
                              **opts)
                if not _prefix_below(s, bc0, kind, n0, tau, None):
                    raise SolverError(f"Delta0 disagrees with the inertia at {tau:.6g}")
                return s, False
            sub0 = {"operator": "Delta0", "bc": bc0, "hodge0": kind, "hodge0_requested": kind}
            ev0, X0 = _pairs_below(K0, M0, n0, tau, info=sub0, **opts)
            return Spectrum(ev0, _embed(X0, keep0, mesh.n_verts), 0, sub0), False

        job0 = run(delta0_part)
        # harmonic + co-exact part: every eigenpair of (S, M1) on the complement below tau
        sub = {}
        lam_c, forms_c = _harmonic_and_coexact(
            mesh, prob, bc, n_other, harmonic, tau, margin=margin, tol=tol, maxiter=maxiter,
            factorization=factorization, driver=driver, info=sub)
        spec0, reused = job0.result()
    info["delta0"] = {"k": spec0.k, "reused": reused,
                      "count_check": spec0.info.get("count_check"),
                      "driver": spec0.info.get("driver")}
    head = Spectrum(np.asarray(spec0.evals)[:n0], np.asarray(spec0.evecs)[:, :n0], 0, spec0.info)
    lam_e, forms_e = coexact.exact_forms(mesh, head, keep)
    if len(lam_e) != n_exact:
        raise SolverError(f"{len(lam_e)} nonzero Delta0 eigenvalues below {tau:.6g} where the "
                          f"inertia says {n_exact}")
    for key in ("sigma", "factorization"):
        if key in sub:
            info[key] = sub[key]
    info["coexact"] = {"k": len(lam_c), "count_check": sub.get("count_check"),
                       "driver": sub.get("driver")}
    info["count_check"] = {"tau": float(tau), "expected": n_exact + n_other,
                           "inertia": n_exact + n_other}
    n_harm = int(np.sum(lam_c <= 1e-8 * max(float(tau), 1e-300)))
    if n_harm != harmonic:
        raise SolverError(f"found {n_harm} harmonic 1-forms where the topology says {harmonic}")
    vals, vecs, _ = coexact.merge(lam_e, forms_e, lam_c, forms_c, k)
    info["min_eval_raw"] = sub.get("min_eval_raw", 0.0)
    info["min_eval_raw_relative"] = sub.get("min_eval_raw_relative", 0.0)
    return vals, _canonical_signs(vecs), spec0


def default_threads() -> int:
    """Threads for the two independent parts of the exact-sequence solve:
    ``$JGHKS_SOLVER_THREADS`` (1 or 2) when set (``jghks batch`` workers with one BLAS thread
    set 1), else 2 where this process may run on at least 2 cores."""
    env = os.environ.get("JGHKS_SOLVER_THREADS")
    if env in ("1", "2"):
        return int(env)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return 2 if cores >= 2 else 1


class _Done:
    """The result of a call made at once, with the interface of a future."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def _run_now(fn, *args):
    return _Done(fn(*args))


def _prefix_below(spec0, bc0, kind, n0, tau, at_least):
    """Whether the Delta0 spectrum ``spec0`` (checked when it was computed) holds exactly n0
    eigenvalues below tau as its first n0, and at least ``at_least`` pairs."""
    if spec0 is None or spec0.info.get("bc") != bc0 or spec0.info.get("hodge0") != kind:
        return False
    if spec0.k < max(n0, at_least or 0):
        return False
    ev = np.asarray(spec0.evals)
    return (n0 == 0 or float(ev[n0 - 1]) < tau) and (spec0.k == n0 or float(ev[n0]) >= tau)


def _split_point(k, counts, area, slack=0.3):
    """A point tau with ``sum(counts(tau)) >= k`` and not much more (at most k (1 + slack) + 8).

    Starts 10 % above Weyl's law for 1-forms on a surface, N(lam) ~ area lam / (2 pi) (the
    boundary terms of the exact and the co-exact part cancel), then rescales by the counts and
    bisects (in log tau) once bracketed; one or two counts are typical. The slack is generous
    because on symmetric meshes the count jumps by whole clusters.
    """
    tau = 2.0 * np.pi * k / area * 1.1
    lo, hi, best = 0.0, np.inf, None
    for _ in range(40):
        try:
            c = counts(tau)
        except SolverError:  # tau hit an eigenvalue exactly: move off it
            tau *= 1.0 + 1e-7
            continue
        total = sum(c)
        if total >= k:
            hi, best = tau, (tau, c)
            if total <= k * (1.0 + slack) + 8:
                return best
        else:
            lo = tau
        if best is not None and hi - lo <= 1e-6 * hi:
            break
        if lo > 0.0 and np.isfinite(hi):
            tau = np.sqrt(lo * hi)
        else:  # N grows about linearly in tau: aim 10 % past k
            tau *= min(4.0, max(0.25, 1.1 * k / max(total, 1)))
            if lo > 0.0 and tau <= lo or np.isfinite(hi) and tau >= hi:
                tau = np.sqrt(lo * hi) if lo > 0.0 else 0.5 * hi
    if best is None:
        raise SolverError("could not find a point with k eigenvalues below it")
    return best


def _harmonic_and_coexact(mesh, prob, bc, n_other, harmonic, tau, *, margin, tol, maxiter,
                          factorization, driver, info):
    """Every harmonic and co-exact eigenpair below tau (``n_other`` of them, ``harmonic`` of
    them zero): the co-exact ones on faces (:class:`coexact.FaceProblem`), the harmonic ones as
    the top of the projected edge operator; small problems densely, and the edge problem for
    everything when the face iteration stalls or ``driver="arpack"``."""
    from . import coexact

    dim_other = prob.M.shape[0] - prob.rank_d0
    n_co = n_other - harmonic
    m_extra = max(8, n_co // 10) if margin is None else int(margin)

    def on_edges(factored=None):
        return _pairs_below(
            prob.S, prob.M, n_other, tau, margin=margin, tol=tol, maxiter=maxiter,
            factorization=factorization, driver=driver, info=info, project=prob.project,
            dim=dim_other, dense=lambda: _dense_coexact(prob, n_other, info), factored=factored)

    if n_other == 0:
        return np.zeros(0), np.zeros((prob.M.shape[0], 0))
    if n_other + m_extra >= dim_other - 1 or driver != "lanczos" or n_co == 0 or not FACES:
        return on_edges()
    # sigma of the order of the first eigenvalue, not 1e-2 of it: the face operator's
    # difference then loses about two digits at tau instead of four (see FaceProblem)
    sigma = -_scale(prob.S, prob.M)
    solve = _factor_shifted(prob.S, prob.M, sigma, factorization, info)
    face = coexact.FaceProblem(mesh, prob, bc, sigma, solve)
    rng = np.random.default_rng(0)
    for _attempt in range(3):
        nev = n_co + m_extra
        if nev >= face.dim - 1:
            break
        v0 = face.deflate(rng.standard_normal((face.n, LANCZOS_BLOCK)))
        ncv = min(face.n - 2 * LANCZOS_BLOCK, max(int(NCV_FACTOR * nev) + 1, 20))
        try:
            theta, Y = lanczos.largest_eigenpairs(face.op, None, nev, ncv, v0, tol=LANCZOS_TOL,
                                                  max_restarts=LANCZOS_MAX_RESTARTS,
                                                  nconv=n_co)
        except lanczos.LanczosNoConvergence:
            break
        lam = sigma + 1.0 / theta
        found = int(np.sum(lam < tau))
        info["count_check"] = {"tau": float(tau), "expected": n_other,
                               "inertia": found + harmonic}
        if found == n_co and lam[0] > 0:
            info["driver"] = "lanczos on faces"
            lam, forms = lam[:n_co], face.forms(Y[:, :n_co])
            break
        info["retries"] = info.get("retries", 0) + 1
        m_extra = 2 * m_extra + 8
    else:
        lam = None
    if lam is None or len(lam) != n_co:  # the face iteration did not deliver: edges for all
        info["driver"] = "lanczos on edges (face iteration stalled)"
        return on_edges((sigma, solve))
    if harmonic:
        # theta = 1 / |sigma| for every harmonic form, twice the first co-exact one's at least
        sub = {}
        lam_h, H = _pairs_below(
            prob.S, prob.M, harmonic, 0.5 * float(lam[0]), margin=margin, tol=tol,
            maxiter=maxiter, factorization=factorization, driver=driver, info=sub,
            project=prob.project, dim=dim_other, factored=(sigma, solve))
        info["harmonic"] = {"k": len(lam_h), "count_check": sub.get("count_check")}
        lam, forms = np.concatenate([lam_h, lam]), np.concatenate([H, forms], axis=1)
    info["min_eval_raw"] = float(lam[0])
    info["min_eval_raw_relative"] = float(lam[0] / tau)
    return lam, forms


def _pairs_below(K, M, expected, tau, *, margin, tol, maxiter, factorization, driver, info,
                 project=None, dim=None, dense=None, factored=None):
    """All ``expected`` eigenpairs of ``K x = lam M x`` below ``tau`` (the number known from an
    inertia count), restricted to the range of ``project`` when given (``dim`` its dimension).
    They must all come out below tau: one missing means the iteration skipped it."""
    n = K.shape[0]
    dim = n if dim is None else dim
    if expected == 0:
        return np.zeros(0), np.zeros((n, 0))
    m_extra = max(8, expected // 10) if margin is None else int(margin)
    if expected + m_extra >= dim - 1:
        if dense is not None:
            ev, X = dense()
        else:
            ev, X = _dense(K, M, expected)
            ev, X = _clean(ev, X, M, info, K)
        info["count_check"] = {"tau": float(tau), "expected": expected,
                               "inertia": int(np.sum(ev < tau))}
        return ev[:expected], X[:, :expected]
    if factored is None:
        sigma = _shift(K, M)
        solve = _factor_shifted(K, M, sigma, factorization, info)
    else:  # a factorization of K - sigma M made for something else
        sigma, solve = factored
    for _attempt in range(3):
        sub = dict(info)
        ev, X = shift_invert(K, M, expected, sigma, solve, margin=m_extra, tol=tol,
                             maxiter=maxiter, info=sub, count=None, project=project,
                             driver=driver, nconv=expected)
        info.update(sub)
        found = int(np.sum(ev < tau))
        info["count_check"] = {"tau": float(tau), "expected": expected, "inertia": found}
        if found == expected:
            return ev, X
        info["retries"] = info.get("retries", 0) + 1
        m_extra = 2 * m_extra + 8
        if expected + m_extra >= dim - 1:
            break
    raise SolverError(
        f"the eigensolver found {found} eigenvalues below {tau:.6g} where the inertia says "
        f"{expected}; raise margin, or use method='direct'."
    )


def _dense_coexact(prob, kc, info):
    import scipy.linalg

    S, M = prob.S.toarray(), prob.M.toarray()
    # restrict to the complement: an M-orthonormal basis of ker(B^T)
    Q = scipy.linalg.null_space(prob.B.T.toarray())
    ev, Y = scipy.linalg.eigh(Q.T @ S @ Q, Q.T @ M @ Q)
    X = Q @ Y
    ev, X = _clean(ev, X, prob.M, info, prob.S)
    return ev[:kc], X[:, :kc]
