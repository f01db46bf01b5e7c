"""Hodge Laplacians in weak form: symmetric positive semi-definite (stiffness, mass) pairs.

The eigenproblem of each is ``stiffness @ x = lam * mass @ x`` (docs/method.md §3). Boundary
conditions that remove degrees of freedom return matrices on the kept ones only; the kept
indices come from :func:`free_dofs`.

The 0-form star ``hodge0`` enters the mass of Delta0 and, inverted, the co-exact part of
Delta1's stiffness. The paper's choice is the DEC (signed circumcentric) dual area, which is zero
or negative at some vertices of real meshes; then Delta0's mass is indefinite and Delta1's
stiffness ``... + S d0 hodge0^-1 d0^T S`` is indefinite too, and the solver returns large negative
eigenvalues. The default is therefore the always-positive ``"mixed"`` Voronoi area of Meyer et
al. (identical to ``"dec"`` on non-obtuse triangles), for every mesh
(:data:`DEFAULT_HODGE0`): measured against the closed forms (``experiments/hodge0_choice.py``)
it is as accurate as ``"dec"`` where that is positive, it never fails, and a data set gets one
operator for all its meshes (``"auto"`` falls back on every TOSCA and Sumner pose and keeps
``"dec"`` elsewhere). ``hodge0="dec"`` keeps the paper's choice
exactly (and refuses when it is not positive definite); ``"auto"`` is still accepted: ``"dec"``
where positive, else ``"mixed"`` with a :class:`HodgeFallbackWarning`, once per mesh.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

import weakref

from . import dec
from ..options import (
    BC0_CHOICES, BC1_CHOICES, DEFAULT_BC0, DEFAULT_BC1, DEFAULT_HODGE0, DEFAULT_HODGE1_STIFFNESS,
    HODGE0_KINDS, HODGE1_KINDS, check_choice, paired_bc0,
)
from .pencil import Delta1Factors, Pencil, symmetrize
from ..mesh import Mesh
from ..mesh.container import takes_mesh


#: Meshes already warned about by hodge0="auto" (one warning per mesh, not per call).
_WARNED: weakref.WeakSet = weakref.WeakSet()


class HodgeFallbackWarning(UserWarning):
    """``hodge0="auto"`` replaced the paper's circumcentric star by the mixed Voronoi area."""


def resolve_hodge0(mesh: Mesh, hodge0: str = DEFAULT_HODGE0) -> str:
    """The 0-form star kind actually used for ``hodge0`` (``"auto"`` resolved, with a warning
    the first time it falls back on a mesh)."""
    if hodge0 != "auto":
        if hodge0 not in HODGE0_KINDS:
            raise ValueError(f"hodge0 must be 'auto' or one of {HODGE0_KINDS}, got {hodge0!r}")
        return hodge0
    areas = dec.dual_areas(mesh, "dec")
    bad = areas <= 0
    if not bad.any():
        return "dec"
    if mesh in _WARNED:
        return "mixed"
    _WARNED.add(mesh)
    warnings.warn(
        f"{mesh.name}: the circumcentric (DEC) dual area is <= 0 at {bad.sum()} vertices "
        f"(min {areas.min():.3g} L^2), which makes the Laplacians indefinite; using the mixed "
        "Voronoi area (Meyer et al. 2003) instead. Pass hodge0='dec' to insist on the paper's "
        "star, or hodge0='mixed' (the default) to silence this warning.",
        HodgeFallbackWarning,
        stacklevel=3,
    )
    return "mixed"


def _positive_diagonal(mesh: Mesh, kind: str, what: str) -> np.ndarray:
    if kind == "whitney":
        raise ValueError(
            f"{what}: hodge0='whitney' (the P1 mass) is not diagonal, so its inverse is dense; "
            "use 'auto', 'dec', 'mixed' or 'barycentric'."
        )
    areas = dec.dual_areas(mesh, kind)
    bad = areas <= 0
    if bad.any():
        raise ValueError(
            f"{mesh.name}: hodge0={kind!r} is <= 0 at {bad.sum()} vertices (min "
            f"{areas.min():.3g}); {what} would be indefinite. Use hodge0='mixed' (or "
            "hodge0='auto')."
        )
    return areas


@takes_mesh
def free_dofs(mesh: Mesh, degree: int, bc: str) -> np.ndarray:
    """Indices of the degrees of freedom a boundary condition keeps.

    degree 0: vertices (``bc`` "neumann" keeps all, "dirichlet" drops boundary vertices);
    degree 1: edges ("absolute" keeps all, "relative" drops boundary edges);
    degree 2: faces (all kept).
    """
    if degree == 0:
        if bc == "neumann":
            return np.arange(mesh.n_verts)
        if bc == "dirichlet":
            return np.flatnonzero(~mesh.is_boundary_vertex)
        check_choice("Delta0: bc", bc, BC0_CHOICES)
    if degree == 1:
        if bc == "absolute":
            return np.arange(mesh.n_edges)
        if bc == "relative":
            return np.flatnonzero(~mesh.is_boundary_edge)
        check_choice("Delta1: bc", bc, BC1_CHOICES)
    if degree == 2:
        return np.arange(mesh.n_faces)
    raise ValueError(f"degree must be 0, 1 or 2, got {degree!r}")


def _check_nonempty(mesh: Mesh, keep: np.ndarray, what: str) -> None:
    if len(keep) == 0:
        raise ValueError(
            f"{mesh.name}: {what} leaves no degrees of freedom (every one is on the boundary)."
        )


@takes_mesh
def laplacian0(mesh: Mesh, bc: str = DEFAULT_BC0, hodge0: str = DEFAULT_HODGE0) -> Pencil:
    """Delta0 (Laplace-Beltrami): stiffness d0^T hodge1_dec d0 (cotan, L^0), mass hodge0 (L^2),
    as a :class:`~jghks.operators.pencil.Pencil` (``K, M = laplacian0(mesh)`` unpacks it).

    Dirichlet removes the rows and columns of boundary vertices.
    """
    keep = free_dofs(mesh, 0, bc)
    _check_nonempty(mesh, keep, f"bc={bc!r}")
    kind = resolve_hodge0(mesh, hodge0)
    if kind != "whitney":
        _positive_diagonal(mesh, kind, "Delta0's mass")
    K = dec.cotan_laplacian(mesh)
    M = dec.hodge0(mesh, kind)
    return Pencil(0, M[keep][:, keep].tocsr(), keep, mesh.n_verts, bc, kind, hodge0,
                  mesh.sha256, mesh.name, cotan=K[keep][:, keep].tocsr())


@takes_mesh
def laplacian1(
    mesh: Mesh,
    bc: str = DEFAULT_BC1,
    hodge1_stiffness: str = DEFAULT_HODGE1_STIFFNESS,
    hodge0: str = DEFAULT_HODGE0,
) -> Pencil:
    """Delta1 of the paper (section 5.2), in weak form on edges, as a
    :class:`~jghks.operators.pencil.Pencil`:

    stiffness = d1^T hodge2 d1 + S d0 hodge0^-1 d0^T S   (L^-2), S = hodge1(hodge1_stiffness),
    mass      = hodge1("whitney")                       (L^0).

    ``bc="absolute"`` uses the whole complex; ``"relative"`` drops boundary vertices and
    boundary edges from it (rows/columns of d0, d1, the stars). The stiffness is assembled on
    first use; its factors (``pencil.factors``) are what the exact-sequence solve works with.
    """
    check_choice("Delta1: bc", bc, BC1_CHOICES)
    check_choice("hodge1_stiffness", hodge1_stiffness, HODGE1_KINDS)
    edges = free_dofs(mesh, 1, bc)
    _check_nonempty(mesh, edges, f"bc={bc!r}")
    verts = free_dofs(mesh, 0, paired_bc0(bc))
    kind = resolve_hodge0(mesh, hodge0)
    star0 = _positive_diagonal(mesh, kind, "Delta1's stiffness")[verts]
    D0 = dec.d0(mesh)[edges][:, verts].tocsr()
    D1 = dec.d1(mesh)[:, edges].tocsr()
    M = dec.hodge1(mesh, "whitney")[edges][:, edges].tocsr()
    S = M if hodge1_stiffness == "whitney" else dec.hodge1(mesh, hodge1_stiffness)[edges][:, edges]
    factors = Delta1Factors(verts, D0, D1, dec.hodge2(mesh).diagonal(), (S @ D0).tocsr(), 1.0 / star0)
    return Pencil(1, M, edges, mesh.n_edges, bc, kind, hodge0, mesh.sha256, mesh.name,
                  hodge1_stiffness=hodge1_stiffness, factors=factors)


@takes_mesh
def laplacian2(mesh: Mesh) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Delta2 on faces, for completeness: stiffness hodge2 d1 hodge1_dec^-1 d1^T hodge2 (L^-4),
    mass hodge2 (L^-2). Needs every DEC edge weight positive (a Delaunay mesh)."""
    w = dec.edge_cotan_weights(mesh)
    if np.any(w <= 0):
        raise ValueError(
            f"{mesh.name}: Delta2 needs the DEC 1-form star, which is <= 0 on {np.sum(w <= 0)} "
            "non-Delaunay edges; flip those edges (intrinsic Delaunay) first."
        )
    D1 = dec.d1(mesh)
    H2 = dec.hodge2(mesh)
    K = H2 @ D1 @ sp.diags(1.0 / w) @ D1.T @ H2
    return symmetrize(K), H2



