"""The fast eigensolvers against the plain scipy path: equal spectra, every boundary condition."""

import warnings
import numpy as np
import pytest
import jghks
import jghks.mesh.shapes as shapes
from jghks.linalg import factor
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
    return jghks.eigenpairs(K, M, k, solver=jghks.PlainEigsh())[0]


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
    assert fast.info.method == "exact-sequence"
    plain = _plain(mesh, k, bc)
    np.testing.assert_allclose(fast.evals, plain, rtol=1e-8, atol=1e-10 * plain.max())
    assert _residual(mesh, fast, bc) < 1e-8
    M = jghks.laplacian1(mesh, bc=bc).mass
    X = fast.evecs[jghks.free_dofs(mesh, 1, bc)]
    np.testing.assert_allclose(X.T @ (M @ X), np.eye(k), atol=1e-9)
    assert fast.n_zero() == (mesh.betti1 if bc == "absolute" else fast.info.harmonic_expected)


def test_direct_path_equals_plain_and_uses_cholmod_when_available():
    mesh = MESHES["jittered square (non-Delaunay, boundary)"]
    direct = jghks.spectrum1(mesh, 30, method="direct", solver=jghks.ShiftInvert())
    assert direct.info.factorization == ("cholmod" if factor.have_cholmod() else "superlu")
    np.testing.assert_allclose(direct.evals, _plain(mesh, 30, "absolute"), rtol=1e-8)


@pytest.mark.parametrize("backend", ["superlu", "cholmod"])
def test_backends_agree(backend):
    if backend == "cholmod" and not factor.have_cholmod():
        pytest.skip("cholespy not installed")
    mesh = MESHES["torus (two harmonic forms)"]
    spec = jghks.spectrum1(mesh, 30,
                           solver=jghks.Auto(sparse=jghks.ShiftInvert(factorization=backend)))
    assert spec.info.factorization == backend
    np.testing.assert_allclose(spec.evals, _plain(mesh, 30, "absolute"), rtol=1e-8, atol=1e-12)
    s0 = jghks.spectrum0(mesh, 30, solver=jghks.ShiftInvert(factorization=backend))
    K, M = jghks.laplacian0(mesh)
    np.testing.assert_allclose(s0.evals, jghks.eigenpairs(K, M, 30, solver=jghks.PlainEigsh())[0],
                               rtol=1e-8, atol=1e-12)


def test_without_cholespy_everything_falls_back_to_superlu(monkeypatch):
    monkeypatch.setattr(factor, "_cholespy", None)
    assert not factor.have_cholmod()
    mesh = MESHES["icosphere"]
    spec = jghks.spectrum1(mesh, 20)
    assert spec.info.factorization == "superlu"
    np.testing.assert_allclose(spec.evals, _plain(mesh, 20, "absolute"), rtol=1e-8)
    with pytest.raises(ValueError, match="cholespy"):
        jghks.spectrum1(mesh, 20, solver=jghks.ShiftInvert(factorization="cholmod"))


def test_dirichlet_and_neumann_fast_equal_plain():
    mesh = MESHES["jittered square (non-Delaunay, boundary)"]
    for bc in ("neumann", "dirichlet"):
        K, M = jghks.laplacian0(mesh, bc=bc)
        fast = jghks.spectrum0(mesh, 40, bc=bc, solver=jghks.ShiftInvert()).evals
        np.testing.assert_allclose(fast, jghks.eigenpairs(K, M, 40, solver=jghks.PlainEigsh())[0],
                                   rtol=1e-8, atol=1e-12)


def test_reusing_a_delta0_spectrum_gives_the_same_result():
    mesh = MESHES["torus (two harmonic forms)"]
    s0 = jghks.spectrum0(mesh, 31, solver=jghks.ShiftInvert())
    a = jghks.spectrum1(mesh, 30, spectrum0_hint=s0)
    b = jghks.spectrum1(mesh, 30)
    assert a.info.delta0["reused"] and not b.info.delta0["reused"]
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
        kind = fast.info.hodge0
    K, M = jghks.laplacian1(mesh, hodge0=kind)
    plain = jghks.eigenpairs(K, M, mesh.betti1 + 20, solver=jghks.PlainEigsh())[0]
    np.testing.assert_allclose(fast.evals, plain, rtol=1e-8, atol=1e-10 * plain.max())
    assert fast.n_zero() == mesh.betti1
    assert _residual(mesh, fast, "absolute") < 1e-8


def test_lanczos_and_arpack_drivers_agree_and_the_fallback_works():
    mesh = MESHES["jittered square (non-Delaunay, boundary)"]
    K, M = jghks.laplacian0(mesh)
    a_info, b_info = jghks.SolveRecord(), jghks.SolveRecord()
    a = jghks.eigenpairs(K, M, 40, solver=jghks.ShiftInvert(jghks.Lanczos()), info=a_info)
    b = jghks.eigenpairs(K, M, 40, solver=jghks.ShiftInvert(jghks.Arpack()), info=b_info)
    assert a_info.driver == "lanczos" and b_info.driver == "arpack"
    np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-12)
    # eigenvectors agree up to sign (the eigenvalues here are simple)
    np.testing.assert_allclose(np.abs(a[1].T @ (M @ b[1])), np.eye(40), atol=1e-7)
    # force the stall path: no restarts allowed (0.1 monkeypatched a module global for this)
    c_info = jghks.SolveRecord()
    c = jghks.eigenpairs(K, M, 40, solver=jghks.ShiftInvert(jghks.Lanczos(max_restarts=0)),
                         info=c_info)
    assert c_info.driver.startswith("arpack")
    np.testing.assert_allclose(c[0], b[0], rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- the split exact sequence
@pytest.mark.parametrize("name,bc", [("jittered square (non-Delaunay, boundary)", "relative"),
                                     ("torus (two harmonic forms)", "absolute")])
@pytest.mark.parametrize("threads", [1, 2])
def test_spectra01_equals_spectrum0_and_spectrum1(name, bc, threads):
    """The joint solve (Delta0 in a second thread) gives both spectra as the separate calls do,
    and the plain scipy path agrees."""
    mesh = MESHES[name]
    bc0 = "neumann" if bc == "absolute" else "dirichlet"
    s0, s1 = jghks.spectra01(mesh, 35, 30, bc=bc, threads=threads)
    assert s1.info.threads == threads and s0.k == 35 and s1.k == 30
    np.testing.assert_allclose(s0.evals, jghks.spectrum0(mesh, 35, bc=bc0).evals, rtol=1e-9,
                               atol=1e-10)
    np.testing.assert_allclose(s1.evals, _plain(mesh, 30, bc), rtol=1e-8, atol=1e-10)
    assert _residual(mesh, s1, bc) < 1e-8


def test_one_and_two_threads_give_identical_spectra():
    mesh = MESHES["icosphere"]
    a = jghks.spectrum1(mesh, 40, threads=1)
    b = jghks.spectrum1(mesh, 40, threads=2)
    np.testing.assert_array_equal(a.evals, b.evals)
    np.testing.assert_array_equal(a.evecs, b.evecs)
    with pytest.raises(ValueError, match="threads"):
        jghks.spectrum1(mesh, 40, threads=3)


def test_split_counts_add_up_and_each_part_is_complete():
    """The split point holds k..1.3k+8 eigenvalues, and the parts computed are exactly the
    inertia counts (exact part from Delta0, the rest harmonic + co-exact)."""
    mesh = MESHES["icosphere"]  # l(l+1) with multiplicity 2l+1, twice: clusters everywhere
    spec = jghks.spectrum1(mesh, 40)
    split = spec.info.split
    assert 40 <= split["exact"] + split["harmonic+coexact"] <= 1.3 * 40 + 8
    assert spec.info.coexact["k"] == split["harmonic+coexact"]
    assert spec.info.delta0["k"] == split["exact"] + 1  # plus the constant
    # what the inertia says lies below tau is what was found
    K, M = jghks.laplacian1(mesh)
    assert jghks.count_below(K, M, split["tau"]) == split["exact"] + split["harmonic+coexact"]


@pytest.mark.parametrize("name,bc", [("icosphere", "absolute"),
                                     ("jittered square (non-Delaunay, boundary)", "relative"),
                                     ("torus (two harmonic forms)", "absolute")])
def test_spectra01_counts_once_on_edges_and_reads_delta0_off_its_pairs(name, bc, monkeypatch):
    """The joint solve took five inertia counts (two per split-point step, on vertices and on
    edges, and Delta0's own); the certified Delta0 pairs already say how many exact forms lie
    below a point, so the split costs one edge count (at the first guess, beside the Delta0
    solve) and the vertex factor is counted once, by Delta0's own certificate."""
    from jghks.spectra import inertia, solve

    sizes = []
    real = inertia.count_below

    def counted(K, M, tau):
        sizes.append(K.shape[0])
        return real(K, M, tau)

    monkeypatch.setattr(inertia, "count_below", counted)
    monkeypatch.setattr(solve, "count_below", counted)
    mesh = MESHES[name]
    s0, s1 = jghks.spectra01(mesh, 40, 40, bc=bc)
    split = s1.info.split
    assert split["inertia_counts"] == {"vertex": 0, "edge": 1}, split
    assert split["coexact_beside_delta0"] and s1.info.delta0["reused"] is False
    n_edges = len(jghks.free_dofs(mesh, 1, bc))
    assert sorted(sizes, reverse=True)[0] == n_edges and len(sizes) == 2, sizes
    # and the same spectra as the separate solves, which count as before
    bc0 = "neumann" if bc == "absolute" else "dirichlet"
    np.testing.assert_allclose(s1.evals, jghks.spectrum1(mesh, 40, bc=bc).evals, rtol=1e-9,
                               atol=1e-10)
    np.testing.assert_allclose(s0.evals, jghks.spectrum0(mesh, 40, bc=bc0).evals, rtol=1e-9,
                               atol=1e-10)


def test_split_point_search_on_a_clustered_count():
    """_split_point brackets and bisects on a step-shaped count (clusters of 15) and steps off a
    point where the count fails (an eigenvalue hit exactly)."""
    from jghks.spectra import exact_sequence

    calls = []

    def counts(tau):
        calls.append(tau)
        if len(calls) == 1:
            raise jghks.SolverError("zero pivot")
        total = 15 * int(tau // 10.0)  # jumps by 15 at every multiple of 10
        return total // 2, total - total // 2

    tau, (a, b) = exact_sequence._split_point(100, counts, area=2 * np.pi)
    assert 100 <= a + b <= 138 and len(calls) < 12
    with pytest.raises(jghks.SolverError, match="could not find"):
        exact_sequence._split_point(100, lambda tau: (0, 0), area=1.0)


def test_a_part_that_misses_eigenvalues_is_refused():
    """The completeness check: asking for one more eigenvalue below tau than there are (as an
    iteration that skipped one would look) raises instead of returning a wrong spectrum."""
    from jghks.spectra import exact_sequence

    mesh = shapes.icosphere(3)
    K, M = jghks.laplacian0(mesh)
    tau = 25.0  # between l = 4 (about 20) and l = 5 (about 30): 25 eigenvalues below
    n = jghks.count_below(K, M, tau)
    solver = jghks.ShiftInvert()
    ev, _ = exact_sequence._pairs_below(K, M, n, tau, solver=solver, info=jghks.SolveRecord())
    assert len(ev) == n and ev[-1] < tau
    with pytest.raises(jghks.SolverError, match="inertia count says 26"):
        exact_sequence._pairs_below(K, M, n + 1, tau, solver=solver, info=jghks.SolveRecord())


def test_face_operator_is_the_shift_inverted_2_form_pencil():
    """FaceProblem.op, built from one sparse solve, equals D^1/2 (G - sigma D)^-1 D^1/2 with the
    dense G = d1 M1^-1 d1^T and D = diag(face areas), on the constant-free subspace."""
    from jghks.spectra import coexact, solve as pencil

    mesh = shapes.torus(9, 5)
    prob = coexact.CoexactProblem(mesh, jghks.laplacian1(mesh, "absolute"))
    sigma = -pencil.pencil_scale(prob.S, prob.M)
    solve, _ = factor.factorize(prob.S - sigma * prob.M)
    face = coexact.FaceProblem(mesh, prob, "absolute", sigma, solve)
    D1 = prob.D1.toarray()
    G = D1 @ np.linalg.solve(prob.M.toarray(), D1.T)
    r = np.sqrt(mesh.areas)
    dense = r[:, None] * np.linalg.solve(G - sigma * np.diag(mesh.areas), np.diag(r))
    Y = face.deflate(np.random.default_rng(2).standard_normal((mesh.n_faces, 5)))
    np.testing.assert_allclose(face.op(Y), face.deflate(dense @ Y), rtol=1e-9, atol=1e-11)
    assert face.U.shape[1] == 1  # one closed component: one constant 2-form


@pytest.mark.parametrize("name", list(MESHES))
@pytest.mark.parametrize("bc", ["absolute", "relative"])
def test_coexact_on_faces_equals_coexact_on_edges(name, bc):
    """The face formulation (the default) and the projected edge problem give the same Delta1
    spectrum, harmonic forms included (the torus has two); the choice is an option of the
    solver object (0.2 had a module flag that tests patched)."""
    mesh = MESHES[name]
    if bc == "relative" and mesh.is_closed:
        pytest.skip("relative = absolute on a closed mesh")
    faces = jghks.spectrum1(mesh, 40, bc=bc, threads=1)
    assert faces.info.coexact["driver"] == "lanczos on faces"
    edges = jghks.spectrum1(mesh, 40, bc=bc, threads=1,
                            solver=jghks.ShiftInvert(coexact_on_faces=False))
    assert edges.info.coexact["driver"] == "lanczos"
    np.testing.assert_allclose(faces.evals, edges.evals, rtol=1e-9, atol=1e-10)
    assert _residual(mesh, faces, bc) < 1e-8
    # the same eigenspaces: within each cluster of equal eigenvalues (but the last, which k may
    # cut) one basis is an orthogonal transform of the other
    M = jghks.laplacian1(mesh, bc=bc).mass
    keep = jghks.free_dofs(mesh, 1, bc)
    C = faces.evecs[keep].T @ (M @ edges.evecs[keep])
    ev = faces.evals
    breaks = np.flatnonzero(np.diff(ev) > 1e-6 * ev.max()) + 1
    clusters = np.split(np.arange(len(ev)), breaks)[:-1]
    assert len(clusters) >= 3
    for g in clusters:
        np.testing.assert_allclose(np.linalg.svd(C[np.ix_(g, g)], compute_uv=False), 1.0,
                                   atol=1e-6)


def test_merge_gathers_in_row_blocks_and_takes_the_smallest():
    """coexact.merge (the k smallest of the exact and co-exact parts, gathered a block of rows
    at a time into one result) against the concatenate-and-index formula, with a partial last
    block, interleaved values, ties kept in order (exact first) and an empty part."""
    from jghks.spectra import coexact

    rng = np.random.default_rng(3)
    n = 1000
    ve, vc = np.array([0.5, 2.0, 2.0, 7.0]), np.array([1.0, 2.0, 3.0])
    Xe, Xc = rng.standard_normal((n, 4)), rng.standard_normal((n, 3))
    for k in (1, 5, 7):
        for rows in (64, 333, n, 1 << 15):
            vals, vecs, order = coexact.merge(ve, Xe, vc, Xc, k, rows=rows)
            ref = np.argsort(np.concatenate([ve, vc]), kind="stable")[:k]
            np.testing.assert_array_equal(order, ref)
            np.testing.assert_array_equal(vals, np.concatenate([ve, vc])[ref])
            np.testing.assert_array_equal(vecs, np.concatenate([Xe, Xc], axis=1)[:, ref])
            assert vecs.flags.c_contiguous
    vals, vecs, _ = coexact.merge(np.zeros(0), np.zeros((n, 0)), vc, Xc, 2, rows=100)
    np.testing.assert_array_equal(vecs, Xc[:, :2])


def test_merge_makes_no_full_size_temporary():
    """The merge's traced peak (NumPy reports its buffers to tracemalloc) is the result plus
    one block of rows, not the two full (n, k) copies that concatenating and then indexing
    made (2.4 GB each on a 3M-edge mesh)."""
    import tracemalloc

    from jghks.spectra import coexact

    n = 400_000
    Xe, Xc = np.ones((n, 4)), np.ones((n, 3))
    tracemalloc.start()
    try:
        _, vecs, _ = coexact.merge(np.arange(4.0), Xe, np.arange(3.0) + 0.5, Xc, 7)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1.5 * vecs.nbytes, (peak / 2**20, vecs.nbytes / 2**20)
