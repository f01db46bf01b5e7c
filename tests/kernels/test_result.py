"""Signatures as one pytree of the primary arrays: the kernel program returns only them, every
derived signature is a property computed from them by the kernels (the same numbers as the
per-array kernels, under jit, vmap and grad too), and a file's arrays read back into the same
object give the same derived values."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import x64

import jghks
from jghks.kernels.result import KEYS, PRIMARY_FIELDS, TIME_FIELDS, Signatures
from jghks.options import GHKS_INVARIANTS

TS = np.geomspace(1e-3, 1.0, 7)


@pytest.fixture(scope="module")
def computed(fixed_spectra):
    """The padded program's result on a torus (beta1 = 2), cut to the mesh, in float64, and
    the per-array kernels' values on the mesh's own sizes."""
    mesh, s0, s1 = fixed_spectra("torus14", 20, 20)
    with x64():
        inputs = jghks.pad_inputs(mesh, s0, s1, k=20, buckets=jghks.Buckets(minimum=256),
                                  dtype=jnp.float64)
        out = jghks.all_signatures(inputs.spec0, inputs.spec1, inputs.geometry, TS)
        out = jghks.kernels.program.unpad(jax.device_get(out), mesh.n_verts, mesh.n_faces)
        g = jghks.face_geometry(mesh, jnp.float64)
        ev1, X1 = jnp.asarray(s1.evals), jnp.asarray(s1.evecs)
        inv = jghks.ghks_invariants(ev1, jghks.whitney_vectors(X1, g), TS)
        norm = jghks.normalize_by_trace(inv, g.areas)
        ref = {"hks": jghks.hks(jnp.asarray(s0.evals), jnp.asarray(s0.evecs), TS),
               "inv": inv, "norm": norm,
               "vertex": jghks.Invariants(*(jghks.face_to_vertex(x, g.faces, g.areas,
                                                                 mesh.n_verts) for x in norm))}
        ref = jax.tree.map(np.asarray, ref)
    return mesh, out, ref


def test_the_program_returns_the_primary_arrays_only(computed):
    _, out, _ = computed
    assert isinstance(out, Signatures)
    held = {f.name for f in dataclasses.fields(out) if getattr(out, f.name) is not None}
    # no raw, normalized-det or per-vertex array is computed or transferred by the program
    assert held == {"ts", "hks_ts", "hks_scaled", "hks_trace", "ghks_smaller_normalized",
                    "ghks_larger_normalized", "ghks_integrated_trace", "faces", "areas"}
    leaves = jax.tree.leaves(out)
    assert len(leaves) == len(held) and all(isinstance(x, np.ndarray) for x in leaves)


def test_derived_signatures_equal_the_per_array_kernels(computed):
    _, out, ref = computed
    pairs = [(out.hks, ref["hks"])]
    pairs += [(getattr(out.ghks, n), getattr(ref["inv"], n)) for n in GHKS_INVARIANTS]
    pairs += [(getattr(out.ghks_normalized, n), getattr(ref["norm"], n))
              for n in GHKS_INVARIANTS]
    pairs += [(getattr(out.ghks_vertex, n), getattr(ref["vertex"], n))
              for n in GHKS_INVARIANTS]
    for got, want in pairs:
        assert isinstance(got, np.ndarray) and got.dtype == np.float64  # host in, host out
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())


def test_file_keys_and_a_round_trip_through_the_file_arrays(computed):
    mesh, out, _ = computed
    full = out.replace(evals0=np.ones(3), verts=mesh.verts, metadata='{"a": 1}')
    assert set(full) <= set(KEYS) and "hks" in full and "ghks_det_vertex" in full
    assert "evals1" not in full and "vertex_map" not in full  # not held, not offered
    with pytest.raises(KeyError):
        full["evals1"]
    np.testing.assert_array_equal(full["ghks_trace_normalized"], full.ghks_normalized.trace)
    assert full.info == {"a": 1} and str(full["metadata"]) == '{"a": 1}'
    # what a file holds: the primary keys (float32 for the big ones); the rest follows
    stored = {k: full[k] for k in PRIMARY_FIELDS if k in full}
    stored["hks_scaled"] = stored["hks_scaled"].astype(np.float32)
    back = Signatures.from_arrays(stored)
    for key in ("ghks_det", "ghks_larger_vertex", "ghks_trace_normalized"):
        np.testing.assert_allclose(back[key], full[key], rtol=1e-12)
    assert back.hks_scaled.dtype == np.float32


def test_properties_under_jit_vmap_and_grad(computed):
    _, out, _ = computed
    with x64():
        dev = jax.device_put(out)

        @jax.jit
        def total(s):
            return jnp.sum(s.ghks_vertex.det) + jnp.sum(s.hks)

        want = np.sum(out.ghks_vertex.det) + np.sum(out.hks)
        np.testing.assert_allclose(float(total(dev)), want, rtol=1e-12)
        stacked = jax.tree.map(lambda x: jnp.stack([x, x]), dev)
        np.testing.assert_allclose(np.asarray(jax.vmap(total)(stacked)), [want, want],
                                   rtol=1e-12)
        grad = jax.grad(total, allow_int=True)(dev)  # cotangents, one per primary array
        assert isinstance(grad, Signatures)
        # d/d hks_scaled of sum(hks_scaled * trace) is the trace, in every column
        np.testing.assert_allclose(np.asarray(grad.hks_scaled),
                                   np.broadcast_to(out.hks_trace[:, None],
                                                   out.hks_scaled.shape), rtol=1e-12)


def test_a_missing_primary_array_is_named(computed):
    _, out, _ = computed
    hks_only = out.replace(ghks_smaller_normalized=None, ghks_larger_normalized=None,
                           ghks_integrated_trace=None)
    with pytest.raises(ValueError, match="ghks_smaller_normalized"):
        hks_only.ghks
    assert "ghks_trace" not in hks_only and "hks" in hks_only


def test_time_blocks_give_the_one_call_result(fixed_spectra, monkeypatch):
    """Many time scales on a large mesh run in blocks of time scales (the float64 program on
    655k vertices, 100 t, was killed for memory): the blocks, filled into one host result, give
    the single call's arrays, and the block's compiled shape is the one the warmer compiles."""
    from jghks.bridge import batching

    mesh, s0, s1 = fixed_spectra("torus16", 20, 20)
    ts = np.geomspace(1e-3, 2.0, 11)
    with x64():
        inputs = jghks.pad_inputs(mesh, s0, s1, k=20, dtype=jnp.float64)
        whole = batching.signatures_padded(inputs, ts, ts[::-1].copy())
        shape = (inputs.spec0.evecs.shape[0], inputs.spec1.evecs.shape[0],
                 inputs.geometry.n_faces)
        monkeypatch.setattr(batching, "TIME_BLOCK_BYTES",
                            4 * batching.ARRAYS_PER_TIME * (shape[0] + shape[2]) * 8)
        assert batching.time_block(shape, 11, jnp.float64) == 4  # 4 + 4 + 3 (padded to 4)
        blocked = batching.signatures_padded(inputs, ts, ts[::-1].copy())
    for name in TIME_FIELDS:
        a, b = getattr(blocked, name), getattr(whole, name)
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * np.abs(b).max())
    np.testing.assert_array_equal(blocked.faces, whole.faces)
    np.testing.assert_allclose(blocked.ghks_vertex.det, whole.ghks_vertex.det, rtol=1e-11,
                               atol=1e-14 * np.abs(whole.ghks_vertex.det).max())
