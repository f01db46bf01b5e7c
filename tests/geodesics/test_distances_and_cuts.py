"""Heat-method geodesic distances and mesh cuts with known correspondence."""

import numpy as np
import pytest

import jghks
from jghks.mesh import shapes
from jghks.geodesics import keep_halfspace, remove_disc, submesh
from jghks.geodesics import Heat, HeatGeodesics, Potpourri3D


def geodesic_distance(mesh, sources, t_factor=10.0):
    """This module tests the heat method on our operators (the default is potpourri3d's where
    it is installed: tested at the end)."""
    return jghks.geodesic_distance(mesh, sources, method=Heat(t_factor))


def great_circle(mesh, i):
    u = mesh.verts / np.linalg.norm(mesh.verts, axis=1, keepdims=True)
    return np.arccos(np.clip(u @ u[i], -1.0, 1.0))


def test_sphere_distance_converges_under_refinement():
    errs = []
    for level in (2, 3, 4):
        m = shapes.icosphere(level)
        errs.append(np.abs(geodesic_distance(m, [0]) - great_circle(m, 0)).mean())
    print("heat-method mean error on the unit sphere:", errs)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.02  # radius 1: under 1% of the half circumference
    assert errs[0] / errs[1] > 1.5 and errs[1] / errs[2] > 1.5  # about first order in h


def test_flat_square_is_euclidean():
    m = shapes.square(21)
    centre = int(np.argmin(np.linalg.norm(m.verts - [0.5, 0.5, 0], axis=1)))
    d = geodesic_distance(m, [centre], t_factor=1.0)  # see the next test
    exact = np.linalg.norm(m.verts - m.verts[centre], axis=1)
    assert d[centre] == 0.0
    assert np.abs(d - exact).max() < 0.05


def test_from_each_rows_equal_single_source_and_keep_order():
    m = shapes.icosphere(2)
    hg = HeatGeodesics(m)
    ids = np.array([7, 3, 7, 0])  # order and repeats are kept
    rows = hg.from_each(ids, chunk=3)
    assert rows.shape == (4, m.n_verts)
    for r, i in zip(rows, ids):
        np.testing.assert_allclose(r, hg.distance([i]), atol=1e-12)
    D = hg.from_each(np.arange(m.n_verts))
    assert np.all(np.diag(D) == 0)
    assert np.abs(D - D.T).max() < 0.05  # the heat method is only approximately symmetric


def test_source_set_distance_is_the_minimum_over_sources():
    m = shapes.icosphere(3)
    # A larger t smooths where the heat of two sources meets: the paper's t = h^2 is the better
    # choice for source sets on regular meshes (the default 10 h^2 is for far fields, below).
    hg = HeatGeodesics(m, t_factor=1.0)
    both = hg.distance([0, 100])
    single = np.minimum(hg.distance([0]), hg.distance([100]))
    assert np.abs(both - single).max() < 0.1  # 3% of the diameter, 642 vertices
    assert both[0] == 0 and both[100] == 0


def test_component_without_source_is_infinite():
    a = shapes.icosphere(1)
    verts = np.concatenate([a.verts, a.verts + [3.0, 0, 0]])
    faces = np.concatenate([a.faces, a.faces + a.n_verts])
    m = jghks.Mesh.from_arrays(verts, faces)
    d = geodesic_distance(m, [0])
    assert np.all(np.isfinite(d[: a.n_verts])) and np.all(np.isinf(d[a.n_verts:]))
    np.testing.assert_allclose(d[: a.n_verts], geodesic_distance(a, [0]), atol=1e-10)


@pytest.mark.parametrize("bad", [[-1], [10**6], [0.5]])
def test_bad_sources_refused(bad):
    with pytest.raises(ValueError, match="source"):
        geodesic_distance(shapes.icosphere(1), bad)


def test_remove_disc_makes_one_hole_with_exact_correspondence():
    m = shapes.icosphere(3)
    cut, vmap = remove_disc(m, center=0, radius=0.6)
    assert cut.n_boundary_loops == 1 and cut.n_components == 1 and cut.genus == 0
    np.testing.assert_array_equal(cut.verts, m.verts[vmap])
    d = great_circle(m, 0)[vmap]
    assert d.min() > 0.4  # the disc is gone (up to a ring of partly cut faces)
    assert np.all(d[cut.is_boundary_vertex] < 0.9)  # and no more than a ring beyond it
    kept_area = cut.total_area / m.total_area
    cap = (1 - np.cos(0.6)) / 2  # area share of a spherical cap of geodesic radius 0.6
    assert abs(kept_area - (1 - cap)) < 0.03


def test_keep_halfspace_gives_a_disc():
    m = shapes.icosphere(3)
    half, vmap = keep_halfspace(m, [0, 0, 0], [0, 0, 1])
    assert half.n_boundary_loops == 1 and half.euler_characteristic == 1
    assert np.all(m.verts[vmap][:, 2] > -0.2)


def test_submesh_cleans_pinched_vertices():
    m = shapes.square(5)
    # Keep two faces that meet only at a corner, plus a big piece: the cleaner must drop the
    # faces at the pinch and the islands, and return a valid manifold.
    centroids = m.verts[m.faces].mean(axis=1)
    keep = (centroids[:, 0] < 0.5) | ((centroids[:, 0] > 0.5) & (centroids[:, 1] > 0.5))
    out, vmap = submesh(m, keep)
    assert out.n_components == 1
    np.testing.assert_array_equal(out.verts, m.verts[vmap])
    with pytest.raises(ValueError, match="keeps no face"):
        submesh(m, np.zeros(m.n_faces, dtype=bool))


def test_far_field_on_a_real_mesh_is_not_lost():
    """Regression: with t = h^2 the heat from this vertex of the unit-area centaur fell below the
    solve's rounding error and distances stopped at 0.12; Dijkstra on the edge graph is an upper
    bound that a correct geodesic distance approaches from below by a few percent."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    from helpers import shared_mesh

    m = shared_mesh("poses/tosca/centaur0.off")
    m = jghks.Mesh.from_arrays(m.verts / np.sqrt(m.total_area), m.faces)
    e = m.edges
    lengths = np.linalg.norm(m.verts[e[:, 0]] - m.verts[e[:, 1]], axis=1)
    graph = sp.coo_matrix((lengths, (e[:, 0], e[:, 1])), shape=(m.n_verts,) * 2)
    for source in (4854, 10):
        dj = csgraph.dijkstra(graph, directed=False, indices=source)
        d = geodesic_distance(m, [source])
        ratio = np.median(d[dj > 0] / dj[dj > 0])
        assert 0.9 < ratio < 1.02, (source, ratio)
        assert d.max() > 0.8 * dj.max()


def test_methods_against_exact_geodesics():
    """Against exact (MMP) geodesics (pygeodesic), potpourri3d's heat method is
    the more accurate, and it is the default where installed; both beat 5 % of the diameter."""
    pytest.importorskip("potpourri3d")
    exact_lib = pytest.importorskip("pygeodesic.geodesic")
    from helpers import DATA

    m = jghks.load_mesh(DATA / "torus.obj")
    exact, _ = exact_lib.PyGeodesicAlgorithmExact(m.verts, m.faces).geodesicDistances(
        np.array([0]), None)
    errors = {}
    for method in (Heat(), Potpourri3D()):
        d = jghks.geodesic_distance(m, [0], method=method)
        errors[type(method).__name__] = np.abs(d - exact).mean() / exact.max()
    assert errors["Potpourri3D"] < errors["Heat"] < 0.05, errors
    assert isinstance(jghks.geodesics.default_method(), Potpourri3D)
    np.testing.assert_array_equal(jghks.geodesic_distance(m, [0]),
                                  jghks.geodesic_distance(m, [0], method=Potpourri3D()))
    rows = Potpourri3D().solver(m).from_each([0, 3])
    np.testing.assert_allclose(rows[0], jghks.geodesic_distance(m, [0]))
    with pytest.raises(ValueError, match="not both"):
        jghks.geodesic_distance(m, [0], t_factor=1.0, method=Heat())
