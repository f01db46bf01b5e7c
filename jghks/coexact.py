"""Delta1's spectrum through the exact sequence: Delta0 for the exact part, a very sparse
problem for the rest.

With the Whitney star on both sides, Delta1's stiffness is ``S + B star0^-1 B^T`` with
``S = d1^T star2 d1`` and ``B = M1 d0`` (M1 the Whitney mass). Every 1-form splits M1-orthogonally
into exact (``d0 phi``), harmonic and co-exact parts, and the eigenproblem splits with it
(METHOD.md section 3):

- exact: each Delta0 eigenpair (lam > 0, phi) gives the Delta1 eigenpair (lam, d0 phi / sqrt(lam))
  (``||d0 phi||^2_M1 = phi^T L phi = lam``). The HKS needs Delta0 anyway.
- harmonic and co-exact: ``S a = mu M1 a`` on the M1-orthogonal complement of the exact forms,
  where ``B^T a = 0`` and the dense-ish second term vanishes. ``S - sigma M1`` has the sparsity of
  the Whitney mass (five entries per row), so it factors in a fraction of the time of the full
  stiffness; Lanczos runs on ``P (S - sigma M1)^-1 M1`` with the M1-orthogonal projector
  ``P = I - d0 L^-1 d0^T M1`` (L = d0^T M1 d0, the cotan matrix, grounded on floating components)
  so the huge kernel of S (every exact form) never enters.

Absolute boundary conditions pair with Neumann Delta0, relative with Dirichlet Delta0 (the
relative complex drops boundary vertices and edges alike). The count check works here too: the
inertia of ``S - tau M1`` is rank(d0) + (harmonic and co-exact eigenvalues below tau), and rank(d0)
is known from the topology.
"""

from __future__ import annotations

import numpy as np

from . import dec, factor, laplacians
from .mesh import Mesh


def _floating_components(mesh: Mesh, keep_verts: np.ndarray) -> list[int]:
    """Components none of whose vertices is removed: there, the grounded cotan matrix needs one
    vertex fixed, and d0 has constants in its kernel."""
    comp = mesh.vertex_components
    removed = np.ones(mesh.n_verts, bool)
    removed[keep_verts] = False
    touched = np.unique(comp[removed])
    return [c for c in range(mesh.n_components) if c not in set(touched.tolist())]


def exact_forms(mesh: Mesh, spec0, keep_edges: np.ndarray, rtol: float = 1e-9):
    """(lams, forms): Delta1 eigenpairs d0 phi / sqrt(lam) from the nonzero Delta0 eigenpairs,
    as rows on the kept edges."""
    evals = np.asarray(spec0.evals)
    if len(evals) == 0:
        return evals, np.zeros((len(keep_edges), 0))
    nonzero = evals > rtol * evals.max()
    phi = np.asarray(spec0.evecs)[:, nonzero]
    forms = (dec.d0(mesh) @ phi)[keep_edges] / np.sqrt(evals[nonzero])
    return evals[nonzero], forms


class CoexactProblem:
    """The harmonic + co-exact part of Delta1 (Whitney stars) with its projector."""

    def __init__(self, mesh: Mesh, bc: str, backend: str = "auto"):
        self.edges = laplacians.free_dofs(mesh, 1, bc)
        self.verts = laplacians.free_dofs(mesh, 0, "neumann" if bc == "absolute" else "dirichlet")
        D0 = dec.d0(mesh)[self.edges][:, self.verts].tocsr()
        D1 = dec.d1(mesh)[:, self.edges].tocsr()
        self.M = dec.hodge1(mesh, "whitney")[self.edges][:, self.edges].tocsr()
        self.S = laplacians.symmetrize(D1.T @ dec.hodge2(mesh) @ D1)
        self.D0 = D0
        self.B = (self.M @ D0).tocsr()
        L = (D0.T @ self.B).tocsr()
        floating = _floating_components(mesh, self.verts)
        comp = mesh.vertex_components[self.verts]
        # ground one vertex per floating component (the first of it)
        grounded = np.array([np.flatnonzero(comp == c)[0] for c in floating], dtype=int)
        free = np.setdiff1d(np.arange(len(self.verts)), grounded)
        self.free = free
        self.rank_d0 = len(free)  # = v' - floating components
        self._solve_L, self.backend_L = factor.factorize(L[free][:, free], backend)

    def project(self, a: np.ndarray) -> np.ndarray:
        """M1-orthogonal projection onto the complement of the exact forms (vector or block)."""
        r = self.B.T @ a
        y = np.zeros((len(self.verts),) + a.shape[1:])
        y[self.free] = self._solve_L(r[self.free])
        return a - self.D0 @ y


def kernel_dimension_of_S(mesh: Mesh, bc: str) -> int:
    """dim ker(d1^T star2 d1) on the kept edges = e' - rank(d1'), from the topology:
    ker d1'^T is the 2-forms constant on each component that has no kept boundary constraint
    (absolute: the closed components; relative: every component)."""
    edges = laplacians.free_dofs(mesh, 1, bc)
    if bc == "relative":
        constant_components = mesh.n_components
    else:
        with_boundary = np.unique(mesh.vertex_components[mesh.boundary_vertices])
        constant_components = mesh.n_components - len(with_boundary)
    return len(edges) - (mesh.n_faces - constant_components)


def merge(exact_vals, exact_vecs, other_vals, other_vecs, k):
    """The k smallest of the union of two eigen-decompositions."""
    vals = np.concatenate([exact_vals, other_vals])
    order = np.argsort(vals, kind="stable")[:k]
    vecs = np.concatenate([exact_vecs, other_vecs], axis=1)[:, order]
    return vals[order], vecs, order
