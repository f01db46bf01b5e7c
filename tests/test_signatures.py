"""JAX kernels: closed forms, conformance, invariance, scaling, jit/vmap/grad, dtypes."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jghks
import jghks.mesh.shapes as shapes
from helpers import rigid_motion, shared_dir, x64

# float64 references: every test here runs JAX in float64 (tests/conftest.py); the float32
# path is checked against them in test_conformance_signatures and tests/test_padded.py
pytestmark = pytest.mark.usefixtures("float64")


def ghks_of(mesh, k, ts, **opts):
    spec = jghks.spectrum1(mesh, k, **opts)
    vectors = jghks.whitney_barycenter(mesh, spec, dtype=jnp.float64)
    return jghks.invariants(jghks.ghks(jnp.asarray(spec.evals), vectors, jnp.asarray(ts)))


def hks_of(mesh, k, ts, **opts):
    spec = jghks.spectrum0(mesh, k, **opts)
    return np.asarray(jghks.hks(jnp.asarray(spec.evals), jnp.asarray(spec.evecs), jnp.asarray(ts)))


# ---------------------------------------------------------------------- closed forms
def test_sphere_hks_closed_form_and_convergence():
    ts = np.array([0.3, 0.6, 1.0])
    l = np.arange(0, 7)
    exact = ((2 * l + 1) / (4 * np.pi) * np.exp(-np.outer(ts, l * (l + 1)))).sum(axis=1)
    errors = []
    for s in (2, 3, 4):
        h = hks_of(shapes.icosphere(s), 49, ts)
        errors.append(np.abs(h / exact[:, None] - 1).max())
    print("sphere HKS max relative errors", errors)
    assert errors[-1] < 0.01
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] / errors[2] > 3.0  # second order in h


def test_sphere_ghks_is_isotropic_and_converges():
    ts = np.array([0.3, 0.6, 1.0])
    aniso = []
    for s in (2, 3, 4):
        inv = ghks_of(shapes.icosphere(s), 30, ts)
        aniso.append(float(jnp.max((inv.larger - inv.smaller) / inv.trace)))
    print("sphere GHKS anisotropy (larger - smaller) / trace", aniso)
    assert aniso[-1] < 0.03
    assert aniso[0] > aniso[1] > aniso[2]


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


def test_integrated_trace_vanishes_on_genus0_and_tends_to_beta1():
    sphere = shapes.icosphere(3)
    spec = jghks.spectrum1(sphere, 30)
    ts = jnp.array([0.5, 2.0, 8.0])
    inv = jghks.invariants(jghks.ghks(jnp.asarray(spec.evals),
                                      jghks.whitney_barycenter(sphere, spec, dtype=jnp.float64), ts))
    total = np.asarray(jghks.integrated_trace(inv.trace, jnp.asarray(sphere.areas)))
    assert total[0] > total[1] > total[2] and total[2] < 1e-6  # ~ 6 exp(-2 t)

    torus = shapes.torus(40, 16)
    spec = jghks.spectrum1(torus, 12)
    vec = jghks.whitney_barycenter(torus, spec, dtype=jnp.float64)
    big_t = jnp.array([50.0 / float(spec.evals[2])])
    inv = jghks.invariants(jghks.ghks(jnp.asarray(spec.evals), vec, big_t))
    total = float(jghks.integrated_trace(inv.trace, jnp.asarray(torus.areas))[0])
    assert abs(total - torus.betti1) < 0.02 * torus.betti1, total


def test_bob_integrated_trace_tends_to_beta1():
    ref = np.load(shared_dir() / "conformance" / "bob_tri.npz")
    mesh = jghks.Mesh.from_arrays(ref["verts"], ref["faces"])
    spec = jghks.spectrum1(mesh, 10)
    vec = jghks.whitney_barycenter(mesh, spec, dtype=jnp.float64)
    ts = jnp.array([1.0, 10.0, 100.0]) / float(spec.evals[2])
    inv = jghks.invariants(jghks.ghks(jnp.asarray(spec.evals), vec, ts))
    total = np.asarray(jghks.integrated_trace(inv.trace, jnp.asarray(mesh.areas)))
    print("bob int tr K1", total)
    assert abs(total[-1] - 2.0) < 0.05  # barycenter quadrature of |h|^2 is not exact
    assert np.all(np.diff(total) < 0)


# ---------------------------------------------------------------------- conformance
CONF = ["spot_low_resolution", "hand_lowres", "bob_tri", "square17_perturbed"]


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("name", CONF)
def test_conformance_signatures(name, dtype):
    """float64 to 1e-6 of each value. float32 (JAX's default, what users get) to 5e-6 of each
    time scale's largest value (measured: up to 8e-7): single precision (6e-8) times sums of k
    terms; for the smaller / larger eigenvalue and the determinant of K1 the scale is the
    largest trace (its square for det), as m -/+ r cancels where K1 is nearly isotropic and
    the smaller eigenvalue underflows to nothing at large t (there float32 gives 1e-12 for
    1e-17: right to 1e-7 of the trace, wrong relative to itself)."""
    ref = np.load(shared_dir() / "conformance" / f"{name}.npz")
    mesh = jghks.Mesh.from_arrays(ref["verts"], ref["faces"], name=name)
    k = int(ref["k"])
    s0 = jghks.spectrum0(mesh, k, hodge0="dec")
    s1 = jghks.spectrum1(mesh, k, hodge0="dec")
    with x64(dtype == jnp.float64):
        ours = _conformance_kernels(mesh, s0, s1, jnp.asarray(ref["ts"], dtype), dtype)
    keys = [key for key in ref.files if key.startswith(("hks", "ghks"))]
    assert set(keys) <= set(ours) and keys
    for key in keys:
        want, got = ref[key], np.asarray(ours[key], np.float64)
        assert ours[key].dtype == dtype
        if dtype == jnp.float32:
            trace = np.abs(ref["ghks_trace"]).max(axis=-1, keepdims=True)
            scale = {"ghks_min": trace, "ghks_max": trace, "ghks_det": trace**2}.get(
                key, np.abs(want).max(axis=-1, keepdims=True))
            assert np.max(np.abs(got - want) / scale) < 5e-6, key
            continue
        big = np.abs(want) > 1e-6 * np.abs(want).max()
        np.testing.assert_allclose(got[big], want[big], rtol=1e-6, err_msg=key)
    np.testing.assert_allclose(mesh.total_area, float(ref["area"]), rtol=1e-12)


def _conformance_kernels(mesh, s0, s1, ts, dtype):
    inv = jghks.invariants(jghks.ghks(jnp.asarray(s1.evals, dtype),
                                      jghks.whitney_barycenter(mesh, s1, dtype=dtype), ts))
    ev0, phi = jnp.asarray(s0.evals, dtype), jnp.asarray(s0.evecs, dtype)
    return {
        "ghks_trace": inv.trace, "ghks_min": inv.smaller, "ghks_max": inv.larger,
        "ghks_det": inv.det,
        "ghks_trace_normalized": jghks.normalize_by_trace(
            inv, jnp.asarray(mesh.areas, dtype)).trace,
        "hks": jghks.hks(ev0, phi, ts), "hks_scaled": jghks.hks_scaled(ev0, phi, ts),
    }


# ---------------------------------------------------------------------- invariance, scaling
def _all_signatures(mesh, ts, k=20):
    inv = ghks_of(mesh, k, ts)
    return np.stack([np.asarray(x) for x in inv]), hks_of(mesh, k, ts)


def test_invariance():
    base = shapes.square(10, jitter=0.25, seed=8)  # no symmetry: simple eigenvalues
    ts = np.array([0.002, 0.01, 0.05])
    g_ref, h_ref = _all_signatures(base, ts)
    rng = np.random.default_rng(3)
    vperm, fperm = rng.permutation(base.n_verts), rng.permutation(base.n_faces)
    inv_v = np.argsort(vperm)
    cases = {
        "rigid": (jghks.Mesh.from_arrays(rigid_motion(base.verts), base.faces), None, None),
        "relabelled": (jghks.Mesh.from_arrays(base.verts[vperm], inv_v[base.faces][fperm]),
                       vperm, fperm),
        "flipped": (jghks.Mesh.from_arrays(base.verts, base.faces[:, ::-1]), None, None),
        "corners rotated": (jghks.Mesh.from_arrays(base.verts, np.roll(base.faces, 2, 1)),
                            None, None),
    }
    for name, (mesh, vp, fp) in cases.items():
        g, h = _all_signatures(mesh, ts)
        if fp is not None:
            g = g[:, :, np.argsort(fp)]
            h = h[:, np.argsort(vp)]
        scale = np.abs(g_ref).max(axis=(1, 2), keepdims=True)
        np.testing.assert_allclose(g / scale, g_ref / scale, atol=1e-8, err_msg=name)
        np.testing.assert_allclose(h, h_ref, rtol=1e-8, atol=1e-10 * h_ref.max(), err_msg=name)


@pytest.mark.parametrize("s", [0.01, 3.0])
def test_scaling_law(s):
    """Scaling by s: lam -> lam/s^2, so compare at t' = s^2 t. Delta0 eigenfunctions are
    normalized by a mass ~ s^2, phi -> phi/s: HKS -> HKS/s^2 (the heat trace is unchanged, so
    HKS scaled -> /s^2 too). The Whitney mass is scale-free, so edge values of the eigenforms are
    unchanged and barycenter vectors (gradients) scale by 1/s: K1 -> K1/s^2, trace and both
    eigenvalues /s^2, det /s^4; int tr K1 is scale-free, so normalized trace -> /s^2."""
    base = shapes.square(8, jitter=0.25, seed=9)
    big = jghks.Mesh.from_arrays(base.verts * s, base.faces)
    ts = np.array([0.003, 0.02, 0.1])
    g0, h0 = _all_signatures(base, ts, k=12)
    g1, h1 = _all_signatures(big, ts * s**2, k=12)
    exps = np.array([2, 2, 2, 4])[:, None, None]  # smaller, larger, trace, det
    np.testing.assert_allclose(g1 * s**exps, g0, rtol=1e-7, atol=1e-9 * np.abs(g0).max())
    np.testing.assert_allclose(h1 * s**2, h0, rtol=1e-7)


# ---------------------------------------------------------------------- JAX behaviour
@pytest.fixture(scope="module")
def small_problem():
    m = shapes.square(9, jitter=0.2, seed=1)
    s1, s0 = jghks.spectrum1(m, 16), jghks.spectrum0(m, 16)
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


def test_import_changes_no_global_jax_config():
    code = ("import jax, jghks, jghks.cli.main; import jax.numpy as jnp; "
            "assert not jax.config.jax_enable_x64; assert jnp.ones(1).dtype == jnp.float32; "
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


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


def test_readme_jax_example_runs():
    """The README's JAX example, executed as written on a small mesh."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    block = next(b for b in blocks if "jghks.ghks(" in b)
    mesh = shapes.icosphere(2)
    ns = {"jghks": jghks, "mesh": mesh, "spec0": jghks.spectrum0(mesh, 20),
          "spec1": jghks.spectrum1(mesh, 20)}
    import jax

    try:
        exec(block, ns)
    finally:  # the example switches float64 on globally, as a user may; the suite must not
        jax.config.update("jax_enable_x64", False)
    assert ns["g"].shape == (20,) and np.all(np.isfinite(ns["g"]))
    assert ns["inv"].trace.shape == (100, mesh.n_faces)
