"""Closed 1-forms that are not exact: a basis of the first cohomology, by a tree-cotree
decomposition (Eppstein 2003; Erickson & Whittlesey 2005).

Works on the (restricted) coboundaries alone, ``D0`` (e', v') and ``D1`` (f, e'), so the same
code serves absolute conditions (every edge and vertex) and relative ones (boundary edges and
vertices dropped: an edge with a dropped end is an edge to a *ground* node, one with both ends
dropped a loop at it):

- a spanning forest T of the primal graph (vertices, ground, kept edges): every cochain is,
  up to an exact one, zero on T, so the exact forms are what T carries;
- a spanning forest C of the dual graph (faces, an *outside* node for kept edges of one face,
  the kept edges not in T);
- the kept edges in neither are the generators, one per dimension of the cohomology. For
  generator g, the cochain that is 1 on g, 0 on T and the other generators and closed
  (``D1 z = 0``) is found on C from the leaves of the dual forest to its roots: each face's
  row fixes the edge to its parent, a sparse triangular solve. The row of a root face is then
  implied (on a component with no outside node the face rows sum to zero).

The result is exact integer arithmetic in float64 (entries 0, +-1 and sums of them).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..mesh import topology


def _ends(D: sp.csc_matrix | sp.csr_matrix, pad: int) -> np.ndarray:
    """(rows, 2) the column indices of each row's nonzeros (at most two), ``pad`` where a row
    has fewer; a row with more than two is a ValueError."""
    D = sp.csr_matrix(D)
    count = np.diff(D.indptr)
    if count.size and count.max() > 2:
        raise ValueError("a row with more than two entries: not a graph's incidence")
    ends = np.full((D.shape[0], 2), pad, dtype=np.int64)
    has = count >= 1
    ends[has, 0] = D.indices[D.indptr[:-1][has]]
    two = count == 2
    ends[two, 1] = D.indices[D.indptr[:-1][two] + 1]
    return ends


def closed_forms(D0: sp.spmatrix, D1: sp.spmatrix) -> np.ndarray:
    """(e', g) closed 1-forms (``D1 z = 0``), one per generator of the cohomology
    ``ker D1 / range D0``, linearly independent modulo exact forms.

    ``D0``: (e', v') vertex-to-edge coboundary, rows with at most two entries (an edge with a
    dropped end has one, or none); ``D1``: (f, e') edge-to-face coboundary, columns with at
    most two entries (an edge of one face has one). g = e' - rank(D0) - rank(D1).
    """
    ne, nv = D0.shape
    nf = D1.shape[0]
    # the primal forest: vertices 0..v'-1, the ground node v' for dropped ends
    ground = nv
    vends = _ends(D0, ground)
    _, tree_edge = topology.breadth_first_forest(nv + 1, vends, np.arange(ne),
                                                 np.array([ground]))
    in_tree = np.zeros(ne, bool)
    in_tree[tree_edge[tree_edge >= 0]] = True
    # the dual forest on the rest: faces 0..f-1, the outside node f for edges of one face
    outside = nf
    fends = _ends(sp.csc_matrix(D1).T, outside)
    rest = np.flatnonzero(~in_tree)
    forder, cotree_edge = topology.breadth_first_forest(nf + 1, fends[rest], rest,
                                                        np.array([outside]))
    in_cotree = np.zeros(ne, bool)
    in_cotree[cotree_edge[cotree_edge >= 0]] = True
    generators = np.flatnonzero(~in_tree & ~in_cotree)
    z = np.zeros((ne, len(generators)))
    z[generators, np.arange(len(generators))] = 1.0
    if not len(generators):
        return z
    # every face with a parent: its row fixes its edge to the parent; in breadth-first order
    # the parent comes first, so the rows (faces) against their parent edges are upper
    # triangular
    faces = forder[(forder < nf)]
    faces = faces[cotree_edge[faces] >= 0]
    D1 = sp.csr_matrix(D1)
    rows = D1[faces]
    A = rows[:, cotree_edge[faces]].tocsr()
    rhs = -(rows[:, generators]).toarray()
    z[cotree_edge[faces]] = spla.spsolve_triangular(A, rhs, lower=False,
                                                    unit_diagonal=False)
    return z
