"""The face geometry the Whitney kernels take (:class:`FaceGeometry`): per-face orthonormal
frames, the hat-function gradients in them and the incidence, as a pytree of arrays only. It is
built from a mesh on the host by :func:`jghks.face_geometry` (:mod:`jghks.bridge.geometry`,
docs/method.md §5 for the formulas).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class FaceGeometry:
    """What the Whitney kernels need about a mesh, as arrays only (a JAX pytree with no static
    data, so the geometries of different meshes of one padded size stack and vmap).

    Attributes:
        frames: (f, 2, 3) rows e1, e2 of each face's orthonormal frame (ambient coordinates).
        grads: (f, 3, 2) hat-function gradients by corner, in the face frame (L^-1).
        face_edges: (f, 3) int32 edge joining corners j and j+1.
        face_signs: (f, 3) +1 / -1: the edge's orientation agrees / disagrees with j -> j+1.
        areas: (f,) face areas (L^2).
        faces: (f, 3) int32 vertex indices (for per-vertex averages).
        vertex_areas: (v,) sum of the areas of each vertex's faces (the denominator of
            :func:`jghks.face_to_vertex`; its length is the number of vertices).
        slot_faces: (SLOT_WIDTH, v + x) int32 faces around each vertex, in slots of
            :data:`SLOT_WIDTH` (the transpose of :func:`vertex_slots`' rows): column i < v
            holds vertex i's first faces, the x columns after them the rest of the faces of
            vertices of higher degree.
        slot_weights: (SLOT_WIDTH, v + x) each slot face's area over its vertex's total (0 for
            an empty place), so that a per-vertex average is a gather and a weighted sum.
        slot_owner: (x,) int32 the vertex of each extra slot.

    Padding (:func:`jghks.pad_geometry`) appends faces with zero gradients, signs and areas
    (their Whitney vectors, kernels and weights are exactly zero), vertices with zero
    ``vertex_areas`` and slots of weight 0.
    """

    frames: Any
    grads: Any
    face_edges: Any
    face_signs: Any
    areas: Any
    faces: Any
    vertex_areas: Any
    slot_faces: Any
    slot_weights: Any
    slot_owner: Any

    @property
    def n_faces(self) -> int:
        return int(np.shape(self.areas)[-1])

    @property
    def n_verts(self) -> int:
        return int(np.shape(self.vertex_areas)[-1])


_GEOMETRY_FIELDS = tuple(f.name for f in dataclasses.fields(FaceGeometry))
jax.tree_util.register_pytree_node(
    FaceGeometry,
    lambda g: (tuple(getattr(g, name) for name in _GEOMETRY_FIELDS), None),
    lambda _, leaves: FaceGeometry(*leaves),
)


