"""Inertia: how many eigenvalues of a pencil lie below a point (Sylvester's law on a
symmetric factorization, certified by its backward error), and where between computed
eigenvalues a count can be trusted to separate clusters (a gap wider than round-off)."""

from __future__ import annotations

import concurrent.futures

import numpy as np
import scipy.sparse as sp

from ..linalg import factor, pardiso
from .spectrum import SolverError


#: Largest normwise backward error of the unpivoted LDL^T behind an inertia count that is
#: trusted: a stable factorization gives ~1e-15; element growth on an indefinite K - tau M
#: shows up here, and then the count is refused rather than believed.
INERTIA_BACKWARD_TOL = 1e-10


#: Rows from which an inertia count uses MKL PARDISO where it is installed. Measured on 2 cores
#: (experiments/bench_scale.py): alone, PARDISO (one thread) counted the 655k-vertex Delta0 in
#: 6.5 s against SuperLU's 13.6 s and its 1.97M-edge co-exact operator in 14.0 s against 34.1 s;
#: at 491k edges, beside the Delta0 solve on the other core, it took 9-10 s against 7 s.
PARDISO_MIN = 500_000


def count_below(K: sp.spmatrix, M: sp.spmatrix, tau: float) -> int:
    """Number of eigenvalues of ``K x = lam M x`` strictly below ``tau`` (M positive definite).

    By Sylvester's law of inertia it equals the number of negative pivots of a symmetric
    factorization ``P (K - tau M) P^T = L D L^T``. SuperLU with symmetric ordering and diagonal
    pivoting only (no row exchanges) computes ``U = D L^T``, so the signs of ``diag(U)`` are the
    signs of D. Without pivoting that factorization is not backward stable for an indefinite
    matrix, so the count is certified by its backward error: one solve with a random right-hand
    side must have a normwise backward error below :data:`INERTIA_BACKWARD_TOL`; then the count
    is that of a matrix within that distance of ``K - tau M``, hence right whenever tau is
    farther than that from every eigenvalue. Otherwise (a tiny pivot, tau on an eigenvalue) a
    :class:`SolverError` says so, and callers move tau.

    From :data:`PARDISO_MIN` rows on, and where the optional MKL PARDISO is installed
    (``pip install 'jghks[fast]'``, :mod:`jghks.linalg.pardiso`), its pivoted LDL^T gives the
    count instead, certified the same way (no perturbed pivot, the same backward error bound),
    with the same counts. A count it cannot certify falls back to SuperLU's.
    """
    A = (K - tau * M).tocsc()
    if A.shape[0] >= PARDISO_MIN and pardiso.available():
        try:
            return pardiso.inertia(A, INERTIA_BACKWARD_TOL)[0]
        except pardiso.Unreliable:
            pass  # SuperLU's count below decides (and refuses a point on an eigenvalue)
    try:
        lu = factor.symmetric_lu(A)
    except factor.FactorizationError as exc:  # an exactly zero pivot: tau hit an eigenvalue
        raise SolverError(f"inertia count at tau={tau:.6g} failed: {exc}") from exc
    if not np.array_equal(lu.perm_r, lu.perm_c):
        raise SolverError(f"inertia count at tau={tau:.6g} is not reliable: the factorization "
                          "exchanged rows (a zero pivot), so its pivots are not an inertia")
    x = np.random.default_rng(0).standard_normal(A.shape[0])
    b = A @ x
    with np.errstate(all="ignore"):
        err = factor.backward_error(A, lu.solve(b), b)
    if not err <= INERTIA_BACKWARD_TOL:
        raise SolverError(f"inertia count at tau={tau:.6g} is not reliable: the unpivoted "
                          f"LDL^T of K - tau M has backward error {err:.1e} (tau is too close "
                          "to an eigenvalue, or the pencil is ill-conditioned there)")
    return int(np.sum(lu.U.diagonal() < 0))


#: Relative width above which a gap between computed eigenvalues is real, not round-off: the
#: wanted pairs converge to ~1e-12 relative, so this leaves six digits of safety.
GAP_RTOL = 1e-6


def _relative_gaps(evals: np.ndarray, k: int, scale: float) -> np.ndarray:
    """gaps[i] = (evals[k + i] - evals[k + i - 1]) / max(evals[k + i], scale)."""
    return (evals[k:] - evals[k - 1:-1]) / np.maximum(evals[k:], scale)


def real_gap(evals: np.ndarray, k: int, scale: float) -> int | None:
    """The index j >= k of the widest relative gap between evals[j-1] and evals[j] among the
    computed ones, if it is real (wider than :data:`GAP_RTOL`); None when every gap from k on
    is round-off (k ends inside a cluster that the computed pairs do not get past)."""
    gaps = _relative_gaps(evals, k, scale)
    if len(gaps) == 0 or gaps.max() <= GAP_RTOL:
        return None
    return k + int(np.argmax(gaps))


def cluster_start(evals: np.ndarray, k: int, scale: float) -> int:
    """First index of the cluster (eigenvalues joined by gaps of round-off) holding evals[k-1]."""
    i = k - 1
    while i > 0 and (evals[i] - evals[i - 1]) / max(evals[i], scale) <= GAP_RTOL:
        i -= 1
    return i


class EarlyCount:
    """The count check started before the iteration has converged, in a second thread.

    At each restart of the Lanczos iteration (:meth:`propose`, given the Ritz values) a split
    point is chosen from the current estimates as the final check would choose it, and
    ``count(tau)`` starts in a worker thread when none is running (SuperLU releases the GIL,
    so the factorization runs beside the iteration). :meth:`take` then accepts a point only
    if the *final* eigenvalues leave it in a real gap, at least GAP_RTOL / 2 of relative
    distance from both neighbours (what the midpoint of a gap wider than GAP_RTOL has) and
    with k or more computed eigenvalues below it and one above: the count there certifies
    the pairs exactly as a count at the final point would. Otherwise (the estimates moved,
    the count failed) the caller counts again, as without this.
    """

    def __init__(self, count, k: int, sigma: float, scale: float, nev: int):
        self.count, self.k, self.sigma, self.scale, self.nev = count, k, sigma, scale, nev
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self.started: list[tuple[float, concurrent.futures.Future]] = []

    def _below(self, evals: np.ndarray, tau: float) -> int | None:
        """How many of ``evals`` lie below ``tau`` when tau is in a real gap with k or more
        of them below and one above; else None."""
        i = int(np.searchsorted(evals, tau))
        if not self.k <= i < len(evals):
            return None
        width = max(float(evals[i]), self.scale)
        return i if min(tau - evals[i - 1], evals[i] - tau) / width > GAP_RTOL / 2 else None

    def propose(self, theta: np.ndarray) -> None:
        """Start a count at the split point of these Ritz values, unless one is running or a
        started one's point still lies in a real gap of them (one count is the usual total:
        each competes with the iteration for memory bandwidth)."""
        top = np.asarray(theta[: self.nev])
        if len(top) < self.nev or not np.all(top > 0):
            return
        evals = np.sort(self.sigma + 1.0 / top)
        if self.started and (not self.started[-1][1].done() or any(
                self._below(evals, tau) is not None for tau, _ in self.started)):
            return
        j = real_gap(evals, self.k, self.scale)
        if j is not None:
            tau = 0.5 * (evals[j - 1] + evals[j])
            self.started.append((tau, self.pool.submit(self.count, tau)))

    def take(self, evals: np.ndarray) -> tuple[float, int, int] | None:
        """``(tau, expected, inertia)`` from a started count that the final ``evals``
        (ascending) validate, or None."""
        try:
            for tau, job in reversed(self.started):
                i = self._below(evals, tau)
                if i is None:
                    continue
                try:
                    return float(tau), i, int(job.result())
                except SolverError:  # tau too close to an eigenvalue: try another, or recount
                    continue
            return None
        finally:
            self.close()

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
