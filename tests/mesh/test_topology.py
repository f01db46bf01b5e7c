"""jghks.mesh.topology and .geometry: free functions of faces (and positions) that work on
defective face lists, checked against brute-force references, and the one source of the
counts that Mesh, check_mesh and repair report."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings, strategies as st

import jghks
from jghks.mesh import geometry, shapes, topology
from helpers import ref_edge_face_count


def brute_fans(faces, n_verts):
    """Number of fans per vertex: corners at v joined when their faces share an edge (v, w)
    that has exactly two faces (a union-find over corners)."""
    count = ref_edge_face_count(faces)
    parent = list(range(3 * len(faces)))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    corners = {}
    for fi, f in enumerate(faces):
        for j in range(3):
            corners.setdefault(int(f[j]), []).append(3 * fi + j)
    for v, cs in corners.items():
        for a, b in itertools.combinations(cs, 2):
            fa, fb = faces[a // 3], faces[b // 3]
            shared = (set(map(int, fa)) & set(map(int, fb))) - {v}
            if any(count[tuple(sorted((v, w)))] == 2 for w in shared):
                parent[find(a)] = find(b)
    fans = np.zeros(n_verts, int)
    for v, cs in corners.items():
        fans[v] = len({find(c) for c in cs})
    return fans


soups = st.integers(4, 8).flatmap(lambda n: st.lists(
    st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(0, n - 1)).filter(
        lambda t: len(set(t)) == 3), min_size=1, max_size=12))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(soups)
def test_incidence_and_fans_match_brute_force_on_any_soup(faces):
    faces = np.asarray(faces, np.int64)
    n = int(faces.max()) + 1
    inc = topology.incidence(faces)
    ref = ref_edge_face_count(faces)
    assert {tuple(map(int, e)): int(c) for e, c in zip(inc.edges, inc.face_count)} == ref
    # signs: +1 where the half-edge runs lower -> higher
    for f, (row, srow) in enumerate(zip(inc.face_edges, inc.face_signs)):
        for j in range(3):
            a, b = faces[f, j], faces[f, (j + 1) % 3]
            assert tuple(inc.edges[row[j]]) == (min(a, b), max(a, b))
            assert srow[j] == (1 if a < b else -1)
    fans = brute_fans(faces, n)
    np.testing.assert_array_equal(topology.pinched_vertices(faces, n, inc),
                                  np.flatnonzero(fans > 1))
    label, vert_of_fan = topology.corner_fans(faces, inc)
    np.testing.assert_array_equal(vert_of_fan[label], faces.ravel())


def moebius(n=8):
    top = np.arange(n)
    verts = []
    for i in range(n):
        a = np.pi * 2 * i / n
        for s in (-1, 1):
            w = 0.3 * s
            verts.append([(1 + w * np.cos(a / 2)) * np.cos(a), (1 + w * np.cos(a / 2)) * np.sin(a),
                          w * np.sin(a / 2)])
    faces = []
    for i in top:
        a, b = 2 * i, 2 * i + 1
        c, d = (2 * i + 2) % (2 * n), (2 * i + 3) % (2 * n)
        if i == n - 1:
            c, d = d, c  # the half twist
        faces += [[a, b, d], [a, d, c]]
    return np.asarray(verts), np.asarray(faces)


def test_orientation_on_moebius_and_on_a_flipped_sphere():
    _, faces = moebius()
    inc = topology.incidence(faces)
    assert not topology.is_orientable(inc)
    flip, n_bad = topology.orientation_flips(inc)
    assert n_bad == 1 and not flip.any()
    sphere = shapes.icosphere(1)
    faces = sphere.faces.copy()
    faces[[3, 7, 11]] = faces[[3, 7, 11]][:, ::-1]
    inc = topology.incidence(faces)
    assert topology.misoriented_edges(inc).sum() == 9 and topology.is_orientable(inc)
    flip, n_bad = topology.orientation_flips(inc)
    assert n_bad == 0 and sorted(np.flatnonzero(flip)) == [3, 7, 11]


def test_mesh_check_mesh_and_topology_agree():
    for mesh in (shapes.torus(12, 8), shapes.square(6), shapes.icosphere(2)):
        rep = jghks.check_mesh(mesh)
        assert (rep.genus, rep.betti1, rep.boundary_loops, rep.components) == (
            mesh.genus, mesh.betti1, mesh.n_boundary_loops, mesh.n_components)
        inc = topology.incidence(mesh.faces)
        assert len(topology.boundary_loop_vertices(inc, mesh.n_verts)) == len(mesh.boundary_loops)
        chi, _, _ = topology.component_topology(mesh.faces, inc, mesh.vertex_components)
        assert chi.sum() == mesh.euler_characteristic  # chi = v - e + f


def test_geometry_functions_are_the_mesh_quantities():
    mesh = shapes.square(7, jitter=0.3)
    v, f = mesh.verts, mesh.faces
    np.testing.assert_array_equal(geometry.face_areas(v, f), mesh.areas)
    np.testing.assert_array_equal(geometry.cotangents(v, f, mesh.areas), mesh.cotangents)
    for kind in geometry.DUAL_AREA_KINDS:
        np.testing.assert_array_equal(geometry.dual_areas(v, f, kind), jghks.dual_areas(mesh, kind))
    # a collinear face is zero-area, a thin but proper one is not
    v2 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1e-3, 0]], float)
    f2 = np.array([[0, 1, 2], [0, 1, 3]])
    np.testing.assert_array_equal(geometry.zero_area_faces(v2, f2), [True, False])


def test_face_components_join_through_any_shared_edge():
    faces = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6], [0, 1, 7], [0, 1, 8]])  # a fin on (0, 1)
    label = topology.face_components(topology.incidence(faces))
    assert len(set(label[[0, 1, 3, 4]])) == 1 and label[2] != label[0]
