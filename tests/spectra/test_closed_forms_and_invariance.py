"""Spectra of Delta0 and Delta1: closed forms, convergence, zero modes, invariance, solver checks."""

import warnings

import numpy as np
import pytest
import scipy.linalg

import jghks
import jghks.mesh.shapes as shapes
from helpers import DATA, obtuse_triangle, rigid_motion, shared_dir


def sphere_eigenvalues(count, degree):
    vals = []
    for l in range(0 if degree == 0 else 1, 40):
        vals += [l * (l + 1)] * ((2 * l + 1) * (1 if degree == 0 else 2))
    return np.array(vals[:count], float)


def square_eigenvalues(count, kind):
    m = np.arange(30)
    P, Q = np.meshgrid(m, m)
    lam = np.pi**2 * (P**2 + Q**2)
    neumann = np.sort(lam.ravel())
    dirichlet = np.sort(lam[(P >= 1) & (Q >= 1)])
    table = {
        "neumann": neumann,
        "dirichlet": dirichlet,
        "one-forms": np.sort(np.concatenate([neumann[1:], dirichlet])),
    }
    return table[kind][:count]


def relative_error(got, ref):
    return np.abs(got - ref).max() / np.abs(ref).max()


# ---------------------------------------------------------------------- closed forms
def test_sphere_converges_at_second_order():
    # l <= 3 complete: 16 Delta0 and 30 Delta1 eigenvalues, multiplicities 2l+1 and 2(2l+1)
    errors = []
    for s in (1, 2, 3):
        m = shapes.icosphere(s)
        e0 = jghks.spectrum0(m, 16).evals
        e1 = jghks.spectrum1(m, 30).evals
        assert e1.min() > 1.0, "the sphere has no harmonic 1-forms"
        errors.append((relative_error(e0, sphere_eigenvalues(16, 0)),
                       relative_error(e1, sphere_eigenvalues(30, 1))))
    errors = np.array(errors)
    ratios = errors[:-1] / errors[1:]
    print("sphere relative errors", errors.tolist(), "ratios", ratios.tolist())
    assert errors[-1].max() < 0.02
    assert np.all(ratios[-1] > 3.5), ratios  # halving h divides the error by ~4


def test_sphere_multiplicities():
    m = shapes.icosphere(3)
    e1 = jghks.spectrum1(m, 30).evals
    # the clusters l = 1, 2, 3 hold 6, 10, 14 eigenvalues; gaps between clusters are large
    for start, size, l in ((0, 6, 1), (6, 10, 2), (16, 14, 3)):
        cluster = e1[start : start + size]
        np.testing.assert_allclose(cluster, l * (l + 1), rtol=0.03)


@pytest.mark.parametrize(
    "kind, compute",
    [
        ("neumann", lambda m, k: jghks.spectrum0(m, k)),
        ("dirichlet", lambda m, k: jghks.spectrum0(m, k, bc="dirichlet")),
        ("one-forms", lambda m, k: jghks.spectrum1(m, k)),
        ("one-forms", lambda m, k: jghks.spectrum1(m, k, bc="relative")),
        ("one-forms", lambda m, k: jghks.spectrum1(m, k, hodge1_stiffness="dec")),
    ],
    ids=["neumann", "dirichlet", "absolute", "relative", "absolute-dec"],
)
def test_unit_square_converges_at_second_order(kind, compute):
    k = 12
    errors = np.array([relative_error(compute(shapes.square(n), k).evals,
                                      square_eigenvalues(k, kind)) for n in (9, 17, 33)])
    ratios = errors[:-1] / errors[1:]
    print(kind, "errors", errors.tolist(), "ratios", ratios.tolist())
    assert errors[-1] < 0.012
    assert np.all(ratios > 3.6), ratios


# ---------------------------------------------------------------------- exact forms
@pytest.mark.parametrize(
    "mesh", [shapes.square(9, jitter=0.3), shapes.torus(16, 8), shapes.icosphere(2)],
    ids=lambda m: m.name,
)
def test_exact_forms_are_delta1_eigenvectors(mesh):
    spec0 = jghks.spectrum0(mesh, 20, hodge0="mixed")
    K1, M1 = jghks.laplacian1(mesh, hodge1_stiffness="whitney", hodge0="mixed")
    D = jghks.d0(mesh)
    spec1 = jghks.spectrum1(mesh, 40, hodge0="mixed")
    for lam, phi in zip(spec0.evals[1:], spec0.evecs[:, 1:].T):
        a = D @ phi
        residual = np.linalg.norm(K1 @ a - lam * (M1 @ a)) / np.linalg.norm(K1 @ a)
        assert residual < 1e-9
        # and lam is in the Delta1 spectrum (it is smaller than the 40th Delta1 eigenvalue)
        if lam < spec1.evals[-1]:
            assert np.min(np.abs(spec1.evals - lam)) < 1e-8 * lam


# ---------------------------------------------------------------------- zero modes
def test_zero_modes_of_a_torus_and_of_two_components():
    t = shapes.torus(20, 10)
    assert jghks.spectrum1(t, 6).n_zero() == t.betti1 == 2
    assert jghks.spectrum0(t, 4).n_zero() == 1
    two = shapes.icosphere(2)
    v = np.concatenate([two.verts, two.verts + [3.0, 0, 0]])
    f = np.concatenate([two.faces, two.faces + two.n_verts])
    both = jghks.Mesh.from_arrays(v, f)
    assert jghks.spectrum0(both, 6).n_zero() == 2
    assert jghks.spectrum1(both, 6).n_zero() == 0


@pytest.mark.parametrize(
    "rel",
    ["closed/torus.obj", "closed/bob_tri.obj", "closed/skull_low_resolution.obj",
     "closed/fertility.off", "boundary/plane_holes.obj"],
)
def test_harmonic_forms_count_beta1_on_real_meshes(rel):
    path = DATA / "torus.obj" if rel == "closed/torus.obj" else shared_dir() / "meshes" / rel
    mesh = jghks.load_mesh(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
        spec = jghks.spectrum1(mesh, mesh.betti1 + 4)
    evals = spec.evals
    b = mesh.betti1
    # zero modes within round-off, and a clear gap to the first nonzero eigenvalue
    assert np.all(evals[:b] < 1e-9 * evals[-1]), evals[: b + 1]
    assert evals[b] > 1e3 * max(evals[b - 1] if b else 0.0, 1e-300)
    assert spec.n_zero() == b


# ---------------------------------------------------------------------- conformance
CONFORMANCE = ["spot_low_resolution", "hand_lowres", "bob_tri", "square17_perturbed"]
CASES = {
    "evals0_neumann": lambda m, k: jghks.spectrum0(m, k, hodge0="dec"),
    "evals0_dirichlet": lambda m, k: jghks.spectrum0(m, k, bc="dirichlet", hodge0="dec"),
    "evals1_absolute_whitney": lambda m, k: jghks.spectrum1(m, k, hodge0="dec"),
    "evals1_absolute_dec": lambda m, k: jghks.spectrum1(m, k, hodge0="dec",
                                                        hodge1_stiffness="dec"),
    "evals1_relative_whitney": lambda m, k: jghks.spectrum1(m, k, bc="relative", hodge0="dec"),
}


@pytest.mark.parametrize("name", CONFORMANCE)
def test_conformance_eigenvalues(name):
    ref = np.load(shared_dir() / "conformance" / f"{name}.npz")
    mesh = jghks.Mesh.from_arrays(ref["verts"], ref["faces"], name=name)
    k = int(ref["k"])
    keys = [key for key in ref.files if key.startswith("evals")]
    assert keys
    for key in keys:
        got = CASES[key](mesh, k).evals
        want = ref[key]
        # 1e-6 relative; zero modes (round-off, ~1e-14) compared on the scale of the spectrum
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-10 * want.max(), err_msg=key)


# ---------------------------------------------------------------------- invariance
def _spectra(mesh, k=15):
    return (jghks.spectrum0(mesh, k).evals, jghks.spectrum1(mesh, k).evals,
            jghks.spectrum1(mesh, k, bc="relative").evals)


def test_invariance_under_motion_relabelling_and_orientation():
    base = shapes.square(9, jitter=0.25, seed=4)
    ref = _spectra(base)
    rng = np.random.default_rng(7)
    vperm = rng.permutation(base.n_verts)
    inv = np.argsort(vperm)
    fperm = rng.permutation(base.n_faces)
    variants = {
        "rigid": jghks.Mesh.from_arrays(rigid_motion(base.verts), base.faces),
        # relabelling vertices also flips the orientation of many edges (lower -> higher)
        "relabelled": jghks.Mesh.from_arrays(base.verts[vperm], inv[base.faces][fperm]),
        "corners rotated": jghks.Mesh.from_arrays(base.verts, np.roll(base.faces, 1, axis=1)),
        "all faces flipped": jghks.Mesh.from_arrays(base.verts, base.faces[:, ::-1]),
    }
    for name, mesh in variants.items():
        for a, b in zip(ref, _spectra(mesh)):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("s", [1e-3, 7.5, 1e3])
def test_scaling_divides_eigenvalues_by_s_squared(s):
    base = shapes.torus(14, 8)
    scaled = jghks.Mesh.from_arrays(base.verts * s, base.faces)
    for a, b in zip(_spectra(base, 10)[:2], _spectra(scaled, 10)[:2]):
        np.testing.assert_allclose(b * s**2, a, rtol=1e-9, atol=1e-12 * a.max())


def test_millimetres_and_kilometres():
    spot = jghks.load_mesh(DATA / "sphere.obj")
    mm = jghks.Mesh.from_arrays(spot.verts * 1e6, spot.faces)
    km = jghks.Mesh.from_arrays(spot.verts, spot.faces)
    a = jghks.spectrum1(mm, 20, solver=jghks.ShiftInvert()).evals
    b = jghks.spectrum1(km, 20, solver=jghks.ShiftInvert()).evals
    np.testing.assert_allclose(a * 1e12, b, rtol=1e-9)


# ---------------------------------------------------------------------- solver
def test_spectrum_is_mass_orthonormal_with_fixed_signs():
    m = shapes.torus(16, 8)
    for spec, (K, M) in (
        (jghks.spectrum0(m, 12, solver=jghks.ShiftInvert()), jghks.laplacian0(m)),
        (jghks.spectrum1(m, 12, solver=jghks.ShiftInvert()), jghks.laplacian1(m)),
    ):
        X = spec.evecs
        np.testing.assert_allclose(X.T @ (M @ X), np.eye(12), atol=1e-10)
        res = K @ X - (M @ X) * spec.evals
        assert np.abs(res).max() < 1e-8 * spec.evals.max()
        idx = np.argmax(np.abs(X), axis=0)
        assert np.all(X[idx, np.arange(12)] > 0)
        assert np.all(np.diff(spec.evals) >= 0)


def test_shift_invert_agrees_with_dense():
    m = shapes.square(13, jitter=0.3, seed=5)
    K, M = jghks.laplacian1(m, bc="relative")
    dense = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)[:25]
    info = jghks.SolveRecord()
    sparse, _ = jghks.eigenpairs(K, M, 25, solver=jghks.ShiftInvert(), info=info)
    np.testing.assert_allclose(sparse, dense, rtol=1e-9)
    assert info.count_check["inertia"] == info.count_check["expected"]


def test_count_below_matches_dense_eigenvalues():
    m = shapes.torus(12, 7)
    K, M = jghks.laplacian1(m)
    ev = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    # midpoints of gaps between distinct eigenvalues (the torus has many double ones)
    gaps = np.flatnonzero((np.diff(ev) > 1e-3 * ev[1:]) & (ev[1:] > 1e-8 * ev[-1]))
    assert len(gaps) > 20
    for i in gaps[[0, 5, 20]]:
        tau = 0.5 * (ev[i] + ev[i + 1])
        assert jghks.count_below(K, M, tau) == np.sum(ev < tau)


def test_boundary_condition_zeros_and_dirichlet_rows():
    m = shapes.square(9)
    s0 = jghks.spectrum0(m, 5, bc="dirichlet")
    assert np.all(s0.evecs[m.boundary_vertices] == 0)
    s1 = jghks.spectrum1(m, 5, bc="relative")
    assert np.all(s1.evecs[m.boundary_edges] == 0)
    assert s1.evecs.shape == (m.n_edges, 5) and s0.evecs.shape == (m.n_verts, 5)


def test_k_limits():
    m = shapes.square(4)  # 16 vertices
    assert jghks.spectrum0(m, 16).k == 16  # k = n: dense
    with pytest.raises(ValueError, match="k must be"):
        jghks.spectrum0(m, 17)
    with pytest.raises(ValueError, match="k must be"):
        jghks.spectrum0(m, 0)
    with pytest.raises(ValueError, match="shift-invert needs"):
        jghks.spectrum0(m, 10, solver=jghks.ShiftInvert())


def test_hodge0_fallback_is_never_silent_and_warns_once_per_mesh():
    m = obtuse_triangle()
    with pytest.warns(jghks.HodgeFallbackWarning, match="mixed"):
        spec = jghks.spectrum0(m, 3, hodge0="auto")
    assert spec.info.hodge0 == "mixed" and spec.info.hodge0_requested == "auto"
    assert spec.evals.min() >= 0
    with warnings.catch_warnings():  # 0.1 warned on every call (every pose of a data set)
        warnings.simplefilter("error")
        assert jghks.spectrum1(m, 2, hodge0="auto").info.hodge0 == "mixed"
    with pytest.warns(jghks.HodgeFallbackWarning):  # another mesh: its own warning
        jghks.spectrum0(obtuse_triangle(), 3, hodge0="auto")
    with pytest.raises(ValueError, match="hodge0='auto'"):
        jghks.spectrum0(m, 3, hodge0="dec")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert jghks.spectrum0(m, 3, hodge0="mixed").info.hodge0 == "mixed"


def test_paper_star_is_used_by_auto_when_it_is_positive_and_the_default_is_mixed():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert jghks.spectrum1(shapes.icosphere(1), 5, hodge0="auto").info.hodge0 == "dec"
        m = obtuse_triangle()
        spec = jghks.spectrum0(m, 3)  # the default: mixed, silently, on every mesh
        assert spec.info.hodge0 == spec.info.hodge0_requested == "mixed"
    # on non-obtuse triangles mixed is the paper's star exactly
    sphere = shapes.icosphere(2)
    if (sphere.cotangents > 0).all():
        np.testing.assert_array_equal(jghks.dual_areas(sphere, "mixed"),
                                      jghks.dual_areas(sphere, "dec"))


@pytest.mark.parametrize("rel", ["boundary/camelhead.off", "closed/fertility.off"])
def test_default_is_positive_semidefinite_where_the_paper_star_fails(rel):
    mesh = jghks.load_mesh(shared_dir() / "meshes" / rel)
    assert jghks.dual_areas(mesh, "dec").min() <= 0
    with pytest.warns(jghks.HodgeFallbackWarning):
        spec = jghks.spectrum1(mesh, 10, hodge0="auto")
    assert spec.info.hodge0 == "mixed"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        default = jghks.spectrum1(mesh, 10)
    np.testing.assert_allclose(default.evals, spec.evals, rtol=1e-10, atol=1e-12)
    assert spec.evals.min() >= 0 and spec.n_zero() == mesh.betti1
    with pytest.raises(ValueError, match="<= 0"):
        jghks.laplacian1(mesh, hodge0="dec")


def test_spectrum_is_a_pytree():
    import jax

    spec = jghks.spectrum0(shapes.icosphere(1), 4)
    leaves, treedef = jax.tree_util.tree_flatten(spec)
    assert len(leaves) == 2  # evals, evecs (mask None): arrays only, the record stays outside
    back = jax.tree_util.tree_unflatten(treedef, leaves)
    assert back.degree == 0 and back.info.to_dict() == {} and spec.info.residual_max < 1e-8
