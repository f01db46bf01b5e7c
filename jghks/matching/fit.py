"""Descriptor matching with learned time-scale weights (pure JAX; fitted with optimistix).

The weighted descriptor distance between a point x of shape X and a point y of shape Y is

    d_w(x, y) = sum_c w_c (D_X[x, c] - D_Y[y, c])^2,     w_c = softplus(theta_c) > 0,

one weight per channel (signature and time scale). :func:`fit_time_weights` fits theta on
training correspondences by minimizing a contrastive cross-entropy: for each anchor x with
true match y*, the softmax over logits -d_w(x, y) of y* against sampled negatives y should pick
y*. It is smooth in theta, so a quasi-Newton minimiser (optimistix BFGS) converges in a few
dozen steps; the weights' overall scale plays the role of the softmax temperature, and a small
L2 penalty keeps it finite when the training matches are perfect.

Evaluation is :mod:`jghks.matching.evaluate`.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx


# ---------------------------------------------------------------------- weights and distances
def weights_from_params(theta):
    """w = softplus(theta): positive for every real theta, smooth."""
    return jax.nn.softplus(theta)


def params_from_weights(w):
    """The inverse of :func:`weights_from_params` (w > 0)."""
    w = jnp.asarray(w)
    return w + jnp.log(-jnp.expm1(-w))


def uniform_weights(n_channels: int, dtype=None):
    """w_c = 1 / c: d_w is then the mean squared channel difference."""
    return jnp.full((n_channels,), 1.0 / n_channels, dtype=dtype)


@jax.jit
def weighted_sq_distance(A, B, w):
    """(na, nb) d_w between every row of A (na, c) and every row of B (nb, c).

    Expanded as |a|_w^2 + |b|_w^2 - 2 a W b^T: one matrix product, not an (na, nb, c) tensor.
    """
    Aw = A * w
    d = jnp.sum(Aw * A, axis=1)[:, None] + jnp.sum(B * w * B, axis=1)[None, :] - 2.0 * Aw @ B.T
    return jnp.maximum(d, 0.0)


# ---------------------------------------------------------------------- the training loss
def sample_candidates(key, n_target: int, true_idx, n_negatives: int):
    """(n, 1 + n_negatives) candidate ids per anchor: the true match first, then negatives
    drawn uniformly from the other vertices of the target (never the true one)."""
    true_idx = jnp.asarray(true_idx)
    offset = jax.random.randint(key, (len(true_idx), n_negatives), 1, n_target)
    neg = (true_idx[:, None] + offset) % n_target
    return jnp.concatenate([true_idx[:, None], neg], axis=1)


def training_set(pairs: Sequence[tuple], n_anchors: int = 256, n_negatives: int = 127,
                 seed: int = 0, n_hard: int = 0):
    """Anchors (N, c) and candidates (N, 1 + n_negatives, c) from training pairs.

    ``pairs``: (D_X, D_Y, idx_x, idx_y) with idx_x[j] <-> idx_y[j] known correspondences. Up to
    ``n_anchors`` correspondences are drawn per pair, negatives uniformly among the other
    vertices of the target; of those, ``n_hard`` are instead the target vertices nearest to the
    anchor under uniform weights (hard negatives: random ones are mostly far in descriptor
    space, so a fit on them alone learns little about the near confusions that decide a
    nearest-neighbour match). Deterministic given ``seed``. Data preparation, so it runs in numpy
    on the host (JAX would compile one gather per mesh size); :func:`sample_candidates` is the
    jit-able equivalent for use inside JAX code.
    """
    rng = np.random.default_rng(seed)
    anchors, candidates = [], []
    for DX, DY, ix, iy in pairs:
        DX, DY = np.asarray(DX), np.asarray(DY)
        ix, iy = np.asarray(ix), np.asarray(iy)
        if len(ix) != len(iy):
            raise ValueError(f"training pair: {len(ix)} source ids but {len(iy)} targets")
        if not 0 <= n_hard <= n_negatives:
            raise ValueError(f"n_hard must lie in [0, n_negatives={n_negatives}], got {n_hard}")
        pick = rng.permutation(len(ix))[: min(n_anchors, len(ix))]
        offset = rng.integers(1, DY.shape[0], size=(len(pick), n_negatives - n_hard))
        parts = [iy[pick, None], (iy[pick, None] + offset) % DY.shape[0]]
        if n_hard:
            d = np.array(weighted_sq_distance(DX[ix[pick]], DY, np.ones(DX.shape[1])))
            d[np.arange(len(pick)), iy[pick]] = np.inf  # never the true match
            parts.append(np.argpartition(d, n_hard, axis=1)[:, :n_hard])
        cand = np.concatenate(parts, axis=1)
        anchors.append(DX[ix[pick]])
        candidates.append(DY[cand])
    return jnp.asarray(np.concatenate(anchors)), jnp.asarray(np.concatenate(candidates))


def matching_loss(theta, anchors, candidates, reg: float = 1e-3):
    """Mean cross-entropy of picking candidate 0 under logits -d_w, plus reg * |w|^2."""
    w = weights_from_params(theta)
    diff = anchors[:, None, :] - candidates  # (N, m, c)
    logits = -jnp.einsum("nmc,c->nm", diff * diff, w)
    ce = jax.nn.logsumexp(logits, axis=1) - logits[:, 0]
    return jnp.mean(ce) + reg * jnp.sum(w * w)


@partial(jax.jit, static_argnames=("max_steps",))
def fit_time_weights(anchors, candidates, w0=None, reg: float = 1e-3, rtol: float = 1e-7,
                     atol: float = 1e-9, max_steps: int = 256):
    """Fit channel weights by minimizing :func:`matching_loss` with optimistix BFGS.

    Args:
        anchors: (N, c) descriptors of training points; candidates: (N, m, c) descriptors of
            their candidate matches, the true one first (:func:`training_set`).
        w0: starting weights (c,), default uniform (1 / c).
    Returns:
        the ``optimistix.Solution``: ``fitted_weights(sol)`` gives w, ``sol.result`` says
        whether it converged (it does not raise: check ``sol.result == optx.RESULTS.successful``).
    """
    c = anchors.shape[1]
    w0 = uniform_weights(c, anchors.dtype) if w0 is None else jnp.asarray(w0, anchors.dtype)
    solver = optx.BFGS(rtol=rtol, atol=atol)

    def fn(theta, args):
        return matching_loss(theta, *args)

    return optx.minimise(fn, solver, params_from_weights(w0), args=(anchors, candidates, reg),
                         max_steps=max_steps, throw=False)


def fitted_weights(solution) -> jax.Array:
    """The positive weights of a :func:`fit_time_weights` solution."""
    return weights_from_params(solution.value)


def converged(solution) -> bool:
    return bool(solution.result == optx.RESULTS.successful)
