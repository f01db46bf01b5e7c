"""The numbers behind the eigensolver changes of issue 14, in one run:

1. dense against sparse time for small pencils (where DENSE_MAX = 400 comes from);
2. inertia-count factorizations of the split search on 12 identical spheres (0.1: 46);
3. 1000 disjoint triangles, k = 5 (0.1: 14 minutes for the Delta0 part);
4. Delta1 on icosphere5, k = 100, against plain eigsh, alternating, two runs each (certified
   pairs: the share of the matrix-free residual check).

    python experiments/solver_defects.py --out experiments/out

Prints three markdown tables and writes them to OUT/solver_defects/solver_defects.md.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import numpy as np

import jghks

import jghks.mesh.shapes as shapes
from jghks.spectra import inertia

from _machine import write_report  # experiments/ is on sys.path when run as a script


def median_time(f, repeats=3):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def crossover():
    rows = ["| operator | n | k | dense s | sparse s | dense / sparse |",
            "|---|---:|---:|---:|---:|---:|"]
    for side in (8, 11, 14, 18, 22):
        m = shapes.square(side, jitter=0.2, seed=1)
        pencils = {"Delta1": jghks.laplacian1(m), "Delta0": jghks.laplacian0(m)}
        for k in (10, 40):
            for op, (K, M) in pencils.items():
                n = K.shape[0]
                if k + max(8, k // 10) + 24 >= n - 1:
                    continue
                d = median_time(lambda: jghks.eigenpairs(K, M, k, solver=jghks.Dense()))
                if op == "Delta1":
                    s = median_time(lambda: jghks.spectrum1(m, k, method="exact-sequence"))
                else:
                    s = median_time(lambda: jghks.eigenpairs(K, M, k, solver=jghks.ShiftInvert()))
                rows.append(f"| {op} | {n} | {k} | {d:.4f} | {s:.4f} | {d / s:.2f} |")
    return "\n".join(rows)


def identical_spheres(n, subdivisions):
    s = shapes.icosphere(subdivisions)
    verts = np.concatenate([s.verts + [3.0 * i, 0, 0] for i in range(n)])
    faces = np.concatenate([s.faces + i * s.n_verts for i in range(n)])
    return jghks.Mesh.from_arrays(verts, faces, name=f"{n} x icosphere{subdivisions}")


def split_search():
    calls = []
    real = inertia.count_below

    def counting(K, M, tau):
        calls.append(tau)
        return real(K, M, tau)

    inertia.count_below = counting
    rows = ["| mesh | k | count factorizations | seconds |", "|---|---:|---:|---:|"]
    # (the 12 spheres are now 12 components solved apart: each has its own, smaller, search)
    try:
        cases = [(identical_spheres(12, sub), k) for sub, k in ((2, 20), (2, 40), (3, 40))]
        cases += [(shapes.icosphere(4), 40), (shapes.icosphere(5), 100)]
        for mesh, k in cases:
            calls.clear()
            t = time.perf_counter()
            jghks.spectrum1(mesh, k)
            rows.append(f"| {mesh.name} | {k} | {len(calls)} | {time.perf_counter() - t:.2f} |")
    finally:
        inertia.count_below = real
    return "\n".join(rows)


def many_components():
    rng = np.random.default_rng(0)
    n = 1000
    verts = np.concatenate([rng.standard_normal((3, 3)) * 0.3 + [3.0 * i, 0, 0]
                            for i in range(n)])
    mesh = jghks.Mesh.from_arrays(verts, np.arange(3 * n).reshape(n, 3), name="1000 triangles")
    rows = ["| call (k = 5) | seconds |", "|---|---:|"]
    for name, f in (("spectrum0", lambda: jghks.spectrum0(mesh, 5)),
                    ("spectrum1", lambda: jghks.spectrum1(mesh, 5)),
                    ("spectra01", lambda: jghks.spectra01(mesh, 5, 5))):
        rows.append(f"| {name} | {median_time(f, 1):.2f} |")
    return "\n".join(rows)


def delta1_speed():
    from jghks.spectra import delta1

    mesh = shapes.icosphere(5)
    rows = ["| run | eigsh s | spectrum1 s | speed-up | residual check s |",
            "|---:|---:|---:|---:|---:|"]
    for run in (1, 2):
        base = median_time(lambda: jghks.eigenpairs(*jghks.laplacian1(mesh), 100,
                                                    solver=jghks.PlainEigsh()), 1)
        t = time.perf_counter()
        spec = jghks.spectrum1(mesh, 100)
        ours = time.perf_counter() - t
        t = time.perf_counter()
        delta1.certify_delta1(jghks.laplacian1(mesh), spec.evals, spec.evecs, jghks.SolveRecord())
        check = time.perf_counter() - t
        rows.append(f"| {run} | {base:.2f} | {ours:.2f} | {base / ours:.1f}x | {check:.3f} |")
    return "\n".join(rows)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    parts = [("Dense against sparse (median of 3)", crossover()),
             ("Split search on identical spheres (Delta1)", split_search()),
             ("Many components", many_components()),
             ("Delta1 against plain eigsh (icosphere5, k = 100)", delta1_speed())]
    text = "\n\n".join(f"### {title}\n\n{table}" for title, table in parts)
    write_report(args.out, "solver_defects", text)


if __name__ == "__main__":
    main()
