"""Differentiable Delta0 and Delta1 spectra of a mesh given by its vertex positions.

``spectrum0(verts, faces, k)`` and ``spectrum1(verts, faces, k)`` return JAX arrays
``(evals (k,), evecs (n, k))`` that ``jax.grad`` / ``jax.vjp`` differentiate with respect to
``verts`` (traced or not), under ``jax.jit`` (close over ``faces``; ``k``, ``bc`` and the star
kinds are static) and ``jax.vmap`` over poses sharing one connectivity (the host solves run one
pose after the other). The forward pass is the certified host solver on the pencil assembled
from the current positions; see :mod:`jghks.diff.eigen` for the reverse mode and what it does
for clusters of equal eigenvalues.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from . import assembly
from .eigen import pencil_eigh
from .topology import Topology


def _embed(evecs, keep, n):
    if len(keep) == n:
        return evecs
    return jnp.zeros((n, evecs.shape[1]), evecs.dtype).at[keep].set(evecs)


def spectrum0(verts, faces, k: int, bc: str = "neumann", hodge0: str = "mixed"):
    """The k smallest Delta0 (Laplace-Beltrami) eigenpairs at ``verts`` (v, 3), as
    :func:`jghks.spectrum0`: ``(evals (k,), evecs (v, k))``, evecs mass-orthonormal, zero at
    the boundary vertices for ``bc="dirichlet"``; differentiable in ``verts``.

    ``faces``: a static (f, 3) integer NumPy array or a :class:`Topology`. ``hodge0``:
    ``"mixed"`` (default), ``"barycentric"``, ``"dec"`` or ``"whitney"`` (the P1 mass).
    The eigenvectors of a cluster of equal eigenvalues have no gradient; rotation-invariant
    functions of them (heat trace, HKS sums) do (:mod:`jghks.diff.eigen`).
    """
    verts = jnp.asarray(verts)
    topo = Topology.of(faces, verts.shape[0])
    K, M, kp, mp = assembly.laplacian0(verts, topo, bc, hodge0)
    evals, evecs = pencil_eigh(K, M, kp, mp, int(k))
    return evals, _embed(evecs, topo.free(0, bc), topo.n_verts)


def spectrum1(verts, faces, k: int, bc: str = "absolute", hodge1_stiffness: str = "whitney",
              hodge0: str = "mixed"):
    """The k smallest Delta1 eigenpairs on 1-forms at ``verts``, as :func:`jghks.spectrum1`:
    ``(evals (k,), evecs (e, k))`` on all edges (zero on the boundary edges for
    ``bc="relative"``), Whitney-mass-orthonormal, harmonic forms (zero eigenvalues) included;
    differentiable in ``verts``. The edges are numbered as :attr:`jghks.Mesh.edges` (sorted,
    lower -> higher vertex). The forward solve is the direct shift-invert solve of the
    assembled Delta1 (the same eigenvalues as the exact-sequence method).

    The eigenvectors of a cluster have no gradient; rotation-invariant functions of them (the
    heat kernel's traces summed over faces, GHKS sums) do (:mod:`jghks.diff.eigen`).
    """
    verts = jnp.asarray(verts)
    topo = Topology.of(faces, verts.shape[0])
    K, M, kp, mp = assembly.laplacian1(verts, topo, bc, hodge1_stiffness, hodge0)
    evals, evecs = pencil_eigh(K, M, kp, mp, int(k))
    return evals, _embed(evecs, topo.free(1, bc), topo.n_edges)


def pencil0(verts, faces, bc: str = "neumann", hodge0: str = "mixed"):
    """(K, M) of Delta0 at ``verts`` as host scipy matrices (from the JAX assembly)."""
    topo = Topology.of(faces, np.shape(verts)[0])
    K, M, kp, mp = assembly.laplacian0(verts, topo, bc, hodge0)
    return kp.csr(np.asarray(K)), mp.csr(np.asarray(M))
