"""Cutting meshes with known correspondence: sub-meshes, geodesic holes, half-spaces.

Every function returns ``(mesh, vertex_map)`` where ``vertex_map[i]`` is the id in the input
mesh of vertex ``i`` of the output, so signatures of the cut mesh can be compared with those of
the whole one at the same points. Used by the boundary-influence and partial-matching
experiments.

Removing faces can pinch a vertex (two fans of kept faces meeting at one point) or leave
islands; :func:`submesh` with ``clean=True`` (the default) removes the faces around pinched
vertices and keeps the largest face-connected piece until the result is a valid manifold, so
the cut is always a little larger than asked, never invalid.
"""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh, topology
from .heat import HeatGeodesics
from ..mesh.container import takes_mesh


def _largest_face_component(faces: np.ndarray) -> np.ndarray:
    """Mask of the faces in the largest piece connected through shared edges."""
    label = topology.face_components(topology.incidence(faces))
    return label == np.bincount(label).argmax()


@takes_mesh
def submesh(mesh: Mesh, keep_faces, *, clean: bool = True, name: str | None = None
            ) -> tuple[Mesh, np.ndarray]:
    """The faces ``keep_faces`` (a boolean mask or indices) as a new mesh, and its vertex map.

    With ``clean``: faces around pinched vertices are dropped and only the largest
    edge-connected piece is kept, repeatedly, until the result is a valid manifold mesh.
    """
    keep = np.zeros(mesh.n_faces, dtype=bool)
    keep[np.asarray(keep_faces)] = True
    if not keep.any():
        raise ValueError(f"{mesh.name}: the cut keeps no face; remove less")
    name = name or f"{mesh.name}[cut]"
    faces = mesh.faces[keep]
    while True:
        if clean:
            faces = faces[_largest_face_component(faces)]
        used = np.unique(faces)
        remap = np.full(mesh.n_verts, -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        local = remap[faces]
        pinched = (topology.pinched_vertices(local, len(used), topology.incidence(local))
                   if clean else np.empty(0, dtype=np.int64))
        if len(pinched) == 0:
            break
        faces = faces[~np.isin(remap[faces], pinched).any(axis=1)]
        if len(faces) == 0:
            raise ValueError(f"{mesh.name}: nothing is left after cleaning the cut")
    return Mesh.from_arrays(mesh.verts[used], remap[faces], name=name), used


@takes_mesh
def remove_disc(mesh: Mesh, center: int, radius: float, *,
                geodesics: HeatGeodesics | None = None) -> tuple[Mesh, np.ndarray]:
    """Remove the faces whose vertices lie, on average, within geodesic ``radius`` of vertex
    ``center`` (heat-method distance): a hole with a new boundary loop."""
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    d = (geodesics or HeatGeodesics(mesh)).distance([center])
    keep = d[mesh.faces].mean(axis=1) >= radius
    return submesh(mesh, keep, name=f"{mesh.name}[hole r={radius:.3g} at {center}]")


@takes_mesh
def keep_halfspace(mesh: Mesh, point, normal) -> tuple[Mesh, np.ndarray]:
    """Keep the faces whose centroid lies on the side of the plane (point, normal) that
    ``normal`` points to (e.g. cut off a limb or half a body)."""
    normal = np.asarray(normal, dtype=np.float64)
    side = (mesh.verts[mesh.faces].mean(axis=1) - np.asarray(point, dtype=np.float64)) @ normal
    return submesh(mesh, side > 0, name=f"{mesh.name}[half]")
