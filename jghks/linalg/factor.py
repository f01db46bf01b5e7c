"""Sparse factorizations behind the shift-invert eigensolvers.

- ``"cholmod"``: supernodal sparse Cholesky (SuiteSparse CHOLMOD through the ``cholespy`` wheel),
  for symmetric positive definite matrices. Several times faster than SuperLU here, both to
  factor and to solve.
- ``"superlu"``: scipy's SuperLU in symmetric mode (minimum-degree ordering on A + A^T, diagonal
  pivots only), i.e. an LDL^T in disguise. Works without extra packages, and for indefinite
  symmetric matrices too, which is what the inertia count needs.

:func:`factorize` picks CHOLMOD for positive definite matrices when ``cholespy`` imports, and
falls back to SuperLU otherwise (``backend="superlu"`` forces it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse import csgraph

try:  # optional at run time: installed by default, but the code must work without it
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - exercised by forcing backend="superlu" in the tests
    _cholespy = None

BACKENDS = ("auto", "cholmod", "superlu")


def have_cholmod() -> bool:
    return _cholespy is not None


class FactorizationError(RuntimeError):
    """A sparse factorization failed (singular or not positive definite)."""


class SymmetricLU:
    """A SuperLU factorization of ``P A P^T`` for a fixed symmetric pre-permutation ``P``:
    ``solve`` works in the original numbering; ``U``, ``perm_r`` and ``perm_c`` are those of the
    permuted matrix (inertia does not change under a symmetric permutation)."""

    def __init__(self, lu: spla.SuperLU, perm: np.ndarray | None):
        self.lu = lu
        self.perm = perm
        self.inverse = None if perm is None else np.argsort(perm)
        self.U, self.perm_r, self.perm_c = lu.U, lu.perm_r, lu.perm_c

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self.perm is None:
            return self.lu.solve(b)
        return self.lu.solve(np.ascontiguousarray(np.asarray(b)[self.perm]))[self.inverse]


ORDERINGS = ("RCM+MMD", "COLAMD", "MMD_AT_PLUS_A")


def symmetric_lu(A: sp.spmatrix, ordering: str = "RCM+MMD") -> SymmetricLU:
    """SuperLU with a fill-reducing ordering applied symmetrically and diagonal pivots only:
    P A P^T = L U.

    For symmetric A this is a sparse LDL^T in disguise (U = D L^T): several times faster than
    partial pivoting (which breaks the ordering's symmetry), and its pivots give the inertia.

    Ordering: minimum degree on A + A^T after a reverse Cuthill-McKee pre-permutation
    (``"RCM+MMD"``, the default). SuperLU's MMD alone gives the least fill but its ordering step
    is slow from the meshes' own numbering (7.6 s on the 30k-edge co-exact matrix of a 10k-vertex
    sphere); from the banded RCM numbering it is fast, and the factorization took 0.15-0.20 s
    against 0.22-0.29 s with COLAMD for Delta0 (10-12k vertices) and 3.9-5.2 s against 10-16 s
    for the assembled Delta1 (30-35k edges), with 30-40% less fill.
    """
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering must be one of {ORDERINGS}, got {ordering!r}")
    A = sp.csc_matrix(A)
    perm = None
    if ordering == "RCM+MMD":
        perm = csgraph.reverse_cuthill_mckee(A.tocsr(), symmetric_mode=True)
        A = A[perm][:, perm].tocsc()
        ordering = "MMD_AT_PLUS_A"
    try:
        lu = spla.splu(A, permc_spec=ordering, diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise FactorizationError(str(exc)) from exc
    return SymmetricLU(lu, perm)


def factorize(A: sp.spmatrix, backend: str = "auto") -> tuple[Callable, str]:
    """Factor a symmetric positive definite ``A`` once; return ``(solve, backend_used)``.

    ``solve(b, out=None)`` accepts a vector (n,) or a block (n, m) of right-hand sides; ``out``
    (CHOLMOD only, else ignored): a C-contiguous float64 array of b's shape to write into, so
    that an iteration can reuse its memory (fresh pages are slow on some VMs).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "cholmod" and _cholespy is None:
        raise ValueError("backend='cholmod' needs the cholespy package (pip install cholespy)")
    if backend in ("auto", "cholmod") and _cholespy is not None:
        C = sp.coo_matrix(A)
        n = C.shape[0]
        try:
            chol = _cholespy.CholeskySolverD(
                n, C.row.astype(np.int32), C.col.astype(np.int32),
                C.data.astype(np.float64), _cholespy.MatrixType.COO,
            )
        except (ValueError, RuntimeError) as exc:
            raise FactorizationError(f"CHOLMOD: {exc} (is the matrix positive definite?)") from exc

        def solve(b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
            b = np.ascontiguousarray(b, dtype=np.float64)
            x = np.empty_like(b) if out is None else out
            chol.solve(b, x)
            return x

        return solve, "cholmod"
    lu = symmetric_lu(A)
    return (lambda b, out=None: lu.solve(b)), "superlu"


def backward_error(A: sp.spmatrix, x: np.ndarray, b: np.ndarray) -> float:
    """Normwise backward error ``|A x - b|_inf / (|A|_1 |x|_inf + |b|_inf)`` of a solution
    ``x`` of ``A x = b`` (what certifies a factorization behind an inertia count)."""
    with np.errstate(all="ignore"):
        norm_a = float(abs(A).sum(axis=0).max())
        return float(np.linalg.norm(A @ x - b, np.inf)
                     / (norm_a * np.linalg.norm(x, np.inf) + np.linalg.norm(b, np.inf)))
