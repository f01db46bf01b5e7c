"""The time-scale rule never takes zero modes (or round-off) as a spectrum.

Delta0 has beta0 zero modes (one constant per component, Neumann); a count of time scales by the
Sun et al. rule needs a nonzero eigenvalue, so k <= beta0 is refused before any solve, as Delta1
already refuses k <= beta1, and the pure rule refuses an all-zero concrete spectrum."""

from __future__ import annotations
import numpy as np
import pytest
import jghks
from jghks.mesh.shapes import icosphere


def _spheres(n: int) -> jghks.Mesh:
    s = icosphere(1)
    verts = np.concatenate([s.verts + [3.0 * i, 0, 0] for i in range(n)])
    faces = np.concatenate([s.faces + i * s.n_verts for i in range(n)])
    return jghks.Mesh.from_arrays(verts, faces, name="spheres")


def test_compute_hks_k_at_beta0_refused_before_solve(monkeypatch):
    import jghks.api.compute_hks as ch

    monkeypatch.setattr(ch, "spectrum0", lambda *a, **k: pytest.fail("solved"))
    with pytest.raises(ValueError, match=r"beta0 = 1"):
        jghks.compute_hks(icosphere(1), k=1, n_times=10)


def test_compute_signatures_k_at_beta0_refused_before_solve(monkeypatch):
    import jghks.api.compute as cs

    monkeypatch.setattr(cs, "spectra", lambda *a, **k: pytest.fail("solved"))
    with pytest.raises(ValueError, match=r"beta0 = 3"):
        jghks.compute_signatures(_spheres(3), k=3, n_times=10)


def test_compute_hks_three_spheres_finite_above_beta0():
    out = jghks.compute_hks(_spheres(3), k=5, n_times=10)
    ts = out["hks_ts"]
    assert np.all(np.isfinite(ts)) and ts.max() < 1e3  # not a round-off "eigenvalue"
    assert np.all(np.isfinite(out["hks_scaled"]))
