"""Eigensolver benchmark: jghks's solvers against plain scipy eigsh in shift-invert mode.

For each problem (Delta0, Delta1) and mesh, every method runs in a fresh subprocess (so that peak
memory is its own and one slow BLAS start cannot spoil the others), ``--repeats`` times. The table
gives the median wall time of the call (the baseline's matrix assembly included, as jghks's calls
assemble inside; imports and mesh loading excluded), the ratio to the
baseline's median, the largest residual ||A x - lam B x|| / (||A||_1 ||x||_2), the largest
eigenvalue difference to the baseline relative to the largest eigenvalue, and the peak resident
memory of the process (which includes about 0.3 GB of Python, numpy, scipy and JAX).

Delta0 also has two peer libraries, each optional (a row whose package is missing is skipped with
a note in the table): LaPy (``lapy.Solver(TriaMesh(v, f), lump=True, use_cholmod=...).eigs(k)``;
LaPy >= 1.7 takes CHOLMOD from cholespy, older ones from scikit-sparse) and pyFM (``pip install
pyfmaps``: ``pyFM.mesh.TriMesh(v, f).process(k, intrinsic=False)``). Timed for them: the
Solver construction (which assembles) plus ``eigs``, and ``process`` (which assembles); building
their mesh objects from the arrays is excluded, like jghks's mesh loading. They run under the
same BLAS limit of 1 thread. Both use the cotangent stiffness and the barycentric lumped mass
(area / 3), i.e. jghks ``hodge0="barycentric"``, not jghks's default ``"mixed"``: their
eigenvalues are compared with the row "jghks ..., hodge0=barycentric" (the column "compared
with" says which reference each row has), and their residuals are taken with jghks's
barycentric matrices (the same to 1e-15). The column "time / jghks default" is the row's median
over that of jghks's default row.

    python experiments/bench_eigensolvers.py --data ../shared/meshes --out experiments/out
    python experiments/bench_eigensolvers.py --problems delta0   # Delta0 only (with the peers)
    python experiments/bench_eigensolvers.py --scaling     # time and memory vs vertices and k

Writes OUT/bench_eigensolvers/{bench_eigensolvers.md, bench_eigensolvers.json}.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

#: The rows. A "solver" entry is the source of a jghks solver object (the options travel to the
#: worker process as JSON, which carries no objects; the worker evaluates it with ``jghks``).
METHODS = {
    "delta0": {
        "scipy eigsh shift-invert (baseline)": {"solver": "jghks.PlainEigsh()"},
        "jghks shift-invert, CHOLMOD, margin + count check (default)":
            {"solver": "jghks.ShiftInvert()"},
        "jghks shift-invert, SuperLU fallback, margin + count check":
            {"solver": "jghks.ShiftInvert(factorization='superlu')"},
        "jghks shift-invert, CHOLMOD, ARPACK driver, margin + count check":
            {"solver": "jghks.ShiftInvert(jghks.Arpack())"},
        "jghks shift-invert, CHOLMOD, no margin, no count check":
            {"solver": "jghks.ShiftInvert(margin=0, check_count=False)"},
        # the peers' mass matrix (barycentric lumping): the reference for their eigenvalues
        "jghks shift-invert, hodge0=barycentric (the peers' mass)":
            {"solver": "jghks.ShiftInvert()", "hodge0": "barycentric"},
        "LaPy Solver(lump=True, use_cholmod=True).eigs (CHOLMOD), barycentric mass":
            dict(peer="lapy", use_cholmod=True, hodge0="barycentric"),
        "LaPy Solver(lump=True, use_cholmod=False).eigs (SuperLU), barycentric mass":
            dict(peer="lapy", use_cholmod=False, hodge0="barycentric"),
        "pyFM TriMesh.process(k, intrinsic=False), barycentric mass":
            dict(peer="pyfm", hodge0="barycentric"),
    },
    "delta1": {
        "scipy eigsh shift-invert (baseline)": {"solver": "jghks.PlainEigsh()",
                                                "method": "direct"},
        "jghks direct, CHOLMOD, margin + count check": {"method": "direct",
                                                        "solver": "jghks.ShiftInvert()"},
        "jghks exact sequence, 2 threads (default)": dict(method="exact-sequence", threads=2),
        "jghks exact sequence, 1 thread": dict(method="exact-sequence", threads=1),
        "jghks Delta0 (k) and Delta1 (k) together, spectra01 as in jghks compute, 2 threads":
            dict(joint=True, threads=2),
        "jghks exact sequence, SuperLU fallback, 1 thread":
            {"method": "exact-sequence", "threads": 1,
             "solver": "jghks.ShiftInvert(factorization='superlu')"},
        "jghks exact sequence, ARPACK driver, 1 thread":
            {"method": "exact-sequence", "threads": 1,
             "solver": "jghks.ShiftInvert(jghks.Arpack())"},
    },
}


#: The reference row of the eigenvalue comparison for rows with hodge0="barycentric" (other
#: rows, that one included, are compared with the first row, the baseline).
BARYCENTRIC_REF = "jghks shift-invert, hodge0=barycentric (the peers' mass)"


def peer_missing(opts: dict) -> str | None:
    """Why a peer row cannot run here (a missing package), or None."""
    peer = opts.get("peer")
    if peer is None:
        return None
    need = {"lapy": ["lapy"], "pyfm": ["pyFM"]}[peer]
    if peer == "lapy" and opts.get("use_cholmod"):
        if importlib.util.find_spec("lapy") is not None:
            import lapy  # LaPy >= 1.7 takes CHOLMOD from cholespy, older ones from scikit-sparse

            major_minor = tuple(int(x) for x in lapy.__version__.split(".")[:2])
            need.append("cholespy" if major_minor >= (1, 7) else "sksparse")
    missing = [m for m in need if importlib.util.find_spec(m) is None]
    if missing:
        pip = {"lapy": "lapy", "pyFM": "pyfmaps", "cholespy": "cholespy",
               "sksparse": "scikit-sparse"}
        return "not installed: " + ", ".join(f"{m} (pip install {pip[m]})" for m in missing)
    return None


def solve_peer(mesh, k: int, opts: dict):
    """A peer library's Delta0 eigenpairs: (seconds, evals, evecs), evals ascending."""
    from threadpoolctl import threadpool_limits

    verts, faces = np.asarray(mesh.verts, dtype=float), np.asarray(mesh.faces)
    with threadpool_limits(limits=1, user_api="blas"):  # as jghks and the baseline
        if opts["peer"] == "lapy":
            import lapy

            tria = lapy.TriaMesh(verts, faces)  # the mesh object, not timed (as loading)
            t = time.perf_counter()
            evals, X = lapy.Solver(tria, lump=True, use_cholmod=opts["use_cholmod"]).eigs(k=k)
            seconds = time.perf_counter() - t
        else:
            import pyFM.mesh

            tri = pyFM.mesh.TriMesh(verts, faces)
            t = time.perf_counter()
            tri.process(k=k, intrinsic=False, verbose=False)
            seconds = time.perf_counter() - t
            evals, X = tri.eigenvalues, tri.eigenvectors
    order = np.argsort(evals)
    return seconds, np.asarray(evals)[order], np.asarray(X)[:, order]


def load(name: str, data: Path):
    import jghks
    import jghks.mesh.shapes as shapes

    if name.startswith("icosphere"):
        return shapes.icosphere(int(name[len("icosphere"):]))
    return jghks.load_mesh(data / name)


def worker(args) -> None:
    """One timed solve; prints a JSON line."""
    import jghks

    opts = json.loads(args.opts)
    mesh = load(args.mesh, Path(args.data))
    warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
    lap = jghks.operators.laplacians
    kind = lap.resolve_hodge0(mesh, opts.pop("hodge0", lap.DEFAULT_HODGE0))
    joint = opts.pop("joint", False)
    if "solver" in opts:  # the object's source, from METHODS (constant strings of this file)
        opts["solver"] = eval(opts["solver"], {"jghks": jghks})
    laplacian = jghks.laplacian0 if args.problem == "delta0" else jghks.laplacian1
    # Imports are not timed, for any row: the peers import before their timers (solve_peer),
    # and a jghks Spectrum holds JAX arrays, so its first call imported JAX inside the timed
    # call (0.4-0.5 s here, a third of the Delta0 time on spot before 2026-12-21)
    import jax.numpy  # noqa: F401

    # timed: what a user calls; the baseline assembles its matrices, jghks's calls do so inside
    t = time.perf_counter()
    if "peer" in opts:  # times itself (its mesh object's construction excluded)
        seconds, evals, X = solve_peer(mesh, args.k, opts)
    elif isinstance(opts.get("solver"), jghks.PlainEigsh):
        opts.pop("method", None)
        K, M = laplacian(mesh, hodge0=kind)
        evals, X = jghks.eigenpairs(K, M, args.k, **opts)
    elif args.problem == "delta0":
        spec = jghks.spectrum0(mesh, args.k, hodge0=kind, **opts)
        evals, X = spec.evals, spec.evecs
    elif joint:  # both spectra; the Delta1 half is checked here
        _, spec = jghks.spectra01(mesh, args.k, args.k, hodge0=kind, **opts)
        evals, X = spec.evals, spec.evecs
    else:
        spec = jghks.spectrum1(mesh, args.k, hodge0=kind, **opts)
        evals, X = spec.evals, spec.evecs
    if "peer" not in opts:
        seconds = time.perf_counter() - t
    from scipy.sparse.linalg import norm as spnorm

    K, M = laplacian(mesh, hodge0=kind)

    R = K @ X - (M @ X) * evals
    residual = float(np.max(np.linalg.norm(R, axis=0) / (spnorm(K, 1) * np.linalg.norm(X, axis=0))))
    np.save(args.evals_out, evals)
    peak = _peak_kib() / 2**20  # KiB -> GiB
    print(json.dumps({"seconds": seconds, "residual": residual, "peak_gib": peak,
                      "n_verts": mesh.n_verts, "n_edges": mesh.n_edges}))


def _peak_kib() -> float:
    """This process's own peak resident memory: VmHWM where /proc has it (ru_maxrss on Linux
    also counts the forking parent's resident memory at the fork), else ru_maxrss."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def prefault(gib: float) -> None:
    """Touch ``gib`` GiB in a short-lived process, so that the next run finds memory the host
    has already backed. On this VM the first touch of a guest page after a pause costs about
    26 us, 30 times a normal page fault (the host backs guest memory lazily and takes freed
    pages back): 0.1-0.7 s at random on whichever run touches fresh memory first. All methods,
    the baseline included, run after the same step; the worker's own peak memory is unaffected.
    """
    if gib > 0:
        subprocess.run([sys.executable, "-c", f"import numpy; numpy.ones({int(gib * 2**27)})"],
                       check=True)


def run_one(problem, mesh, k, opts, data, tmp, warm=2.0):
    prefault(warm)
    out = os.path.join(tmp, "evals.npy")
    cmd = [sys.executable, __file__, "--worker", "--problem", problem, "--mesh", mesh,
           "-k", str(k), "--opts", json.dumps(opts), "--data", str(data), "--evals-out", out]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{problem} {mesh} {opts}: {res.stderr[-2000:]}")
    row = json.loads(res.stdout.strip().splitlines()[-1])
    row["evals"] = np.load(out)
    return row


def machine() -> str:
    import jghks
    import scipy
    from threadpoolctl import threadpool_info

    blas = ", ".join(sorted({f"{i['internal_api']} {i.get('version')}" for i in threadpool_info()
                             if i["user_api"] == "blas"})) or "unknown"
    from _machine import cpu_model  # experiments/ is on sys.path when run as a script

    cpu = cpu_model()
    env = {v: os.environ[v] for v in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE") if v in os.environ}
    return (f"{cpu}, {os.cpu_count()} cores, {platform.machine()}, Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
            f"jghks {jghks.__version__}, BLAS {blas}; BLAS threads during solves: 1 (jghks "
            f"default; the baseline runs under the same limit; '2 threads' rows run the two "
            f"parts of the exact sequence in two Python threads, each BLAS call still on one "
            f"thread); environment {env or 'clean'}")


def comparison(args, tmp):
    meshes = args.meshes.split(",")
    lines = [f"Machine: {machine()}", "",
             f"k = {args.k}; median of {args.repeats} runs, each in a fresh process after "
             f"{args.prefault_gib:g} GiB were touched in a throw-away one (see prefault).", ""]
    records = []
    for problem in args.problems.split(","):
        for mesh in meshes:
            rows, base_time, base_evals, refs, skipped = [], None, None, {}, []
            default_time = None
            for label, opts in METHODS[problem].items():
                why = peer_missing(opts)
                if why:
                    print(f"  {problem} {mesh} {label}: skipped, {why}", flush=True)
                    skipped.append((label, why))
                    continue
                runs = []
                for _ in range(args.repeats):
                    runs.append(run_one(problem, mesh, args.k, dict(opts), args.data, tmp,
                                        args.prefault_gib))
                    print(f"  {problem} {mesh} {label}: {runs[-1]['seconds']:.2f} s", flush=True)
                med = float(np.median([r["seconds"] for r in runs]))
                evals = runs[0]["evals"]
                if base_time is None:
                    base_time, base_evals = med, evals
                    refs["baseline"] = evals
                if "(default)" in label:
                    default_time = med
                if label == BARYCENTRIC_REF:
                    refs["jghks barycentric"] = evals
                ref_name = "baseline"
                if opts.get("hodge0") == "barycentric" and label != BARYCENTRIC_REF:
                    ref_name = "jghks barycentric"
                ref = refs.get(ref_name)
                if ref is None:  # only if the barycentric row was taken out of METHODS
                    ref_name, ref = "baseline", base_evals
                diff = float(np.max(np.abs(evals - ref)) / ref.max())
                nonzero = ref > 1e-8 * ref.max()  # relative error of zero modes
                rel = float(np.max(np.abs(evals - ref)[nonzero] / ref[nonzero]))
                rec = {"problem": problem, "mesh": mesh, "method": label, "median_s": med,
                       "all_s": [r["seconds"] for r in runs], "speedup": base_time / med,
                       "max_residual": max(r["residual"] for r in runs),
                       "compared_with": ref_name,
                       "max_eval_diff_rel": diff, "max_eval_rel_diff": rel,
                       "peak_gib": max(r["peak_gib"] for r in runs),
                       "n_verts": runs[0]["n_verts"], "n_edges": runs[0]["n_edges"]}
                rows.append(rec)
                records.append(rec)
            for r in rows:  # the default row comes after the baseline: its time is known now
                r["over_default"] = r["median_s"] / default_time if default_time else None
            head = rows[0]
            lines += [f"### {problem}, {mesh} ({head['n_verts']} vertices, {head['n_edges']} "
                      "edges)", "",
                      "| method | median s | runs s | speed-up vs baseline | time / jghks default "
                      "| max residual | eigenvalues compared with | max eval diff / lam_max | "
                      "max relative eval diff | peak RSS GiB |",
                      "|---|---|---|---|---|---|---|---|---|---|"]
            for r in rows:
                over = f"{r['over_default']:.2f}" if r["over_default"] is not None else ""
                lines.append(
                    f"| {r['method']} | {r['median_s']:.2f} | "
                    f"{', '.join(f'{s:.2f}' for s in r['all_s'])} | {r['speedup']:.1f}x | "
                    f"{over} | {r['max_residual']:.1e} | {r['compared_with']} | "
                    f"{r['max_eval_diff_rel']:.1e} | "
                    f"{r['max_eval_rel_diff']:.1e} | {r['peak_gib']:.2f} |")
            for label, why in skipped:
                lines.append(f"| {label} | skipped: {why} | | | | | | | | |")
                records.append({"problem": problem, "mesh": mesh, "method": label,
                                 "skipped": why})
            lines.append("")
            print("\n".join(lines[-(len(rows) + len(skipped) + 4):]), flush=True)
    return lines, records


def scaling(args, tmp):
    lines = [f"Machine: {machine()}", "",
             "Delta0 and Delta1 together (`spectra01`, as in `jghks compute`: k pairs of each, "
             "2 threads), one run each in a fresh process.",
             "", "| mesh | vertices | edges | k | seconds | peak RSS GiB | max residual |",
             "|---|---|---|---|---|---|---|"]
    records = []
    cases = [(m, 100) for m in args.scaling_meshes.split(",")]
    cases += [(args.scaling_k_mesh, k) for k in (50, 100, 200, 300)]
    cases += [(m, 300) for m in args.large.split(",") if m]
    for mesh, k in cases:
        r = run_one("delta1", mesh, k, {"joint": True}, args.data, tmp, args.prefault_gib)
        r.pop("evals")
        r.update(mesh=mesh, k=k)
        records.append(r)
        lines.append(f"| {mesh} | {r['n_verts']} | {r['n_edges']} | {k} | {r['seconds']:.2f} | "
                     f"{r['peak_gib']:.2f} | {r['residual']:.1e} |")
        print(lines[-1], flush=True)
    return lines, records


def plot(out: Path, png: Path) -> None:
    """Speed-ups (from bench_eigensolvers.json) and scaling (bench_eigensolvers_scaling.json)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = json.loads((out / "bench_eigensolvers.json").read_text())["rows"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 6.2), gridspec_kw={"bottom": 0.36})
    goals = {"delta1": 10.0, "delta0": 3.0}  # the issue's
    for ax, problem in zip(axes[:2], ("delta1", "delta0")):
        mine = [r for r in rows if r["problem"] == problem and "baseline" not in r["method"]
                and "skipped" not in r]
        meshes = list(dict.fromkeys(r["mesh"] for r in mine))
        methods = list(dict.fromkeys(r["method"] for r in mine))
        width = 0.8 / len(methods)
        for i, method in enumerate(methods):
            x = [next(r["speedup"] for r in mine if r["mesh"] == m and r["method"] == method)
                 for m in meshes]
            ax.bar(np.arange(len(meshes)) + i * width, x, width,
                   label=method.replace("jghks ", ""))
        ax.axhline(goals[problem], color="k", ls="--", lw=1, label=f"goal {goals[problem]:g}x")
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_xticks(np.arange(len(meshes)) + 0.4 - width / 2)
        ax.set_xticklabels([Path(m).stem for m in meshes])
        ax.set_ylabel("speed-up over plain scipy eigsh shift-invert")
        ax.set_title(f"{'Δ1' if problem == 'delta1' else 'Δ0'}, k = 100 (median of 3)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.08))
    scal = out / "bench_eigensolvers_scaling.json"
    ax = axes[2]
    if scal.exists():
        srows = json.loads(scal.read_text())["rows"]
        by_n = sorted((r["n_verts"], r["seconds"]) for r in srows
                      if r["k"] == 100 and r["mesh"].startswith("icosphere"))
        ax.loglog(*zip(*by_n), "o-", label="icospheres, k = 100 (vs vertices)")
        for r in srows:
            if r["k"] == 300:
                ax.loglog(r["n_verts"], r["seconds"], "s", label=f"{Path(r['mesh']).stem}, k = 300 "
                          f"({r['peak_gib']:.1f} GiB)")
        ax.set_xlabel("vertices")
        ax.set_ylabel("seconds, Delta0 + Delta1 (spectra01)")
        ax.set_title("scaling (one run each)")
        ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.05, right=0.98, wspace=0.25)
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/meshes"))
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    ap.add_argument("-k", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--meshes", default="icosphere5,closed/spot.obj,boundary/camelhead.off")
    ap.add_argument("--problems", default="delta1,delta0")
    ap.add_argument("--plot", type=Path, help="draw OUT's tables into this PNG and stop")
    ap.add_argument("--scaling", action="store_true", help="time and memory vs size and k")
    ap.add_argument("--prefault-gib", type=float, default=2.0,
                    help="GiB touched in a throw-away process before each run (0: off)")
    ap.add_argument("--scaling-meshes", default="icosphere3,icosphere4,icosphere5,icosphere6")
    ap.add_argument("--scaling-k-mesh", default="icosphere5")
    ap.add_argument("--large", default="closed/nefertiti-lowres.obj,icosphere7",
                    help="meshes run with k = 300 in --scaling")
    # worker mode (internal)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--problem", help=argparse.SUPPRESS)
    ap.add_argument("--mesh", help=argparse.SUPPRESS)
    ap.add_argument("--opts", default="{}", help=argparse.SUPPRESS)
    ap.add_argument("--evals-out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    out = args.out / "bench_eigensolvers"
    if args.plot:
        plot(out, args.plot)
        return
    out.mkdir(parents=True, exist_ok=True)
    name = "bench_eigensolvers_scaling" if args.scaling else "bench_eigensolvers"
    with tempfile.TemporaryDirectory() as tmp:
        lines, records = (scaling if args.scaling else comparison)(args, tmp)
    (out / f"{name}.md").write_text("\n".join(lines) + "\n")
    (out / f"{name}.json").write_text(json.dumps({"machine": machine(), "rows": records},
                                                 indent=1))
    print(f"wrote {out / name}.md and .json")


if __name__ == "__main__":
    main()
