"""compute_signatures checks its parameters before anything is solved (issues 7 and 16): one
ValueError each, the memory estimate against the machine, k <= beta1, wrong types."""

from __future__ import annotations
import numpy as np
import pytest
import jghks
import jghks.api.compute  # noqa: F401  (monkeypatched by name: jghks.api.compute.spectrum0)
from jghks.api import resources
from helpers import DATA


# ============================================================================ parameters
@pytest.fixture(scope="module")
def small():
    return jghks.load_mesh(DATA / "cube_no_bottom.obj")


@pytest.mark.parametrize("kw, pattern", [
    ({"k": 0}, r"k must be a whole number >= 1"),
    ({"k": -3}, r"k must be a whole number >= 1"),
    ({"k": 2.5}, r"k must be a whole number >= 1"),
    ({"k": True}, r"k must be a whole number >= 1"),
    ({"k": 26}, r"k=26 exceeds the 25 degrees of freedom of Delta0"),
    # 25 vertices, 8 of them on the boundary loop of the missing bottom: 17 interior
    ({"k": 20, "bc0": "dirichlet"}, r"exceeds the 17 degrees of freedom of Delta0"),
    ({"n_times": 0}, r"n_times must be a whole number >= 1"),
    ({"ts": 4}, r"ts is an array of time scales, got the number 4; .* pass n_times=4"),
    ({"ts": np.array([1.0, 0.0])}, r"positive and finite; 1 are not"),
    ({"ts": np.array([1.0, np.nan, np.inf])}, r"positive and finite; 2 are not"),
    ({"ts": np.array([-1.0])}, r"positive and finite"),
    ({"ts": np.array([])}, r"non-empty 1-D"),
    ({"bc0": "robin"}, r"bc0 must be one of \['neumann', 'dirichlet'\], got 'robin'"),
    ({"bc1": "abs"}, r"bc1 must be one of"),
    ({"hodge0": "whitney"}, r"hodge0 must be one of"),
    ({"hodge1_stiffness": "cotan"}, r"hodge1_stiffness must be one of"),
    ({"chunk": 0}, r"chunk must be None or a whole number"),
    # a limit given is named as such (not as the memory available): "the memory limit given is"
    ({"memory_limit": 1000.0}, r"needs about .* GiB but the memory limit given is .* GiB"),
])
def test_parameter_errors(small, kw, pattern, monkeypatch):
    called = []
    monkeypatch.setattr(jghks.api.compute, "spectrum0", lambda *a, **k: called.append(1))
    args = {"k": 5, "n_times": 4, **kw}
    with pytest.raises(ValueError, match=pattern):
        jghks.compute_signatures(small, **args)
    assert not called  # refused before any solve


def test_k_at_most_beta1_refused_before_solving(monkeypatch):
    m = jghks.load_mesh(DATA / "torus.obj")
    monkeypatch.setattr(jghks.api.compute, "spectrum0", lambda *a, **k: pytest.fail("solved"))
    with pytest.raises(ValueError, match=r"all 2 Delta1 eigenvalues are zero.*beta1 = 2"):
        jghks.compute_signatures(m, k=2, n_times=5)


def test_memory_estimate_grows_and_uses_the_machine(monkeypatch):
    small_need = resources.estimate_bytes(1000, 3000, 2000, 50, 100)
    big_need = resources.estimate_bytes(1_000_000, 3_000_000, 2_000_000, 500, 100)
    assert 0 < small_need < big_need and big_need > 40 * 2**30
    have = resources.available_bytes()
    assert have is None or have > 0
    monkeypatch.setattr(resources, "available_bytes", lambda: 10 * 2**20)
    with pytest.raises(ValueError, match=r"needs about .* but 0.01 GiB is available"):
        resources.check_fits(100_000, 300_000, 200_000, 100, 100)
    assert resources.check_fits(100, 300, 200, 10, 10, limit=float("inf")) > 0


SPHERE = str(DATA / "sphere.obj")


def test_api_types_are_checked_with_value_errors(tmp_path):
    """Item 14: complex vertices lost their imaginary part with a warning only; faces as text
    or complex raised TypeError; a bytes path said "unsupported format b'.obj'";
    load_mesh(p, repair="no") was treated as true."""
    import os

    import pytest

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2]])
    for verts, faces, message in ((v + 1j, f, "verts is complex"),
                                  (v, f.astype(complex), "faces is complex"),
                                  (v, np.array([["0", "1", "2"]]), "faces must be numbers"),
                                  (v.astype(str), f, "verts must be numbers")):
        with pytest.raises(ValueError, match=message):
            jghks.Mesh.from_arrays(verts, faces)
    assert jghks.load_mesh(os.fsencode(SPHERE)).n_verts == jghks.load_mesh(SPHERE).n_verts
    for bad in ("no", "yes", 1, None):
        with pytest.raises(ValueError, match="repair must be True or False"):
            jghks.load_mesh(SPHERE, repair=bad)


def test_the_memory_estimate_follows_the_measured_peaks_at_scale():
    """The estimate was 52.8 GiB for the 655k-vertex icosphere (k = 100, 100 t), 2-3x the
    measured need, so `jghks compute` refused on a 24 GiB machine what fits; then 18.1 GiB for
    the 1M-vertex torus, 1.27x. Measured by experiments/bench_scale.py --compute (peak RSS minus
    the RSS before the call; the streamed signature program and files, buckets of 5 % at
    scale): 1.03 GiB at 41k vertices, 2.88 at 164k, 9.63 at 655k, 11.71 at the 1M torus; the
    estimate is within 20 % of each (0.98-1.18 of it)."""
    from jghks.api import resources

    for (v, e, f), grew in (((40962, 122880, 81920), 1.03), ((163842, 491520, 327680), 2.88),
                            ((655362, 1966080, 1310720), 9.63),
                            ((999698, 2999094, 1999396), 11.71)):
        est = resources.estimate_bytes(v, e, f, 100, 100) / 2**30
        assert 0.95 * grew <= est <= 1.2 * grew, (v, est, grew)
