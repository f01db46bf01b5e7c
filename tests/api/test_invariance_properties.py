"""Property-based tests (hypothesis) on generated meshes: perturbed grids and randomly perturbed,
subdivided polyhedra. Invariance of spectra and signatures under rigid motions, relabelling of
vertices and faces (and rotation of each face's corners), and reversal of the orientation; the
scaling law; d1 d0 = 0; no NaN. Marked ``fuzz``: by default few, small, fixed examples, so that
the file runs in well under a minute (every mesh here is solved densely); ``JGHKS_FULL_FUZZ=1``
draws 40 afresh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import FULL_FUZZ, fuzz_size
from hypothesis import HealthCheck, given, settings, strategies as st

import jghks
from jghks.mesh.shapes import square

pytestmark = pytest.mark.fuzz
SETTINGS = settings(max_examples=fuzz_size(4, 40), deadline=None, derandomize=not FULL_FUZZ,
                    suppress_health_check=[HealthCheck.too_slow])
KEYS = ("evals0", "evals1", "ts", "hks", "hks_scaled", "ghks_smaller", "ghks_larger",
        "ghks_trace", "ghks_det", "ghks_trace_vertex", "ghks_integrated_trace")


@st.composite
def perturbed_grids(draw):
    n = draw(st.integers(4, 6))
    seed = draw(st.integers(0, 2**16))
    jitter = draw(st.floats(0.05, 0.3))
    amp = draw(st.floats(0.0, 0.3))
    m = square(n, jitter=jitter, seed=seed)
    v = np.array(m.verts)
    v[:, 2] = amp * np.random.default_rng(seed + 1).standard_normal(len(v)) / n
    return v, np.asarray(m.faces)


@st.composite
def perturbed_polyhedra(draw):
    base = draw(st.sampled_from(["tetrahedron", "octahedron", "icosahedron"]))
    subdivisions = draw(st.integers(0, 1))
    seed = draw(st.integers(0, 2**16))
    if base == "octahedron":
        v = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
        f = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
             [0, 3, 5]]
    elif base == "tetrahedron":
        v = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
        f = [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]]
    else:
        ico = trimesh.creation.icosahedron()
        v, f = ico.vertices, ico.faces
    v, f = np.asarray(v, float), np.asarray(f)
    for _ in range(subdivisions + (base == "tetrahedron")):
        v, f = trimesh.remesh.subdivide(v, f)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    v = v * rng.uniform(0.8, 1.2, (len(v), 1))  # radial noise: no symmetry, no degeneracy
    return v, f


def signatures(v, f):
    mesh = jghks.Mesh.from_arrays(v, f)
    k = mesh.n_verts  # all of Delta0: the HKS is exact; Delta1 is cut at a generic gap
    return mesh, jghks.compute_signatures(mesh, k=k, n_times=6)


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    return q * np.sign(np.linalg.det(q))


def close(a, b, rtol=1e-7):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * max(np.abs(b).max(), 1e-300))


def check_invariances(v, f, seed):
    mesh, ref = signatures(v, f)
    for key in KEYS:
        assert np.all(np.isfinite(ref[key])), key
    assert ref["evals0"].min() >= 0 and ref["evals1"].min() >= 0
    D0, D1 = jghks.d0(mesh), jghks.d1(mesh)
    assert abs(D1 @ D0).max() == 0  # exactly: integer incidence matrices

    rng = np.random.default_rng(seed)
    # rigid motion + relabelling of vertices and faces + rotation of each face's corners
    pv, pf = rng.permutation(len(v)), rng.permutation(len(f))
    inv = np.argsort(pv)  # new index of old vertex i
    f2 = inv[f][pf]
    shift = rng.integers(0, 3, len(f2))
    f2 = np.stack([np.roll(row, s) for row, s in zip(f2, shift)])
    v2 = (v @ rotation(seed).T + rng.standard_normal(3))[pv]
    _, out = signatures(v2, f2)
    for key in ("evals0", "evals1", "ts", "ghks_integrated_trace"):
        close(out[key], ref[key])
    for key in ("hks", "hks_scaled", "ghks_trace_vertex"):
        close(out[key], ref[key][:, pv])
    for key in ("ghks_smaller", "ghks_larger", "ghks_trace", "ghks_det"):
        close(out[key], ref[key][:, pf])

    # orientation reversed: a 1-form's sign flips with it, the heat kernel tensor does not
    _, out = signatures(v, f[:, ::-1])
    for key in KEYS:
        close(out[key], ref[key])

    # scaling law: lam -> lam / s^2, t -> t s^2, per-area densities -> / s^2
    s = float(np.exp(rng.uniform(-3, 3)))
    _, out = signatures(v * s, f)
    close(out["evals1"] * s**2, ref["evals1"], 1e-6)
    close(out["ts"], ref["ts"] * s**2, 1e-6)
    close(out["hks_scaled"] * s**2, ref["hks_scaled"], 1e-6)
    close(out["ghks_trace_normalized"] * s**2, ref["ghks_trace_normalized"], 1e-6)
    close(out["ghks_integrated_trace"], ref["ghks_integrated_trace"], 1e-6)


@SETTINGS
@given(perturbed_grids(), st.integers(0, 1000))
def test_grid_invariances(mesh, seed):
    check_invariances(*mesh, seed)


@SETTINGS
@given(perturbed_polyhedra(), st.integers(0, 1000))
def test_polyhedron_invariances(mesh, seed):
    check_invariances(*mesh, seed)
