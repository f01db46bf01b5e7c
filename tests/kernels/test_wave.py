"""The wave kernel signatures (jghks.kernels.wave): the WKS against pyFM, the 1-form wave
kernel against a direct evaluation."""

from __future__ import annotations
import jax.numpy as jnp
import numpy as np
import pytest
import jghks
from jghks.kernels import wave


pytestmark = pytest.mark.usefixtures("float64")


K = 40


def _basis(fixed_spectra, name, k=K):
    mesh, s0, _ = fixed_spectra(name, k, hodge0="barycentric")
    return s0, np.asarray(jghks.dual_areas(mesh, "barycentric"))


def _wks(s0, n=40):
    e, sigma = wave.wks_energies(jnp.asarray(s0.evals), n)
    return np.asarray(wave.wks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), e, sigma)).T


def test_wks_is_pyfm_s(fixed_spectra):
    """The WKS (Aubry et al.; energies and sigma by pyFM's auto_WKS rule) equals pyFM's."""
    pytest.importorskip("pyFM")
    from pyFM.mesh import TriMesh
    from pyFM.signatures.WKS_functions import mesh_WKS

    mesh = fixed_spectra.mesh("square9")  # simple eigenvalues: one basis for both
    peer = TriMesh(mesh.verts, mesh.faces)
    peer.process(k=K, intrinsic=False, verbose=False)
    s0, _ = _basis(fixed_spectra, "square9")
    np.testing.assert_allclose(_wks(s0, 30), mesh_WKS(peer, 30, k=K), rtol=1e-7)


def test_gwks_equals_a_direct_evaluation(fixed_spectra):
    """The 1-form wave kernel tensor: sum_i W(e, i) v_i v_i^T / sum_i W(e, i) per face, its
    invariants against numpy on the Whitney vectors; a zero (harmonic) mode gets weight 0."""
    mesh, _, s1 = fixed_spectra("torus16", k1=20)  # beta1 = 2: two harmonic forms
    g = jghks.face_geometry(mesh, jnp.float64)
    v = np.asarray(jghks.whitney_vectors(jnp.asarray(s1.evecs), g))  # (k, f, 2)
    e, sigma = wave.wks_energies(jnp.asarray(s1.evals), 6)
    inv = wave.gwks_invariants(jnp.asarray(s1.evals), jnp.asarray(v), e, sigma, chunk=100)
    lam = s1.evals
    W = np.where(lam > 1e-8 * lam.max(),
                 np.exp(-(np.asarray(e)[:, None] - np.log(np.maximum(lam, 1e-300))) ** 2
                        / (2 * float(sigma) ** 2)), 0.0)
    W /= W.sum(axis=1, keepdims=True)
    assert np.sum(lam < 1e-8) == 2 and np.all(W[:, lam < 1e-8] == 0)
    K1 = np.einsum("ei,ifa,ifb->efab", W, v, v)
    eig = np.linalg.eigvalsh(K1)
    np.testing.assert_allclose(inv.smaller, eig[..., 0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(inv.larger, eig[..., 1], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(inv.det, np.linalg.det(K1), rtol=1e-7, atol=1e-14)
