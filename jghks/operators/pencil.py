"""The Pencil: one Laplacian in weak form, built once and read by everything that solves or
records it.

A :class:`Pencil` holds what :func:`jghks.laplacian0` / :func:`jghks.laplacian1` worked out about
a mesh: the stiffness and mass on the kept degrees of freedom, which degrees of freedom the
boundary condition keeps (and how many there are before it), the boundary condition, the stars
actually used (``hodge0`` resolved, ``"auto"`` included), and for Delta1 the Delta0 condition it
pairs with and the restricted factors (d0, d1, the stars) that its exact-sequence solve and its
matrix-free residuals use. The spectra solve it and their records read it: nothing below
re-derives these facts.

Unpacking gives ``(stiffness, mass)``: ``K, M = jghks.laplacian0(mesh)``.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import scipy.sparse as sp


def symmetrize(A: sp.spmatrix) -> sp.csr_matrix:
    """``(A + A^T) / 2``: products like ``B diag B^T`` are symmetric in exact arithmetic; this
    makes them so to the bit, as symmetric eigensolvers assume."""
    A = A.tocsr()
    return ((A + A.T) * 0.5).tocsr()


@dataclasses.dataclass(frozen=True, eq=False)
class Delta1Factors:
    """Delta1's stiffness ``d1^T star2 d1 + (S d0) star0^-1 (S d0)^T`` in factors, restricted to
    the kept edges and the kept vertices ``verts`` (those of the paired Delta0 condition):
    ``D0`` (e', v'), ``D1`` (f, e'), ``star2`` (f,) face stars, ``SD0`` = S D0 (e', v') with S
    the stiffness-side 1-form star, ``inv_star0`` (v',)."""

    verts: np.ndarray
    D0: sp.csr_matrix
    D1: sp.csr_matrix
    star2: np.ndarray
    SD0: sp.csr_matrix
    inv_star0: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class Pencil:
    """``stiffness @ x = lam * mass @ x`` of Delta0 (``degree`` 0) or Delta1 (``degree`` 1).

    Attributes:
        degree: 0 (vertices) or 1 (edges).
        mass: (n, n) CSR on the kept degrees of freedom (L^2 for Delta0, 1 for Delta1).
        keep: (n,) indices of the kept degrees of freedom among all ``n_all``.
        n_all: vertices (degree 0) or edges (degree 1) of the mesh.
        bc: the boundary condition ("neumann"/"dirichlet" or "absolute"/"relative").
        hodge0: the 0-form star used ("auto" resolved); hodge0_requested: as asked.
        hodge1_stiffness: Delta1's stiffness-side 1-form star (None for Delta0).
        mesh_sha256: the mesh's content hash; mesh_name: its name (for messages).
        cotan: Delta0's stiffness (the cotan matrix on the kept vertices); None for Delta1.
        factors: Delta1's stiffness in factors (:class:`Delta1Factors`); None for Delta0.
    """

    degree: int
    mass: sp.csr_matrix
    keep: np.ndarray
    n_all: int
    bc: str
    hodge0: str
    hodge0_requested: str
    mesh_sha256: str
    mesh_name: str = "mesh"
    hodge1_stiffness: str | None = None
    cotan: sp.csr_matrix | None = None
    factors: Delta1Factors | None = None

    @functools.cached_property
    def stiffness(self) -> sp.csr_matrix:
        """(n, n) CSR, symmetric positive semi-definite (L^0 for Delta0, L^-2 for Delta1).
        Delta1's is assembled on first use (three times denser than its factors, which the
        exact-sequence solve uses instead)."""
        if self.degree == 0:
            return self.cotan
        f = self.factors
        K = f.D1.T @ sp.diags(f.star2) @ f.D1 + f.SD0 @ sp.diags(f.inv_star0) @ f.SD0.T
        return symmetrize(K)

    def __iter__(self):
        """``K, M = pencil``."""
        return iter((self.stiffness, self.mass))

    @property
    def n(self) -> int:
        """Kept degrees of freedom (the size of the matrices)."""
        return len(self.keep)

    @property
    def operator(self) -> str:
        return f"Delta{self.degree}"

    @property
    def bc0(self) -> str:
        """The boundary condition of the Delta0 pencil whose eigenpairs are this Delta1's exact
        part (Neumann with absolute, Dirichlet with relative); Delta0's own for Delta0."""
        from ..options import paired_bc0

        return self.bc if self.degree == 0 else paired_bc0(self.bc)

    @functools.cached_property
    def scale(self) -> float:
        """A typical small eigenvalue of the pencil, in its units: trace(K) / trace(M) / n.

        trace(K)/trace(M) is of the order of the mean eigenvalue, about lam_n / 2, and by Weyl's
        law lam_j grows linearly in j, so dividing by n gives roughly the first nonzero
        eigenvalue. What zero modes and shifts are judged against.
        """
        return scale_of(self.stiffness if self.degree == 0 else _diag_of_factors(self.factors),
                        self.mass)

    def apply_stiffness(self, X: np.ndarray) -> np.ndarray:
        """``K @ X`` without assembling K (Delta1: from its factors, about as sparse as the
        Whitney mass; K itself is three times denser)."""
        if self.degree == 0:
            return self.cotan @ X
        f = self.factors
        X = np.asarray(X, dtype=np.float64)
        flat = X.ndim == 1
        X = X[:, None] if flat else X
        # the diagonal stars scale in place: four fresh (rows, m) arrays, not seven
        F = f.D1 @ X
        F *= f.star2[:, None]
        V = f.SD0.T @ X
        V *= f.inv_star0[:, None]
        Y = f.D1.T @ F
        Y += f.SD0 @ V
        return Y[:, 0] if flat else Y

    def embed(self, X: np.ndarray) -> np.ndarray:
        """(n, k) rows on the kept degrees of freedom -> (n_all, k), zero on the removed ones."""
        X = np.asarray(X)
        if self.n == self.n_all:
            return X
        out = np.zeros((self.n_all, *X.shape[1:]), dtype=X.dtype)
        out[self.keep] = X
        return out


def scale_of(K, M) -> float:
    """trace(K) / trace(M) / n (K given as a matrix or as its diagonal)."""
    dk = K if isinstance(K, np.ndarray) else K.diagonal()
    tk, tm = float(dk.sum()), float(M.diagonal().sum())
    if not (tm > 0 and np.isfinite(tk) and np.isfinite(tm)):
        raise ValueError("the mass matrix has a non-positive or non-finite trace.")
    return max(tk, 0.0) / tm / M.shape[0]


def _diag_of_factors(f: Delta1Factors) -> np.ndarray:
    """diag(D1^T diag(star2) D1 + SD0 diag(inv_star0) SD0^T) without assembling either."""
    d1 = f.D1.multiply(f.D1).T @ f.star2
    s = f.SD0.multiply(f.SD0) @ f.inv_star0
    return np.asarray(d1).ravel() + np.asarray(s).ravel()
