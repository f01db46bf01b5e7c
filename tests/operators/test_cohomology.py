"""The tree-cotree cohomology basis and the harmonic forms made from it: closed, not exact,
as many as the topology says, on closed meshes, with boundary (absolute and relative) and on
several components; projected, the same space as the kernel of the dense Delta1 and as the
harmonic forms the Lanczos iteration finds; and used by the exact sequence in place of that
iteration."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import jghks
from jghks.geodesics import cuts
from jghks.linalg import lanczos
from jghks.mesh import Mesh, shapes
from jghks.operators import cohomology, laplacians
from jghks.spectra import coexact

from helpers import DATA


def _holed_square():
    """A square with two holes: beta1 = 2 with absolute conditions, and a relative H^1 of the
    same dimension (Lefschetz duality)."""
    sq = shapes.square(24, jitter=0.2, seed=5)
    c = sq.verts[sq.faces].mean(axis=1)
    holes = (np.linalg.norm(c[:, :2] - [0.3, 0.35], axis=1) < 0.12) | (
        np.linalg.norm(c[:, :2] - [0.7, 0.6], axis=1) < 0.1)
    return cuts.submesh(sq, ~holes)[0]


def _two_pieces():
    """A torus beside a holed square (one mesh of two components): beta1 = 2 + 2."""
    t, s = shapes.torus(14, 7), _holed_square()
    verts = np.concatenate([t.verts, s.verts + [3.0, 0.0, 0.0]])
    faces = np.concatenate([t.faces, s.faces + t.n_verts])
    return Mesh.from_arrays(verts, faces, name="torus + holed square")


MESHES = {
    "torus": lambda: shapes.torus(16, 8),
    "torus.obj": lambda: jghks.load_mesh(DATA / "torus.obj"),
    "holed square": _holed_square,
    "torus + holed square": _two_pieces,
    "icosphere": lambda: shapes.icosphere(2),
    "cube without bottom": lambda: jghks.load_mesh(DATA / "cube_no_bottom.obj"),
}
SMALL = ["torus", "holed square", "torus + holed square", "icosphere", "cube without bottom"]
CASES = [(name, bc) for name in SMALL for bc in ("absolute", "relative")
         if bc == "absolute" or name in ("holed square", "torus + holed square",
                                         "cube without bottom")]


def _problem(mesh, bc):
    pencil = laplacians.laplacian1(mesh, bc=bc)
    prob = coexact.CoexactProblem(mesh, pencil)
    expected = coexact.kernel_dimension_of_S(mesh, bc, pencil.n) - prob.rank_d0
    return pencil, prob, expected


@pytest.mark.parametrize("name,bc", CASES)
def test_closed_forms_are_closed_not_exact_and_count_the_cohomology(name, bc):
    mesh = MESHES[name]()
    _, prob, expected = _problem(mesh, bc)
    if bc == "absolute":
        assert expected == mesh.betti1
    z = cohomology.closed_forms(prob.D0, prob.D1)
    assert z.shape == (prob.D1.shape[1], expected)
    assert np.array_equal(z, np.round(z))  # integer cochains
    assert np.abs(prob.D1 @ z).max(initial=0.0) == 0.0  # closed, exactly
    if expected:
        # independent modulo the exact forms: [d0 | z] has full column rank rank(d0) + g
        D0 = prob.D0.toarray()
        both = np.concatenate([D0, z], axis=1)
        assert np.linalg.matrix_rank(both) == np.linalg.matrix_rank(D0) + expected


@pytest.mark.parametrize("name,bc", CASES)
def test_harmonic_forms_span_the_kernel_of_the_dense_delta1(name, bc):
    mesh = MESHES[name]()
    pencil, prob, expected = _problem(mesh, bc)
    H = coexact.harmonic_forms(prob, expected)
    assert H is not None and H.shape == (pencil.n, expected)
    M = pencil.mass
    np.testing.assert_allclose(H.T @ (M @ H), np.eye(expected), atol=1e-12)
    K = pencil.stiffness
    if expected:
        assert np.abs(K @ H).max() < 1e-10 * abs(K).max()
    ev, X = scipy.linalg.eigh(K.toarray(), M.toarray())
    kernel = X[:, ev < 1e-9 * ev.max()]
    assert kernel.shape[1] == expected
    if expected:  # the same space: its M-projection onto the dense kernel keeps every form
        P = kernel @ (kernel.T @ (M @ H))
        np.testing.assert_allclose(P, H, atol=1e-9)


def test_a_decomposition_that_disagrees_with_the_topology_is_not_used():
    _, prob, expected = _problem(_holed_square(), "absolute")
    assert coexact.harmonic_forms(prob, expected + 1) is None


@pytest.mark.parametrize("name,bc", [("torus.obj", "absolute"), ("holed square", "relative")])
def test_the_exact_sequence_finds_the_harmonic_forms_without_an_iteration(name, bc,
                                                                          monkeypatch):
    """On a mesh with harmonic forms, the face iteration is the only Lanczos run of the
    harmonic + co-exact part (the harmonic forms were a second iteration, on edges, with its
    own factorization of the cotan matrix), and the spectrum is the same as the iteration's."""
    mesh = MESHES[name]()
    if bc == "relative" and mesh.is_closed:
        pytest.skip("relative = absolute on a closed mesh")
    k = 40
    by_iteration = None
    calls = []
    real = lanczos.largest_eigenpairs

    def counted(*args, **kwargs):
        calls.append(args[4].shape[0])  # the starting block's rows: vertices, edges or faces
        return real(*args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(coexact, "harmonic_forms", lambda prob, n: None)
        by_iteration = jghks.spectrum1(mesh, k, bc=bc, solver=jghks.ShiftInvert())
    monkeypatch.setattr(lanczos, "largest_eigenpairs", counted)
    spec = jghks.spectrum1(mesh, k, bc=bc, solver=jghks.ShiftInvert())
    assert spec.info.coexact["driver"] == "lanczos on faces"
    assert spec.info.harmonic["driver"].startswith("tree-cotree")
    assert calls.count(mesh.n_faces) == 1 and mesh.n_edges not in calls, calls
    assert spec.n_zero() == spec.info.harmonic_expected > 0
    np.testing.assert_allclose(spec.evals, by_iteration.evals, rtol=1e-9,
                               atol=1e-9 * float(np.max(spec.evals)))
    assert spec.info.residual_max < 1e-9
