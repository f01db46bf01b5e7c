"""The smallest eigenpairs of a (stiffness, mass) pencil, and the Delta0 / Delta1 spectra.

This module is the hand-off between the host (numpy/scipy, float64) and the JAX kernels: a
:class:`Spectrum` is a JAX pytree whose leaves are ``evals`` and ``evecs``.

The default solver is ARPACK (``scipy.sparse.linalg.eigsh``) in shift-invert mode around a small
negative shift, with one sparse LU factorization of ``K - sigma M``. Two safeguards that residuals
alone do not give (METHOD.md section 4):

- a *margin* of extra eigenpairs is computed and dropped, so that k does not end inside a
  cluster that ARPACK resolved only partly;
- a *count check*: the inertia of ``K - tau M`` (Sylvester's law, read off a symmetric LDL^T-like
  factorization) must equal the number of computed eigenvalues below ``tau``; when ARPACK has
  skipped an eigenvalue the count disagrees, and the solve is repeated with a larger subspace or
  refused.

The shift and all tolerances are relative to the pencil's own scale, so a mesh in millimetres
and the same mesh in kilometres give eigenvalues that differ by exactly the factor.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import threadpoolctl

from . import laplacians
from .mesh import Mesh

# Below this many degrees of freedom a dense generalized eigensolve is cheap and exact.
DENSE_MAX = 1500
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


def _symmetric_lu(A: sp.spmatrix) -> spla.SuperLU:
    """SuperLU with a symmetric fill-reducing ordering and diagonal pivots only: P A P^T = L U.

    For the symmetric matrices here this is a sparse LDL^T in disguise (U = D L^T), several times
    faster than partial pivoting (which breaks the ordering's symmetry) and exact in inertia.
    """
    return spla.splu(
        A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )


def _factorize(A: sp.spmatrix, what: str) -> spla.SuperLU:
    try:
        return _symmetric_lu(A)
    except RuntimeError as exc:
        raise SolverError(
            f"the sparse factorization of {what} failed ({exc}); the mass matrix is probably "
            "singular (zero-area elements or an isolated degree of freedom)."
        ) from exc


def count_below(K: sp.spmatrix, M: sp.spmatrix, tau: float) -> int:
    """Number of eigenvalues of ``K x = lam M x`` strictly below ``tau`` (M positive definite).

    By Sylvester's law of inertia it equals the number of negative pivots of a symmetric
    factorization ``P (K - tau M) P^T = L D L^T``. SuperLU with symmetric ordering and diagonal
    pivoting only (no row exchanges) computes ``U = D L^T``, so the signs of ``diag(U)`` are the
    signs of D.
    """
    try:
        lu = _symmetric_lu(K - tau * M)
    except RuntimeError as exc:  # an exactly zero pivot: tau hit an eigenvalue
        raise SolverError(f"inertia count at tau={tau:.6g} failed: {exc}") from exc
    if not np.array_equal(lu.perm_r, lu.perm_c):
        raise SolverError("inertia count: the factorization was not symmetric.")
    return int(np.sum(lu.U.diagonal() < 0))


def _canonical_signs(X: np.ndarray) -> np.ndarray:
    idx = np.argmax(np.abs(X), axis=0)
    s = np.sign(X[idx, np.arange(X.shape[1])])
    s[s == 0] = 1.0
    return X * s


def _clean(
    evals: np.ndarray, evecs: np.ndarray, M: sp.spmatrix, info: dict
) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(evals, kind="stable")
    evals, evecs = evals[order], evecs[:, order]
    top = max(float(np.abs(evals).max()), np.finfo(float).tiny)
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
    return evals, _canonical_signs(evecs / norms)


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
    info: dict | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The k smallest eigenpairs of ``stiffness @ x = lam * mass @ x`` (both symmetric, the mass
    positive definite, the stiffness positive semi-definite).

    Args:
        k: number of eigenpairs, 1 <= k <= n.
        solver: ``"shift-invert"`` (ARPACK with a sparse LU), ``"dense"`` (LAPACK, for small
            problems) or ``"auto"`` (dense when n <= 1500 or k + margin >= n - 1, else
            shift-invert).
        margin: extra eigenpairs computed and dropped (default max(8, k // 5)).
        check_count: verify with an inertia count that no eigenvalue was skipped.
        tol: ARPACK's relative tolerance (0: machine precision).
        maxiter: ARPACK's iteration limit.
        blas_threads: BLAS threads during the solve (None: leave as is). The default 1 is
            deliberate: on a shared 2-core machine 2 threads made some processes' solves 2-40x
            slower for their whole life, while 1 thread costs at most about 1.5x.
        info: a dict that receives what was done (solver, shift, count check).

    Returns:
        ``(evals, evecs)``: (k,) ascending, clipped at 0 within round-off, and (n, k)
        mass-orthonormal with a deterministic sign.
    """
    info = {} if info is None else info
    if blas_threads is None:
        return _eigenpairs(stiffness, mass, k, solver, margin, check_count, tol, maxiter, info)
    with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
        return _eigenpairs(stiffness, mass, k, solver, margin, check_count, tol, maxiter, info)


def _eigenpairs(stiffness, mass, k, solver, margin, check_count, tol, maxiter, info):
    n = stiffness.shape[0]
    if mass.shape != stiffness.shape or stiffness.shape != (n, n):
        raise ValueError(f"stiffness {stiffness.shape} and mass {mass.shape} must be square, equal")
    if not (isinstance(k, (int, np.integer)) and 1 <= k <= n):
        raise ValueError(
            f"k must be an integer in [1, {n}] (the number of degrees of freedom), got {k!r}"
        )
    K, M = stiffness.tocsr().astype(np.float64), mass.tocsr().astype(np.float64)
    margin = max(8, k // 5) if margin is None else int(margin)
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
        return _clean(evals, evecs, M, info)
    if solver != "shift-invert":
        raise ValueError(f"solver must be 'auto', 'shift-invert' or 'dense', got {solver!r}")
    if k + margin >= n - 1:
        raise ValueError(
            f"shift-invert needs k + margin < n - 1 (k={k}, margin={margin}, n={n}); use "
            "solver='dense' or a smaller k."
        )

    scale = _scale(K, M)
    sigma = -1e-2 * scale if scale > 0 else -1.0
    info["sigma"] = sigma
    lu = _factorize(K - sigma * M, "K - sigma M")
    op = spla.LinearOperator((n, n), matvec=lu.solve, dtype=np.float64)
    v0 = np.random.default_rng(0).standard_normal(n)

    nev = k + margin
    for attempt in range(3):
        ncv = min(n - 1, max(2 * nev + 1, 20) * (attempt + 1))
        try:
            evals, evecs = spla.eigsh(
                K, k=nev, M=M, sigma=sigma, which="LM", OPinv=op, v0=v0, tol=tol,
                ncv=ncv, maxiter=maxiter,
            )
        except spla.ArpackNoConvergence as exc:
            raise SolverError(
                f"ARPACK did not converge for {nev} eigenpairs ({len(exc.eigenvalues)} "
                "converged); raise maxiter, loosen tol, or use solver='dense' on a small mesh."
            ) from exc
        evals, evecs = _clean(evals, evecs, M, info)
        if not check_count:
            info["count_check"] = "skipped"
            return evals[:k], evecs[:, :k]
        # Check at the largest relative gap at or after index k, so tau sits between clusters.
        gaps = (evals[k:] - evals[k - 1 : -1]) / np.maximum(evals[k:], scale)
        j = k + int(np.argmax(gaps))
        tau = 0.5 * (evals[j - 1] + evals[j])
        found = count_below(K, M, tau)
        info["count_check"] = {"tau": float(tau), "expected": j, "inertia": found}
        if found == j:
            return evals[:k], evecs[:, :k]
        info.setdefault("retries", 0)
        info["retries"] += 1
        if found < j:
            break
    raise SolverError(
        f"ARPACK skipped eigenvalues: {found} lie below {tau:.6g} but {j} were computed there. "
        "Raise margin, or use solver='dense' on a small mesh."
    )


# ---------------------------------------------------------------------------- spectra
def _embed(evecs: np.ndarray, keep: np.ndarray, n: int) -> np.ndarray:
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
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta1 on 1-forms, see :func:`laplacians.laplacian1`."""
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    K, M = laplacians.laplacian1(mesh, bc=bc, hodge1_stiffness=hodge1_stiffness, hodge0=kind)
    keep = laplacians.free_dofs(mesh, 1, bc)
    info = {
        "operator": "Delta1", "bc": bc, "hodge0": kind, "hodge0_requested": hodge0,
        "hodge1_stiffness": hodge1_stiffness, "hodge1_mass": "whitney",
    }
    evals, evecs = eigenpairs(K, M, k, info=info, **solver_options)
    return Spectrum(evals, _embed(evecs, keep, mesh.n_edges), 1, info)
