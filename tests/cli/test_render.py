"""The figures of `jghks render` / `jghks demo`: layout facts (panels, colour bars, shared
limits, column time scales, the up axis), never timings (experiments/bench_render.py)."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.cli import main as cli, render as figures
from jghks.cli.commands import DEMO_ROWS, packaged_mesh


def _spot():
    return packaged_mesh("spot_low_resolution.obj")


def _result(verts, faces, n_t=12, hks_shift=1.03):
    """A result with smooth synthetic fields: the GHKS on ts, the HKS on its own grid."""
    verts, faces = np.asarray(verts, float), np.asarray(faces)
    ts = np.geomspace(0.01, 10.0, n_t)
    hks_ts = ts * hks_shift  # a different grid, as compute_signatures gives
    height = verts[:, 1] - verts[:, 1].min()
    fc = verts[faces].mean(axis=1)
    return {
        "verts": verts, "faces": faces, "ts": ts, "hks_ts": hks_ts,
        "hks_scaled": np.stack([np.cos(height * (1 + t)) + 2 for t in hks_ts]),
        "ghks_trace_normalized": np.stack([np.exp(-t) * (fc[:, 0] ** 2 + 1) for t in ts]),
        "ghks_det_normalized": np.stack([np.exp(-5 * t) * (fc[:, 2] + 2) for t in ts]),
        "ghks_smaller_normalized": np.stack([np.exp(-t) * np.ones(len(faces)) for t in ts]),
        "ghks_larger_normalized": np.stack([np.exp(-t) * (fc[:, 1] + 3) for t in ts]),
    }


@pytest.fixture(scope="module")
def spot():
    m = _spot()
    return _result(m.verts, m.faces)


def test_layout_rows_columns_and_one_bar_per_row(spot, tmp_path):
    out = tmp_path / "f.png"
    lay = figures.render(spot, out, rows=("trace", "det", "hks"), n_panels=4)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(lay["panels"]) == 3 * 4 and lay["colorbars"] == 3
    assert {(r, c) for r, c, *_ in lay["panels"]} == {(r, c) for r in range(3) for c in range(4)}
    for r in range(3):  # the default: one colour scale per row
        assert len(set(lay["limits"][r])) == 1
    H, W = lay["size"]
    for _, _, top, left, h, w in lay["panels"]:
        assert 0 <= top and top + h <= H and 0 <= left and left + w <= W


def test_every_row_shows_the_column_time_scale(spot, tmp_path):
    lay = figures.render(spot, tmp_path / "f.png", rows=("trace", "hks", "det"), n_panels=5)
    titles = lay["titles"]
    assert all(row == titles[0] for row in titles)  # the same labels down every column
    col_t = lay["column_t"]
    assert len(col_t) == 5 and np.all(np.diff(col_t) > 0)
    for r, key in enumerate(("trace", "hks", "det")):
        grid = spot["hks_ts"] if key == "hks" else spot["ts"]
        expected = [grid[np.argmin(np.abs(np.log(grid) - np.log(t)))] for t in col_t]
        np.testing.assert_allclose(lay["row_t"][r], expected)  # nearest in the row's own grid
    np.testing.assert_allclose(lay["row_t"][0], col_t)  # the columns are the GHKS grid's
    assert titles[0] == [f"t = {t:.3g}" for t in col_t]


def test_scales_panel_figure_and_near_constant_fields(spot, tmp_path):
    res = dict(spot)
    # a field constant up to 1e-7 of its value in the last panels: no pattern in "row" mode
    hks = np.array(res["hks_scaled"], float)
    hks[-6:] = 2.0 + 1e-7 * np.sin(np.arange(hks.shape[1]))
    res["hks_scaled"] = hks
    lay = figures.render(res, tmp_path / "r.png", rows=("hks",), n_panels=5)
    (lo, hi), = set(lay["limits"][0])
    last = hks[np.argmin(np.abs(res["hks_ts"] - lay["row_t"][0][-1]))]
    assert np.ptp(last) < 1e-4 * (hi - lo)
    lay = figures.render(res, tmp_path / "p.png", rows=("trace", "hks"), n_panels=3,
                         scale="panel")
    assert lay["colorbars"] == 2 * 3
    shown = hks[[int(np.argmin(np.abs(res["hks_ts"] - t))) for t in lay["row_t"][1]]]
    row_span = np.ptp(np.percentile(shown, [1, 99]))  # the row's own (robust) range
    assert all(hi - lo >= 0.0099 * row_span for lo, hi in lay["limits"][1])
    lay = figures.render(res, tmp_path / "g.png", rows=("trace", "larger"), n_panels=3,
                         scale="figure")
    assert len({lim for row in lay["limits"] for lim in row}) == 1
    with pytest.raises(ValueError, match="scale"):
        figures.render(res, tmp_path / "x.png", scale="column")


def test_up_axis_of_a_z_up_mesh(tmp_path):
    m = _spot()
    assert figures.up_axis(m.verts) == "y"  # spot: y up, as OBJ files are
    zup = m.verts[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])  # the same cow, z up
    assert figures.up_axis(zup) == "z"
    res = _result(zup, m.faces)
    lay = figures.render(res, tmp_path / "z.png", rows=("hks",), n_panels=2)
    assert lay["up"] == "z"
    right, up, towards = figures.view_basis(zup, up="z", elevation=0.0)
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-12)
    assert abs(towards[2]) < 1e-12 and abs(right @ towards) < 1e-12
    lay = figures.render(res, tmp_path / "y.png", rows=("hks",), n_panels=2, up="y")
    assert lay["up"] == "y"  # given, not detected


@pytest.mark.slow
def test_tosca_stands_up(tmp_path):
    from pathlib import Path

    path = Path(__file__).resolve().parents[3] / "shared" / "meshes" / "poses" / "tosca" / \
        "cat0.off"
    if not path.exists():
        pytest.skip("no shared TOSCA meshes")
    assert figures.up_axis(jghks.load_mesh(str(path)).verts) == "z"


def test_rasterizer_covers_a_square_without_holes():
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    basis = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
    ras = figures.rasterize(verts, faces, basis, 40, 40, ss=2, pad=0.0)
    assert len(ras.pixels) == 80 * 80 and len(np.unique(ras.pixels)) == 80 * 80
    np.testing.assert_allclose(ras.bary.sum(axis=1), 1.0)


def test_demo_figures_share_one_layout():
    assert isinstance(DEMO_ROWS, tuple) and "hks" in DEMO_ROWS and "trace" in DEMO_ROWS


def test_render_command_up_and_scale(tmp_path, spot):
    npz = tmp_path / "s.npz"
    np.savez(npz, **spot)
    out = tmp_path / "o.png"
    assert cli.main(["render", str(npz), "-o", str(out), "--rows", "trace,hks", "--panels",
                     "2", "--up", "z", "--scale", "figure"]) == 0
    assert out.stat().st_size > 5_000
