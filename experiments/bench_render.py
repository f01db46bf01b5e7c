"""`jghks render`'s figure: the previous renderer (matplotlib ``PolyCollection`` per panel,
painter's algorithm) against this checkout's (numpy z-buffer once per figure, one
``figimage``), on the packaged spot_low_resolution.obj and one shared TOSCA shape (issue 30
item 1).

The old renderer is read from git (``git show REV:jghks/cli/render.py``, ``--old-rev``,
default the commit before the change) into a temporary module and imported next to the new
one, so that both run in the same process on the same result. For each mesh: one
``compute_signatures`` (k = 100, 100 time scales, not timed), then ``--repeats`` calls of each
renderer, alternating, after one untimed call of each (matplotlib's imports and font cache);
the figure is the CLI's default (rows trace, det, hks; 5 panels). The table gives medians and
new / old; it also gives the whole ``python -m jghks render`` process of this checkout (start-up,
imports, reading the .npz, the figure), the number a user waits for.

    python experiments/bench_render.py [--data ../shared/meshes] [--tosca poses/tosca/cat0.off]
        [--repeats 3] [--out experiments/results/bench_render.md]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

OLD_REV = "f98d005"  # the last commit with the PolyCollection renderer
ROWS = ("trace", "det", "hks")


def old_renderer(rev: str, folder: str):
    """The module jghks/cli/render.py as it was at ``rev``, importable inside jghks.cli."""
    src = subprocess.run(["git", "show", f"{rev}:jghks/cli/render.py"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    path = os.path.join(folder, "old_render.py")
    with open(path, "w") as fh:
        fh.write(src)
    spec = importlib.util.spec_from_file_location("jghks.cli._old_render", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "meshes"))
    ap.add_argument("--tosca", default="poses/tosca/cat0.off")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--old-rev", default=OLD_REV)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_render.md"))
    args = ap.parse_args()

    import jghks
    from _machine import cpu_model
    from jghks.cli import render as new
    from jghks.cli.commands import packaged_mesh
    from jghks.files import contents

    meshes = [("spot_low_resolution.obj (packaged)", packaged_mesh("spot_low_resolution.obj")),
              (args.tosca, jghks.load_mesh(os.path.join(args.data, args.tosca)))]
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        old = old_renderer(args.old_rev, tmp)
        for name, mesh in meshes:
            result = jghks.compute_signatures(mesh, k=100)
            result = contents.complete(result, ["ghks_trace_normalized", "ghks_det_normalized",
                                                "hks_scaled"])
            npz = os.path.join(tmp, "r.npz")
            np.savez(npz, **{k: v for k, v in result.items() if isinstance(v, np.ndarray)})
            times = {"old": [], "new": []}
            calls = {"old": lambda p: old.render(result, p, rows=ROWS),
                     "new": lambda p: new.render(result, p, rows=ROWS)}
            for label, call in calls.items():  # untimed: imports, font cache
                call(os.path.join(tmp, f"warm_{label}.png"))
            for _ in range(args.repeats):
                for label, call in calls.items():
                    t = time.perf_counter()
                    call(os.path.join(tmp, f"{label}.png"))
                    times[label].append(time.perf_counter() - t)
            proc = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                subprocess.run([sys.executable, "-m", "jghks.cli.main", "render", npz, "-o",
                                os.path.join(tmp, "cli.png")], check=True, cwd=ROOT,
                               env={**os.environ, "PYTHONPATH": str(ROOT)},
                               capture_output=True)
                proc.append(time.perf_counter() - t)
            o, n = statistics.median(times["old"]), statistics.median(times["new"])
            lines.append(f"| {name} | {mesh.n_verts} | {mesh.n_faces} | {o:.2f} | {n:.2f} | "
                         f"{n / o:.2f} | {statistics.median(proc):.2f} |")
            print(lines[-1], flush=True)
    text = "\n".join([
        "# `jghks render`: old renderer against new, same process",
        "",
        f"vm: {cpu_model()}, {os.cpu_count()} cores; Python {platform.python_version()}; "
        f"median of {args.repeats} calls each, alternating, after one untimed call of each; "
        f"rows {','.join(ROWS)}, 5 panels, dpi 110; old = jghks/cli/render.py at "
        f"{args.old_rev}.",
        "",
        "| mesh | V | F | old render (s) | new render (s) | new / old | new `jghks render` "
        "process (s) |",
        "|---|---|---|---|---|---|---|",
        *lines,
        "",
        "Command: `" + " ".join(["python", "experiments/bench_render.py", *sys.argv[1:]]) + "`",
    ])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
