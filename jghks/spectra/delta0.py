"""The Delta0 (Laplace-Beltrami) spectrum of a mesh."""

from __future__ import annotations

from ..mesh import Mesh
from ..operators import laplacians
from .pencil import eigenpairs
from .spectrum import Spectrum, embed


def spectrum0(
    mesh: Mesh,
    k: int,
    *,
    bc: str = "neumann",
    hodge0: str = "auto",
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta0 (Laplace-Beltrami), see :func:`laplacians.laplacian0`."""
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    K, M = laplacians.laplacian0(mesh, bc=bc, hodge0=kind)
    keep = laplacians.free_dofs(mesh, 0, bc)
    info = {"operator": "Delta0", "bc": bc, "hodge0": kind, "hodge0_requested": hodge0,
            "mesh_sha256": mesh.sha256}
    evals, evecs = eigenpairs(K, M, k, info=info, **solver_options)
    return Spectrum(evals, embed(evecs, keep, mesh.n_verts), 0, info)
