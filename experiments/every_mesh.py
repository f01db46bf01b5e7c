"""Every mesh in the data folder through `jghks compute`: it either works or is refused clearly.

    python experiments/every_mesh.py --data ../shared/meshes --out DIR [-k 50] [--times 20]

For each OBJ/OFF/PLY/STL file under --data (recursively): `jghks.check_mesh` decides whether
`--repair` is needed; then the command itself (`jghks.cli.main.main(["compute", ...])`, in this
process) runs, and its .npz is read back and checked (finite signatures, eigenvalues >= 0, the
vertex map in range). Prints and writes DIR/every_mesh.md: mesh, outcome, repairs or message,
seconds. The .npz files are deleted after the check unless --keep.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jghks import check_mesh  # noqa: E402
from jghks.cli import main as cli  # noqa: E402

FORMATS = (".obj", ".off", ".ply", ".stl")


def run_one(path: str, out: str, k: int, times: int, keep: bool) -> tuple[str, str, float]:
    t = time.perf_counter()
    try:
        report = check_mesh(path)
    except ValueError as exc:
        return "refused (unreadable)", str(exc), time.perf_counter() - t
    # tiny meshes have fewer degrees of freedom than k: ask for what exists (reported)
    k_used = min(k, report.n_verts - report.unreferenced_vertices)
    args = ["compute", path, "-o", os.path.join(out, "result.npz"), "-k", str(k_used),
            "--times", str(times)]
    repaired = not report.ok and bool(report.repairable)
    if repaired:
        args.append("--repair")
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli.main(args)
    lines = err.getvalue().splitlines()
    cut = False
    if code == 2 and any("--largest-component" in ln for ln in lines):
        # what the message tells the user to do: keep the largest component
        args.append("--largest-component")
        cut = True
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = cli.main(args)
        lines = err.getvalue().splitlines()
    seconds = time.perf_counter() - t
    if code != 0:
        msg = next((ln for ln in lines if "error" in ln), lines[-1] if lines else "")
        kind = {2: "refused", 3: "solver failure", 130: "interrupted"}.get(code, f"exit {code}")
        return f"{kind} (exit {code})", msg, seconds
    npz = os.path.join(out, "result.npz")
    with np.load(npz) as data:
        problems = []
        for key in data.files:
            if key != "metadata" and data[key].dtype.kind == "f" and not np.all(
                    np.isfinite(data[key])):
                problems.append(f"non-finite {key}")
        if data["evals0"].min() < 0 or data["evals1"].min() < 0:
            problems.append("negative eigenvalue")
        if data["vertex_map"].max() >= report.n_verts:
            problems.append("vertex_map out of range")
        n_zero1 = int(np.sum(data["evals1"] <= 1e-6 * data["evals1"].max()))
    if not keep:
        os.remove(npz)
    if problems:
        return "BROKEN", "; ".join(problems), seconds
    notes = "; ".join(report.repairs) if repaired else ""
    if cut:
        kept = [ln.split("repair: ", 1)[-1] for ln in lines if "kept the largest" in ln]
        notes = "; ".join(x for x in (notes, "k <= beta1 of the whole mesh, so --largest-"
                                      "component: " + (kept[0].split(": ", 1)[-1] if kept
                                                       else "")) if x)
    fallback = [ln.split("warning: ", 1)[1] for ln in lines if "HodgeFallback" in ln
                or "hodge0" in ln and "warning" in ln]
    star = "mixed star0" if fallback else ""
    small = f"k={k_used} (all vertices)" if k_used < k else ""
    detail = ", ".join(x for x in (notes, star, small, f"{n_zero1} zero Delta1 eigenvalues")
                       if x)
    outcome = "ok (repaired)" if repaired else "ok"
    return outcome + (" (largest component)" if cut else ""), detail, seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/meshes")
    ap.add_argument("--out", required=True)
    ap.add_argument("-k", type=int, default=50)
    ap.add_argument("--times", type=int, default=20)
    ap.add_argument("--keep", action="store_true", help="keep the .npz files")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    paths = sorted(
        os.path.join(root, name)
        for root, _, names in os.walk(args.data) for name in names
        if name.lower().endswith(FORMATS)
    )
    rows = ["| mesh | outcome | repairs / message | seconds |", "|---|---|---|---|"]
    print(rows[0], rows[1], sep="\n", flush=True)
    for path in paths:
        rel = os.path.relpath(path, args.data)
        sub = os.path.join(args.out, rel.replace(os.sep, "__"))
        os.makedirs(sub, exist_ok=True)
        outcome, detail, seconds = run_one(path, sub, args.k, args.times, args.keep)
        if not args.keep:
            with contextlib.suppress(OSError):
                os.rmdir(sub)
        row = f"| {rel} | {outcome} | {detail.replace('|', '/')} | {seconds:.1f} |"
        rows.append(row)
        print(row, flush=True)
    with open(os.path.join(args.out, "every_mesh.md"), "w") as fh:
        fh.write(f"k = {args.k}, {args.times} time scales\n\n" + "\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
