"""Diagnosis: everything about a mesh that the operators care about, without raising.

:func:`check_mesh` reads files that the strict loader refuses (the raw arrays, through trimesh
with ``process=False``) and counts every defect, so that a user sees all of them at once rather
than the first refusal. It also says whether :func:`jghks.load_mesh` accepts the mesh as it is,
and whether ``repair=True`` would, with the repairs that would be made.

Geometry (the circumcentric star0, Delaunay edges) is measured on the faces that are usable
(indices in range, finite corners, three distinct vertices, nonzero area); topology (genus,
beta1) is reported only where it is defined: a manifold, orientable surface.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from . import geometry, topology
from .container import Mesh
from .io import RawMesh, read_raw
from .repair import repair_arrays


@dataclasses.dataclass
class MeshReport:
    """What :func:`check_mesh` found. Counts are of the file's triangles and vertices."""

    name: str
    n_verts: int
    n_faces: int
    n_polygons: int = 0  # faces with more than three corners in the file (triangulated)
    nonfinite_vertices: int = 0
    out_of_range_faces: int = 0
    unreferenced_vertices: int = 0
    duplicate_vertices: int = 0  # extra copies of bitwise-equal positions
    collapsed_faces: int = 0  # faces that repeat a vertex index
    zero_area_faces: int = 0
    near_degenerate_faces: int = 0  # slivers with an area (zero-area ones not counted again)
    duplicate_faces: int = 0  # extra copies of the same vertex triple
    non_manifold_edges: int = 0
    non_manifold_vertices: int = 0
    misoriented_edges: int = 0
    orientable: bool | None = None
    components: int = 0
    boundary_loops: int | None = None
    euler_characteristic: int | None = None
    genus: int | None = None
    betti1: int | None = None
    nonpositive_star0: int | None = None  # vertices whose circumcentric dual area is <= 0
    non_delaunay_share: float | None = None  # interior edges with opposite angles > pi
    loads: bool = False  # the strict loader accepts it
    refusal: str | None = None  # the strict loader's message otherwise
    repairable: bool | None = None  # load_mesh(repair=True) succeeds (None: not tried)
    repairs: list[str] = dataclasses.field(default_factory=list)
    repair_refusal: str | None = None
    repaired_summary: str | None = None

    @property
    def ok(self) -> bool:
        """The mesh loads as it is (no repair needed)."""
        return self.loads

    @property
    def problems(self) -> list[str]:
        """One line per defect found. All but duplicate vertices (kept as distinct points,
        which the operators accept) stop the strict loader."""
        items = [
            (self.nonfinite_vertices, "vertices with NaN or infinite coordinates"),
            (self.out_of_range_faces, "faces with vertex indices out of range"),
            (self.duplicate_vertices, "duplicate vertices (bitwise-equal positions)"),
            (self.unreferenced_vertices, "unreferenced vertices"),
            (self.collapsed_faces, "faces that repeat a vertex"),
            (self.zero_area_faces, "zero-area faces"),
            (self.near_degenerate_faces, "near-degenerate (sliver) faces"),
            (self.duplicate_faces, "duplicate faces"),
            (self.non_manifold_edges, "non-manifold edges (more than two faces)"),
            (self.non_manifold_vertices, "non-manifold (pinched) vertices"),
            (self.misoriented_edges, "misoriented edges (inconsistent orientation)"),
        ]
        out = [f"{n} {what}" for n, what in items if n]
        # duplicates alone do not stop the loader (two distinct vertices at one point), but
        # they usually mean a seam that should be closed; they stay in the list as a warning
        if self.orientable is False:
            out.append("non-orientable surface")
        if self.n_faces == 0:
            out.append("no faces")
        return out

    def __str__(self) -> str:
        def opt(x, fmt="{}"):
            return "n/a" if x is None else fmt.format(x)

        lines = [
            f"{self.name}: {self.n_verts} vertices, {self.n_faces} triangles"
            + (f" ({self.n_polygons} polygons in the file, triangulated)" if self.n_polygons
               else ""),
            f"  components {self.components}, boundary loops {opt(self.boundary_loops)}, "
            f"chi {opt(self.euler_characteristic)}, genus {opt(self.genus)}, "
            f"beta1 {opt(self.betti1)}, orientable {opt(self.orientable)}",
            f"  non-finite vertices {self.nonfinite_vertices}, out-of-range faces "
            f"{self.out_of_range_faces}, unreferenced vertices {self.unreferenced_vertices}, "
            f"duplicate vertices {self.duplicate_vertices}",
            f"  collapsed faces {self.collapsed_faces}, zero-area faces {self.zero_area_faces}, "
            f"near-degenerate faces {self.near_degenerate_faces}, duplicate faces "
            f"{self.duplicate_faces}",
            f"  non-manifold edges {self.non_manifold_edges}, non-manifold vertices "
            f"{self.non_manifold_vertices}, misoriented edges {self.misoriented_edges}",
            f"  circumcentric star0 <= 0 at {opt(self.nonpositive_star0)} vertices "
            "(hodge0='dec' is refused there; the default 'mixed' is positive), "
            f"non-Delaunay edges {opt(self.non_delaunay_share, '{:.1%}')}",
        ]
        if self.loads:
            lines.append("  usable as it is" + (
                " (duplicate vertices kept as distinct; --repair merges them)"
                if self.duplicate_vertices else ""))
        else:
            lines.append(f"  refused: {self.refusal}")
            if self.repairable:
                lines.append("  usable with --repair / load_mesh(repair=True), which would:")
                lines += [f"    - {r}" for r in self.repairs]
                lines.append(f"    giving {self.repaired_summary}")
            elif self.repairable is False:
                lines.append(f"  not repairable: {self.repair_refusal}")
        return "\n".join(lines)


def check_mesh(mesh_or_path, *, try_repair: bool = True) -> MeshReport:
    """Diagnose a :class:`Mesh`, a ``trimesh.Trimesh``, a path (OBJ/OFF/PLY/STL) or a
    ``(verts, faces)`` pair.

    Never raises for a defective mesh: only for an unreadable file or unusable arguments
    (ValueError). ``try_repair`` also runs the repair on a copy, to report what it would do.
    """
    if hasattr(mesh_or_path, "vertices") and hasattr(mesh_or_path, "faces"):  # trimesh
        mesh_or_path = RawMesh(np.asarray(mesh_or_path.vertices, dtype=np.float64),
                               np.asarray(mesh_or_path.faces, dtype=np.int64), "trimesh")
    if isinstance(mesh_or_path, Mesh):
        raw = RawMesh(np.asarray(mesh_or_path.verts), np.asarray(mesh_or_path.faces),
                      mesh_or_path.name)
    elif isinstance(mesh_or_path, RawMesh):
        raw = mesh_or_path
    elif isinstance(mesh_or_path, (str, os.PathLike)):
        raw = read_raw(mesh_or_path)
    else:
        try:
            verts, faces = mesh_or_path
        except (TypeError, ValueError):
            raise ValueError("check_mesh takes a Mesh, a file path or a (verts, faces) pair, "
                             f"got {type(mesh_or_path).__name__}") from None
        raw = RawMesh(np.asarray(verts, float).reshape(-1, 3),
                      np.asarray(faces).astype(np.int64).reshape(-1, 3), "mesh")
    v, f = raw.verts, raw.faces
    rep = MeshReport(raw.name, len(v), len(f), n_polygons=raw.n_polygons)

    finite = np.isfinite(v).all(axis=1)
    rep.nonfinite_vertices = int((~finite).sum())
    in_range = ((f >= 0) & (f < len(v))).all(axis=1)
    rep.out_of_range_faces = int((~in_range).sum())
    fv = f[in_range]
    used = np.zeros(len(v), bool)
    used[fv.ravel()] = True
    rep.unreferenced_vertices = int((~used).sum())
    if len(v):
        rep.duplicate_vertices = len(v) - len(np.unique(v[finite] + 0.0, axis=0)) - int(
            (~finite).sum())
    collapsed = (fv[:, 0] == fv[:, 1]) | (fv[:, 1] == fv[:, 2]) | (fv[:, 2] == fv[:, 0])
    rep.collapsed_faces = int(collapsed.sum())
    good = ~collapsed & finite[fv].all(axis=1)
    ratio = np.ones(len(fv))  # twice the area over the longest edge squared, once
    ratio[good] = geometry.degeneracy(v, fv[good])
    thin = ratio <= geometry.DEGENERATE_RATIO
    rep.zero_area_faces = int(thin.sum())
    sliver = ratio <= geometry.NEAR_DEGENERATE_RATIO
    rep.near_degenerate_faces = int((sliver & ~thin).sum())
    if len(fv):
        rep.duplicate_faces = len(fv) - len(np.unique(np.sort(fv, axis=1), axis=0))

    # combinatorics on every in-range, non-collapsed face
    fc = fv[~collapsed]
    if len(fc):
        # compacted to the vertices these faces use, so isolated points are not components
        ids, inv = np.unique(fc, return_inverse=True)
        fc = inv.reshape(-1, 3)
        inc = topology.incidence(fc)
        rep.non_manifold_edges = int((inc.face_count > 2).sum())
        rep.non_manifold_vertices = len(topology.pinched_vertices(fc, len(ids), inc))
        rep.misoriented_edges = int(topology.misoriented_edges(inc).sum())
        rep.orientable = topology.is_orientable(inc)
        comp = topology.vertex_components(inc.edges, len(ids))
        rep.components = int(comp.max()) + 1
        manifold = rep.non_manifold_edges == 0 and rep.non_manifold_vertices == 0
        rep.euler_characteristic = len(ids) - len(inc.edges) + len(fc)
        if manifold:
            rep.boundary_loops = len(topology.boundary_loop_vertices(inc, len(ids)))
        if manifold and rep.orientable:
            _, loops, genus = topology.component_topology(fc, inc, comp)
            rep.genus = int(genus.sum())
            rep.betti1 = topology.betti1(loops, genus)
        # geometry on the faces with an area
        fg = fv[good & ~thin]
        if len(fg):
            star0 = geometry.dual_areas(v, fg, "dec")
            touched = np.zeros(len(v), bool)
            touched[fg.ravel()] = True
            rep.nonpositive_star0 = int((star0[touched] <= 0).sum())
            _, a, b = topology.interior_pairs(topology.incidence(fg))
            cot = geometry.cotangents(v, fg, geometry.face_areas(v, fg)).ravel()

            def opposite(s):  # the corner facing half-edge slot s
                return 3 * (s // 3) + (s % 3 + 2) % 3

            if len(a):
                w = cot[opposite(a)] + cot[opposite(b)]
                rep.non_delaunay_share = float(np.mean(w < -1e-12))

    try:
        Mesh.from_arrays(v, f, name=raw.name)
        rep.loads = True
    except ValueError as exc:
        rep.refusal = str(exc)
        if len(f) == 0:
            rep.refusal = f"{raw.name}: the mesh has no faces."
    if try_repair and not rep.loads:
        lines: list[str] = []
        try:
            # the report callback collects lines; the mesh's own .repairs has them without the
            # name prefix
            fixed = repair_arrays(v, f, raw.name, report=lines.append,
                                  n_polygons=raw.n_polygons)
            rep.repairable = True
            rep.repairs = list(fixed.repairs)
            rep.repaired_summary = fixed.summary()
        except ValueError as exc:
            rep.repairable = False
            rep.repair_refusal = str(exc)
    return rep
