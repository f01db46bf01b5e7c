"""Per-face geometry of a triangle list, as free functions of ``verts`` (v, 3) and ``faces`` (f, 3).

Like :mod:`jghks.mesh.topology`, these work on any faces with finite corners (validation,
diagnosis and repair call them before a :class:`jghks.Mesh` exists); a ``Mesh`` caches them.
Corner ``j`` of a face is followed by ``(j + 1) % 3``.
"""

from __future__ import annotations

import numpy as np

#: A face is "zero-area" when twice its area is below this fraction of its longest edge squared,
#: i.e. its smallest angle is below about 1e-12 rad; cotangent weights are meaningless there.
DEGENERATE_RATIO = 1e-12

#: A face is "near-degenerate" (a sliver) when twice its area is below this fraction of its
#: longest edge squared: its cotangent weights exceed about 1e10 times the mesh's (an angle
#: near 0 or pi), and a Laplacian with such entries is too ill-conditioned for the solvers'
#: inertia counts (a vertex 1e-12 above an edge's midpoint makes one). Refused by the loader;
#: ``repair=True`` flips the sliver's longest edge.
NEAR_DEGENERATE_RATIO = 1e-10

#: The diagonal 0-form stars (dual cell areas) of :func:`corner_dual_areas`.
DUAL_AREA_KINDS = ("dec", "barycentric", "mixed")


def edge_lengths_sq(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f, 3) squared length of the edge corner j -> corner j+1 of each face (L^2)."""
    p = verts[faces]
    return np.stack([np.sum((p[:, (j + 1) % 3] - p[:, j]) ** 2, axis=1) for j in range(3)],
                    axis=1)


def scaled_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f, 3) cross products (x_j - x_i) x (x_k - x_i): unit normal times twice the area."""
    p = verts[faces]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def face_areas(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f,) triangle areas (L^2)."""
    return 0.5 * np.linalg.norm(scaled_normals(verts, faces), axis=1)


def zero_area_faces(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f,) True where a face has zero area (see :data:`DEGENERATE_RATIO`)."""
    return degeneracy(verts, faces) <= DEGENERATE_RATIO


def degeneracy(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f,) twice each face's area over its longest edge squared (0 for a flat face, at most
    sqrt(3)/2 for an equilateral one); see :data:`DEGENERATE_RATIO`."""
    longest = np.max(edge_lengths_sq(verts, faces), axis=1)
    twice_area = np.linalg.norm(scaled_normals(verts, faces), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(longest > 0, twice_area / np.where(longest > 0, longest, 1.0), 0.0)


def near_degenerate_faces(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f,) True where a face is a sliver (:data:`NEAR_DEGENERATE_RATIO`), zero-area ones
    included."""
    return degeneracy(verts, faces) <= NEAR_DEGENERATE_RATIO


def cotangents(verts: np.ndarray, faces: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """(f, 3) cotangent of the interior angle at each corner (``areas``: :func:`face_areas`)."""
    p = verts[faces]
    cots = []
    for j in range(3):
        u = p[:, (j + 1) % 3] - p[:, j]
        w = p[:, (j + 2) % 3] - p[:, j]
        cots.append(np.sum(u * w, axis=1) / (2.0 * areas))
    return np.stack(cots, axis=1)


def corner_dual_areas(areas: np.ndarray, lengths_sq: np.ndarray, cot: np.ndarray,
                      kind: str = "dec") -> np.ndarray:
    """(f, 3) each corner's share of its vertex's dual cell (L^2), for the diagonal 0-form stars.

    - ``"dec"``: signed circumcentric dual area (the paper's); can be <= 0 on real meshes.
    - ``"barycentric"``: a third of each incident triangle's area.
    - ``"mixed"``: Meyer et al. (2003) mixed Voronoi area: the circumcentric share on
      non-obtuse triangles, A/2 at an obtuse corner and A/4 at the other two; always positive.

    ``lengths_sq`` is :func:`edge_lengths_sq`, ``cot`` :func:`cotangents`.
    """
    if kind == "barycentric":
        return np.repeat(areas[:, None] / 3.0, 3, axis=1)
    if kind not in ("dec", "mixed"):
        raise ValueError(f"dual_areas: kind must be one of {DUAL_AREA_KINDS}, got {kind!r}")
    l2 = lengths_sq
    # Corner i of (i, j, k): |x_i - x_j|^2 cot(theta_k) + |x_i - x_k|^2 cot(theta_j), / 8.
    per_corner = np.stack(
        [(l2[:, i] * cot[:, (i + 2) % 3] + l2[:, (i + 2) % 3] * cot[:, (i + 1) % 3]) / 8.0
         for i in range(3)], axis=1)
    if kind == "mixed":
        obtuse = cot < 0  # cot < 0 <=> angle > 90 degrees
        per_corner = np.where(obtuse.any(axis=1)[:, None],
                              np.where(obtuse, areas[:, None] / 2.0, areas[:, None] / 4.0),
                              per_corner)
    return per_corner


def dual_areas(verts: np.ndarray, faces: np.ndarray, kind: str = "dec") -> np.ndarray:
    """(v,) dual cell area of every vertex (0 at vertices no face uses); see
    :func:`corner_dual_areas` for ``kind``."""
    areas = face_areas(verts, faces)
    per_corner = corner_dual_areas(areas, edge_lengths_sq(verts, faces),
                                   cotangents(verts, faces, areas), kind)
    return np.bincount(np.asarray(faces).ravel(), weights=per_corner.ravel(),
                       minlength=len(verts))
