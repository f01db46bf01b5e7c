"""Delta0 and Delta1 spectra of every mesh in closed/ and boundary/ (and the refusals of defects/).

For each mesh: the Hodge star the default picked, the smallest eigenvalue relative to the largest
computed (must be >= -1e-8), the number of zero Delta1 eigenvalues against beta1, and timings.
Prints a markdown table and writes it to OUT/spectra_all_meshes.md.

    python experiments/spectra_all_meshes.py --data ../shared/meshes --out experiments/out
"""

from __future__ import annotations

import argparse
import platform
import time
import warnings
from pathlib import Path

import numpy as np

import jghks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/meshes", type=Path)
    ap.add_argument("--out", default="experiments/out", type=Path)
    ap.add_argument("-k", type=int, default=50, help="eigenpairs per operator (default 50)")
    args = ap.parse_args()
    out = args.out / "spectra_all_meshes"
    out.mkdir(parents=True, exist_ok=True)

    rows = [
        f"Machine: {platform.machine()} {platform.processor() or ''}, {platform.python_version()}"
        f", jghks {jghks.__version__}, k = {args.k}, default options (hodge0='auto').",
        "",
        "| mesh | V | hodge0 used | DEC dual area <= 0 at | Delta0 raw min / max | Delta1 raw min / max "
        "| Delta1 zeros | beta1 | Delta0 s | Delta1 s | ok |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    print("\n".join(rows), flush=True)
    failures = 0
    for sub in ("closed", "boundary"):
        for path in sorted((args.data / sub).iterdir()):
            mesh = jghks.load_mesh(path)
            k = min(args.k, mesh.n_verts)  # cube_no_bottom has 25 vertices
            nonpos = int(np.sum(jghks.dual_areas(mesh, "dec") <= 0))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
                t = time.perf_counter()
                s0 = jghks.spectrum0(mesh, k)
                t0 = time.perf_counter() - t
                t = time.perf_counter()
                s1 = jghks.spectrum1(mesh, k)
                t1 = time.perf_counter() - t
            # the solver's raw smallest eigenvalue / largest computed, before round-off below
            # zero (within 1e-8) is set to 0; anything lower raises SolverError
            r0 = s0.info.get("min_eval_raw_relative", s0.evals.min() / s0.evals.max())
            r1 = s1.info.get("min_eval_raw_relative", s1.evals.min() / s1.evals.max())
            zeros = s1.n_zero()
            ok = r0 >= -1e-8 and r1 >= -1e-8 and zeros == mesh.betti1
            failures += not ok
            row = (
                f"| {sub}/{path.name} | {mesh.n_verts} | {s1.info.hodge0} | {nonpos} | "
                f"{r0:.1e} | {r1:.1e} | {zeros} | {mesh.betti1} | {t0:.2f} | {t1:.2f} | "
                f"{'yes' if ok else 'NO'} |"
            )
            rows.append(row)
            print(row, flush=True)
    rows += ["", "| defects/ file | refused with |", "|---|---|"]
    for path in sorted((args.data / "defects").iterdir()):
        try:
            jghks.load_mesh(path)
            msg = "LOADED (expected a refusal)"
            failures += 1
        except ValueError as exc:
            msg = str(exc).split(";")[0]
        rows.append(f"| {path.name} | {msg} |")
        print(rows[-1], flush=True)
    (out / "spectra_all_meshes.md").write_text("\n".join(rows) + "\n")
    print(f"\n{failures} failures; table written to {out / 'spectra_all_meshes.md'}")
    raise SystemExit(1 if failures else 0)


if __name__ == "__main__":
    main()
