"""The eigensolver on clusters, components and adversarial pencils: each case a regression test of a defect once seen."""

import functools
from pathlib import Path
import numpy as np
import scipy.linalg
import pytest
import jghks
import jghks.mesh.shapes as shapes
from jghks.linalg import lanczos
from jghks.spectra import coexact
from helpers import DATA


def _residual(mesh, spec, bc):
    K, M = jghks.laplacian1(mesh, bc=bc, hodge0=spec.info.hodge0)
    X = spec.evecs[jghks.free_dofs(mesh, 1, bc)]
    R = K @ X - (M @ X) * spec.evals
    return np.abs(R).max() / abs(K).max()


@pytest.mark.parametrize("mesh, bc", [
    (shapes.square(30, jitter=0.3, seed=11), "absolute"),
    (shapes.square(30, jitter=0.3, seed=11), "relative"),
    (jghks.load_mesh(DATA / "torus.obj"), "absolute"),
], ids=["square-absolute", "square-relative", "torus"])
def test_face_iteration_that_does_not_converge_falls_back_to_edges(mesh, bc, monkeypatch):
    """0.1: when the face iteration raised LanczosNoConvergence on its first attempt, the
    fallback to the edge problem died with UnboundLocalError (exit 3 on valid meshes: a CAD
    nut with sharp creases, a bumpy disc). The fallback must deliver the direct solve's pairs."""
    real = lanczos.largest_eigenpairs
    calls = []

    def stalls_on_faces(op, *args, **kwargs):
        if isinstance(getattr(op, "__self__", None), coexact.FaceProblem):
            calls.append(1)
            raise lanczos.LanczosNoConvergence("forced: the face iteration stalls")
        return real(op, *args, **kwargs)

    monkeypatch.setattr(lanczos, "largest_eigenpairs", stalls_on_faces)
    spec = jghks.spectrum1(mesh, 30, bc=bc, method="exact-sequence", threads=1)
    assert calls, "the face iteration was not tried"
    record = spec.info.coexact
    assert record["face_iteration"].startswith("stalled: no convergence (forced")
    assert record["driver"] in ("lanczos", "arpack")  # what ran on edges, not the face driver
    direct = jghks.spectrum1(mesh, 30, bc=bc, method="direct")
    np.testing.assert_allclose(spec.evals, direct.evals, rtol=1e-9, atol=1e-10)
    assert _residual(mesh, spec, bc) < 1e-8


def test_a_hint_from_another_pose_is_refused():
    """0.1: a Delta0 spectrum of another pose (same connectivity, other jitter) passed as
    spectrum0_hint was reused: Delta1 off by 9e-4 lam_k, relative residual 0.998, checks
    reported as passed. Now it is refused, and this mesh's own hint gives the plain result."""
    a = shapes.square(30, jitter=0.1, seed=1)
    b = shapes.square(30, jitter=0.1, seed=2)
    hint_b = jghks.spectrum0(b, 60, hodge0="mixed")
    with pytest.raises(ValueError, match="computed on another mesh"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_b, method="exact-sequence")
    hint_dir = jghks.spectrum0(a, 60, hodge0="mixed", bc="dirichlet")
    with pytest.raises(ValueError, match="needs 'neumann'"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_dir)
    hint_dec = jghks.spectrum0(a, 60, hodge0="barycentric")
    with pytest.raises(ValueError, match="its hodge0 is 'barycentric'"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_dec)
    own = jghks.spectrum0(a, 60, hodge0="mixed")
    with_hint = jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=own,
                                method="exact-sequence")
    assert with_hint.info.delta0["reused"]
    plain = jghks.spectrum1(a, 40, hodge0="mixed", method="direct")
    np.testing.assert_allclose(with_hint.evals, plain.evals, rtol=1e-9, atol=1e-10)
    assert _residual(a, with_hint, "absolute") < 1e-8


def identical_copies(n: int, subdivisions: int = 2) -> jghks.Mesh:
    s = shapes.icosphere(subdivisions)
    verts = np.concatenate([s.verts + [3.0 * i, 0.0, 0.0] for i in range(n)])
    faces = np.concatenate([s.faces + i * s.n_verts for i in range(n)])
    return jghks.Mesh.from_arrays(verts, faces, name=f"{n} x icosphere{subdivisions}")


@pytest.fixture(scope="module")
def twelve_spheres():
    mesh = identical_copies(12)
    K, M = jghks.laplacian0(mesh)
    dense = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    return mesh, dense


@pytest.mark.parametrize("k", [13, 20, 47, 48, 49])
def test_k_inside_a_cluster_of_identical_parts(twelve_spheres, k):
    """0.1: 12 disjoint identical spheres, k = 20 (inside the 36-fold cluster at lam ~ 2):
    'ARPACK skipped eigenvalues: 12 lie below 1.99999 but 20 were computed there', although
    the pairs were right (the count was taken at a round-off gap). Now tau sits in a real gap,
    the margin widens when there is none, and the record says so."""
    mesh, dense = twelve_spheres
    info = jghks.SolveRecord()
    K, M = jghks.laplacian0(mesh)
    ev, X = jghks.eigenpairs(K, M, k, solver=jghks.ShiftInvert(), info=info)
    np.testing.assert_allclose(ev, dense[:k], rtol=1e-9, atol=1e-10)
    check = info.count_check
    assert check["inertia"] == check["expected"] >= k
    gap_at = check["expected"]
    assert dense[gap_at] - dense[gap_at - 1] > 1e-6 * dense[gap_at]  # a real gap
    if 12 < k and k + 8 <= 48:  # the default margin ends inside the cluster
        assert "tau fell inside a cluster" in check["widened"]
    spec1 = jghks.spectrum1(mesh, k, method="exact-sequence", threads=1)
    direct = jghks.spectrum1(mesh, k, method="direct", solver=jghks.ShiftInvert())
    np.testing.assert_allclose(spec1.evals, direct.evals, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("k", [3, 4, 5, 8, 9, 10, 15, 16, 17, 24, 25, 26, 35, 36, 37, 48, 49,
                               50, 63, 64, 65, 80, 81, 82, 99, 100, 101])
def test_sphere_clusters_at_every_l_boundary(k):
    """k at and beside every l^2 boundary of the sphere's clusters, with the production
    solver (not the dense path small meshes take)."""
    mesh = _sphere3()
    K, M = jghks.laplacian0(mesh)
    dense = _sphere3_dense()
    ev, X = jghks.eigenpairs(K, M, k, solver=jghks.ShiftInvert())
    np.testing.assert_allclose(ev, dense[:k], rtol=1e-9, atol=1e-10)
    R = K @ X - (M @ X) * ev
    assert np.abs(R).max() < 1e-8 * abs(K).max()


@functools.lru_cache(maxsize=1)
def _sphere3():
    return shapes.icosphere(3)


@functools.lru_cache(maxsize=1)
def _sphere3_dense():
    K, M = jghks.laplacian0(_sphere3())
    return scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)


def _dense_count(K, M, tau):
    return int(np.sum(scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True) < tau))


def test_inertia_counts_on_adversarial_pencils_are_right_or_refused():
    """The unpivoted LDL^T behind count_below is not backward stable for an indefinite
    K - tau M (0.1 only detected an exactly zero pivot). Every count must now equal the dense
    one or be refused with a SolverError, never be silently wrong: tau on, and within 1e-14
    of, eigenvalues; tiny leading pivots; random sparse pencils."""
    import scipy.sparse as sp

    rng = np.random.default_rng(7)
    cases = []
    for mesh in (shapes.icosphere(2), shapes.square(12, jitter=0.35, seed=3)):
        K, M = jghks.laplacian1(mesh)
        cases.append((K, M))
    for n in (30, 60):
        A = sp.random(n, n, density=0.1, random_state=rng.integers(1 << 30))
        K = (A @ A.T + sp.diags(rng.uniform(0, 1, n))).tocsr()
        M = sp.diags(rng.uniform(0.5, 2.0, n)).tocsr()
        cases.append((K, M))
    # a planted tiny pivot: [[d, 1], [1, 0]] blocks, indefinite, element growth 1/d
    blocks = [sp.csr_matrix(np.array([[d, 1.0], [1.0, 0.0]])) for d in (1e-15, 1e-9, 1e-3)]
    cases.append((sp.block_diag(blocks).tocsr(), sp.identity(6, format="csr")))
    certified = refused = 0
    for K, M in cases:
        ev = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
        taus = list(rng.uniform(ev.min() - 1, ev.max(), 6)) + [ev[len(ev) // 2]]
        taus += [ev[len(ev) // 3] * (1 + 1e-14), ev[len(ev) // 4] * (1 - 1e-14) + 1e-300, 0.0]
        for tau in taus:
            try:
                c = jghks.count_below(K, M, float(tau))
            except jghks.SolverError as exc:
                assert "not reliable" in str(exc) or "failed" in str(exc)
                refused += 1
                continue
            certified += 1
            exact = _dense_count(K, M, tau)
            near = np.sum(np.abs(ev - tau) <= 1e-10 * max(1.0, abs(tau)))
            assert abs(c - exact) <= near, (c, exact, tau)  # on an eigenvalue: either side
    assert certified > 3 * refused  # the check refuses the ill-conditioned ones only
    # the planted case at tau = 0: 0.1 counted 0 where 3 eigenvalues are below (silently)
    K, M = cases[-1]
    with pytest.raises(jghks.SolverError, match="not reliable"):
        jghks.count_below(K, M, 0.0)


def test_hodge0_whitney_is_refused_for_delta1_on_every_path():
    """0.1: refused by the direct path, accepted by the exact sequence, so whether the
    operator was allowed depended on the mesh size (method='auto' picks by size)."""
    small, large = shapes.square(8), shapes.square(30)
    for mesh, method in ((small, "auto"), (large, "auto"), (large, "exact-sequence"),
                         (large, "direct")):
        with pytest.raises(ValueError, match="hodge0='whitney' .* not diagonal"):
            jghks.spectrum1(mesh, 10, hodge0="whitney", method=method)
    with pytest.raises(ValueError, match="not diagonal"):
        jghks.spectra01(large, 10, 10, hodge0="whitney")
    assert jghks.spectrum0(large, 10, hodge0="whitney").info.hodge0 == "whitney"


def test_tol_and_restarts_reach_the_lanczos_driver(monkeypatch):
    """0.1: tol and maxiter were ARPACK's only; the default Lanczos driver ignored them. They
    are now Lanczos(tol, max_restarts), what 0.2 made of the keywords tol and maxiter."""
    seen = []
    real = lanczos.largest_eigenpairs

    def recording(*args, **kwargs):
        seen.append((kwargs["tol"], kwargs["max_restarts"]))
        return real(*args, **kwargs)

    monkeypatch.setattr(lanczos, "largest_eigenpairs", recording)
    mesh = shapes.square(30, jitter=0.1, seed=4)
    K, M = jghks.laplacian0(mesh, hodge0="mixed")
    tight = jghks.ShiftInvert(jghks.Lanczos(tol=1e-9, max_restarts=50))
    jghks.eigenpairs(K, M, 20, solver=tight)
    assert seen and set(seen) == {(1e-9, 50)}
    seen.clear()
    jghks.spectrum1(mesh, 20, hodge0="mixed", method="exact-sequence",
                    solver=jghks.Auto(sparse=tight), threads=1)
    assert seen and set(seen) == {(1e-9, 50)}  # the face iteration and the Delta0 part
    seen.clear()
    jghks.eigenpairs(K, M, 20, solver=jghks.ShiftInvert())
    assert set(seen) == {(1e-12, 30)}  # the defaults
    # bad values are refused by the objects, when they are made (0.1's keywords tol, maxiter)
    nan = float("nan")
    for bad in (lambda: jghks.Lanczos(tol=-1.0), lambda: jghks.Lanczos(tol=nan),
                lambda: jghks.Arpack(tol=-1.0), lambda: jghks.Arpack(tol=nan),
                lambda: jghks.PlainEigsh(tol=-1.0), lambda: jghks.PlainEigsh(tol=nan),
                lambda: jghks.Arpack(maxiter=0), lambda: jghks.Arpack(maxiter=2.5),
                lambda: jghks.PlainEigsh(maxiter=0), lambda: jghks.PlainEigsh(maxiter=2.5),
                lambda: jghks.Lanczos(max_restarts=-1), lambda: jghks.Lanczos(max_restarts=2.5)):
        with pytest.raises(ValueError, match="tol must be|maxiter must be|max_restarts must be"):
            bad()
    # and the 0.1 keywords themselves are refused on every path, naming the object to use
    for removed in ({"tol": 1e-9}, {"maxiter": 50}):
        with pytest.raises(TypeError, match=r"removed in 0\.3.*jghks\.Lanczos"):
            jghks.eigenpairs(K, M, 20, solver=jghks.ShiftInvert(), **removed)
        with pytest.raises(TypeError, match=r"removed in 0\.3.*jghks\.Lanczos"):
            jghks.spectrum1(mesh, 20, hodge0="mixed", **removed)


def _soup_of_triangles(n, seed=0):
    rng = np.random.default_rng(seed)
    verts = np.concatenate([rng.standard_normal((3, 3)) * 0.3 + [3.0 * i, 0, 0]
                            for i in range(n)])
    return jghks.Mesh.from_arrays(verts, np.arange(3 * n).reshape(n, 3), name=f"{n} triangles")


def _check_against_whole(mesh, spec, K, M, keep, k):
    dense = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)[:k]
    np.testing.assert_allclose(spec.evals, dense, rtol=1e-9, atol=1e-10)
    X = spec.evecs[keep]
    assert np.abs(K @ X - (M @ X) * spec.evals).max() < 1e-9 * abs(K).max()
    np.testing.assert_allclose(X.T @ (M @ X), np.eye(k), atol=1e-10)


def test_many_components_are_solved_apart():
    """0.1: 1000 disjoint triangles, k = 5, took 14 minutes (the Delta0 part asked the
    iterative solver for k + beta0 pairs). Components are independent problems: now each is
    solved apart, small ones densely on their block, and merged."""
    import time

    mesh = _soup_of_triangles(1000)
    t = time.perf_counter()
    s0, s1 = jghks.spectra01(mesh, 5, 5, hodge0="mixed")
    assert time.perf_counter() - t < 60  # minutes in 0.1; ~2 s here
    assert s0.info.components["drivers"] == {"dense": 1000}
    assert 0 < s1.info.components["largest residual"] < 1e-8  # every block certified
    np.testing.assert_array_equal(s0.evals, 0.0)  # one zero mode per component
    small = _soup_of_triangles(150, seed=1)
    for spec, (K, M), keep in (
            (jghks.spectrum0(small, 40, hodge0="mixed"), jghks.laplacian0(small, hodge0="mixed"),
             jghks.free_dofs(small, 0, "neumann")),
            (jghks.spectrum1(small, 40, hodge0="mixed"), jghks.laplacian1(small, hodge0="mixed"),
             jghks.free_dofs(small, 1, "absolute"))):
        _check_against_whole(small, spec, K, M, keep, 40)


def test_components_of_different_sizes_merge_into_the_whole_spectrum():
    """A large sphere (iterative solver), a small torus and triangles (dense blocks), every
    boundary condition: the merged pairs are the whole pencil's."""
    parts = [shapes.icosphere(3), shapes.torus(10, 6), _soup_of_triangles(5, seed=2)]
    verts, faces, offset = [], [], 0
    for i, p in enumerate(parts):
        verts.append(p.verts + [6.0 * i, 0, 0])
        faces.append(p.faces + offset)
        offset += p.n_verts
    mesh = jghks.Mesh.from_arrays(np.concatenate(verts), np.concatenate(faces), name="mixed")
    assert mesh.n_components == 7
    for bc in ("absolute", "relative"):
        bc0 = "neumann" if bc == "absolute" else "dirichlet"
        s0, s1 = jghks.spectra01(mesh, 30, 30, bc=bc, hodge0="mixed")
        _check_against_whole(mesh, s0, *jghks.laplacian0(mesh, bc=bc0, hodge0="mixed"),
                             jghks.free_dofs(mesh, 0, bc0), 30)
        _check_against_whole(mesh, s1, *jghks.laplacian1(mesh, bc=bc, hodge0="mixed"),
                             jghks.free_dofs(mesh, 1, bc), 30)
        if bc == "absolute":
            assert s1.n_zero() == mesh.betti1 == 2  # the torus's harmonic forms
            assert s0.info.components["drivers"] == {"lanczos": 1, "dense": 6}
            assert s1.info.components["drivers"] == {"exact-sequence": 1, "dense": 6}


# ---------------------------------------------------------------------- certified output
def _certified(spec, k):
    res = spec.info.residuals
    assert len(res) == k and max(res) == spec.info.residual_max < 1e-8
    return spec


def test_every_path_records_the_residual_of_every_pair():
    mesh = shapes.square(30, jitter=0.2, seed=8)
    _certified(jghks.spectrum0(mesh, 25, hodge0="mixed"), 25)
    _certified(jghks.spectrum0(shapes.square(9), 12, hodge0="mixed"), 12)  # dense path
    _certified(jghks.spectrum1(mesh, 25, hodge0="mixed", method="exact-sequence"), 25)
    _certified(jghks.spectrum1(mesh, 25, hodge0="mixed", method="direct"), 25)
    s0, s1 = jghks.spectra01(mesh, 20, 30, hodge0="mixed")
    _certified(s0, 20), _certified(s1, 30)
    two = identical_copies(2)
    spec = jghks.spectrum1(two, 10)
    assert spec.info.components["largest residual"] < 1e-8


def test_a_wrong_result_is_refused_by_its_residual(monkeypatch):
    """The second line of defence behind the hint check: with the check switched off, the
    other pose's Delta0 spectrum gives pairs whose residuals refuse them (0.1 returned them,
    residual 0.998, 'checks passed')."""
    from jghks.spectra import delta1

    a = shapes.square(30, jitter=0.1, seed=1)
    b = shapes.square(30, jitter=0.1, seed=2)
    hint_b = jghks.spectrum0(b, 60, hodge0="mixed")
    hint_b.info.mesh_sha256 = a.sha256  # a forged fingerprint
    with pytest.raises(jghks.SolverError, match="relative residual"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_b, method="exact-sequence")
    monkeypatch.setattr(delta1, "check_hint", lambda *args: None)
    with pytest.raises(jghks.SolverError, match="relative residual"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_b, method="exact-sequence")


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_scale_does_not_change_the_certificate(scale):
    mesh = shapes.square(30, jitter=0.2, seed=8)
    big = jghks.Mesh.from_arrays(mesh.verts * scale, mesh.faces)
    for f in (lambda m: jghks.spectrum0(m, 20, hodge0="mixed"),
              lambda m: jghks.spectrum1(m, 20, hodge0="mixed", method="exact-sequence")):
        ref, scaled = f(mesh), _certified(f(big), 20)
        np.testing.assert_allclose(scaled.evals * scale**2, ref.evals, rtol=1e-8,
                                   atol=1e-10 * ref.evals.max())


def test_slivers_and_k_near_the_number_of_unknowns():
    """Needle triangles (aspect ratio 1e-3) and k = n - 2 on the production solver: certified
    pairs or one clear error, never a wrong spectrum."""
    n = 31
    x = np.linspace(0, 1, n)
    verts = np.concatenate([np.stack([x, np.zeros(n), np.zeros(n)], 1),
                            np.stack([x, np.full(n, 1e-3), np.zeros(n)], 1)])
    faces = [[i, i + 1, n + i + 1] for i in range(n - 1)] + [[i, n + i + 1, n + i]
                                                              for i in range(n - 1)]
    strip = jghks.Mesh.from_arrays(verts, np.array(faces), name="sliver strip")
    K, M = jghks.laplacian0(strip, hodge0="mixed")
    dense = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    for k in (10, strip.n_verts - 30, strip.n_verts - 2):
        info = jghks.SolveRecord()
        try:
            ev, _ = jghks.eigenpairs(K, M, k, solver=jghks.ShiftInvert(), info=info)
        except (jghks.SolverError, ValueError) as exc:
            assert "\n" not in str(exc) and ("k + margin" in str(exc) or "cluster" in str(exc))
            continue
        np.testing.assert_allclose(ev, dense[:k], rtol=1e-8, atol=1e-8 * dense[k - 1])
        assert info.residual_max < 1e-8
    s1 = _certified(jghks.spectrum1(strip, 20, hodge0="mixed", method="exact-sequence"), 20)
    K1, M1 = jghks.laplacian1(strip, hodge0="mixed")
    d1 = scipy.linalg.eigh(K1.toarray(), M1.toarray(), eigvals_only=True)[:20]
    np.testing.assert_allclose(s1.evals, d1, rtol=1e-8, atol=1e-8 * d1[-1])


@functools.lru_cache(maxsize=1)
def _sphere4():
    mesh = shapes.icosphere(4)
    K, M = jghks.laplacian0(mesh)
    return K, M, scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)


@pytest.mark.parametrize("k", [143, 144, 145, 224, 225, 226, 288, 289, 290])
def test_sphere_clusters_at_large_l_boundaries(k):
    """The same at l = 12, 15 and 17 (k up to 290) on a finer sphere."""
    K, M, dense = _sphere4()
    info = jghks.SolveRecord()
    ev, X = jghks.eigenpairs(K, M, k, solver=jghks.ShiftInvert(), info=info)
    np.testing.assert_allclose(ev, dense[:k], rtol=1e-9, atol=1e-10)
    assert info.residual_max < 1e-8


# ---------------------------------------------------------------------- solver objects
def test_solver_objects_validate_once_and_mean_the_same_on_every_path():
    """0.1 had four string modes (solver, driver, method, factorization) plus module globals
    that tests monkeypatched; the solvers are now small frozen objects passed as solver=."""
    for bad in (lambda: jghks.Lanczos(block=0), lambda: jghks.Lanczos(tol=-1.0),
                lambda: jghks.Lanczos(ncv_factor=0.5), lambda: jghks.Arpack(maxiter=0),
                lambda: jghks.ShiftInvert(factorization="umfpack"),
                lambda: jghks.ShiftInvert(iteration="lanczos"), lambda: jghks.Auto(dense_max=0)):
        with pytest.raises(ValueError):
            bad()
    a, b = jghks.ShiftInvert(jghks.Lanczos(tol=1e-10)), jghks.ShiftInvert(jghks.Lanczos(tol=1e-9))
    assert a != b and hash(jghks.ShiftInvert()) == hash(jghks.ShiftInvert())  # frozen, hashable
    with pytest.raises(dataclasses_frozen_error()):
        jghks.Lanczos().tol = 1.0
    mesh = shapes.square(30, jitter=0.2, seed=8)
    K, M = jghks.laplacian0(mesh)
    with pytest.raises(TypeError, match="inside the solver object"):
        jghks.eigenpairs(K, M, 10, solver=jghks.ShiftInvert(), driver="arpack")
    # 0.1's strings are refused on every path (removed in 0.3), naming the object to use
    for name, obj in (("auto", "Auto"), ("shift-invert", "ShiftInvert"), ("dense", "Dense"),
                      ("scipy", "PlainEigsh")):
        for call in (lambda name=name: jghks.eigenpairs(K, M, 10, solver=name),
                     lambda name=name: jghks.spectrum0(mesh, 10, solver=name),
                     lambda name=name: jghks.spectrum1(mesh, 10, solver=name),
                     lambda name=name: jghks.spectra01(mesh, 10, 10, solver=name)):
            with pytest.raises(TypeError,
                               match=rf"use solver=jghks\.{obj}\(\).*removed in 0\.3"):
                call()
    info_a, info_b, info_c = jghks.SolveRecord(), jghks.SolveRecord(), jghks.SolveRecord()
    ev_a, _ = jghks.eigenpairs(K, M, 30, solver=jghks.ShiftInvert(jghks.Arpack()), info=info_a)
    # the same object inside Auto (the path of 0.1's "auto" string with the ARPACK driver)
    ev_b, _ = jghks.eigenpairs(K, M, 30, info=info_b,
                               solver=jghks.Auto(dense_max=10, sparse=jghks.ShiftInvert(
                                   jghks.Arpack())))
    ev_c, _ = jghks.eigenpairs(K, M, 30, solver=jghks.ShiftInvert(jghks.Lanczos(block=4)),
                               info=info_c)
    assert info_a.driver == info_b.driver == "arpack" and info_c.driver == "lanczos"
    np.testing.assert_allclose(ev_a, ev_b, rtol=1e-12)
    np.testing.assert_allclose(ev_c, ev_a, rtol=1e-10, atol=1e-12)
    info = jghks.SolveRecord()
    jghks.eigenpairs(K, M, 10, solver=jghks.Auto(dense_max=10), info=info)
    assert info.solver == "shift-invert"
    jghks.eigenpairs(K, M, 10, solver=jghks.Auto(dense_max=10**4), info=info)
    assert info.solver == "dense"
    # Delta1: the exact sequence takes the same objects, the direct path too
    ref = jghks.spectrum1(mesh, 20)
    for solver in (jghks.ShiftInvert(jghks.Lanczos(block=4)), jghks.ShiftInvert(jghks.Arpack()),
                   jghks.Dense(), jghks.Auto(dense_max=10**5)):
        spec = jghks.spectrum1(mesh, 20, solver=solver)
        np.testing.assert_allclose(spec.evals, ref.evals, rtol=1e-9, atol=1e-10)
    assert jghks.spectrum1(mesh, 20, solver=jghks.Dense()).info.method == "direct"
    with pytest.raises(ValueError, match="runs shift-invert"):
        jghks.spectrum1(mesh, 20, solver=jghks.Dense(), method="exact-sequence")


def dataclasses_frozen_error():
    import dataclasses

    return dataclasses.FrozenInstanceError


def test_one_typed_solve_record_on_every_path():
    """0.2 built the record as dicts in several places; now every path fills one SolveRecord:
    typed fields for what every path shares, a mapping for reading, JSON via to_dict."""
    import json

    sq, two = shapes.square(16, jitter=0.1), shapes.square(5)  # 705 edges: the sparse path
    two = jghks.Mesh.from_arrays(np.concatenate([two.verts, two.verts + [3.0, 0, 0]]),
                                 np.concatenate([two.faces, two.faces + two.n_verts]))
    K, M = jghks.laplacian0(sq)
    records = {
        "spectrum0": jghks.spectrum0(sq, 8).info,
        "spectrum1": jghks.spectrum1(sq, 8).info,
        "spectra01": jghks.spectra01(sq, 8, 8)[1].info,
        "components": jghks.spectrum1(two, 6).info,
        "dense": jghks.spectrum0(sq, 8, solver=jghks.Dense()).info,
    }
    info = jghks.SolveRecord()
    jghks.eigenpairs(K, M, 6, info=info)  # a caller's own record receives the entries
    assert info.residual_max < 1e-8
    with pytest.raises(TypeError, match="SolveRecord"):  # a dict is refused, not half-filled
        jghks.eigenpairs(K, M, 6, info={})
    for path, rec in records.items():
        assert isinstance(rec, jghks.SolveRecord), path
        assert rec.operator in ("Delta0", "Delta1") and rec.bc and rec.hodge0 == "mixed", path
        assert isinstance(rec.residual_max, float) and rec.residual_max < 1e-8, path
        assert rec.retries is None or rec.retries >= 1
        with pytest.raises(AttributeError):  # attribute-only, with slots: no silent new entry
            rec.no_such_entry = 0
        assert json.loads(json.dumps(rec.to_dict()))["operator"] == rec.operator
    assert records["spectrum1"].method == "exact-sequence" and records["dense"].solver == "dense"
    assert records["components"].components["n"] == 2  # path details: typed entries too
    rec = jghks.SolveRecord(driver="lanczos")
    rec.driver, rec.split = "arpack", {"tau": 1.0}
    assert rec.driver == "arpack" and rec.split == {"tau": 1.0}
    assert rec.to_dict() == {"driver": "arpack", "split": {"tau": 1.0}}
    assert rec.copy().to_dict() == rec.to_dict() and rec.copy() is not rec
    with pytest.raises(TypeError):  # not a mapping any more
        rec["driver"]  # noqa: B018


MEMORY = """
import sys, numpy as np, jghks
from jghks.api import resources

def rss():  # resident now and its high-water mark (bytes), of this process's own memory:
    # VmHWM, not ru_maxrss, which Linux carries over from the forking parent (pytest, GBs)
    with open("/proc/self/status") as fh:
        kb = {line.split(":")[0]: int(line.split()[1]) for line in fh
              if line.startswith(("VmRSS", "VmHWM"))}
    return kb["VmRSS"] * 1024, kb["VmHWM"] * 1024

n = 1000
tri = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.8, 0]])
m = jghks.Mesh.from_arrays(np.concatenate([tri + [3.0 * i, 0, 0] for i in range(n)]),
                           np.arange(3 * n).reshape(n, 3))
now0, peak0 = rss()
jghks.compute_signatures(m, k=5, ts=np.geomspace(0.01, 1, 10))
now1, peak1 = rss()
print(now1 - now0, peak1 - now0, resources.estimate_bytes(m.n_verts, m.n_edges, m.n_faces, 5, 10))
"""


def test_the_memory_estimate_covers_what_a_fresh_process_allocates():
    """Item 9: 1000 disjoint triangles, k = 5: 0.2 estimated 0.02 GiB against a 0.79 GB peak
    (and took 14 minutes). Now the components are solved apart and the estimate counts the
    JAX runtime too: what a fresh process holds after the call, and its peak above what it
    held before, stay below the estimate (which stays a small number)."""
    import subprocess
    import sys

    if not Path("/proc/self/status").exists():
        pytest.skip("needs /proc (Linux)")
    out = subprocess.run([sys.executable, "-c", MEMORY], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    held, peak, estimate = map(float, out.stdout.split())
    assert 0 < held <= estimate and peak <= estimate < 2**30, (held, peak, estimate)
