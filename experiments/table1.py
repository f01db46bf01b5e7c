"""Table 1 of the paper: seconds for the 100 smallest eigenpairs of Delta1 and of Delta0.

The paper's meshes (mandible, trim-star, Caesar) are not freely available; the stand-ins are a
generated 64 x 64 square (the paper's own 4096-vertex square), ``closed/fertility.off`` (genus 4,
for the trim-star, also genus > 0), ``boundary/demosthenes-low-res.obj`` (a bust with boundary,
for Caesar) and ``boundary/camelhead.off`` (11.4k vertices with boundary, for the mandible).

Two methods per operator, each timed in a fresh process (imports excluded, assembly of the
matrices included), ``--repeats`` times, interleaved (default, baseline, default, ...):

- *jghks default*: ``spectrum0(mesh, k)`` and ``spectrum1(mesh, k)`` as a user calls them (for
  Delta1 the exact sequence, its Delta0 solve included: nothing reused);
- *scipy baseline*: the assembled pencil handed to plain ``scipy.sparse.linalg.eigsh`` in
  shift-invert mode (``eigenpairs(..., solver=jghks.PlainEigsh())``; for Delta1 the direct
  operator).

The paper's numbers are Matlab ``eigs`` on 2011 hardware; only the ratios Delta1 / Delta0 and
the order of magnitude are comparable.

    python experiments/table1.py --data ../shared/meshes --out experiments/out

Writes OUT/table1/{table1.md, table1.json}.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

#: (our mesh, the paper's model it stands in for, its vertices, paper Delta1 s, paper Delta0 s)
PAPER = {
    "square64": ("Square", 4096, 13.4, 3.4),
    "closed/fertility.off": ("Trim-star", 5192, 17.2, 7.6),
    "boundary/demosthenes-low-res.obj": ("Caesar", 4717, 15.0, 3.0),
    "boundary/camelhead.off": ("Mandible", 11495, 39.9, 8.9),
}
METHODS = ("jghks default", "scipy baseline")


def load(name: str, data: Path):
    import jghks
    import jghks.mesh.shapes as shapes

    if name.startswith("square"):
        return shapes.square(int(name[len("square"):]))
    return jghks.load_mesh(Path(data) / name)


def solve(mesh, problem: str, method: str, k: int) -> dict:
    """One timed solve (assembly included): seconds, eigenvalues, relative residual."""
    import jghks

    warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
    kind = jghks.operators.laplacians.resolve_hodge0(mesh, "auto")
    t = time.perf_counter()
    if problem == "delta0":
        if method == "scipy baseline":
            K, M = jghks.laplacian0(mesh, hodge0=kind)
            evals, X = jghks.eigenpairs(K, M, k, solver=jghks.PlainEigsh())
        else:
            spec = jghks.spectrum0(mesh, k, hodge0=kind)
            evals, X = spec.evals, spec.evecs
    elif problem == "delta1":
        if method == "scipy baseline":
            K, M = jghks.laplacian1(mesh, hodge0=kind)
            evals, X = jghks.eigenpairs(K, M, k, solver=jghks.PlainEigsh())
        else:
            spec = jghks.spectrum1(mesh, k, hodge0=kind)
            evals, X = spec.evals, spec.evecs
    else:
        raise ValueError(problem)
    seconds = time.perf_counter() - t
    K, M = (jghks.laplacian0(mesh, hodge0=kind) if problem == "delta0"
            else jghks.laplacian1(mesh, hodge0=kind))
    R = K @ X - (M @ X) * evals
    from scipy.sparse.linalg import norm as spnorm

    residual = float(np.max(np.linalg.norm(R, axis=0)
                            / (spnorm(K, 1) * np.linalg.norm(X, axis=0))))
    return {"seconds": seconds, "evals": np.asarray(evals), "residual": residual,
            "n_verts": mesh.n_verts, "n_edges": mesh.n_edges}


def _subprocess_runner(data: Path, tmp: str):
    def run(name, problem, method, k):
        out = os.path.join(tmp, "evals.npy")
        cmd = [sys.executable, __file__, "--worker", name, problem, method, str(k),
               "--data", str(data), "--evals-out", out]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"{name} {problem} {method}: {res.stderr[-2000:]}")
        row = json.loads(res.stdout.strip().splitlines()[-1])
        row["evals"] = np.load(out)
        return row
    return run


def table(meshes: dict, k: int = 100, repeats: int = 3, runner=None, log=print) -> list[dict]:
    """Median seconds per (mesh, problem, method). ``meshes`` maps a name to a Mesh (solved in
    this process) or, with a ``runner``, to anything the runner understands."""
    if runner is None:
        def runner(name, problem, method, k_):
            return solve(meshes[name], problem, method, k_)
    rows = []
    for name in meshes:
        for problem in ("delta1", "delta0"):
            runs = {m: [] for m in METHODS}
            for _ in range(repeats):
                for method in METHODS:  # interleaved, so a slow spell hits both
                    r = runner(name, problem, method, k)
                    runs[method].append(r)
                    log(f"  {name} {problem} {method}: {r['seconds']:.2f} s")
            base = runs["scipy baseline"][0]["evals"]
            for method in METHODS:
                rs = runs[method]
                ev = rs[0]["evals"]
                rows.append({
                    "mesh": name, "problem": problem, "method": method, "k": k,
                    "n_verts": rs[0]["n_verts"], "n_edges": rs[0]["n_edges"],
                    "median_s": float(np.median([r["seconds"] for r in rs])),
                    "all_s": [r["seconds"] for r in rs],
                    "max_residual": max(r["residual"] for r in rs),
                    "max_eval_diff_rel": float(np.max(np.abs(ev - base)) / np.max(base)),
                })
    return rows


def markdown(rows: list[dict], machine: str = "") -> str:
    med = {(r["mesh"], r["problem"], r["method"]): r for r in rows}
    names = list(dict.fromkeys(r["mesh"] for r in rows))
    lines = []
    if machine:
        lines += [f"Machine: {machine}", ""]
    k = rows[0]["k"]
    lines += [f"Seconds for {k} eigenpairs (median of {len(rows[0]['all_s'])} runs, each in a "
              "fresh process, assembly included). Paper: Matlab, 2011 hardware, its own meshes "
              "(our mesh stands in for the model named).", "",
              "| our mesh (paper's model) | vertices (paper's) | Δ1 jghks | Δ1 scipy | Δ1 paper | "
              "Δ0 jghks | Δ0 scipy | Δ0 paper | Δ1/Δ0 jghks | Δ1/Δ0 scipy | Δ1/Δ0 paper |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        a, b = med[(n, "delta1", "jghks default")], med[(n, "delta1", "scipy baseline")]
        c, d = med[(n, "delta0", "jghks default")], med[(n, "delta0", "scipy baseline")]
        model, pv, p1, p0 = PAPER.get(n, ("-", None, None, None))
        f = lambda x: "-" if x is None else f"{x:.1f}"  # noqa: E731
        lines.append(
            f"| {n} ({model}) | {a['n_verts']} ({pv or '-'}) | {a['median_s']:.2f} | "
            f"{b['median_s']:.2f} | {f(p1)} | {c['median_s']:.2f} | {d['median_s']:.2f} | "
            f"{f(p0)} | {a['median_s'] / c['median_s']:.1f} | {b['median_s'] / d['median_s']:.1f}"
            f" | {'-' if p1 is None else f'{p1 / p0:.1f}'} |")
    lines += ["", "Checks: largest residual ‖Kx − λMx‖ / (‖K‖₁ ‖x‖) and largest eigenvalue "
              "difference to the baseline relative to λ_max.", "",
              "| mesh | problem | method | runs s | max residual | max eval diff / λ_max |",
              "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['problem']} | {r['method']} | "
                     f"{', '.join(f'{s:.2f}' for s in r['all_s'])} | {r['max_residual']:.1e} | "
                     f"{r['max_eval_diff_rel']:.1e} |")
    return "\n".join(lines) + "\n"


def machine() -> str:
    import platform

    import scipy

    import jghks

    from _machine import cpu_model  # experiments/ is on sys.path when run as a script

    cpu = cpu_model()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}, {os.cpu_count()} cores (load average {load:.1f} over the last minute when "
            "this was written, this run included), "
            f"Python {platform.python_version()}, numpy {np.__version__}, scipy "
            f"{scipy.__version__}, jghks {jghks.__version__}; BLAS limited to 1 thread during "
            "solves (jghks default; the baseline runs inside the same limit)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/meshes"))
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    ap.add_argument("-k", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--meshes", default=",".join(PAPER))
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--evals-out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        import threadpoolctl

        name, problem, method, k = args.worker
        mesh = load(name, args.data)
        # the baseline under the same BLAS limit as jghks's solves
        with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
            r = solve(mesh, problem, method, int(k))
        np.save(args.evals_out, r.pop("evals"))
        print(json.dumps(r))
        return
    t0 = time.perf_counter()
    out = args.out / "table1"
    out.mkdir(parents=True, exist_ok=True)
    names = args.meshes.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        rows = table({n: n for n in names}, args.k, args.repeats,
                     runner=_subprocess_runner(args.data, tmp))
    md = markdown(rows, machine())
    print(md)
    (out / "table1.md").write_text(md)
    (out / "table1.json").write_text(json.dumps({"machine": machine(), "rows": rows,
                                                 "paper": PAPER}, indent=1))
    print(f"wrote {out}/table1.md and .json in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
