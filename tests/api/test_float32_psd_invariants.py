"""The GHKS tensor stays positive semi-definite in float32.

K1(t) = sum_i exp(-lam_i t) v_i v_i^T is PSD; at large t it is nearly rank one, and the closed
form m - r of the smaller eigenvalue, and a c - b^2 of the determinant, went below zero by
round-off (so log descriptors were NaN). Tested in float32, JAX's default."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jghks
from jghks.kernels import signatures as sig

HAND = Path(jghks.__file__).parent / "data" / "hand_lowres.obj"


@pytest.fixture(scope="module")
def hand_signatures():
    hand = jghks.load_mesh(HAND)
    (res,) = jghks.signatures_batch([hand], n_times=100, k=100)
    return res


def test_float32_invariants_never_negative(hand_signatures):
    g = hand_signatures.ghks
    assert np.asarray(g.det).dtype == np.float32
    for name in ("smaller", "larger", "trace", "det"):
        assert np.asarray(getattr(g, name)).min() >= 0, name
    for name in ("smaller", "det"):
        assert np.asarray(getattr(hand_signatures.ghks_normalized, name)).min() >= 0, name
        assert np.asarray(getattr(hand_signatures.ghks_vertex, name)).min() >= 0, name
    assert np.all(np.asarray(g.smaller) <= np.asarray(g.larger))


def test_float32_log_descriptors_finite(hand_signatures):
    for name in ("smaller", "det"):
        x = np.asarray(getattr(hand_signatures.ghks_vertex, name))
        assert np.all(np.isfinite(np.log(x + np.finfo(np.float32).tiny))), name


def test_rank_one_tensor_in_float32():
    # v v^T for many directions: exactly rank one, det and smaller 0 up to round-off
    rng = np.random.default_rng(0)
    v = rng.standard_normal((2000, 2)).astype(np.float32)
    a, b, c = v[:, 0] ** 2, v[:, 0] * v[:, 1], v[:, 1] ** 2
    K = jnp.asarray(np.stack([np.stack([a, b], -1), np.stack([b, c], -1)], -1))
    inv = sig.invariants(K)
    assert float(jnp.min(inv.det)) >= 0 and float(jnp.min(inv.smaller)) >= 0
    np.testing.assert_allclose(np.asarray(inv.larger), a + c, rtol=1e-5)


def test_clamp_only_round_off():
    # a truly indefinite tensor (negative weights) is not hidden: det stays negative
    K = jnp.asarray([[[1.0, 2.0], [2.0, 1.0]]], jnp.float32)
    inv = sig.invariants(K)
    np.testing.assert_allclose(np.asarray(inv.det), [-3.0])
    np.testing.assert_allclose(np.asarray(inv.smaller), [-1.0], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(inv.larger), [3.0], rtol=1e-6)


def test_close_eigenvalues_stay_accurate():
    K = jnp.asarray([[[1.0, 1e-4], [1e-4, 1.0 + 1e-4]]], jnp.float32)
    inv = sig.invariants(K)
    ref = np.linalg.eigvalsh(np.asarray(K, np.float64))[0]
    np.testing.assert_allclose(np.asarray(inv.smaller), ref[:1], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(inv.larger), ref[1:], rtol=1e-6)
