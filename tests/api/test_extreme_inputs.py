"""The pipeline on inputs at the edges of its range: millimetres and kilometres (the scaling law),
disconnected meshes, and time scales so large that the kernels reach their limit."""

from __future__ import annotations
import numpy as np
import jghks
from jghks.mesh.shapes import icosphere
import jax.numpy as jnp
from helpers import DATA, run_cli, x64


def sphere_pair(r1=1.0, r2=2.0, s1=1, s2=1):
    a, b = icosphere(s1, radius=r1), icosphere(s2, radius=r2)
    verts = np.concatenate([a.verts, b.verts + [3 * (r1 + r2), 0, 0]])
    return jghks.Mesh.from_arrays(verts, np.concatenate([a.faces, b.faces + a.n_verts]),
                                  name="two-spheres"), a, b


def test_millimetres_and_kilometres_scaling_law():
    base = icosphere(2)
    v = np.asarray(base.verts) * [1.0, 0.8, 0.6]  # an ellipsoid: no symmetric degeneracy
    mm = jghks.Mesh.from_arrays(v * 150.0, base.faces, name="mm")
    km = jghks.Mesh.from_arrays(v * 150.0e-6, base.faces, name="km")
    a = jghks.compute_signatures(mm, k=30, n_times=8)
    b = jghks.compute_signatures(km, k=30, n_times=8)
    s2 = 1e-12  # (km / mm)^2
    np.testing.assert_allclose(b["evals1"] * s2, a["evals1"], rtol=1e-7)
    np.testing.assert_allclose(b["evals0"][1:] * s2, a["evals0"][1:], rtol=1e-7)
    np.testing.assert_allclose(b["ts"], a["ts"] * s2, rtol=1e-7)
    for key in ("hks_scaled", "ghks_trace_normalized", "ghks_det_vertex"):
        scale = s2 ** 2 if "det" in key else s2  # per-area densities; det is a product of two
        np.testing.assert_allclose(b[key] * scale, a[key], rtol=1e-6,
                                   atol=1e-9 * np.abs(a[key]).max())
    np.testing.assert_allclose(b["ghks_integrated_trace"], a["ghks_integrated_trace"], rtol=1e-7)


def test_two_disjoint_spheres():
    m, a, b = sphere_pair(1.0, 2.0)
    assert m.n_components == 2
    k = m.n_verts  # every Delta0 pair: the HKS is exact, no truncation effect
    res = jghks.compute_signatures(m, k=k, n_times=10, shared_times=True)  # one grid for both
    ra = jghks.compute_signatures(a, k=a.n_verts, ts=res["ts"])
    rb = jghks.compute_signatures(b, k=b.n_verts, ts=res["ts"])
    # the spectrum of a union is the union of the spectra
    np.testing.assert_allclose(
        res["evals0"], np.sort(np.concatenate([ra["evals0"], rb["evals0"]])), atol=1e-9)
    assert np.sum(res["evals0"] < 1e-9) == 2
    assert res["evals1"].min() > 0.1  # two spheres: no harmonic 1-forms
    # time scales: from the smallest nonzero Delta1 eigenvalue of either component
    lam = res["evals1"]
    np.testing.assert_allclose(res["ts"][-1], 4 * np.log(10) / lam[lam > 1e-9].min(), rtol=1e-12)
    np.testing.assert_allclose(res["ts"][0], 4 * np.log(10) / lam.max(), rtol=1e-12)
    # the HKS's own grid: from the smallest nonzero Delta0 eigenvalue of either component
    own = jghks.compute_signatures(m, k=k, n_times=10)["hks_ts"]
    lam0 = res["evals0"]
    np.testing.assert_allclose(own[-1], 4 * np.log(10) / lam0[lam0 > 1e-9].min(), rtol=1e-12)
    # the HKS on each component is that component's own HKS
    np.testing.assert_allclose(res["hks"][:, : a.n_verts], ra["hks"], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(res["hks"][:, a.n_verts:], rb["hks"], rtol=1e-8, atol=1e-12)
    for key in res:
        if key != "metadata":
            assert np.all(np.isfinite(res[key])), key


SPHERE = str(DATA / "sphere.obj")


def test_large_time_scales_give_the_limit_not_nan(tmp_path):
    """Item 8: `compute sphere.obj -k 20 --times 100,400` wrote NaN in every _normalized key
    (0/0 once int tr K1 underflows) and exited 0. The sums now run relative to the smallest
    eigenvalue: the normalized GHKS tends to the first eigenspace's own ratio, which is what
    it must be at large t.
    """
    from jghks.files import contents as results

    out, small = tmp_path / "s.npz", tmp_path / "default.npz"
    res = run_cli("compute", SPHERE, "-k", "20", "--ts", "100,400", "-o", out,
                  "--keys", "all", "--float64")
    assert res.returncode == 0, res.stderr
    assert run_cli("compute", SPHERE, "-k", "20", "--ts", "100,400", "-o", small
                   ).returncode == 0
    with np.load(out) as r:
        got = {key: r[key] for key in r.files if key != "metadata"}
    with np.load(small) as r:  # the default file: float32 ratios, the rest derived from them
        derived = results.complete({key: r[key] for key in r.files}, results.ALL)
    for key, val in got.items():
        assert np.all(np.isfinite(val)) and np.all(np.isfinite(derived[key])), key
    assert got["ghks_integrated_trace"][-1] == 0.0  # it does underflow (exp(-2 * 400))
    # the same ratio evaluated directly in NumPy, every weight relative to the first one:
    # sum_i e^-(lam_i - lam_1) t |v_i|^2 / sum_i e^-(lam_i - lam_1) t int |v_i|^2
    mesh = jghks.load_mesh(SPHERE)
    s1 = jghks.spectrum1(mesh, 20)
    with x64():
        g = jghks.face_geometry(mesh, jnp.float64)
        v = np.asarray(jghks.whitney_vectors(jnp.asarray(s1.evecs), g))  # (k, f, 2)
    w = np.exp(-(s1.evals - s1.evals.min()) * 400.0)
    density = np.einsum("k,kfa->f", w, v * v)
    np.testing.assert_allclose(got["ghks_trace_normalized"][-1],
                               density / (density @ mesh.areas), rtol=1e-9)
    scaled = got["hks_scaled"][-1]  # Neumann: the constant mode, 1 / area
    np.testing.assert_allclose(scaled, 1.0 / mesh.total_area, rtol=1e-6)
