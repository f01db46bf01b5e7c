"""Geodesic distances against exact ones (issue 17 item 4).

For each mesh, five random source vertices (seed 0); the exact distance field from each by the
MMP algorithm (pygeodesic's ``PyGeodesicAlgorithmExact``), and the error of each method of
:mod:`jghks.geodesics.methods`: mean and largest |d - exact| over the vertices, divided by the
largest exact distance (scale-free), averaged over the sources. Prints the table and writes
OUT/geodesics_accuracy.md.

    python experiments/geodesics_accuracy.py [--data ../shared/meshes] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import jghks  # noqa: E402
from jghks.geodesics import Heat, Potpourri3D  # noqa: E402

MESHES = ("closed/sphere.obj", "closed/spot_low_resolution.obj", "poses/tosca/cat0.off",
          "boundary/face.obj", "boundary/camelhead.off")
METHODS = {"Heat() (t = 10 h^2, default without potpourri3d)": Heat(),
           "Heat(t_factor=1) (the paper's t = h^2)": Heat(1.0),
           "Potpourri3D() (default where installed)": Potpourri3D()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "meshes")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results")
    ap.add_argument("--sources", type=int, default=5)
    args = ap.parse_args()
    from pygeodesic import geodesic

    rows = []
    for name in MESHES:
        mesh = jghks.load_mesh(args.data / name)
        sources = np.random.default_rng(0).choice(mesh.n_verts, args.sources, replace=False)
        exact = geodesic.PyGeodesicAlgorithmExact(mesh.verts, mesh.faces)
        fields = [exact.geodesicDistances(np.array([s]), None)[0] for s in sources]
        for label, method in METHODS.items():
            solver = method.solver(mesh)
            mean, worst = [], []
            for s, truth in zip(sources, fields):
                err = np.abs(solver.distance([s]) - truth) / truth.max()
                mean.append(err.mean())
                worst.append(err.max())
            rows.append((name, mesh.n_verts, label, np.mean(mean), np.mean(worst)))
            print(rows[-1], flush=True)
    lines = ["# Geodesic distances against exact (MMP) geodesics", "",
             f"{args.sources} random sources per mesh (seed 0); errors divided by the largest "
             "exact distance, averaged over the sources.", "",
             "| mesh | vertices | method | mean error | largest error |", "|---|---|---|---|---|"]
    lines += [f"| {n} | {v} | {lab} | {m:.4f} | {w:.4f} |" for n, v, lab, m, w in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "geodesics_accuracy.md").write_text(text)


if __name__ == "__main__":
    main()
