"""Where the time of one Delta0 solve goes, in a warm process: each stage of
``jghks.spectrum0(mesh, k)`` (assembly, factorization, the Lanczos iteration and its parts,
clean-up, count check, residuals), with the solver on one thread and on two
(``ShiftInvert(threads=1 | 2)``), alternated, median over ``--repeats``.

    python experiments/profile_delta0.py --mesh closed/spot.obj -k 100 --repeats 7

The stages are timed by wrapping the library's own functions (no profiler, whose per-call cost
inflates Python loops). With two threads the count check runs beside the iteration, so its
column is the time the count took in its thread, not time added to the total.

    python experiments/profile_delta0.py --baseline /tmp/old --rounds 4

also times the default ``spectrum0(mesh, k)`` of another checkout (a ``git worktree`` of an
earlier commit) against this one: alternated fresh processes, each timing a first call and then
``--repeats`` warm calls, so that both run under the same machine state. Writes
OUT/profile_delta0/profile_delta0.md.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import jax.numpy as jnp  # noqa: F401  (imported before the timers, as the peers' imports are)

import jghks
from jghks.linalg import lanczos
from jghks.operators import laplacians
from jghks.spectra import solve as pencil

from _machine import cpu_model, write_report

STAGES = [
    (laplacians, "laplacian0", "assembly"),
    (pencil, "factor_shifted", "factorization"),
    (pencil, "lanczos_pairs", "Lanczos"),
    (lanczos, "_project", "  projections V^T W"),
    (lanczos, "_subtract", "  updates W -= V c"),
    (lanczos, "_rotate_in_place", "  restart rotations"),
    (lanczos, "_m_orthonormalize", "  Cholesky QR"),
    (pencil, "clean", "clean-up"),
    (pencil, "count_below", "count check"),
    (pencil, "certify", "residuals"),
]


def _instrument(times: dict) -> None:
    scaled = pencil._scaled

    def timed_scaled(apply, s):  # the standard-form operator: the sparse solves
        op = scaled(apply, s)

        def timed_op(B):
            t0 = time.perf_counter()
            try:
                return op(B)
            finally:
                times["  sparse solves"] += time.perf_counter() - t0

        return timed_op

    pencil._scaled = timed_scaled
    for module, name, label in STAGES:
        real = getattr(module, name)

        def timed(*args, _real=real, _label=label, **kwargs):
            t0 = time.perf_counter()
            try:
                return _real(*args, **kwargs)
            finally:
                times[_label] += time.perf_counter() - t0

        setattr(module, name, timed)


_CALLS = """
import json, sys, time
import numpy as np
import jax.numpy as jnp
import jghks
assert jghks.__file__.startswith(sys.argv[4]), jghks.__file__  # the checkout asked for
mesh = jghks.load_mesh(sys.argv[1])
ts = []
for _ in range(int(sys.argv[3]) + 1):
    t0 = time.perf_counter()
    jghks.spectrum0(mesh, int(sys.argv[2]))
    ts.append(time.perf_counter() - t0)
print(json.dumps({"first": ts[0], "warm": float(np.median(ts[1:]))}))
"""


def _against(baseline: Path, path: Path, k: int, repeats: int, rounds: int) -> list[str]:
    """The default solve of ``baseline`` and of this checkout, alternated fresh processes."""
    here = Path(__file__).resolve().parents[1]
    runs = {"baseline": [], "this checkout": []}
    for _ in range(rounds):
        for name, root in (("baseline", baseline.resolve()), ("this checkout", here)):
            env = dict(os.environ, PYTHONPATH=str(root))
            # run from the checkout: "-c" puts the working folder first on sys.path
            out = subprocess.run([sys.executable, "-c", _CALLS, str(path.resolve()), str(k),
                                  str(repeats), str(root)], cwd=root, env=env,
                                 capture_output=True, text=True, check=True)
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
    lines = ["", f"Against `{baseline}` ({rounds} alternated fresh processes each; s, median):",
             "", "| checkout | first call | warm call | warm / baseline |", "|---|---|---|---|"]
    base = np.array([r["warm"] for r in runs["baseline"]])
    for name, rs in runs.items():
        warm = np.array([r["warm"] for r in rs])
        lines.append(f"| {name} | {np.median([r['first'] for r in rs]):.3f} | "
                     f"{np.median(warm):.3f} | {np.median(warm / base):.2f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/meshes"))
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    ap.add_argument("--mesh", default="closed/spot.obj")
    ap.add_argument("-k", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--baseline", type=Path, help="another checkout to time against")
    ap.add_argument("--rounds", type=int, default=4)
    args = ap.parse_args()
    mesh = jghks.load_mesh(args.data / args.mesh)
    times: dict = collections.defaultdict(float)
    _instrument(times)
    solvers = {t: jghks.ShiftInvert(threads=t) for t in (1, 2)}
    for solver in solvers.values():  # warm-up: first-call costs are not what this measures
        jghks.spectrum0(mesh, args.k, solver=solver)
    runs = {t: collections.defaultdict(list) for t in solvers}
    for _ in range(args.repeats):
        for t, solver in solvers.items():
            times.clear()
            t0 = time.perf_counter()
            jghks.spectrum0(mesh, args.k, solver=solver)
            runs[t]["total"].append(time.perf_counter() - t0)
            for label, s in times.items():
                runs[t][label].append(s)
    labels = ["total"] + [label for _, _, label in STAGES]
    labels.insert(labels.index("  projections V^T W"), "  sparse solves")
    lines = [f"Machine: {cpu_model()}, {os.cpu_count()} cores, jghks {jghks.__version__}", "",
             f"`spectrum0({args.mesh}, {args.k})`, {mesh.n_verts} vertices; median s over "
             f"{args.repeats} alternated runs in one warm process.", "",
             "| stage | 1 thread | 2 threads |", "|---|---|---|"]
    for label in labels:
        cells = [f"{np.median(runs[t][label]):.3f}" if runs[t][label] else "-" for t in solvers]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    ratio = np.median(np.array(runs[2]["total"]) / np.array(runs[1]["total"]))
    lines += ["", f"2 threads / 1 thread, median of the per-repeat ratios: {ratio:.2f}"]
    if args.baseline is not None:
        lines += _against(args.baseline, args.data / args.mesh, args.k, args.repeats,
                          args.rounds)
    text = "\n".join(lines)
    write_report(args.out, "profile_delta0", text)


if __name__ == "__main__":
    main()
