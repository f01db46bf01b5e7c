"""Tests for jghks.mesh: combinatorics, geometry, topology, loading, refusals, immutability.

Expectations are computed independently of jghks.mesh: closed forms, hand-written tables,
brute-force Python references, and the mesh files parsed by hand.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from jghks.mesh import Mesh, load_mesh
from jghks.mesh.shapes import icosphere, square, torus
from helpers import octahedron, ref_edge_face_count

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path(
    os.environ.get("JGHKS_SHARED") or Path(__file__).resolve().parents[2].parent / "shared"
)
MESHES = SHARED / "meshes"


def _need_shared() -> Path:
    if not MESHES.is_dir():
        pytest.skip(f"shared meshes not found at {MESHES} (set JGHKS_SHARED)")
    return MESHES


# ====================================================================== hand-built meshes
SQ3 = math.sqrt(3.0)


def one_triangle():
    # Vertex numbering deliberately not in corner order: corners (2, 0, 1), counter-clockwise.
    verts = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    faces = np.array([[2, 0, 1]])
    return verts, faces


def two_triangles():
    # Unit square (0,0) (1,0) (1,1) (0,1), split along the diagonal 0-2, both counter-clockwise.
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return verts, faces


def tetrahedron():
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward normals
    return verts, faces


def octant_normals():
    return np.array(list(itertools.product((1, -1), repeat=3)), float) / SQ3


TINY = {
    "triangle": one_triangle,
    "two_triangles": two_triangles,
    "tetrahedron": tetrahedron,
    "octahedron": octahedron,
}


def moebius(n=12, w=0.3):
    """A Moebius strip: 2n vertices, 2n faces, one twist (non-orientable)."""
    u = 2 * np.pi * np.arange(n) / n

    def p(s):
        r = 1 + s * w * np.cos(u / 2)
        return np.stack([r * np.cos(u), r * np.sin(u), s * w * np.sin(u / 2)], axis=1)

    verts = np.concatenate([p(-1.0), p(1.0)])  # bottom b_i = i, top t_i = n + i
    b, t = np.arange(n), n + np.arange(n)
    faces = []
    for i in range(n):
        if i < n - 1:
            bn, tn = b[i + 1], t[i + 1]
        else:  # after a full turn the bottom edge continues as the top one: the twist
            bn, tn = t[0], b[0]
        faces += [[b[i], bn, tn], [b[i], tn, t[i]]]
    return verts, np.array(faces)


def annulus(n=12, w=0.3):
    """The same strip without the twist: an annulus (orientable, two boundary loops)."""
    u = 2 * np.pi * np.arange(n) / n
    verts = np.concatenate(
        [np.stack([(1 + s * w) * np.cos(u), (1 + s * w) * np.sin(u), 0 * u], 1) for s in (-1, 1)]
    )
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
    return verts, np.array(faces)


# ====================================================================== brute-force references
def ref_edges(faces):
    return sorted({tuple(sorted((int(f[j]), int(f[(j + 1) % 3])))) for f in faces for j in range(3)})


def ref_interior_edges_of_face(faces, fi):
    count = ref_edge_face_count(faces)
    f = faces[fi]
    return sum(count[tuple(sorted((int(f[j]), int(f[(j + 1) % 3]))))] == 2 for j in range(3))


def directed_halfedges(faces):
    return {(int(f[j]), int(f[(j + 1) % 3])) for f in faces for j in range(3)}


def cyclic_equal(loop, expected):
    loop, expected = list(loop), list(expected)
    if len(loop) != len(expected):
        return False
    return any(loop[k:] + loop[:k] == expected for k in range(len(loop)))


def signed_area_xy(points):
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def concat(*meshes, offsets=None):
    verts, faces, n = [], [], 0
    for k, (v, f) in enumerate(meshes):
        shift = np.zeros(3) if offsets is None else np.asarray(offsets[k], float)
        verts.append(np.asarray(v) + shift)
        faces.append(np.asarray(f) + n)
        n += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def arrays(m: Mesh):
    return np.array(m.verts), np.array(m.faces)


def compact(verts, faces):
    """Drop unreferenced vertices and renumber faces (independent of jghks)."""
    used = np.unique(faces)
    remap = -np.ones(len(verts), np.int64)
    remap[used] = np.arange(len(used))
    return verts[used], remap[faces]


# ====================================================================== 1. combinatorics
@pytest.mark.parametrize("name", list(TINY))
def test_edges_sorted_low_to_high_and_match_reference(name):
    v, f = TINY[name]()
    m = Mesh.from_arrays(v, f)
    assert m.edges.dtype.kind == "i"
    assert m.edges.tolist() == [list(e) for e in ref_edges(f)]
    assert np.all(m.edges[:, 0] < m.edges[:, 1])


@pytest.mark.parametrize("name", list(TINY))
def test_face_edges_and_signs_against_definition(name):
    v, f = TINY[name]()
    m = Mesh.from_arrays(v, f)
    assert m.face_edges.shape == (len(f), 3) and m.face_signs.shape == (len(f), 3)
    for fi in range(len(f)):
        for j in range(3):
            a, b = int(f[fi, j]), int(f[fi, (j + 1) % 3])
            e = m.edges[m.face_edges[fi, j]].tolist()
            assert sorted(e) == sorted([a, b])
            assert m.face_signs[fi, j] == (1 if e == [a, b] else -1)
    assert set(np.unique(m.face_signs).tolist()) <= {-1, 1}


def test_one_triangle_hand_values():
    v, f = one_triangle()
    m = Mesh.from_arrays(v, f)
    assert m.edges.tolist() == [[0, 1], [0, 2], [1, 2]]
    # corners (2, 0, 1): edges 2-0, 0-1, 1-2
    assert m.face_edges.tolist() == [[1, 0, 2]]
    assert m.face_signs.tolist() == [[-1, 1, 1]]
    assert m.boundary_edges.tolist() == [0, 1, 2]
    assert m.is_boundary_edge.tolist() == [True, True, True]
    assert m.boundary_vertices.tolist() == [0, 1, 2]
    assert m.is_boundary_vertex.tolist() == [True, True, True]
    assert len(m.boundary_loops) == 1 and cyclic_equal(m.boundary_loops[0], [2, 0, 1])
    np.testing.assert_allclose(m.areas, [0.5])
    np.testing.assert_allclose(m.face_normals, [[0, 0, 1]])
    np.testing.assert_allclose(m.face_normals_scaled, [[0, 0, 1]])
    # corner 2 sits at the right angle; corners 0 and 1 at 45 degrees
    np.testing.assert_allclose(m.cotangents, [[0.0, 1.0, 1.0]], atol=1e-15)
    assert (m.n_verts, m.n_edges, m.n_faces) == (3, 3, 1)


def test_two_triangles_hand_values():
    v, f = two_triangles()
    m = Mesh.from_arrays(v, f)
    assert m.edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    assert m.face_edges.tolist() == [[0, 3, 1], [1, 4, 2]]
    assert m.face_signs.tolist() == [[1, 1, -1], [1, 1, -1]]
    # the shared diagonal 0-2 has opposite signs in the two faces
    assert m.boundary_edges.tolist() == [0, 2, 3, 4]
    assert m.is_boundary_edge.tolist() == [True, False, True, True, True]
    assert m.boundary_vertices.tolist() == [0, 1, 2, 3]
    assert len(m.boundary_loops) == 1
    assert cyclic_equal(m.boundary_loops[0], [0, 1, 2, 3])  # counter-clockwise: surface on left
    np.testing.assert_allclose(m.areas, [0.5, 0.5])
    assert m.total_area == pytest.approx(1.0)
    np.testing.assert_allclose(m.face_normals, [[0, 0, 1], [0, 0, 1]])
    np.testing.assert_allclose(m.cotangents, [[1, 0, 1], [1, 1, 0]], atol=1e-15)
    assert (m.euler_characteristic, m.n_boundary_loops, m.genus, m.betti1) == (1, 1, 0, 0)


def test_reversed_faces_reverse_loop_and_flip_signs():
    v, f = two_triangles()
    m = Mesh.from_arrays(v, f[:, ::-1])
    assert cyclic_equal(m.boundary_loops[0], [3, 2, 1, 0])
    np.testing.assert_allclose(m.face_normals, [[0, 0, -1], [0, 0, -1]])
    assert m.edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]


def test_tetrahedron_hand_values():
    v, f = tetrahedron()
    m = Mesh.from_arrays(v, f)
    assert m.edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
    assert m.is_closed and m.boundary_edges.size == 0 and m.boundary_vertices.size == 0
    assert m.boundary_loops == () and not m.is_boundary_vertex.any()
    np.testing.assert_allclose(m.areas, [0.5, 0.5, 0.5, SQ3 / 2])
    np.testing.assert_allclose(
        m.face_normals, [[0, 0, -1], [0, -1, 0], [-1, 0, 0], np.ones(3) / SQ3], atol=1e-15
    )
    # right isoceles faces: right angle at vertex 0 (corner 0), 45 degrees elsewhere
    np.testing.assert_allclose(m.cotangents[:3], [[0, 1, 1]] * 3, atol=1e-15)
    np.testing.assert_allclose(m.cotangents[3], [1 / SQ3] * 3)
    # every interior edge is traversed once each way
    for e in ref_edges(f):
        assert (e in directed_halfedges(f)) and (e[::-1] in directed_halfedges(f))
    assert (m.n_verts, m.n_edges, m.n_faces, m.euler_characteristic) == (4, 6, 4, 2)


def test_octahedron_hand_values():
    v, f = octahedron()
    m = Mesh.from_arrays(v, f)
    assert (m.n_verts, m.n_edges, m.n_faces) == (6, 12, 8)
    assert m.edges.tolist() == [[a, b] for a, b in ref_edges(f)]
    # +x/-x, +y/-y, +z/-z are never joined
    assert not {(0, 1), (2, 3), (4, 5)} & {tuple(e) for e in m.edges.tolist()}
    np.testing.assert_allclose(m.face_normals, octant_normals(), atol=1e-15)
    np.testing.assert_allclose(m.areas, [SQ3 / 2] * 8)
    np.testing.assert_allclose(m.cotangents, np.full((8, 3), 1 / SQ3))
    assert m.is_closed and m.genus == 0 and m.euler_characteristic == 2


@pytest.mark.parametrize(
    "tri, cots, area",
    [
        ([[0, 0, 0], [1, 0, 0], [0.5, SQ3 / 2, 0]], [1 / SQ3] * 3, SQ3 / 4),  # equilateral
        ([[0, 0, 0], [4, 0, 0], [0, 3, 0]], [0.0, 4 / 3, 3 / 4], 6.0),  # 3-4-5
        ([[0, 0, 0], [2, 0, 0], [1, 0.5, 0]], [2.0, 2.0, -0.75], 0.5),  # obtuse apex
        ([[0, 0, 0], [0, 0, 2], [0, 2, 0]], [0.0, 1.0, 1.0], 2.0),  # right isoceles, tilted
        ([[1e-7, 0, 0], [0, 1e-7, 0], [0, 0, 1e-7]], [1 / SQ3] * 3, SQ3 / 2 * 1e-14),
    ],
)
def test_cotangents_and_area_closed_forms(tri, cots, area):
    m = Mesh.from_arrays(np.array(tri, float), [[0, 1, 2]])
    np.testing.assert_allclose(m.cotangents[0], cots, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(m.areas[0], area, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(m.face_normals[0]), 1.0)


@pytest.mark.parametrize("seed", range(4))
def test_random_triangle_geometry(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(3, 3))
    m = Mesh.from_arrays(p, [[0, 1, 2]])
    a, b, c = (np.linalg.norm(p[(j + 1) % 3] - p[(j + 2) % 3]) for j in range(3))  # opposite
    s = (a + b + c) / 2
    heron = math.sqrt(s * (s - a) * (s - b) * (s - c))
    assert m.areas[0] == pytest.approx(heron, rel=1e-10)
    angles = [
        math.acos(np.clip((y * y + z * z - x * x) / (2 * y * z), -1, 1))
        for x, y, z in [(a, b, c), (b, c, a), (c, a, b)]
    ]
    np.testing.assert_allclose(m.cotangents[0], [1 / math.tan(t) for t in angles], rtol=1e-9)
    n = m.face_normals[0]
    assert abs(n @ (p[1] - p[0])) < 1e-12 and abs(n @ (p[2] - p[0])) < 1e-12
    assert np.linalg.det(np.stack([p[1] - p[0], p[2] - p[0], n])) > 0  # right-hand rule
    # barycentric gradients: grad phi_i . (x_j - x_0) = delta_ij - delta_i0, tangent to face
    g = m.grad_barycentric[0]
    for i in range(3):
        for j in range(3):
            assert g[i] @ (p[j] - p[0]) == pytest.approx(float(i == j) - float(i == 0), abs=1e-9)
        assert abs(g[i] @ n) < 1e-10


def test_icosphere_normals_point_outward():
    m = icosphere(1)
    centroids = m.verts[m.faces].mean(axis=1)
    assert np.all(np.sum(m.face_normals * centroids, axis=1) > 0)


def _check_loops_against_faces(m, faces):
    """Loops: directed like the faces, through boundary edges only, partitioning them."""
    he = directed_halfedges(faces)
    count = ref_edge_face_count(faces)
    bnd = {e for e, c in count.items() if c == 1}
    seen = []
    for loop in m.boundary_loops:
        loop = loop.tolist()
        assert len(loop) >= 3 and len(set(loop)) == len(loop)
        for a, b in zip(loop, loop[1:] + loop[:1]):
            assert (a, b) in he  # same direction as the face: the surface is on the left
            assert tuple(sorted((a, b))) in bnd
            seen.append(tuple(sorted((a, b))))
    assert sorted(seen) == sorted(bnd)
    assert sorted(set(v for e in bnd for v in e)) == m.boundary_vertices.tolist()


@pytest.mark.parametrize("n", [2, 3, 5])
def test_square_boundary_loop_counterclockwise(n):
    m = square(n)
    _check_loops_against_faces(m, np.array(m.faces))
    assert len(m.boundary_loops) == 1
    loop = m.boundary_loops[0]
    assert len(loop) == 4 * (n - 1)
    assert signed_area_xy(m.verts[loop]) == pytest.approx(1.0)  # CCW, encloses the square
    on_side = np.isclose(m.verts[:, 0] % 1.0, 0) | np.isclose(m.verts[:, 1] % 1.0, 0)
    assert m.is_boundary_vertex.tolist() == on_side.tolist()


# ====================================================================== 2. topology
def square_with_hole(n=6):
    """square(n) minus the faces of the cell(s) whose centroids lie in the middle fifth."""
    v, f = arrays(square(n))
    c = v[f].mean(axis=1)
    keep = ~np.all((c[:, :2] > 0.4) & (c[:, :2] < 0.6), axis=1)
    return compact(v, f[keep])


@pytest.mark.parametrize(
    "build, V, E, F, chi, genus, loops, comps, beta1",
    [
        (lambda: arrays(square(2)), 4, 5, 2, 1, 0, 1, 1, 0),
        (lambda: arrays(square(7)), 49, 2 * 7 * 6 + 36, 72, 1, 0, 1, 1, 0),
        (lambda: arrays(icosphere(0)), 12, 30, 20, 2, 0, 0, 1, 0),
        (lambda: arrays(icosphere(2)), 162, 480, 320, 2, 0, 0, 1, 0),
        (lambda: arrays(torus(8, 5)), 40, 120, 80, 0, 1, 0, 1, 2),
        (lambda: arrays(torus(12, 7)), 84, 252, 168, 0, 1, 0, 1, 2),
        (tetrahedron, 4, 6, 4, 2, 0, 0, 1, 0),
        (octahedron, 6, 12, 8, 2, 0, 0, 1, 0),
        (one_triangle, 3, 3, 1, 1, 0, 1, 1, 0),
        (square_with_hole, 36, 84, 48, 0, 0, 2, 1, 1),
        (annulus, 24, 48, 24, 0, 0, 2, 1, 1),
        # two components: everything per component, then summed
        (lambda: concat(arrays(square(3)), arrays(torus(8, 5)), offsets=[0, [5, 0, 0]]),
         49, 16 + 120, 8 + 80, 1, 1, 1, 2, 2),
        (lambda: concat(arrays(torus(8, 5)), arrays(torus(6, 5)), offsets=[0, [5, 0, 0]]),
         70, 210, 140, 0, 2, 0, 2, 4),
        (lambda: concat(arrays(square(3)), arrays(square(4)), offsets=[0, [3, 0, 0]]),
         25, 16 + 33, 8 + 18, 2, 0, 2, 2, 0),
        (lambda: concat(arrays(icosphere(0)), arrays(square(3)), offsets=[0, [3, 0, 0]]),
         21, 46, 28, 3, 0, 1, 2, 0),
        (lambda: concat(square_with_hole(), arrays(torus(6, 5)), offsets=[0, [4, 0, 0]]),
         66, 174, 108, 0, 1, 2, 2, 3),
    ],
    ids=["square2", "square7", "ico0", "ico2", "torus8x5", "torus12x7", "tetra", "octa",
         "triangle", "square_hole", "annulus", "square+torus", "torus+torus", "square+square",
         "sphere+square", "holed+torus"],
)
def test_topology(build, V, E, F, chi, genus, loops, comps, beta1):
    v, f = build()
    m = Mesh.from_arrays(v, f)
    assert (m.n_verts, m.n_edges, m.n_faces) == (V, E, F)
    assert m.euler_characteristic == V - E + F == chi
    assert m.genus == genus
    assert m.n_boundary_loops == loops
    assert m.n_components == comps
    assert m.betti1 == beta1
    assert m.is_closed == (loops == 0)
    _check_loops_against_faces(m, f)


def test_vertex_components_labels():
    v, f = concat(arrays(torus(6, 5)), arrays(square(3)), arrays(icosphere(0)),
                  offsets=[0, [4, 0, 0], [8, 0, 0]])
    m = Mesh.from_arrays(v, f)
    c = m.vertex_components
    assert c.shape == (30 + 9 + 12,)
    blocks = [c[:30], c[30:39], c[39:]]
    assert all(len(set(b.tolist())) == 1 for b in blocks)
    assert sorted(b[0] for b in blocks) == [0, 1, 2]


def test_square_with_hole_loop_orientation():
    v, f = square_with_hole()
    m = Mesh.from_arrays(v, f)
    areas = sorted(signed_area_xy(m.verts[loop]) for loop in m.boundary_loops)
    # the hole is walked clockwise (surface on the left), the outer boundary counter-clockwise
    assert areas == pytest.approx([-0.04, 1.0])
    assert sorted(len(loop) for loop in m.boundary_loops) == [4, 20]


# ====================================================================== 3. loader
def parse_obj(path):
    verts, faces = [], []
    with open(path) as fh:
        for line in fh:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                verts.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                faces.append([int(p.split("/")[0]) - 1 for p in parts[1:]])
    return np.array(verts), np.array(faces)


def parse_off(path):
    with open(path) as fh:
        tokens = [ln.split() for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    assert tokens[0] == ["OFF"]
    nv, nf = int(tokens[1][0]), int(tokens[1][1])
    verts = np.array([[float(x) for x in t[:3]] for t in tokens[2:2 + nv]])
    faces = np.array([[int(x) for x in t[1:4]] for t in tokens[2 + nv:2 + nv + nf]])
    assert all(int(t[0]) == 3 for t in tokens[2 + nv:2 + nv + nf])
    return verts, faces


def parse(path):
    return parse_off(path) if str(path).endswith(".off") else parse_obj(path)


@functools.lru_cache(maxsize=None)
def _load_cached(path: str) -> Mesh:
    return load_mesh(path)


def _check_file_order(m: Mesh, path):
    v, f = parse(path)
    used = np.unique(f)
    assert len(used) == len(v), "test assumes every vertex of the file is referenced"
    assert m.verts.shape == v.shape
    np.testing.assert_allclose(m.verts, v, rtol=0, atol=1e-12)
    assert np.array_equal(m.faces, f)  # same order, same orientation


@pytest.mark.parametrize(
    "fname, V, F, loops, genus",
    [("sphere.obj", 642, 1280, 0, 0), ("torus.obj", 2304, 4608, 0, 1),
     ("cube_no_bottom.obj", 25, 40, 1, 0)],
)
def test_load_test_data(fname, V, F, loops, genus):
    m = load_mesh(DATA / fname)
    assert (m.n_verts, m.n_faces, m.n_boundary_loops, m.genus) == (V, F, loops, genus)
    assert m.n_components == 1
    assert m.name == fname
    assert m.verts.dtype == np.float64 and m.faces.dtype == np.int64
    _check_file_order(m, DATA / fname)


def test_load_cube_no_bottom_boundary_is_missing_face():
    m = load_mesh(DATA / "cube_no_bottom.obj")
    bv = m.verts[m.boundary_vertices]
    # the boundary is the rim of one missing square face of the cube [-1, 1]^3
    axis = [k for k in range(3) if np.ptp(bv[:, k]) == 0]
    assert len(axis) == 1 and abs(bv[0, axis[0]]) == 1.0
    assert len(m.boundary_loops[0]) == 8


def test_load_accepts_str_path_and_uppercase_extension(tmp_path):
    p = tmp_path / "SPHERE.OBJ"
    p.write_bytes((DATA / "sphere.obj").read_bytes())
    m = load_mesh(str(p))
    assert m.n_verts == 642 and m.name == "SPHERE.OBJ"


def test_load_obj_quads_are_triangulated(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    m = load_mesh(p)
    assert (m.n_verts, m.n_faces, m.n_edges, m.n_boundary_loops) == (4, 2, 5, 1)
    assert m.total_area == pytest.approx(1.0)
    np.testing.assert_allclose(m.face_normals, [[0, 0, 1], [0, 0, 1]])  # winding kept


@pytest.mark.parametrize("ext", ["off", "ply"])
@pytest.mark.parametrize("shape", ["torus", "square"])
def test_roundtrip_off_ply_keeps_order(tmp_path, ext, shape):
    import trimesh

    ref = torus(9, 6) if shape == "torus" else square(4, jitter=0.2)
    p = tmp_path / f"m.{ext}"
    trimesh.Trimesh(np.array(ref.verts), np.array(ref.faces), process=False).export(p)
    m = load_mesh(p)
    assert m.name == f"m.{ext}"
    np.testing.assert_allclose(m.verts, ref.verts, rtol=0, atol=1e-6)
    assert np.array_equal(m.faces, ref.faces)
    assert (m.genus, m.n_boundary_loops) == ((1, 0) if shape == "torus" else (0, 1))


@pytest.mark.parametrize("shape", ["icosphere", "torus"])
def test_roundtrip_stl_merges_vertices(tmp_path, shape):
    import trimesh

    ref = icosphere(2) if shape == "icosphere" else torus(9, 6)
    p = tmp_path / "m.stl"
    trimesh.Trimesh(np.array(ref.verts), np.array(ref.faces), process=False).export(p)
    m = load_mesh(p)
    assert (m.n_verts, m.n_faces, m.n_edges) == (ref.n_verts, ref.n_faces, ref.n_edges)
    assert m.is_closed and m.n_boundary_loops == 0
    assert m.genus == (0 if shape == "icosphere" else 1)
    # same triangles, same corner order (orientation), up to float32 storage
    np.testing.assert_allclose(m.verts[m.faces], ref.verts[ref.faces], atol=1e-6)


def test_load_unsupported_extension(tmp_path):
    p = tmp_path / "mesh.xyz"
    p.write_text("v 0 0 0\n")
    with pytest.raises(ValueError, match=r"(?i)unsupported"):
        load_mesh(p)


@pytest.mark.parametrize("fname", ["missing.obj", "missing.off", "missing.stl"])
def test_load_missing_file(tmp_path, fname):
    with pytest.raises(ValueError, match=r"(?i)no such file"):
        load_mesh(tmp_path / fname)


@pytest.mark.parametrize(
    "fname, text",
    [("empty.obj", ""), ("points.obj", "v 0 0 0\nv 1 0 0\n"), ("junk.off", "garbage\n"),
     ("junk.ply", "garbage"), ("junk.stl", "garbage")],
)
def test_load_unreadable_or_empty_file_is_valueerror(tmp_path, fname, text):
    p = tmp_path / fname
    p.write_text(text)
    with pytest.raises(ValueError):
        load_mesh(p)


@pytest.mark.slow
def test_load_spot_no_seam_split():
    path = _need_shared() / "closed" / "spot.obj"
    m = _load_cached(str(path))
    assert m.n_verts == 11533 and m.n_faces == 23062
    assert m.n_boundary_loops == 0 and m.is_closed and m.genus == 0
    _check_file_order(m, path)


@pytest.mark.slow
def test_load_bob_genus_one():
    path = _need_shared() / "closed" / "bob_tri.obj"
    m = _load_cached(str(path))
    assert (m.n_verts, m.genus, m.n_boundary_loops, m.betti1) == (5344, 1, 0, 2)


@pytest.mark.slow
def test_load_plane_holes_27_loops():
    path = _need_shared() / "boundary" / "plane_holes.obj"
    m = _load_cached(str(path))
    assert m.n_boundary_loops == 27
    assert (m.genus, m.betti1) == (0, 26)
    _check_loops_against_faces(m, np.array(m.faces))


# README table of /work/shared/meshes: file, V, F, boundary loops, components, genus
README_TABLE = [
    ("closed/armadillo.obj", 14587, 29170, 0, 1, 0),
    ("closed/bob_tri.obj", 5344, 10688, 0, 1, 1),
    ("closed/boot.obj", 19931, 39906, 0, 1, 12),
    ("closed/fertility.off", 4494, 9000, 0, 1, 4),
    ("closed/fish.obj", 10786, 21568, 0, 1, 0),
    ("closed/koala_low_resolution.obj", 3560, 7116, 0, 1, 0),
    ("closed/nefertiti-lowres.obj", 35002, 70000, 0, 1, 0),
    ("closed/rocker-arm.obj", 10044, 20088, 0, 1, 1),
    ("closed/skull_low_resolution.obj", 5154, 10312, 0, 1, 2),
    ("closed/sphere.obj", 642, 1280, 0, 1, 0),
    ("closed/spot.obj", 11533, 23062, 0, 1, 0),
    ("closed/spot_low_resolution.obj", 829, 1654, 0, 1, 0),
    ("closed/torus.obj", 2304, 4608, 0, 1, 1),
    ("boundary/camelhead.off", 11381, 22704, 1, 1, 0),
    ("boundary/circle.obj", 5201, 10240, 1, 1, 0),
    ("boundary/cube_no_bottom.obj", 25, 40, 1, 1, 0),
    ("boundary/demosthenes-low-res.obj", 8394, 16719, 1, 1, 0),
    ("boundary/face.obj", 25905, 51712, 1, 1, 0),
    ("boundary/hand_lowres.obj", 810, 1602, 1, 1, 0),
    ("boundary/mountain.obj", 25600, 50562, 1, 1, 0),
    ("boundary/plane_holes.obj", 8519, 16747, 27, 1, 0),
]

# defects/: file -> regex that the refusal must match (the defect and its count). Where the
# README lists several defects, the loader may report whichever it checks first.
DEFECTS = {
    "beetle.obj": r"(?i)\b47\b.*non-manifold edge",
    "cow.obj": r"(?i)\b1\b.*(non-manifold|pinched) vert",
    "lionstatue.obj": r"(?i)orient.*\b4\b|\b4\b.*orient",
    "ogre.obj": r"(?i)\b4\b.*(zero.area|degenerate)|\b6\b.*(non-manifold|pinched) vert",
    "stanford-bunny.obj": r"(?i)\b1113\b.*(unreferenced|referenced by no face)",
    "suzanne.obj": r"(?i)\b1\b.*non-manifold edge",
    # The README says 76 pinched vertices; a brute-force fan count (union of the faces at a
    # vertex through shared edges) gives 38 vertices with more than one fan (85 fans in all).
    "teapot.obj": r"(?i)\b38\b.*(non-manifold|pinched) vert",
    "truck.obj": r"(?i)\b54\b.*non-manifold edge",
}


@pytest.mark.slow
def test_shared_listing_matches_table():
    root = _need_shared()
    for sub in ("closed", "boundary"):
        on_disk = {f"{sub}/{p.name}" for p in (root / sub).iterdir() if p.is_file()}
        assert on_disk == {row[0] for row in README_TABLE if row[0].startswith(sub)}
    assert {p.name for p in (root / "defects").iterdir() if p.is_file()} == set(DEFECTS)


@pytest.mark.slow
@pytest.mark.parametrize("rel, V, F, loops, comps, genus", README_TABLE,
                         ids=[r[0] for r in README_TABLE])
def test_shared_good_meshes_match_readme(rel, V, F, loops, comps, genus):
    path = _need_shared() / rel
    m = _load_cached(str(path))
    assert (m.n_verts, m.n_faces, m.n_boundary_loops, m.n_components, m.genus) == (
        V, F, loops, comps, genus)
    assert m.betti1 == 2 * genus + max(loops - 1, 0)
    _check_file_order(m, path)


@pytest.mark.slow
@pytest.mark.parametrize("fname", sorted(DEFECTS))
def test_shared_defects_refused(fname):
    path = _need_shared() / "defects" / fname
    try:
        load_mesh(path)
    except ValueError as exc:
        msg = str(exc)
    except Exception as exc:  # pragma: no cover - a failure mode under test
        pytest.fail(f"{fname}: raised {type(exc).__name__}, not ValueError: {exc}")
    else:
        pytest.fail(f"{fname}: loaded, but the README lists defects")
    assert fname in msg
    assert re.search(DEFECTS[fname], msg), msg


# ====================================================================== 4. refusals
def test_nan_vertex():
    v, f = octahedron()
    v[[1, 3], 2] = np.nan
    with pytest.raises(ValueError, match=r"(?i)\b2\b.*\bnan\b"):
        Mesh.from_arrays(v, f, name="bad")


@pytest.mark.parametrize("value", [np.inf, -np.inf])
def test_inf_vertex(value):
    v, f = octahedron()
    v[4, 0] = value
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*infinite"):
        Mesh.from_arrays(v, f, name="bad")


@pytest.mark.parametrize("bad", [6, 17, -1])
def test_face_index_out_of_range(bad):
    v, f = octahedron()
    f = f.copy()
    f[2, 1] = bad
    with pytest.raises(ValueError, match=rf"(?i)face ind.*\[0, 5\].*{bad}"):
        Mesh.from_arrays(v, f, name="bad")


def test_face_index_out_of_range_message_counts_faces():
    v, f = octahedron()
    f = f.copy()
    f[2, 1], f[6, 0] = 10, 11  # two faces, two bad indices
    with pytest.raises(ValueError, match=r"\b2\b"):
        Mesh.from_arrays(v, f, name="bad")


def test_face_repeating_vertex():
    v, f = octahedron()
    f = f.copy()
    f[0] = [f[0, 0], f[0, 1], f[0, 1]]
    f[5] = [f[5, 2], f[5, 1], f[5, 2]]
    with pytest.raises(ValueError, match=r"(?i)\b2\b.*repeat"):
        Mesh.from_arrays(v, f, name="bad")


@pytest.mark.parametrize("extra", [1, 3])
def test_unreferenced_vertex(extra):
    v, f = octahedron()
    v = np.concatenate([v, np.full((extra, 3), 5.0)])
    with pytest.raises(ValueError, match=rf"(?i)\b{extra}\b.*(unreferenced|referenced by no)"):
        Mesh.from_arrays(v, f, name="bad")


def test_unreferenced_vertex_in_the_middle():
    v, f = tetrahedron()
    v = np.insert(v, 2, [9.0, 9.0, 9.0], axis=0)
    f = np.where(f >= 2, f + 1, f)
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*(unreferenced|referenced by no)"):
        Mesh.from_arrays(v, f, name="bad")


def test_zero_area_collinear_face():
    # 3 is the midpoint of 0-1; face (0, 1, 3) is collinear, the rest is a valid disk
    v = np.array([[0.0, 0, 0], [2, 0, 0], [1, 1, 0], [1, 0, 0]])
    f = np.array([[0, 3, 2], [3, 1, 2], [0, 1, 3]])
    Mesh.from_arrays(v, f[:2])  # control: without the collinear face it loads
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*zero.area"):
        Mesh.from_arrays(v, f, name="bad")


def test_zero_area_counts_every_collinear_face():
    v, f = arrays(square(3))
    center = np.flatnonzero(np.all(np.isclose(v[:, :2], 0.5), axis=1))
    v[center, 1] = 0.0  # move the centre onto the bottom side
    expected = int(np.sum(np.all(np.isclose(v[f][:, :, 1], 0.0), axis=1)))
    assert expected >= 1
    with pytest.raises(ValueError, match=rf"(?i)\b{expected}\b.*zero.area"):
        Mesh.from_arrays(v, f, name="bad")


def test_zero_area_coincident_corners():
    v, f = tetrahedron()
    v = np.concatenate([v, v[[1]]])  # vertex 4 sits exactly on vertex 1
    f = np.concatenate([f, [[1, 2, 4]]])
    with pytest.raises(ValueError, match=r"(?i)zero.area"):
        Mesh.from_arrays(v, f, name="bad")


def test_thin_but_valid_triangle_is_accepted():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1e-6, 0]])
    m = Mesh.from_arrays(v, [[0, 1, 2]])
    assert m.areas[0] == pytest.approx(0.5e-6)


def test_non_manifold_edge_three_faces():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*non-manifold edge"):
        Mesh.from_arrays(v, f, name="bad")


def test_non_manifold_edges_duplicate_face():
    v, f = arrays(icosphere(1))
    f = np.concatenate([f, f[[7]]])  # all three edges of face 7 now have three faces
    with pytest.raises(ValueError, match=r"(?i)\b3\b.*non-manifold edge"):
        Mesh.from_arrays(v, f, name="bad")


def _two_tetrahedra_sharing_a_vertex():
    v, f = tetrahedron()
    v2 = np.concatenate([v, -v[1:]])  # mirror image through vertex 0
    fb = np.where(f == 0, 0, f + 3)[:, ::-1]  # mirrored, so reverse to stay outward
    return v2, np.concatenate([f, fb])


def _bowtie():
    v = np.array([[0.0, 0, 0], [1, 0.5, 0], [1, -0.5, 0], [-1, 0.5, 0], [-1, -0.5, 0]])
    return v, np.array([[0, 2, 1], [0, 3, 4]])


def _square_corners_glued():
    v, f = arrays(square(4))
    far = int(np.flatnonzero(np.all(np.isclose(v[:, :2], 1.0), axis=1))[0])
    near = int(np.flatnonzero(np.all(np.isclose(v[:, :2], 0.0), axis=1))[0])
    f = np.where(f == far, near, f)
    return compact(v, f)


def _three_fans():
    v, f = tetrahedron()
    parts = [(v, f), (-v, f[:, ::-1]), (v * [1, -1, 1], f[:, ::-1])]
    vs, fs = concat(*parts)
    # glue vertex 0 of the copies (indices 4 and 8) onto vertex 0
    fs = np.where(np.isin(fs, [4, 8]), 0, fs)
    return compact(vs, fs)


@pytest.mark.parametrize(
    "build", [_two_tetrahedra_sharing_a_vertex, _bowtie, _square_corners_glued, _three_fans],
    ids=["two_tetrahedra", "bowtie", "glued_corners", "three_fans"],
)
def test_pinched_vertex(build):
    v, f = build()
    # independent sanity check: no non-manifold edge, every interior edge consistent
    for e, c in ref_edge_face_count(f).items():
        assert c <= 2
    with pytest.raises(ValueError, match=r"(?i)\b1\b.*(non-manifold|pinched) vert"):
        Mesh.from_arrays(v, f, name="bad")


def test_two_pinched_vertices_counted():
    v, f = _two_tetrahedra_sharing_a_vertex()
    v2, f2 = concat((v, f), _bowtie(), offsets=[0, [5, 0, 0]])
    with pytest.raises(ValueError, match=r"(?i)\b2\b.*(non-manifold|pinched) vert"):
        Mesh.from_arrays(v2, f2, name="bad")


@pytest.mark.parametrize("fi", [0, 17, 79])
def test_inconsistent_orientation_icosphere(fi):
    v, f = arrays(icosphere(1))
    f[fi] = f[fi, ::-1]
    with pytest.raises(ValueError, match=r"(?i)inconsistent.*orient.*\b3\b") as info:
        Mesh.from_arrays(v, f, name="bad")
    assert "non-orientable" not in str(info.value)


def test_inconsistent_orientation_with_boundary():
    v, f = arrays(square(3))
    corner = int(np.flatnonzero(np.any(f == 0, axis=1))[0])  # a face at the corner (0, 0)
    expected = ref_interior_edges_of_face(f, corner)
    assert 1 <= expected < 3
    f[corner] = f[corner, ::-1]
    with pytest.raises(ValueError, match=rf"(?i)inconsistent.*orient.*\b{expected}\b"):
        Mesh.from_arrays(v, f, name="bad")


def test_whole_mesh_reversed_is_fine():
    v, f = arrays(torus(8, 5))
    m = Mesh.from_arrays(v, f[:, ::-1])
    assert m.genus == 1 and m.betti1 == 2


def test_non_orientable_moebius():
    v, f = moebius()
    # with this construction exactly one edge (t0-b0) is traversed the same way twice
    same_way = [e for e in ref_edges(f)
                if (e in directed_halfedges(f)) != (e[::-1] in directed_halfedges(f))
                and ref_edge_face_count(f)[e] == 2]
    assert len(same_way) == 1
    with pytest.raises(ValueError, match=r"(?i)non-orientable.*\b1\b") as info:
        Mesh.from_arrays(v, f, name="bad")
    assert "inconsistent" not in str(info.value)
    m = Mesh.from_arrays(*annulus())  # control: the same strip without the twist loads
    assert m.n_boundary_loops == 2


def test_non_orientable_moebius_any_face_flipped():
    v, f = moebius()
    f = f.copy()
    f[3] = f[3, ::-1]  # moving the misorientation around does not make it orientable
    with pytest.raises(ValueError, match=r"(?i)non-orientable"):
        Mesh.from_arrays(v, f, name="bad")


@pytest.mark.parametrize(
    "verts, faces, pattern",
    [
        (np.zeros((3, 2)), [[0, 1, 2]], r"(?i)verts.*shape"),
        (np.zeros(9), [[0, 1, 2]], r"(?i)verts.*shape"),
        (np.zeros((3, 3, 1)), [[0, 1, 2]], r"(?i)verts.*shape"),
        (np.eye(4)[:, :3], [[0, 1, 2, 3]], r"(?i)faces.*shape"),
        (np.eye(3), [0, 1, 2], r"(?i)faces.*shape"),
        (np.eye(3), np.zeros((0, 3), int), r"(?i)no faces"),
        (np.eye(3), [[0, 1.5, 2]], r"(?i)integer"),
    ],
    ids=["verts_v2", "verts_flat", "verts_3d", "quad_faces", "faces_flat", "no_faces",
         "fractional_index"],
)
def test_wrong_shapes_and_types(verts, faces, pattern):
    with pytest.raises(ValueError, match=pattern):
        Mesh.from_arrays(verts, faces, name="bad")


def test_integral_float_faces_accepted():
    v, f = tetrahedron()
    m = Mesh.from_arrays(v, f.astype(float))
    assert m.faces.dtype == np.int64 and np.array_equal(m.faces, f)


def test_refusal_names_the_mesh():
    v, f = octahedron()
    v[0, 0] = np.nan
    with pytest.raises(ValueError, match="my_shape"):
        Mesh.from_arrays(v, f, name="my_shape")


# ====================================================================== 5. immutability
ARRAY_ATTRS = ["verts", "faces", "edges", "face_edges", "face_signs", "areas", "face_normals",
               "face_normals_scaled", "cotangents", "grad_barycentric", "boundary_edges",
               "is_boundary_edge", "boundary_vertices", "is_boundary_vertex",
               "vertex_components"]


@pytest.mark.parametrize("attr", ARRAY_ATTRS)
def test_arrays_read_only(attr):
    m = Mesh.from_arrays(*two_triangles())
    a = getattr(m, attr)
    assert isinstance(a, np.ndarray) and not a.flags.writeable
    with pytest.raises(ValueError):
        a[(0,) * a.ndim] = a[(0,) * a.ndim]


def test_assign_into_verts_raises():
    m = icosphere(0)
    before = np.array(m.verts)
    with pytest.raises(ValueError):
        m.verts[0] = [9.0, 9.0, 9.0]
    with pytest.raises(ValueError):
        m.verts += 1.0
    assert np.array_equal(m.verts, before)


def test_boundary_loops_read_only():
    m = Mesh.from_arrays(*two_triangles())
    assert isinstance(m.boundary_loops, tuple)
    for loop in m.boundary_loops:
        with pytest.raises(ValueError):
            loop[0] = 1


@pytest.mark.parametrize("attr", ["verts", "faces", "name", "areas", "edges"])
def test_attributes_cannot_be_reassigned(attr):
    m = Mesh.from_arrays(*tetrahedron())
    _ = m.areas, m.edges  # cached values exist
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(m, attr, np.zeros(3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        delattr(m, attr)


def test_loaded_mesh_is_read_only():
    m = load_mesh(DATA / "cube_no_bottom.obj")
    with pytest.raises(ValueError):
        m.verts[0, 0] = 0.0
    with pytest.raises(ValueError):
        m.faces[0, 0] = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.faces = m.faces


def test_from_arrays_does_not_freeze_callers_array():
    v, f = tetrahedron()
    Mesh.from_arrays(v, f)
    assert v.flags.writeable


def test_mesh_unaffected_by_later_changes_to_input():
    base = np.array(tetrahedron()[0]).ravel()  # a flat buffer the caller keeps
    m = Mesh.from_arrays(base.reshape(4, 3), tetrahedron()[1])
    area = m.total_area
    base[3:6] = 0.0  # collapse vertex 1 onto vertex 0 through the caller's buffer
    assert np.array_equal(m.verts[1], [1.0, 0.0, 0.0])
    assert m.total_area == area
