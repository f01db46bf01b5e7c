"""jghks.linalg: the sparse factorizations (CHOLMOD, SuperLU, symmetric LU orderings and their
inertia), block Lanczos (standard form, exact vectors in the start block, reused buffers), and the
restart rotation over two threads."""

import numpy as np
import pytest
import jghks
import jghks.mesh.shapes as shapes
from jghks.linalg import factor, lanczos
from jghks.spectra import solve as pencil


@pytest.mark.parametrize("ordering", factor.ORDERINGS)
def test_symmetric_lu_orderings_agree_on_solves_and_inertia(ordering):
    """Every ordering solves K - tau M and counts the eigenvalues below tau (Sylvester) alike;
    the count is checked against a dense eigensolve."""
    import scipy.linalg

    mesh = shapes.square(12, jitter=0.3)
    K, M = jghks.laplacian0(mesh, hodge0="mixed")
    lam = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    tau = 0.5 * (lam[30] + lam[31])
    A = (K - tau * M).tocsc()
    lu = factor.symmetric_lu(A, ordering)
    b = np.random.default_rng(0).normal(size=(A.shape[0], 3))
    np.testing.assert_allclose(A @ lu.solve(b), b, atol=1e-9)
    assert int(np.sum(lu.U.diagonal() < 0)) == 31
    assert jghks.count_below(K, M, tau) == 31
    with pytest.raises(ValueError, match="ordering"):
        factor.symmetric_lu(A, "AMD")


def test_lanczos_standard_form_for_a_diagonal_mass_equals_the_general_path():
    from jghks.linalg import lanczos
    from jghks.spectra import solve as pencil

    mesh = shapes.square(30, jitter=0.3, seed=3)
    K, M = jghks.laplacian0(mesh, hodge0="mixed")
    assert pencil.diagonal(M) is not None and pencil.diagonal(K) is None
    sigma = pencil.default_shift(K, M)
    solve, _ = factor.factorize(K - sigma * M)
    v0 = np.random.default_rng(0).standard_normal((K.shape[0], 8))
    th_a, X_a = pencil.lanczos_pairs(solve, M, 30, 61, v0, None)  # standard form
    th_b, X_b = lanczos.largest_eigenpairs(solve, M, 30, 61, v0, tol=1e-12)
    np.testing.assert_allclose(th_a, th_b, rtol=1e-11)
    for X in (X_a, X_b):
        np.testing.assert_allclose(X.T @ (M @ X), np.eye(30), atol=1e-10)
        lam = sigma + 1 / th_a
        R = K @ X - (M @ X) * lam
        assert np.abs(R).max() < 1e-9 * abs(K).max()


@pytest.mark.parametrize("n, n_exact, with_mass", [(600, 1, False), (300, 3, False),
                                                   (300, 1, True), (300, 3, True)])
def test_block_lanczos_with_exact_eigenvectors_in_the_start_block(n, n_exact, with_mass):
    """0.1: one deficient column made block Lanczos replace the whole block by random
    vectors with R = 0, so the residual estimate stopped being a bound (600 x 600, an exact
    eigenvector in the start block: estimated 1.1e-4, true 5.4e-3, no convergence in 300
    restarts). Column-wise deflation keeps the Lanczos relation."""
    import scipy.sparse as sp

    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = np.sort(rng.uniform(0, 1, n))[::-1]
    if with_mass:  # the generalized form: A = M^-1/2 S M^-1/2 with eigenvectors M^-1/2 Q
        d = rng.uniform(0.5, 2.0, n)
        M = sp.diags(d).tocsr()
        X_true = Q / np.sqrt(d)[:, None]
        op = lambda B: X_true @ (lam[:, None] * (X_true.T @ B))  # noqa: E731  (inv(K) M-like)
    else:
        M, X_true = None, Q
        A = (Q * lam) @ Q.T
        op = lambda B: A @ B  # noqa: E731
    V0 = rng.standard_normal((n, 8))
    V0[:, :n_exact] = X_true[:, 2:2 + n_exact]
    theta, X = lanczos.largest_eigenpairs(op, M, 20, 60, V0, tol=1e-12, max_restarts=300)
    np.testing.assert_allclose(theta, lam[:20], rtol=1e-10)
    MX = X if M is None else M @ X
    R = op(MX) - X * theta  # the true residual of the operator X -> op(M X)
    assert np.linalg.norm(R, axis=0).max() < 1e-9
    np.testing.assert_allclose(X.T @ MX, np.eye(20), atol=1e-10)


def _pencil():
    K, M = jghks.laplacian0(shapes.square(40, jitter=0.3, seed=5), hodge0="mixed")
    return K.tocsr(), M.tocsr()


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
