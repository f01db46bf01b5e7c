"""The mesh container: validated arrays and the quantities derived from them, cached.

A :class:`Mesh` is built only through :func:`jghks.load_mesh` or :meth:`Mesh.from_arrays`; both
validate the input and refuse, with a :class:`ValueError` that names the defect, how often it
occurs and what to do, anything the operators cannot handle. Every array on a ``Mesh`` is a
read-only host numpy array; derived quantities are computed once, on first use, by the free
functions of :mod:`jghks.mesh.topology` and :mod:`jghks.mesh.geometry`.

Conventions (docs/method.md §1):

- ``edges`` (e, 2): each edge runs from its lower to its higher vertex index, sorted
  lexicographically.
- ``face_edges[f, j]`` is the edge joining corners ``j`` and ``(j + 1) % 3`` of face ``f``;
  ``face_signs[f, j]`` is +1 when that edge's orientation agrees with the traversal
  corner j -> corner j+1, and -1 when it disagrees.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import warnings

import numpy as np

from . import geometry, topology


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
        verts, faces_in = _as_numbers(verts, "verts", name), _as_numbers(faces, "faces", name)
        verts = np.array(verts, dtype=np.float64)  # a copy: the caller's array stays theirs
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
        if mesh.n_faces > 1 and np.unique(mesh.faces).size == 3 * mesh.n_faces:
            warnings.warn(
                f"{name}: a triangle soup: no vertex is shared by two faces, so every face is a "
                "surface of its own (an OBJ with texture seams read with process=False gives "
                "this). Merge coincident vertices first: jghks.load_mesh(path, repair=True), "
                "or trimesh's merge_vertices().", MeshWarning, stacklevel=2)
        return mesh

    @classmethod
    def from_trimesh(cls, mesh, name: str | None = None) -> Mesh:
        """A :class:`Mesh` of a ``trimesh.Trimesh`` (its ``vertices`` and ``faces``, as they are:
        nothing merged or reordered), validated like :meth:`from_arrays`. The name is ``name``,
        else the file name trimesh recorded, else "trimesh"."""
        meta = getattr(mesh, "metadata", None) or {}
        return cls.from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                               name=name or meta.get("file_name") or "trimesh")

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
        extent = float(np.max(np.abs(v))) if v.size else 0.0
        if extent > 1e100 or 0.0 < extent < 1e-100:
            raise ValueError(
                f"{name}: coordinates of magnitude {extent:.3g}: areas and the Laplacians' "
                "entries would overflow or underflow float64 there; rescale the mesh (to unit "
                "size, say: every signature scales by a known power of the length unit).")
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
                f"{np.flatnonzero(repeated)[:5].tolist()}); {_REPAIR} "
                "drops them."
            )
        used = np.zeros(len(v), bool)
        used[f.ravel()] = True
        if not used.all():
            raise ValueError(
                f"{name}: {(~used).sum()} of {len(v)} vertices are referenced by no face "
                f"(first: {np.flatnonzero(~used)[:5].tolist()}); they would be isolated points "
                f"with zero area. {_REPAIR} drops them."
            )
        ratio = geometry.degeneracy(v, f)  # one pass for both the zero-area and the sliver test
        thin = ratio <= geometry.DEGENERATE_RATIO
        if thin.any():
            raise ValueError(
                f"{name}: {thin.sum()} faces have zero area (collinear corners, first: "
                f"{np.flatnonzero(thin)[:5].tolist()}); cotangent weights are undefined there. "
                f"{_REPAIR} drops them."
            )
        sliver = ratio <= geometry.NEAR_DEGENERATE_RATIO
        if sliver.any():
            raise ValueError(
                f"{name}: {sliver.sum()} near-degenerate (sliver) faces (twice the area below "
                f"{geometry.NEAR_DEGENERATE_RATIO:g} of the longest edge squared, first: "
                f"{np.flatnonzero(sliver)[:5].tolist()}); their cotangent weights make the "
                "Laplacians too ill-conditioned to solve. Run jghks check on the file to see "
                f"them; {_REPAIR} flips them away."
            )
        counts = self.edge_face_count
        if counts.max() > 2:
            nm = int((counts > 2).sum())
            raise ValueError(
                f"{name}: {nm} non-manifold edges (shared by more than two faces; up to "
                f"{counts.max()}); the operators need a 2-manifold. "
                f"{_REPAIR} drops duplicate faces and cuts such edges apart."
            )
        inc = self.incidence
        mis = topology.misoriented_edges(inc)
        if mis.any():
            if not topology.is_orientable(inc):
                raise ValueError(
                    f"{name}: the surface is non-orientable ({mis.sum()} edges are traversed in "
                    "the same direction by both faces, and no choice of face orientations "
                    "removes them all); 1-forms need an orientable surface."
                )
            raise ValueError(
                f"{name}: inconsistent face orientation: {mis.sum()} interior edges are "
                "traversed in the same direction by both of their faces. The surface is "
                f"orientable: {_REPAIR} reorients the faces consistently."
            )
        pinched = topology.pinched_vertices(f, len(v), inc)
        if len(pinched):
            raise ValueError(
                f"{name}: {len(pinched)} non-manifold vertices (the faces around them form more "
                f"than one fan, first: {pinched[:5].tolist()}); {_REPAIR} "
                "splits them, one copy per fan."
            )

    # ------------------------------------------------------------------ geometry
    @functools.cached_property
    def edge_lengths_sq(self) -> np.ndarray:
        """(f, 3) squared length of the edge corner j -> j+1 of each face (L^2)."""
        return _readonly(geometry.edge_lengths_sq(self.verts, self.faces))

    @functools.cached_property
    def face_normals_scaled(self) -> np.ndarray:
        """(f, 3) cross products (x_j - x_i) x (x_k - x_i): unit normal times twice the area."""
        return _readonly(geometry.scaled_normals(self.verts, self.faces))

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
        return _readonly(geometry.cotangents(self.verts, self.faces, self.areas))

    @functools.cached_property
    def grad_barycentric(self) -> np.ndarray:
        """(f, 3, 3) ambient gradients of the three hat functions of each face, by corner.

        grad phi_i = n x (x_k - x_j) / (2 A) for the corner cycle (i, j, k).
        """
        p = self.verts[self.faces]
        n = self.face_normals
        g = [np.cross(n, p[:, (j + 2) % 3] - p[:, (j + 1) % 3]) for j in range(3)]
        return _readonly(np.stack(g, axis=1) / (2.0 * self.areas)[:, None, None])

    @functools.cached_property
    def sha256(self) -> str:
        """SHA-256 of the positions (float64) and faces (int64): identifies the content (two
        poses with the same connectivity differ), e.g. in a solve record or a cache key."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.verts, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(self.faces, dtype="<i8").tobytes())
        return h.hexdigest()

    # ------------------------------------------------------------------ combinatorics
    @functools.cached_property
    def incidence(self) -> topology.Incidence:
        """Edges and face-edge incidence (:func:`jghks.mesh.topology.incidence`)."""
        return topology.incidence(self.faces)

    @functools.cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) edges, lower -> higher vertex index, sorted."""
        return _readonly(self.incidence.edges)

    @functools.cached_property
    def face_edges(self) -> np.ndarray:
        """(f, 3) index of the edge joining corners j and j+1 of each face."""
        return _readonly(self.incidence.face_edges)

    @functools.cached_property
    def face_signs(self) -> np.ndarray:
        """(f, 3) +1 where the edge runs corner j -> j+1, -1 where it runs backwards."""
        return _readonly(self.incidence.face_signs)

    @functools.cached_property
    def edge_face_count(self) -> np.ndarray:
        """(e,) number of faces of each edge (1 on the boundary, 2 inside)."""
        return _readonly(self.incidence.face_count)

    @functools.cached_property
    def boundary_edges(self) -> np.ndarray:
        """Indices of the edges that have a single incident face."""
        return _readonly(np.flatnonzero(self.edge_face_count == 1))

    @functools.cached_property
    def is_boundary_edge(self) -> np.ndarray:
        """(e,) bool mask of boundary edges."""
        return _readonly(self.edge_face_count == 1)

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
        return tuple(_readonly(loop) for loop in topology.boundary_loops(self.incidence))

    @functools.cached_property
    def vertex_components(self) -> np.ndarray:
        """(v,) label of the connected component of each vertex, 0-based."""
        return _readonly(topology.vertex_components(self.edges, self.n_verts))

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
        return topology.component_topology(self.faces, self.incidence, self.vertex_components)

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
        return topology.betti1(loops, genus)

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


#: How to fix what :func:`jghks.repair_arrays` fixes, in messages (API and command line).
_REPAIR = "jghks.load_mesh(path, repair=True) (on the command line: --repair)"


class MeshWarning(UserWarning):
    """The mesh is valid but probably not what was meant (e.g. a triangle soup)."""


def as_mesh(mesh) -> Mesh:
    """``mesh`` itself, or a ``trimesh.Trimesh`` (anything with ``vertices`` and ``faces``) as a
    :class:`Mesh` (:meth:`Mesh.from_trimesh`); a ValueError for anything else."""
    if isinstance(mesh, Mesh):
        return mesh
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        return Mesh.from_trimesh(mesh)
    raise ValueError(f"expected a jghks.Mesh or a trimesh.Trimesh, got {type(mesh).__name__} "
                     "(build one with jghks.load_mesh(path) or jghks.Mesh.from_arrays(v, f))")


def takes_mesh(func):
    """Let ``func``'s first argument be a :class:`Mesh` or a ``trimesh.Trimesh``
    (:func:`as_mesh`)."""

    @functools.wraps(func)
    def wrapper(mesh, *args, **kwargs):
        return func(as_mesh(mesh), *args, **kwargs)

    return wrapper


def _as_numbers(x, what: str, name: str) -> np.ndarray:
    """``x`` as a real numeric array, or a ValueError saying what it is (complex
    vertices and text faces are refused, not converted))."""
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: {what} is not an array of numbers ({exc}).") from None
    if arr.dtype.kind == "c":
        raise ValueError(f"{name}: {what} is complex; give real coordinates and indices.")
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{name}: {what} must be numbers, got an array of {arr.dtype} "
                         f"(dtype kind {arr.dtype.kind!r}).")
    return arr
