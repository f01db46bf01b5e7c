"""Descriptors, weighted distances, the optimistix weight fit and the matching metrics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import x64

import jghks
import jghks.bridge.descriptors  # noqa: F401  (used by name)
from jghks import matching as M
from jghks.kernels import descriptors as desc, signatures as sig
from jghks.mesh import shapes
from jghks.geodesics import HeatGeodesics
from jghks.cli.commands import packaged_mesh

# float64 references: every test here runs JAX in float64 (tests/conftest.py); the float32
# path is checked against them in test_conformance_signatures (tests/api/test_signature_accuracy.py)
# and tests/kernels/test_padding.py
pytestmark = pytest.mark.usefixtures("float64")


def synthetic(seed=0, N=3000, m=16, sig_=(0.5, 1.0, 2.0), tau=3.0):
    """Anchors and candidates where the model is exactly right: the true candidate is the anchor
    plus N(0, sigma_c^2) noise, negatives the anchor plus N(0, tau^2): the Bayes logits are
    -sum_c (1/(2 sigma_c^2) - 1/(2 tau^2)) (x_c - y_c)^2, so those are the weights to recover."""
    rng = np.random.default_rng(seed)
    s = np.asarray(sig_)
    X = rng.normal(0, 1, (N, len(s)))
    C = np.concatenate([X[:, None] + s * rng.normal(size=(N, 1, len(s))),
                        X[:, None] + tau * rng.normal(size=(N, m - 1, len(s)))], axis=1)
    return as_training_set(X, C), 1 / (2 * s**2) - 1 / (2 * tau**2)


def as_training_set(X, C):
    """Anchors (N, c) and dense candidates (N, m, c) as a TrainingSet: each candidate its own
    target row, ids arange(N * m)."""
    N, m, c = C.shape
    return M.TrainingSet(jnp.asarray(X), jnp.arange(N * m, dtype=jnp.int32).reshape(N, m),
                         jnp.asarray(C).reshape(N * m, c))


def direct_loss(theta, data, reg=1e-3):
    """The pre-gather formula: the (N, m, c) candidate block and its differences, written out."""
    w = M.weights_from_params(theta)
    diff = data.anchors[:, None, :] - data.targets[data.candidates]  # (N, m, c)
    logits = -jnp.einsum("nmc,c->nm", diff * diff, w)
    ce = jax.nn.logsumexp(logits, axis=1) - logits[:, 0]
    return jnp.mean(ce) + reg * jnp.sum(w * w)


def test_fit_recovers_known_weights():
    data, w_true = synthetic()
    sol = M.fit_time_weights(data, reg=0.0)
    assert M.converged(sol)
    w = np.asarray(M.fitted_weights(sol))
    print("fitted", w, "true", w_true)
    np.testing.assert_allclose(w, w_true, rtol=0.15)


def test_loss_decreases_and_jit_equals_eager():
    data, _ = synthetic(N=500)
    theta0 = M.params_from_weights(M.uniform_weights(3, data.anchors.dtype))
    sol = M.fit_time_weights(data)
    assert M.matching_loss(sol.value, data) < M.matching_loss(theta0, data)
    eager = M.minimise_time_weights.__wrapped__(data)  # the same fit without the outer jit
    np.testing.assert_allclose(np.asarray(eager.value), np.asarray(sol.value), rtol=1e-6)
    chunked = M.fit_time_weights(data, chunk=64)  # 8 blocks, the last one padded
    np.testing.assert_allclose(np.asarray(chunked.value), np.asarray(sol.value), rtol=1e-6)


def test_the_0_2_call_with_a_candidate_tensor_is_refused():
    data, _ = synthetic(N=20)
    dense = data.targets[data.candidates]  # 0.2's (N, m, c) argument, removed in 0.3
    with pytest.raises(TypeError, match=r"TrainingSet.*removed in 0\.3"):
        M.fit_time_weights(data.anchors, dense)


def test_gradient_matches_finite_differences():
    data, _ = synthetic(N=200, m=8)
    theta = jnp.array([0.3, -0.2, 1.1])
    g = jax.grad(M.matching_loss)(theta, data, 1e-2)
    h = 1e-6
    for i in range(3):
        e = jnp.zeros(3).at[i].set(h)
        fd = (M.matching_loss(theta + e, data, 1e-2) - M.matching_loss(theta - e, data, 1e-2)) / (2 * h)
        assert abs(float(g[i]) - float(fd)) < 1e-6 * max(1.0, abs(float(fd)))


def test_gathered_loss_equals_the_direct_formula():
    """The expansion |a|^2 + |y|^2 - 2 a.y with gathered rows, whole or in padded blocks, gives
    the direct (a - y)^2 loss and gradient, on shared target rows with exact true matches."""
    with x64():
        rng = np.random.default_rng(5)
        DX, DY = rng.normal(2.0, 1.5, size=(90, 12)), rng.normal(2.0, 1.5, size=(70, 12))
        DY[:60] = DX[:60]  # exact true matches: d_w = 0, where the expansion cancels
        pairs = [(DX, DY, np.arange(60), np.arange(60)), (DY, DX, np.arange(50), np.arange(50))]
        data = M.training_set(pairs, n_anchors=40, n_negatives=15, n_hard=5, seed=1)
        assert data.targets.dtype == jnp.float64
        theta = jnp.asarray(rng.normal(size=12))
        ref, gref = direct_loss(theta, data, 1e-2), jax.grad(direct_loss)(theta, data, 1e-2)
        for chunk in (None, 7, 80):
            val, g = jax.value_and_grad(M.matching_loss)(theta, data, 1e-2, chunk)
            assert abs(float(val - ref)) < 1e-12 * abs(float(ref)), chunk
            np.testing.assert_allclose(g, gref, rtol=1e-10, atol=1e-12)


def test_loss_gradient_never_holds_the_candidate_block():
    """Regression: the loss used to take (N, m, c) candidate descriptors and form their
    differences; now its compiled gradient needs well under a quarter of that block."""
    with x64():
        N, m, c, R = 2048, 64, 256, 20000
        f64 = jnp.float64
        data = M.TrainingSet(jax.ShapeDtypeStruct((N, c), f64),
                             jax.ShapeDtypeStruct((N, m), jnp.int32),
                             jax.ShapeDtypeStruct((R, c), f64))
        theta = jax.ShapeDtypeStruct((c,), f64)
        block = N * m * c * 8
        for f in (M.matching_loss, jax.grad(M.matching_loss)):
            mem = jax.jit(f).lower(theta, data).compile().memory_analysis()
            print(f, mem.temp_size_in_bytes / 1e6, "MB; block", block / 1e6, "MB")
            assert mem.temp_size_in_bytes < block / 4
            assert mem.argument_size_in_bytes < block / 4


def test_params_and_weights_invert():
    w = jnp.array([1e-3, 0.1, 1.0, 30.0])
    np.testing.assert_allclose(M.weights_from_params(M.params_from_weights(w)), w, rtol=1e-10)


def test_training_set_deterministic_and_never_picks_true_as_negative():
    rng = np.random.default_rng(0)
    DX, DY = rng.normal(size=(50, 4)), rng.normal(size=(60, 4))
    ix, iy = np.arange(40), rng.permutation(60)[:40]
    A1, C1, T1 = M.training_set([(DX, DY, ix, iy)], n_anchors=30, n_negatives=20, seed=3)
    A2, C2, T2 = M.training_set([(DX, DY, ix, iy)], n_anchors=30, n_negatives=20, seed=3)
    A3, _, _ = M.training_set([(DX, DY, ix, iy)], n_anchors=30, n_negatives=20, seed=4)
    np.testing.assert_array_equal(A1, A2)
    np.testing.assert_array_equal(C1, C2)
    np.testing.assert_array_equal(T1, DY)
    assert not np.array_equal(np.asarray(A1), np.asarray(A3))
    assert A1.shape == (30, 4) and C1.shape == (30, 21) and T1.shape == (60, 4)
    # every anchor's first candidate is its true match, no negative is
    src = {tuple(DX[i]): j for i, j in zip(ix, iy)}
    true = np.array([src[tuple(a)] for a in np.asarray(A1)])
    np.testing.assert_array_equal(C1[:, 0], true)
    assert not np.any(np.asarray(C1[:, 1:]) == true[:, None])
    # two pairs: one stacked table, each target's rows once, the second pair's ids offset
    DZ = rng.normal(size=(25, 4))
    two = M.training_set([(DX, DY, ix, iy), (DY, DZ, np.arange(20), np.arange(20))],
                         n_anchors=30, n_negatives=20, seed=3)
    np.testing.assert_array_equal(two.targets, np.concatenate([DY, DZ]))
    assert two.candidates.shape == (50, 21) and two.candidates.dtype == jnp.int32
    np.testing.assert_array_equal(two.candidates[:30], C1)  # the same draws for the first pair
    j = np.array([int(np.flatnonzero((DY[:20] == x).all(1))[0]) for x in np.asarray(two.anchors[30:])])
    C2 = np.asarray(two.candidates[30:])
    np.testing.assert_array_equal(C2[:, 0], 60 + j)  # DZ's rows follow DY's 60
    assert np.all((C2 >= 60) & (C2 < 85)) and not np.any(C2[:, 1:] == C2[:, :1])
    cand = M.sample_candidates(jax.random.PRNGKey(0), 60, jnp.asarray(iy), 50)
    assert np.all(np.asarray(cand[:, 0]) == iy)
    assert not np.any(np.asarray(cand[:, 1:]) == iy[:, None])


def test_weighted_distance_is_brute_force():
    rng = np.random.default_rng(1)
    A, B, w = rng.normal(size=(7, 5)), rng.normal(size=(9, 5)), rng.uniform(0.1, 2, 5)
    brute = ((A[:, None] - B[None]) ** 2 * w).sum(-1)
    np.testing.assert_allclose(M.weighted_sq_distance(A, B, w), brute, atol=1e-12)


def test_metrics_on_a_hand_made_case():
    np.testing.assert_allclose(M.cmc([0, 1, 5], 6), [1 / 3, 2 / 3, 2 / 3, 2 / 3, 2 / 3, 1.0])
    np.testing.assert_allclose(M.error_curve([0.0, 0.1, 0.3], [0.0, 0.1, 0.25]),
                               [1 / 3, 2 / 3, 2 / 3])
    assert M.curve_area(np.ones(51)) == pytest.approx(1.0)
    assert M.curve_area(np.linspace(0, 1, 51)) == pytest.approx(0.5)
    D = np.array([[0.0, 0], [1, 0], [0, 1]])
    Q = np.array([[0.9, 0.1], [0.1, 0.0]])
    np.testing.assert_array_equal(M.nearest_neighbours(Q, D, np.ones(2)), [1, 0])
    np.testing.assert_array_equal(M.true_match_ranks(Q, D, np.ones(2), [1, 2]), [0, 2])


def test_descriptors_agree_with_the_signature_kernels():
    mesh = shapes.torus(16, 8)
    s0, s1 = jghks.spectrum0(mesh, 20), jghks.spectrum1(mesh, 20)
    ts = sig.time_scales(jnp.asarray(s1.evals), 6)
    d = jghks.bridge.descriptors.mesh_descriptors(mesh, s0, s1, ts, log=False)
    np.testing.assert_allclose(d["hks"], np.asarray(sig.hks(s0.evals, s0.evecs, ts)).T)
    assert d["ghks"].shape == (mesh.n_verts, 4 * 6)
    tr = np.asarray(d["ghks"])[:, 12:18]  # invariant-major: smaller, larger, trace, det
    res = jghks.compute_signatures(mesh, k=20, ts=np.asarray(ts))
    ref = sig.face_to_vertex(res["ghks_trace"], mesh.faces, mesh.areas, mesh.n_verts).T
    np.testing.assert_allclose(tr, ref, rtol=1e-8)
    assert desc.channel_labels("ghks", 6)[12] == ("ghks_trace", 0)
    logd = desc.log_transform(d["ghks"])
    assert np.all(np.isfinite(np.asarray(logd)))
    st = desc.channel_stats([logd[:100], logd[100:]])
    z = np.asarray(desc.standardize(logd, st))
    np.testing.assert_allclose(z.mean(0), 0, atol=1e-9)
    np.testing.assert_allclose(z.std(0), 1, rtol=1e-9)


def test_permuted_copy_matches_perfectly():
    """A relabelled copy has the same descriptors at corresponding vertices: nearest-neighbour
    matching must recover the permutation (100% top-1), for HKS and GHKS alike."""
    mesh = packaged_mesh("spot_low_resolution.obj")
    perm = np.random.default_rng(0).permutation(mesh.n_verts)
    inv = np.argsort(perm)
    copy = jghks.Mesh.from_arrays(mesh.verts[perm], inv[mesh.faces])  # copy vertex i = mesh perm[i]
    ts = None
    out = []
    for m in (mesh, copy):
        s0, s1 = jghks.spectrum0(m, 40), jghks.spectrum1(m, 40)
        ts = sig.time_scales(jnp.asarray(s1.evals), 8) if ts is None else ts
        out.append(jghks.bridge.descriptors.mesh_descriptors(m, s0, s1, ts))
    for kind in ("hks", "ghks"):
        st = desc.channel_stats(out[0][kind])
        A, B = (desc.standardize(o[kind], st) for o in out)
        w = M.uniform_weights(A.shape[1])
        nn = M.nearest_neighbours(A, B, w)
        assert np.mean(nn == inv) == 1.0, kind  # mesh vertex j sits at copy index inv[j]
        assert np.all(M.true_match_ranks(A, B, w, inv) == 0)


def test_geodesic_between_pairs():
    m = shapes.icosphere(2)
    hg = HeatGeodesics(m)
    a, b = np.array([0, 5, 9]), np.array([3, 5, 100])
    d = hg.between(a, b, chunk=2)
    for i in range(3):
        assert d[i] == pytest.approx(hg.distance([a[i]])[b[i]])
    assert d[1] == 0


def test_hard_negatives_are_the_nearest_wrong_vertices():
    rng = np.random.default_rng(2)
    DX, DY = rng.normal(size=(30, 3)), rng.normal(size=(40, 3))
    ix, iy = np.arange(30), np.arange(30)
    A, C, _ = M.training_set([(DX, DY, ix, iy)], n_anchors=30, n_negatives=10, n_hard=4, seed=0)
    A, C = np.asarray(A), np.asarray(C)
    d = ((A[:, None] - DY[None]) ** 2).sum(-1)
    for a in range(30):
        assert (DX[C[a, 0]] == A[a]).all()  # ix == iy == arange: the true match has the anchor's id
        d[a, C[a, 0]] = np.inf
        assert set(C[a, -4:].tolist()) == set(np.argsort(d[a])[:4].tolist())
    with pytest.raises(ValueError, match="n_hard"):
        M.training_set([(DX, DY, ix, iy)], n_negatives=3, n_hard=4)
