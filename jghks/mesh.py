"""Triangle meshes: loading, validation and the combinatorics the operators need.

A :class:`Mesh` is built only through :func:`load_mesh` or :meth:`Mesh.from_arrays`; both
validate the input and refuse, with a :class:`ValueError` that names the defect, how often it
occurs and what to do, anything the operators cannot handle. Every array on a ``Mesh`` is a
read-only host numpy array; derived quantities are computed once, on first use.

Conventions (METHOD.md section 1):

- ``edges`` (e, 2): each edge runs from its lower to its higher vertex index, sorted
  lexicographically.
- ``face_edges[f, j]`` is the edge joining corners ``j`` and ``(j + 1) % 3`` of face ``f``;
  ``face_signs[f, j]`` is +1 when that edge's orientation agrees with the traversal
  corner j -> corner j+1, and -1 when it disagrees.
"""

from __future__ import annotations

import dataclasses
import functools
import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

# A face is "zero-area" when twice its area is below this fraction of its longest edge squared,
# i.e. its smallest angle is below about 1e-12 rad; cotangent weights are meaningless there.
_DEGENERATE_RATIO = 1e-12


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Mesh:
    """A validated, consistently oriented, manifold triangle mesh (immutable).

    Attributes:
        verts: (v, 3) float64 vertex positions, in the order of the input.
        faces: (f, 3) int64 vertex indices, consistently oriented.
        name: a label used in messages and metadata (the file name for loaded meshes).
        vertex_map: (v,) int64, for each vertex the index of the input vertex it came from
            (the identity unless the mesh was repaired or cut to a component), or None.
        face_map: (f,) int64, for each face the index of the input triangle it came from
            (triangles as trimesh gives them, polygons fan-triangulated), or None.
        repairs: what was changed on the way from the input, one line each (empty if nothing).
    """

    verts: np.ndarray
    faces: np.ndarray
    name: str = "mesh"
    vertex_map: np.ndarray | None = None
    face_map: np.ndarray | None = None
    repairs: tuple[str, ...] = ()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(cls, verts, faces, name: str = "mesh", *, vertex_map=None, face_map=None,
                    repairs=()) -> Mesh:
        """Build and validate a mesh from a (v, 3) array of positions and (f, 3) of indices.

        ``vertex_map`` / ``face_map`` / ``repairs`` record provenance (see the attributes); they
        are stored, not checked beyond their lengths.
        """
        verts = np.array(verts, dtype=np.float64)  # a copy: the caller's array stays theirs
        faces_in = np.asarray(faces)
        if verts.ndim != 2 or verts.shape[1] != 3:
            raise ValueError(f"{name}: verts must have shape (v, 3), got {verts.shape}.")
        if faces_in.ndim != 2 or faces_in.shape[1] != 3:
            raise ValueError(
                f"{name}: faces must have shape (f, 3) (triangles only), got {faces_in.shape}; "
                "triangulate polygons first (trimesh does this when loading)."
            )
        if faces_in.shape[0] == 0:
            raise ValueError(f"{name}: the mesh has no faces.")
        if not np.issubdtype(faces_in.dtype, np.integer):
            if not np.all(np.mod(faces_in, 1) == 0):
                raise ValueError(f"{name}: face indices must be integers.")
        maps = []
        for what, m, n in (("vertex_map", vertex_map, len(verts)),
                           ("face_map", face_map, len(faces_in))):
            if m is not None:
                m = np.asarray(m, dtype=np.int64)
                if m.shape != (n,):
                    raise ValueError(f"{name}: {what} must have shape ({n},), got {m.shape}.")
                m = _readonly(m)
            maps.append(m)
        mesh = cls(_readonly(verts), _readonly(faces_in.astype(np.int64)), name, maps[0],
                   maps[1], tuple(repairs))
        mesh._validate()
        return mesh

    @classmethod
    def _unchecked(cls, verts, faces, name: str = "mesh") -> Mesh:
        """A Mesh that skips validation: only for diagnosing and repairing defective input
        (jghks.diagnose, jghks.repair), whose combinatorial properties work on any faces."""
        return cls(_readonly(np.asarray(verts, np.float64)),
                   _readonly(np.asarray(faces, np.int64).reshape(-1, 3)), name)

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        v, f = self.verts, self.faces
        name = self.name
        bad = ~np.isfinite(v).all(axis=1)
        if bad.any():
            raise ValueError(
                f"{name}: {bad.sum()} vertices have NaN or infinite coordinates "
                f"(first: {np.flatnonzero(bad)[:5].tolist()}); fix or remove them before loading."
            )
        out = ((f < 0) | (f >= len(v))).any(axis=1)
        if out.any():
            raise ValueError(
                f"{name}: face indices outside [0, {len(v) - 1}] in {out.sum()} faces "
                f"(found [{f.min()}, {f.max()}], first faces: {np.flatnonzero(out)[:5].tolist()}); "
                "the face list does not match the vertex list (one-based indices?)."
            )
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
        if repeated.any():
            raise ValueError(
                f"{name}: {repeated.sum()} faces repeat a vertex (collapsed triangles, first: "
                f"{np.flatnonzero(repeated)[:5].tolist()}); remove them "
                "(e.g. trimesh's Trimesh.update_faces(mesh.nondegenerate_faces()))."
            )
        used = np.zeros(len(v), bool)
        used[f.ravel()] = True
        if not used.all():
            raise ValueError(
                f"{name}: {(~used).sum()} of {len(v)} vertices are referenced by no face "
                f"(first: {np.flatnonzero(~used)[:5].tolist()}); they would be isolated points "
                "with zero area. Remove them (e.g. trimesh's remove_unreferenced_vertices())."
            )
        longest2 = np.max(self._edge_vectors_sq, axis=1)
        thin = 2.0 * self.areas <= _DEGENERATE_RATIO * longest2
        if thin.any():
            raise ValueError(
                f"{name}: {thin.sum()} faces have zero area (collinear corners, first: "
                f"{np.flatnonzero(thin)[:5].tolist()}); cotangent weights are undefined there. "
                "Remove or collapse them (e.g. a mesh-repair tool), then reload."
            )
        counts = self._edge_face_count
        if counts.max() > 2:
            nm = int((counts > 2).sum())
            raise ValueError(
                f"{name}: {nm} non-manifold edges (shared by more than two faces; up to "
                f"{counts.max()}); the operators need a 2-manifold. Split or delete the extra "
                "faces (duplicate faces are a common cause)."
            )
        mis = self._misoriented_edges
        if mis.any():
            if not self._orientable:
                raise ValueError(
                    f"{name}: the surface is non-orientable ({mis.sum()} edges are traversed in "
                    "the same direction by both faces, and no choice of face orientations "
                    "removes them all); 1-forms need an orientable surface."
                )
            raise ValueError(
                f"{name}: inconsistent face orientation: {mis.sum()} interior edges are "
                "traversed in the same direction by both of their faces. The surface is "
                "orientable: reorient the faces consistently (e.g. trimesh.repair.fix_winding) "
                "and reload."
            )
        pinched = self._pinched_vertices
        if len(pinched):
            raise ValueError(
                f"{name}: {len(pinched)} non-manifold vertices (the faces around them form more "
                f"than one fan, first: {pinched[:5].tolist()}); split these vertices, one copy "
                "per fan, before computing."
            )

    # ------------------------------------------------------------------ geometry
    @functools.cached_property
    def _edge_vectors_sq(self) -> np.ndarray:
        p = self.verts[self.faces]
        return np.stack(
            [np.sum((p[:, (j + 1) % 3] - p[:, j]) ** 2, axis=1) for j in range(3)], axis=1
        )

    @functools.cached_property
    def face_normals_scaled(self) -> np.ndarray:
        """(f, 3) cross products (x_j - x_i) x (x_k - x_i): unit normal times twice the area."""
        p = self.verts[self.faces]
        return _readonly(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))

    @functools.cached_property
    def areas(self) -> np.ndarray:
        """(f,) triangle areas, in L^2."""
        return _readonly(0.5 * np.linalg.norm(self.face_normals_scaled, axis=1))

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        """(f, 3) unit normals (right-hand rule on the face order)."""
        return _readonly(self.face_normals_scaled / (2.0 * self.areas)[:, None])

    @property
    def total_area(self) -> float:
        return float(self.areas.sum())

    @functools.cached_property
    def cotangents(self) -> np.ndarray:
        """(f, 3) cotangent of the interior angle at each corner."""
        p = self.verts[self.faces]
        cots = []
        for j in range(3):
            u = p[:, (j + 1) % 3] - p[:, j]
            w = p[:, (j + 2) % 3] - p[:, j]
            cots.append(np.sum(u * w, axis=1) / (2.0 * self.areas))
        return _readonly(np.stack(cots, axis=1))

    @functools.cached_property
    def grad_barycentric(self) -> np.ndarray:
        """(f, 3, 3) ambient gradients of the three hat functions of each face, by corner.

        grad phi_i = n x (x_k - x_j) / (2 A) for the corner cycle (i, j, k).
        """
        p = self.verts[self.faces]
        n = self.face_normals
        g = [np.cross(n, p[:, (j + 2) % 3] - p[:, (j + 1) % 3]) for j in range(3)]
        return _readonly(np.stack(g, axis=1) / (2.0 * self.areas)[:, None, None])

    # ------------------------------------------------------------------ combinatorics
    @functools.cached_property
    def _halfedges(self) -> np.ndarray:
        """(3f, 2) directed edges corner j -> corner j+1, in face-major order."""
        f = self.faces
        return np.stack([f, np.roll(f, -1, axis=1)], axis=2).reshape(-1, 2)

    @functools.cached_property
    def _edge_index(self) -> tuple[np.ndarray, np.ndarray]:
        he = np.sort(self._halfedges, axis=1)
        edges, inverse = np.unique(he, axis=0, return_inverse=True)
        return edges, inverse.reshape(-1)

    @functools.cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) edges, lower -> higher vertex index, sorted."""
        return _readonly(self._edge_index[0])

    @functools.cached_property
    def face_edges(self) -> np.ndarray:
        """(f, 3) index of the edge joining corners j and j+1 of each face."""
        return _readonly(self._edge_index[1].reshape(-1, 3))

    @functools.cached_property
    def face_signs(self) -> np.ndarray:
        """(f, 3) +1 where the edge runs corner j -> j+1, -1 where it runs backwards."""
        he = self._halfedges
        return _readonly(np.where(he[:, 0] < he[:, 1], 1, -1).reshape(-1, 3).astype(np.int8))

    @functools.cached_property
    def _edge_face_count(self) -> np.ndarray:
        return np.bincount(self._edge_index[1], minlength=len(self._edge_index[0]))

    @functools.cached_property
    def _misoriented_edges(self) -> np.ndarray:
        """(e,) True where an interior edge is traversed the same way by both faces."""
        signed = np.bincount(
            self._edge_index[1], weights=self.face_signs.ravel().astype(float),
            minlength=len(self.edges),
        )
        return (self._edge_face_count == 2) & (signed != 0)

    @functools.cached_property
    def _edge_face_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every interior edge: (edge id, first face-corner slot, second face-corner slot).

        Slots index the flattened (3f,) half-edge array (slot // 3 is the face).
        """
        eid = self._edge_index[1]
        order = np.argsort(eid, kind="stable")
        counts = self._edge_face_count
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        interior = np.flatnonzero(counts == 2)
        return interior, order[starts[interior]], order[starts[interior] + 1]

    @functools.cached_property
    def _orientable(self) -> bool:
        # Orientation double cover: node (face, s) for s in {0, 1} means "face kept (0) or
        # flipped (1)". An interior edge whose two faces agree joins equal states, a misoriented
        # one joins opposite states. The surface is orientable iff no face's two states connect.
        e, a, b = self._edge_face_pairs
        fa, fb = a // 3, b // 3
        nf = len(self.faces)
        mis = self._misoriented_edges[e]
        rows = np.concatenate([fa, fa + nf])
        cols = np.concatenate([np.where(mis, fb + nf, fb), np.where(mis, fb, fb + nf)])
        g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * nf, 2 * nf))
        _, label = csgraph.connected_components(g, directed=False)
        return bool(np.all(label[:nf] != label[nf:]))

    @functools.cached_property
    def _pinched_vertices(self) -> np.ndarray:
        # Corners at the same vertex belong to one fan when their faces share an edge through
        # that vertex; a manifold vertex has exactly one fan.
        e, a, b = self._edge_face_pairs
        he = self._halfedges
        # Corner slots: corner c of face f is slot 3f + c, at vertex faces[f, c].
        # Half-edge slot s runs from corner s to corner next(s); link corners at both ends.
        def nxt(s):
            return 3 * (s // 3) + (s % 3 + 1) % 3

        # For slot a (u -> v) and b (the same edge, v -> u when consistently oriented).
        same = he[a, 0] == he[b, 0]
        a_tail, a_head = a, nxt(a)
        b_tail, b_head = b, nxt(b)
        r1 = a_tail
        c1 = np.where(same, b_tail, b_head)
        r2 = a_head
        c2 = np.where(same, b_head, b_tail)
        n = 3 * len(self.faces)
        g = sp.coo_matrix(
            (np.ones(2 * len(a)), (np.concatenate([r1, r2]), np.concatenate([c1, c2]))),
            shape=(n, n),
        )
        _, label = csgraph.connected_components(g, directed=False)
        pairs = np.unique(np.stack([self.faces.ravel(), label], axis=1), axis=0)
        fans = np.bincount(pairs[:, 0], minlength=len(self.verts))
        return np.flatnonzero(fans > 1)

    @functools.cached_property
    def boundary_edges(self) -> np.ndarray:
        """Indices of the edges that have a single incident face."""
        return _readonly(np.flatnonzero(self._edge_face_count == 1))

    @functools.cached_property
    def is_boundary_edge(self) -> np.ndarray:
        """(e,) bool mask of boundary edges."""
        return _readonly(self._edge_face_count == 1)

    @functools.cached_property
    def boundary_vertices(self) -> np.ndarray:
        """Sorted indices of the vertices on the boundary."""
        return _readonly(np.unique(self.edges[self.boundary_edges]))

    @functools.cached_property
    def is_boundary_vertex(self) -> np.ndarray:
        """(v,) bool mask of boundary vertices."""
        mask = np.zeros(len(self.verts), bool)
        mask[self.boundary_vertices] = True
        return _readonly(mask)

    @functools.cached_property
    def boundary_loops(self) -> tuple[np.ndarray, ...]:
        """The boundary loops, each an array of vertex indices in the order of the boundary's
        induced orientation (the surface on the left)."""
        he = self._halfedges[np.isin(self._edge_index[1], self.boundary_edges)]
        if len(he) == 0:
            return ()
        nxt = dict(zip(he[:, 0].tolist(), he[:, 1].tolist()))
        loops, seen = [], set()
        for start in he[:, 0].tolist():  # one step per boundary vertex, not per face or edge
            if start in seen:
                continue
            loop, v = [], start
            while v not in seen:
                seen.add(v)
                loop.append(v)
                v = nxt[v]
            loops.append(_readonly(np.array(loop, dtype=np.int64)))
        return tuple(loops)

    @functools.cached_property
    def vertex_components(self) -> np.ndarray:
        """(v,) label of the connected component of each vertex, 0-based."""
        e = self.edges
        n = len(self.verts)
        g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        return _readonly(csgraph.connected_components(g, directed=False)[1])

    # ------------------------------------------------------------------ topology
    @property
    def n_verts(self) -> int:
        return len(self.verts)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_components(self) -> int:
        """beta_0: the number of connected components."""
        return int(self.vertex_components.max()) + 1

    @property
    def euler_characteristic(self) -> int:
        """chi = v - e + f."""
        return self.n_verts - self.n_edges + self.n_faces

    @functools.cached_property
    def _per_component(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per component: Euler characteristic, boundary loop count, genus."""
        c = self.vertex_components
        nc = self.n_components
        chi = (
            np.bincount(c, minlength=nc)
            - np.bincount(c[self.edges[:, 0]], minlength=nc)
            + np.bincount(c[self.faces[:, 0]], minlength=nc)
        )
        loops = np.bincount(
            [c[loop[0]] for loop in self.boundary_loops], minlength=nc
        ).astype(np.int64)
        genus = (2 - loops - chi) // 2
        return chi, loops, genus

    @property
    def n_boundary_loops(self) -> int:
        return len(self.boundary_loops)

    @property
    def genus(self) -> int:
        """Total genus (sum over components): chi_c = 2 - 2 g_c - b_c."""
        return int(self._per_component[2].sum())

    @property
    def betti1(self) -> int:
        """beta_1 = sum over components of 2 g + max(b - 1, 0): the number of harmonic 1-forms
        (zero eigenvalues of the 1-form Laplacian with absolute boundary conditions)."""
        _, loops, genus = self._per_component
        return int(np.sum(2 * genus + np.maximum(loops - 1, 0)))

    @property
    def is_closed(self) -> bool:
        return len(self.boundary_edges) == 0

    def summary(self) -> str:
        """One line: counts and topology."""
        return (
            f"{self.name}: {self.n_verts} vertices, {self.n_edges} edges, {self.n_faces} faces; "
            f"components {self.n_components}, boundary loops {self.n_boundary_loops}, "
            f"genus {self.genus}, chi {self.euler_characteristic}, beta1 {self.betti1}"
        )

    def __repr__(self) -> str:
        return f"Mesh({self.summary()})"


_FORMATS = {".obj", ".off", ".ply", ".stl"}


@dataclasses.dataclass(frozen=True)
class RawMesh:
    """What a file holds, before any validation: positions, triangles, and how many of the
    file's faces were polygons (fan-triangulated by trimesh)."""

    verts: np.ndarray
    faces: np.ndarray
    name: str
    n_polygons: int = 0  # faces with more than three corners in the file (OBJ/OFF; 0 if unknown)
    n_file_faces: int = 0  # faces in the file as written (OBJ/OFF; triangles otherwise)


def _count_polygons(path: str, ext: str) -> tuple[int, int]:
    """(faces with > 3 corners, faces) as written in an OBJ or OFF file; (0, 0) otherwise.

    trimesh triangulates polygons silently; this counts them so that the report can say so.
    """
    sizes = []
    try:
        with open(path, "rb") as fh:
            if ext == ".obj":
                for line in fh:
                    if line.startswith(b"f ") or line.startswith(b"f\t"):
                        sizes.append(len(line.split()) - 1)
            elif ext == ".off":
                tokens = [ln.split(b"#")[0].split() for ln in fh]
                tokens = [t for t in tokens if t]
                head = 1 if tokens and tokens[0][0].upper().endswith(b"OFF") else 0
                if tokens and len(tokens[0]) > 1 and head:  # "OFF v f e" on one line
                    counts = tokens[0][1:]
                    head = 1
                else:
                    counts = tokens[head]
                    head += 1
                nv, nf = int(counts[0]), int(counts[1])
                sizes = [int(t[0]) for t in tokens[head + nv: head + nv + nf]]
    except (OSError, ValueError, IndexError):
        return 0, 0
    sizes = np.asarray(sizes, dtype=np.int64)
    return int(np.sum(sizes > 3)), int(len(sizes))


def read_raw(path: str | os.PathLike) -> RawMesh:
    """Read a mesh file's arrays through trimesh, validating nothing but readability.

    ``process=False, maintain_order=True``: vertices are neither merged, reordered nor split at
    texture seams. STL stores every triangle with its own corners; for it alone, coincident
    corners are merged (that is the format, not a defect).
    """
    import trimesh

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    name = os.path.basename(path)
    if ext not in _FORMATS:
        raise ValueError(f"{name}: unsupported format {ext!r}; use one of {sorted(_FORMATS)}.")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file.")
    try:
        loaded = trimesh.load(
            path, process=False, maintain_order=True, skip_materials=True, force="mesh"
        )
        verts = np.asarray(loaded.vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ValueError(f"{name}: could not be read as {ext[1:].upper()}: {exc}") from exc
    if ext == ".stl" and len(verts):
        verts, inverse = np.unique(verts, axis=0, return_inverse=True)
        faces = inverse.reshape(-1)[faces]
    n_poly, n_file = _count_polygons(path, ext)
    return RawMesh(verts, faces, name, n_poly, n_file or len(faces))


def load_mesh(path: str | os.PathLike, repair: bool = False,
              report=None) -> Mesh:
    """Load an OBJ, OFF, PLY or STL file through trimesh, keeping the file's vertex order.

    Vertices are not merged, reordered or split at texture seams (``process=False``,
    ``maintain_order=True``, materials skipped), so indices refer to the file's vertices.
    STL stores every triangle with its own corners; for it alone, coincident corners are merged.
    Polygons are fan-triangulated by trimesh; that is reported (``report`` or a
    :class:`jghks.repair.RepairWarning`) and kept in ``mesh.repairs``. The result is validated
    like :meth:`Mesh.from_arrays`.

    ``repair=True`` first runs :func:`jghks.repair.repair_arrays` (merge duplicate vertices,
    drop degenerate / duplicate faces and unreferenced vertices, cut non-manifold edges, split
    pinched vertices, make the orientation consistent); every change is reported through
    ``report`` (a callable taking one line; default: a :class:`jghks.repair.RepairWarning`) and
    kept in ``mesh.repairs``, and ``mesh.vertex_map`` maps the result back to the file.
    """
    raw = read_raw(path)
    if len(raw.faces) == 0:
        raise ValueError(f"{raw.name}: the file contains no triangles"
                         + (f" (only {len(raw.verts)} vertices)." if len(raw.verts) else "."))
    if repair:
        from .repair import repair_raw

        return repair_raw(raw, report=report)
    notes = ()
    if raw.n_polygons:
        # trimesh has already triangulated them; say so rather than change them silently
        from .repair import polygon_note

        notes = (polygon_note(raw.n_polygons),)
        (report or _polygon_warning)(f"{raw.name}: {notes[0]}")
    return Mesh.from_arrays(raw.verts, raw.faces, name=raw.name, repairs=notes)


def _polygon_warning(msg: str) -> None:
    import warnings

    from .repair import RepairWarning

    warnings.warn(msg, RepairWarning, stacklevel=3)
