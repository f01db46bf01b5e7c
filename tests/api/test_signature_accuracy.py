"""Signatures from solved spectra: closed forms and convergence on the sphere and the torus,
conformance against reference data (../shared/conformance), invariance and the scaling law."""

import jax.numpy as jnp
import numpy as np
import pytest
import jghks
import jghks.mesh.shapes as shapes
from helpers import rigid_motion, shared_dir, x64


# float64 references: every test here runs JAX in float64 (tests/conftest.py); the float32
# path is checked against them in test_conformance_signatures (tests/api/test_signature_accuracy.py)
# and tests/kernels/test_padding.py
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
