"""Per-face orthonormal frames and the hat-function gradients in them (METHOD.md section 5).

Host-side geometry (numpy, float64), computed once per mesh from its arrays (any object with
the attributes of a :class:`jghks.Mesh`) and handed to the JAX kernels.

Frame of face (i, j, k): e1 = (x_j - x_i) / |x_j - x_i|, e2 = the unit component of x_k - x_i
orthogonal to e1, so that e1 x e2 is the face's (right-hand) normal. In it x_i = (0, 0),
x_j = (x_j, 0), x_k = (x_k, y_k) with y_k > 0, and

    grad phi_i = (-1/x_j, (x_k - x_j)/(x_j y_k)),
    grad phi_j = ( 1/x_j, -x_k/(x_j y_k)),
    grad phi_k = ( 0,      1/y_k).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import jax
import numpy as np

if TYPE_CHECKING:  # a Mesh is only read here; the kernels import nothing from the host stages
    from ..mesh import Mesh


@dataclasses.dataclass(frozen=True, eq=False)
class FaceGeometry:
    """What the Whitney kernels need about a mesh, as plain arrays (a JAX pytree).

    Attributes:
        frames: (f, 2, 3) rows e1, e2 of each face's orthonormal frame (ambient coordinates).
        grads: (f, 3, 2) hat-function gradients by corner, in the face frame (L^-1).
        face_edges: (f, 3) edge joining corners j and j+1.
        face_signs: (f, 3) +1 / -1: the edge's orientation agrees / disagrees with j -> j+1.
        areas: (f,) face areas (L^2).
        faces: (f, 3) vertex indices (for per-vertex averages).
        n_verts: number of vertices (static).
    """

    frames: np.ndarray
    grads: np.ndarray
    face_edges: np.ndarray
    face_signs: np.ndarray
    areas: np.ndarray
    faces: np.ndarray
    n_verts: int


def _flatten(g):
    return (g.frames, g.grads, g.face_edges, g.face_signs, g.areas, g.faces), g.n_verts


def _unflatten(n_verts, leaves):
    return FaceGeometry(*leaves, n_verts=n_verts)


def face_frames(mesh: Mesh) -> np.ndarray:
    """(f, 2, 3) orthonormal frame (e1, e2) of every face, e1 along the edge corner 0 -> 1."""
    p = mesh.verts[mesh.faces]
    e1 = p[:, 1] - p[:, 0]
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    w = p[:, 2] - p[:, 0]
    e2 = w - np.sum(w * e1, axis=1, keepdims=True) * e1
    e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
    return np.stack([e1, e2], axis=1)


def face_geometry(mesh: Mesh) -> FaceGeometry:
    """Frames, local gradients and incidence of every face of ``mesh``."""
    p = mesh.verts[mesh.faces]
    frames = face_frames(mesh)
    xj = np.linalg.norm(p[:, 1] - p[:, 0], axis=1)
    w = p[:, 2] - p[:, 0]
    xk = np.sum(w * frames[:, 0], axis=1)
    yk = np.sum(w * frames[:, 1], axis=1)
    grads = np.stack(
        [
            np.stack([-1.0 / xj, (xk - xj) / (xj * yk)], axis=1),
            np.stack([1.0 / xj, -xk / (xj * yk)], axis=1),
            np.stack([np.zeros_like(yk), 1.0 / yk], axis=1),
        ],
        axis=1,
    )
    return FaceGeometry(
        frames=frames,
        grads=grads,
        face_edges=np.asarray(mesh.face_edges),
        face_signs=np.asarray(mesh.face_signs, dtype=np.float64),
        areas=np.asarray(mesh.areas),
        faces=np.asarray(mesh.faces),
        n_verts=mesh.n_verts,
    )


jax.tree_util.register_pytree_node(FaceGeometry, _flatten, _unflatten)
