"""The kernels as a pipeline of arrays: geometry pytrees without static data, size buckets with exact
padding (padded pairs, faces and vertices contribute exactly zero), float32 against float64, the
face-major kernels, face-to-vertex by slots (each a regression test of a defect once seen)."""

from __future__ import annotations
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import x64
import jghks
from jghks.kernels import program as padded
from jghks.mesh import shapes


@pytest.fixture(scope="module")
def pose_pair(fixed_spectra):
    """Two meshes of identical connectivity and different geometry (a pose pair), and a third
    of another size in the same bucket (fixed spectra: tests/kernels/conftest.py)."""
    return [fixed_spectra(name, 16, 16) for name in ("pose_a", "pose_b", "pose_c")]


def test_leaves_are_arrays_and_geometry_has_no_static_data(pose_pair):
    (ma, *_), (mb, *_) = pose_pair[:2]
    ga, gb = jghks.face_geometry(ma), jghks.face_geometry(mb)
    leaves, treedef = jax.tree_util.tree_flatten(ga)
    assert all(isinstance(x, jax.Array) for x in leaves)  # uploaded once, not per call
    assert treedef == jax.tree_util.tree_structure(gb)
    assert ga.n_verts == ma.n_verts and ga.n_faces == ma.n_faces
    assert ga.face_edges.dtype == jnp.int32


def _unpadded(mesh, s0, s1, ts, dtype):
    """The kernels on the mesh's own sizes, from the public per-array functions."""
    ev0, X0 = jnp.asarray(s0.evals, dtype), jnp.asarray(s0.evecs, dtype)
    ev1, X1 = jnp.asarray(s1.evals, dtype), jnp.asarray(s1.evecs, dtype)
    g = jghks.face_geometry(mesh, dtype)
    inv = jghks.ghks_invariants(ev1, jghks.whitney_vectors(X1, g), ts)
    norm = jghks.normalize_by_trace(inv, g.areas)
    return {"hks": jghks.hks(ev0, X0, ts), "hks_scaled": jghks.hks_scaled(ev0, X0, ts),
            "trace": inv.trace, "smaller": inv.smaller, "det": inv.det,
            "vertex": jghks.face_to_vertex(norm.larger, g.faces, g.areas, mesh.n_verts)}


@pytest.mark.parametrize("dtype, rtol", [(jnp.float64, 1e-11), (jnp.float32, 2e-5)])
def test_padded_results_equal_unpadded_and_padding_is_exactly_zero(pose_pair, dtype, rtol):
    mesh, s0, s1 = pose_pair[2]
    k = 24  # more than the spectra have: padded pairs too
    with x64(dtype == jnp.float64):
        ts = jnp.geomspace(1e-3, 1.0, 9).astype(dtype)
        inputs = jghks.pad_inputs(mesh, s0, s1, k=k, buckets=jghks.Buckets(minimum=256),
                                  dtype=dtype)
        assert inputs.spec1.evecs.shape[0] > mesh.n_edges and inputs.geometry.n_faces > \
            mesh.n_faces and inputs.spec0.k == k
        full = jghks.all_signatures(inputs.spec0, inputs.spec1, inputs.geometry, ts)
        ref = _unpadded(mesh, s0, s1, ts, dtype)
    f, v = mesh.n_faces, mesh.n_verts
    for x in (*full.ghks, *full.ghks_normalized):
        assert x.dtype == dtype and not np.any(np.asarray(x[:, f:]))  # exactly zero
    for x in (full.hks, full.hks_scaled, *full.ghks_vertex):
        assert not np.any(np.asarray(x[:, v:]))
    got = padded.unpad(full, v, f)
    pairs = [(got.hks, ref["hks"]), (got.hks_scaled, ref["hks_scaled"]),
             (got.ghks.trace, ref["trace"]), (got.ghks.smaller, ref["smaller"]),
             (got.ghks.det, ref["det"]), (got.ghks_vertex.larger, ref["vertex"])]
    for a, b in pairs:
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * np.abs(b).max())


def test_float32_signatures_against_float64(fixed_spectra):
    """What float32 can do: the kernels in float32 agree with float64 to about 1e-5 of each
    time scale's largest value (single precision, sums of k = 30 terms of both signs for the
    off-diagonal entry), and the eigenvalue invariants keep their order."""
    mesh, s0, s1 = fixed_spectra("torus16", 30, 30)
    out = {}
    for dtype in (jnp.float32, jnp.float64):
        with x64(dtype == jnp.float64):
            ts = jghks.time_scales(jnp.asarray(s1.evals, dtype), 12)
            out[dtype] = (np.asarray(ts, np.float64),
                          _unpadded(mesh, s0, s1, ts.astype(dtype), dtype))
    ts32, r32 = out[jnp.float32]
    ts64, r64 = out[jnp.float64]
    np.testing.assert_allclose(ts32, ts64, rtol=1e-6)
    for key in ("hks", "hks_scaled", "trace", "smaller", "vertex"):
        a, b = np.asarray(r32[key], np.float64), np.asarray(r64[key], np.float64)
        scale = np.abs(b).max(axis=-1, keepdims=True)
        assert np.max(np.abs(a - b) / scale) < 5e-5, key
    assert np.all(np.asarray(r32["smaller"]) <= np.asarray(r32["trace"]) + 1e-6)


def test_buckets_are_geometric_deterministic_and_refuse_nonsense():
    b = jghks.Buckets(ratio=1.5, minimum=512, multiple=128)
    sizes = sorted({b.size(n) for n in range(0, 100_000, 7)})
    assert sizes[0] == 512 and all(s % 128 == 0 for s in sizes)
    assert all(1.0 < s2 / s1 <= 1.5 + 128 / s1 for s1, s2 in zip(sizes, sizes[1:]))
    for n in (1, 511, 512, 513, 4097, 99_999):
        assert n <= b.size(n) <= max(512, 1.5 * n + 128)
    assert len(sizes) <= np.ceil(np.log(100_000 / 512) / np.log(1.5)) + 1  # 14 from 512 to 100k
    for bad in (dict(ratio=1.0), dict(ratio=float("nan")), dict(minimum=0), dict(multiple=2.5),
                dict(fine_ratio=1.0), dict(fine_ratio=1.6), dict(fine_above=0)):
        with pytest.raises(ValueError, match="Buckets"):
            jghks.Buckets(**bad)


def test_large_meshes_are_padded_by_a_few_percent():
    """From ``fine_above`` faces on, buckets grow by ``fine_ratio`` (1.05): the 655k-vertex
    icosphere was padded to 1.37x its faces (and its inputs and outputs with them), the
    1M-vertex torus to 1.35x; every size from 2^18 faces on is now padded by at most 5 %
    (plus one multiple), and smaller ones as before."""
    b = jghks.Buckets()
    for v, e, f in ((655362, 1966080, 1310720), (999698, 2999094, 1999396)):
        pv, pe, pf = b.shape(v, e, f)
        assert pf <= 1.05 * f + 128 and pv <= 1.05 * v + 256 and pe <= 1.05 * e + 256, (pf / f)
    for n in range(1 << 18, 5_000_000, 997):
        assert n <= b.size(n) <= 1.05 * n + 128, n
    assert b.size(1 << 18) == 1 << 18  # the coarse sequence stops at fine_above
    coarse = jghks.Buckets(fine_above=1 << 40)  # the geometric sequence alone, as before
    below = [n for n in range(0, 1 << 18, 101) if coarse.size(n) <= 1 << 18]
    assert [b.size(n) for n in below] == [coarse.size(n) for n in below]


def test_face_major_kernels_equal_the_k_major_ones(fixed_spectra):
    """whitney_by_face / ghks_invariants_by_face (the signature program's layout) against the
    (k, f, 2) functions, chunked (with a partial last block) and whole."""
    mesh, _, s1 = fixed_spectra("torus14", k1=12)
    with x64():
        g = jghks.face_geometry(mesh, jnp.float64)
        X = jnp.asarray(s1.evecs)
        by_face, vec = jghks.whitney_by_face(X, g), jghks.whitney_vectors(X, g)
        np.testing.assert_array_equal(np.asarray(by_face), np.transpose(np.asarray(vec), (1, 2, 0)))
        ts, w = jnp.geomspace(1e-2, 1.0, 5), jnp.linspace(0.5, 1.0, 12)
        whole = jghks.ghks_invariants(jnp.asarray(s1.evals), vec, ts, w, chunk=None)
        for chunk in (None, 50, mesh.n_faces):
            got = jghks.ghks_invariants_by_face(jnp.asarray(s1.evals), by_face, ts, w, chunk=chunk)
            for a, b in zip(got, whole):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * float(jnp.abs(b).max()))
        full = jghks.invariants(jghks.ghks(jnp.asarray(s1.evals), vec, ts, w))
        for a, b in zip(whole, full):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * float(jnp.abs(b).max()))


def test_streamed_normalized_ghks_equals_the_composition(fixed_spectra):
    """ghks_normalized (the program's GHKS: Whitney vectors built per block of faces, the
    trace integral from per-eigenform sums) against whitney_by_face, ghks_invariants_by_face,
    integrated_trace and the division, chunked with a partial last block and whole, with
    weights and with a zero weight."""
    from jghks.kernels import signatures as sig

    mesh, _, s1 = fixed_spectra("torus14", k1=12)
    with x64():
        g = jghks.face_geometry(mesh, jnp.float64)
        X, ev = jnp.asarray(s1.evecs), jnp.asarray(s1.evals)
        ts = jnp.geomspace(1e-2, 1.0, 5)
        for w in (None, jnp.linspace(0.5, 1.0, 12), jnp.zeros(12).at[3].set(1.0)):
            inv = jghks.ghks_invariants_by_face(ev, jghks.whitney_by_face(X, g), ts, w)
            total = jghks.integrated_trace(inv.trace, g.areas)
            for chunk in (None, 50, 64, mesh.n_faces):
                got = sig.ghks_normalized(ev, X, g, ts, w, chunk=chunk)
                scale = float(jnp.abs(inv.larger / total[:, None]).max())
                np.testing.assert_allclose(got.integrated_trace, total, rtol=1e-12)
                np.testing.assert_allclose(got.smaller, inv.smaller / total[:, None],
                                           rtol=1e-11, atol=1e-14 * scale)
                np.testing.assert_allclose(got.larger, inv.larger / total[:, None],
                                           rtol=1e-11, atol=1e-14 * scale)


def test_streamed_normalized_ghks_of_no_faces_is_empty():
    """No faces: empty (t, 0) invariants and a zero integral, as the composition gives (the
    block loop is not traced on an empty face axis)."""
    from jghks.kernels.frames import FaceGeometry
    from jghks.kernels import signatures as sig

    z = lambda *s, d=jnp.float32: jnp.zeros(s, d)  # noqa: E731
    g = FaceGeometry(z(0, 2, 3), z(0, 3, 2), z(0, 3, d=jnp.int32), z(0, 3), z(0),
                     z(0, 3, d=jnp.int32), z(3), z(8, 3, d=jnp.int32), z(8, 3),
                     z(0, d=jnp.int32))
    for chunk in (None, 16):
        out = sig.ghks_normalized(jnp.array([1.0, 2.0]), z(5, 2), g, jnp.array([0.1, 1.0]),
                                  chunk=chunk)
        assert out.smaller.shape == out.larger.shape == (2, 0)
        np.testing.assert_array_equal(out.integrated_trace, np.zeros(2))


def test_the_program_holds_no_whitney_vectors_or_invariant_stack():
    """The compiled program's scratch memory (XLA's own accounting, no run): besides its
    inputs and outputs it holds per-block arrays only, not the (f, 2, k) Whitney vectors and
    the (4, t, f) invariants it once built (137 MiB of scratch at this size, where those two
    alone are 92 MiB; now under half of them)."""
    from jghks.bridge.geometry import SLOT_WIDTH
    from jghks.kernels.frames import FaceGeometry
    from jghks.spectra import Spectrum

    v, e, f, k, t, extra = 20000, 60000, 40000, 100, 100, 100
    like = lambda *s, kind=np.float32: jax.ShapeDtypeStruct(s, kind)  # noqa: E731
    spec = lambda n, d: Spectrum(like(k), like(n, k), d, mask=like(k))  # noqa: E731
    g = FaceGeometry(like(f, 2, 3), like(f, 3, 2), like(f, 3, kind=np.int32), like(f, 3),
                     like(f), like(f, 3, kind=np.int32), like(v),
                     like(SLOT_WIDTH, v + extra, kind=np.int32), like(SLOT_WIDTH, v + extra),
                     like(extra, kind=np.int32))
    compiled = padded.all_signatures.lower(spec(v, 0), spec(e, 1), g, like(t), like(t),
                                           chunk=4096).compile()
    scratch = compiled.memory_analysis().temp_size_in_bytes
    dropped = (f * 2 * k + 4 * t * f) * 4  # the Whitney vectors and the invariant stack
    assert scratch < 0.5 * dropped, (scratch / 2**20, dropped / 2**20)


def test_face_to_vertex_by_slots_equals_the_corner_scatter_with_high_degree_vertices():
    """The per-vertex average from vertex slots (a gather per slot column; extra rows for
    vertices of degree > 8) equals face_to_vertex's scatter-add, padded or not, on a mesh with
    vertices of degree 3 to 40; a vertex whose faces have no area gets weight 0."""
    n = 40  # a fan of 40 triangles around one vertex, glued to a jittered square
    ring = np.stack([np.cos(2 * np.pi * np.arange(n) / n), np.sin(2 * np.pi * np.arange(n) / n),
                     np.zeros(n)], 1)
    sq = shapes.square(6, jitter=0.2, seed=3)
    verts = np.concatenate([[[0.0, 0.0, 1.0]], ring, sq.verts + [3.0, 0.0, 0.0]])
    fan = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
    sq_faces = np.asarray(sq.faces) + n + 1
    mesh = jghks.Mesh.from_arrays(verts, np.concatenate([fan, sq_faces]))
    index, weight, owner = jghks.bridge.geometry.vertex_slots(mesh.faces, mesh.areas, mesh.n_verts)
    deg = np.bincount(np.asarray(mesh.faces).reshape(-1), minlength=mesh.n_verts)
    assert deg.max() == n and len(owner) == jghks.bridge.geometry.n_extra_slots(
        mesh.faces, mesh.n_verts) == 4  # ceil(40 / 8) - 1
    rng = np.random.default_rng(0)
    with x64():
        values = jnp.asarray(rng.standard_normal((3, 5, mesh.n_faces)))
        g = jghks.face_geometry(mesh, jnp.float64)
        ref = np.asarray(jghks.face_to_vertex(values, g.faces, g.areas, mesh.n_verts))
        got = np.asarray(jghks.face_to_vertex(values, g))
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)
        gp = jghks.pad_geometry(g, mesh.n_faces + 7, mesh.n_verts + 5, 9)
        assert gp.slot_faces.shape == (8, mesh.n_verts + 5 + 9)
        vp = jnp.pad(values, [(0, 0), (0, 0), (0, 7)], constant_values=1e3)  # padded faces
        pad_out = np.asarray(jghks.face_to_vertex(vp, gp))
        np.testing.assert_allclose(pad_out[..., :mesh.n_verts], ref, rtol=1e-13, atol=1e-15)
        assert not pad_out[..., mesh.n_verts:].any()
        gh = jghks.face_geometry(mesh, jnp.float64, n_faces=mesh.n_faces + 7,
                                 n_verts=mesh.n_verts + 5, n_extra=9)  # padded on the host
        for a, b in zip(jax.tree_util.tree_leaves(gh), jax.tree_util.tree_leaves(gp)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    b = jghks.Buckets()
    plain = b.shape(mesh.n_verts, mesh.n_edges, mesh.n_faces)
    assert b.shape(mesh.n_verts, mesh.n_edges, mesh.n_faces, b.extra(plain[2]) + 1)[2] > plain[2]
    with pytest.raises(TypeError, match="no areas"):
        jghks.face_to_vertex(values, g, g.areas)
    with pytest.raises(TypeError, match="give areas"):
        jghks.face_to_vertex(values, g.faces)
    with pytest.raises(ValueError, match="extra vertex slots"):
        jghks.pad_geometry(g, mesh.n_faces, mesh.n_verts, 3)
    _, w0, _ = jghks.bridge.geometry.vertex_slots([[0, 1, 2], [1, 2, 3]], [0.0, 2.0], 4)
    np.testing.assert_array_equal(w0[:, :2], [[0, 0], [0, 1], [0, 1], [1, 0]])  # vertex 0: none
