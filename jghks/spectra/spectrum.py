"""The spectrum type: the hand-off between the host (numpy/scipy, float64) and the JAX kernels.

A :class:`Spectrum` is a JAX pytree whose leaves are ``evals`` and ``evecs``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np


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
        info: how it was computed (boundary condition, Hodge stars actually used, solver, checks).
    """

    evals: Any
    evecs: Any
    degree: int = 0
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def k(self) -> int:
        return int(np.shape(self.evals)[0])

    def n_zero(self, rtol: float = 1e-6) -> int:
        """Number of eigenvalues below ``rtol`` times the largest one: the computed kernel
        dimension (beta0 for Delta0, beta1 for Delta1)."""
        ev = np.asarray(self.evals)
        return int(np.sum(ev <= rtol * ev.max()))


class _StaticInfo:
    """Hashable wrapper so that ``info`` can ride along as static pytree metadata."""

    def __init__(self, info: dict):
        self.info = info

    def __eq__(self, other):
        return isinstance(other, _StaticInfo) and repr(self.info) == repr(other.info)

    def __hash__(self):
        return hash(repr(self.info))


jax.tree_util.register_pytree_node(
    Spectrum,
    lambda s: ((s.evals, s.evecs), (s.degree, _StaticInfo(s.info))),
    lambda aux, leaves: Spectrum(leaves[0], leaves[1], aux[0], aux[1].info),
)


def embed(evecs: np.ndarray, keep: np.ndarray, n: int) -> np.ndarray:
    """(n, k) eigenvectors on every degree of freedom: zero rows where the boundary condition
    removed one (``keep``: the kept ones, sorted)."""
    if len(keep) == n:  # every degree of freedom kept (keep is sorted): at most one copy
        return np.ascontiguousarray(evecs)
    full = np.zeros((n, evecs.shape[1]))
    full[keep] = evecs
    return full
