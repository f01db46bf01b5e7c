"""Figures in the paper's layout: the surface coloured blue (small) -> red (large) by a signature,
one column per time scale (the same t in every row), one row per signature with its own colour
scale and colour bar; and the building blocks other figures use (:func:`view_basis`,
:func:`draw_surface`).

How a surface is drawn: a z-buffer rasterizer written in numpy; matplotlib's Agg draws the page
(titles, labels, colour bars) and the panels' pixels are pasted into it before Pillow writes
the PNG (``draw_surface`` shows one with ``imshow`` in a given axes). The camera is
orthographic; :func:`rasterize` finds, for every pixel of a 2x supersampled grid, the nearest
face and the pixel's barycentric coordinates in it, in vectorized numpy (faces grouped by the
size of their pixel bounding box, no Python loop over faces, back faces of a closed oriented
surface culled, the nearest fragment per pixel by one ``lexsort``). It runs once per figure:
every panel shows the same mesh from the same camera, so a panel only gathers its values at
the covered pixels and maps them to colours. Per-vertex values (the HKS) are interpolated
across faces, per-face values (GHKS invariants) are flat; the shading is two-sided Lambert on
interpolated vertex normals. The visibility is exact per pixel (the previous renderer, a
``PolyCollection`` per panel in depth order, drew every face, back ones included).

Why not pyvista/VTK: off-screen rendering does work headless on this project's machine (VTK
9.7 falls back from X to an EGL window, ``pyvista.OFF_SCREEN``), but pyvista is an optional
dependency (``jghks[peers]``) while matplotlib is a required one, and importing pyvista and
making the first EGL context cost about 3.5 s on the project's VM, more than this renderer
takes for a whole figure (``experiments/bench_render.py``, ``experiments/results/
bench_render.md``). The figure stays one matplotlib canvas: titles, labels and colour bars as
before, and no OpenGL.

The up axis: given (``up="x" | "y" | "z"``, ``--up``), or ``"auto"`` (:func:`up_axis`): +z when
the shape stands on its lowest z points and better than on its lowest y points (the centroid
projects inside the convex hull of the bottom 3 % of its vertices along that axis, by a margin
of at least 1.5 % of the shape's width), else +y, the convention of OBJ files. TOSCA's poses
(z up) stand up; a y-up shape stays as it was. A heuristic: a pose that does not stand on its
feet (a lying dog) may be seen from the side; ``--up`` says what it is.

matplotlib is imported inside the functions, so ``import jghks`` does not need it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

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

#: Units of each row (L: the mesh's unit of length). Eigenfunctions and 1-form eigenvectors are
#: orthonormal for the area inner product (∫ φ² dA = 1, ∫ |v|² dA = 1), so φ² and K1's
#: eigenvalues are densities per unit area (L^-2) and det K1 is L^-4; the heat trace
#: Σ exp(-λt) and ∫ tr K1 are dimensionless (λt is). The scaled HKS and the normalized trace
#: integrate to 1 over the surface (docs/method.md §6-8).
UNITS = {
    "trace": "L⁻²",
    "det": "L⁻⁴",
    "smaller": "L⁻²",
    "larger": "L⁻²",
    "hks": "L⁻²",
}

SCALES = ("row", "figure", "panel", "auto")
_AXES = {"x": 0, "y": 1, "z": 2}


# ------------------------------------------------------------------------------- camera
def _stand_margin(verts: np.ndarray, d: np.ndarray, frac: float = 0.03) -> float:
    """How far inside the support polygon of the lowest points along ``d`` the centroid
    projects, as a fraction of the shape's width (negative: outside, the shape would tip)."""
    from scipy.spatial import ConvexHull, QhullError

    h = verts @ d
    low = verts[h <= h.min() + frac * np.ptp(h)]
    e1 = np.cross(d, np.eye(3)[int(np.argmin(np.abs(d)))])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    plane = np.stack([e1, e2], axis=1)
    width = np.ptp(verts @ plane, axis=0).max()
    if len(low) < 3 or width <= 0:
        return -1.0
    try:
        hull = ConvexHull(low @ plane)
    except (QhullError, ValueError):  # collinear bottom points
        return -1.0
    c = verts.mean(axis=0) @ plane
    return float(-(hull.equations[:, :2] @ c + hull.equations[:, 2]).max() / width)


def up_axis(verts: np.ndarray) -> str:
    """``"z"`` when the shape stands on its lowest z points (by a margin, and better than on its
    lowest y points), else ``"y"``: the rule of the module docstring."""
    verts = np.asarray(verts, dtype=float)
    z = _stand_margin(verts, np.array([0.0, 0.0, 1.0]))
    y = _stand_margin(verts, np.array([0.0, 1.0, 0.0]))
    return "z" if z > 0.015 and z > y else "y"


def view_basis(verts: np.ndarray, azimuth: float | None = None, elevation: float = 0.0,
               up: str = "y"):
    """(right, up, towards-viewer) unit vectors for an orthographic camera.

    ``up`` is a world axis (``"x"``, ``"y"``, ``"z"``) or ``"auto"`` (:func:`up_axis`). Without
    an ``azimuth`` (degrees about the up axis), the camera looks along the horizontal direction
    in which the shape is thinnest, so that it shows its broad side; ``elevation`` (degrees)
    tilts the camera up from the horizon.
    """
    verts = np.asarray(verts, dtype=float)
    if up == "auto":
        up = up_axis(verts)
    if up not in _AXES:
        raise ValueError(f"up: one of x, y, z, auto, got {up!r}")
    k = _AXES[up]
    up_world = np.eye(3)[k]
    # a right-handed horizontal frame (h1, h2) with h1 x h2 = up: for y up, (z, x) as before
    h1, h2 = np.eye(3)[(k + 1) % 3], np.eye(3)[(k + 2) % 3]
    if k == 1:
        h1, h2 = h2, h1
    c = verts - verts.mean(axis=0)
    if azimuth is None:
        H = c @ np.stack([h2, h1], axis=1)
        w, U = np.linalg.eigh(H.T @ H)
        d = U[:, 0] * (1.0 if U[np.argmax(np.abs(U[:, 0])), 0] >= 0 else -1.0)
        towards = d[0] * h2 + d[1] * h1  # thinnest horizontal direction
    else:
        a = np.radians(azimuth)
        towards = np.sin(a) * h2 + np.cos(a) * h1
    e = np.radians(elevation)
    towards = np.cos(e) * towards + np.sin(e) * up_world
    right = np.cross(up_world, towards)
    right /= np.linalg.norm(right)
    up_v = np.cross(towards, right)
    return right, up_v, towards


def face_values(values: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., f) values per face from (..., v) per-vertex values (mean of the three corners), or
    the values themselves when they are per face already."""
    if values.shape[-1] == len(faces):
        return values
    return values[..., faces].mean(axis=-1)


# ---------------------------------------------------------------------------- raster
@dataclass
class Raster:
    """The mesh seen by one camera on a (height, width) pixel grid, ``ss`` x supersampled."""

    shape: tuple[int, int]  # the supersampled grid
    coverage: np.ndarray  # (height, width) fraction of each output pixel's samples covered
    ss: int
    pixels: np.ndarray  # (p,) flat indices of the covered pixels
    face: np.ndarray  # (p,) the nearest face at each
    bary: np.ndarray  # (p, 3) its barycentric coordinates there
    shade: np.ndarray  # (p,) Lambert factor in [0.35, 1]
    box: tuple[float, float, float, float]  # the image's extent in view coordinates


def _outward(verts, faces) -> int:
    """+1 (-1) when the faces make a closed surface oriented outward (inward), every edge
    shared by two faces that traverse it in opposite directions; 0 otherwise."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    n = int(faces.max(initial=0)) + 1
    directed = e[:, 0] * n + e[:, 1]
    reverse = e[:, 1] * n + e[:, 0]
    if len(np.unique(directed)) != len(directed) or not np.all(np.isin(reverse, directed)):
        return 0
    volume = np.einsum("fi,fi->f", verts[faces[:, 0]],
                       np.cross(verts[faces[:, 1]], verts[faces[:, 2]])).sum()
    return 1 if volume > 0 else -1 if volume < 0 else 0


def rasterize(verts, faces, basis, width: int, height: int, ss: int = 2,
              pad: float = 0.03) -> Raster:
    """The nearest face per pixel of a ``width`` x ``height`` image (times ``ss`` in each
    direction) of the mesh fitted into the image, seen along ``basis`` (:func:`view_basis`)."""
    verts = np.asarray(verts, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    right, up, towards = basis
    W, H = int(width) * ss, int(height) * ss
    x, y, z = verts @ right, verts @ up, verts @ towards
    span = max(np.ptp(x) / max(W, 1), np.ptp(y) / max(H, 1), 1e-300) * (1 + 2 * pad)
    cx, cy = 0.5 * (x.min() + x.max()), 0.5 * (y.min() + y.max())
    px, py = (x - cx) / span + 0.5 * W, (cy - y) / span + 0.5 * H  # pixel units, rows down
    box = (cx - 0.5 * W * span, cx + 0.5 * W * span, cy - 0.5 * H * span, cy + 0.5 * H * span)

    fx, fy, fz = px[faces], py[faces], z[faces]  # (f, 3)
    area2 = ((fx[:, 1] - fx[:, 0]) * (fy[:, 2] - fy[:, 0])
             - (fx[:, 2] - fx[:, 0]) * (fy[:, 1] - fy[:, 0]))
    x0 = np.maximum(np.ceil(fx.min(axis=1) - 0.5), 0).astype(np.int64)
    x1 = np.minimum(np.floor(fx.max(axis=1) - 0.5), W - 1).astype(np.int64)
    y0 = np.maximum(np.ceil(fy.min(axis=1) - 0.5), 0).astype(np.int64)
    y1 = np.minimum(np.floor(fy.max(axis=1) - 0.5), H - 1).astype(np.int64)
    size = np.maximum(x1 - x0, y1 - y0) + 1
    live = (np.abs(area2) > 1e-12) & (x1 >= x0) & (y1 >= y0)
    fn = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    outward = _outward(verts, faces)
    if outward:  # a closed, consistently oriented surface: back faces are never the nearest
        live &= outward * (fn @ towards) > 0

    pix, dep, fid, bar = [], [], [], []
    k = 1
    while True:
        sel = np.flatnonzero(live & (size <= k) & (size > k // 2))
        if len(sel):
            oy, ox = np.divmod(np.arange(k * k), k)
            X, Y = x0[sel, None] + ox, y0[sel, None] + oy  # (n, k*k)
            ok = (X <= x1[sel, None]) & (Y <= y1[sel, None])
            qx, qy = X + 0.5, Y + 0.5
            ax_, ay = fx[sel], fy[sel]
            inv = 1.0 / area2[sel, None]
            w0 = ((ax_[:, 1, None] - qx) * (ay[:, 2, None] - qy)
                  - (ax_[:, 2, None] - qx) * (ay[:, 1, None] - qy)) * inv
            w1 = ((ax_[:, 2, None] - qx) * (ay[:, 0, None] - qy)
                  - (ax_[:, 0, None] - qx) * (ay[:, 2, None] - qy)) * inv
            w2 = 1.0 - w0 - w1
            ok &= (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
            i, j = np.nonzero(ok)
            b = np.stack([w0[i, j], w1[i, j], w2[i, j]], axis=1)
            f = sel[i]
            pix.append(Y[i, j] * W + X[i, j])
            dep.append(np.einsum("pk,pk->p", b, fz[f]))
            fid.append(f)
            bar.append(b)
        if k >= size.max(initial=1):
            break
        k *= 2
    if pix:
        pix, dep, fid, bar = (np.concatenate(a) for a in (pix, dep, fid, bar))
    else:
        pix = fid = np.zeros(0, np.int64)
        dep, bar = np.zeros(0), np.zeros((0, 3))
    order = np.lexsort((-dep, pix))  # per pixel, nearest (largest z towards viewer) first
    first = order[np.r_[True, pix[order][1:] != pix[order][:-1]]] if len(order) else order
    pix, fid, bar = pix[first], fid[first], bar[first]

    # two-sided Lambert on interpolated, area-weighted vertex normals (face normals where the
    # vertex normals cancel, at a fold or a flipped face)
    vn = np.zeros_like(verts)
    for c in range(3):
        np.add.at(vn, faces[:, c], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    n = np.einsum("pk,pkd->pd", bar, vn[faces[fid]])
    nn = np.linalg.norm(n, axis=1)
    weak = nn < 1e-3
    n[weak] = fn[fid[weak]]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    light = np.abs(n @ towards)
    hit = np.zeros(H * W, np.float32)
    hit[pix] = 1.0
    coverage = hit.reshape(H // ss, ss, W // ss, ss).mean(axis=(1, 3))
    return Raster((H, W), coverage, ss, pix, fid, bar, 0.35 + 0.65 * light, box)


def raster_image(raster: Raster, values, faces, norm, cmap) -> np.ndarray:
    """(height, width, 3) RGB in [0, 1] on white: ``values`` per vertex (interpolated) or per
    face (flat) through ``norm`` and ``cmap``, shaded, averaged over the supersamples."""
    values = np.asarray(values, dtype=float)
    faces = np.asarray(faces)
    lut = np.asarray(cmap(np.linspace(0.0, 1.0, 256)))[:, :3].astype(np.float32)

    def colours(x):  # through a 256-entry table: the figure's colour bars have no finer steps
        u = np.nan_to_num(np.asarray(norm(x), dtype=float), nan=0.0)
        return lut[np.clip((u * 255 + 0.5).astype(np.int64), 0, 255)]

    if values.shape[-1] == len(faces):  # per face (as face_values reads it): flat
        rgb = colours(values)[raster.face]
    else:  # per vertex: interpolated
        rgb = colours(np.einsum("pk,pk->p", raster.bary, values[faces[raster.face]]))
    rgb = rgb * raster.shade[:, None].astype(np.float32)
    H, W = raster.shape
    img = np.ones((H * W, 3), dtype=np.float32)
    img[raster.pixels] = rgb
    img = img.reshape(H, W, 3)
    s = raster.ss
    out = img[0::s, 0::s].copy()
    for i in range(s):
        for j in range(s):
            if i or j:
                out += img[i::s, j::s]
    return out / (s * s)


def draw_surface(ax, verts, faces, values, norm, cmap, basis, ss: int = 2):
    """Draw one shaded, coloured surface into a matplotlib axes (aspect equal, no frame), as an
    image the axes' size in pixels."""
    fig = ax.figure
    bb = ax.get_position()
    w_in, h_in = fig.get_size_inches()
    width = max(int(round(bb.width * w_in * fig.dpi)), 8)
    height = max(int(round(bb.height * h_in * fig.dpi)), 8)
    raster = rasterize(verts, faces, basis, width, height, ss)
    _show(ax, raster_image(raster, values, faces, norm, cmap), raster.box)


def _show(ax, img, box):
    ax.imshow(img, extent=box, origin="upper", interpolation="nearest", aspect="auto")
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.axis("off")


# ---------------------------------------------------------------------------- figure
def column_times(grids: list[np.ndarray], n_panels: int, times=None):
    """(column t, per-row indices): ``n_panels`` time scales log-spaced over the range every
    grid covers (or the given ``times``), each snapped to the first grid; every row takes its
    grid's nearest time scale (in log t) to its column's."""
    ref = np.asarray(grids[0], dtype=float)
    if times is None:
        lo = max(float(np.min(g)) for g in grids)
        hi = min(float(np.max(g)) for g in grids)
        inside = np.flatnonzero((ref >= lo * (1 - 1e-9)) & (ref <= hi * (1 + 1e-9)))
        if len(inside) == 0:
            inside = np.arange(len(ref))
        picked = inside[pick_times(ref[inside], n_panels)]
        _, first = np.unique(picked, return_index=True)
        col_t = ref[picked[np.sort(first)]]
    else:
        col_t = np.asarray(times, dtype=float).ravel()
    idx = [np.abs(np.log(np.asarray(g, float))[None, :] - np.log(col_t)[:, None]).argmin(axis=1)
           for g in grids]
    return col_t, idx


def _limits(vals: np.ndarray) -> tuple[float, float]:
    """1st and 99th percentiles, widened around their middle when they coincide (a constant
    field shows as one colour, not as round-off)."""
    lo, hi = (float(x) for x in np.percentile(vals, [1, 99]))
    mid = 0.5 * (lo + hi)
    if not hi - lo > 1e-6 * abs(mid):
        lo, hi = mid - 1e-3 * abs(mid) - 1e-300, mid + 1e-3 * abs(mid) + 1e-300
    return lo, hi


def _row_data(result: dict, key: str) -> np.ndarray:
    if key == "hks":
        return np.asarray(result["hks_scaled"])
    face = f"ghks_{key}_normalized"  # or its vertex average, in a per-vertex file
    return np.asarray(result[face] if face in result else result[f"ghks_{key}_vertex"])


def render(
    result: dict,
    path: str | os.PathLike,
    rows: tuple[str, ...] = ("trace", "det", "hks"),
    n_panels: int = 5,
    times: np.ndarray | None = None,
    scale: str = "row",
    azimuth: float | None = None,
    elevation: float = 15.0,
    title: str | None = None,
    dpi: int = 110,
    up: str = "auto",
) -> dict:
    """Write a PNG: one row per signature in ``rows`` (GHKS invariants normalized by
    ∫ tr K1, then ``"hks"`` scaled by the heat trace), one column per time scale.

    ``result`` is what :func:`jghks.compute_signatures` returns (or a loaded ``.npz``). The
    columns' time scales are log-spaced over the range both grids cover (``ts`` for the GHKS,
    ``hks_ts`` for the HKS) or the given ``times``; every row shows its grid's nearest time
    scale, the column title says the column's (a panel notes its own where it differs by more
    than 1 %).

    ``scale="row"`` (default, the paper's) puts every panel of a row on one colour scale with
    one colour bar; ``"figure"`` one scale for every panel (meaningful for rows of the same
    units: trace, smaller, larger); ``"panel"`` one per panel, but never narrower than 1 % of
    its row's range, so that a field constant to 1 % of the row stays one colour; ``"auto"``
    shares a row's scale unless its panels' ranges differ by more than 10x (det K1 / ∫ tr K1
    decays much faster in t than the others), and then scales per panel. Limits are the 1st
    and 99th percentiles, so that a few extreme faces do not wash out the rest.

    ``up`` is the world axis drawn up (``"x"``, ``"y"``, ``"z"``) or ``"auto"``
    (:func:`up_axis`). Returns the layout: ``up`` (the axis drawn up), ``column_t`` (the
    columns' t), ``row_t`` (each row's own t per column), ``limits[r][c]`` (each panel's colour
    limits), ``titles[r][c]`` (each panel's title), ``panels`` ((row, column, top, left,
    height, width) in pixels of the PNG), ``colorbars`` (their count), ``size`` (the PNG's
    height, width).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.ticker import FormatStrFormatter

    if scale not in SCALES:
        raise ValueError(f"scale: one of {', '.join(SCALES)}, got {scale!r}")
    verts, faces = np.asarray(result["verts"], float), np.asarray(result["faces"])
    hks_ts = np.asarray(result.get("hks_ts", result.get("ts")))  # the HKS's own grid
    ts = np.asarray(result.get("ts", hks_ts))
    grids = [hks_ts if key == "hks" else ts for key in rows]
    order = sorted(range(len(rows)), key=lambda r: rows[r] == "hks")  # a GHKS grid first
    col_t, idx_sorted = column_times([grids[r] for r in order], n_panels, times)
    idx = [None] * len(rows)
    for r, i in zip(order, idx_sorted):
        idx[r] = i
    up_name = up_axis(verts) if up == "auto" else up
    basis = view_basis(verts, azimuth, elevation, up=up_name)
    cmap = matplotlib.colormaps["RdYlBu_r"]

    # colour limits
    vals = [_row_data(result, key)[idx[r]] for r, key in enumerate(rows)]
    row_lim = [_limits(v) for v in vals]
    n_r, n_c = len(rows), len(col_t)
    limits, per_panel = [], []
    for r in range(n_r):
        panel_lim = [_limits(v) for v in vals[r]]
        spans = np.array([hi - lo for lo, hi in panel_lim])
        split = scale == "panel" or (
            scale == "auto" and spans.max() > 10 * max(spans.min(), 1e-300))
        if split:
            floor = 0.01 * (row_lim[r][1] - row_lim[r][0])
            lims = []
            for lo, hi in panel_lim:
                if hi - lo < floor:
                    mid = 0.5 * (lo + hi)
                    lo, hi = mid - floor / 2, mid + floor / 2
                lims.append((lo, hi))
        else:
            lims = [row_lim[r]] * n_c
        limits.append(lims)
        per_panel.append(split)
    if scale == "figure":
        lo, hi = _limits(np.concatenate([v.ravel() for v in vals]))
        limits = [[(lo, hi)] * n_c for _ in range(n_r)]

    # layout, in inches: [label | panel (bar) panel (bar) ... | bar]
    extent = np.ptp(verts @ np.stack(basis[:2], axis=1), axis=0)
    aspect = min(max(extent[1] / max(extent[0], 1e-12), 0.5), 1.6)
    pw = 2.4
    ph = pw * aspect
    lab, gap, cb_w, cb_room = 0.45, 0.08, 0.11, 0.95
    head, top = 0.28, (0.45 if title else 0.1)
    slot = pw + (cb_w + cb_room if any(per_panel) else gap)
    fig_w = lab + n_c * slot + (0.0 if any(per_panel) else cb_w + cb_room)
    fig_h = top + n_r * (head + ph) + 0.1
    fig = plt.figure(figsize=(fig_w, fig_h), dpi=dpi)
    pw_px, ph_px = int(round(pw * dpi)), int(round(ph * dpi))
    raster = rasterize(verts, faces, basis, pw_px, ph_px)
    pictures = []  # (top, left, RGB): pasted into the drawn figure, no matplotlib artist
    row_t, titles, panels, bars = [], [], [], 0
    for r, key in enumerate(rows):
        y = fig_h - top - head - r * (head + ph) - ph  # panel bottom, inches from below
        t_here = grids[r][idx[r]]
        row_t.append(t_here)
        titles.append([f"t = {t:.3g}" for t in col_t])
        for c in range(n_c):
            x = lab + c * slot
            lo, hi = limits[r][c]
            norm = Normalize(lo, hi, clip=True)
            pictures.append((r, c, y + ph, x, raster_image(raster, vals[r][c], faces, norm, cmap)))
            fig.text((x + pw / 2) / fig_w, (y + ph + 0.05) / fig_h, titles[r][c],
                     ha="center", va="bottom", fontsize=9)
            if abs(t_here[c] / col_t[c] - 1) > 0.01:
                fig.text((x + pw) / fig_w, y / fig_h, f"(here t = {t_here[c]:.3g})",
                         ha="right", va="bottom", fontsize=7, color="0.35")
            if per_panel[r] or c == n_c - 1:
                cx = x + pw + (0.02 if per_panel[r] else gap)
                cax = fig.add_axes((cx / fig_w, (y + 0.1 * ph) / fig_h, cb_w / fig_w,
                                    0.8 * ph / fig_h))
                sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
                # enough significant digits to tell the ticks apart, no offset text
                digits = 3 + max(0, int(np.ceil(np.log10(max(abs(lo), abs(hi)) / (hi - lo)))))
                cb = fig.colorbar(sm, cax=cax, format=FormatStrFormatter(f"%.{min(digits, 9)}g"))
                cb.ax.tick_params(labelsize=7)
                bars += 1
                if c == n_c - 1:
                    cb.set_label(UNITS.get(key, ""), fontsize=8, labelpad=2)
        fig.text(0.3 / fig_w, (y + 0.5 * ph) / fig_h, LABELS.get(key, key), rotation=90,
                 ha="center", va="center", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11, y=1 - 0.12 / fig_h, va="top")
    from PIL import Image  # matplotlib's own dependency

    try:
        fig.canvas.draw()  # titles, labels, colour bars
        page = np.array(fig.canvas.buffer_rgba())[..., :3]
    finally:
        plt.close(fig)
    cover = raster.coverage[..., None]
    for r, c, top_in, left_in, img in pictures:  # over the white page where the surface is
        i0 = max(page.shape[0] - int(round(top_in * dpi)), 0)
        j0 = int(round(left_in * dpi))
        panels.append((r, c, i0, j0, ph_px, pw_px))
        region = page[i0:i0 + ph_px, j0:j0 + pw_px]
        h, w = region.shape[:2]
        mixed = cover[:h, :w] * img[:h, :w] * 255 + (1 - cover[:h, :w]) * region
        region[...] = np.rint(mixed).astype(np.uint8)
    tmp, commit, discard = atomic_path(path, suffix=".png", clean_stale=True)
    try:
        Image.fromarray(page).save(tmp, format="PNG", compress_level=3,
                                   dpi=(dpi, dpi))
        commit()
    finally:
        discard()
    return {"up": up_name, "column_t": col_t, "row_t": row_t, "limits": limits,
            "titles": titles, "panels": panels, "colorbars": bars, "size": page.shape[:2]}
