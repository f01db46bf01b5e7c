"""Discrete exterior calculus on a :class:`~jghks.mesh.Mesh` (docs/method.md §1 and §2).

All operators are scipy sparse CSR matrices in float64, assembled without Python loops over
faces or edges. Sizes, signs and units, stated once:

=============  ==========  ============================================================  =====
operator       shape       meaning                                                       units
=============  ==========  ============================================================  =====
``d0``         (e, v)      row of edge [a, b] (a < b): -1 at a, +1 at b                   1
``d1``         (f, e)      +1 / -1 where the edge agrees / disagrees with the face cycle  1
``hodge0``     (v, v)      dual (0-form mass) areas; diagonal except ``"whitney"``        L^2
``hodge1``     (e, e)      DEC: (cot a + cot b) / 2, diagonal; Whitney: Galerkin mass     1
``hodge2``     (f, f)      1 / area, diagonal                                             L^-2
=============  ==========  ============================================================  =====

The DEC ``hodge1`` is negative on edges that are not locally Delaunay, and the DEC (signed
circumcentric) ``hodge0`` can be zero or negative at vertices surrounded by obtuse triangles: see
:func:`hodge0` for the positive alternatives.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..mesh import Mesh
from ..mesh.geometry import corner_dual_areas
from ..mesh.container import takes_mesh

from ..options import HODGE0_KINDS, HODGE1_KINDS  # noqa: E402


@takes_mesh
def d0(mesh: Mesh) -> sp.csr_matrix:
    """Exterior derivative on 0-forms, (e, v): (d0 u)[a->b] = u[b] - u[a]."""
    e = mesh.edges
    n = len(e)
    rows = np.repeat(np.arange(n), 2)
    vals = np.tile([-1.0, 1.0], n)
    return sp.csr_matrix((vals, (rows, e.ravel())), shape=(n, mesh.n_verts))


@takes_mesh
def d1(mesh: Mesh) -> sp.csr_matrix:
    """Exterior derivative on 1-forms, (f, e): the signed sum of a face's three edge values."""
    f = mesh.n_faces
    rows = np.repeat(np.arange(f), 3)
    return sp.csr_matrix(
        (mesh.face_signs.ravel().astype(np.float64), (rows, mesh.face_edges.ravel())),
        shape=(f, mesh.n_edges),
    )


@takes_mesh
def dual_areas(mesh: Mesh, kind: str = "dec") -> np.ndarray:
    """(v,) diagonal 0-form Hodge star (dual cell areas, L^2) for the diagonal kinds.

    - ``"dec"``: signed circumcentric dual area (the paper's); can be <= 0 on real meshes.
    - ``"barycentric"``: a third of each incident triangle's area.
    - ``"mixed"``: Meyer et al. (2003) mixed Voronoi area: the circumcentric share on
      non-obtuse triangles, A/2 at an obtuse corner and A/4 at the other two; always positive.

    The per-corner shares are :func:`jghks.mesh.geometry.corner_dual_areas`.
    """
    per_corner = corner_dual_areas(mesh.areas, mesh.edge_lengths_sq, mesh.cotangents, kind)
    return np.bincount(mesh.faces.ravel(), weights=per_corner.ravel(), minlength=mesh.n_verts)


@takes_mesh
def hodge0(mesh: Mesh, kind: str = "dec") -> sp.csr_matrix:
    """0-form Hodge star / mass matrix, (v, v), L^2.

    ``kind`` is ``"dec"``, ``"barycentric"``, ``"mixed"`` (diagonal, see :func:`dual_areas`) or
    ``"whitney"`` (the P1 finite-element mass matrix, A (1 + delta_pq) / 12 per triangle). Every
    kind sums to the total area: ``hodge0(mesh, kind).sum() == mesh.total_area``.
    """
    if kind == "whitney":
        f = mesh.faces
        local = (np.ones((3, 3)) + np.eye(3)) / 12.0
        vals = mesh.areas[:, None, None] * local[None]
        rows = np.repeat(f, 3, axis=1).ravel()
        cols = np.tile(f, (1, 3)).ravel()
        n = mesh.n_verts
        return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(n, n))
    if kind not in HODGE0_KINDS:
        raise ValueError(f"hodge0: kind must be one of {HODGE0_KINDS}, got {kind!r}")
    return sp.diags(dual_areas(mesh, kind)).tocsr()


def edge_cotan_weights(mesh: Mesh) -> np.ndarray:
    """(e,) (cot alpha + cot beta) / 2 over the angles opposite each edge (one on the boundary)."""
    # The edge joining corners j, j+1 is opposite corner j+2.
    opposite = mesh.cotangents[:, [2, 0, 1]]
    return np.bincount(
        mesh.face_edges.ravel(), weights=opposite.ravel() / 2.0, minlength=mesh.n_edges
    )


def whitney_hodge1_local(mesh: Mesh) -> np.ndarray:
    """(f, 3, 3) per-face Whitney 1-form mass on the face's local edges j -> j+1 (unsigned).

    With w_pq = phi_p grad phi_q - phi_q grad phi_p,
    int_T w_pq . w_rs = G_qs M_pr - G_qr M_ps - G_ps M_qr + G_pr M_qs,
    G_ab = grad phi_a . grad phi_b and M the P1 mass (docs/method.md §2).
    """
    g = mesh.grad_barycentric
    G = np.einsum("fad,fbd->fab", g, g)
    M = mesh.areas[:, None, None] * ((np.ones((3, 3)) + np.eye(3)) / 12.0)[None]
    p = np.arange(3)
    q = (p + 1) % 3
    P, R = np.meshgrid(p, p, indexing="ij")
    Q, S = np.meshgrid(q, q, indexing="ij")
    return (
        G[:, Q, S] * M[:, P, R]
        - G[:, Q, R] * M[:, P, S]
        - G[:, P, S] * M[:, Q, R]
        + G[:, P, R] * M[:, Q, S]
    )


@takes_mesh
def hodge1(mesh: Mesh, kind: str = "whitney") -> sp.csr_matrix:
    """1-form Hodge star, (e, e), dimensionless.

    ``"dec"``: diagonal cotangent weights (negative on non-Delaunay edges).
    ``"whitney"``: the L^2 Gram matrix of Whitney 1-forms; symmetric positive definite on every
    non-degenerate mesh; nonzero only between edges that share a triangle.
    """
    if kind == "dec":
        return sp.diags(edge_cotan_weights(mesh)).tocsr()
    if kind != "whitney":
        raise ValueError(f"hodge1: kind must be one of {HODGE1_KINDS}, got {kind!r}")
    local = whitney_hodge1_local(mesh)
    s = mesh.face_signs.astype(np.float64)
    vals = local * s[:, :, None] * s[:, None, :]
    fe = mesh.face_edges
    rows = np.repeat(fe, 3, axis=1).ravel()
    cols = np.tile(fe, (1, 3)).ravel()
    n = mesh.n_edges
    return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(n, n))


@takes_mesh
def hodge2(mesh: Mesh) -> sp.csr_matrix:
    """2-form Hodge star, (f, f), L^-2: diag(1 / area) (DEC and Whitney agree)."""
    return sp.diags(1.0 / mesh.areas).tocsr()


@takes_mesh
def cotan_laplacian(mesh: Mesh) -> sp.csr_matrix:
    """The cotangent stiffness matrix (v, v), positive semi-definite: d0^T hodge1_dec d0."""
    D = d0(mesh)
    return (D.T @ hodge1(mesh, "dec") @ D).tocsr()
