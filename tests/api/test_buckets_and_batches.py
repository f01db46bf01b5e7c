"""Spectra that stack, one compiled program per bucket: pose pairs traced once, padded
meshes vmapped against compute_signatures, signatures_batch and the Warmer's ahead-of-time
compiles."""

from __future__ import annotations
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import x64
import jghks
import jghks.api.compute  # noqa: F401  (the test uses jghks.api.compute by name)
from jghks.mesh import shapes


def _stack(*trees):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *trees)


@pytest.fixture(scope="module")
def pose_pair():
    """Two meshes of identical connectivity and different geometry (a pose pair), and a third
    of another size in the same bucket."""
    a, b = shapes.square(12, jitter=0.2, seed=1), shapes.square(12, jitter=0.2, seed=2)
    c = shapes.square(13, jitter=0.2, seed=3)
    return [(m, *jghks.api.compute.spectra(m, 16)) for m in (a, b, c)]


def test_spectra_of_a_pose_pair_share_one_trace(pose_pair):
    """0.2 kept the solve record as static pytree data: two meshes of identical shape traced
    twice, and their spectra could not be stacked."""
    (_, s0a, s1a), (_, s0b, s1b) = pose_pair[:2]
    assert s1a.info.residuals != s1b.info.residuals  # the records differ
    traces = []

    @jax.jit
    def total(spec):
        traces.append(1)
        return jnp.sum(spec.evals) + jnp.sum(spec.evecs)

    total(s1a.astype())
    total(s1b.astype())
    assert len(traces) == 1
    assert jax.tree_util.tree_structure(s1a) == jax.tree_util.tree_structure(s1b)
    stacked = _stack(s1a.astype(), s1b.astype())
    assert stacked.evecs.shape == (2,) + s1a.evecs.shape and stacked.degree == 1
    assert s1a.info.residual_max < 1e-8  # the host object keeps its record


def test_spectra_of_two_meshes_padded_to_one_bucket_stack_and_vmap(pose_pair):
    """Acceptance: tree_map(jnp.stack) over spectra of two different meshes padded to one
    bucket, and a vmapped program over them equals the per-mesh results."""
    (ma, s0a, s1a), _, (mc, s0c, s1c) = pose_pair
    buckets = jghks.Buckets()
    assert buckets.shape(ma.n_verts, ma.n_edges, ma.n_faces) == buckets.shape(
        mc.n_verts, mc.n_edges, mc.n_faces) and ma.n_edges != mc.n_edges
    with x64():
        pa = jghks.pad_inputs(ma, s0a, s1a, k=16, dtype=jnp.float64)
        pc = jghks.pad_inputs(mc, s0c, s1c, k=16, dtype=jnp.float64)
        stacked = _stack((pa.spec0, pa.spec1, pa.geometry), (pc.spec0, pc.spec1, pc.geometry))
        ts = jnp.geomspace(1e-3, 1.0, 7)
        batch = jax.vmap(jghks.all_signatures, in_axes=(0, 0, 0, None))(*stacked, ts)
        for i, (m, s0, s1) in enumerate([(ma, s0a, s1a), (mc, s0c, s1c)]):
            one = jghks.kernels.program.unpad(jax.tree_util.tree_map(lambda x: x[i], batch),
                                             m.n_verts, m.n_faces)
            ref = jghks.compute_signatures(m, k=16, ts=np.asarray(ts))
            np.testing.assert_allclose(one.hks, ref["hks"], rtol=1e-12, atol=1e-300)
            np.testing.assert_allclose(one.ghks.trace, ref["ghks_trace"], rtol=1e-10)
            np.testing.assert_allclose(one.ghks_vertex.det, ref["ghks_det_vertex"], rtol=1e-9,
                                       atol=1e-14 * np.abs(ref["ghks_det_vertex"]).max())


def test_signatures_batch_compiles_once_per_bucket():
    """0.2 compiled every kernel for every mesh size; now one program per bucket."""
    meshes = [shapes.square(n, jitter=0.1, seed=n) for n in (9, 10, 11, 12, 13)]
    buckets = jghks.Buckets(ratio=2.0, minimum=256)
    keys = {buckets.shape(m.n_verts, m.n_edges, m.n_faces) for m in meshes}
    before = jghks.all_signatures._cache_size()
    ts = np.geomspace(1e-3, 1.0, 5)
    with x64():
        out = jghks.signatures_batch(meshes, ts, k=12, buckets=buckets, dtype=jnp.float64)
        compiled = jghks.all_signatures._cache_size() - before
        again = jghks.signatures_batch(meshes, ts, k=12, buckets=buckets, dtype=jnp.float64)
    assert compiled == len(keys) < len(meshes)
    assert jghks.all_signatures._cache_size() - before == compiled  # nothing new the 2nd time
    for m, o, o2 in zip(meshes, out, again):
        assert o.hks.shape == (5, m.n_verts) and o.ghks.det.shape == (5, m.n_faces)
        np.testing.assert_array_equal(np.asarray(o.ghks.trace), np.asarray(o2.ghks.trace))
    with pytest.raises(ValueError, match="not of this mesh"):
        s0, s1 = jghks.api.compute.spectra(meshes[0], 5)
        jghks.signatures_batch([(meshes[1], s0, s1)], ts, k=5)


def test_the_warmer_compiles_without_running_and_the_real_call_compiles_nothing():
    """The Warmer compiled each bucket's program by running it on zeros, which took the core
    that the eigensolve shares for 0.3 s on spot's bucket; it now compiles ahead of time from
    the shapes, and the program's real call must reuse that compile."""
    from jghks.bridge.batching import Warmer, pad_inputs, signatures_padded

    compiles = []  # (event, {"fun_name": ...})
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: compiles.append((event, kw)) if "backend_compile" in event
        else None)
    mesh = shapes.square(7, jitter=0.1, seed=3)
    buckets = jghks.Buckets(ratio=1.7, minimum=160)  # a bucket no other test compiles
    with Warmer([mesh], k=9, n_times=4, buckets=buckets, chunk=None) as warmer:
        warmer.wait(mesh)
    warmed = len(compiles)
    assert warmed >= 2  # the time-scale rule and the signature program
    s0, s1 = jghks.api.compute.spectra(mesh, 9)
    inputs = pad_inputs(mesh, s0, s1, k=9, buckets=buckets)
    from jghks.api.compute import time_grids

    res = signatures_padded(inputs, *time_grids(inputs, None, 4), chunk=None)
    assert len(compiles) == warmed, compiles[warmed:]
    assert res.hks.shape == (4, mesh.n_verts) and np.all(np.isfinite(np.asarray(res.ghks.trace)))


def test_compute_signatures_returns_the_signatures_pytree_a_file_serializes(tmp_path):
    """compute_signatures gives one jghks.Signatures (it was a dict of 25 arrays, 12 of them
    re-derived a second way by the file readers): the primary arrays as fields, the derived
    ones as properties, file keys by name, and the .npz read back into the same object."""
    from jghks.files import contents

    r = jghks.compute_signatures(shapes.icosphere(2), k=10, n_times=5)
    assert isinstance(r, jghks.Signatures) and isinstance(r.ghks.det, np.ndarray)
    np.testing.assert_array_equal(r["ghks_det_vertex"], r.ghks_vertex.det)
    assert set(r) == set(contents.ALL) and r.info["parameters"]["k"] == 10
    np.savez(tmp_path / "r.npz", **contents.compact(r, contents.PRIMARY, np.float32))
    back = jghks.Signatures.from_arrays(np.load(tmp_path / "r.npz"))
    assert back.info == r.info
    for key in ("hks", "ghks_det", "ghks_trace_vertex", "ghks_larger_normalized"):
        np.testing.assert_allclose(back[key], r[key], rtol=2e-6, atol=2e-6 * np.abs(r[key]).max())
    total = jax.jit(lambda s: s.hks.sum() + s.ghks_vertex.trace.sum())
    np.testing.assert_allclose(float(total(r.replace(metadata=None))),
                               r.hks.sum() + r.ghks_vertex.trace.sum(), rtol=1e-5)
