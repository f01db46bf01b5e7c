"""Repair on request: turn a defective triangle soup into a mesh the operators accept.

Only :func:`jghks.load_mesh` with ``repair=True`` (``--repair``) and :func:`repair_arrays` call
this; nothing here runs silently. Every step that changes something adds one line to the
report (what, how many), and the result carries ``vertex_map`` / ``face_map`` back to the input.

The steps, in order (each on the output of the previous one):

1. refuse non-finite coordinates and out-of-range indices (nothing sensible to repair);
2. merge vertices at bitwise-equal positions (exact duplicates only: merging within a
   tolerance could glue parts that merely touch);
3. drop faces that repeat a vertex (after the merge) and zero-area faces (collinear corners,
   the same threshold the validator uses). A dropped face in the middle of a surface leaves a
   hole: that is reported, and it is what the repaired surface is;
4. drop duplicate faces (the same three vertices, in any order), keeping the first;
5. drop vertices referenced by no face;
6. cut the surface along non-manifold edges (more than two faces) and split non-manifold
   (pinched) vertices: corners around a vertex are kept together only when their faces share an
   edge of exactly two faces, and each such fan gets its own copy of the vertex. A non-manifold
   edge thus becomes boundary on every sheet that met there (no sheet is preferred), except
   where two sheets are also joined around an end. One pass suffices: at a vertex, faces joined
   through two-face edges form a path or a cycle in its link, which holds at most two faces of
   any one edge, so no new edge has more than two faces;
7. make the orientation consistent per component (flipping the smaller set of faces); a
   non-orientable component (a Moebius strip) is refused: the 1-form signature needs an
   orientation;
8. flip the longest edge of each near-degenerate face (a sliver,
   :data:`~jghks.mesh.geometry.NEAR_DEGENERATE_RATIO`: a corner almost on the opposite edge)
   with the face across it, where both new faces are not slivers and the new edge is not
   already there: the same vertices, faces and surface, no hole. A sliver that no flip fixes
   (two corners nearly coincide, or its longest edge is on the boundary) is refused, saying
   what to do.

numpy's ``unique`` and scipy's ``csgraph.connected_components`` do the work; trimesh is used for
reading and polygon triangulation only (its ``fix_winding`` does not detect non-orientable
input, and its ``merge_vertices`` rounds positions).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from . import geometry, topology
from .container import Mesh
from .container import takes_mesh


class RepairWarning(UserWarning):
    """A repair changed the mesh (one per change; the message says what and how many)."""


def _warn(msg: str) -> None:
    warnings.warn(msg, RepairWarning, stacklevel=3)


def polygon_note(n: int) -> str:
    return f"triangulated {n} polygons (faces with more than three corners; fan triangulation " \
           "by trimesh)"


def _compact_faces(faces: np.ndarray, keep: np.ndarray, face_map: np.ndarray):
    return faces[keep], face_map[keep]


def repair_arrays(
    verts, faces, name: str = "mesh", *, report: Callable[[str], None] | None = None,
    n_polygons: int = 0,
) -> Mesh:
    """Repair (see the module docstring) and validate; returns a :class:`Mesh` whose
    ``vertex_map`` / ``face_map`` index the input arrays and whose ``repairs`` list the changes.

    ``report`` receives each change as one line (default: a :class:`RepairWarning`).
    Raises ValueError for what cannot be repaired (non-finite coordinates, indices out of range,
    a non-orientable surface, nothing left).
    """
    say = report or _warn
    log: list[str] = []

    def note(msg: str) -> None:
        log.append(msg)
        say(f"{name}: repair: {msg}")

    verts = np.array(verts, dtype=np.float64)
    faces = np.asarray(faces)
    if verts.ndim != 2 or verts.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"{name}: need (v, 3) positions and (f, 3) triangles, got "
                         f"{verts.shape} and {faces.shape}.")
    faces = faces.astype(np.int64)
    if len(faces) == 0:
        raise ValueError(f"{name}: the mesh has no faces; nothing to repair.")
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        raise ValueError(f"{name}: {bad.sum()} vertices have NaN or infinite coordinates "
                         f"(first: {np.flatnonzero(bad)[:5].tolist()}); repair cannot guess "
                         "positions: fix or remove them in the file.")
    if faces.min() < 0 or faces.max() >= len(verts):
        raise ValueError(f"{name}: face indices outside [0, {len(verts) - 1}] (found "
                         f"[{faces.min()}, {faces.max()}]); the face list does not match the "
                         "vertex list, which repair cannot fix.")
    if n_polygons:
        note(polygon_note(n_polygons))
    vmap = np.arange(len(verts))  # current vertex -> input vertex
    fmap = np.arange(len(faces))  # current face -> input face

    # 2. exact duplicates; -0.0 and 0.0 are the same point
    _, first, inverse = np.unique(verts + 0.0, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    n_dup = len(verts) - len(first)
    if n_dup:
        # keep the first occurrence of each position, in input order
        rep = first[inverse]
        faces = rep[faces]
        note(f"merged {n_dup} duplicate vertices (bitwise-equal positions)")

    # 3. collapsed and zero-area faces
    collapsed = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (
        faces[:, 2] == faces[:, 0])
    if collapsed.any():
        faces, fmap = _compact_faces(faces, ~collapsed, fmap)
        note(f"dropped {collapsed.sum()} faces that repeat a vertex")
    thin = geometry.zero_area_faces(verts, faces) if len(faces) else np.zeros(0, bool)
    if thin.any():
        faces, fmap = _compact_faces(faces, ~thin, fmap)
        note(f"dropped {thin.sum()} zero-area faces (collinear corners; a hole where they were)")

    # 4. duplicate faces
    if len(faces):
        _, keep = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
        if len(keep) < len(faces):
            mask = np.zeros(len(faces), bool)
            mask[keep] = True
            note(f"dropped {len(faces) - len(keep)} duplicate faces")
            faces, fmap = _compact_faces(faces, mask, fmap)
    if len(faces) == 0:
        raise ValueError(f"{name}: no faces are left after dropping degenerate and duplicate "
                         "ones.")

    # 5. unreferenced vertices (before the split, while indices are still input vertices).
    # Vertices merged away in step 2 are not counted again; vertices left without faces by
    # steps 3-4 are.
    used = np.zeros(len(verts), bool)
    used[faces.ravel()] = True
    if not used.all():
        merged_away = np.zeros(len(verts), bool)
        if n_dup:
            merged_away = rep != np.arange(len(verts))
        new = np.cumsum(used) - 1
        faces = new[faces]
        n_unused = int((~used & ~merged_away).sum())
        verts, vmap = verts[used], vmap[used]
        if n_unused:
            note(f"dropped {n_unused} unreferenced vertices")

    # 6. non-manifold edges and vertices: one vertex copy per fan
    inc = topology.incidence(faces)
    n_nm_edges = int((inc.face_count > 2).sum())
    label, label_vert = topology.corner_fans(faces, inc)
    fans = np.bincount(label_vert, minlength=len(verts))
    n_split = int((fans > 1).sum())
    if n_split:
        faces = label.reshape(-1, 3)
        vmap = vmap[label_vert]
        verts = verts[label_vert]
        if n_nm_edges:
            note(f"cut {n_nm_edges} non-manifold edges (more than two faces) into boundary")
        note(f"split {n_split} non-manifold vertices into {int(fans[fans > 1].sum())} copies "
             "(one per fan of faces)")

    # 7. orientation
    flip, n_bad = topology.orientation_flips(topology.incidence(faces))
    if n_bad:
        raise ValueError(f"{name}: {n_bad} components are non-orientable (a Moebius strip or "
                         "similar); the 1-form signature needs an orientation, and repair "
                         "cannot make one.")
    if flip.any():
        faces = faces.copy()
        faces[flip] = faces[flip][:, ::-1]
        note(f"reoriented {int(flip.sum())} faces for a consistent orientation")

    # 8. slivers
    if geometry.near_degenerate_faces(verts, faces).any():
        faces, n_flipped, left = flip_slivers(verts, faces)
        if n_flipped:
            note(f"flipped {n_flipped} edges of near-degenerate (sliver) faces (the longest "
                 "edge of each, with the face across it)")
        if len(left):
            raise ValueError(
                f"{name}: {len(left)} near-degenerate (sliver) faces that no edge flip fixes "
                f"(first: {left[:5].tolist()}): two of their corners nearly coincide, or the "
                "longest edge is on the boundary; merge those corners or remesh there in a mesh "
                "editor (e.g. MeshLab's merge close vertices), then load the file again.")

    try:
        return Mesh.from_arrays(verts, faces, name=name, vertex_map=vmap, face_map=fmap,
                                repairs=tuple(log))
    except ValueError as exc:  # e.g. a non-manifold edge whose sheets stay joined elsewhere
        raise ValueError(f"after repair ({'; '.join(log) or 'no changes'}) the mesh is still "
                         f"refused: {exc}") from exc


def flip_slivers(verts: np.ndarray, faces: np.ndarray, passes: int = 4):
    """Step 8 of the repair on a manifold, consistently oriented triangle list: flip the
    longest edge a -> b of each sliver (v, a, b) with the face (w, b, a) across it into
    (v, a, w), (v, w, b), where neither is a sliver and the edge v-w is new. Returns the faces
    (a copy), the number of flips and the indices of the slivers left."""
    faces = np.array(faces, dtype=np.int64)
    n_flipped = 0
    for _ in range(passes):
        ratio = geometry.degeneracy(verts, faces)
        bad = np.flatnonzero(ratio <= geometry.NEAR_DEGENERATE_RATIO)
        if not len(bad):
            break
        half = {(int(faces[i, j]), int(faces[i, (j + 1) % 3])): i
                for i in range(len(faces)) for j in range(3)}
        touched: set[int] = set()
        flips = 0
        for fi in bad[np.argsort(ratio[bad])]:
            if fi in touched:
                continue
            j = int(np.argmax(geometry.edge_lengths_sq(verts, faces[fi:fi + 1])[0]))
            a, b, v = (int(faces[fi, (j + k) % 3]) for k in range(3))
            other = half.get((b, a))
            if other is None or other in touched:
                continue
            w = next(int(x) for x in faces[other] if x not in (a, b))
            if w == v or (v, w) in half or (w, v) in half:
                continue
            new = np.array([[v, a, w], [v, w, b]])
            if (geometry.degeneracy(verts, new) <= geometry.NEAR_DEGENERATE_RATIO).any():
                continue
            for i in (fi, other):
                for k in range(3):
                    half.pop((int(faces[i, k]), int(faces[i, (k + 1) % 3])), None)
            faces[fi], faces[other] = new
            for i in (fi, other):
                for k in range(3):
                    half[(int(faces[i, k]), int(faces[i, (k + 1) % 3]))] = i
            touched.update((int(fi), int(other)))
            flips += 1
        n_flipped += flips
        if not flips:
            break
    left = np.flatnonzero(geometry.near_degenerate_faces(verts, faces))
    return faces, n_flipped, left


@takes_mesh
def largest_component(mesh: Mesh, report: Callable[[str], None] | None = None) -> Mesh:
    """The connected component of largest area (maps composed with the input's), reported."""
    if mesh.n_components == 1:
        return mesh
    comp = mesh.vertex_components
    face_comp = comp[mesh.faces[:, 0]]
    area = np.bincount(face_comp, weights=mesh.areas, minlength=mesh.n_components)
    best = int(np.argmax(area))
    keep_f = face_comp == best
    keep_v = comp == best
    new = np.cumsum(keep_v) - 1
    vmap = np.arange(mesh.n_verts) if mesh.vertex_map is None else mesh.vertex_map
    fmap = np.arange(mesh.n_faces) if mesh.face_map is None else mesh.face_map
    msg = (f"kept the largest of {mesh.n_components} components ({int(keep_v.sum())} of "
           f"{mesh.n_verts} vertices, {area[best] / area.sum():.1%} of the area)")
    (report or _warn)(f"{mesh.name}: {msg}")
    return Mesh.from_arrays(mesh.verts[keep_v], new[mesh.faces[keep_f]], name=mesh.name,
                            vertex_map=vmap[keep_v], face_map=fmap[keep_f],
                            repairs=mesh.repairs + (msg,))
