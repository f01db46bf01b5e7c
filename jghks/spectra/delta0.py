"""The Delta0 (Laplace-Beltrami) spectrum of a mesh."""

from __future__ import annotations

from ..mesh import Mesh
from ..mesh.container import takes_mesh
from ..operators import laplacians
from ..operators.pencil import Pencil
from ..options import DEFAULT_BC0, DEFAULT_HODGE0
from .components import by_component
from .solve import eigenpairs
from .record import SolveRecord
from .solvers import pop_solver
from .spectrum import Spectrum


@takes_mesh
def spectrum0(
    mesh: Mesh,
    k: int,
    *,
    bc: str = DEFAULT_BC0,
    hodge0: str = DEFAULT_HODGE0,
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta0 (Laplace-Beltrami), see :func:`laplacians.laplacian0`.

    A mesh of several components is solved one component at a time
    (:mod:`jghks.spectra.components`)."""
    return solve0(mesh, laplacians.laplacian0(mesh, bc=bc, hodge0=hodge0), k, **solver_options)


def solve0(mesh: Mesh, pencil: Pencil, k: int, **solver_options) -> Spectrum:
    """k smallest eigenpairs of the Delta0 ``pencil`` of ``mesh`` (built once by the caller)."""
    info = SolveRecord.of(pencil)
    solver = pop_solver(solver_options, "spectrum0")  # what is left: blas_threads
    if mesh.n_components > 1:  # block diagonal: each component apart, then merged
        return by_component(mesh, k, pencil, lambda sub, kc: spectrum0(
            sub, kc, bc=pencil.bc, hodge0=pencil.hodge0, solver=solver, **solver_options), info)
    evals, evecs = eigenpairs(pencil.stiffness, pencil.mass, k, solver=solver, info=info,
                              **solver_options)
    return Spectrum(evals, pencil.embed(evecs), 0, info)
