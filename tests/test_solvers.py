"""The fast eigensolvers against the plain scipy path: equal spectra, every boundary condition."""

import warnings

import numpy as np
import pytest

import jghks
import jghks.shapes as shapes
from jghks import factor
from helpers import DATA, shared_mesh


def _meshes():
    return {
        "jittered square (non-Delaunay, boundary)": shapes.square(30, jitter=0.3, seed=11),
        "torus (two harmonic forms)": jghks.load_mesh(DATA / "torus.obj"),
        "icosphere": shapes.icosphere(3),
    }


MESHES = _meshes()


def _plain(mesh, k, bc):
    K, M = jghks.laplacian1(mesh, bc=bc)
    return jghks.eigenpairs(K, M, k, solver="scipy")[0]


def _residual(mesh, spec, bc):
    K, M = jghks.laplacian1(mesh, bc=bc)
    X = spec.evecs[jghks.free_dofs(mesh, 1, bc)]
    R = K @ X - (M @ X) * spec.evals
    return np.abs(R).max() / abs(K).max()


@pytest.mark.parametrize("name", list(MESHES))
@pytest.mark.parametrize("bc", ["absolute", "relative"])
def test_exact_sequence_equals_plain_scipy(name, bc):
    mesh = MESHES[name]
    if bc == "relative" and mesh.is_closed:
        pytest.skip("relative = absolute on a closed mesh")
    k = 40
    fast = jghks.spectrum1(mesh, k, bc=bc, method="exact-sequence")
    assert fast.info["method"] == "exact-sequence"
    plain = _plain(mesh, k, bc)
    np.testing.assert_allclose(fast.evals, plain, rtol=1e-8, atol=1e-10 * plain.max())
    assert _residual(mesh, fast, bc) < 1e-8
    M = jghks.laplacian1(mesh, bc=bc)[1]
    X = fast.evecs[jghks.free_dofs(mesh, 1, bc)]
    np.testing.assert_allclose(X.T @ (M @ X), np.eye(k), atol=1e-9)
    assert fast.n_zero() == (mesh.betti1 if bc == "absolute" else fast.info["harmonic_expected"])


def test_direct_path_equals_plain_and_uses_cholmod_when_available():
    mesh = MESHES["jittered square (non-Delaunay, boundary)"]
    direct = jghks.spectrum1(mesh, 30, method="direct", solver="shift-invert")
    assert direct.info["factorization"] == ("cholmod" if factor.have_cholmod() else "superlu")
    np.testing.assert_allclose(direct.evals, _plain(mesh, 30, "absolute"), rtol=1e-8)


@pytest.mark.parametrize("backend", ["superlu", "cholmod"])
def test_backends_agree(backend):
    if backend == "cholmod" and not factor.have_cholmod():
        pytest.skip("cholespy not installed")
    mesh = MESHES["torus (two harmonic forms)"]
    spec = jghks.spectrum1(mesh, 30, factorization=backend)
    assert spec.info["factorization"] == backend
    np.testing.assert_allclose(spec.evals, _plain(mesh, 30, "absolute"), rtol=1e-8, atol=1e-12)
    s0 = jghks.spectrum0(mesh, 30, factorization=backend, solver="shift-invert")
    K, M = jghks.laplacian0(mesh)
    np.testing.assert_allclose(s0.evals, jghks.eigenpairs(K, M, 30, solver="scipy")[0],
                               rtol=1e-8, atol=1e-12)


def test_without_cholespy_everything_falls_back_to_superlu(monkeypatch):
    monkeypatch.setattr(factor, "_cholespy", None)
    assert not factor.have_cholmod()
    mesh = MESHES["icosphere"]
    spec = jghks.spectrum1(mesh, 20)
    assert spec.info["factorization"] == "superlu"
    np.testing.assert_allclose(spec.evals, _plain(mesh, 20, "absolute"), rtol=1e-8)
    with pytest.raises(ValueError, match="cholespy"):
        jghks.spectrum1(mesh, 20, factorization="cholmod")


def test_dirichlet_and_neumann_fast_equal_plain():
    mesh = MESHES["jittered square (non-Delaunay, boundary)"]
    for bc in ("neumann", "dirichlet"):
        K, M = jghks.laplacian0(mesh, bc=bc)
        fast = jghks.spectrum0(mesh, 40, bc=bc, solver="shift-invert").evals
        np.testing.assert_allclose(fast, jghks.eigenpairs(K, M, 40, solver="scipy")[0],
                                   rtol=1e-8, atol=1e-12)


def test_reusing_a_delta0_spectrum_gives_the_same_result():
    mesh = MESHES["torus (two harmonic forms)"]
    s0 = jghks.spectrum0(mesh, 31, solver="shift-invert")
    a = jghks.spectrum1(mesh, 30, spectrum0_hint=s0)
    b = jghks.spectrum1(mesh, 30)
    assert a.info["delta0"]["reused"] and not b.info["delta0"]["reused"]
    np.testing.assert_allclose(a.evals, b.evals, rtol=1e-12, atol=1e-14)


def test_exact_sequence_refuses_the_dec_stiffness():
    with pytest.raises(ValueError, match="whitney"):
        jghks.spectrum1(MESHES["icosphere"], 10, hodge1_stiffness="dec", method="exact-sequence")


@pytest.mark.parametrize("rel", ["boundary/plane_holes.obj", "closed/fertility.off"])
def test_real_meshes_with_zero_modes(rel):
    mesh = shared_mesh(rel)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
        fast = jghks.spectrum1(mesh, mesh.betti1 + 20)
        kind = fast.info["hodge0"]
    K, M = jghks.laplacian1(mesh, hodge0=kind)
    plain = jghks.eigenpairs(K, M, mesh.betti1 + 20, solver="scipy")[0]
    np.testing.assert_allclose(fast.evals, plain, rtol=1e-8, atol=1e-10 * plain.max())
    assert fast.n_zero() == mesh.betti1
    assert _residual(mesh, fast, "absolute") < 1e-8


def test_lanczos_and_arpack_drivers_agree_and_the_fallback_works(monkeypatch):
    from jghks import spectra

    mesh = MESHES["jittered square (non-Delaunay, boundary)"]
    K, M = jghks.laplacian0(mesh)
    a_info, b_info = {}, {}
    a = jghks.eigenpairs(K, M, 40, solver="shift-invert", driver="lanczos", info=a_info)
    b = jghks.eigenpairs(K, M, 40, solver="shift-invert", driver="arpack", info=b_info)
    assert a_info["driver"] == "lanczos" and b_info["driver"] == "arpack"
    np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-12)
    # eigenvectors agree up to sign (the eigenvalues here are simple)
    np.testing.assert_allclose(np.abs(a[1].T @ (M @ b[1])), np.eye(40), atol=1e-7)
    monkeypatch.setattr(spectra, "LANCZOS_MAX_RESTARTS", 0)  # force the stall path
    c_info = {}
    c = jghks.eigenpairs(K, M, 40, solver="shift-invert", info=c_info)
    assert c_info["driver"].startswith("arpack")
    np.testing.assert_allclose(c[0], b[0], rtol=1e-12, atol=1e-12)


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
