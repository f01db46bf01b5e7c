"""Which 0-form star should hodge0='auto' mean? Accuracy of the Delta0 and Delta1 spectra
against the closed forms (docs/method.md §10) for each star, and how often the paper's
circumcentric star is non-positive on the shared meshes.

    python experiments/hodge0_choice.py --data ../shared/meshes --out experiments/out

Prints two markdown tables and writes them to OUT/hodge0_choice/hodge0_choice.md.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

import jghks
import jghks.mesh.shapes as shapes

STARS = ("dec", "mixed", "barycentric")


def sphere_exact(k):
    ls = np.arange(0, 40)
    return np.repeat(ls * (ls + 1.0), 2 * ls + 1)[:k]


def square_exact(k, size=1.0):
    m = np.arange(0, 40)
    vals = np.sort((np.pi / size) ** 2 * (m[:, None] ** 2 + m[None, :] ** 2).ravel())
    return vals[:k]


def errors(mesh, exact0, exact1, k):
    """Median and max relative error of the nonzero eigenvalues, Delta0 and Delta1 (the
    Delta1 spectrum of a simply connected surface is the nonzero Delta0 spectrum twice over,
    exact and co-exact, on a sphere; on the square with absolute bc the co-exact part is the
    Dirichlet spectrum: only Delta0 is compared there)."""
    rows = {}
    for star in STARS:
        try:
            s0 = jghks.spectrum0(mesh, k, hodge0=star)
        except ValueError as exc:
            rows[star] = f"refused ({str(exc).split(';')[0][-40:]})"
            continue
        e0 = np.abs(s0.evals[1:] - exact0[1:k]) / exact0[1:k]
        cell = f"{np.median(e0):.2e} / {e0.max():.2e}"
        if exact1 is not None:
            s1 = jghks.spectrum1(mesh, k, hodge0=star)
            e1 = np.abs(s1.evals - exact1[:k]) / exact1[:k]
            cell += f" ; {np.median(e1):.2e} / {e1.max():.2e}"
        rows[star] = cell
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, default=Path("../shared/meshes"))
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    ap.add_argument("-k", type=int, default=50)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    k = args.k
    lines = ["| mesh | " + " | ".join(STARS) + " |", "|---|" + "---|" * len(STARS)]
    cases = [(f"icosphere{s}", shapes.icosphere(s), sphere_exact(k), np.repeat(
        sphere_exact(k + 1)[1:], 2)[:k]) for s in (3, 4)]
    cases += [(f"square{n} jitter {j}", shapes.square(n, jitter=j, seed=1), square_exact(k), None)
              for n, j in ((41, 0.0), (41, 0.2), (41, 0.35))]
    for name, mesh, ex0, ex1 in cases:
        r = errors(mesh, ex0, ex1, k)
        lines.append(f"| {name} | " + " | ".join(r[s] for s in STARS) + " |")
    table1 = "\n".join(lines)
    print("Relative eigenvalue error, median / max over the first", k,
          "(Delta0 ; Delta1 on spheres)\n")
    print(table1)
    rows = ["| folder | meshes | circumcentric star0 <= 0 somewhere | vertices affected (median) |",
            "|---|---:|---:|---:|"]
    for folder in sorted(p for p in args.data.iterdir() if p.is_dir()):
        files = sorted(f for f in folder.rglob("*") if f.suffix.lower() in (".obj", ".off",
                                                                            ".ply", ".stl"))
        n_bad, counts = 0, []
        for f in files:
            try:
                mesh = jghks.load_mesh(f)
            except ValueError:
                continue
            bad = int(np.sum(jghks.dual_areas(mesh, "dec") <= 0))
            n_bad += bad > 0
            counts.append(bad)
        if counts:
            rows.append(f"| {folder.name} | {len(counts)} | {n_bad} | "
                        f"{int(np.median([c for c in counts if c] or [0]))} |")
    table2 = "\n".join(rows)
    print("\nThe paper's star on the shared meshes (loadable ones, as they are)\n")
    print(table2)
    out = args.out / "hodge0_choice"
    out.mkdir(parents=True, exist_ok=True)
    (out / "hodge0_choice.md").write_text(table1 + "\n\n" + table2 + "\n")


if __name__ == "__main__":
    main()
