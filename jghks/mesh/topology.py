"""Combinatorics of a triangle list, as free functions of ``faces`` ((f, 3) int64 indices).

Nothing here needs positions, and nothing assumes the faces are valid: the functions work on
defective input too (non-manifold edges, misoriented or pinched fans), which is how
:class:`jghks.Mesh` validates, :mod:`jghks.mesh.repair` repairs and :mod:`jghks.mesh.diagnose`
counts, all through the same code. Conventions (docs/method.md §1):

- half-edge ``s`` of the flattened (3f,) list runs from corner ``s % 3`` to corner
  ``(s % 3 + 1) % 3`` of face ``s // 3`` (face-major order);
- ``edges`` (e, 2) run from the lower to the higher vertex index, sorted lexicographically;
- ``face_edges[f, j]`` is the edge joining corners j and j+1; ``face_signs[f, j]`` is +1 when the
  edge runs corner j -> j+1 and -1 when it runs backwards.

The first step, :func:`incidence`, is computed once per face list and passed to the others.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph


@dataclasses.dataclass(frozen=True, eq=False)
class Incidence:
    """Edges of a face list and how the faces use them (see the module docstring).

    Attributes:
        halfedges: (3f, 2) directed edges corner j -> corner j+1, face-major.
        edges: (e, 2) undirected edges, lower -> higher vertex index, sorted.
        face_edges: (f, 3) edge of each half-edge.
        face_signs: (f, 3) int8, +1 / -1: the edge agrees / disagrees with the half-edge.
        face_count: (e,) number of faces using each edge (1 boundary, 2 interior, > 2
            non-manifold).
    """

    halfedges: np.ndarray
    edges: np.ndarray
    face_edges: np.ndarray
    face_signs: np.ndarray
    face_count: np.ndarray

    @property
    def edge_of_halfedge(self) -> np.ndarray:
        """(3f,) edge index of every half-edge."""
        return self.face_edges.reshape(-1)


def incidence(faces: np.ndarray) -> Incidence:
    """Edges, face-edge incidence, signs and face counts of ``faces`` (f, 3)."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    he = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    edges, inverse = np.unique(np.sort(he, axis=1), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    signs = np.where(he[:, 0] < he[:, 1], 1, -1).astype(np.int8).reshape(-1, 3)
    count = np.bincount(inverse, minlength=len(edges))
    return Incidence(he, edges.reshape(-1, 2), inverse.reshape(-1, 3), signs, count)


def _next_slot(s: np.ndarray) -> np.ndarray:
    """The half-edge (and corner) slot after ``s`` in its face."""
    return 3 * (s // 3) + (s % 3 + 1) % 3


def interior_pairs(inc: Incidence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every edge of exactly two faces: (edge id, first half-edge slot, second slot)."""
    eid = inc.edge_of_halfedge
    order = np.argsort(eid, kind="stable")
    starts = np.concatenate([[0], np.cumsum(inc.face_count)[:-1]]).astype(np.int64)
    interior = np.flatnonzero(inc.face_count == 2)
    return interior, order[starts[interior]], order[starts[interior] + 1]


def misoriented_edges(inc: Incidence) -> np.ndarray:
    """(e,) True where an edge of two faces is traversed the same way by both."""
    signed = np.bincount(inc.edge_of_halfedge, weights=inc.face_signs.ravel().astype(float),
                         minlength=len(inc.edges))
    return (inc.face_count == 2) & (signed != 0)


def _components(n: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return csgraph.connected_components(g, directed=False)[1]


def orientation_cover(inc: Incidence) -> np.ndarray:
    """(2f,) component labels of the orientation double cover.

    Node f means "face f kept", f + nf "face f flipped". An edge of two faces whose faces agree
    joins equal states, a misoriented one opposite states. A component of faces is orientable
    iff no face's two states share a label.
    """
    e, a, b = interior_pairs(inc)
    fa, fb = a // 3, b // 3
    nf = len(inc.face_edges)
    mis = misoriented_edges(inc)[e]
    rows = np.concatenate([fa, fa + nf])
    cols = np.concatenate([np.where(mis, fb + nf, fb), np.where(mis, fb, fb + nf)])
    return _components(2 * nf, rows, cols)


def is_orientable(inc: Incidence) -> bool:
    """Whether some choice of face orientations makes every two-face edge consistent."""
    label = orientation_cover(inc)
    nf = len(inc.face_edges)
    return bool(np.all(label[:nf] != label[nf:]))


def orientation_flips(inc: Incidence) -> tuple[np.ndarray, int]:
    """(faces to flip, (f,) bool; number of non-orientable components).

    In each component of the double cover the sheet holding more "kept" nodes wins, so the
    fewest faces flip; faces of non-orientable components are never flipped.
    """
    label = orientation_cover(inc)
    nf = len(inc.face_edges)
    keep_label, flip_label = label[:nf], label[nf:]
    bad = keep_label == flip_label
    n_bad = len(np.unique(keep_label[bad]))
    kept_nodes = np.bincount(keep_label, minlength=label.max() + 1)
    flip = (kept_nodes[flip_label] > kept_nodes[keep_label]) | (
        (kept_nodes[flip_label] == kept_nodes[keep_label]) & (flip_label < keep_label))
    return flip & ~bad, n_bad


def corner_fans(faces: np.ndarray, inc: Incidence) -> tuple[np.ndarray, np.ndarray]:
    """(3f,) a fan id per face corner, and (fans,) the vertex of each fan.

    Corners at one vertex share an id when their faces are joined, around that vertex, through
    edges of exactly two faces (whatever their orientation). A manifold vertex has one fan;
    relabelling corners by fan cuts non-manifold edges and splits pinched vertices. Fans are
    numbered by vertex, then by first appearance, so that on a manifold mesh fan i is vertex i.
    """
    _, a, b = interior_pairs(inc)
    he = inc.halfedges
    same = he[a, 0] == he[b, 0]  # misoriented pair: the tails coincide
    rows = np.concatenate([a, _next_slot(a)])
    cols = np.concatenate([np.where(same, b, _next_slot(b)), np.where(same, _next_slot(b), b)])
    n = 3 * len(inc.face_edges)
    label = _components(n, rows, cols)
    first = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, label, np.arange(n))
    vert_of_label = np.asarray(faces).ravel()[first]
    order = np.lexsort((first, vert_of_label))
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[label], vert_of_label[order]


def pinched_vertices(faces: np.ndarray, n_verts: int, inc: Incidence) -> np.ndarray:
    """Sorted vertices whose corners form more than one fan (non-manifold vertices)."""
    _, vert_of_fan = corner_fans(faces, inc)
    return np.flatnonzero(np.bincount(vert_of_fan, minlength=n_verts) > 1)


def vertex_components(edges: np.ndarray, n_verts: int) -> np.ndarray:
    """(v,) 0-based connected-component label of each vertex (through edges)."""
    return _components(n_verts, edges[:, 0], edges[:, 1])


def face_components(inc: Incidence) -> np.ndarray:
    """(f,) component label of each face, faces joined through any shared edge."""
    nf = len(inc.face_edges)
    face_of = np.repeat(np.arange(nf), 3)
    by_edge = sp.coo_matrix((np.ones(3 * nf), (face_of, inc.edge_of_halfedge)),
                            shape=(nf, len(inc.edges))).tocsr()
    adj = (by_edge @ by_edge.T).tocoo()
    return _components(nf, adj.row, adj.col)


def boundary_loops(inc: Incidence) -> tuple[np.ndarray, ...]:
    """Boundary loops of a manifold, consistently oriented face list: each a (n,) array of
    vertices in the order of the boundary's induced orientation (the surface on the left)."""
    he = inc.halfedges[inc.face_count[inc.edge_of_halfedge] == 1]
    if len(he) == 0:
        return ()
    nxt = dict(zip(he[:, 0].tolist(), he[:, 1].tolist()))
    loops, seen = [], set()
    for start in he[:, 0].tolist():  # one step per boundary vertex
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(np.array(loop, dtype=np.int64))
    return tuple(loops)


def boundary_loop_vertices(inc: Incidence, n_verts: int) -> np.ndarray:
    """One vertex per boundary loop: the components of the graph of boundary edges (the loops,
    on a manifold face list; independent of the orientation, unlike :func:`boundary_loops`)."""
    b = inc.edges[inc.face_count == 1]
    if len(b) == 0:
        return np.zeros(0, np.int64)
    label = _components(n_verts, b[:, 0], b[:, 1])
    _, first = np.unique(label[b[:, 0]], return_index=True)
    return b[first, 0]


def component_topology(faces: np.ndarray, inc: Incidence, components: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per component of a manifold face list: (Euler characteristic, boundary loops, genus).

    ``components`` is :func:`vertex_components`; chi_c = v_c - e_c + f_c = 2 - 2 g_c - b_c.
    """
    nc = int(components.max()) + 1 if len(components) else 0
    chi = (np.bincount(components, minlength=nc)
           - np.bincount(components[inc.edges[:, 0]], minlength=nc)
           + np.bincount(components[np.asarray(faces)[:, 0]], minlength=nc))
    loops = np.bincount(components[boundary_loop_vertices(inc, len(components))],
                        minlength=nc).astype(np.int64)
    genus = (2 - loops - chi) // 2
    return chi, loops, genus


def betti1(loops: np.ndarray, genus: np.ndarray) -> int:
    """beta_1 = sum over components of 2 g + max(b - 1, 0): the number of harmonic 1-forms
    with absolute boundary conditions."""
    return int(np.sum(2 * genus + np.maximum(loops - 1, 0)))


def breadth_first_forest(n_nodes: int, ends: np.ndarray, ids: np.ndarray,
                         roots_first: np.ndarray):
    """A breadth-first spanning forest of the graph on ``n_nodes`` nodes with edges
    ``ends`` (m, 2) named ``ids`` (m,), loops and repeats allowed. Each component is rooted at
    the first of its nodes in ``roots_first`` when it holds one, else at its smallest node.

    Returns ``(order, parent_edge)``: the nodes in breadth-first order (roots first in their
    component) and, for each node, the id of the edge to its parent (-1 at a root)."""
    a, b = ends[:, 0], ends[:, 1]
    real = a != b
    a, b, ids = a[real], b[real], ids[real]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n_nodes + hi
    key, first = np.unique(key, return_index=True)  # one edge of each repeated pair
    lo, hi, ids = lo[first], hi[first], ids[first]
    label = _components(n_nodes, lo, hi)
    n_comp = int(label.max()) + 1 if n_nodes else 0
    root = np.full(n_comp, -1, dtype=np.int64)
    given = np.asarray(roots_first, dtype=np.int64)
    for r in given[::-1]:  # the first given root of a component wins
        root[label[r]] = r
    unrooted = root < 0
    if unrooted.any():
        smallest = np.full(n_comp, n_nodes, dtype=np.int64)
        np.minimum.at(smallest, label, np.arange(n_nodes))
        root[unrooted] = smallest[unrooted]
    # one breadth-first search from a super-root joined to every component's root
    s = n_nodes
    rows = np.concatenate([lo, np.full(n_comp, s)])
    cols = np.concatenate([hi, root])
    H = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_nodes + 1, n_nodes + 1))
    order, pred = csgraph.breadth_first_order(H, s, directed=False, return_predecessors=True)
    order, pred = order[1:], pred[:n_nodes]
    parent_edge = np.full(n_nodes, -1, dtype=np.int64)
    child = np.flatnonzero((pred >= 0) & (pred != s))
    p = pred[child]
    want = np.minimum(child, p) * n_nodes + np.maximum(child, p)
    parent_edge[child] = ids[np.searchsorted(key, want)]
    return order, parent_edge
