"""`jghks compute` end to end on one mesh: wall time and bytes written, against a baseline
checkout, and the numbers compared (issue 17 item 2).

Each run is ``python -m jghks compute MESH -o FILE`` in a fresh process (start-up, compile,
solve, write: what a user waits for), with the default k = 100 and 100 time scales. Variants:

- ``baseline``: the checkout given by ``--baseline`` (e.g. a ``git worktree`` of the commit
  before the change): every key in float64, ``savez_compressed``;
- ``default``: this checkout: the primary keys (jghks.files.contents), float32, uncompressed;
- ``--float64``, ``--keys all`` and ``--hks-only`` of this checkout;
- ``default, cold``: the default with JAX's compile cache off (``JGHKS_COMPILE_CACHE=off``), i.e.
  a first run; every other variant of this checkout uses a compile cache in a temporary folder,
  filled by one untimed run of each variant before the timed ones (what any later run, or a
  mesh of an already seen size bucket, finds; jghks/app/compile_cache.py).

Runs alternate between the variants, ``--repeats`` times; the table gives medians and the
ratios to the baseline, and the largest difference of every key of the baseline file against
the same key of the default file (derived where not stored), relative to the key's largest
magnitude. Prints the table and writes OUT/bench_outputs.md.

    python experiments/bench_outputs.py --baseline /tmp/old [--mesh closed/spot.obj]
        [--data ../shared/meshes] [--repeats 3] [--out experiments/results]
"""

from __future__ import annotations

import argparse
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
from experiments._machine import cpu_model  # noqa: E402

VARIANTS = {"baseline": [], "default": [], "default, cold": [], "float64": ["--float64"],
            "keys all": ["--keys", "all"], "hks-only": ["--hks-only"]}


def run(code: Path, mesh: Path, out: Path, extra: list[str], cache: str = "off") -> float:
    env = {**os.environ, "PYTHONPATH": str(code), "JGHKS_COMPILE_CACHE": cache}
    t = time.perf_counter()
    # cwd outside both checkouts: `python -m` puts the cwd first on the path
    subprocess.run([sys.executable, "-m", "jghks", "compute", str(mesh), "-o", str(out), *extra],
                   check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   cwd=out.parent)
    return time.perf_counter() - t


def compare(baseline: Path, new: Path) -> dict[str, float]:
    """Largest |baseline - new| / max |baseline| per key of the baseline file."""
    from jghks.files import contents as results

    with np.load(baseline) as old, np.load(new) as fresh:
        full = results.complete({k: fresh[k] for k in fresh.files}, results.ALL)
        out = {}
        for key in old.files:
            if key == "metadata" or key not in full:
                continue
            a, b = np.asarray(old[key], np.float64), np.asarray(full[key], np.float64)
            if a.shape != b.shape:
                out[key] = float("nan")
                continue
            out[key] = float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-300))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", type=Path, required=True, help="checkout to compare against")
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "meshes")
    ap.add_argument("--mesh", default="closed/spot.obj")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results")
    args = ap.parse_args()
    mesh = (args.data / args.mesh).resolve()
    args.baseline = args.baseline.resolve()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="jghks-bench-") as tmp:
        text = measure(args, mesh, Path(tmp))
    print(text)
    (args.out / "bench_outputs.md").write_text(text)


def measure(args, mesh: Path, work: Path) -> str:
    seconds: dict[str, list[float]] = {name: [] for name in VARIANTS}
    files = {name: work / f"{name.replace(' ', '_').replace(',', '')}.npz" for name in VARIANTS}
    caches = {name: "off" if name in ("baseline", "default, cold") else str(work / "jax-cache")
              for name in VARIANTS}
    for name, extra in VARIANTS.items():  # untimed: fills the compile cache
        if caches[name] != "off":
            run(ROOT, mesh, files[name], extra, caches[name])
    for _ in range(args.repeats):
        for name, extra in VARIANTS.items():
            code = args.baseline if name == "baseline" else ROOT
            seconds[name].append(run(code, mesh, files[name], extra, caches[name]))
    # the baseline put the HKS on Delta1's grid; compare its numbers with --shared-times
    shared = work / "shared_times.npz"
    run(ROOT, mesh, shared, ["--shared-times"])
    errors = compare(files["baseline"], shared)
    base_t = statistics.median(seconds["baseline"])
    base_b = files["baseline"].stat().st_size
    lines = [f"# `jghks compute` on {args.mesh}: wall time and bytes",
             "",
             f"{platform.node()}: {cpu_model()}, {os.cpu_count()} cores; Python "
             f"{platform.python_version()}; median of {args.repeats} runs each, alternating; "
             f"k = 100, 100 time scales. Baseline: {args.baseline}.",
             "",
             "| variant | seconds (median) | / baseline | MB written | / baseline |",
             "|---|---|---|---|---|"]
    for name in VARIANTS:
        t, b = statistics.median(seconds[name]), files[name].stat().st_size
        lines.append(f"| {name} | {t:.2f} | {t / base_t:.2f} | {b / 1e6:.1f} | {b / base_b:.3f} |")
    lines += ["", "Largest difference of each baseline key against this checkout's default "
              "file (run with --shared-times, the baseline's time grid), relative to the key's "
              "largest magnitude:", "", "| key | relative difference |", "|---|---|"]
    lines += [f"| {k} | {v:.1e} |" for k, v in errors.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
