"""The Delta1 spectrum on 1-forms, alone (:func:`spectrum1`) or with Delta0 (:func:`spectra01`)."""

from __future__ import annotations

import numpy as np
import threadpoolctl

from ..mesh import Mesh
from ..operators import laplacians
from ..operators.pencil import Pencil
from ..options import DEFAULT_BC1, DEFAULT_HODGE0, DEFAULT_HODGE1_STIFFNESS, paired_bc0
from .components import by_component
from .delta0 import spectrum0
from .exact_sequence import exact_sequence
from .certify import certify
from .solve import eigenpairs
from .solvers import (
    DENSE_MAX, Auto, Dense, PlainEigsh, iteration_tol, pop_solver, sparse_part,
)
from .record import SolveRecord
from .spectrum import Spectrum, check_k
from ..mesh.container import takes_mesh


@takes_mesh
def spectrum1(
    mesh: Mesh,
    k: int,
    *,
    bc: str = DEFAULT_BC1,
    hodge1_stiffness: str = DEFAULT_HODGE1_STIFFNESS,
    hodge0: str = DEFAULT_HODGE0,
    method: str = "auto",
    spectrum0_hint: Spectrum | None = None,
    **solver_options,
) -> Spectrum:
    """k smallest eigenpairs of Delta1 on 1-forms, see :func:`laplacians.laplacian1`.

    ``method``:

    - ``"exact-sequence"`` (the default for ``hodge1_stiffness="whitney"`` beyond small meshes):
      the exact part from Delta0 and the harmonic and co-exact part from a much sparser problem
      (:mod:`jghks.spectra.coexact`), split at a point counted by inertia (see
      :func:`jghks.spectra.exact_sequence.exact_sequence`); the
      same eigenvalues as the direct solve, about ten times faster. ``spectrum0_hint`` may pass
      a Delta0 spectrum with the matching boundary condition and star (Neumann for absolute,
      Dirichlet for relative) to reuse it where it holds every Delta0 eigenvalue below the
      split. ``threads`` (1 or 2; default the solver's ``ShiftInvert(threads=)``, itself 2 on
      a machine with 2 or more cores) runs the two parts side by side.
    - ``"direct"``: shift-invert on the assembled Delta1 (any ``hodge1_stiffness``).
    """
    check_delta1_options(mesh, laplacians.resolve_hodge0(mesh, hodge0))
    pencil = laplacians.laplacian1(mesh, bc=bc, hodge1_stiffness=hodge1_stiffness, hodge0=hodge0)
    return solve1(mesh, pencil, k, method=method, spectrum0_hint=spectrum0_hint,
                  **solver_options)


def solve1(mesh: Mesh, pencil: Pencil, k: int, *, method: str = "auto",
           spectrum0_hint: Spectrum | None = None, **solver_options) -> Spectrum:
    """k smallest eigenpairs of the Delta1 ``pencil`` of ``mesh`` (built once by the caller);
    the options of :func:`spectrum1`."""
    bc, kind, hodge1_stiffness = pencil.bc, pencil.hodge0, pencil.hodge1_stiffness
    solver = pop_solver(solver_options, "spectrum1")  # what is left: threads, blas_threads
    check_hint(spectrum0_hint, mesh, pencil)
    keep = pencil.keep
    info = SolveRecord.of(pencil)
    if method not in ("auto", "exact-sequence", "direct"):
        raise ValueError(f"method must be 'auto', 'exact-sequence' or 'direct', got {method!r}")
    plain = isinstance(solver, (Dense, PlainEigsh))
    dense_max = solver.dense_max if isinstance(solver, Auto) else DENSE_MAX
    if method == "auto":
        method = ("exact-sequence" if hodge1_stiffness == "whitney" and not plain
                  and len(keep) > dense_max else "direct")
    if method == "exact-sequence" and hodge1_stiffness != "whitney":
        raise ValueError("method='exact-sequence' needs hodge1_stiffness='whitney' (with the DEC "
                         "star the exact forms are not eigenvectors); use method='direct'.")
    info.method = method
    if mesh.n_components > 1:  # block diagonal: each component apart, then merged
        return by_component(mesh, k, pencil, lambda sub, kc: spectrum1(
            sub, kc, bc=bc, hodge1_stiffness=hodge1_stiffness, hodge0=kind, method=method,
            solver=solver, **solver_options), info)
    threads = solver_options.pop("threads", None)
    if method == "direct":
        evals, evecs = eigenpairs(pencil.stiffness, pencil.mass, k, solver=solver, info=info,
                                  **solver_options)
    else:
        blas_threads = solver_options.pop("blas_threads", 1)
        if solver_options:
            raise TypeError(f"spectrum1: unknown options {sorted(solver_options)}")
        with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
            evals, evecs, _ = exact_sequence(mesh, pencil, k, spectrum0_hint, info,
                                             solver=sparse_part(solver, "method='exact-sequence'"),
                                             threads=threads)
            certify_delta1(pencil, evals, evecs, info, iteration_tol(solver))
    return Spectrum(evals, pencil.embed(evecs), 1, info)


def certify_delta1(pencil: Pencil, evals, evecs, info, tol=0.0) -> None:
    """The explicit residuals of exact-sequence pairs against Delta1 itself (matrix-free)."""
    certify(info, (pencil.apply_stiffness, pencil.n), pencil.mass, evals, evecs, tol)


def check_delta1_options(mesh: Mesh, kind: str) -> None:
    """What every Delta1 path accepts, checked once before any work: a diagonal 0-form star
    (on every path alike, so that the operator never depends on the mesh size). The
    iteration's tol and restarts are checked by the solver objects when they are made."""
    if kind == "whitney":
        raise ValueError(
            f"{mesh.name}: hodge0='whitney' (the P1 mass) is not diagonal, so Delta1's "
            "stiffness S d0 hodge0^-1 d0^T S would be dense; use 'auto', 'dec', 'mixed' or "
            "'barycentric' for Delta1 (Delta0 alone accepts 'whitney').")


def check_hint(hint: Spectrum | None, mesh: Mesh, pencil: Pencil) -> None:
    """Refuse a Delta0 ``spectrum0_hint`` that is not this mesh's with the matching boundary
    condition and star: reusing another pose's spectrum would give wrong Delta1 pairs (relative
    residual 0.998 on a pose pair)."""
    if hint is None:
        return
    bc, bc0, kind = pencil.bc, pencil.bc0, pencil.hodge0
    if not isinstance(hint, Spectrum) or hint.degree != 0:
        raise ValueError("spectrum0_hint must be a Delta0 Spectrum (jghks.spectrum0)")
    info = hint.info
    problems = []
    if info.mesh_sha256 != mesh.sha256:
        problems.append("it was computed on another mesh (its fingerprint "
                        f"{str(info.mesh_sha256)[:12]} is not this mesh's "
                        f"{mesh.sha256[:12]}: a pose of the same connectivity counts as "
                        "another mesh)" if info.mesh_sha256 else
                        "it carries no mesh fingerprint (not made by jghks.spectrum0)")
    if info.bc != bc0:
        problems.append(f"its boundary condition is {info.bc!r}, Delta1 with bc={bc!r} "
                        f"needs {bc0!r}")
    if info.hodge0 != kind:
        problems.append(f"its hodge0 is {info.hodge0!r}, this solve uses {kind!r}")
    if problems:
        raise ValueError(f"{mesh.name}: spectrum0_hint cannot be used: {'; '.join(problems)}. "
                         f"Pass jghks.spectrum0(mesh, k, bc={bc0!r}, hodge0={kind!r}) of this "
                         "mesh, or no hint.")


@takes_mesh
def spectra01(mesh: Mesh, k0: int, k1: int, *, bc: str = DEFAULT_BC1, hodge0: str = DEFAULT_HODGE0,
              threads: int | None = None, blas_threads: int | None = 1,
              **solver_options) -> tuple[Spectrum, Spectrum]:
    """Delta0 (k0 pairs) and Delta1 (k1 pairs, Whitney stars, exact sequence) in one solve.

    Delta0 has the boundary condition that pairs with ``bc`` (Neumann with absolute,
    Dirichlet with relative), so its eigenpairs are Delta1's exact part: it is computed once,
    in a thread of its own beside the co-exact part when ``threads=2`` (the default on a
    machine with 2 or more cores). The result equals ``spectrum0`` and ``spectrum1`` called
    one after the other.
    """
    kind = laplacians.resolve_hodge0(mesh, hodge0)
    check_delta1_options(mesh, kind)
    solver = pop_solver(solver_options, "spectra01")
    if solver_options:
        raise TypeError(f"spectra01: unknown options {sorted(solver_options)}")
    pencil = laplacians.laplacian1(mesh, bc=bc, hodge0=kind)
    bc0 = pencil.bc0
    check_k(k0, len(pencil.factors.verts), "k0")
    if mesh.n_components > 1:  # one component at a time, each with its own joint solve
        return _spectra01_by_component(mesh, k0, k1, bc, kind, hodge0, threads=threads,
                                       blas_threads=blas_threads, solver=solver)
    dense_max = solver.dense_max if isinstance(solver, Auto) else DENSE_MAX
    if pencil.n <= dense_max or isinstance(solver, (Dense, PlainEigsh)):
        # small (the plain paths are as fast), or a solver the exact sequence does not run
        s0 = spectrum0(mesh, k0, bc=bc0, hodge0=kind, blas_threads=blas_threads, solver=solver)
        return s0, spectrum1(mesh, k1, bc=bc, hodge0=kind, spectrum0_hint=s0,
                             blas_threads=blas_threads, threads=threads, solver=solver)
    info = SolveRecord.of(pencil, method="exact-sequence")
    info.hodge0_requested = hodge0
    with threadpoolctl.threadpool_limits(limits=blas_threads, user_api="blas"):
        evals, evecs, s0 = exact_sequence(mesh, pencil, k1, None, info,
                                          solver=sparse_part(solver, "spectra01"),
                                          threads=threads, delta0_k=k0)
        certify_delta1(pencil, evals, evecs, info, iteration_tol(solver))
    s0 = Spectrum(np.asarray(s0.evals)[:k0], np.asarray(s0.evecs)[:, :k0], 0, s0.info.copy())
    if s0.info.residual_max is None or len(s0.info.residuals) != k0:
        K0, M0 = laplacians.laplacian0(mesh, bc=bc0, hodge0=kind)
        keep0 = pencil.factors.verts
        certify(s0.info, K0, M0, s0.evals, np.asarray(s0.evecs)[keep0], iteration_tol(solver))
    return s0, Spectrum(evals, pencil.embed(evecs), 1, info)


def _spectra01_by_component(mesh, k0, k1, bc, kind, hodge0, threads=None, **options):
    """Both spectra of a mesh of several components, each operator one component at a time
    (small components densely on their block; the large ones share nothing across the two
    operators, which costs at most the Delta0 part twice)."""
    s0 = spectrum0(mesh, k0, bc=paired_bc0(bc), hodge0=kind, **options)
    s1 = spectrum1(mesh, k1, bc=bc, hodge0=kind, threads=threads, **options)
    s0.info.hodge0_requested = s1.info.hodge0_requested = hodge0
    return s0, s1
