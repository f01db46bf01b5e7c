"""Figures in the paper's layout: the surface coloured blue (small) -> red (large) by a signature,
one panel per time scale, one row per signature; and a PLY writer for MeshLab / ParaView.

Rendering is a headless orthographic projection with matplotlib (painter's algorithm on a
``PolyCollection``, Lambert shading): no OpenGL, no display. matplotlib is imported inside the
functions, so ``import jghks`` does not need it.
"""

from __future__ import annotations

import os

import numpy as np

from ..files.atomic import atomic_path
from ..files.contents import pick_times

#: Row titles for the keys a figure can show.
LABELS = {
    "trace": "tr K1 / ∫ tr K1",
    "det": "det K1 / ∫ tr K1",
    "smaller": "λmin(K1) / ∫ tr K1",
    "larger": "λmax(K1) / ∫ tr K1",
    "hks": "HKS / heat trace",
}


def view_basis(verts: np.ndarray, azimuth: float | None = None, elevation: float = 0.0):
    """(right, up, towards-viewer) unit vectors for an orthographic camera.

    Up is +y (the usual convention of OBJ files). Without an ``azimuth`` (degrees about y), the
    camera looks along the horizontal direction in which the shape is thinnest, so that it shows
    its broad side; ``elevation`` (degrees) tilts the camera up from the horizon.
    """
    c = verts - verts.mean(axis=0)
    if azimuth is None:
        xz = c[:, [0, 2]]
        w, U = np.linalg.eigh(xz.T @ xz)
        d = U[:, 0]  # thinnest horizontal direction
        towards = np.array([d[0], 0.0, d[1]])
    else:
        a = np.radians(azimuth)
        towards = np.array([np.sin(a), 0.0, np.cos(a)])
    e = np.radians(elevation)
    up_world = np.array([0.0, 1.0, 0.0])
    towards = np.cos(e) * towards + np.sin(e) * up_world
    right = np.cross(up_world, towards)
    right /= np.linalg.norm(right)
    up = np.cross(towards, right)
    return right, up, towards


def face_values(values: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., f) values per face from (..., v) per-vertex values (mean of the three corners), or
    the values themselves when they are per face already."""
    if values.shape[-1] == len(faces):
        return values
    return values[..., faces].mean(axis=-1)


def draw_surface(ax, verts, faces, values, norm, cmap, basis):
    """Draw one shaded, coloured surface into a matplotlib axes (aspect equal, no frame)."""
    from matplotlib.collections import PolyCollection

    right, up, towards = basis
    p2 = np.stack([verts @ right, verts @ up], axis=1)
    depth = (verts @ towards)[faces].mean(axis=1)
    order = np.argsort(depth)  # far to near
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    light = np.abs(n @ towards)  # two-sided Lambert
    rgba = cmap(norm(values))
    rgba[:, :3] *= (0.35 + 0.65 * light)[:, None]
    polys = p2[faces[order]]
    ax.add_collection(
        PolyCollection(polys, facecolors=rgba[order], edgecolors=rgba[order], linewidths=0.15,
                       antialiased=True)
    )
    lo, hi = p2.min(axis=0), p2.max(axis=0)
    pad = 0.03 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.axis("off")


def render(
    result: dict,
    path: str | os.PathLike,
    rows: tuple[str, ...] = ("trace", "det", "hks"),
    n_panels: int = 5,
    times: np.ndarray | None = None,
    scale: str = "auto",
    azimuth: float | None = None,
    elevation: float = 15.0,
    title: str | None = None,
    dpi: int = 110,
) -> None:
    """Write a PNG: one row per signature in ``rows`` (GHKS invariants normalized by
    ∫ tr K1, then ``"hks"`` scaled by the heat trace), one panel per time scale.

    ``result`` is what :func:`jghks.compute_signatures` returns (or a loaded ``.npz``).
    ``scale="row"`` puts all panels of a row on one colour scale (the paper's); ``"panel"`` gives
    every panel its own; ``"auto"`` shares a row's scale unless its panels' ranges differ by more
    than 10x (det K1 / int tr K1 decays much faster in t than the others), and then draws one
    colour bar per panel. Colour limits are the 1st and 99th percentiles, so that a few extreme
    faces do not wash out the rest.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.ticker import FormatStrFormatter

    verts, faces = np.asarray(result["verts"]), np.asarray(result["faces"])
    hks_ts = np.asarray(result.get("hks_ts", result.get("ts")))  # the HKS's own grid
    ts = np.asarray(result.get("ts", hks_ts))
    cols = pick_times(ts, n_panels) if times is None else np.searchsorted(ts, times)
    basis = view_basis(verts, azimuth, elevation)
    cmap = matplotlib.colormaps["RdYlBu_r"]
    extent = np.ptp(verts @ np.stack(basis[:2], axis=1), axis=0)
    aspect = extent[1] / max(extent[0], 1e-12)
    panel_w = 2.6
    fig, axes = plt.subplots(
        len(rows), len(cols), squeeze=False,
        figsize=(panel_w * len(cols) + 1.4, panel_w * min(max(aspect, 0.5), 1.6) * len(rows) + 0.8),
    )
    for r, key in enumerate(rows):
        face = f"ghks_{key}_normalized"  # or its vertex average, in a per-vertex file
        data = (result["hks_scaled"] if key == "hks"
                else result[face] if face in result else result[f"ghks_{key}_vertex"])
        vals = face_values(np.asarray(data)[cols], faces)
        ranges = np.array([np.percentile(v, [1, 99]) for v in vals])
        spans = ranges[:, 1] - ranges[:, 0]
        shared = scale == "row" or (
            scale == "auto" and spans.max() <= 10 * max(spans.min(), 1e-300)
        )
        row_range = np.percentile(vals, [1, 99])
        for c, ti in enumerate(cols):
            v = vals[c]
            lo, hi = row_range if shared else ranges[c]
            mid = 0.5 * (lo + hi)
            if not hi - lo > 1e-6 * abs(mid):  # constant up to round-off: show it as constant
                lo, hi = mid - 1e-3 * abs(mid) - 1e-300, mid + 1e-3 * abs(mid) + 1e-300
            norm = Normalize(lo, hi, clip=True)
            ax = axes[r, c]
            draw_surface(ax, verts, faces, v, norm, cmap, basis)
            ax.set_title(f"t = {(hks_ts if key == 'hks' else ts)[ti]:.3g}", fontsize=9)
            if not shared or c == len(cols) - 1:
                sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
                # enough significant digits to tell the ticks apart, no offset text
                digits = 3 + max(0, int(np.ceil(np.log10(max(abs(lo), abs(hi)) / (hi - lo)))))
                cb = fig.colorbar(sm, ax=ax, fraction=0.05, pad=0.02,
                                  format=FormatStrFormatter(f"%.{min(digits, 9)}g"))
                cb.ax.tick_params(labelsize=7)
        axes[r, 0].text(-0.08, 0.5, LABELS.get(key, key), transform=axes[r, 0].transAxes,
                        rotation=90, ha="right", va="center", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_size_inches()[1]))
    else:
        fig.tight_layout()
    tmp, commit, discard = atomic_path(path, suffix=".png", clean_stale=True)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        commit()
    finally:
        discard()
        plt.close(fig)
