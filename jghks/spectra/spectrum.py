"""The spectrum type: the hand-off between the host (numpy/scipy, float64) and the JAX kernels.

A :class:`Spectrum` is a JAX pytree of arrays only (``evals``, ``evecs``, ``mask``); the solve
record (``info``) is host data beside it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from .record import SolveRecord, as_record


def check_k(k, n: int, name: str = "k") -> None:
    """The one check of a number of eigenpairs: an integer in [1, n], n the degrees of freedom."""
    if not (isinstance(k, (int, np.integer)) and not isinstance(k, bool) and 1 <= k <= n):
        raise ValueError(f"{name} must be an integer in [1, {n}] (the number of degrees of "
                         f"freedom), got {k!r}")


class SolverError(RuntimeError):
    """The eigensolver failed or its result did not pass a check; the message says what to do."""


@dataclasses.dataclass(frozen=True, eq=False)
class Spectrum:
    """k smallest eigenpairs of a Laplacian.

    Attributes:
        evals: (k,) ascending eigenvalues, >= 0, in L^-2.
        evecs: (n, k) eigenvectors as columns, one row per vertex (degree 0) or edge (degree 1),
            mass-orthonormal (``evecs.T @ mass @ evecs = I``), zero on the degrees of freedom
            that the boundary condition removes. Sign: the entry of largest magnitude of each
            column is positive (eigenvectors of repeated eigenvalues are any orthonormal basis).
        degree: 0 (functions on vertices) or 1 (1-forms on edges).
        mask: None (every pair is real), or (k,) 1 for a real pair and 0 for padding
            (:func:`jghks.pad_spectrum`): padded pairs contribute exactly zero to every kernel.
        info: the :class:`jghks.SolveRecord`: how it was computed (boundary condition, Hodge
            stars actually used, solver, checks, the residual of every pair). Host data, not
            part of the pytree.

    As a JAX pytree a Spectrum is its arrays only: leaves ``evals``, ``evecs`` and ``mask``,
    and the degree as static data (the same for every mesh). So spectra of different meshes
    with the same shapes stack (``jax.tree_util.tree_map(jnp.stack, a, b)``), vmap, and share
    one compiled program. A spectrum rebuilt by a JAX transformation has an empty ``info``:
    the solve record stays with the host object the solver returned.

    The solvers return float64 NumPy leaves (the host stage computes in float64; JAX's default
    float32 would silently round them): convert with ``jnp.asarray`` or :meth:`astype`.
    """

    evals: Any
    evecs: Any
    degree: int = 0
    info: SolveRecord = dataclasses.field(default_factory=SolveRecord)
    mask: Any = None

    def __post_init__(self):
        if not isinstance(self.info, SolveRecord):  # a dict from the caller: typed once here
            object.__setattr__(self, "info", as_record(self.info))

    @property
    def k(self) -> int:
        return int(np.shape(self.evals)[0])

    def n_zero(self, rtol: float = 1e-6) -> int:
        """Number of eigenvalues below ``rtol`` times the largest one: the computed kernel
        dimension (beta0 for Delta0, beta1 for Delta1). Padded pairs are not counted."""
        ev = np.asarray(self.evals)
        real = np.ones(len(ev), bool) if self.mask is None else np.asarray(self.mask) > 0
        return int(np.sum((ev <= rtol * ev[real].max()) & real))

    def astype(self, dtype=None) -> Spectrum:
        """The same spectrum with JAX array leaves of ``dtype`` (default: JAX's default float
        type, float32 unless x64 is on), on the default device; the record is kept."""
        dt = np.dtype(jax.dtypes.canonicalize_dtype(float if dtype is None else dtype))
        # converted on the host and transferred (jnp.asarray would compile per shape)
        evals, evecs, mask = jax.device_put(tuple(
            None if x is None else np.asarray(x, dt) for x in (self.evals, self.evecs, self.mask)))
        return Spectrum(evals, evecs, self.degree, self.info, mask)


jax.tree_util.register_pytree_node(
    Spectrum,
    lambda s: ((s.evals, s.evecs, s.mask), (s.degree,)),
    lambda aux, leaves: Spectrum(leaves[0], leaves[1], aux[0], SolveRecord(), leaves[2]),
)


def embed(evecs: np.ndarray, keep: np.ndarray, n: int) -> np.ndarray:
    """(n, k) eigenvectors on every degree of freedom: zero rows where the boundary condition
    removed one (``keep``: the kept ones, sorted)."""
    if len(keep) == n:  # every degree of freedom kept (keep is sorted): at most one copy
        return np.ascontiguousarray(evecs)
    full = np.zeros((n, evecs.shape[1]))
    full[keep] = evecs
    return full
