"""A mesh's face geometry as the kernels take it (:class:`jghks.FaceGeometry`), computed on the
host in float64 from the mesh's arrays (any object with the attributes of a :class:`jghks.Mesh`)
and handed over as device arrays; and the Whitney vectors of a mesh's Delta1 spectrum, the one
host convenience of the Whitney kernels.

Frame of face (i, j, k): e1 = (x_j - x_i) / |x_j - x_i|, e2 = the unit component of x_k - x_i
orthogonal to e1, so that e1 x e2 is the face's (right-hand) normal. In it x_i = (0, 0),
x_j = (x_j, 0), x_k = (x_k, y_k) with y_k > 0, and

    grad phi_i = (-1/x_j, (x_k - x_j)/(x_j y_k)),
    grad phi_j = ( 1/x_j, -x_k/(x_j y_k)),
    grad phi_k = ( 0,      1/y_k).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from ..kernels.frames import FaceGeometry
from ..kernels.signatures import to_ambient, whitney_vectors

if TYPE_CHECKING:
    from ..mesh import Mesh


SLOT_WIDTH = 8  # faces per slot: one slot holds a vertex of degree <= 8 (most of any mesh)


def _extra_rows(deg: np.ndarray, width: int) -> np.ndarray:
    """Rows beyond the first of each vertex of degree ``deg``: ceil(d / width) - 1, at least 0."""
    return np.maximum(-(-deg // width) - 1, 0)


def vertex_slots(faces: np.ndarray, areas: np.ndarray, n_verts: int,
                 width: int = SLOT_WIDTH) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The faces around every vertex in rows of ``width`` (host, NumPy): (v + x, width) face
    indices and weights area_f / sum of the vertex's face areas (0 in empty places and at a
    vertex whose faces have no area), and the (x,) vertex of each of the x extra rows.

    Row i < v is vertex i's first ``width`` faces; a vertex of degree d > width has
    ceil(d / width) - 1 extra rows after the v first. An area-weighted per-vertex average is
    then ``width`` gathers and a weighted sum over the rows, plus a scatter of the few extra
    rows (:func:`jghks.face_to_vertex` of a geometry): XLA runs a gather of a row of
    values several times faster than the scatter-add of every face corner."""
    faces = np.asarray(faces).reshape(-1, 3)
    corner_v = faces.reshape(-1)
    corner_f = np.repeat(np.arange(len(faces)), 3)
    corner_a = np.repeat(np.asarray(areas, np.float64), 3)
    order = np.argsort(corner_v, kind="stable")
    cv, cf, ca = corner_v[order], corner_f[order], corner_a[order]
    deg = np.bincount(corner_v, minlength=n_verts)
    den = np.bincount(corner_v, corner_a, minlength=n_verts)
    pos = np.arange(len(cv)) - np.repeat(np.cumsum(deg) - deg, deg)  # place in its vertex's list
    extra = _extra_rows(deg, width)
    first_extra = n_verts + np.cumsum(extra) - extra
    row = np.where(pos < width, cv, first_extra[cv] + pos // width - 1)
    n_rows = n_verts + int(extra.sum())
    index = np.zeros((n_rows, width), np.int32)
    weight = np.zeros((n_rows, width))
    index[row, pos % width] = cf
    safe = np.where(den > 0, den, 1.0)
    weight[row, pos % width] = np.where(den[cv] > 0, ca / safe[cv], 0.0)
    return index, weight, np.repeat(np.arange(n_verts, dtype=np.int32), extra)


def n_extra_slots(faces: np.ndarray, n_verts: int, width: int = SLOT_WIDTH) -> int:
    """x of :func:`vertex_slots`: the rows beyond one per vertex."""
    deg = np.bincount(np.asarray(faces).reshape(-1), minlength=n_verts)
    return int(_extra_rows(deg, width).sum())


def host_dtype(dtype=None) -> np.dtype:
    """The NumPy float type that JAX would give ``dtype`` (default: JAX's default float type:
    float32 unless x64 is on)."""
    return np.dtype(jax.dtypes.canonicalize_dtype(float if dtype is None else dtype))


def require_mesh(mesh, where: str) -> None:
    """A ValueError that says how to convert, where a ``trimesh.Trimesh`` (or anything else that
    is not a :class:`jghks.Mesh`) reaches the JAX stage: the kernels take the mesh whose edge
    numbering the Delta1 spectrum uses, and this stage does not import the mesh stage."""
    if not (hasattr(mesh, "verts") and hasattr(mesh, "face_edges")):
        raise ValueError(f"{where} takes a jghks.Mesh (the one the spectra were solved on), got "
                         f"{type(mesh).__name__}; convert a trimesh with jghks.Mesh.from_trimesh")


def face_frames(mesh: Mesh) -> np.ndarray:
    """(f, 2, 3) orthonormal frame (e1, e2) of every face, e1 along the edge corner 0 -> 1."""
    require_mesh(mesh, "face_frames")
    p = mesh.verts[mesh.faces]
    e1 = p[:, 1] - p[:, 0]
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    w = p[:, 2] - p[:, 0]
    e2 = w - np.sum(w * e1, axis=1, keepdims=True) * e1
    e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
    return np.stack([e1, e2], axis=1)


def face_geometry(mesh: Mesh, dtype=None, n_faces: int | None = None,
                  n_verts: int | None = None, n_extra: int | None = None) -> FaceGeometry:
    """Frames, local gradients and incidence of every face of ``mesh``, computed in float64 on
    the host and handed over once as JAX arrays on the default device: floats in ``dtype``
    (default: JAX's default float type, float32 unless x64 is on), indices int32.

    ``n_faces`` / ``n_verts`` / ``n_extra`` (extra vertex slots, :func:`vertex_slots`): padded
    sizes (:func:`jghks.pad_geometry`), padded here on the host so that no device computation,
    and no compile, depends on the mesh's own sizes."""
    require_mesh(mesh, "face_geometry")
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
    faces = np.asarray(mesh.faces)
    areas = np.asarray(mesh.areas, dtype=np.float64)
    vertex_areas = np.bincount(faces.reshape(-1), np.repeat(areas, 3), minlength=mesh.n_verts)
    nf = mesh.n_faces if n_faces is None else n_faces
    nv = mesh.n_verts if n_verts is None else n_verts
    slot_faces, slot_weights, slot_owner = vertex_slots(faces, areas, mesh.n_verts)
    x = len(slot_owner)
    nx = x if n_extra is None else n_extra
    if nf < mesh.n_faces or nv < mesh.n_verts or nx < x:
        raise ValueError(f"cannot pad a geometry of {mesh.n_faces} faces, {mesh.n_verts} "
                         f"vertices and {x} extra vertex slots to {nf}, {nv} and {nx}")
    slots = lambda a: np.concatenate([a[:mesh.n_verts], np.zeros((nv - mesh.n_verts,) +  # noqa: E731
                                      a.shape[1:], a.dtype), a[mesh.n_verts:]])

    float_type = host_dtype(dtype)

    def put(x, n, kind, transpose=False):  # zero rows appended and the type converted on
        # the host, then one transfer (a conversion on the device would compile a program per
        # shape)
        out = np.zeros((n,) + x.shape[1:], np.int32 if kind == "i" else float_type)
        out[: len(x)] = x
        return jax.device_put(np.ascontiguousarray(out.T) if transpose else out)

    return FaceGeometry(
        frames=put(frames, nf, "f"), grads=put(grads, nf, "f"),
        face_edges=put(np.asarray(mesh.face_edges), nf, "i"),
        face_signs=put(np.asarray(mesh.face_signs, dtype=np.float64), nf, "f"),
        areas=put(areas, nf, "f"), faces=put(faces, nf, "i"),
        vertex_areas=put(vertex_areas, nv, "f"),
        slot_faces=put(slots(slot_faces), nv + nx, "i", transpose=True),
        slot_weights=put(slots(slot_weights), nv + nx, "f", transpose=True),
        slot_owner=put(slot_owner, nx, "i"),
    )


# ---------------------------------------------------------------------- from a mesh
def whitney_barycenter(mesh, spec1, ambient: bool = False, dtype=None):
    """(k, f, 2) Whitney interpolants of the Delta1 eigenforms of ``spec1`` at the barycenter of
    every face of ``mesh``, in each face's frame (:func:`jghks.face_frames`); with
    ``ambient=True``, (k, f, 3) vectors in the mesh's coordinates.

    ``dtype`` defaults to JAX's default float type (float32 unless x64 is enabled).
    """
    if spec1.degree != 1:
        raise ValueError("whitney_barycenter needs a Delta1 spectrum (spectrum1)")
    evecs = jnp.asarray(spec1.evecs, dtype=dtype)
    geometry = face_geometry(mesh, evecs.dtype)
    vectors = whitney_vectors(evecs, geometry)
    return to_ambient(vectors, geometry) if ambient else vectors
