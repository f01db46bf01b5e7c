"""DEC operators: closed forms on tiny meshes, identities, and independent formulations."""

import numpy as np
import pytest
import scipy.sparse as sp

import jghks
import jghks.mesh.shapes as shapes
from jghks.operators import dec
from helpers import equilateral_pair, equilateral_triangle, obtuse_triangle

S3 = np.sqrt(3.0)
A_EQ = S3 / 4  # area of the unit equilateral triangle


def meshes_for_identities():
    return [
        equilateral_pair(),
        shapes.square(7, jitter=0.3, seed=1),  # non-Delaunay: DEC star1 < 0 somewhere
        shapes.icosphere(2),
        shapes.torus(12, 7),
    ]


# ---------------------------------------------------------------------- closed forms
def test_one_triangle_closed_forms():
    m = equilateral_triangle()
    np.testing.assert_allclose(m.areas, [A_EQ])
    np.testing.assert_allclose(dec.dual_areas(m, "dec"), [A_EQ / 3] * 3)
    np.testing.assert_allclose(jghks.hodge1(m, "dec").diagonal(), [1 / (2 * S3)] * 3)
    np.testing.assert_allclose(jghks.hodge2(m).diagonal(), [1 / A_EQ])
    np.testing.assert_allclose(
        jghks.hodge0(m, "whitney").toarray(), A_EQ / 12 * (np.ones((3, 3)) + np.eye(3))
    )
    # Whitney 1-form mass, edges oriented around the triangle: A/9 [[5,-1,-1],...] (derived
    # by hand from |grad phi|^2 = 4/3, grad phi_i . grad phi_j = -2/3).
    expect_cyclic = A_EQ / 9 * (6 * np.eye(3) - np.ones((3, 3)))
    np.testing.assert_allclose(dec.whitney_hodge1_local(m)[0], expect_cyclic, atol=1e-15)
    # Globally the edge [0, 2] runs against the cycle 2 -> 0, so its couplings change sign.
    s = m.face_signs[0].astype(float)
    glob = jghks.hodge1(m, "whitney").toarray()
    fe = m.face_edges[0]
    np.testing.assert_allclose(glob[np.ix_(fe, fe)], expect_cyclic * np.outer(s, s), atol=1e-15)
    np.testing.assert_array_equal(m.edges, [[0, 1], [0, 2], [1, 2]])
    np.testing.assert_array_equal(jghks.d0(m).toarray(), [[-1, 1, 0], [-1, 0, 1], [0, -1, 1]])
    np.testing.assert_array_equal(jghks.d1(m).toarray(), [[1, -1, 1]])


def test_equilateral_pair_closed_forms():
    m = equilateral_pair()
    shared = np.flatnonzero((m.edges == [1, 2]).all(axis=1))[0]
    w = jghks.hodge1(m, "dec").diagonal()
    expect = np.full(5, 1 / (2 * S3))
    expect[shared] = 1 / S3
    np.testing.assert_allclose(w, expect)
    np.testing.assert_allclose(dec.dual_areas(m, "dec"), A_EQ / 3 * np.array([1, 2, 2, 1]))
    np.testing.assert_allclose(jghks.hodge1(m, "whitney")[shared, shared], 10 * A_EQ / 9)
    L = jghks.cotan_laplacian(m).toarray()
    # Cotan Laplacian of the rhombus: off-diagonal -w_e on each edge, rows sum to zero.
    np.testing.assert_allclose(L[1, 2], -1 / S3)
    np.testing.assert_allclose(L[0, 3], 0.0)
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-15)


def test_mixed_area_on_an_obtuse_triangle():
    m = obtuse_triangle()
    dec_area = dec.dual_areas(m, "dec")
    assert dec_area[0] < 0 and dec_area[1] < 0  # the reason the paper's star fails
    A = m.areas[0]
    np.testing.assert_allclose(dec.dual_areas(m, "mixed"), [A / 4, A / 4, A / 2])
    np.testing.assert_allclose(dec.dual_areas(m, "barycentric"), [A / 3] * 3)


def test_mixed_equals_dec_without_obtuse_triangles():
    m = shapes.icosphere(2)
    assert np.all(m.cotangents > 0)
    np.testing.assert_allclose(dec.dual_areas(m, "mixed"), dec.dual_areas(m, "dec"), rtol=1e-13)


# ---------------------------------------------------------------------- identities
@pytest.mark.parametrize("mesh", meshes_for_identities(), ids=lambda m: m.name)
def test_d1_d0_is_exactly_zero(mesh):
    assert (jghks.d1(mesh) @ jghks.d0(mesh)).count_nonzero() == 0


@pytest.mark.parametrize("mesh", meshes_for_identities(), ids=lambda m: m.name)
def test_both_star1_give_the_cotan_matrix(mesh):
    D = jghks.d0(mesh)
    L = jghks.cotan_laplacian(mesh)
    for kind in ("dec", "whitney"):
        diff = D.T @ jghks.hodge1(mesh, kind) @ D - L
        assert abs(diff).max() < 1e-12 * abs(L).max(), kind
    # constants are in the kernel, and the matrix is symmetric
    assert np.abs(L @ np.ones(mesh.n_verts)).max() < 1e-12 * abs(L).max()
    assert abs(L - L.T).max() == 0


@pytest.mark.parametrize("mesh", meshes_for_identities(), ids=lambda m: m.name)
@pytest.mark.parametrize("kind", dec.HODGE0_KINDS)
def test_every_star0_sums_to_the_area(mesh, kind):
    np.testing.assert_allclose(jghks.hodge0(mesh, kind).sum(), mesh.total_area, rtol=1e-13)


@pytest.mark.parametrize("mesh", meshes_for_identities(), ids=lambda m: m.name)
def test_whitney_star1_is_spd_even_when_dec_is_not(mesh):
    W = jghks.hodge1(mesh, "whitney").toarray()
    assert np.allclose(W, W.T, atol=0)
    assert np.linalg.eigvalsh(W).min() > 0


def test_dec_star1_is_negative_on_non_delaunay_edges():
    m = shapes.square(7, jitter=0.3, seed=1)
    assert np.any(jghks.hodge1(m, "dec").diagonal() < 0)


def test_stokes_on_a_closed_surface():
    # sum over faces of d1 alpha = 0 for every 1-form on a closed oriented surface
    m = shapes.torus(10, 6)
    alpha = np.random.default_rng(0).standard_normal(m.n_edges)
    assert abs((jghks.d1(m) @ alpha).sum()) < 1e-12


# ---------------------------------------------------------------------- cross-checks
def _whitney_local_by_quadrature(p):
    """Gram matrix of w_ab = phi_a grad phi_b - phi_b grad phi_a on one triangle, by the
    edge-midpoint rule (exact for quadratics), with gradients from a 2-D frame."""
    e1 = p[1] - p[0]
    e1 /= np.linalg.norm(e1)
    n = np.cross(p[1] - p[0], p[2] - p[0])
    area = np.linalg.norm(n) / 2
    e2 = np.cross(n / np.linalg.norm(n), e1)
    q = np.stack([(p - p[0]) @ e1, (p - p[0]) @ e2], axis=1)
    # Gradients of the barycentric coordinates: solve [q1-q0, q2-q0]^T grad = ...
    T = np.stack([q[1] - q[0], q[2] - q[0]], axis=1)
    Tinv = np.linalg.inv(T)
    grads = np.stack([-(Tinv[0] + Tinv[1]), Tinv[0], Tinv[1]])
    mids = [np.array(b) for b in ([0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5])]
    edges = [(0, 1), (1, 2), (2, 0)]
    W = np.zeros((3, 3))
    for b in mids:
        w = [b[a] * grads[c] - b[c] * grads[a] for a, c in edges]
        W += np.array([[wi @ wj for wj in w] for wi in w]) * area / 3
    return W


def test_whitney_star1_matches_quadrature():
    m = shapes.square(6, jitter=0.35, seed=3)
    local = dec.whitney_hodge1_local(m)
    p = m.verts[m.faces]
    for f in range(0, m.n_faces, 5):
        np.testing.assert_allclose(local[f], _whitney_local_by_quadrature(p[f]), rtol=1e-12,
                                   atol=1e-14)


def _dual_area_by_circumcenters(mesh):
    """Signed circumcentric dual areas from explicit circumcenters and quadrilaterals."""
    out = np.zeros(mesh.n_verts)
    for face in mesh.faces:
        x = mesh.verts[face]
        a, b = x[1] - x[0], x[2] - x[0]
        n = np.cross(a, b)
        c = x[0] + (np.dot(b, b) * np.cross(n, a) + np.dot(a, a) * np.cross(b, n)) / (
            2 * np.dot(n, n)
        )
        unit = n / np.linalg.norm(n)
        for i in range(3):
            xi, xj, xk = x[i], x[(i + 1) % 3], x[(i + 2) % 3]
            mij, mik = (xi + xj) / 2, (xi + xk) / 2
            signed = 0.5 * (np.cross(mij - xi, c - xi) + np.cross(c - xi, mik - xi)) @ unit
            out[face[i]] += signed
    return out


@pytest.mark.parametrize("mesh", [shapes.square(6, jitter=0.35, seed=2), obtuse_triangle(),
                                  shapes.icosphere(1)], ids=lambda m: m.name)
def test_dec_dual_area_matches_circumcenter_construction(mesh):
    np.testing.assert_allclose(
        dec.dual_areas(mesh, "dec"), _dual_area_by_circumcenters(mesh), rtol=1e-10, atol=1e-14
    )


def test_dec_star1_matches_dual_edge_lengths():
    # |dual edge| / |edge| with the dual edge through the circumcenters, on a Delaunay mesh
    m = shapes.icosphere(1)
    w = jghks.hodge1(m, "dec").diagonal()
    x = m.verts
    cc = []
    for face in m.faces:
        p = x[face]
        a, b = p[1] - p[0], p[2] - p[0]
        n = np.cross(a, b)
        cc.append(p[0] + (b @ b * np.cross(n, a) + a @ a * np.cross(b, n)) / (2 * n @ n))
    cc = np.array(cc)
    faces_of_edge = [[] for _ in range(m.n_edges)]
    for f, fe in enumerate(m.face_edges):
        for e in fe:
            faces_of_edge[e].append(f)
    for e in range(0, m.n_edges, 7):
        f1, f2 = faces_of_edge[e]
        mid = x[m.edges[e]].mean(axis=0)
        dual = np.linalg.norm(cc[f1] - mid) + np.linalg.norm(cc[f2] - mid)
        np.testing.assert_allclose(w[e], dual / np.linalg.norm(np.diff(x[m.edges[e]], axis=0)),
                                   rtol=1e-10)


def test_operators_are_sparse_csr():
    m = shapes.icosphere(1)
    for A in (jghks.d0(m), jghks.d1(m), jghks.hodge0(m), jghks.hodge1(m), jghks.hodge2(m)):
        assert sp.issparse(A) and A.format == "csr"
    W = jghks.hodge1(m, "whitney")
    # nonzero only between edges sharing a triangle: diagonal + 4 neighbours per interior edge
    assert W.nnz == m.n_edges * 5


def test_bad_kinds_are_refused():
    m = equilateral_triangle()
    with pytest.raises(ValueError, match="kind"):
        jghks.hodge0(m, "voronoi")
    with pytest.raises(ValueError, match="kind"):
        jghks.hodge1(m, "barycentric")
