"""Meshes of several connected components: the Laplacians are block diagonal, one block per
component, so each component is solved on its own and the spectra are merged.

Solved together, the Delta0 part alone would ask the iterative solver for k + beta0 pairs (a
mesh of 1000 disjoint triangles took 14 minutes for k = 5 that way). Apart, the small
components go to the dense solver and the cost grows with the mesh, not with beta0 squared.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

from ..mesh import Mesh
from ..operators.pencil import Pencil
from .certify import certify
from .solve import clean, dense
from .solvers import DENSE_MAX
from .record import SolveRecord
from .spectrum import Spectrum, check_k


def split(mesh: Mesh) -> list[tuple[np.ndarray, np.ndarray, Callable[[], Mesh]]]:
    """(its vertex ids, its edge ids, a builder of its own mesh) for every component.

    Vertex ids are increasing, so local edge (a, b) with a < b is global edge
    (ids[a], ids[b]) with the same orientation, and a component mesh's edges come in the order
    of its edge ids; the faces keep their order and sign. The mesh is built (and validated)
    only for the components that are solved on their own, not for those solved on their block.
    """
    comp = mesh.vertex_components
    face_comp = comp[mesh.faces[:, 0]]
    edge_comp = comp[mesh.edges[:, 0]]
    parts = []
    for c in range(mesh.n_components):
        ids = np.flatnonzero(comp == c)

        def build(c=c, ids=ids) -> Mesh:
            local = np.full(mesh.n_verts, -1, dtype=np.int64)
            local[ids] = np.arange(len(ids))
            return Mesh.from_arrays(mesh.verts[ids], local[mesh.faces[face_comp == c]],
                                    name=f"{mesh.name}[component {c}]")

        parts.append((ids, np.flatnonzero(edge_comp == c), build))
    return parts


def merge(pieces: list[tuple[Spectrum, np.ndarray]], k: int, n: int, degree: int,
          info: dict) -> Spectrum:
    """The k smallest pairs of the components' spectra (``(spectrum, rows in the whole)``),
    eigenvectors zero outside their component; ``info`` records the split."""
    evals = np.concatenate([np.asarray(s.evals) for s, _ in pieces])
    owner = np.concatenate([np.full(s.k, i) for i, (s, _) in enumerate(pieces)])
    column = np.concatenate([np.arange(s.k) for s, _ in pieces])
    order = np.argsort(evals, kind="stable")[:k]
    X = np.zeros((n, len(order)))
    for out, j in enumerate(order):
        s, rows = pieces[owner[j]]
        X[rows, out] = np.asarray(s.evecs)[:, column[j]]
    # every merged pair keeps the certified residual its component's solve recorded
    res = [float(pieces[owner[j]][0].info.residuals[column[j]]) for j in order]
    info.residuals, info.residual_max = res, max(res, default=0.0)
    drivers = Counter(str(s.info.driver or s.info.method or s.info.solver)
                      for s, _ in pieces)
    info.components = {"n": len(pieces), "solved apart": True, "drivers": dict(drivers),
                          "largest residual": max(
                              ((s.info.residual_max or 0.0) for s, _ in pieces), default=0.0)}
    return Spectrum(evals[order], X, degree, info)


def by_component(mesh: Mesh, k: int, pencil: Pencil, solve: Callable[[Mesh, int], Spectrum],
                 info: dict) -> Spectrum:
    """The k smallest pairs of ``mesh`` from its components' (``k_c`` = k, or all a component
    has): components with at most DENSE_MAX free degrees of freedom densely, on their block
    of the whole mesh's ``pencil``; the others by ``solve(component, k_c)``."""
    keep, degree = pencil.keep, pencil.degree
    check_k(k, len(keep))
    pieces, KM = [], None
    for verts, edges, build in split(mesh):
        rows = verts if degree == 0 else edges
        free = np.flatnonzero(np.isin(rows, keep, assume_unique=True))
        if len(free) == 0:
            continue
        kc = min(int(k), len(free))
        if len(free) <= DENSE_MAX:
            if KM is None:
                KM = (pencil.stiffness, pencil.mass)
            idx = np.searchsorted(keep, rows[free])
            Kc, Mc = KM[0][idx][:, idx], KM[1][idx][:, idx]
            sub_info = SolveRecord(solver="dense", driver="dense")
            ev, Y = clean(*dense(Kc, Mc, kc), Mc, sub_info, Kc)
            certify(sub_info, Kc, Mc, ev, Y)
            X = np.zeros((len(rows), kc))
            X[free] = Y
            pieces.append((Spectrum(ev, X, degree, sub_info), rows))
        else:
            pieces.append((solve(build(), kc), rows))
    return merge(pieces, int(k), pencil.n_all, degree, info)

