"""Delta1's spectrum through the exact sequence: Delta0 for the exact part, a very sparse
problem for the rest.

With the Whitney star on both sides, Delta1's stiffness is ``S + B star0^-1 B^T`` with
``S = d1^T star2 d1`` and ``B = M1 d0`` (M1 the Whitney mass). Every 1-form splits M1-orthogonally
into exact (``d0 phi``), harmonic and co-exact parts, and the eigenproblem splits with it
(docs/method.md §3):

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
import scipy.linalg
from scipy.linalg import blas
import scipy.sparse as sp

from ..linalg import factor, pardiso
from ..operators import cohomology, dec
from ..operators.pencil import Pencil, symmetrize
from ..mesh import Mesh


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
    forms = dec.d0(mesh)[keep_edges] @ phi  # the kept rows of d0 first: one (e', k) array
    forms /= np.sqrt(evals[nonzero])
    return evals[nonzero], forms


class CoexactProblem:
    """The harmonic + co-exact part of Delta1 (Whitney stars) with its projector."""

    def __init__(self, mesh: Mesh, pencil: Pencil, backend: str = "auto"):
        """``pencil``: Delta1's (Whitney stars), whose restricted factors this problem uses."""
        f = pencil.factors
        self.edges, self.verts = pencil.keep, f.verts
        self.D0, self.D1, self.M = f.D0, f.D1, pencil.mass
        self.S = symmetrize(f.D1.T @ sp.diags(f.star2) @ f.D1)
        D0 = self.D0
        self.B = (self.M @ D0).tocsr()
        self._backend = backend
        floating = _floating_components(mesh, self.verts)
        comp = mesh.vertex_components[self.verts]
        self._grounded = np.array([np.flatnonzero(comp == c)[0] for c in floating], dtype=int)
        self.rank_d0 = len(self.verts) - len(self._grounded)  # = v' - floating components
        self._solve_L = None

    def _grounded_L(self) -> sp.csr_matrix:
        """The cotan matrix L = d0^T M1 d0, grounded on the floating components.

        One vertex g per floating component (the first of it) is grounded by adding
        delta e_g e_g^T to L instead of deleting its row and column: the right-hand sides
        B^T a sum to zero on such a component, so summing (L + delta e_g e_g^T) y = r over it
        gives y_g = 0, the grounded solution exactly, without index copies in every
        projection."""
        L = (self.D0.T @ self.B).tocsr()
        ground = np.zeros(len(self.verts))
        ground[self._grounded] = float(L.diagonal().mean()) if L.shape[0] else 1.0
        self._BT = self.B.T.tocsr()
        return (L + sp.diags(ground)).tocsr()

    def project(self, a: np.ndarray) -> np.ndarray:
        """M1-orthogonal projection onto the complement of the exact forms (vector or block),
        with L factored on first use and kept (the iterations on edges and the dense path
        project at every step)."""
        if self._solve_L is None:
            self._solve_L, self.backend_L = factor.factorize(self._grounded_L(), self._backend)
        return a - self.D0 @ self._solve_L(self._BT @ a)

    def project_once(self, a: np.ndarray) -> np.ndarray:
        """:meth:`project` of one block, with a factorization of L made for it and dropped:
        from :data:`FEW_SOLVES_PARDISO_MIN` vertices on, where MKL PARDISO is installed and the
        factorization is left to jghks (``"auto"``), PARDISO's (7.8 s against CHOLMOD's 28 s
        for the cotan matrix of a 1M-vertex torus here, one thread; its solves are slower
        through pypardiso, so it is used where there is one)."""
        if self._solve_L is not None:
            return self.project(a)
        L = self._grounded_L()
        rhs = self._BT @ a
        y = None
        if (self._backend == "auto" and L.shape[0] >= FEW_SOLVES_PARDISO_MIN
                and pardiso.available()):
            try:
                y = pardiso.solve_spd(L, rhs)
            except pardiso.Unreliable:
                pass  # the factorization below decides
        if y is None:
            solve, _ = factor.factorize(L, self._backend)
            y = solve(rhs)
        return a - self.D0 @ y


#: Vertices from which a one-off solve with the cotan matrix uses MKL PARDISO where installed
#: (:meth:`CoexactProblem.project_once`): its factorization, one thread, took 7.8 s against
#: CHOLMOD's (cholespy) 28 s for the 1M-vertex torus here (the threshold itself was not
#: tuned by measurement).
FEW_SOLVES_PARDISO_MIN = 100_000


class FaceProblem:
    """The co-exact part of Delta1 as a problem on faces, where it needs no projection.

    A co-exact eigenform a (S a = mu M1 a, a M1-orthogonal to the exact forms, mu > 0) gives the
    2-form beta = star2 d1 a with ``G beta = mu D beta``, G = d1 M1^-1 d1^T and D = star2^-1
    (the face areas), and back: a is proportional to (S - sigma M1)^-1 d1^T beta. Shift-invert
    on this pencil needs no M1^-1: eliminating the face block of the saddle-point system gives

        (G - sigma D)^-1 w = star2 (d1 z - w) / sigma,   z = (S - sigma M1)^-1 d1^T star2 w,

    the same sparse factorization as the edge problem. In standard form (y = D^1/2 beta) the
    operator is ``y -> (D^-1/2 d1 z - y) / sigma`` with ``z = (S - sigma M1)^-1 d1^T D^-1/2 y``.
    Against the edge problem: a third fewer unknowns (f against e), a diagonal mass (the basis is
    its own mass image), and no projector (range(d1^T) is M1-orthogonal to the exact forms by
    construction), hence no factorization of the cotan matrix. What it cannot see: the harmonic
    forms (d1 a = 0, so beta = 0), computed apart, and the constant 2-forms in the kernel of d1^T
    (spurious zero modes), projected out. The difference (D^-1/2 d1 z - y) loses about
    log10(1 + tau / |sigma|) digits, so sigma is taken of the order of the first eigenvalues.
    """

    def __init__(self, mesh: Mesh, prob: CoexactProblem, bc: str, sigma: float, solve):
        root = np.sqrt(mesh.areas)
        self.sigma, self._solve, self.M = sigma, solve, prob.M
        self.to_edges = (prob.D1.T @ sp.diags(1.0 / root)).tocsr()  # d1^T D^-1/2
        self.to_faces = (sp.diags(1.0 / root) @ prob.D1).tocsr()  # D^-1/2 d1
        comp = mesh.vertex_components[mesh.faces[:, 0]]
        cols = []
        for c in constant_2form_components(mesh, bc):
            u = np.where(comp == c, root, 0.0)
            cols.append(u / np.linalg.norm(u))
        self.U = np.array(cols).T if cols else np.zeros((mesh.n_faces, 0))
        self._Ut = np.ascontiguousarray(self.U.T)
        self.n = mesh.n_faces
        self.dim = mesh.n_faces - len(cols)
        self._z = None  # the solve's output, kept between calls of op

    def deflate(self, Y: np.ndarray) -> np.ndarray:
        return self._deflate_in_place(Y.copy()) if self.U.shape[1] else Y

    def _deflate_in_place(self, T: np.ndarray) -> np.ndarray:
        """T minus its part along the constant 2-forms, in T's memory."""
        if self.U.shape[1]:
            c = self._Ut @ T  # (u, b)
            # T -= U c by one GEMM into T's memory, no (f, b) temporary: as T^T -= c^T U^T,
            # on the Fortran-ordered view T^T of a C-ordered T (any other T: NumPy's way)
            if T.flags.c_contiguous and T.ndim == 2:
                blas.dgemm(-1.0, c.T, self._Ut, 1.0, T.T, overwrite_c=True)
            else:
                T -= self.U @ c
        return T

    def op(self, Y: np.ndarray) -> np.ndarray:
        # one reused buffer for the solve and in-place steps after it: three fresh (rows, b)
        # arrays per call instead of seven (fresh memory is slow on some VMs)
        rhs = self.to_edges @ Y
        if self._z is None or self._z.shape != rhs.shape:
            self._z = np.empty(rhs.shape)
        Z = self._solve(rhs, out=self._z)
        T = self.to_faces @ Z
        T -= Y
        T /= self.sigma
        return self._deflate_in_place(T)

    def forms(self, Y: np.ndarray) -> np.ndarray:
        """The co-exact 1-forms of face eigenvectors Y (standard form), M1-orthonormalized."""
        A = self._solve(self.to_edges @ Y)
        return _orthonormalized(A, A.T @ (self.M @ A))


def _orthonormalized(A: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The columns of A made M-orthonormal with the same span, given their Gram matrix
    ``G = A^T M A``: A C^-T with C C^T = G, by a triangular solve (LAPACK trsm), not a general
    LU solve of the factor."""
    C = np.linalg.cholesky(0.5 * (G + G.T))
    return scipy.linalg.solve_triangular(C, A.T, lower=True, check_finite=False).T


def harmonic_forms(prob: CoexactProblem, expected: int, rtol: float = 1e-10):
    """(e', expected) an M1-orthonormal basis of the harmonic 1-forms, or None where it cannot be
    had this way (then the caller iterates for them).

    A closed, non-exact form per cohomology generator
    (:func:`jghks.operators.cohomology.closed_forms`, a tree-cotree decomposition) less its
    exact part (:meth:`CoexactProblem.project_once`, one solve with the cotan matrix) is
    closed and co-closed, i.e. harmonic: one block solve in place of an iteration on the edge
    problem (on the 1M-vertex torus 9.6 s, of which 1.6 s the forms, against about 80 s for
    the iteration). None when the generators are not ``expected`` many (the
    topology disagrees: a mesh the decomposition does not fit), when a form is not closed, or
    when the projected forms are not independent to ``rtol``."""
    z = cohomology.closed_forms(prob.D0, prob.D1)
    if z.shape[1] != expected or np.abs(prob.D1 @ z).max(initial=0.0) != 0.0:
        return None
    if expected == 0:
        return z
    H = prob.project_once(z)
    G = H.T @ (prob.M @ H)
    w = np.linalg.eigvalsh(0.5 * (G + G.T))
    if not w[0] > rtol * w[-1]:
        return None
    return _orthonormalized(H, G)


def constant_2form_components(mesh: Mesh, bc: str) -> np.ndarray:
    """Components on which the constant 2-form is in ker(d1'^T) (d1' on the kept edges): the
    closed ones for absolute conditions, every one for relative (its boundary edges are gone)."""
    if bc == "relative":
        return np.arange(mesh.n_components)
    return np.setdiff1d(np.arange(mesh.n_components),
                        mesh.vertex_components[mesh.boundary_vertices])


def kernel_dimension_of_S(mesh: Mesh, bc: str, n_edges: int) -> int:
    """dim ker(d1^T star2 d1) on the ``n_edges`` kept edges = e' - rank(d1'), from the topology:
    rank(d1') = f minus the constant 2-forms in ker d1'^T (:func:`constant_2form_components`)."""
    return n_edges - (mesh.n_faces - len(constant_2form_components(mesh, bc)))


def merge(exact_vals, exact_vecs, other_vals, other_vecs, k, rows: int = 1 << 15):
    """The k smallest of the union of two eigen-decompositions. The eigenvectors are gathered
    ``rows`` rows at a time into the one (n, k) result, so besides the two inputs no full-size
    temporary is made (on a 3M-edge mesh each (n, k) copy is 2.4 GB)."""
    vals = np.concatenate([exact_vals, other_vals])
    order = np.argsort(vals, kind="stable")[:k]
    n = exact_vecs.shape[0]
    vecs = np.empty((n, len(order)), np.result_type(exact_vecs, other_vecs))
    for a in range(0, n, rows):
        both = np.concatenate([exact_vecs[a:a + rows], other_vecs[a:a + rows]], axis=1)
        np.take(both, order, axis=1, out=vecs[a:a + rows])
    return vals[order], vecs, order
