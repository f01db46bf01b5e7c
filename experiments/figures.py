"""Figures 2-6 of the paper in its layout: surfaces coloured blue (small) -> red (large), one
column per time scale (increasing t), one colour scale per row; GHKS invariants divided by
∫ tr K1(t) and the HKS by its heat trace (the paper's section 6 normalization).

Stand-ins for the paper's meshes (not freely available), from ``--data``:

- Fig. 2 (tr K1 and HKS, closed genus 0; paper: mandible): ``closed/spot.obj``
- Fig. 3 (the same, genus > 0; paper: trim-star): ``closed/fertility.off`` (genus 4) and
  ``closed/bob_tri.obj`` (genus 1, as fig3b)
- Fig. 4 (tr K1 on poses of one shape; paper: armadillo): ``poses/tosca/cat{0,2,3,6}.off``;
  here the colour scale is shared by each *column* (one t, all poses), so poses can be compared
- Fig. 5 (square: smaller, larger eigenvalue, trace, det, HKS): a generated 64 x 64 square
- Fig. 6 (bust with boundary: trace, det, HKS; paper: Caesar): ``boundary/demosthenes-low-res.obj``

k = 100 eigenpairs, the time scales of Sun et al. on the Delta1 spectrum (shared by both
signatures), 5 of the 100 shown. det K1 is drawn divided by (∫ tr K1)² (not ∫ tr K1): the
square makes it independent of t in the same way as the other rows (K1 -> c K1 leaves it
unchanged), where det / ∫ tr K1 changes by orders of magnitude along a row and a shared colour
scale would be saturated. Colour limits are the 1st and 99th percentiles of the whole row; the
script prints, and writes to figures.json, the fraction of faces outside them in each panel.

    python experiments/figures.py --data ../shared/meshes --out experiments/out [--only fig5]

Writes OUT/figures/fig*.png and figures.json.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from jghks.cli import render as jfig
from jghks.files.contents import pick_times

LABELS = {
    "smaller": "λmin(K1) / ∫tr K1",
    "larger": "λmax(K1) / ∫tr K1",
    "trace": "tr K1 / ∫tr K1",
    "det": "det K1 / (∫tr K1)²",
    "hks": "HKS / heat trace",
}

# name -> meshes, rows, camera (azimuth, elevation), z_up (rotate z-up files to y-up for the view)
FIGURES = {
    "fig2": dict(meshes=["closed/spot.obj"], rows=("trace", "hks"), azimuth=60, elevation=15,
                 title="Fig. 2: closed genus 0 (spot, stand-in for the mandible)"),
    "fig3": dict(meshes=["closed/fertility.off"], rows=("trace", "hks"), azimuth=None,
                 elevation=15, title="Fig. 3: closed genus 4 (fertility, stand-in for trim-star)"),
    "fig3b": dict(meshes=["closed/bob_tri.obj"], rows=("trace", "hks"), azimuth=None,
                  elevation=35, title="Fig. 3 (second mesh): closed genus 1 (bob)"),
    "fig4": dict(meshes=[f"poses/tosca/cat{i}.off" for i in (0, 2, 3, 6)], rows=("trace",),
                 azimuth=None, elevation=10, z_up=True,
                 title="Fig. 4: tr K1 / ∫tr K1 on four poses of the TOSCA cat (colour scale per "
                       "column)"),
    "fig5": dict(meshes=["square64"], rows=("smaller", "larger", "trace", "det", "hks"),
                 azimuth=0, elevation=0, dpi=60, title="Fig. 5: the 64 x 64 square"),
    "fig6": dict(meshes=["boundary/demosthenes-low-res.obj"], rows=("trace", "det", "hks"),
                 azimuth=0, elevation=10,
                 title="Fig. 6: bust with boundary (Demosthenes, stand-in for Caesar)"),
}


def load(name: str, data: Path):
    import jghks
    import jghks.mesh.shapes as shapes

    if name.startswith("square"):
        return shapes.square(int(name[len("square"):]))
    return jghks.load_mesh(Path(data) / name)


def row_values(result: dict, key: str) -> np.ndarray:
    """(t, v or f) values of one row, normalized as drawn (see the module docstring)."""
    if key == "hks":
        return np.asarray(result["hks_scaled"])
    if key == "det":
        total = np.asarray(result["ghks_integrated_trace"])
        return np.asarray(result["ghks_det"]) / total[:, None] ** 2
    return np.asarray(result[f"ghks_{key}_normalized"])


def render_grid(path, panels, col_titles, row_labels, azimuth=None, elevation=15.0,
                title=None, share="row", dpi=80):
    """Draw ``panels[r][c] = (verts, faces, values per face or vertex)``; the colour limits are
    the 1st/99th percentiles over a row (``share="row"``) or a column (``"column"``). Returns the
    fraction of faces outside the limits for every panel (r, c)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    n_r, n_c = len(panels), len(panels[0])
    vals = [[jfig.face_values(np.asarray(v), f) for (_, f, v) in row] for row in panels]
    if share == "row":
        lims = [[np.percentile(np.concatenate(vals[r]), [1, 99])] * n_c for r in range(n_r)]
    elif share == "column":
        col = [np.percentile(np.concatenate([vals[r][c] for r in range(n_r)]), [1, 99])
               for c in range(n_c)]
        lims = [col for _ in range(n_r)]
    else:
        raise ValueError(share)
    v0 = panels[0][0][0]
    basis0 = jfig.view_basis(v0, azimuth, elevation)
    extent = np.ptp(v0 @ np.stack(basis0[:2], axis=1), axis=0)
    aspect = min(max(extent[1] / max(extent[0], 1e-12), 0.5), 1.6)
    w = 2.4
    fig, axes = plt.subplots(n_r, n_c, squeeze=False,
                             figsize=(w * n_c + 1.6, w * aspect * n_r + 0.9))
    cmap = matplotlib.colormaps["RdYlBu_r"]
    saturated = np.zeros((n_r, n_c))
    for r in range(n_r):
        for c in range(n_c):
            verts, faces, _ = panels[r][c]
            lo, hi = lims[r][c]
            if not hi - lo > 1e-9 * max(abs(lo), abs(hi)):
                mid = 0.5 * (lo + hi)
                lo, hi = mid - 1e-3 * abs(mid) - 1e-300, mid + 1e-3 * abs(mid) + 1e-300
            v = vals[r][c]
            saturated[r, c] = float(np.mean((v < lo) | (v > hi)))
            norm = Normalize(lo, hi, clip=True)
            ax = axes[r, c]
            jfig.draw_surface(ax, verts, faces, v, norm, cmap,
                             jfig.view_basis(verts, azimuth, elevation))
            if r == 0:
                ax.set_title(col_titles[c], fontsize=9)
            show_bar = (share == "row" and c == n_c - 1) or (share == "column" and r == n_r - 1)
            if show_bar:
                sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
                cb = fig.colorbar(sm, ax=ax, fraction=0.05, pad=0.02,
                                  orientation="vertical" if share == "row" else "horizontal",
                                  format="%.3g")
                cb.ax.tick_params(labelsize=6)
                if share == "column":  # horizontal bars under narrow panels: few ticks
                    from matplotlib.ticker import MaxNLocator

                    cb.locator = MaxNLocator(3)
                    cb.update_ticks()
        axes[r, 0].text(-0.06, 0.5, row_labels[r], transform=axes[r, 0].transAxes, rotation=90,
                        ha="right", va="center", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_size_inches()[1]))
    else:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    _shrink_png(path)
    return saturated


def _shrink_png(path) -> None:
    """Re-save with a 256-colour palette (the PNGs are small enough to commit, ~3-5x smaller)."""
    from PIL import Image

    with Image.open(path) as im:
        small = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    small.save(path, optimize=True)


def z_to_y_up(verts: np.ndarray) -> np.ndarray:
    """Rotate a z-up mesh (TOSCA) so that +z becomes +y, the viewer's up (a rigid motion)."""
    return np.stack([verts[:, 0], verts[:, 2], -verts[:, 1]], axis=1)


def make_figure(name: str, spec: dict, meshes: list, out: Path, k: int = 100, n_times: int = 100,
                n_panels: int = 5, dpi: int = 80, log=print) -> dict:
    """Compute the signatures on ``meshes`` (jghks Meshes, in the order of ``spec["meshes"]``)
    and draw the figure. Returns the time scales shown and the saturation per panel."""
    import jghks

    results = []
    ts = None
    for mesh in meshes:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
            # the paper's figures show the HKS and the GHKS at the same t: the shared grid
            res = jghks.compute_signatures(mesh, k=k, ts=ts, n_times=n_times,
                                             shared_times=True)
        if len(meshes) > 1:
            ts = res["ts"]  # poses: one set of time scales (the first pose's) for all
        results.append(res)
    ts = np.asarray(results[0]["ts"])
    cols = pick_times(ts, n_panels)
    col_titles = [f"t = {ts[i]:.3g}" for i in cols]
    panels, labels = [], []
    z_up = spec.get("z_up", False)
    if len(meshes) == 1:
        res = results[0]
        verts = z_to_y_up(res["verts"]) if z_up else res["verts"]
        for key in spec["rows"]:
            v = row_values(res, key)
            panels.append([(verts, res["faces"], v[i]) for i in cols])
            labels.append(LABELS[key])
        share = "row"
    else:
        key = spec["rows"][0]
        for mesh_name, res in zip(spec["meshes"], results):
            verts = z_to_y_up(res["verts"]) if z_up else res["verts"]
            v = row_values(res, key)
            panels.append([(verts, res["faces"], v[i]) for i in cols])
            labels.append(Path(mesh_name).stem)
        share = "column"
    path = out / f"{name}.png"
    sat = render_grid(path, panels, col_titles, labels, spec.get("azimuth"),
                      spec.get("elevation", 15.0), spec.get("title"), share, dpi)
    log(f"{name}: {path} ({path.stat().st_size / 1024:.0f} kB); faces outside the colour range "
        f"per panel (max {sat.max():.1%}):")
    for lab, row in zip(labels, sat):
        log(f"  {lab}: " + ", ".join(f"{x:.1%}" for x in row))
    return {"png": str(path), "ts_shown": [float(ts[i]) for i in cols], "rows": labels,
            "share": share, "saturated_fraction": sat.tolist(),
            "meshes": [json.loads(r["metadata"].item())["mesh"] for r in results],
            "pipeline_seconds": [json.loads(r["metadata"].item())["seconds"] for r in results]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/meshes"))
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    ap.add_argument("-k", type=int, default=100)
    ap.add_argument("--panels", type=int, default=5)
    ap.add_argument("--dpi", type=int, default=80)
    ap.add_argument("--only", default="", help="comma-separated figure names (default all)")
    args = ap.parse_args(argv)
    out = args.out / "figures"
    out.mkdir(parents=True, exist_ok=True)
    names = args.only.split(",") if args.only else list(FIGURES)
    report = {}
    for name in names:
        t = time.perf_counter()
        spec = FIGURES[name]
        meshes = [load(m, args.data) for m in spec["meshes"]]
        report[name] = make_figure(name, spec, meshes, out, k=args.k, n_panels=args.panels,
                                   dpi=spec.get("dpi", args.dpi))
        report[name]["seconds"] = time.perf_counter() - t
        print(f"  {name} took {report[name]['seconds']:.0f} s", flush=True)
    path = out / "figures.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    old.update(report)
    path.write_text(json.dumps(old, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
