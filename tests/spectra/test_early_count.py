"""What the solver's second thread does: the count check started early
(jghks.spectra.inertia.EarlyCount) certifies the same pairs as a count after convergence, and a
point that the final eigenvalues do not validate is never used. (The Lanczos buffers and the
rotation over two threads: tests/linalg/test_factor_and_lanczos.py.)"""

import numpy as np
import pytest
import jghks
import jghks.mesh.shapes as shapes
from jghks.linalg import factor
from jghks.spectra import inertia, solve as pencil


def _pencil():
    K, M = jghks.laplacian0(shapes.square(40, jitter=0.3, seed=5), hodge0="mixed")
    return K.tocsr(), M.tocsr()


def _solve(K, M, count, early, k=60):
    sigma = pencil.default_shift(K, M)
    solve, _ = factor.factorize(K - sigma * M)
    info = jghks.SolveRecord()
    evals, evecs = pencil.shift_invert(K, M, k, sigma, solve, margin=8, info=info,
                                       count=count, threads=2 if early else 1)
    return evals, evecs, info


def test_an_early_count_certifies_the_same_pairs_as_a_count_after_convergence():
    K, M = _pencil()
    calls = []

    def count(tau):
        calls.append(tau)
        return inertia.count_below(K, M, tau)

    ev0, X0, info0 = _solve(K, M, count, early=False)
    n_late = len(calls)
    ev1, X1, info1 = _solve(K, M, count, early=True)
    assert info1.count_check["early"] is True  # the point counted while Lanczos ran
    assert info1.count_check["tau"] in calls[n_late:]
    assert info1.count_check["inertia"] == info1.count_check["expected"] >= 60
    np.testing.assert_allclose(ev1, ev0, rtol=1e-12, atol=1e-12 * ev0.max())
    np.testing.assert_allclose(np.abs(X1.T @ (M @ X0)), np.eye(60), atol=1e-8)
    assert "early" not in info0.count_check


def test_a_disagreeing_early_count_is_counted_again_at_the_final_point():
    K, M = _pencil()
    calls = []

    def count(tau):  # the first (early) count lies: it must not decide anything
        calls.append(tau)
        return inertia.count_below(K, M, tau) + (1 if len(calls) == 1 else 0)

    evals, _, info = _solve(K, M, count, early=True)
    assert len(calls) == 2 and info.count_check["early"] is False
    assert info.count_check["inertia"] == info.count_check["expected"]
    assert info.count_check["tau"] == pytest.approx(calls[1])


def test_an_early_point_is_taken_only_inside_a_real_gap_of_the_final_eigenvalues():
    early = inertia.EarlyCount(lambda tau: int(tau), k=2, sigma=0.0, scale=1.0, nev=4)
    early.propose(1.0 / np.array([1.0, 2.0, 5.0, 6.0]))  # estimates 1, 2, 5, 6: tau = 3.5
    assert [tau for tau, _ in early.started] == [3.5]
    early.propose(1.0 / np.array([1.0, 2.0, 5.0, 6.0]))  # still valid: no second count
    assert len(early.started) == 1
    # the final eigenvalues moved: 3.5 now sits on one (within round-off), so it is refused
    assert early._below(np.array([1.0, 2.0, 3.5 + 1e-9, 6.0]), 3.5) is None
    # fewer than k below, or none above: refused
    assert early._below(np.array([1.0, 4.0, 5.0, 6.0]), 3.5) is None
    assert early._below(np.array([1.0, 2.0, 3.0, 3.2]), 3.5) is None
    assert early.take(np.array([1.0, 2.0, 5.0, 6.0])) == (3.5, 2, 3)


def test_an_early_count_that_fails_falls_back_to_none():
    def count(tau):
        raise jghks.SolverError("tau too close")

    early = inertia.EarlyCount(count, k=1, sigma=0.0, scale=1.0, nev=3)
    early.propose(1.0 / np.array([1.0, 3.0, 4.0]))
    assert early.take(np.array([1.0, 3.0, 4.0])) is None


def test_threads_is_validated_and_one_thread_counts_after_convergence():
    with pytest.raises(ValueError, match="threads must be None, 1 or 2"):
        jghks.ShiftInvert(threads=3)
    mesh = shapes.square(40, jitter=0.3, seed=5)
    one = jghks.spectrum0(mesh, 40, solver=jghks.ShiftInvert(threads=1))
    two = jghks.spectrum0(mesh, 40, solver=jghks.ShiftInvert(threads=2))
    assert "early" not in one.info.count_check
    np.testing.assert_allclose(two.evals, one.evals, rtol=1e-11, atol=1e-11)
