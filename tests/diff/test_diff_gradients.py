"""Gradients of jghks.diff.spectrum0 / spectrum1 and of the signatures built on them, against
central finite differences in float64 (small closed, boundary and genus-1 meshes)."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jghks
from jghks.mesh import shapes

pytestmark = pytest.mark.usefixtures("float64")
TS = np.array([0.05, 0.3])


def noisy(mesh, eps=0.03, seed=1):
    """Vertex positions moved a little: no symmetry (no repeated eigenvalue), no right angle
    (where the mixed area switches formula)."""
    return mesh.verts + eps * np.random.default_rng(seed).standard_normal(mesh.verts.shape)


def check_gradient(loss, verts, rtol=1e-6, h=1e-6, seed=0):
    """jax.grad (jitted) against central differences (Richardson) along two random directions."""
    verts = jnp.asarray(verts)
    both = jax.jit(jax.value_and_grad(loss))  # one compile for the gradient and the values
    grad = both(verts)[1]
    value = lambda v: both(v)[0]  # noqa: E731
    rng = np.random.default_rng(seed)
    for _ in range(2):
        d = rng.standard_normal(verts.shape)
        f = lambda s: value(verts + s * h * d)  # noqa: E731
        fd = (8 * (f(1) - f(-1)) - (f(2) - f(-2))) / (12 * h)  # fourth order
        ours = jnp.sum(grad * d)
        assert abs(ours - fd) <= rtol * (abs(fd) + 1e-3 * jnp.linalg.norm(grad)), (ours, fd)
    return grad


def eval_loss(spectrum, faces, k, bc, w):
    return lambda v: jnp.dot(spectrum(v, faces, k, bc=bc)[0], w)


CASES0 = [("sphere", "neumann"), ("square", "neumann"), ("square", "dirichlet"),
          ("torus", "neumann")]
CASES1 = [("sphere", "absolute"), ("square", "absolute"), ("square", "relative"),
          ("torus", "absolute")]
MESHES = {"sphere": lambda: shapes.icosphere(1), "square": lambda: shapes.square(6),
          "torus": lambda: shapes.torus(8, 5)}


@pytest.mark.parametrize("name,bc", CASES0)
def test_delta0_eigenvalues_and_hks(name, bc):
    mesh = MESHES[name]()
    V, F, k = noisy(mesh), mesh.faces, 8
    w = np.random.default_rng(2).standard_normal(k)
    check_gradient(eval_loss(jghks.diff.spectrum0, F, k, bc, w), V)
    h = np.random.default_rng(3).standard_normal(mesh.n_verts)

    def hks_loss(v):
        lam, phi = jghks.diff.spectrum0(v, F, k, bc=bc)
        return jnp.sum(jghks.hks(lam, phi, TS) * h)

    check_gradient(hks_loss, V)


@pytest.mark.parametrize("name,bc", CASES1)
def test_delta1_eigenvalues_and_ghks(name, bc):
    mesh = MESHES[name]()
    V, F, k = noisy(mesh), mesh.faces, 8
    w = np.random.default_rng(2).standard_normal(k)
    check_gradient(eval_loss(jghks.diff.spectrum1, F, k, bc, w), V)
    h = np.random.default_rng(3).standard_normal(mesh.n_faces)

    def ghks_loss(v):
        lam, forms = jghks.diff.spectrum1(v, F, k, bc=bc)
        geometry = jghks.diff.face_geometry(v, F)
        inv = jghks.ghks_invariants(lam, jghks.whitney_vectors(forms, geometry), TS)
        return (jnp.sum(inv.trace * geometry.areas) + jnp.sum(inv.smaller * h)
                + jnp.sum(inv.det * h))

    check_gradient(ghks_loss, V)


def test_sphere_cluster_invariant_losses():
    """An icosphere has exactly repeated eigenvalues (l = 1: 3, l = 2: 5): losses that do not
    change under rotations within a cluster have exact gradients."""
    mesh = shapes.icosphere(2)
    V, F, k = mesh.verts, mesh.faces, 9
    lam = np.asarray(jghks.diff.spectrum0(V, F, k)[0])
    assert np.ptp(lam[4:9]) < 1e-10 * lam[8] and lam[9 - 1] < 0.99 * jghks.spectrum0(
        mesh, 10).evals[9]  # the set ends between clusters
    h = np.random.default_rng(3).standard_normal(mesh.n_verts)

    def cluster_sum(v):
        return jnp.sum(jghks.diff.spectrum0(v, F, k)[0][4:9])

    def heat_trace(v):
        return jnp.sum(jghks.heat_trace(jghks.diff.spectrum0(v, F, k)[0], TS))

    def hks_sum(v):
        lam, phi = jghks.diff.spectrum0(v, F, k)
        return jnp.sum(jghks.hks(lam, phi, TS))

    def cluster_projector(v):  # sum over a cluster of phi_i(x)^2, weighted per vertex
        phi = jghks.diff.spectrum0(v, F, k)[1]
        return jnp.sum((phi[:, 4:9] ** 2) * h[:, None])

    for loss in (cluster_sum, heat_trace, hks_sum, cluster_projector):
        check_gradient(loss, V)


def test_gradient_of_rigid_invariant_loss_is_orthogonal_to_rigid_motions():
    mesh = shapes.torus(8, 5)
    V, F = noisy(mesh), mesh.faces

    def loss(v):
        lam, phi = jghks.diff.spectrum0(v, F, 8)
        lam1, _ = jghks.diff.spectrum1(v, F, 6)
        return jnp.sum(lam) + jnp.sum(jghks.hks(lam, phi, TS)[:, :10]) + jnp.sum(lam1)

    g = np.asarray(jax.jit(jax.grad(loss))(jnp.asarray(V)))
    scale = np.linalg.norm(g)
    x = V - V.mean(axis=0)
    assert np.linalg.norm(g.sum(axis=0)) < 1e-9 * scale  # translations
    assert np.linalg.norm(np.cross(x, g).sum(axis=0)) < 1e-9 * scale * np.abs(x).max()


def test_jit_and_vmap_over_poses():
    mesh = shapes.square(6)
    F = mesh.faces
    poses = jnp.stack([noisy(mesh, seed=s) for s in range(3)])

    def loss(v):
        lam, phi = jghks.diff.spectrum0(v, F, 6, bc="dirichlet")
        return jnp.sum(jghks.hks(lam, phi, TS)) + jnp.sum(jghks.diff.spectrum1(v, F, 5)[0])

    vals, grads = jax.jit(jax.vmap(jax.value_and_grad(loss)))(poses)
    one = jax.jit(jax.value_and_grad(loss))
    for i in range(3):
        v, g = one(poses[i])
        np.testing.assert_allclose(vals[i], v, rtol=1e-12)
        np.testing.assert_allclose(grads[i], g, rtol=1e-9, atol=1e-12 * abs(g).max())


def test_forward_equals_the_host_spectra_and_embeds():
    mesh = shapes.square(6, jitter=0.2)
    for bc in ("neumann", "dirichlet"):
        lam, phi = jghks.diff.spectrum0(mesh.verts, mesh.faces, 7, bc=bc)
        ref = jghks.spectrum0(mesh, 7, bc=bc)
        np.testing.assert_allclose(lam, ref.evals, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(abs(np.asarray(phi)), abs(ref.evecs), atol=1e-8)
    for bc in ("absolute", "relative"):
        lam, forms = jghks.diff.spectrum1(mesh.verts, mesh.faces, 7, bc=bc)
        ref = jghks.spectrum1(mesh, 7, bc=bc)
        np.testing.assert_allclose(lam, ref.evals, rtol=1e-10, atol=1e-12)
        assert forms.shape == (mesh.n_edges, 7)
        if bc == "relative":
            assert not np.any(np.asarray(forms)[mesh.is_boundary_edge])


def test_eigenvectors_of_a_cluster_alone_warn():
    mesh = shapes.icosphere(1)
    h = np.random.default_rng(3).standard_normal(mesh.n_verts)

    def one_vector(v):
        return jnp.sum(jghks.diff.spectrum0(v, mesh.faces, 4)[1][:, 1] * h)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        jax.grad(one_vector)(jnp.asarray(mesh.verts))
    assert any(issubclass(w.category, jghks.diff.ClusterWarning) for w in caught)
