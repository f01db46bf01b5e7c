"""The host (NumPy) stage of match_meshes: the nearest-neighbour search, the operators and the
functional map against their brute-force and JAX counterparts, and a match that compiles none
of the JAX programs it replaces."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jghks
from jghks.matching import fmaps

pytestmark = pytest.mark.usefixtures("float64")


def _brute(q, t):
    """The first nearest target row of each query, from the differences (no expansion)."""
    return np.argmin(((q[:, None, :] - t[None]) ** 2).sum(-1), axis=1)


@pytest.mark.parametrize("k", [3, 35, 110])
def test_nearest_rows_is_the_brute_force_argmin_including_ties(k):
    """Random rows with exact duplicate targets (the first one wins, as np.argmin) and targets
    closer together than float32 resolves (the float64 comparison decides), in every block
    size: the brute-force answer."""
    rng = np.random.default_rng(k)
    t = rng.normal(size=(400, k))
    t[200:260] = t[:60]  # exact duplicates: ties broken to the lower index
    # squared distances apart by about 1e-10 k: below float32's resolution, far above float64's
    t[300:340] = t[100:140] + 1e-5 * rng.normal(size=(40, k))
    q = np.concatenate([rng.normal(size=(300, k)), t[:60],
                        t[100:140] + 1e-6 * rng.normal(size=(40, k))])
    brute = _brute(q, t)
    for chunk in (1, 37, 5000, None):
        for workers in (1, 2, 3):
            np.testing.assert_array_equal(
                fmaps.nearest_rows(q, t, chunk=chunk, workers=workers), brute)


def test_nearest_rows_blocks_by_bytes(monkeypatch):
    """The default block holds at most NN_BLOCK_BYTES of float32 distances (5000 targets, 4 MiB:
    209 queries), at least one query; with blocks of 7 queries (a byte size made for it) and
    the default threads, the brute-force answer on random and tied rows."""
    assert fmaps.nn_chunk(5000) == 209 == (4 << 20) // (4 * 5000)
    assert fmaps.nn_chunk(5000) * 4 * 5000 <= fmaps.NN_BLOCK_BYTES
    assert fmaps.nn_chunk(10 ** 9) == 1
    monkeypatch.setattr(fmaps, "NN_BLOCK_BYTES", 7 * 4 * 300 + 3)
    assert fmaps.nn_chunk(300) == 7
    rng = np.random.default_rng(11)
    t = rng.normal(size=(300, 12))
    t[150:200] = t[:50]
    q = np.concatenate([rng.normal(size=(100, 12)), t[:50]])
    np.testing.assert_array_equal(fmaps.nearest_rows(q, t), _brute(q, t))


def test_nearest_rows_threads_follow_the_blas_limit():
    """As many search threads as BLAS may use: one inside a one-thread limit."""
    import threadpoolctl

    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        assert fmaps._blas_threads() == 1
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        assert fmaps._blas_threads() == 2
        with fmaps._one_blas_thread():  # the host stage's own limit, from its cached controller
            assert fmaps._blas_threads() == 1
            assert {i["num_threads"] for i in threadpoolctl.threadpool_info()
                    if i["user_api"] == "blas"} == {1}
        assert fmaps._blas_threads() == 2


def test_nearest_rows_with_a_large_common_offset():
    """Rows far from the origin (float32 loses most digits of |t|^2 - 2 q.t): the candidates
    widen and the float64 comparison still gives the brute-force answer."""
    rng = np.random.default_rng(7)
    t = 1e3 + rng.normal(size=(500, 20))
    q = 1e3 + rng.normal(size=(200, 20))
    np.testing.assert_array_equal(fmaps.nearest_rows(q, t), _brute(q, t))


def test_nearest_rows_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="same number of columns"):
        fmaps.nearest_rows(np.zeros((3, 4)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="no targets"):
        fmaps.nearest_rows(np.zeros((3, 4)), np.zeros((0, 4)))


@pytest.fixture(scope="module")
def inputs():
    """The shipped cow and a relabelled copy: bases (k = 20), WKS descriptors, coefficients."""
    from jghks.cli.commands import packaged_mesh
    from jghks.kernels import wave

    a = packaged_mesh("spot_low_resolution.obj")
    perm = np.random.default_rng(0).permutation(a.n_verts)
    b = jghks.Mesh.from_arrays(a.verts[perm] * 1.0, np.argsort(perm)[a.faces])
    k, out = 20, []
    for mesh in (a, b):
        s = jghks.spectrum0(mesh, 40, hodge0="barycentric")
        m = jnp.asarray(jghks.dual_areas(mesh, "barycentric"))
        e, sigma = wave.wks_energies(jnp.asarray(s.evals), 12)
        F = fmaps.normalize(wave.wks(jnp.asarray(s.evals), jnp.asarray(s.evecs), e, sigma).T, m)
        P = jnp.asarray(s.evecs[:, :k])
        g = jghks.face_geometry(mesh, jnp.float64)
        out.append((s, m, F, P, fmaps.coefficients(P, m, F), g))
    return out


def test_host_operators_are_the_jax_ones(inputs):
    """Multiplication and orientation operators in NumPy equal the JAX ones to round-off."""
    for s, m, F, P, _, g in inputs:
        X = np.asarray(fmaps.multiplication_operators(P, m, F))
        np.testing.assert_allclose(fmaps.multiplication_operators_host(P, m, F, block=100), X,
                                   rtol=0, atol=1e-12 * np.abs(X).max())
        O = np.asarray(fmaps.orientation_operators(P, F, g.grads, g.faces, g.areas))
        for block in ({}, {"block": 1}, {"block": 333}):
            Oh = fmaps.orientation_operators_host(P, F, g.grads, g.faces, g.areas, **block)
            np.testing.assert_allclose(Oh, O, rtol=0, atol=1e-12 * np.abs(O).max())


def test_host_functional_map_is_the_jax_one(inputs):
    """The closed form (descriptor and Laplacian terms) to round-off; with descriptor
    commutativity and orientation (conjugate gradients in JAX, one dense solve on the
    host) to the conjugate-gradient tolerance."""
    (s1, m1, F1, P1, A, g1), (s2, m2, F2, P2, B, g2) = inputs
    k = P1.shape[1]
    e1, e2 = jnp.asarray(s1.evals[:k]), jnp.asarray(s2.evals[:k])
    B = B + 0.05 * jnp.asarray(np.random.default_rng(1).normal(size=B.shape))  # not exact
    closed = fmaps.Energy(1.0, 0.1)
    C = np.asarray(fmaps.functional_map(A, B, e1, e2, closed))
    np.testing.assert_allclose(fmaps.functional_map_host(A, B, e1, e2, closed), C, rtol=0,
                               atol=1e-10 * np.abs(C).max())
    dcomm = (fmaps.multiplication_operators(P1, m1, F1), fmaps.multiplication_operators(P2, m2, F2))
    orient = (fmaps.orientation_operators(P1, F1, g1.grads, g1.faces, g1.areas),
              fmaps.orientation_operators(P2, F2, g2.grads, g2.faces, g2.areas))
    full = fmaps.Energy(1.0, 0.1, 0.1, 0.1)
    C = np.asarray(fmaps.functional_map(A, B, e1, e2, full, dcomm, orient))
    Ch = fmaps.functional_map_host(A, B, e1, e2, full, dcomm, orient)
    np.testing.assert_allclose(Ch, C, rtol=0, atol=1e-7 * np.abs(C).max())
    assert np.abs(Ch - np.asarray(fmaps.functional_map(A, B, e1, e2, closed))).max() > 1e-6, \
        "the commutativity terms changed nothing: the comparison would not test them"
    # a rectangular map (k2 != k1) as well
    C = np.asarray(fmaps.functional_map(A[:15], B, e1[:15], e2, full,
                                        (dcomm[0][:, :15, :15], dcomm[1]),
                                        (orient[0][:, :15, :15], orient[1])))
    Ch = fmaps.functional_map_host(A[:15], B, e1[:15], e2, full, (dcomm[0][:, :15, :15],
                                   dcomm[1]), (orient[0][:, :15, :15], orient[1]))
    assert Ch.shape == (k, 15)
    np.testing.assert_allclose(Ch, C, rtol=0, atol=1e-7 * np.abs(C).max())


def test_a_match_compiles_none_of_the_replaced_jax_programs(caplog):
    """match_meshes runs the grids, the descriptors, the operators, the functional map and
    ZoomOut on the host: their JAX programs gain no compiled entries, and JAX compiles
    nothing at all during a match, HKS or the default HKS + GHKS (the first call pays no
    compilation)."""
    import jax

    from jghks.cli.commands import packaged_mesh
    from jghks.kernels import descriptors as dsc
    from jghks.kernels import signatures as sig
    from jghks.kernels import wave
    from jghks.matching.match import DEFAULT_DESCRIPTORS

    a = packaged_mesh("spot_low_resolution.obj")
    perm = np.random.default_rng(4).permutation(a.n_verts)
    b = jghks.Mesh.from_arrays(a.verts[perm] * 1.0, np.argsort(perm)[a.faces])
    jitted = (fmaps.functional_map, fmaps.multiplication_operators,
              fmaps.orientation_operators, fmaps.resolvent_mask, fmaps.zoomout,
              fmaps.pointwise_map, fmaps.map_from_pointwise, fmaps.normalize,
              fmaps.coefficients, sig.time_scales_rule, wave.wks_energies, wave.wks,
              wave.wave_weights, sig.hks, sig.whitney_vectors, sig.whitney_by_face,
              sig.ghks_invariants, sig.spectral_invariants, sig._slot_average,
              sig._corner_average, dsc.ghks_descriptor, dsc.log_transform)
    before = [f._cache_size() for f in jitted]
    for descriptors in (("hks",), DEFAULT_DESCRIPTORS):
        caplog.clear()
        with caplog.at_level("WARNING", logger="jax"), jax.log_compiles(True):
            p2p = jghks.match_meshes(a, b, descriptors, k_eig=61)
        compiled = [r.getMessage() for r in caplog.records if "compil" in r.getMessage()]
        assert not compiled, compiled[:3]
        assert [f._cache_size() for f in jitted] == before
        assert np.mean(p2p == perm) > 0.99


def test_host_descriptors_are_the_jax_kernels():
    """Prepared's families (NumPy) and grids equal those of the JAX kernels to round-off: the
    WKS, log HKS, log GWKS and log GHKS invariants averaged to vertices, on the shipped cow."""
    from jghks.cli.commands import packaged_mesh
    from jghks.kernels import descriptors as dsc
    from jghks.kernels import signatures as sig
    from jghks.kernels import wave
    from jghks.matching.match import Prepared, shared_grids

    mesh = packaged_mesh("spot_low_resolution.obj")
    s0, s1 = jghks.spectrum0(mesh, 40), jghks.spectrum1(mesh, 40)
    grids = shared_grids(s0, s1)
    p = Prepared(mesh, s0, s1, grids)
    e0, v0 = jnp.asarray(s0.evals), jnp.asarray(s0.evecs)
    e1 = jnp.asarray(s1.evals)
    ts0 = sig.time_scales(e0, 16, scale=s0.info.scale)
    ts1 = sig.time_scales(e1, 16, scale=s1.info.scale)
    en0, sg0 = wave.wks_energies(e0, 100)
    en1, sg1 = wave.wks_energies(e1, 16)
    for host, ref in zip((grids[0], grids[1], grids[2][0], grids[3][0]), (ts0, ts1, en0, en1)):
        np.testing.assert_allclose(host, ref, rtol=1e-13)
    np.testing.assert_allclose([grids[2][1], grids[3][1]], [sg0, sg1], rtol=1e-13)
    g = p.geometry
    vec = sig.whitney_vectors(jnp.asarray(s1.evecs), g)
    want = {"wks": wave.wks(e0, v0, en0, sg0).T,
            "hks": dsc.log_transform(dsc.hks_descriptor(e0, v0, ts0)),
            "gwks": dsc.log_transform(sig.face_to_vertex(jnp.concatenate(list(
                wave.gwks_invariants(e1, vec, en1, sg1))), g).T),
            "ghks": dsc.log_transform(dsc.ghks_descriptor(e1, vec, g.faces,
                                                          jnp.asarray(mesh.areas), ts1,
                                                          n_verts=mesh.n_verts))}
    for name, ref in want.items():
        ref = np.asarray(ref)
        got = p.families[name]
        assert isinstance(got, np.ndarray) and got.shape == ref.shape, name
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max(),
                                   err_msg=name)


def test_time_scales_host_refuses_what_the_kernel_refuses():
    """No nonzero eigenvalue, or a NaN: the kernel's ValueError."""
    from jghks.matching.match import time_scales_host

    with pytest.raises(ValueError, match="zero modes"):
        time_scales_host(np.zeros(5), 4, scale=1.0)
    with pytest.raises(ValueError, match="NaN"):
        time_scales_host(np.array([0.0, 1.0, np.nan]), 4)
