"""Repair on request and diagnosis: the bad-input zoo built in code, each defect refused
by the strict loader and fixed by repair; the real defective meshes are in
../shared/meshes/defects (skipped when absent)."""

from __future__ import annotations
import itertools
import re
import warnings
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st
import scipy.sparse.csgraph as csgraph
import jghks
from jghks.mesh.shapes import icosphere, square
from helpers import DATA, octahedron, shared_dir, write_obj, moebius, double_cone


SPHERE = str(DATA / "sphere.obj")


def repaired(verts, faces, name="zoo"):
    lines = []
    mesh = jghks.repair_arrays(verts, faces, name, report=lines.append)
    return mesh, lines


def sphere_pair(r1=1.0, r2=2.0, s1=1, s2=1):
    a, b = icosphere(s1, radius=r1), icosphere(s2, radius=r2)
    verts = np.concatenate([a.verts, b.verts + [3 * (r1 + r2), 0, 0]])
    return jghks.Mesh.from_arrays(verts, np.concatenate([a.faces, b.faces + a.n_verts]),
                                  name="two-spheres"), a, b


# ---------------------------------------------------------------------------- first principles
def betti1_from_ranks(mesh: jghks.Mesh) -> int:
    """beta1 = e - rank d0 - rank d1 (absolute homology), with the ranks from the graphs:
    rank d0 = v - (components of the edge graph); rank d1 = f - (components of the face
    adjacency graph with no boundary edge), each such closed orientable piece carrying the one
    2-cycle in ker d1^T. Neither uses the Euler characteristic or the boundary-loop count."""
    n = mesh.n_verts
    e = mesh.edges
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    n_comp = csgraph.connected_components(g, directed=False)[0]
    fe = mesh.face_edges
    rows = np.repeat(np.arange(mesh.n_faces), 3)
    inc = sp.coo_matrix((np.ones(rows.size), (rows, fe.ravel())),
                        shape=(mesh.n_faces, mesh.n_edges)).tocsr()
    adj = inc @ inc.T
    n_fc, label = csgraph.connected_components(adj, directed=False)
    per_edge = np.asarray(inc.sum(axis=0)).ravel()
    open_pieces = np.unique(label[inc[:, per_edge == 1].nonzero()[0]])
    closed = n_fc - len(open_pieces)
    return mesh.n_edges - (n - n_comp) - (mesh.n_faces - closed)


def test_only_vertices(tmp_path):
    p = write_obj(tmp_path / "points.obj", np.eye(3))
    with pytest.raises(ValueError, match=r"no triangles|no faces"):
        jghks.load_mesh(p)
    rep = jghks.check_mesh(p)
    assert not rep.ok and rep.n_faces == 0 and "no faces" in rep.problems
    assert rep.repairable is False and "no faces" in str(rep)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates(value):
    v, f = octahedron()
    v[2, 1] = value
    rep = jghks.check_mesh((v, f))
    assert rep.nonfinite_vertices == 1 and not rep.ok
    assert rep.repairable is False and "NaN or infinite" in rep.repair_refusal
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*(nan|infinite)"):
        jghks.Mesh.from_arrays(v, f)
    with pytest.raises(ValueError, match=r"(?i)nan or infinite"):
        jghks.repair_arrays(v, f)


def test_moebius_refused_with_and_without_repair():
    v, f = moebius()
    with pytest.raises(ValueError, match="non-orientable"):
        jghks.Mesh.from_arrays(v, f)
    with pytest.raises(ValueError, match="non-orientable"):
        jghks.repair_arrays(v, f)
    rep = jghks.check_mesh((v, f))
    assert rep.orientable is False and rep.genus is None and rep.betti1 is None
    assert rep.repairable is False and "non-orientable surface" in rep.problems


def test_pinched_double_cone():
    v, f = double_cone(10)
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*non-manifold vert"):
        jghks.Mesh.from_arrays(v, f)
    rep = jghks.check_mesh((v, f))
    assert rep.non_manifold_vertices == 1 and rep.repairable
    m, lines = repaired(v, f)
    # each cone is a closed disk-capped cone: a sphere; the apex becomes two vertices
    assert (m.n_verts, m.n_components, m.genus, m.betti1, m.n_boundary_loops) == (
        len(v) + 1, 2, 0, 0, 0)
    assert any("split 1 non-manifold vertices into 2" in ln for ln in lines)
    assert m.vertex_map.tolist().count(0) == 2  # both apex copies map back to vertex 0
    np.testing.assert_array_equal(m.verts, v[m.vertex_map])
    s0 = jghks.spectrum0(m, 6)
    assert s0.n_zero() == 2  # one constant per component


def test_non_manifold_edge_fin_is_detached():
    """An octahedron with a third face (a fin) on one of its edges."""
    v, f = octahedron()
    a, b = f[0][0], f[0][1]
    v = np.concatenate([v, [[2.0, 2.0, 2.0]]])
    f = np.concatenate([f, [[a, b, 6]]])
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*non-manifold edge"):
        jghks.Mesh.from_arrays(v, f)
    m, lines = repaired(v, f)
    # the octahedron's two faces stay joined (through their other edges); the fin becomes a
    # triangle of its own: a closed sphere and a disk
    assert m.n_components == 2 and m.n_boundary_loops == 1 and m.betti1 == 0
    assert m.n_verts == 7 + 2 and m.n_faces == 9
    assert any("cut 1 non-manifold edges" in ln for ln in lines)
    assert betti1_from_ranks(m) == m.betti1


def test_three_faces_on_one_edge_only():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    m, _ = repaired(v, f)
    assert (m.n_components, m.n_faces, m.n_verts, m.n_boundary_loops) == (3, 3, 9, 3)


def test_zero_area_face_dropped():
    sq = square(4)
    v, f = np.asarray(sq.verts), np.asarray(sq.faces)
    f2 = np.concatenate([f, [[0, 2, 1]]])  # vertices 0, 1, 2 lie on the bottom edge
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*zero area"):
        jghks.Mesh.from_arrays(v, f2)
    assert jghks.check_mesh((v, f2)).zero_area_faces == 1
    m, lines = repaired(v, f2)
    assert any("dropped 1 zero-area faces" in ln for ln in lines)
    np.testing.assert_array_equal(m.faces, f)  # exactly the square again
    np.testing.assert_array_equal(m.face_map, np.arange(len(f)))


def test_duplicated_vertex_merged():
    v, f = octahedron()
    v2 = np.concatenate([v, v[:1]])  # vertex 6 duplicates vertex 0
    f2 = f.copy()
    f2[:2][f2[:2] == 0] = 6  # two of the faces at vertex 0 use the copy: a slit
    plain = jghks.Mesh.from_arrays(v2, f2)  # accepted as it is: a sphere with a slit
    assert plain.n_boundary_loops == 1
    rep = jghks.check_mesh((v2, f2))
    assert rep.duplicate_vertices == 1 and rep.ok
    with pytest.warns(jghks.RepairWarning, match="merged 1 duplicate"):
        m = jghks.repair_arrays(v2, f2, "dup")
    assert m.is_closed and m.n_verts == 6 and m.genus == 0
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_array_equal(m.vertex_map, np.arange(6))


def test_quad_mesh(tmp_path):
    corners = np.array(list(itertools.product((0, 1), repeat=3)), float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    p = write_obj(tmp_path / "cube.obj", corners, polys=quads)
    rep = jghks.check_mesh(p)
    assert rep.n_polygons == 6 and rep.n_faces == 12 and rep.ok
    assert "6 polygons in the file" in str(rep)
    m = jghks.load_mesh(p, repair=True, report=lambda s: None)
    assert m.is_closed and m.genus == 0 and m.n_faces == 12
    assert any("triangulated 6 polygons" in r for r in m.repairs)


def test_largest_component():
    m, a, b = sphere_pair(1.0, 2.0)
    with pytest.warns(jghks.RepairWarning, match="kept the largest of 2 components"):
        big = jghks.largest_component(m)
    assert big.n_verts == b.n_verts and big.n_components == 1
    np.testing.assert_array_equal(big.vertex_map, np.arange(a.n_verts, m.n_verts))
    np.testing.assert_allclose(big.verts, m.verts[big.vertex_map])


def test_strict_load_is_silent_and_repair_of_a_good_mesh_changes_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = jghks.load_mesh(SPHERE, repair=True)
    plain = jghks.load_mesh(SPHERE)
    assert m.repairs == ()
    np.testing.assert_array_equal(m.faces, plain.faces)
    np.testing.assert_array_equal(m.vertex_map, np.arange(plain.n_verts))


def test_reorientation_is_reported_and_minimal():
    m0 = icosphere(1)
    f = np.asarray(m0.faces).copy()
    f[[3, 7]] = f[[3, 7]][:, ::-1]
    m, lines = repaired(m0.verts, f)
    assert lines == ["zoo: repair: reoriented 2 faces for a consistent orientation"]
    np.testing.assert_array_equal(m.faces, m0.faces)


# ============================================================================ real defects
def _defect_files():
    root = shared_dir() / "meshes" / "defects"
    return sorted(root.iterdir())


DEFECT_WORDS = r"(?i)non-manifold|orient|zero.area|referenced by no face|repeat a vertex|NaN"


# counts the README of ../shared/meshes lists, which the repair log must repeat
README_COUNTS = {
    "stanford-bunny.obj": ["dropped 1113 unreferenced vertices"],
    "suzanne.obj": ["triangulated 468 polygons", "dropped 1 duplicate faces",
                    "cut 1 non-manifold edges"],
    "ogre.obj": ["dropped 4 zero-area faces"],
    "beetle.obj": ["cut 47 non-manifold edges"],
    "truck.obj": ["cut 54 non-manifold edges"],
}


BIG = 30000  # vertices: above this only the repair runs, not the spectra


def pytest_generate_tests(metafunc):
    if "defect" in metafunc.fixturenames:
        try:
            files = _defect_files()
        except pytest.skip.Exception:
            files = []
        metafunc.parametrize("defect", files or [None], ids=[p.name for p in files] or ["none"])


@pytest.mark.slow
def test_defect_refused_then_repaired(defect):
    if defect is None:
        pytest.skip("shared meshes not found")
    with pytest.raises(ValueError) as info:
        jghks.load_mesh(defect)
    msg = str(info.value)
    assert defect.name in msg and re.search(DEFECT_WORDS, msg) and "\n" not in msg
    lines = []
    m = jghks.load_mesh(defect, repair=True, report=lines.append)
    assert lines and all(ln.startswith(f"{defect.name}: repair: ") for ln in lines)
    for expected in README_COUNTS.get(defect.name, []):
        assert any(expected in ln for ln in lines), (expected, lines)
    # topology of the repaired surface, from the ranks of d0 and d1
    assert m.betti1 == betti1_from_ranks(m)
    raw = jghks.mesh.read_raw(defect)
    np.testing.assert_array_equal(m.verts, raw.verts[m.vertex_map])
    if m.n_verts > BIG:
        return
    # and from the spectra: zero modes of Delta0 = components, of Delta1 = beta1
    k = m.betti1 + 8
    s1 = jghks.spectrum1(m, k)
    assert s1.n_zero(1e-8) == m.betti1
    assert np.all(s1.evals >= 0) and np.all(np.isfinite(s1.evals))
    s0 = jghks.spectrum0(m, m.n_components + 4)
    assert s0.n_zero(1e-8) == m.n_components


@pytest.mark.slow
def test_defect_check_report(defect):
    if defect is None:
        pytest.skip("shared meshes not found")
    rep = jghks.check_mesh(defect)
    assert not rep.ok and rep.problems and rep.repairable
    assert rep.refusal and defect.name in rep.refusal
    text = str(rep)
    assert "usable with --repair" in text and rep.repaired_summary in text


def test_strict_load_reports_triangulated_polygons(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    with pytest.warns(jghks.RepairWarning, match="triangulated 1 polygons"):
        m = jghks.load_mesh(p)
    assert m.n_faces == 2 and m.repairs == (
        "triangulated 1 polygons (faces with more than three corners; fan triangulation by "
        "trimesh)",)


def test_check_mesh_inputs():
    good = jghks.load_mesh(SPHERE)
    rep = jghks.check_mesh(good)
    assert rep.ok and rep.problems == [] and rep.genus == 0 and rep.betti1 == 0
    assert rep.boundary_loops == 0 and rep.components == 1 and rep.nonpositive_star0 == 0
    assert "usable as it is" in str(rep)
    v, f = octahedron()
    f = f.copy()
    f[0, 0] = 17
    rep = jghks.check_mesh((v, f))
    assert rep.out_of_range_faces == 1 and rep.repairable is False
    assert "face indices outside [0, 5]" in rep.repair_refusal
    with pytest.raises(ValueError, match="check_mesh takes"):
        jghks.check_mesh(42)


def test_check_counts_obtuse_star_and_non_delaunay():
    # a flat rhombus split along its long diagonal: both opposite angles are 157 degrees, and
    # at the two acute corners the circumcentre lies outside: negative dual area
    h = 0.1
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, h, 0], [0.5, -h, 0]])
    f = np.array([[0, 1, 2], [1, 0, 3]])
    rep = jghks.check_mesh((v, f))
    assert rep.ok and rep.non_delaunay_share == 1.0
    assert rep.nonpositive_star0 == 2  # the two acute corners' circumcentric areas
    # the same rhombus split along its short diagonal is Delaunay
    rep = jghks.check_mesh((v, np.array([[2, 3, 1], [3, 2, 0]])))
    assert rep.non_delaunay_share == 0.0


def test_cut_separates_three_sheets_on_one_edge():
    """Three sheets through one edge, two of them also joined around one end: the cut keeps
    that pair together at that end and every new edge has at most two faces (at a vertex, the
    faces joined through two-face edges form a path or cycle of the link, which holds at most
    two faces of any one edge)."""
    v = np.array([[0.0, 0, 0], [0, 0, 1], [1, 0, 0.5], [-1, 0.2, 0.5], [0, -1, 0.5],
                  [0.2, 1, 0]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [0, 2, 5], [0, 5, 3]])  # A, B, C, A-B ring
    with pytest.raises(ValueError, match=r"\b1\b non-manifold edges"):
        jghks.Mesh.from_arrays(v, f)
    m, lines = repaired(v, f)
    assert m.n_faces == 5 and int(m.edge_face_count.max()) == 2
    # C comes off as its own triangle; A, B and the two ring faces stay one piece
    assert m.n_components == 2
    assert sorted(np.bincount(m.vertex_components[m.faces[:, 0]])) == [1, 4]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.integers(4, 9), st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8),
                                             st.integers(0, 8)), min_size=1, max_size=14),
       st.integers(0, 2**16))
def test_repair_of_random_face_soups(n_verts, triples, seed):
    """Any soup of triangles on a few points: repair either returns a mesh that passes the
    validator, maps back to the input positions and keeps no more faces than it was given, or
    refuses with a ValueError; nothing else."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n_verts, 3))
    f = np.array(triples) % n_verts
    try:
        m = jghks.repair_arrays(v, f, report=lambda s: None)
    except ValueError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    again = jghks.Mesh.from_arrays(m.verts, m.faces)  # validates
    assert again.n_faces == m.n_faces <= len(f)
    np.testing.assert_array_equal(m.verts, v[m.vertex_map])
    # every kept face is an input face (up to orientation), through the maps
    kept = m.vertex_map[m.faces]
    merged = np.unique(v, axis=0, return_inverse=True)[1].reshape(-1)  # exact duplicates
    src = np.sort(f[m.face_map], axis=1)
    np.testing.assert_array_equal(np.sort(merged[kept], axis=1), np.sort(merged[src], axis=1))
