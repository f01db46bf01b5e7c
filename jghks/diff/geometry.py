"""Per-face geometry and the Hodge stars as JAX functions of ``verts`` (v, 3) on a static
:class:`~jghks.diff.topology.Topology`: the same formulas as :mod:`jghks.mesh.geometry` and
:mod:`jghks.operators.dec` (docs/method.md §2, §5), differentiable in the vertex positions.

Corner ``j`` of a face is followed by ``(j + 1) % 3``; edge ``j`` of a face joins corners j and
j + 1. Use float64 (``jax.enable_x64``) for results that match the host assembly to round-off.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..bridge.geometry import SLOT_WIDTH, vertex_slots
from ..kernels.frames import FaceGeometry
from .topology import Topology

from ..options import HODGE0_KINDS  # noqa: F401 - the kinds accepted here too


def corners(verts, topo: Topology):
    """(f, 3, 3) the corner positions of every face."""
    return jnp.asarray(verts)[topo.faces]


def edge_lengths_sq(p):
    """(f, 3) squared length of edge corner j -> j + 1 (``p``: :func:`corners`)."""
    return jnp.stack([jnp.sum((p[:, (j + 1) % 3] - p[:, j]) ** 2, axis=1) for j in range(3)], 1)


def scaled_normals(p):
    """(f, 3) (x_j - x_i) x (x_k - x_i)."""
    return jnp.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def face_areas(p):
    """(f,) triangle areas."""
    return 0.5 * jnp.linalg.norm(scaled_normals(p), axis=1)


def cotangents(p, areas):
    """(f, 3) cotangent of the angle at each corner."""
    cots = []
    for j in range(3):
        u = p[:, (j + 1) % 3] - p[:, j]
        w = p[:, (j + 2) % 3] - p[:, j]
        cots.append(jnp.sum(u * w, axis=1) / (2.0 * areas))
    return jnp.stack(cots, axis=1)


def corner_dual_areas(areas, l2, cot, kind: str = "mixed"):
    """(f, 3) each corner's share of its dual cell, as
    :func:`jghks.mesh.geometry.corner_dual_areas` (``"dec"``, ``"barycentric"``, ``"mixed"``)."""
    if kind == "barycentric":
        return jnp.repeat(areas[:, None] / 3.0, 3, axis=1)
    if kind not in ("dec", "mixed"):
        raise ValueError(f"dual areas: kind must be 'dec', 'barycentric' or 'mixed', got {kind!r}")
    per_corner = jnp.stack(
        [(l2[:, i] * cot[:, (i + 2) % 3] + l2[:, (i + 2) % 3] * cot[:, (i + 1) % 3]) / 8.0
         for i in range(3)], axis=1)
    if kind == "mixed":
        obtuse = cot < 0
        per_corner = jnp.where(jnp.any(obtuse, axis=1)[:, None],
                               jnp.where(obtuse, areas[:, None] / 2.0, areas[:, None] / 4.0),
                               per_corner)
    return per_corner


def dual_areas(verts, topo: Topology, kind: str = "mixed"):
    """(v,) the diagonal 0-form Hodge star (:func:`jghks.operators.dual_areas`)."""
    topo = Topology.of(topo, np.shape(verts)[0])
    p = corners(verts, topo)
    areas = face_areas(p)
    per_corner = corner_dual_areas(areas, edge_lengths_sq(p), cotangents(p, areas), kind)
    return jax.ops.segment_sum(per_corner.reshape(-1), topo.faces.reshape(-1),
                               num_segments=topo.n_verts)


def edge_cotan_weights(verts, topo: Topology):
    """(e,) the DEC 1-form star (cot a + cot b) / 2 (:func:`jghks.operators.dec.edge_cotan_weights`)."""
    topo = Topology.of(topo, np.shape(verts)[0])
    p = corners(verts, topo)
    cot = cotangents(p, face_areas(p))
    return jax.ops.segment_sum(cot[:, jnp.array([2, 0, 1])].reshape(-1) / 2.0,
                               topo.face_edges.reshape(-1), num_segments=topo.n_edges)


def grad_barycentric(p, areas):
    """(f, 3, 3) ambient gradients of the hat functions: n x (x_k - x_j) / (2 A)."""
    n = scaled_normals(p) / (2.0 * areas)[:, None]
    g = [jnp.cross(n, p[:, (j + 2) % 3] - p[:, (j + 1) % 3]) for j in range(3)]
    return jnp.stack(g, axis=1) / (2.0 * areas)[:, None, None]


def whitney_hodge1_local(p, areas):
    """(f, 3, 3) per-face Whitney 1-form mass on the local edges (unsigned), as
    :func:`jghks.operators.dec.whitney_hodge1_local`."""
    g = grad_barycentric(p, areas)
    G = jnp.einsum("fad,fbd->fab", g, g)
    M = areas[:, None, None] * jnp.asarray((np.ones((3, 3)) + np.eye(3)) / 12.0, areas.dtype)
    P, R = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    Q, S = (P + 1) % 3, (R + 1) % 3
    return (G[:, Q, S] * M[:, P, R] - G[:, Q, R] * M[:, P, S]
            - G[:, P, S] * M[:, Q, R] + G[:, P, R] * M[:, Q, S])


# ---------------------------------------------------------------------- face geometry
def face_frames(p):
    """(f, 2, 3) orthonormal frame (e1, e2) of each face, e1 along corner 0 -> 1."""
    e1 = p[:, 1] - p[:, 0]
    e1 = e1 / jnp.linalg.norm(e1, axis=1, keepdims=True)
    w = p[:, 2] - p[:, 0]
    e2 = w - jnp.sum(w * e1, axis=1, keepdims=True) * e1
    e2 = e2 / jnp.linalg.norm(e2, axis=1, keepdims=True)
    return jnp.stack([e1, e2], axis=1)


def _slots(topo: Topology):
    key = "slots"
    if key not in topo._cache:
        index, weight, owner = vertex_slots(topo.faces, np.ones(topo.n_faces), topo.n_verts,
                                            SLOT_WIDTH)
        row_owner = np.concatenate([np.arange(topo.n_verts), owner]).astype(np.int32)
        topo._cache[key] = (np.ascontiguousarray(index.T), np.ascontiguousarray(weight.T > 0),
                            row_owner, owner)
    return topo._cache[key]


def face_geometry(verts, topo) -> FaceGeometry:
    """The :class:`jghks.FaceGeometry` of the mesh at ``verts`` (v, 3), as a JAX function of the
    positions (frames, hat gradients, areas, vertex areas and slot weights follow ``verts``;
    the incidence is static): what :func:`jghks.face_geometry` computes on the host, here
    differentiable, for :func:`jghks.whitney_vectors`, :func:`jghks.ghks_invariants` and
    :func:`jghks.face_to_vertex`. ``topo``: a :class:`Topology` or the (f, 3) faces."""
    topo = Topology.of(topo, np.shape(verts)[0])
    p = corners(verts, topo)
    dtype = p.dtype
    frames = face_frames(p)
    xj = jnp.linalg.norm(p[:, 1] - p[:, 0], axis=1)
    w = p[:, 2] - p[:, 0]
    xk = jnp.sum(w * frames[:, 0], axis=1)
    yk = jnp.sum(w * frames[:, 1], axis=1)
    zero = jnp.zeros_like(yk)
    grads = jnp.stack([jnp.stack([-1.0 / xj, (xk - xj) / (xj * yk)], axis=1),
                       jnp.stack([1.0 / xj, -xk / (xj * yk)], axis=1),
                       jnp.stack([zero, 1.0 / yk], axis=1)], axis=1)
    areas = face_areas(p)
    vertex_areas = jax.ops.segment_sum(jnp.repeat(areas, 3), topo.faces.reshape(-1),
                                       num_segments=topo.n_verts)
    index, used, row_owner, owner = _slots(topo)
    den = vertex_areas[row_owner]
    safe = jnp.where(den > 0, den, 1.0)
    slot_weights = jnp.where(used & (den > 0)[None], areas[index] / safe[None], 0.0)
    return FaceGeometry(
        frames=frames, grads=grads, face_edges=jnp.asarray(topo.face_edges, jnp.int32),
        face_signs=jnp.asarray(topo.face_signs, dtype), areas=areas,
        faces=jnp.asarray(topo.faces, jnp.int32), vertex_areas=vertex_areas,
        slot_faces=jnp.asarray(index, jnp.int32), slot_weights=slot_weights.astype(dtype),
        slot_owner=jnp.asarray(owner, jnp.int32))
