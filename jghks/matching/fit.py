"""Descriptor matching with learned time-scale weights (pure JAX; fitted with optimistix).

The weighted descriptor distance between a point x of shape X and a point y of shape Y is

    d_w(x, y) = sum_c w_c (D_X[x, c] - D_Y[y, c])^2,     w_c = softplus(theta_c) > 0,

one weight per channel (signature and time scale). :func:`fit_time_weights` fits theta on
training correspondences by minimizing a contrastive cross-entropy: for each anchor x with
true match y*, the softmax over logits -d_w(x, y) of y* against sampled negatives y should pick
y*. It is smooth in theta, so a quasi-Newton minimiser (optimistix BFGS) converges in a few
dozen steps; the weights' overall scale plays the role of the softmax temperature, and a small
L2 penalty keeps it finite when the training matches are perfect. The training data
(:class:`TrainingSet`) holds candidate ids into one stacked table of target descriptors, not the
candidates' descriptors: the loss gathers them block by block.

Evaluation is :mod:`jghks.matching.evaluate`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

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


# ---------------------------------------------------------------------- the training set
class TrainingSet(NamedTuple):
    """Training correspondences for :func:`fit_time_weights` (a pytree: jit-able as one argument).

    Candidates are row ids into one stacked table of target descriptors, so the candidates'
    descriptors are never materialised as an (N, m, c) block: :func:`matching_loss` gathers them.

    Attributes:
        anchors: (N, c) descriptors of the training points.
        candidates: (N, m) int ids into ``targets``; column 0 is the true match, the rest
            negatives (never the true row).
        targets: (R, c) the target descriptors of every training pair stacked, each target's
            rows once (R = sum of the target sizes).
    """

    anchors: jax.Array
    candidates: jax.Array
    targets: jax.Array


def sample_candidates(key, n_target: int, true_idx, n_negatives: int):
    """(n, 1 + n_negatives) candidate ids per anchor: the true match first, then negatives
    drawn uniformly from the other vertices of the target (never the true one)."""
    true_idx = jnp.asarray(true_idx)
    offset = jax.random.randint(key, (len(true_idx), n_negatives), 1, n_target)
    neg = (true_idx[:, None] + offset) % n_target
    return jnp.concatenate([true_idx[:, None], neg], axis=1)


def training_set(pairs: Sequence[tuple], n_anchors: int = 256, n_negatives: int = 127,
                 seed: int = 0, n_hard: int = 0) -> TrainingSet:
    """A :class:`TrainingSet` (anchors (N, c), candidate ids (N, 1 + n_negatives), targets (R, c))
    from training pairs.

    ``pairs``: (D_X, D_Y, idx_x, idx_y) with D_X (n_x, c), D_Y (n_y, c) and idx_x[j] <-> idx_y[j]
    known correspondences. Up to ``n_anchors`` correspondences are drawn per pair, negatives
    uniformly among the other vertices of the target; of those, ``n_hard`` are instead the target
    vertices nearest to the anchor under uniform weights (hard negatives: random ones are mostly
    far in descriptor space, so a fit on them alone learns little about the near confusions that
    decide a nearest-neighbour match). The targets D_Y are stacked in pair order (R = sum of
    n_y), and a candidate id of pair p is its vertex id in D_Y plus the rows of the targets before
    it. Deterministic given ``seed``. Data preparation, so it runs in numpy on the host (JAX would
    compile one gather per mesh size); :func:`sample_candidates` is the jit-able equivalent for
    use inside JAX code.
    """
    rng = np.random.default_rng(seed)
    anchors, candidates, targets = [], [], []
    row0 = 0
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
        anchors.append(DX[ix[pick]])
        candidates.append(np.concatenate(parts, axis=1) + row0)
        targets.append(DY)
        row0 += DY.shape[0]
    if row0 > np.iinfo(np.int32).max:
        raise ValueError(f"{row0} target rows do not fit int32 candidate ids")
    return TrainingSet(jnp.asarray(np.concatenate(anchors)),
                       jnp.asarray(np.concatenate(candidates).astype(np.int32)),
                       jnp.asarray(np.concatenate(targets)))


# ---------------------------------------------------------------------- the training loss
#: Default bound on one chunk's gathered candidate block, chunk * m * c elements (32 MiB in f64).
CHUNK_ELEMENTS = 1 << 22


def _described(x) -> str:
    return f"an array of shape {tuple(x.shape)}" if hasattr(x, "shape") else type(x).__name__


def _checked(data) -> TrainingSet:
    if not (isinstance(data, (tuple, list)) and len(data) == 3):
        raise TypeError(
            "expected a TrainingSet (jghks.matching.training_set: anchors, candidate ids into "
            f"targets, targets), got {_described(data)}; 0.2's fit_time_weights(anchors, "
            "candidates) with an (N, m, c) candidate tensor was removed in 0.3 (CHANGELOG.md)")
    A, idx, Y = (jnp.asarray(x) for x in data)
    if A.ndim != 2 or Y.ndim != 2 or A.shape[1] != Y.shape[1]:
        raise ValueError(f"anchors (N, c) and targets (R, c) expected, got {A.shape}, {Y.shape}")
    if idx.ndim != 2 or idx.shape[0] != A.shape[0] or not jnp.issubdtype(idx.dtype, jnp.integer):
        raise ValueError(f"candidates: (N={A.shape[0]}, m) integer row ids expected, got "
                         f"{idx.shape} {idx.dtype} (candidate ids into targets, not descriptors)")
    return TrainingSet(A, idx, Y)


def _chunk_size(n: int, m: int, c: int, chunk: int | None) -> int:
    if chunk is None:
        chunk = CHUNK_ELEMENTS // max(1, m * c)
    return max(1, min(int(chunk), n))


def matching_loss(theta, data: TrainingSet, reg: float = 1e-3, chunk: int | None = None):
    """Mean cross-entropy of picking candidate 0 under logits -d_w, plus reg * |w|^2.

    Args:
        theta: (c,) parameters, w = softplus(theta).
        data: a :class:`TrainingSet`: anchors (N, c), candidates (N, m) ids into targets (R, c).
        chunk: anchors per block (static); default: as many as keep chunk * m * c under
            :data:`CHUNK_ELEMENTS`.
    Returns:
        the scalar loss.

    d_w(a, y) = |a|_w^2 + |y|_w^2 - 2 (a * w) . y, clamped at 0 like
    :func:`weighted_sq_distance`: |y|_w^2 of every target row is one (R, c) -> (R,) reduction,
    and the cross terms are dot products with candidate rows gathered inside the loss, one block
    of ``chunk`` anchors at a time (``lax.map`` over rematerialised blocks), so neither the value
    nor ``jax.grad`` of it holds more than a (chunk, m, c) block of candidates.
    """
    A, idx, Y = _checked(data)
    (N, c), m = A.shape, idx.shape[1]
    w = weights_from_params(theta)
    yy = jnp.sum(Y * w * Y, axis=1)  # (R,)

    def block_ce(a, i, keep):  # (B, c), (B, m), (B,) -> sum of the kept anchors' cross-entropy
        aw = a * w
        cross = jnp.einsum("bc,bmc->bm", aw, Y[i])
        d = jnp.maximum(jnp.sum(aw * a, axis=1)[:, None] + yy[i] - 2.0 * cross, 0.0)
        ce = jax.nn.logsumexp(-d, axis=1) + d[:, 0]
        return jnp.sum(jnp.where(keep, ce, 0.0))

    B = _chunk_size(N, m, c, chunk)
    if B >= N:
        total = block_ce(A, idx, True)
    else:
        n = -(-N // B)
        pad = n * B - N  # padded anchors (zeros, candidate row 0) are masked out
        blocks = (jnp.pad(A, ((0, pad), (0, 0))).reshape(n, B, c),
                  jnp.pad(idx, ((0, pad), (0, 0))).reshape(n, B, m),
                  (jnp.arange(n * B) < N).reshape(n, B))
        total = jnp.sum(jax.lax.map(jax.checkpoint(lambda x: block_ce(*x)), blocks))
    return total / N + reg * jnp.sum(w * w)


def fit_time_weights(data: TrainingSet, w0=None, reg: float = 1e-3, rtol: float = 1e-7,
                     atol: float = 1e-9, max_steps: int = 256, chunk: int | None = None):
    """Fit channel weights by minimizing :func:`matching_loss` with optimistix BFGS
    (:func:`minimise_time_weights`, jitted), with a UserWarning when the fit did not converge
    (on concrete results; under a transformation the caller checks :func:`converged`). Same
    arguments and result as :func:`minimise_time_weights`."""
    solution = minimise_time_weights(data, w0, reg, rtol, atol, max_steps, chunk)
    if not isinstance(solution.result, jax.core.Tracer) and not converged(solution):
        warnings.warn(f"fit_time_weights did not converge ({solution.result}): the weights are "
                      "the last iterate; raise max_steps, or loosen rtol/atol (check with "
                      "jghks.matching.converged(solution))", UserWarning, stacklevel=2)
    return solution


@partial(jax.jit, static_argnames=("max_steps", "chunk"))
def minimise_time_weights(data: TrainingSet, w0=None, reg: float = 1e-3, rtol: float = 1e-7,
                          atol: float = 1e-9, max_steps: int = 256, chunk: int | None = None):
    """Fit channel weights by minimizing :func:`matching_loss` with optimistix BFGS: the pure,
    jitted fit (no warning: check :func:`converged`).

    Args:
        data: a :class:`TrainingSet` (:func:`training_set`): anchors (N, c), candidate ids
            (N, m) into targets (R, c), the true match first.
        w0: starting weights (c,), default uniform (1 / c).
        chunk: anchors per block of the loss (static; see :func:`matching_loss`).
    Returns:
        the ``optimistix.Solution``: ``fitted_weights(sol)`` gives w, ``sol.result`` says
        whether it converged (it does not raise: check ``sol.result == optx.RESULTS.successful``).
    """
    data = _checked(data)
    dtype = data.anchors.dtype
    c = data.anchors.shape[1]
    w0 = uniform_weights(c, dtype) if w0 is None else jnp.asarray(w0, dtype)
    solver = optx.BFGS(rtol=rtol, atol=atol)

    def fn(theta, args):
        return matching_loss(theta, *args, chunk=chunk)

    return optx.minimise(fn, solver, params_from_weights(w0), args=(data, reg),
                         max_steps=max_steps, throw=False)


def fitted_weights(solution) -> jax.Array:
    """The positive weights of a :func:`fit_time_weights` solution."""
    return weights_from_params(solution.value)


def converged(solution) -> bool:
    return bool(solution.result == optx.RESULTS.successful)
