"""Issue 17 (ecosystem): the conventions, files and objects users bring from other tools."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

import jghks


def test_a_trimesh_is_accepted_wherever_a_mesh_is():
    """Item 5: `jghks.spectrum0(trimesh_mesh)` failed with AttributeError (0.2). Every host
    stage (operators, spectra, geodesics, check, compute, batch) takes a trimesh; the JAX stage
    takes the Mesh the spectra were solved on (Mesh.from_trimesh) and says so."""
    tm = trimesh.creation.icosphere(1)
    mesh = jghks.Mesh.from_trimesh(tm)
    np.testing.assert_array_equal(mesh.faces, tm.faces)
    for f in (jghks.spectrum0, jghks.spectrum1):
        np.testing.assert_allclose(f(tm, 6).evals, f(mesh, 6).evals, rtol=1e-12, atol=1e-12)
    for f in (jghks.d0, jghks.d1, jghks.hodge0, jghks.hodge1, jghks.hodge2):
        assert (f(tm) != f(mesh)).nnz == 0
    # the JAX stage takes the Mesh the spectra were solved on, and says how to get one
    for f in (jghks.face_frames, jghks.face_geometry):
        with pytest.raises(ValueError, match="jghks.Mesh.from_trimesh"):
            f(tm)
    assert jghks.check_mesh(tm).ok
    np.testing.assert_allclose(jghks.geodesic_distance(tm, [0]),
                               jghks.geodesic_distance(mesh, [0]))
    np.testing.assert_allclose(jghks.HeatGeodesics(tm).distance([0]),
                               jghks.geodesic_distance(mesh, [0]))
    a = jghks.compute_signatures(tm, k=6, ts=3)
    b = jghks.compute_signatures(mesh, k=6, ts=3)
    np.testing.assert_allclose(a["ghks_trace"], b["ghks_trace"], rtol=1e-6)
    (one,) = jghks.signatures_batch([tm], ts=3, k=6)
    assert one.hks.shape == (3, mesh.n_verts)
    with pytest.raises(ValueError, match="expected a jghks.Mesh or a trimesh.Trimesh"):
        jghks.spectrum0("mesh.obj", 6)


def test_a_triangle_soup_is_named_with_what_to_do():
    """Item 5: `trimesh.load(..., process=False)` of an OBJ with texture seams gives a soup
    (every face its own component); 0.2 computed on it without a word."""
    tm = trimesh.creation.icosphere(1)
    soup = trimesh.Trimesh(tm.triangles.reshape(-1, 3), np.arange(3 * len(tm.faces)).reshape(-1, 3),
                           process=False)
    with pytest.warns(jghks.MeshWarning, match="triangle soup.*repair=True"):
        jghks.Mesh.from_trimesh(soup)
    with warnings.catch_warnings():
        warnings.simplefilter("error", jghks.MeshWarning)
        jghks.Mesh.from_trimesh(tm)  # a shared-vertex mesh: no warning
        jghks.Mesh.from_arrays(np.eye(3), [[0, 1, 2]])  # one triangle is no soup


def test_help_imports_neither_jax_nor_scipy():
    """Item 7: `jghks --help` took 2.4 s, most of it importing JAX; `import jghks` loaded every
    stage. Now both import names on first use (a module check, not a timing)."""
    import subprocess
    import sys

    code = ("import sys, contextlib, io\n"
            "import jghks\n"
            "from jghks.app import cli\n"
            "for argv in (['--help'], ['compute', '--help'], ['batch', '--help']):\n"
            "    with contextlib.redirect_stdout(io.StringIO()):\n"
            "        try:\n"
            "            cli.main(argv)\n"
            "        except SystemExit:\n"
            "            pass\n"
            "print(sorted(m for m in ('jax', 'scipy', 'trimesh', 'matplotlib') "
            "if m in sys.modules))\n"
            "jghks.spectrum0, jghks.Mesh, jghks.matching.fit_time_weights\n"
            "print('jax' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[:2] == ["[]", "True"], out.stdout
