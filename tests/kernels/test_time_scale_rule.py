"""The pure rule: jghks.time_scales never takes zero modes (or round-off) as a
spectrum: an all-zero concrete spectrum is refused, zero modes are judged against the pencil's
scale, and a traced all-zero spectrum gives NaN that can be checked. (The pipeline's refusals of
k <= beta0: tests/api/test_time_scale_edge_cases.py and tests/cli/test_edge_cases.py.)"""

from __future__ import annotations
import jax.numpy as jnp
import numpy as np
import pytest
import jghks


def test_time_scales_of_zeros_refused():
    with pytest.raises(ValueError, match="zero"):
        jghks.time_scales(jnp.zeros(3), 10)


def test_time_scales_of_round_off_refused_against_scale():
    # round-off "eigenvalues" of zero modes, judged against the pencil's scale (about 1)
    with pytest.raises(ValueError, match="zero"):
        jghks.time_scales(jnp.asarray([1e-16, 2e-16, 3e-16]), 10, scale=1.0)


def test_time_scales_skip_zero_modes_against_scale():
    ts = np.asarray(jghks.time_scales(jnp.asarray([1e-16, 2e-16, 2.0, 6.0]), 5, scale=1.0))
    assert np.all(np.isfinite(ts)) and np.all(ts > 0)
    c = 4 * np.log(10)
    np.testing.assert_allclose([ts[0], ts[-1]], [c / 6.0, c / 2.0], rtol=1e-5)


def test_time_scales_traced_all_zero_is_checkable():
    import jax

    out = jax.jit(lambda e: jghks.time_scales(e, 4))(jnp.zeros(3))
    assert np.all(np.isnan(np.asarray(out)))  # documented: NaN under tracing, never a number
