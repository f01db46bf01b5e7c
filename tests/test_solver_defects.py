"""Regression tests for the eigensolver defects of issue 14, each reproduced on 0.1 first."""

import numpy as np
import pytest

import jghks
import jghks.mesh.shapes as shapes
from jghks.linalg import lanczos
from jghks.spectra import coexact
from helpers import DATA


def _residual(mesh, spec, bc):
    K, M = jghks.laplacian1(mesh, bc=bc, hodge0=spec.info["hodge0"])
    X = spec.evecs[jghks.free_dofs(mesh, 1, bc)]
    R = K @ X - (M @ X) * spec.evals
    return np.abs(R).max() / abs(K).max()


@pytest.mark.parametrize("mesh, bc", [
    (shapes.square(30, jitter=0.3, seed=11), "absolute"),
    (shapes.square(30, jitter=0.3, seed=11), "relative"),
    (jghks.load_mesh(DATA / "torus.obj"), "absolute"),
], ids=["square-absolute", "square-relative", "torus"])
def test_face_iteration_that_does_not_converge_falls_back_to_edges(mesh, bc, monkeypatch):
    """0.1: when the face iteration raised LanczosNoConvergence on its first attempt, the
    fallback to the edge problem died with UnboundLocalError (exit 3 on valid meshes: a CAD
    nut with sharp creases, a bumpy disc). The fallback must deliver the direct solve's pairs."""
    real = lanczos.largest_eigenpairs
    calls = []

    def stalls_on_faces(op, *args, **kwargs):
        if isinstance(getattr(op, "__self__", None), coexact.FaceProblem):
            calls.append(1)
            raise lanczos.LanczosNoConvergence("forced: the face iteration stalls")
        return real(op, *args, **kwargs)

    monkeypatch.setattr(lanczos, "largest_eigenpairs", stalls_on_faces)
    spec = jghks.spectrum1(mesh, 30, bc=bc, method="exact-sequence", threads=1)
    assert calls, "the face iteration was not tried"
    record = spec.info["coexact"]
    assert record["face_iteration"].startswith("stalled: no convergence (forced")
    assert record["driver"] in ("lanczos", "arpack")  # what ran on edges, not the face driver
    direct = jghks.spectrum1(mesh, 30, bc=bc, method="direct")
    np.testing.assert_allclose(spec.evals, direct.evals, rtol=1e-9, atol=1e-10)
    assert _residual(mesh, spec, bc) < 1e-8


def test_a_hint_from_another_pose_is_refused():
    """0.1: a Delta0 spectrum of another pose (same connectivity, other jitter) passed as
    spectrum0_hint was reused: Delta1 off by 9e-4 lam_k, relative residual 0.998, checks
    reported as passed. Now it is refused, and this mesh's own hint gives the plain result."""
    a = shapes.square(30, jitter=0.1, seed=1)
    b = shapes.square(30, jitter=0.1, seed=2)
    hint_b = jghks.spectrum0(b, 60, hodge0="mixed")
    with pytest.raises(ValueError, match="computed on another mesh"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_b, method="exact-sequence")
    hint_dir = jghks.spectrum0(a, 60, hodge0="mixed", bc="dirichlet")
    with pytest.raises(ValueError, match="needs 'neumann'"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_dir)
    hint_dec = jghks.spectrum0(a, 60, hodge0="barycentric")
    with pytest.raises(ValueError, match="its hodge0 is 'barycentric'"):
        jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=hint_dec)
    own = jghks.spectrum0(a, 60, hodge0="mixed")
    with_hint = jghks.spectrum1(a, 40, hodge0="mixed", spectrum0_hint=own,
                                method="exact-sequence")
    assert with_hint.info["delta0"]["reused"]
    plain = jghks.spectrum1(a, 40, hodge0="mixed", method="direct")
    np.testing.assert_allclose(with_hint.evals, plain.evals, rtol=1e-9, atol=1e-10)
    assert _residual(a, with_hint, "absolute") < 1e-8
