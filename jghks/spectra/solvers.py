"""The eigensolvers as small frozen objects, passed as one ``solver=`` argument (the style of
lineax's solvers): what to run and its knobs, validated once when the object is made.

    jghks.spectrum1(mesh, 100, solver=jghks.ShiftInvert(iteration=jghks.Lanczos(tol=1e-10)))
    jghks.eigenpairs(K, M, 20, solver=jghks.Dense())

The 0.1 strings in place of an object (``"auto"``, ``"shift-invert"``, ``"dense"``,
``"scipy"``) and the keywords beside it (``driver``, ``factorization``, ``margin``,
``check_count``, ``tol``, ``maxiter``) were removed in 0.3: :func:`as_solver` and
:func:`pop_solver` refuse them, naming the object to use.
"""

from __future__ import annotations

import dataclasses
import math
import os

from ..linalg.factor import BACKENDS

#: Up to this many degrees of freedom a dense generalized eigensolve is faster (measured on this
#: 2-core VM, k = 10 and 40: dense/sparse time 0.9 for Delta1 at n = 533 and 1.2 for Delta0 at
#: n = 484, 2.6-8x slower from n = 900; at n = 1500 dense took 2.4 s against 0.4 s).
DENSE_MAX = 400


def _check_tol(tol, what: str) -> None:
    if not (isinstance(tol, (int, float)) and not isinstance(tol, bool) and math.isfinite(tol)
            and tol >= 0):
        raise ValueError(f"tol must be a finite number >= 0 (0: machine precision), got {tol!r}"
                         f" ({what})")


def _check_count(n, what: str, name: str, allow_none: bool = True) -> None:
    if n is None and allow_none:
        return
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"{name} must be " + ("None or " if allow_none else "")
                         + f"a positive integer, got {n!r} ({what})")


@dataclasses.dataclass(frozen=True)
class Lanczos:
    """Block thick-restart Lanczos on the shift-inverted operator (:mod:`jghks.linalg.lanczos`).

    Attributes:
        block: vectors per block (8 was fastest on 10k-30k unknowns; 4 and 12 slower).
        tol: Ritz residual relative to the Ritz value for the wanted pairs.
        max_restarts: restarts before ARPACK takes over.
        ncv_factor: basis size over wanted pairs (larger: fewer restarts, more Gram-Schmidt).
    """

    block: int = 8
    tol: float = 1e-12
    max_restarts: int = 30
    ncv_factor: float = 2.0

    def __post_init__(self):
        _check_count(self.block, "Lanczos", "block", allow_none=False)
        _check_tol(self.tol, "Lanczos")
        if not (isinstance(self.max_restarts, int) and self.max_restarts >= 0):
            raise ValueError(f"max_restarts must be an integer >= 0, got {self.max_restarts!r}")
        if not self.ncv_factor >= 1.0:
            raise ValueError(f"ncv_factor must be >= 1, got {self.ncv_factor!r}")


@dataclasses.dataclass(frozen=True)
class Arpack:
    """scipy's ARPACK (``eigsh``) on the same factorization. ``tol`` 0 is machine precision;
    ``maxiter`` None is ARPACK's default."""

    tol: float = 0.0
    maxiter: int | None = None

    def __post_init__(self):
        _check_tol(self.tol, "Arpack")
        _check_count(self.maxiter, "Arpack", "maxiter")


@dataclasses.dataclass(frozen=True)
class ShiftInvert:
    """Shift-invert on one sparse factorization of ``K - sigma M``, with the safeguards.

    Attributes:
        iteration: :class:`Lanczos` (default) or :class:`Arpack`.
        factorization: ``"auto"`` (CHOLMOD when cholespy is installed, else SuperLU),
            ``"cholmod"`` or ``"superlu"``.
        margin: extra pairs computed and dropped (None: max(8, k // 10)).
        check_count: certify completeness by an inertia count in a real gap.
        coexact_on_faces: in Delta1's exact-sequence solve, find the co-exact pairs as a
            problem on faces (:class:`jghks.spectra.coexact.FaceProblem`, the fast default);
            False: on edges with the projector onto the co-exact forms (the cross-check).
        threads: 2 lets a second thread take half of each Lanczos restart rotation, and run
            the count check's factorization while the iteration goes on, at the split point
            its Ritz values give at a restart (used when the final eigenvalues leave that
            point in a real gap, else counted again after); 1: everything in one thread.
            None: :func:`default_threads`.
    """

    iteration: Lanczos | Arpack = Lanczos()
    factorization: str = "auto"
    margin: int | None = None
    check_count: bool = True
    coexact_on_faces: bool = True
    threads: int | None = None

    def __post_init__(self):
        if not isinstance(self.iteration, (Lanczos, Arpack)):
            raise ValueError(f"iteration must be Lanczos(...) or Arpack(...), got "
                             f"{self.iteration!r}")
        if self.factorization not in BACKENDS:
            raise ValueError(f"factorization must be one of {BACKENDS}, got "
                             f"{self.factorization!r}")
        if self.margin is not None and not (isinstance(self.margin, int) and self.margin >= 0):
            raise ValueError(f"margin must be None or an integer >= 0, got {self.margin!r}")
        if self.threads not in (None, 1, 2):
            raise ValueError(f"threads must be None, 1 or 2, got {self.threads!r}")

    def thread_count(self) -> int:
        """``threads``, or :func:`default_threads` when None."""
        return default_threads() if self.threads is None else self.threads


def default_threads() -> int:
    """Threads a solve may use for independent work (the two parts of Delta1's exact
    sequence; the count check beside the iteration): ``$JGHKS_SOLVER_THREADS`` (1 or 2) when
    set (``jghks batch`` workers with one BLAS thread set 1), else 2 where this process may run
    on at least 2 cores. Each BLAS call stays single-threaded either way."""
    env = os.environ.get("JGHKS_SOLVER_THREADS")
    if env in ("1", "2"):
        return int(env)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return 2 if cores >= 2 else 1


@dataclasses.dataclass(frozen=True)
class Dense:
    """LAPACK on the dense matrices (small problems; refused above 20000 unknowns)."""


@dataclasses.dataclass(frozen=True)
class PlainEigsh:
    """Plain ``scipy.sparse.linalg.eigsh`` in shift-invert mode with scipy's own SuperLU and
    no safeguards: the benchmark baseline (its pairs are still certified by their residuals
    only where a caller asks)."""

    tol: float = 0.0
    maxiter: int | None = None

    def __post_init__(self):
        _check_tol(self.tol, "PlainEigsh")
        _check_count(self.maxiter, "PlainEigsh", "maxiter")


@dataclasses.dataclass(frozen=True)
class Auto:
    """:class:`Dense` up to ``dense_max`` unknowns (or when k + margin reaches n - 1), else
    ``sparse``."""

    dense_max: int = DENSE_MAX
    sparse: ShiftInvert = ShiftInvert()

    def __post_init__(self):
        _check_count(self.dense_max, "Auto", "dense_max", allow_none=False)
        if not isinstance(self.sparse, ShiftInvert):
            raise ValueError(f"sparse must be ShiftInvert(...), got {self.sparse!r}")


Solver = Auto | ShiftInvert | Dense | PlainEigsh

#: The 0.1 strings and the solver objects that replace them (for the refusal's message).
_STRINGS = {"auto": "jghks.Auto()", "shift-invert": "jghks.ShiftInvert()",
            "dense": "jghks.Dense()", "scipy": "jghks.PlainEigsh()"}

#: The 0.1 keywords beside ``solver=`` and where each one went (for the refusal's message).
_REMOVED = {
    "driver": "jghks.ShiftInvert(iteration=jghks.Lanczos() or jghks.Arpack())",
    "factorization": "jghks.ShiftInvert(factorization=...)",
    "margin": "jghks.ShiftInvert(margin=...)",
    "check_count": "jghks.ShiftInvert(check_count=...)",
    "tol": "jghks.ShiftInvert(jghks.Lanczos(tol=...)), jghks.Arpack(tol=...) or "
           "jghks.PlainEigsh(tol=...)",
    "maxiter": "jghks.ShiftInvert(jghks.Lanczos(max_restarts=...)), jghks.Arpack(maxiter=...) "
               "or jghks.PlainEigsh(maxiter=...)",
}

_OBJECTS = ("solver must be a solver object: jghks.Auto(), jghks.ShiftInvert(), jghks.Dense() or "
            "jghks.PlainEigsh()")


def as_solver(solver) -> Solver:
    """``solver``, checked to be a solver object (returned as it is). A 0.1 string is refused
    with the object that replaces it."""
    if isinstance(solver, (Auto, ShiftInvert, Dense, PlainEigsh)):
        return solver
    if isinstance(solver, str):
        hint = _STRINGS.get(solver)
        raise TypeError(f"{_OBJECTS}, got the string {solver!r}"
                        + (f" (use solver={hint})" if hint else "")
                        + "; the strings of 0.1 were removed in 0.3 (CHANGELOG.md)")
    raise TypeError(f"{_OBJECTS}, got {solver!r}")


def refuse_removed(options, what: str) -> None:
    """A TypeError when ``options`` (keyword names) holds a 0.1 solver keyword, naming where
    each one went."""
    given = [key for key in _REMOVED if key in options]
    if given:
        where = "; ".join(f"{key}= -> solver={_REMOVED[key]}" for key in given)
        many = len(given) > 1
        raise TypeError(f"{what}: the keyword{'s' if many else ''} "
                        f"{', '.join(k + '=' for k in given)} beside solver= "
                        f"{'were' if many else 'was'} removed in 0.3 (CHANGELOG.md); pass "
                        f"{'them' if many else 'it'} inside the solver object: {where}")


def sparse_part(solver: Solver, what: str) -> ShiftInvert:
    """The shift-invert solver inside ``solver`` (the exact sequence runs only that)."""
    if isinstance(solver, Auto):
        return solver.sparse
    if isinstance(solver, ShiftInvert):
        return solver
    raise ValueError(f"{what} runs shift-invert; got solver={solver!r}")


def iteration_tol(solver: Solver) -> float:
    """The user's tolerance in a solver (what residual certification allows 10x of)."""
    sparse = solver.sparse if isinstance(solver, Auto) else solver
    if isinstance(sparse, ShiftInvert):
        it = sparse.iteration
        return 0.0 if isinstance(it, Lanczos) and it.tol == Lanczos.tol else float(it.tol)
    return float(getattr(sparse, "tol", 0.0))


def pop_solver(options: dict, what: str = "spectrum") -> Solver:
    """Take ``solver`` out of ``options`` (a ``**kwargs`` dict; what is left are thread
    settings) and return the solver object (default :class:`Auto`), validated once, at entry; a
    0.1 keyword (``driver``, ``tol``, ...) is refused."""
    refuse_removed(options, what)
    return as_solver(options.pop("solver", Auto()))
