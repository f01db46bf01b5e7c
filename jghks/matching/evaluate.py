"""Evaluation of descriptor matching: nearest neighbours in descriptor space under the weighted
distance of :mod:`jghks.matching.fit`, ranks of the true match (the cumulative match
characteristic), and geodesic-error curves (Princeton protocol: the fraction of matches whose
geodesic error divided by sqrt(area) of the target is at most eps).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .fit import weighted_sq_distance


@jax.jit
def _nearest_block(Q, D, w):
    return jnp.argmin(weighted_sq_distance(Q, D, w), axis=1)


@jax.jit
def _rank_block(Q, D, w, true_idx):
    d = weighted_sq_distance(Q, D, w)
    d_true = jnp.take_along_axis(d, true_idx[:, None], axis=1)
    return jnp.sum(d < d_true, axis=1)


def _blocks(n: int, chunk: int):
    return [(s, min(s + chunk, n)) for s in range(0, n, chunk)]


def nearest_neighbours(queries, targets, w, chunk: int = 2048) -> np.ndarray:
    """(nq,) id of the target row nearest to each query row under d_w."""
    Q, D = jnp.asarray(queries), jnp.asarray(targets)
    w = jnp.asarray(w, Q.dtype)
    return np.concatenate([np.asarray(_nearest_block(Q[a:b], D, w))
                           for a, b in _blocks(len(Q), chunk)]).astype(np.int64)


def true_match_ranks(queries, targets, w, true_idx, chunk: int = 2048) -> np.ndarray:
    """(nq,) rank of the true match among all targets (0 = nearest: a top-1 hit)."""
    Q, D = jnp.asarray(queries), jnp.asarray(targets)
    w, t = jnp.asarray(w, Q.dtype), jnp.asarray(true_idx)
    return np.concatenate([np.asarray(_rank_block(Q[a:b], D, w, t[a:b]))
                           for a, b in _blocks(len(Q), chunk)]).astype(np.int64)


def cmc(ranks, max_rank: int = 10) -> np.ndarray:
    """Cumulative match characteristic: hit rate in the top r, for r = 1 .. max_rank."""
    ranks = np.asarray(ranks)
    return np.array([(ranks < r).mean() for r in range(1, max_rank + 1)])


EPSILONS = np.linspace(0.0, 0.25, 51)


def error_curve(normalized_errors, eps=EPSILONS) -> np.ndarray:
    """Fraction of matches with geodesic error / sqrt(area) <= eps, for each eps."""
    e = np.asarray(normalized_errors)
    return np.array([(e <= x).mean() for x in np.asarray(eps)])


def curve_area(curve, eps=EPSILONS) -> float:
    """Normalized area under an error curve (1 = every match exact; trapezoid rule)."""
    eps = np.asarray(eps)
    c = np.asarray(curve)
    return float(np.sum((c[1:] + c[:-1]) * np.diff(eps)) / 2.0 / (eps[-1] - eps[0]))
