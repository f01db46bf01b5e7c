"""JAX kernels on fixed spectra (tests/kernels/conftest.py): exact interpolation, jit/vmap/grad,
dtypes, chunking, the 2x2 invariants, the time-scale rule, face-to-vertex averages."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import jghks
import jghks.mesh.shapes as shapes


# float64 references: every test here runs JAX in float64 (tests/conftest.py); the float32
# path is checked against them in tests/api/test_signature_accuracy.py (conformance) and
# tests/kernels/test_padding.py
pytestmark = pytest.mark.usefixtures("float64")


def test_constant_one_form_interpolates_exactly():
    m = shapes.square(9, jitter=0.3, seed=2)
    c = np.array([0.7, -1.3, 0.0])
    a = (m.verts[m.edges[:, 1]] - m.verts[m.edges[:, 0]]) @ c  # a([p, q]) = <c, x_q - x_p>
    geom = jghks.face_geometry(m)
    v2 = jghks.whitney_vectors(jnp.asarray(a)[:, None], geom)
    v3 = jghks.to_ambient(v2, geom)
    np.testing.assert_allclose(np.asarray(v3[0]), np.broadcast_to(c, (m.n_faces, 3)), atol=1e-13)
    # and in each face frame it is (c . e1, c . e2)
    np.testing.assert_allclose(np.asarray(v2[0]), geom.frames @ c, atol=1e-13)


# ---------------------------------------------------------------------- JAX behaviour
@pytest.fixture(scope="module")
def small_problem(fixed_spectra):
    m, s0, s1 = fixed_spectra("square9", 16, 16)
    vec = jghks.whitney_barycenter(m, s1, dtype=jnp.float64)
    return m, s1, s0, vec


def test_jit_equals_eager(small_problem):
    m, s1, s0, vec = small_problem
    ev, ts = jnp.asarray(s1.evals), jnp.array([0.01, 0.1])
    jitted = jghks.invariants(jghks.ghks(ev, vec, ts))
    with jax.disable_jit():
        eager = jghks.invariants(jghks.ghks(ev, vec, ts))
        eager_h = jghks.hks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), ts)
    for a, b in zip(jitted, eager):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(jghks.hks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), ts),
                               eager_h, rtol=1e-12)


def test_vmap_equals_loop(small_problem):
    m, s1, s0, vec = small_problem
    ev, ts = jnp.asarray(s1.evals), jnp.array([0.01, 0.1])
    weights = jax.random.uniform(jax.random.PRNGKey(0), (5, s1.k), dtype=jnp.float64)
    batched = jax.vmap(lambda w: jghks.ghks(ev, vec, ts, w))(weights)
    looped = jnp.stack([jghks.ghks(ev, vec, ts, w) for w in weights])
    np.testing.assert_allclose(batched, looped, rtol=1e-12)
    many_ts = jnp.array([[0.01, 0.02], [0.1, 0.2], [1.0, 2.0]])
    hb = jax.vmap(lambda t: jghks.hks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), t))(many_ts)
    hl = jnp.stack([jghks.hks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), t) for t in many_ts])
    np.testing.assert_allclose(hb, hl, rtol=1e-12)


def test_gradients_match_finite_differences(small_problem):
    m, s1, s0, vec = small_problem
    ev1, ev0, phi = jnp.asarray(s1.evals), jnp.asarray(s0.evals), jnp.asarray(s0.evecs)
    rng = np.random.default_rng(0)
    probe_f = jnp.asarray(rng.standard_normal((2, m.n_faces)))
    probe_v = jnp.asarray(rng.standard_normal((2, m.n_verts)))

    def loss(ts, w1, w0):
        inv = jghks.invariants(jghks.ghks(ev1, vec, ts, w1))
        return (jnp.sum(inv.trace * probe_f) + jnp.sum(inv.det * probe_f) * 10
                + jnp.sum(inv.smaller * probe_f) + jnp.sum(jghks.hks(ev0, phi, ts, w0) * probe_v))

    ts = jnp.array([0.01, 0.05])
    w1, w0 = jnp.ones(s1.k) * 0.9, jnp.ones(s0.k) * 1.1
    grads = jax.grad(loss, argnums=(0, 1, 2))(ts, w1, w0)
    for i, x in enumerate((ts, w1, w0)):
        for j in (0, len(x) - 1):
            h = 1e-6 * max(float(abs(x[j])), 1e-3)
            args_p = [ts, w1, w0]
            args_m = [ts, w1, w0]
            args_p[i] = x.at[j].add(h)
            args_m[i] = x.at[j].add(-h)
            fd = (loss(*args_p) - loss(*args_m)) / (2 * h)
            np.testing.assert_allclose(grads[i][j], fd, rtol=1e-5, atol=1e-8)


def test_grad_is_finite_where_eigenvalues_coincide():
    K = jnp.array([[[2.0, 0.0], [0.0, 2.0]]])
    g = jax.grad(lambda K: jghks.invariants(K).smaller.sum())(K)
    assert np.all(np.isfinite(g))


def test_float32_in_float32_out(small_problem):
    m, s1, s0, vec = small_problem
    ts = jnp.array([0.01, 0.1], dtype=jnp.float32)
    ev = jnp.asarray(s1.evals, dtype=jnp.float32)
    vec32 = jghks.whitney_vectors(jnp.asarray(s1.evecs, dtype=jnp.float32), jghks.face_geometry(m))
    assert vec32.dtype == jnp.float32
    K32 = jghks.ghks(ev, vec32, ts)
    assert K32.dtype == jnp.float32
    inv32 = jghks.invariants(K32)
    inv64 = jghks.invariants(jghks.ghks(jnp.asarray(s1.evals), vec, ts.astype(jnp.float64)))
    np.testing.assert_allclose(inv32.trace, inv64.trace, rtol=1e-4)
    h32 = jghks.hks(jnp.asarray(s0.evals, jnp.float32), jnp.asarray(s0.evecs, jnp.float32), ts)
    assert h32.dtype == jnp.float32
    assert jghks.time_scales(ev, 5).dtype == jnp.float32


def test_chunked_invariants_equal_full(small_problem):
    m, s1, _, vec = small_problem
    ev, ts = jnp.asarray(s1.evals), jnp.array([0.01, 0.03, 0.1])
    full = jghks.invariants(jghks.ghks(ev, vec, ts))
    for chunk in (7, 64, 10_000):
        part = jghks.ghks_invariants(ev, vec, ts, chunk=chunk)
        for a, b in zip(full, part):
            np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-16)
            assert a.shape == b.shape


def test_invariants_closed_form_and_close_eigenvalues():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((50, 2, 2))
    S = A @ np.swapaxes(A, 1, 2)
    inv = jghks.invariants(jnp.asarray(S))
    ev = np.linalg.eigvalsh(S)
    np.testing.assert_allclose(inv.smaller, ev[:, 0], atol=1e-12)
    np.testing.assert_allclose(inv.larger, ev[:, 1], atol=1e-12)
    np.testing.assert_allclose(inv.det, np.linalg.det(S), atol=1e-12)
    # nearly equal eigenvalues 1 and 1 + 1e-10 in a rotated frame: split resolved to ~1e-16
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s], [s, c]])
    K = R @ np.diag([1.0, 1.0 + 1e-10]) @ R.T
    inv = jghks.invariants(jnp.asarray(K))
    assert abs(float(inv.larger - inv.smaller) - 1e-10) < 1e-15


def test_time_scales_rule():
    ev = jnp.array([0.0, 1e-15, 2.0, 5.0, 40.0])
    ts = np.asarray(jghks.time_scales(ev, 7))
    np.testing.assert_allclose(ts[[0, -1]], [4 * np.log(10) / 40, 4 * np.log(10) / 2])
    assert np.allclose(np.diff(np.log(ts)), np.log(ts[1] / ts[0]))


def test_face_to_vertex_average():
    m = shapes.square(5, jitter=0.2)
    vals = jnp.ones((2, m.n_faces)) * jnp.array([[1.0], [3.0]])
    out = jghks.face_to_vertex(vals, jnp.asarray(m.faces), jnp.asarray(m.areas), m.n_verts)
    np.testing.assert_allclose(out, np.array([[1.0], [3.0]]) * np.ones(m.n_verts))
    # corner vertex 0 of the grid touches exactly the faces containing it
    f = np.asarray(m.areas) * np.arange(m.n_faces)
    out = np.asarray(jghks.face_to_vertex(jnp.arange(m.n_faces, dtype=float), jnp.asarray(m.faces),
                                          jnp.asarray(m.areas), m.n_verts))
    touching = np.flatnonzero((m.faces == 0).any(axis=1))
    np.testing.assert_allclose(out[0], f[touching].sum() / m.areas[touching].sum())


def test_usable_inside_a_users_jit(small_problem):
    m, s1, s0, vec = small_problem
    geom = jghks.face_geometry(m)

    @jax.jit
    def descriptor(evals, evecs, ts):
        v = jghks.whitney_vectors(evecs, geom)
        inv = jghks.ghks_invariants(evals, v, ts, chunk=32)
        return jghks.normalize_by_trace(inv, geom.areas).trace

    out = descriptor(jnp.asarray(s1.evals), jnp.asarray(s1.evecs), jnp.array([0.01, 0.1]))
    assert out.shape == (2, m.n_faces) and np.all(np.isfinite(out))
