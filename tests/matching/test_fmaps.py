"""Functional maps (jghks.matching.fmaps) and ZoomOut. (The wave kernel signatures:
tests/kernels/test_wave.py.)"""

from __future__ import annotations
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DATA
import jghks
from jghks.matching import fmaps
from jghks.kernels import wave


pytestmark = pytest.mark.usefixtures("float64")


K = 40


def _basis(mesh, k=K):
    s0 = jghks.spectrum0(mesh, k, hodge0="barycentric")
    return s0, np.asarray(jghks.dual_areas(mesh, "barycentric"))


def _wks(s0, n=40):
    e, sigma = wave.wks_energies(jnp.asarray(s0.evals), n)
    return np.asarray(wave.wks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), e, sigma)).T


@pytest.fixture(scope="module")
def pair():
    """The shipped cow (no symmetry) and a relabelled copy: vertex i of the copy is perm[i]."""
    from jghks.cli.commands import packaged_mesh

    a = packaged_mesh("spot_low_resolution.obj")
    perm = np.random.default_rng(0).permutation(a.n_verts)
    b = jghks.Mesh.from_arrays(a.verts[perm] * 1.0, np.argsort(perm)[a.faces])
    (s1, m1), (s2, m2) = _basis(a), _basis(b)
    return a, b, perm, s1, m1, s2, m2


def test_a_relabelled_copy_is_matched_exactly(pair):
    """Descriptors + Laplacian commutativity + descriptor commutativity on an exact isometry:
    every vertex maps to itself; the functional map is the map of the true correspondence."""
    a, b, perm, s1, m1, s2, m2 = pair
    F1, F2 = _wks(s1), _wks(s2)
    k = 20
    P1, P2 = jnp.asarray(s1.evecs[:, :k]), jnp.asarray(s2.evecs[:, :k])
    G1, G2 = fmaps.normalize(jnp.asarray(F1), m1), fmaps.normalize(jnp.asarray(F2), m2)
    A, B = fmaps.coefficients(P1, m1, G1), fmaps.coefficients(P2, m2, G2)
    X = (fmaps.multiplication_operators(P1, m1, G1), fmaps.multiplication_operators(P2, m2, G2))
    for energy, dcomm in ((fmaps.Energy(1.0, 1e-2), None), (fmaps.Energy(1.0, 1e-2, 1.0), X)):
        C = fmaps.functional_map(A, B, jnp.asarray(s1.evals[:k]), jnp.asarray(s2.evals[:k]),
                                 energy, dcomm=dcomm)
        truth = fmaps.map_from_pointwise(jnp.asarray(perm), P1, P2, m2)
        np.testing.assert_allclose(C, truth, atol=1e-6)
        np.testing.assert_array_equal(fmaps.pointwise_map(C, P1, P2), perm)


def test_pointwise_map_in_blocks_equals_one_block(pair):
    """Blocks of rows (the last one shifted to end at n2) give the one-block answer, for chunk
    sizes below, at and above n2 (padding the rows instead crashed XLA in jax 0.10.2)."""
    a, b, perm, s1, m1, s2, m2 = pair
    P1, P2 = jnp.asarray(s1.evecs[:, :15]), jnp.asarray(s2.evecs[:, :15])
    C = fmaps.map_from_pointwise(jnp.asarray(perm), P1, P2, m2)
    for chunk in (7, 100, a.n_verts, 4 * a.n_verts):
        np.testing.assert_array_equal(fmaps.pointwise_map(C, P1, P2, chunk=chunk), perm)


def test_zoomout_grows_a_small_true_map_to_the_full_basis(pair):
    """ZoomOut from the 6 x 6 block of the true map reaches the true 40 x 40 map."""
    a, b, perm, s1, m1, s2, m2 = pair
    E1, E2 = jnp.asarray(s1.evecs), jnp.asarray(s2.evecs)
    truth = fmaps.map_from_pointwise(jnp.asarray(perm), E1, E2, m2)
    C, p2p = fmaps.zoomout(truth[:6, :6], E1, E2, jnp.asarray(m2), K, step=4)
    assert C.shape == (K, K)
    np.testing.assert_array_equal(p2p, perm)
    np.testing.assert_allclose(C, truth, atol=1e-8)


def test_the_orientation_operator_changes_sign_under_a_mirror():
    """A mirror image (x -> -x, faces reversed so normals point out) is isometric with the same
    vertex order: the same eigenbasis and descriptors, and O2 = -O1, so the orientation term
    tells the map from its mirror."""
    a = jghks.load_mesh(DATA / "torus.obj")
    b = jghks.Mesh.from_arrays(a.verts * [-1.0, 1.0, 1.0], a.faces[:, ::-1])
    (s1, _), (s2, _) = _basis(a, 20), _basis(b, 20)
    np.testing.assert_allclose(s2.evals, s1.evals, rtol=1e-9, atol=1e-9)
    F = jnp.asarray(_wks(s1, 8))
    ops = []
    for mesh, s in ((a, s1), (b, s1)):  # one basis for both (equal up to sign anyway)
        g = jghks.face_geometry(mesh, jnp.float64)
        ops.append(fmaps.orientation_operators(jnp.asarray(s.evecs), F, g.grads, g.faces,
                                               g.areas))
    scale = float(jnp.abs(ops[0]).max())
    assert scale > 0
    np.testing.assert_allclose(ops[1], -ops[0], atol=1e-9 * scale)


def test_the_map_is_differentiable_in_the_descriptor_weights(pair):
    """d(loss)/d(weights) through the closed-form solve matches central differences."""
    a, b, perm, s1, m1, s2, m2 = pair
    k = 12
    P1, P2 = jnp.asarray(s1.evecs[:, :k]), jnp.asarray(s2.evecs[:, :k])
    G1 = fmaps.normalize(jnp.asarray(_wks(s1, 10)), m1)
    G2 = fmaps.normalize(jnp.asarray(_wks(s2, 10)), m2)
    A, B = fmaps.coefficients(P1, m1, G1), fmaps.coefficients(P2, m2, G2)
    truth = fmaps.map_from_pointwise(jnp.asarray(perm), P1, P2, m2)
    noise = jnp.asarray(np.random.default_rng(1).normal(size=B.shape)) * 0.05

    def loss(w):
        C = fmaps.functional_map(A * w, (B + noise) * w, jnp.asarray(s1.evals[:k]),
                                 jnp.asarray(s2.evals[:k]), fmaps.Energy(1.0, 1e-1))
        return jnp.sum((C - truth) ** 2)

    w = jnp.linspace(0.5, 1.5, A.shape[1])
    g = jax.grad(loss)(w)
    h = 1e-6
    for i in (0, 4, 9):
        e = jnp.zeros_like(w).at[i].set(h)
        np.testing.assert_allclose(g[i], (loss(w + e) - loss(w - e)) / (2 * h), rtol=1e-4,
                                   atol=1e-10)


def test_match_meshes_recovers_a_relabelled_and_moved_copy(pair):
    """The README's example: jghks.match_meshes(a, b) on the cow and a relabelled, rotated and
    shifted copy maps every vertex of the copy to its original."""
    a, b, perm, *_ = pair
    q, _ = np.linalg.qr(np.random.default_rng(2).normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))  # a rotation: a mirror would flip the orientation term
    moved = jghks.Mesh.from_arrays(b.verts @ q.T + 3.0, b.faces)
    p2p = jghks.match_meshes(a, moved, k_eig=60)
    assert np.mean(p2p == perm) > 0.99
    with pytest.raises(ValueError, match="descriptors must be among"):
        jghks.match_meshes(a, moved, descriptors=("sift",))


def test_host_nearest_rows_is_the_brute_force_argmin():
    """The blocked GEMM search on the host finds each query's nearest target row."""
    rng = np.random.default_rng(3)
    q, t = rng.normal(size=(300, 7)), rng.normal(size=(250, 7))
    brute = np.argmin(((q[:, None, :] - t[None]) ** 2).sum(-1), axis=1)
    for chunk in (1, 64, 1000):
        np.testing.assert_array_equal(fmaps.nearest_rows(q, t, chunk=chunk), brute)


def test_host_zoomout_is_the_jax_one_and_its_sampled_steps_reach_the_truth(pair):
    """zoomout_host on every vertex gives fmaps.zoomout's maps; from 300 farthest-point
    samples per shape (of 829) its intermediate steps still reach the true map almost
    everywhere."""
    from jghks.matching.match import farthest_points

    a, b, perm, s1, m1, s2, m2 = pair
    E1, E2 = jnp.asarray(s1.evecs), jnp.asarray(s2.evecs)
    truth = fmaps.map_from_pointwise(jnp.asarray(perm), E1, E2, m2)
    C, p2p = fmaps.zoomout(truth[:6, :6], E1, E2, jnp.asarray(m2), K, step=4)
    Ch, ph = fmaps.zoomout_host(truth[:6, :6], E1, E2, m2, K, step=4)
    np.testing.assert_array_equal(ph, p2p)
    np.testing.assert_allclose(Ch, C, atol=1e-10)
    Cs, ps = fmaps.zoomout_host(truth[:6, :6], E1, E2, m2, K, step=4,
                                rows=farthest_points(b.verts, 300),
                                targets=farthest_points(a.verts, 300))
    assert np.mean(ps == perm) > 0.95, np.mean(ps == perm)
