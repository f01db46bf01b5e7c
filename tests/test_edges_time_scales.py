"""Issue 27, item 1: the time-scale rule never takes zero modes (or round-off) as a spectrum.

Delta0 has beta0 zero modes (one constant per component, Neumann); a count of time scales by the
Sun et al. rule needs a nonzero eigenvalue, so k <= beta0 is refused before any solve, as Delta1
already refuses k <= beta1, and the pure rule refuses an all-zero concrete spectrum."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jghks
from jghks.cli.main import main
from jghks.mesh.shapes import icosphere


def _spheres(n: int) -> jghks.Mesh:
    s = icosphere(1)
    verts = np.concatenate([s.verts + [3.0 * i, 0, 0] for i in range(n)])
    faces = np.concatenate([s.faces + i * s.n_verts for i in range(n)])
    return jghks.Mesh.from_arrays(verts, faces, name="spheres")


def test_time_scales_of_zeros_refused():
    with pytest.raises(ValueError, match="zero"):
        jghks.time_scales(jnp.zeros(3), 10)


def test_time_scales_of_round_off_refused_against_scale():
    # round-off "eigenvalues" of zero modes, judged against the pencil's scale (about 1)
    with pytest.raises(ValueError, match="zero"):
        jghks.time_scales(jnp.asarray([1e-16, 2e-16, 3e-16]), 10, scale=1.0)


def test_time_scales_skip_zero_modes_against_scale():
    ts = np.asarray(jghks.time_scales(jnp.asarray([1e-16, 2e-16, 2.0, 6.0]), 5, scale=1.0))
    assert np.all(np.isfinite(ts)) and np.all(ts > 0)
    c = 4 * np.log(10)
    np.testing.assert_allclose([ts[0], ts[-1]], [c / 6.0, c / 2.0], rtol=1e-5)


def test_time_scales_traced_all_zero_is_checkable():
    import jax

    out = jax.jit(lambda e: jghks.time_scales(e, 4))(jnp.zeros(3))
    assert np.all(np.isnan(np.asarray(out)))  # documented: NaN under tracing, never a number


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


def test_cli_hks_only_k1_exits_2(tmp_path, capsys):
    path = tmp_path / "sphere.obj"
    _write_obj(path)
    code = main(["compute", str(path), "-k", "1", "--hks-only", "-o", str(tmp_path / "k1.npz")])
    err = capsys.readouterr().err
    assert code == 2
    errors = [line for line in err.splitlines() if line.startswith("jghks:")]
    assert "Traceback" not in err and len(errors) == 1 and "beta0" in errors[0]
    assert not (tmp_path / "k1.npz").exists()


def test_cli_k1_without_hks_only_names_beta0(tmp_path, capsys):
    path = tmp_path / "sphere.obj"
    _write_obj(path)
    code = main(["compute", str(path), "-k", "1", "-o", str(tmp_path / "k1.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "beta0" in err and "time scales must be positive" not in err


def _write_obj(path):
    m = icosphere(1)
    lines = [f"v {x} {y} {z}" for x, y, z in m.verts] + [f"f {a+1} {b+1} {c+1}"
                                                          for a, b, c in m.faces]
    path.write_text("\n".join(lines) + "\n")
