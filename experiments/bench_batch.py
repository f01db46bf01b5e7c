"""Throughput of `jghks batch`: meshes per minute with 1 and 2 workers, local processes and a
Dask LocalCluster (worker processes on loopback), on a subset of TOSCA poses.

Every configuration computes the same meshes into a fresh store (spectra of Delta0 and Delta1,
HKS and GHKS, entries written to disk), and its numbers are checked against the first
configuration's. Wall time includes starting the worker processes (they import JAX) but not
starting the Dask cluster, which is reported on its own. A second run over the finished store
(everything skipped by the cache) is timed too.

Prints a markdown table and writes OUT/bench_batch/bench_batch.{md,json}.

    python experiments/bench_batch.py --data ../shared/meshes --out experiments/out [-n 8] [-k 50]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import jax
import numpy as np
from _machine import cpu_model  # experiments/ is on sys.path when run as a script

import jghks
from jghks.cli.workers import XLA_ONE_THREAD

COMPARED = ("evals1", "hks", "ghks_trace_normalized", "ghks_det_vertex")


def pick_meshes(folder: Path, n: int) -> list[Path]:
    """n meshes spread over the sorted list (several classes, not n poses of the cat)."""
    files = sorted(folder.glob("*.off"))
    if len(files) < n:
        raise SystemExit(f"{folder}: {len(files)} meshes, fewer than -n {n}")
    return [files[round(i * (len(files) - 1) / max(n - 1, 1))] for i in range(n)]


def run_config(label, meshes, store, opts, workers, dask_workers):
    shutil.rmtree(store, ignore_errors=True)
    cluster, startup = None, 0.0
    if dask_workers:
        from distributed import LocalCluster

        t = time.perf_counter()
        # nannies set OMP/MKL/OPENBLAS_NUM_THREADS=1 by default; XLA's flag is ours to pass
        cluster = LocalCluster(n_workers=dask_workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, env={"XLA_FLAGS": XLA_ONE_THREAD})
        startup = time.perf_counter() - t
    try:
        t = time.perf_counter()
        report = jghks.run_batch(meshes, store, workers=workers, progress=False,
                                 scheduler=cluster.scheduler_address if cluster else None, **opts)
        wall = time.perf_counter() - t
        t = time.perf_counter()
        again = jghks.run_batch(meshes, store, workers=workers, progress=False,
                                scheduler=cluster.scheduler_address if cluster else None, **opts)
        rerun = time.perf_counter() - t
    finally:
        if cluster is not None:
            cluster.close()
    if report.failed or len(again.skipped) != len(meshes):
        raise SystemExit(f"{label}: failed {report.failed}, re-run skipped {len(again.skipped)}")
    per_mesh = [r["seconds"] for r in jghks.list_signatures(store).values()]
    return {"config": label, "workers": workers or dask_workers,
            "scheduler": "dask LocalCluster" if dask_workers else "local processes",
            "meshes": len(report.done), "wall_s": wall, "meshes_per_min": 60 * len(meshes) / wall,
            "median_mesh_s": float(np.median(per_mesh)), "cluster_start_s": startup,
            "rerun_s": rerun}


def max_rel_diff(store_a: Path, store_b: Path, names) -> float:
    worst = 0.0
    for name in names:
        a = jghks.load_signatures(store_a, name, keys=COMPARED)
        b = jghks.load_signatures(store_b, name, keys=COMPARED)
        for key in COMPARED:
            worst = max(worst, float(np.abs(a[key] - b[key]).max() / np.abs(a[key]).max()))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default="../shared/meshes")
    ap.add_argument("--out", default="experiments/out")
    ap.add_argument("-n", type=int, default=8, help="meshes (default 8)")
    ap.add_argument("-k", type=int, default=50, help="eigenpairs (default 50)")
    ap.add_argument("--times", type=int, default=100, help="time scales (default 100)")
    args = ap.parse_args()
    meshes = pick_meshes(Path(args.data) / "poses" / "tosca", args.n)
    out = Path(args.out) / "bench_batch"
    out.mkdir(parents=True, exist_ok=True)
    opts = {"k": args.k, "n_times": args.times}
    sizes = [jghks.load_mesh(m).n_verts for m in meshes]
    configs = [("local, 1 worker", 1, 0), ("local, 2 workers", 2, 0),
               ("Dask LocalCluster, 1 worker", 0, 1), ("Dask LocalCluster, 2 workers", 0, 2)]
    rows, ref = [], None
    for label, workers, dask_workers in configs:
        store = out / "stores" / label.replace(" ", "_").replace(",", "")
        print(f"{label} ...", file=sys.stderr, flush=True)
        row = run_config(label, meshes, store, opts, workers, dask_workers)
        names = [m.stem for m in meshes]
        row["max_rel_diff_vs_first"] = 0.0 if ref is None else max_rel_diff(ref, store, names)
        if ref is None:
            ref = store
        else:
            shutil.rmtree(store)
        rows.append(row)
        print(f"  {row['meshes_per_min']:.1f} meshes/min", file=sys.stderr, flush=True)
    shutil.rmtree(out / "stores")

    machine = (f"{platform.node()}: {cpu_model()}, {os.cpu_count()} cores, Python "
               f"{platform.python_version()}, jax {jax.__version__}")
    head = (f"{len(meshes)} TOSCA poses ({', '.join(m.stem for m in meshes)}; "
            f"{min(sizes)}-{max(sizes)} vertices), k={args.k}, {args.times} time scales, "
            f"1 BLAS/XLA thread per worker. Machine: {machine}. "
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC. The machine is shared with other "
            "jobs, so the timings are noisy (one run each).")
    lines = [head, "",
             "| configuration | meshes/min | wall (s) | median per mesh (s) | cluster start (s) "
             "| re-run, all cached (s) | max rel. diff vs first |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['meshes_per_min']:.1f} | {r['wall_s']:.1f} | "
                     f"{r['median_mesh_s']:.1f} | {r['cluster_start_s']:.1f} | {r['rerun_s']:.2f} "
                     f"| {r['max_rel_diff_vs_first']:.1e} |")
    table = "\n".join(lines)
    print(table)
    (out / "bench_batch.md").write_text(table + "\n")
    (out / "bench_batch.json").write_text(json.dumps(
        {"machine": machine, "meshes": [str(m) for m in meshes], "n_verts": sizes,
         "options": opts, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
