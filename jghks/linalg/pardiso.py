"""MKL PARDISO's symmetric indefinite LDL^T (``pip install 'jghks[fast]'``: pypardiso and MKL),
used for inertia counts: its factor of a real symmetric matrix (matrix type -2, Bunch-Kaufman
pivoting within supernodes after a symmetric matching and scaling, all congruences) reports the
numbers of positive and negative pivots, hence the inertia, from one factorization; pivots
that it had to perturb (tiny ones) are reported too, and then the count is not used.

Optional: :func:`available` is False without pypardiso or without a loadable MKL, and every
caller then keeps its SuperLU path.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os

import numpy as np
import scipy.sparse as sp

from .factor import backward_error

#: PARDISO's matrix types for real symmetric indefinite and positive definite matrices.
REAL_SYMMETRIC_INDEFINITE = -2
REAL_SYMMETRIC_POSITIVE_DEFINITE = 2


def mkl_runtime() -> str | None:
    """The path of MKL's runtime library ``libmkl_rt`` as the ``mkl`` wheel installed it (read
    off the wheel's file list), or None where that wheel is not installed."""
    try:
        files = importlib.metadata.files("mkl") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    found = sorted((f for f in files if "mkl_rt" in f.name), key=lambda f: len(str(f)))
    for f in found:
        path = os.path.realpath(f.locate())
        if os.path.isfile(path):
            return path
    return None


@functools.cache
def available() -> bool:
    """Whether pypardiso imports and finds MKL's runtime library.

    pypardiso looks for the library at its import and at every solver it makes: where
    ``ctypes.util.find_library`` does not know it (a pip install into a virtual environment),
    by a recursive glob of the whole environment, which took 12 s per solver on a 1M-vertex
    run here (three of them in ``spectra01``). Its documented variable ``PYPARDISO_MKL_RT``
    skips that search; where it is unset, it is set here, once, to the library of the ``mkl``
    wheel (:func:`mkl_runtime`), the one that search would find."""
    if "PYPARDISO_MKL_RT" not in os.environ:
        path = mkl_runtime()
        if path is not None:
            os.environ["PYPARDISO_MKL_RT"] = path
    try:
        import pypardiso  # noqa: F401
        from pypardiso.pardiso_wrapper import PyPardisoSolver

        PyPardisoSolver(mtype=REAL_SYMMETRIC_INDEFINITE)
    except Exception:  # noqa: BLE001 - not installed, or MKL not loadable: the optional path is off
        return False
    return True


class Unreliable(RuntimeError):
    """PARDISO perturbed pivots, failed, or its solve's backward error was too large: its
    pivot signs are not trusted as an inertia."""


def inertia(A: sp.spmatrix, backward_tol: float, seed: int = 0,
            threads: int = 1) -> tuple[int, int]:
    """``(negative, positive)`` pivots of PARDISO's LDL^T of the symmetric matrix ``A``,
    certified: no perturbed pivot, every pivot counted (``negative + positive == n``, so no
    zero one), and one solve with a random right-hand side of normwise backward error at most
    ``backward_tol``. Raises :class:`Unreliable` otherwise."""
    from pypardiso.pardiso_wrapper import PyPardisoError, PyPardisoSolver

    n = A.shape[0]
    full = sp.csr_matrix(A, dtype=np.float64)
    upper = sp.triu(full, format="csr")  # PARDISO reads the upper triangle of a symmetric type
    upper.sort_indices()
    solver = PyPardisoSolver(mtype=REAL_SYMMETRIC_INDEFINITE)
    # one MKL thread for this calling thread: the counts run beside another solve, and two
    # threads each then made the pair slower than SuperLU (oversubscribed cores)
    previous = solver.libmkl.MKL_Set_Num_Threads_Local(int(threads))
    try:
        try:
            solver.factorize(upper)
            perturbed, positive, negative = (int(solver.get_iparm(14)), int(solver.get_iparm(22)),
                                             int(solver.get_iparm(23)))
            if perturbed or positive + negative != n:
                raise Unreliable(f"{perturbed} perturbed pivots, {n - positive - negative} "
                                 "uncounted")
            x = np.random.default_rng(seed).standard_normal(n)
            b = full @ x
            y = solver.solve(upper, b)
        except PyPardisoError as exc:
            raise Unreliable(f"PARDISO failed: {exc}") from exc
        err = backward_error(full, y, b)
        if not err <= backward_tol:
            raise Unreliable(f"backward error {err:.1e}")
        return negative, positive
    finally:
        solver.free_memory(everything=True)
        solver.libmkl.MKL_Set_Num_Threads_Local(previous)


def solve_spd(A: sp.spmatrix, B: np.ndarray, threads: int = 1) -> np.ndarray:
    """``A^-1 B`` for a symmetric positive definite ``A``, by one PARDISO Cholesky factorization
    that is freed afterwards (for a one-off solve: PARDISO factors several times faster than
    CHOLMOD through cholespy, but its solves through pypardiso are slower). ``threads``: MKL
    threads for the calling thread, as in :func:`inertia`. Raises :class:`Unreliable` when
    PARDISO fails (e.g. the matrix is not positive definite)."""
    from pypardiso.pardiso_wrapper import PyPardisoError, PyPardisoSolver

    upper = sp.triu(sp.csr_matrix(A, dtype=np.float64), format="csr")
    upper.sort_indices()
    solver = PyPardisoSolver(mtype=REAL_SYMMETRIC_POSITIVE_DEFINITE)
    previous = solver.libmkl.MKL_Set_Num_Threads_Local(int(threads))
    try:
        solver.factorize(upper)
        return solver.solve(upper, np.asarray(B, dtype=np.float64))
    except PyPardisoError as exc:
        raise Unreliable(f"PARDISO failed: {exc}") from exc
    finally:
        solver.free_memory(everything=True)
        solver.libmkl.MKL_Set_Num_Threads_Local(previous)
