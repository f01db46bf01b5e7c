"""What the solver's second thread does, and the Lanczos buffers: the count check started early
(jghks.spectra.inertia.EarlyCount) certifies the same pairs as a count after convergence, a
point that the final eigenvalues do not validate is never used, the restart rotation split over
two threads is the serial one, and reused memory changes no result."""

import numpy as np
import pytest

import jghks
import jghks.mesh.shapes as shapes
from jghks.linalg import factor, lanczos
from jghks.spectra import inertia, pencil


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


def test_lanczos_gives_the_same_pairs_when_the_operator_reuses_its_output():
    K, M = _pencil()
    sigma = pencil.default_shift(K, M)
    solve, _ = factor.factorize(K - sigma * M)
    s = np.sqrt(M.diagonal())[:, None]
    v0 = np.random.default_rng(0).standard_normal((K.shape[0], 8))
    fresh = lambda B: s * solve(s * B)  # noqa: E731
    th_a, X_a = lanczos.largest_eigenpairs(fresh, None, 40, 81, s * v0)
    th_b, X_b = lanczos.largest_eigenpairs(pencil._scaled(solve, s), None, 40, 81, s * v0)
    np.testing.assert_allclose(th_b, th_a, rtol=1e-13)
    np.testing.assert_allclose(np.abs(X_b.T @ X_a), np.eye(40), atol=1e-9)


def test_the_cholmod_solve_writes_into_the_given_memory():
    if not factor.have_cholmod():
        pytest.skip("cholespy is not installed")
    K, M = _pencil()
    solve, used = factor.factorize(K + M)
    B = np.random.default_rng(1).standard_normal((K.shape[0], 5))
    out = np.full_like(B, np.nan)
    x = solve(B, out=out)
    assert x is out
    np.testing.assert_allclose((K + M) @ x, B, atol=1e-10)


def test_the_rotation_over_two_threads_equals_the_serial_one():
    import concurrent.futures

    rng = np.random.default_rng(2)
    X = np.asfortranarray(rng.standard_normal((5000, 48)))
    Y = np.asfortranarray(rng.standard_normal((40, 30)))
    expected = X[:, :40] @ Y
    serial, split = X.copy(order="F"), X.copy(order="F")
    lanczos._rotate_in_place(serial, 40, Y, rows=512)
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        lanczos._rotate_in_place(split, 40, Y, rows=512, pool=pool)
    np.testing.assert_allclose(serial[:, :30], expected, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(split[:, :30], serial[:, :30])
    np.testing.assert_array_equal(split[:, 30:], X[:, 30:])  # the rest untouched
