"""Delta0 and Delta1 (stiffness, mass) as JAX functions of ``verts``: the values on the fixed
sparsity patterns of a :class:`~jghks.diff.topology.Topology`, equal to the scipy assembly of
:func:`jghks.operators.laplacian0` / :func:`jghks.operators.laplacian1` (docs/method.md §3).

Each function returns ``(K_values, M_values, K_pattern, M_pattern)``; ``pattern.csr(values)``
gives the scipy matrix on the host (:func:`to_scipy`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import geometry as geo
from .topology import Scatter, Topology


def scatter(s: Scatter, source):
    """The (nnz,) values of a scatter from its source vector."""
    source = jnp.asarray(source)
    coef = jnp.asarray(s.coef, source.dtype)
    return jax.ops.segment_sum(coef * source[s.src], s.target, num_segments=s.pattern.nnz)


def _check_kind(hodge0: str, delta1: bool = False):
    if hodge0 == "auto":
        raise ValueError("hodge0='auto' picks a star from the current positions, which is not a "
                         "differentiable choice; pass 'mixed' (the default), 'dec' or "
                         "'barycentric'")
    allowed = tuple(k for k in geo.HODGE0_KINDS if not (delta1 and k == "whitney"))
    if hodge0 not in allowed:
        raise ValueError(f"hodge0 must be one of {allowed}, got {hodge0!r}")


def laplacian0(verts, topo, bc: str = "neumann", hodge0: str = "mixed"):
    """Delta0: cotan stiffness d0^T hodge1_dec d0 and mass hodge0(kind), on the kept vertices
    of ``bc`` ("neumann": all, "dirichlet": interior). Returns (K, M, K_pattern, M_pattern)."""
    _check_kind(hodge0)
    topo = Topology.of(topo, np.shape(verts)[0])
    Ks, Ms = topo.delta0(bc, hodge0)
    K = scatter(Ks, geo.edge_cotan_weights(verts, topo))
    if hodge0 == "whitney":
        M = scatter(Ms, geo.face_areas(geo.corners(verts, topo)))
    else:
        M = scatter(Ms, geo.dual_areas(verts, topo, hodge0))
    return K, M, Ks.pattern, Ms.pattern


def laplacian1(verts, topo, bc: str = "absolute", hodge1_stiffness: str = "whitney",
               hodge0: str = "mixed"):
    """Delta1 of the paper: stiffness d1^T hodge2 d1 + S d0 hodge0^-1 d0^T S (S the Whitney or
    DEC 1-form star), mass the Whitney 1-form star, on the kept edges of ``bc`` ("absolute":
    all; "relative": boundary edges and vertices dropped from the complex). Returns
    (K, M, K_pattern, M_pattern)."""
    _check_kind(hodge0, delta1=True)
    topo = Topology.of(topo, np.shape(verts)[0])
    parts = topo.delta1(bc, hodge1_stiffness)
    p = geo.corners(verts, topo)
    areas = geo.face_areas(p)
    local = geo.whitney_hodge1_local(p, areas).reshape(-1)
    s_source = local if hodge1_stiffness == "whitney" else geo.edge_cotan_weights(verts, topo)
    sd0 = scatter(parts["sd0"], s_source)
    inv_star0 = 1.0 / geo.dual_areas(verts, topo, hodge0)
    pi, qi, vi, target = parts["pairs"]
    co_exact = jax.ops.segment_sum(sd0[pi] * sd0[qi] * inv_star0[vi], target,
                                   num_segments=parts["pattern"].nnz)
    K = scatter(parts["curl"], 1.0 / areas) + co_exact
    M = scatter(parts["mass"], local)
    return K, M, parts["pattern"], parts["mass"].pattern


def to_scipy(values, pattern):
    """The host scipy CSR matrix of (nnz,) values on ``pattern``."""
    return pattern.csr(np.asarray(values))
