"""Match_meshes normalises scale, and refuses what cannot give a map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import jghks
from jghks.mesh.shapes import icosphere

SPOT = Path(jghks.__file__).parent / "data" / "spot_low_resolution.obj"


def _tetrahedron():
    v = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    return jghks.Mesh.from_arrays(v, [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], name="tetra")


@pytest.fixture(scope="module")
def spot():
    return jghks.load_mesh(SPOT)


def test_scaled_copy_matches_like_the_copy(spot):
    same = jghks.match_meshes(spot, spot, k_eig=40)
    doubled = jghks.match_meshes(spot, jghks.Mesh.from_arrays(spot.verts * 2, spot.faces),
                                 k_eig=40)
    ident = np.arange(spot.n_verts)
    assert np.mean(same == ident) > 0.9
    assert np.mean(doubled == ident) > 0.9  # was 0.1% before unit-area normalisation


@pytest.mark.parametrize("k_eig", [0, 1, 3, 2.5, True])
def test_k_eig_too_small_refused(spot, k_eig):
    with pytest.raises(ValueError, match="k_eig"):
        jghks.match_meshes(spot, spot, k_eig=k_eig)


def test_tetrahedron_with_itself_refused():
    with pytest.raises(ValueError, match="vertices"):
        jghks.match_meshes(_tetrahedron(), _tetrahedron())


def test_tetrahedron_with_sphere_refused():
    with pytest.raises(ValueError, match="vertices") as info:
        jghks.match_meshes(_tetrahedron(), icosphere(2))
    assert "broadcast" not in str(info.value)


def test_fit_that_does_not_converge_warns():
    import jax.numpy as jnp

    from jghks import matching as M

    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3))
    C = np.concatenate([X[:, None] + 0.5 * rng.normal(size=(50, 1, 3)),
                        X[:, None] + 3 * rng.normal(size=(50, 7, 3))], axis=1)
    data = M.TrainingSet(jnp.asarray(X), jnp.arange(400, dtype=jnp.int32).reshape(50, 8),
                         jnp.asarray(C).reshape(400, 3))
    with pytest.warns(UserWarning, match="converge"):
        sol = M.fit_time_weights(data, max_steps=1)
    assert not M.converged(sol)


def test_the_default_match_uses_a_one_form_descriptor():
    """The HKS alone swapped left and right legs on symmetric shapes; the
    default pairs it with a 1-form family (whose orientation term tells left from right),
    and an HKS or WKS match solves Delta0 alone."""
    import inspect

    from jghks.matching.match import ONE_FORM, match_meshes, needs_delta1

    default = inspect.signature(match_meshes).parameters["descriptors"].default
    assert any(d in ONE_FORM for d in default)
    assert needs_delta1(default)
    assert not needs_delta1(("hks",)) and not needs_delta1(("wks", "hks"))
