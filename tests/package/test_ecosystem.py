"""The ecosystem: the conventions, files and objects users bring from other tools."""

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
                               jghks.geodesic_distance(mesh, [0], method=jghks.geodesics.Heat()))
    a = jghks.compute_signatures(tm, k=6, n_times=3)
    b = jghks.compute_signatures(mesh, k=6, n_times=3)
    np.testing.assert_allclose(a["ghks_trace"], b["ghks_trace"], rtol=1e-6)
    (one,) = jghks.signatures_batch([tm], n_times=3, k=6)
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
            "from jghks.cli import main as cli\n"
            "for argv in (['--help'], ['compute', '--help'], ['batch', '--help']):\n"
            "    with contextlib.redirect_stdout(io.StringIO()):\n"
            "        try:\n"
            "            cli.main(argv)\n"
            "        except SystemExit:\n"
            "            pass\n"
            # what runs before the compile cache is configured (the JAX settings are read
            # from the environment when jax is imported)
            "cli.build_parser().parse_args(['compute', 'm.obj', '-o', 'r.npz'])\n"
            "cli.build_parser().parse_args(['batch', 'm.obj', '-o', 'store'])\n"
            "print(sorted(m for m in ('jax', 'scipy', 'trimesh', 'matplotlib') "
            "if m in sys.modules))\n"
            "jghks.spectrum0, jghks.Mesh, jghks.matching.fit_time_weights\n"
            "print('jax' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[:2] == ["[]", "True"], out.stdout


def test_the_command_line_speaks_in_its_own_options(tmp_path):
    """Items 6 and 8: CLI messages said `hodge0='mixed'` (the Python keyword) instead of
    `--hodge0 mixed`, and the loader's refusals pointed to trimesh functions instead of
    --repair."""
    from helpers import run_cli

    from jghks.mesh import shapes

    (tmp_path / "obtuse.obj").write_text("v 0 0 0\nv 1 0 0\nv 0.5 0.01 0\nf 1 2 3\n")
    res = run_cli("spectra", tmp_path / "obtuse.obj", "-k", "2", "--hodge0", "auto")
    assert res.returncode == 0 and "--hodge0 dec" in res.stderr and "--hodge0 mixed" in res.stderr
    res = run_cli("spectra", tmp_path / "obtuse.obj", "-k", "2", "--hodge0", "dec")
    assert res.returncode == 2 and "--hodge0 mixed" in res.stderr and "hodge0=" not in res.stderr
    m = shapes.square(3)
    faces = m.faces.copy()
    faces[0] = faces[0][::-1]
    (tmp_path / "flip.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in m.verts)
                                       + "".join(f"f {a + 1} {b + 1} {c + 1}\n"
                                                 for a, b, c in faces))
    res = run_cli("spectra", tmp_path / "flip.obj", "-k", "2")
    assert res.returncode == 2 and "--repair reorients" in res.stderr
    assert "trimesh" not in res.stderr and "repair=True" not in res.stderr
    with pytest.raises(ValueError, match=r"repair=True\) \(on the command line: --repair\)"):
        jghks.load_mesh(tmp_path / "flip.obj")


def test_batch_repairs_and_keeps_the_largest_component_on_request(tmp_path, capsys):
    """Item 6: `jghks batch` had no --repair / --largest-component, so every defective mesh of
    a data set failed, with a message that pointed to trimesh."""
    from jghks.cli import main as cli
    from jghks.mesh import shapes

    folder = tmp_path / "in"
    folder.mkdir()
    m = shapes.square(4)
    faces = m.faces.copy()
    faces[0] = faces[0][::-1]  # one face flipped: refused as it is, repairable
    far = m.verts + [5.0, 0, 0]  # and a second, smaller component
    small = np.array([[0, 1, 5]])
    verts = np.vstack([m.verts, far[:6] * [1, 0.5, 1]])
    faces = np.vstack([faces, small + m.n_verts])
    trimesh.Trimesh(verts, faces, process=False).export(folder / "flip.obj")
    args = ["batch", str(folder), "-k", "4", "--times", "3", "--no-progress", "--workers", "0"]
    rc = cli.main([*args, "-o", str(tmp_path / "plain")])
    err = capsys.readouterr().err
    assert rc == 1 and "--repair" in err and "trimesh" not in err
    rc = cli.main([*args, "-o", str(tmp_path / "fixed"), "--repair", "--largest-component"])
    err = capsys.readouterr().err
    assert rc == 0 and "1 done" in err, err
    r = jghks.load_signatures(tmp_path / "fixed", "flip", keys=["faces", "face_map"])
    assert len(r["faces"]) == m.n_faces  # the small component is gone
    repairs = r["metadata"]["mesh"]["repairs"]
    assert any("orient" in line for line in repairs) and any("component" in line for line in repairs), repairs
    # the flags are part of the cache key: the same store without them recomputes
    rc = cli.main([*args, "-o", str(tmp_path / "fixed"), "--repair"])
    err = capsys.readouterr().err
    assert rc == 0 and "1 done" in err, err


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """`jghks compute --ply --vtu` on the torus (6 time scales: the PLY holds them all), the
    result completed, and what each reader is expected to find."""
    from helpers import DATA, run_cli

    from jghks.files import contents as results
    from jghks.files import exports

    folder = tmp_path_factory.mktemp("exported")
    res = run_cli("compute", DATA / "torus.obj", "-o", folder / "r.npz", "-k", "12", "--times",
                  "6", "--ply", folder / "r.ply", "--vtu", folder / "r.vtu", "--quality", "det",
                  "--quality-time", "1e9")
    assert res.returncode == 0, res.stderr
    with np.load(folder / "r.npz") as data:
        r = results.complete({k: data[k] for k in data.files}, results.ALL)
    n_t = len(r["ts"])
    # --quality-time beyond the grid: the last time scale
    vertex = {"quality": r["ghks_det_vertex"][n_t - 1]}
    face = {"quality": r["ghks_det_normalized"][n_t - 1]}
    for i in range(n_t):
        vertex[f"hks_scaled_{i}"] = r["hks_scaled"][i]
        for inv in ("smaller", "larger", "trace", "det"):
            vertex[f"ghks_{inv}_vertex_{i}"] = r[f"ghks_{inv}_vertex"][i]
            face[f"ghks_{inv}_normalized_{i}"] = r[f"ghks_{inv}_normalized"][i]
    return {"r": r, "ply": folder / "r.ply", "vtu": folder / "r.vtu", "vertex": vertex,
            "face": face, "colours": exports._colours(vertex["quality"])}


def _same_mesh(verts, faces, r):
    np.testing.assert_allclose(np.asarray(verts), r["verts"], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(faces), r["faces"])


def _same_columns(got, want, rtol=1e-6):
    """Every name of ``want`` comes back from a reader (``got[name]``) with its values."""
    for name, values in want.items():
        np.testing.assert_allclose(np.asarray(got[name], np.float64).ravel(), values,
                                   rtol=rtol, atol=1e-7 * np.abs(values).max(), err_msg=name)


def test_plyfile_reads_every_ply_property_by_name_and_the_time_scales(exported):
    """The PLY called `hks_scaled` `hks_<i>` and both GHKS kinds
    `ghks_<inv>_<i>`; now the result's keys, with the time scales in the header comments."""
    plyfile = pytest.importorskip("plyfile")
    ply = plyfile.PlyData.read(str(exported["ply"]))
    v, f = ply["vertex"].data, ply["face"].data
    _same_mesh(np.stack([v["x"], v["y"], v["z"]], 1), np.stack(f["vertex_indices"]), exported["r"])
    assert set(v.dtype.names) == {"x", "y", "z", "red", "green", "blue", *exported["vertex"]}
    assert set(f.dtype.names) == {"vertex_indices", *exported["face"]}
    _same_columns(v, exported["vertex"])
    _same_columns(f, exported["face"])
    np.testing.assert_array_equal(np.stack([v["red"], v["green"], v["blue"]], 1),
                                  exported["colours"])
    r = exported["r"]
    for i, (t, t_hks) in enumerate(zip(r["ts"], r["hks_ts"])):
        assert f"t_{i} = {t:.9g} (ghks_*), {t_hks:.9g} (hks_scaled)" in ply.comments


def test_meshio_reads_every_ply_property_and_every_vtu_array_by_name(exported):
    meshio = pytest.importorskip("meshio")
    m = meshio.read(exported["ply"])
    _same_mesh(m.points, m.cells_dict["triangle"], exported["r"])
    _same_columns(m.point_data, exported["vertex"])
    _same_columns({k: v[0] for k, v in m.cell_data.items()}, exported["face"])
    r = exported["r"]
    m = meshio.read(exported["vtu"])
    _same_mesh(m.points, m.cells_dict["triangle"], r)
    for inv in ("smaller", "larger", "trace", "det"):
        np.testing.assert_allclose(m.point_data[f"ghks_{inv}_vertex"], r[f"ghks_{inv}_vertex"].T,
                                   rtol=2e-6)
        np.testing.assert_allclose(m.cell_data[f"ghks_{inv}_normalized"][0],
                                   r[f"ghks_{inv}_normalized"].T, rtol=2e-6)
    np.testing.assert_allclose(m.point_data["hks_scaled"], r["hks_scaled"].T, rtol=1e-6)


def test_trimesh_reads_the_ply_colours_and_its_properties_in_its_raw_data(exported):
    """trimesh's PLY loader keeps no custom property in `vertex_attributes` (not even from its
    own exporter): the colours are its view, every property by name is in `_ply_raw`."""
    m = trimesh.load(exported["ply"], process=False)
    _same_mesh(m.vertices, m.faces, exported["r"])
    np.testing.assert_array_equal(m.visual.vertex_colors[:, :3], exported["colours"])
    raw = m.metadata["_ply_raw"]
    _same_columns(raw["vertex"]["data"], exported["vertex"])
    _same_columns(raw["face"]["data"], exported["face"])


def test_pyvista_and_vtk_read_the_vtu_with_components_named_by_t(exported):
    """ParaView's component menu said 0-5 (0-99 at the default): every
    component is now named by its time scale, which VTK's XML reader (ParaView's) reads."""
    pv = pytest.importorskip("pyvista")
    from jghks.files.exports import component_names

    r = exported["r"]
    grid = pv.read(exported["vtu"])
    assert grid.n_points == len(r["verts"]) and grid.n_cells == len(r["faces"])
    np.testing.assert_allclose(grid.point_data["hks_scaled"], r["hks_scaled"].T, rtol=1e-6)
    np.testing.assert_allclose(grid.cell_data["ghks_trace_normalized"],
                               r["ghks_trace_normalized"].T, rtol=2e-6)
    np.testing.assert_allclose(grid.point_data["ghks_det_vertex"], r["ghks_det_vertex"].T,
                               rtol=2e-6)
    np.testing.assert_allclose(grid.field_data["ts"], r["ts"])
    np.testing.assert_allclose(grid.field_data["hks_ts"], r["hks_ts"])
    names = component_names(r["ts"])
    assert names == [f"t={t:.4g}" for t in r["ts"]]
    import vtk

    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(exported["vtu"]))
    reader.Update()
    for data in (grid, reader.GetOutput()):
        for where, name, want in [("point", "hks_scaled", component_names(r["hks_ts"])),
                                  ("point", "ghks_trace_vertex", names),
                                  ("cell", "ghks_det_normalized", names)]:
            fields = data.GetPointData() if where == "point" else data.GetCellData()
            array = fields.GetArray(name)
            got = [array.GetComponentName(i) for i in range(array.GetNumberOfComponents())]
            assert got == want, (name, got)


def test_pyvista_reads_the_ply_colours_and_through_meshio_its_properties(exported):
    """VTK's PLY reader (`pyvista.read`) keeps positions, colours, normals and texture
    coordinates only; pyvista's meshio reader gives every property by name."""
    pv = pytest.importorskip("pyvista")
    pytest.importorskip("meshio")
    mesh = pv.read(exported["ply"])
    _same_mesh(mesh.points, mesh.regular_faces, exported["r"])
    np.testing.assert_array_equal(mesh.point_data["RGB"], exported["colours"])
    grid = pv.read_meshio(exported["ply"])
    assert grid.n_points == len(exported["r"]["verts"])
    _same_columns(grid.point_data, exported["vertex"])
    _same_columns(grid.cell_data, exported["face"])


def test_pymeshlab_reads_the_ply_quality_of_vertices_and_faces_and_the_colours(exported):
    """MeshLab's loader loads no custom PLY attribute (float or double): what it shows is the
    vertex and face quality (one signature at one time scale, named in the header) and the
    colours."""
    pymeshlab = pytest.importorskip("pymeshlab")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(exported["ply"]))
    cm = ms.current_mesh()
    _same_mesh(cm.vertex_matrix(), cm.face_matrix(), exported["r"])
    assert cm.has_vertex_scalar() and cm.has_face_scalar() and cm.has_vertex_color()
    _same_columns({"quality": cm.vertex_scalar_array()}, {"quality": exported["vertex"]["quality"]})
    _same_columns({"quality": cm.face_scalar_array()}, {"quality": exported["face"]["quality"]})
    np.testing.assert_allclose(cm.vertex_color_matrix()[:, :3] * 255, exported["colours"],
                               atol=0.5)


def test_an_hks_only_result_has_no_ghks_quality(tmp_path):
    from helpers import DATA, run_cli

    res = run_cli("compute", DATA / "torus.obj", "-o", tmp_path / "h.npz", "-k", "12",
                  "--times", "6", "--hks-only", "--ply", tmp_path / "h.ply", "--quality", "det")
    assert res.returncode == 2 and "--hks-only result has the HKS alone" in res.stderr


def test_the_hks_is_pyfm_s_and_lapy_s_in_their_conventions():
    """Item 3: 0.2 took the HKS time scales from the Delta1 spectrum, so `hks_scaled` was 22 %
    away from pyFM's HKS on the same mesh. Now the HKS has its own Delta0 grid (hks_ts, pyFM's
    auto_HKS rule), and with pyFM's mass (hodge0='barycentric') it is pyFM's mesh_HKS; with
    LaPy's lump=False mass (hodge0='whitney', HKS alone) LaPy's eigenvalues."""
    pytest.importorskip("pyFM")
    lapy = pytest.importorskip("lapy")
    from helpers import DATA
    from pyFM.mesh import TriMesh
    from pyFM.signatures.HKS_functions import mesh_HKS

    mesh = jghks.load_mesh(DATA / "torus.obj")
    peer = TriMesh(mesh.verts, mesh.faces)
    peer.process(k=30, intrinsic=False, verbose=False)
    ours = jghks.compute_hks(mesh, k=30, n_times=12, hodge0="barycentric")
    np.testing.assert_allclose(ours["hks_scaled"].T, mesh_HKS(peer, 12, k=30), rtol=1e-9)
    full = jghks.compute_signatures(mesh, k=30, n_times=12, hodge0="barycentric")
    np.testing.assert_allclose(full["hks_scaled"], ours["hks_scaled"], rtol=1e-9)
    shared = jghks.compute_signatures(mesh, k=30, n_times=12, hodge0="barycentric",
                                      shared_times=True)
    np.testing.assert_array_equal(shared["hks_ts"], shared["ts"])
    assert not np.allclose(shared["hks_scaled"], ours["hks_scaled"], rtol=0.05)
    solver = lapy.Solver(lapy.TriaMesh(mesh.verts, mesh.faces), lump=False)
    evals, _ = solver.eigs(k=30)
    whitney = jghks.compute_hks(mesh, k=30, n_times=12, hodge0="whitney")
    np.testing.assert_allclose(whitney["evals0"][1:], evals[1:], rtol=1e-8)


def test_the_docstrings_cite_the_project_s_own_docs():
    """Item 9: the docstrings cited a METHOD.md that is neither in the repository nor in the
    package. Every citation is now of docs/method.md, and each cited section exists."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    doc = (root / "docs" / "method.md").read_text()
    sections = set(re.findall(r"^## §(\d+)", doc, flags=re.M))
    cited = set()
    for path in (root / "jghks").rglob("*.py"):
        text = path.read_text()
        assert "METHOD.md" not in text, path
        for ref in re.findall(r"docs/method\.md §(\d+)(?: (?:and|to) §(\d+))?", text):
            cited |= {r for r in ref if r}
    assert cited and cited <= sections, (cited, sections)


def test_view_shows_every_signature_with_a_slider_over_t(tmp_path, monkeypatch):
    """Item 10: `jghks view OUT.npz` (polyscope), here with its mock backend (headless). Run in
    a temporary folder: ImGui writes its imgui.ini into the working directory (one had been
    committed from the repository root)."""
    pytest.importorskip("polyscope")
    monkeypatch.chdir(tmp_path)
    from helpers import DATA, run_cli

    from jghks.files import contents as results
    from jghks.cli import viewer

    out = tmp_path / "r.npz"
    assert run_cli("compute", DATA / "torus.obj", "-o", out, "-k", "10", "--times", "5"
                   ).returncode == 0
    res = run_cli("view", out, "--backend", "openGL_mock", "--frames", "2")
    assert res.returncode == 0, res.stderr
    with np.load(out) as data:
        r = results.complete({k: data[k] for k in data.files}, results.ALL)
    v = viewer.view(r, backend="openGL_mock", frames=1)
    shown = v.current()
    assert set(shown) == {"hks", *(f"ghks_{i}{s}" for i in ("smaller", "larger", "trace", "det")
                                   for s in ("", " (faces)"))}
    v.set_time(4)
    np.testing.assert_allclose(v.current()["ghks_det"][1], r["ghks_det_vertex"][4], rtol=1e-6)
    np.testing.assert_allclose(v.current()["hks"][1], r["hks_scaled"][4], rtol=1e-6)
    assert run_cli("view", tmp_path / "missing.npz").returncode == 2
    # a per-vertex file (--keys ..._vertex, the smallest file with GHKS at every vertex): the
    # viewer shows the vertex invariants it holds or implies (it showed the HKS alone)
    small = tmp_path / "v.npz"
    assert run_cli("compute", DATA / "torus.obj", "-o", small, "-k", "10", "--times", "5",
                   "--keys", VERTEX_KEYS).returncode == 0
    with np.load(small) as data:
        per_vertex = viewer.view({k: data[k] for k in data.files}, backend="openGL_mock",
                                 frames=1)
    assert set(per_vertex.current()) == {"hks", "ghks_smaller", "ghks_larger", "ghks_trace"}
    np.testing.assert_allclose(per_vertex.current()["ghks_trace"][1],
                               r["ghks_trace_vertex"][per_vertex.index], rtol=1e-6)
    import polyscope

    polyscope.shutdown()  # ImGui writes imgui.ini here, in the temporary folder, not at exit


VERTEX_KEYS = "evals0,evals1,ts,hks_ts,hks_scaled,ghks_smaller_vertex,ghks_larger_vertex,verts,faces"


def test_a_per_vertex_file_renders_and_derives_its_trace(tmp_path):
    """`--keys` with the vertex averages gives a file a third the default's size (14.7 MB
    against 24.4 MB on spot): `jghks render` refused its GHKS rows (it wanted the per-face
    arrays) and its trace could not be derived. The average over a vertex's faces is linear, so
    trace = smaller + larger holds for the vertex averages too; det does not, and says so."""
    from helpers import DATA, run_cli

    from jghks.files import contents as results

    full, small = tmp_path / "full.npz", tmp_path / "v.npz"
    args = ["compute", DATA / "torus.obj", "-k", "10", "--times", "5"]
    assert run_cli(*args, "-o", full).returncode == 0
    assert run_cli(*args, "-o", small, "--keys", VERTEX_KEYS).returncode == 0
    assert small.stat().st_size < 0.8 * full.stat().st_size
    with np.load(full) as f, np.load(small) as v:
        want = results.complete({k: f[k] for k in f.files}, ["ghks_trace_vertex"])
        got = results.complete({k: v[k] for k in v.files}, ["ghks_trace_vertex"])
        np.testing.assert_allclose(got["ghks_trace_vertex"], want["ghks_trace_vertex"],
                                   rtol=1e-5, atol=1e-6 * np.abs(want["ghks_trace_vertex"]).max())
    res = run_cli("render", small, "-o", tmp_path / "v.png", "--rows", "trace,smaller,hks")
    assert res.returncode == 0 and (tmp_path / "v.png").stat().st_size > 1000, res.stderr
    res = run_cli("render", small, "-o", tmp_path / "d.png", "--rows", "det")
    assert res.returncode == 2 and "recompute with the keys wanted" in res.stderr
    assert not (tmp_path / "d.png").exists()
