"""A float32 output never holds inf, or 0 / subnormals where the values were
not, with exit 0. The loader accepts coordinates up to 1e+-100, but the ratios a file stores
scale like 1 / area (and det like 1 / area^2): at coordinates ~1e-25 they overflow float32, at
~1e25 they underflow to 0. The .npz, the VTU and the PLY are refused in float32 with a message
naming --float64, and --float64 covers all three."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.files import contents, exports
from jghks.mesh.shapes import icosphere

from helpers import run_cli


def _result(scale: float) -> dict:
    base = icosphere(1)
    mesh = jghks.Mesh.from_arrays(np.asarray(base.verts) * scale, base.faces, name="scaled")
    return jghks.compute_signatures(mesh, k=10, n_times=4)


@pytest.fixture(scope="module")
def tiny():  # coordinates ~1e-25: the ratios ~1e50 overflow float32
    return _result(1e-25)


@pytest.fixture(scope="module")
def huge():  # coordinates ~1e25: the ratios ~1e-50 underflow float32 to 0
    return _result(1e25)


def _obj(path, scale):
    base = icosphere(1)
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in (np.asarray(base.verts) * scale).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in base.faces]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("which", ["tiny", "huge"])
def test_compact_refuses_what_float32_cannot_hold(which, request):
    result = request.getfixturevalue(which)
    with pytest.raises(ValueError, match="float32.*--float64"):
        contents.compact(result, contents.PRIMARY, np.float32)
    data = contents.compact(result, contents.PRIMARY, np.float64)
    np.testing.assert_array_equal(data["hks_scaled"], result["hks_scaled"])


def test_underflow_of_round_off_alone_is_not_refused():
    """Values far below the array's own scale (round-off of a rank-one tensor) may flush to 0."""
    value = np.array([[1.0, 1e-45, 0.0]])
    out = contents.to_float(value, np.float32, "ghks_smaller_normalized")
    assert out.dtype == np.float32 and out[0, 0] == 1.0


@pytest.mark.parametrize("which", ["tiny", "huge"])
@pytest.mark.parametrize("writer", ["vtu", "ply"])
def test_exports_refuse_float32_and_write_float64(which, writer, request, tmp_path):
    result = request.getfixturevalue(which)
    write = getattr(exports, f"write_{writer}")
    path = tmp_path / f"r.{writer}"
    with pytest.raises(ValueError, match="float32.*--float64"):
        write(result, path)
    assert not path.exists()
    write(result, path, dtype=np.float64)
    want = result["hks_scaled"]
    if writer == "vtu":
        import meshio

        got = meshio.read(path).point_data["hks_scaled"]
        assert got.dtype == np.float64
        np.testing.assert_allclose(got.T, want, rtol=1e-12)
    else:
        from plyfile import PlyData

        vertex = PlyData.read(str(path))["vertex"]
        got = np.asarray(vertex["hks_scaled_0"])
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, want[0], rtol=1e-8)


@pytest.mark.parametrize("scale", [1e-25, 1e25])
def test_cli_refuses_float32_and_float64_covers_every_file(scale, tmp_path):
    mesh = tmp_path / "m.obj"
    _obj(mesh, scale)
    out = [tmp_path / n for n in ("r.npz", "r.vtu", "r.ply")]
    common = ["compute", mesh, "-k", "10", "--times", "4", "-o", out[0], "--vtu", out[1],
              "--ply", out[2]]
    refused = run_cli(*common)
    assert refused.returncode == 2, refused.stderr
    assert "--float64" in refused.stderr and "float64=True" not in refused.stderr
    assert not any(p.exists() for p in out)
    done = run_cli(*common, "--float64")
    assert done.returncode == 0, done.stderr
    import meshio

    with np.load(out[0]) as data:
        npz = data["hks_scaled"]
    vtu = meshio.read(out[1]).point_data["hks_scaled"].T
    for values in (npz, vtu):
        assert values.dtype == np.float64
        assert np.all(np.isfinite(values)) and np.all(values > 0)
    np.testing.assert_allclose(vtu, npz, rtol=1e-12)
    assert "property double hks_scaled_0" in out[2].read_text(errors="replace")


def test_cli_checks_every_file_before_writing_any(tmp_path):
    """Coordinates ~1e-12: the .npz's ratios (~1e24) fit float32, but the VTU's det (~1e48,
    like 1 / area^2) does not: refused before the .npz is written, not after."""
    mesh = tmp_path / "m.obj"
    _obj(mesh, 1e-12)
    npz, vtu = tmp_path / "r.npz", tmp_path / "r.vtu"
    refused = run_cli("compute", mesh, "-k", "10", "--times", "4", "-o", npz, "--vtu", vtu)
    assert refused.returncode == 2, refused.stderr
    assert "ghks_det" in refused.stderr and "--float64" in refused.stderr
    assert not npz.exists() and not vtu.exists()
