"""The refusal of a spectrum made of zero modes alone, before any solve.

The Sun et al. time-scale rule needs a nonzero eigenvalue. How many zero eigenvalues each
operator has is known from the topology: Delta0 has one per component (Neumann), or one per
closed component (Dirichlet: a component with a boundary has none); Delta1 with absolute
conditions has beta1. So k at or below that count is refused up front, with the ways out,
instead of solving and returning NaN (or round-off taken for a spectrum)."""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh


def zero_modes0(mesh: Mesh, bc0: str) -> int:
    """The number of zero eigenvalues of Delta0 with ``bc0``: beta0 (components) for Neumann,
    the components without a boundary for Dirichlet."""
    if bc0 != "dirichlet":
        return mesh.n_components
    with_boundary = np.unique(mesh.vertex_components[mesh.boundary_vertices])
    return mesh.n_components - len(with_boundary)


def refuse_all_zero0(mesh: Mesh, k: int, bc0: str) -> None:
    """ValueError when the k smallest Delta0 eigenvalues are all zero modes (k <= beta0)."""
    zeros = zero_modes0(mesh, bc0)
    if k > zeros:
        return
    what = (f"beta0 = {zeros}, one per component" if bc0 != "dirichlet" else
            f"beta0 = {zeros} with bc0='dirichlet', one per closed component")
    hint = (f"; or keep one of the {mesh.n_components} components (largest_component(), "
            "--largest-component)" if mesh.n_components > 1 else "")
    raise ValueError(
        f"all {k} Delta0 eigenvalues of {mesh.name} are zero (k <= {what}): the time-scale rule "
        f"needs a nonzero one; raise k above {zeros} or give explicit time scales{hint}.")


def all_zero_message1(mesh: Mesh, k: int) -> str:
    """Why k Delta1 eigenvalues that are all zero (k <= beta1, absolute conditions) give no
    time scales, and the ways out."""
    hint = (f"; or keep one of the {mesh.n_components} components (largest_component(), "
            "--largest-component)" if mesh.n_components > 1 else "")
    return (f"all {k} Delta1 eigenvalues are zero (k <= beta1 = {mesh.betti1}): the time-scale "
            f"rule needs a nonzero one; raise k above {mesh.betti1} or give explicit time "
            f"scales{hint}.")
