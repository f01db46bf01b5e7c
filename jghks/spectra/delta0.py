"""The Delta0 (Laplace-Beltrami) spectrum of a mesh."""

from __future__ import annotations

from ..mesh import Mesh
from ..operators import laplacians
from ..operators.laplacians import DEFAULT_HODGE0
from .components import by_component
from .pencil import eigenpairs
from .record import SolveRecord
from .solvers import pop_solver
from .spectrum import Spectrum, embed
from ..mesh.container import takes_mesh


@takes_mesh
def spectrum0(
    mesh: Mesh,
    k: int,
    *,
    bc: str = "neumann",
    hodge0: str = DEFAULT_HODGE0,
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta0 (Laplace-Beltrami), see :func:`laplacians.laplacian0`.

    A mesh of several components is solved one component at a time
    (:mod:`jghks.spectra.components`)."""
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    info = SolveRecord(operator="Delta0", bc=bc, hodge0=kind, hodge0_requested=hodge0,
                       mesh_sha256=mesh.sha256)
    solver = pop_solver(solver_options)  # what is left: blas_threads
    if mesh.n_components > 1:  # block diagonal: each component apart, then merged
        return by_component(mesh, k, 0, bc, lambda sub, kc: spectrum0(
            sub, kc, bc=bc, hodge0=kind, solver=solver, **solver_options), info,
            pencil=lambda: laplacians.laplacian0(mesh, bc=bc, hodge0=kind))
    K, M = laplacians.laplacian0(mesh, bc=bc, hodge0=kind)
    keep = laplacians.free_dofs(mesh, 0, bc)
    evals, evecs = eigenpairs(K, M, k, solver=solver, info=info, **solver_options)
    return Spectrum(evals, embed(evecs, keep, mesh.n_verts), 0, info)
