"""jghks.diff's JAX assembly against the scipy assembly (float64, round-off level)."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.mesh import shapes

pytestmark = pytest.mark.usefixtures("float64")


def noisy(mesh, eps=0.01, seed=1):
    """The mesh with every vertex moved a little (no symmetry, no exact right angle)."""
    v = mesh.verts + eps * np.random.default_rng(seed).standard_normal(mesh.verts.shape)
    return jghks.Mesh.from_arrays(v, mesh.faces, name=mesh.name)


MESHES = {"sphere": lambda: shapes.icosphere(1), "square": lambda: shapes.square(6, jitter=0.3),
          "torus": lambda: shapes.torus(8, 5), "noisy-square": lambda: noisy(shapes.square(6))}


def close(A, B, rtol=1e-12):
    assert A.shape == B.shape
    return abs(A - B).max() <= rtol * abs(B).max()


@pytest.mark.parametrize("name", MESHES)
def test_laplacian0_equals_scipy(name):
    mesh = MESHES[name]()
    for bc in ("neumann", "dirichlet") if not mesh.is_closed else ("neumann",):
        for kind in ("mixed", "barycentric", "dec", "whitney"):
            K0, M0 = jghks.laplacian0(mesh, bc=bc, hodge0=kind)
            K, M, kp, mp = jghks.diff.laplacian0(mesh.verts, mesh.faces, bc, kind)
            assert close(kp.csr(K), K0) and close(mp.csr(M), M0), (bc, kind)


@pytest.mark.parametrize("name", MESHES)
def test_laplacian1_equals_scipy(name):
    mesh = MESHES[name]()
    for bc in ("absolute", "relative") if not mesh.is_closed else ("absolute",):
        for stiffness in ("whitney", "dec"):
            for kind in ("mixed", "barycentric"):
                K1, M1 = jghks.laplacian1(mesh, bc=bc, hodge1_stiffness=stiffness, hodge0=kind)
                K, M, kp, mp = jghks.diff.laplacian1(mesh.verts, mesh.faces, bc, stiffness, kind)
                assert close(kp.csr(K), K1) and close(mp.csr(M), M1), (bc, stiffness, kind)


def test_dual_areas_and_face_geometry_equal_the_host_ones():
    mesh = MESHES["square"]()
    for kind in ("mixed", "barycentric", "dec"):
        np.testing.assert_allclose(jghks.diff.dual_areas(mesh.verts, mesh.faces, kind),
                                   jghks.dual_areas(mesh, kind), rtol=1e-13, atol=1e-16)
    ours = jghks.diff.face_geometry(mesh.verts, mesh.faces)
    ref = jghks.face_geometry(mesh, np.float64)
    for field in ("frames", "grads", "face_edges", "face_signs", "areas", "faces",
                  "vertex_areas", "slot_faces", "slot_weights", "slot_owner"):
        np.testing.assert_allclose(np.asarray(getattr(ours, field)),
                                   np.asarray(getattr(ref, field)), rtol=1e-12, atol=1e-15,
                                   err_msg=field)


def test_topology_is_built_once_per_connectivity_and_is_static():
    mesh = shapes.square(5)
    t = jghks.diff.Topology.of(mesh.faces)
    assert jghks.diff.Topology.of(np.array(mesh.faces)) is t
    assert jghks.diff.Topology.of(t) is t and hash(t) == hash(t)
    np.testing.assert_array_equal(t.edges, mesh.edges)
    np.testing.assert_array_equal(t.free(0, "dirichlet"), jghks.free_dofs(mesh, 0, "dirichlet"))
    np.testing.assert_array_equal(t.free(1, "relative"), jghks.free_dofs(mesh, 1, "relative"))
    with pytest.raises(ValueError, match="hodge0='auto'"):
        jghks.diff.laplacian0(mesh.verts, mesh.faces, hodge0="auto")
