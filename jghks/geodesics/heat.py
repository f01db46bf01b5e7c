"""Geodesic distances by the heat method (Crane, Weischedel & Wardetzky 2013), on our operators.

Three steps on the P1 (hat-function) discretization:

1. heat flow for a short time t = 10 h^2 (h the mean edge length): (M + t L) u = M delta_S;
2. the normalized negative gradient X = -grad u / |grad u|, one vector per face;
3. the potential whose gradient best fits X: L phi = G^T A X (a Poisson problem), shifted so
   that phi = 0 on the sources.

Why 10 h^2 rather than the paper's h^2: far from the source the heat of one implicit step
decays below the rounding error of the solve, and the gradient direction there is noise. On the
unit-area TOSCA centaur0, t = h^2 gave a largest distance of 0.12 from vertex 4854 against 1.21
by Dijkstra on the edge graph (an upper bound); t = 10 h^2 gave 1.23 there and a median ratio to
Dijkstra of 0.98, and it was also the more accurate on the unit sphere (mean error 0.0053 against
0.0086 at 10242 vertices). ``t_factor`` sets the multiple. The price: where the heat of
several sources meets, a larger t smooths the distance (on a 642-vertex sphere, 0.28 of error
for two sources against 0.085 with t_factor=1): pass ``t_factor=1`` for source sets on regular
meshes.

M is the barycentric lumped mass, L the cotangent stiffness, G the per-face gradient. Both
systems are factored once (:class:`HeatGeodesics`), so distances from many sources cost two
block solves. The heat step uses Neumann conditions on a boundary (the paper's recommended
average of Neumann and Dirichlet solutions helps near the boundary; Neumann alone is exact
enough for matching errors and distances to a cut, and never kills a source on the boundary).

Used by the matching experiments (geodesic errors of correspondences, Princeton protocol) and by
the boundary-influence experiment (distance to a new boundary).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..linalg.factor import factorize
from ..operators.dec import cotan_laplacian, dual_areas
from ..mesh import Mesh
from ..mesh.container import as_mesh


class HeatGeodesics:
    """Prefactored heat-method solver for one mesh.

    ``distance(sources)`` gives the distance to the nearest vertex of a source set;
    ``from_each(vertices)`` gives one row of distances per source vertex.
    Distances in components without a source are ``inf``.
    """

    def __init__(self, mesh: Mesh, t_factor: float = 10.0):
        if t_factor <= 0 or not np.isfinite(t_factor):
            raise ValueError(f"t_factor must be positive and finite, got {t_factor}")
        self.mesh = mesh = as_mesh(mesh)
        e = mesh.edges
        h = float(np.mean(np.linalg.norm(mesh.verts[e[:, 1]] - mesh.verts[e[:, 0]], axis=1)))
        self.t = t_factor * h * h
        self.mass = dual_areas(mesh, "barycentric")
        L = cotan_laplacian(mesh).tocsc()
        self._L = L
        self._heat, _ = factorize(sp.diags(self.mass) + self.t * L)
        # L is singular (constants per component): pin one vertex per component to zero and shift
        # afterwards, which leaves a positive definite system on the other vertices.
        comp = mesh.vertex_components
        self._comp = comp
        pinned = np.zeros(mesh.n_verts, dtype=bool)
        pinned[np.unique(comp, return_index=True)[1]] = True
        self._free = np.flatnonzero(~pinned)
        Lf = L[self._free][:, self._free]
        self._poisson, _ = factorize(Lf.tocsc()) if len(self._free) else (None, None)

    def _solve_columns(self, rhs: np.ndarray) -> np.ndarray:
        """Steps 1-3 for a block of right-hand sides (v, s); returns unshifted potentials."""
        mesh = self.mesh
        u = self._heat(self.mass[:, None] * rhs)  # (v, s)
        g = mesh.grad_barycentric  # (f, 3 corners, 3 xyz)
        grad_u = np.einsum("fcx,fcs->fxs", g, u[mesh.faces])  # (f, 3, s)
        norm = np.linalg.norm(grad_u, axis=1, keepdims=True)
        X = -grad_u / np.where(norm > 0, norm, 1.0)
        # G^T A X: integrated divergence, scattered from corners to vertices.
        per_corner = mesh.areas[:, None, None] * np.einsum("fcx,fxs->fcs", g, X)
        n, s = mesh.n_verts, rhs.shape[1]
        div = np.zeros((n, s))
        np.add.at(div, mesh.faces.ravel(), per_corner.reshape(-1, s))
        phi = np.zeros((n, s))
        if self._poisson is not None:
            phi[self._free] = self._poisson(np.ascontiguousarray(div[self._free]))
        return phi

    def _shift(self, phi: np.ndarray, source_mask: np.ndarray) -> np.ndarray:
        """Per component: subtract the mean potential over its sources; inf where it has none."""
        out = np.full_like(phi, np.inf)
        for c in range(self._comp.max() + 1):
            in_c = self._comp == c
            m = source_mask[in_c]
            count = m.sum(axis=0)
            mean = (phi[in_c] * m).sum(axis=0) / np.maximum(count, 1)
            out[in_c] = np.where(count > 0, phi[in_c] - mean, np.inf)
        out[source_mask] = 0.0  # by definition (the fit is only least-squares there)
        return np.maximum(out, 0.0)

    def distance(self, sources) -> np.ndarray:
        """(v,) geodesic distance from every vertex to the nearest of ``sources`` (vertex ids)."""
        sources = np.unique(self._ids(sources))
        if len(sources) == 0:
            raise ValueError("distance: give at least one source vertex")
        rhs = np.zeros((self.mesh.n_verts, 1))
        rhs[sources, 0] = 1.0
        mask = rhs > 0
        return self._shift(self._solve_columns(rhs), mask)[:, 0]

    def from_each(self, vertices, chunk: int = 256) -> np.ndarray:
        """(len(vertices), v): row i holds the distances from ``vertices[i]`` to every vertex."""
        vertices = self._ids(vertices)
        n = self.mesh.n_verts
        rows = np.empty((len(vertices), n))
        for start in range(0, len(vertices), chunk):
            block = vertices[start:start + chunk]
            rhs = np.zeros((n, len(block)))
            rhs[block, np.arange(len(block))] = 1.0
            d = self._shift(self._solve_columns(rhs), rhs > 0)
            rows[start:start + len(block)] = d.T
        return rows

    def between(self, a, b, chunk: int = 256) -> np.ndarray:
        """(n,) distances d(a[i], b[i]) for paired vertex ids (e.g. predicted and true matches),
        without holding the (n, v) block of rows."""
        a, b = self._ids(a), self._ids(b)
        if len(a) != len(b):
            raise ValueError(f"between: {len(a)} sources but {len(b)} targets")
        out = np.empty(len(a))
        for start in range(0, len(a), chunk):
            rows = self.from_each(a[start:start + chunk], chunk=chunk)
            out[start:start + chunk] = rows[np.arange(len(rows)), b[start:start + chunk]]
        return out

    def _ids(self, idx) -> np.ndarray:
        return source_ids(idx, self.mesh.n_verts)


def source_ids(idx, n_verts: int) -> np.ndarray:
    """Source vertex ids as int64 (flattened), or a ValueError for non-integers or ids outside
    [0, n_verts)."""
    idx = np.atleast_1d(np.asarray(idx)).ravel()
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"source vertices must be integer ids, got dtype {idx.dtype}")
    idx = idx.astype(np.int64)
    if len(idx) and (idx.min() < 0 or idx.max() >= n_verts):
        raise ValueError(f"source vertex ids must lie in [0, {n_verts}), got "
                         f"{idx.min()}..{idx.max()}")
    return idx
