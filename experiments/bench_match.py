"""match_meshes end to end on a 5k-vertex TOSCA pair, first call and warm, against a baseline
checkout (issue 30 item 2).

Each round runs, for each code (this checkout, then the baseline), a fresh interpreter that calls
``match_meshes`` ``--calls`` times on the same pair and reports every call's seconds: the first
includes JAX's compilations (no persistent cache), the later ones are warm. Medians over
``--rounds`` rounds (the two codes alternate, so both see the same load). Also the mean
Euclidean distance (unit area) of the mapped ground-truth points to the true ones, a sanity
check only (experiments/fmaps.py is the accuracy protocol).

    python experiments/bench_match.py [--data ../shared/meshes] [--out experiments/results]
        [--baseline REV] [--pair cat0,cat1] [--rounds 3] [--calls 3]

The baseline: ``git worktree add --detach`` of REV (default 2d203ab: the functional map and its
operators in JAX, the float64 GEMM nearest-neighbour search) in a temporary folder, removed
afterwards. Also per stage (spectra, descriptors, operators + functional map, ZoomOut and,
within it, the nearest-neighbour search; JAX results waited for at each stage's end) and how
many vertices map differently from the baseline's map.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time, collections
import numpy as np
import jghks
import jghks.api.compute, jghks.spectra
import jghks.matching.match as M, jghks.matching.fmaps as fm
from jghks.matching.match import match_meshes, unit_area
root, a, b, calls, descr = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
# seconds per stage, by wrapping the functions that either code calls (those it lacks are not
# there to wrap); JAX results are waited for, so that a stage holds its own work
STAGES = {"spectra": [(jghks.api.compute, "spectra"), (jghks.spectra, "spectrum0")],
          "descriptors": [(M, "fmap_inputs")],
          "operators + map": [(fm, n) for n in ("multiplication_operators",
                              "orientation_operators", "functional_map",
                              "multiplication_operators_host", "orientation_operators_host",
                              "functional_map_host")],
          "zoomout": [(fm, "zoomout_host")], "nearest neighbours": [(fm, "nearest_rows")]}
spent = collections.defaultdict(float)
for stage, fns in STAGES.items():
    for mod, name in fns:
        if hasattr(mod, name):
            def timed(*args, _f=getattr(mod, name), _s=stage, **kw):
                t = time.perf_counter()
                out = _f(*args, **kw)
                for x in out if isinstance(out, tuple) else (out,):
                    getattr(x, "block_until_ready", lambda: None)()
                spent[_s] += time.perf_counter() - t
                return out
            setattr(mod, name, timed)
m1, m2 = (jghks.load_mesh(f"{root}/{n}.off") for n in (a, b))
g1, g2 = (np.loadtxt(f"{root}/corres/{n}.vts", dtype=np.int64) - 1 for n in (a, b))
v1 = np.asarray(unit_area(m1).verts)
times, stages = [], []
for _ in range(calls):
    spent.clear()
    t = time.perf_counter()
    p2p = match_meshes(m1, m2, tuple(descr.split("+")))
    times.append(time.perf_counter() - t)
    stages.append(dict(spent))
err = float(np.linalg.norm(v1[p2p[g2]] - v1[g1], axis=1).mean())
print(json.dumps({"times": times, "stages": stages, "err": err, "p2p": p2p.tolist(),
                  "n": [m1.n_verts, m2.n_verts]}))
"""


def run(code: Path, root: Path, pair, calls: int, descr: str) -> dict:
    env = {"PYTHONPATH": str(code), "PATH": "/usr/bin:/bin"}
    import os

    env = {**os.environ, **env}
    out = subprocess.run([sys.executable, "-c", CHILD, str(root), *pair, str(calls), descr],
                         env=env, capture_output=True, text=True, check=True, cwd=code)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "meshes")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results")
    ap.add_argument("--baseline", default="2d203ab")
    ap.add_argument("--pair", default="cat0,cat1")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--calls", type=int, default=3)
    ap.add_argument("--descriptors", default="hks,default",
                    help="comma-separated cases, each families joined by + ('default': the "
                         "code's own default)")
    args = ap.parse_args(argv)
    root = args.data / "poses" / "tosca"
    pair = args.pair.split(",")
    cases = args.descriptors.split(",")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base),
                        args.baseline], check=True, capture_output=True)
        try:
            for case in cases:
                res = {"new": [], "old": []}
                for r in range(args.rounds):
                    for which, code in (("new", ROOT), ("old", base)):
                        d = default_of(code) if case == "default" else case
                        out = run(code, root, pair, args.calls, d) | {"descriptors": d}
                        res[which].append(out)
                        print(f"{case} round {r} {which} ({d}): "
                              + ", ".join(f"{t:.2f}" for t in out["times"])
                              + f" s, err {out['err']:.4f}", flush=True)
                rows.append((case, res))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           check=False, capture_output=True)
    text = table(rows, pair, args)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_match.md").write_text(text)
    (args.out / "bench_match.json").write_text(json.dumps(
        {"pair": pair, "baseline": args.baseline, "rounds": args.rounds, "calls": args.calls,
         "cases": {c: {w: [{k: v for k, v in o.items() if k != "p2p"} for o in outs]
                       for w, outs in r.items()} for c, r in rows}}, indent=1))
    return 0


def default_of(code: Path) -> str:
    out = subprocess.run([sys.executable, "-c", "import inspect; from jghks.matching.match "
                          "import match_meshes as m; print('+'.join(inspect.signature(m)"
                          ".parameters['descriptors'].default))"],
                         env={**__import__("os").environ, "PYTHONPATH": str(code)},
                         capture_output=True, text=True, check=True, cwd=code)
    return out.stdout.strip().splitlines()[-1]


def table(rows, pair, args) -> str:
    med = statistics.median
    lines = [f"match_meshes {pair[0]} <- {pair[1]} (TOSCA, 5k vertices each); medians of "
             f"{args.rounds} fresh processes per code, {args.calls} calls each (first call: "
             f"compilations included; warm: the median of the later calls). Baseline "
             f"{args.baseline}. err: mean Euclidean error at the 5000 ground-truth points, "
             "unit area (a sanity check); differ: vertices whose match differs from the "
             "baseline's.", "",
             "| descriptors | code | first call (s) | warm (s) | first / warm | warm speed-up | "
             "first-call speed-up | err | differ |", "|---|---|---|---|---|---|---|---|---|"]
    stage_lines = ["", "Warm seconds per stage (medians; first call in brackets):", "",
                   "| descriptors | code | " + " | ".join(STAGE_NAMES) + " |",
                   "|---|---|" + "---|" * len(STAGE_NAMES)]
    for case, res in rows:
        stats = {}
        for which in ("old", "new"):
            first = med(o["times"][0] for o in res[which])
            warm = med(t for o in res[which] for t in o["times"][1:])
            stats[which] = (first, warm, res[which][0]["err"], res[which][0]["descriptors"])
        differ = int(np.sum(np.asarray(res["new"][0]["p2p"]) != np.asarray(res["old"][0]["p2p"])))
        for which in ("old", "new"):
            first, warm, err, d = stats[which]
            lines.append(f"| {d}{' (default)' if case == 'default' else ''} | {which} | "
                         f"{first:.2f} | {warm:.2f} | {first / warm:.2f} | "
                         f"{stats['old'][1] / warm:.2f}x | {stats['old'][0] / first:.2f}x | "
                         f"{err:.4f} | {differ if which == 'new' else '-'} |")
            cells = []
            for stage in STAGE_NAMES:
                w = med(c.get(stage, 0.0) for o in res[which] for c in o["stages"][1:])
                f = med(o["stages"][0].get(stage, 0.0) for o in res[which])
                cells.append(f"{w:.2f} ({f:.2f})")
            stage_lines.append(f"| {d} | {which} | " + " | ".join(cells) + " |")
    return "\n".join(lines + stage_lines) + "\n"


STAGE_NAMES = ("spectra", "descriptors", "operators + map", "zoomout", "nearest neighbours")


if __name__ == "__main__":
    raise SystemExit(main())
