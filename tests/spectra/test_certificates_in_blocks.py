"""The residual certificate computed a block of columns at a time: the same numbers as all at
once, and the operator never sees more than a block (the memory of the check stays bounded)."""

import numpy as np
import scipy.sparse as sp

from jghks.spectra.certify import residual_block, residuals


def test_blocked_residuals_equal_the_whole_and_bound_the_products():
    rng = np.random.default_rng(0)
    n, k = 400, 37
    A = sp.random(n, n, density=0.02, random_state=1)
    K = (A + A.T).tocsr()
    M = sp.diags(rng.uniform(1, 2, n)).tocsr()
    X = rng.standard_normal((n, k))
    ev = rng.uniform(0, 1, k)
    whole = residuals(lambda Y: K @ Y, M, ev, X, 3.0, block=k)
    widths = []

    def apply(Y):
        widths.append(Y.shape[1])
        return K @ Y

    for block in (1, 5, 36, 100):
        widths.clear()
        np.testing.assert_allclose(residuals(apply, M, ev, X, 3.0, block=block), whole, rtol=1e-13)
        assert max(widths) == min(block, k) and sum(widths) == k


def test_the_block_keeps_small_problems_whole_and_large_ones_bounded():
    assert residual_block(10_000, 100) == 100  # 8 MB: one product
    assert residual_block(3_000_000, 100) == 8  # 2.4 GB at once: bounded to 8 columns
    assert residual_block(1_000_000, 100) == 16
