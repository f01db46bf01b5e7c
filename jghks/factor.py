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

try:  # optional at run time: installed by default, but the code must work without it
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - exercised by forcing backend="superlu" in the tests
    _cholespy = None

BACKENDS = ("auto", "cholmod", "superlu")


def have_cholmod() -> bool:
    return _cholespy is not None


class FactorizationError(RuntimeError):
    """A sparse factorization failed (singular or not positive definite)."""


def symmetric_lu(A: sp.spmatrix, ordering: str = "COLAMD") -> spla.SuperLU:
    """SuperLU with a fill-reducing ordering applied symmetrically and diagonal pivots only:
    P A P^T = L U.

    For symmetric A this is a sparse LDL^T in disguise (U = D L^T): several times faster than
    partial pivoting (which breaks the ordering's symmetry), and its pivots give the inertia.
    COLAMD is the default ordering: MMD on A + A^T gives less fill but its ordering step alone
    took 7.6 s on the 30k-edge co-exact matrix of a 10k-vertex sphere, against 0.2 s in all.
    """
    try:
        return spla.splu(
            sp.csc_matrix(A), permc_spec=ordering, diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )
    except RuntimeError as exc:
        raise FactorizationError(str(exc)) from exc


def factorize(A: sp.spmatrix, backend: str = "auto") -> tuple[Callable, str]:
    """Factor a symmetric positive definite ``A`` once; return ``(solve, backend_used)``.

    ``solve(b)`` accepts a vector (n,) or a block (n, m) of right-hand sides.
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

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.ascontiguousarray(b, dtype=np.float64)
            x = np.zeros_like(b)
            chol.solve(b, x)
            return x

        return solve, "cholmod"
    lu = symmetric_lu(A)
    return lu.solve, "superlu"
