"""The JAX stage over a data set: compilations and seconds against the spectra, in one process.

20 meshes of 20 sizes (about 1k to 20k faces: jittered squares, with a boundary, and tori,
closed), k = 100 eigenpairs, 100 time scales each (Sun et al. rule on each mesh's Delta1
spectrum). For each mesh: the spectra (host, jghks.api.compute.spectra), then the signatures
two ways, both in float32 (JAX's default) and timed with their compiles:

- "0.2 kernels": the public per-array kernels on the mesh's own shapes (whitney_vectors,
  ghks_invariants, normalize_by_trace, face_to_vertex, hks, hks_scaled), what 0.2's
  compute_signatures ran: every new size compiles every kernel;
- "bucketed": jghks.signatures_batch, i.e. inputs padded on the host to a size bucket
  (jghks.Buckets) and one program per bucket (jghks.all_signatures).

Compilations are counted from JAX's own monitoring events (backend compiles, of any program,
eager ones included). Then, in a fresh process (``--end-to-end``): ``signatures_batch(meshes)``
from the meshes, where each bucket's program compiles on the second core while the host solves
spectra, against the same spectra solved alone in that process: the wall time the JAX stage
adds. Prints a table and writes OUT/bench_pipeline.md.

    python experiments/bench_pipeline.py [--out experiments/out/bench_pipeline] [--k 100]
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _machine import cpu_model

import jghks
from jghks.bridge.batching import bucket_shape
from jghks.api.compute import spectra
from jghks.mesh import shapes

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class Compiles:
    """Backend compilations (count, seconds) seen since the last reset."""

    def __init__(self):
        self.events: list[float] = []
        jax.monitoring.register_event_duration_secs_listener(self._on)

    def _on(self, name, seconds, **_):
        if name == COMPILE_EVENT:
            self.events.append(seconds)

    def take(self) -> tuple[int, float]:
        n, s = len(self.events), sum(self.events)
        self.events.clear()
        return n, s


def meshes(n: int = 20, lo: int = 1000, hi: int = 20000):
    """n meshes of n sizes, faces geometric from lo to hi: squares (2 m^2 faces) and tori
    (a x a/2 grid: a^2 faces) in turn."""
    out = []
    for i, f in enumerate(np.geomspace(lo, hi, n)):
        if i % 2 == 0:
            m = int(round(np.sqrt(f / 2)))
            out.append(shapes.square(m, jitter=0.2, seed=i))
        else:
            a = int(round(np.sqrt(f)))
            out.append(shapes.torus(a, a // 2))
    return out


def old_kernels(mesh, s0, s1, n_times: int):
    """0.2's JAX stage: the per-array kernels on the mesh's own shapes."""
    ev1, X1 = jnp.asarray(s1.evals, jnp.float32), jnp.asarray(s1.evecs, jnp.float32)
    ev0, X0 = jnp.asarray(s0.evals, jnp.float32), jnp.asarray(s0.evecs, jnp.float32)
    ts = jghks.time_scales(ev1, n_times)
    g = jghks.face_geometry(mesh, jnp.float32)
    inv = jghks.ghks_invariants(ev1, jghks.whitney_vectors(X1, g), ts, chunk=16384)
    norm = jghks.normalize_by_trace(inv, g.areas)
    per_vertex = [jghks.face_to_vertex(x, g.faces, g.areas, mesh.n_verts) for x in norm]
    out = (inv, norm, per_vertex, jghks.hks(ev0, X0, ts), jghks.hks_scaled(ev0, X0, ts))
    return jax.device_get(out)


def end_to_end(args) -> str:
    """One line: wall of signatures_batch from meshes (first, compiles included), then of the
    spectra alone, in this (fresh) process."""
    data = meshes(args.meshes)
    buckets = jghks.Buckets() if args.ratio is None else jghks.Buckets(ratio=args.ratio)
    t = time.perf_counter()
    jghks.signatures_batch(data, n_times=args.times, k=args.k, buckets=buckets)
    both = time.perf_counter() - t
    t = time.perf_counter()
    for mesh in data:
        spectra(mesh, args.k)
    alone = time.perf_counter() - t
    return (f"| end to end, fresh process: signatures_batch(meshes) | {alone:.2f} (spectra "
            f"alone) | | {both:.2f} (JAX stage adds {both - alone:.2f}, "
            f"{(both - alone) / alone:.2f}x the spectra) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="experiments/out/bench_pipeline", type=Path)
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--times", type=int, default=100)
    ap.add_argument("--meshes", type=int, default=20)
    ap.add_argument("--ratio", type=float, default=None,
                    help="Buckets.ratio (default: the library's default)")
    ap.add_argument("--end-to-end", action="store_true",
                    help="only the end-to-end line (run by the default mode in a fresh process)")
    args = ap.parse_args()
    if args.end_to_end:
        print(end_to_end(args))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    compiles = Compiles()
    buckets = jghks.Buckets() if args.ratio is None else jghks.Buckets(ratio=args.ratio)
    rows, totals = [], {"spectra": 0.0, "old": 0.0, "new": 0.0}
    counts = {"old": [0, 0.0], "new": [0, 0.0]}
    programs = set()
    for mesh in meshes(args.meshes):
        t = time.perf_counter()
        s0, s1 = spectra(mesh, args.k)
        t_spec = time.perf_counter() - t
        compiles.take()
        t = time.perf_counter()
        old_kernels(mesh, s0, s1, args.times)
        t_old = time.perf_counter() - t
        n_old, c_old = compiles.take()
        t = time.perf_counter()
        jghks.signatures_batch([(mesh, s0, s1)], n_times=args.times, k=args.k, buckets=buckets)
        t_new = time.perf_counter() - t
        n_new, c_new = compiles.take()
        shape = bucket_shape(mesh, buckets)
        programs.add(shape)
        for key, n, c in (("old", n_old, c_old), ("new", n_new, c_new)):
            counts[key][0] += n
            counts[key][1] += c
        totals["spectra"] += t_spec
        totals["old"] += t_old
        totals["new"] += t_new
        rows.append(f"| {mesh.name} | {mesh.n_verts} | {mesh.n_edges} | {mesh.n_faces} | "
                    f"{shape} | {t_spec:.2f} | {t_old:.2f} ({n_old}) | {t_new:.2f} ({n_new}) |")
        print(rows[-1], flush=True)
    spec = totals["spectra"]
    lines = [
        f"Machine: {cpu_model()}, Python {platform.python_version()}, JAX {jax.__version__} "
        f"on {jax.devices()[0].platform}, jghks {jghks.__version__}; float32; k = {args.k}, "
        f"{args.times} time scales; {len(rows)} meshes; buckets {buckets}.",
        "",
        "Seconds per mesh (compilations in brackets); the JAX columns include their compiles.",
        "",
        "| mesh | v | e | f | bucket (v, e, f) | spectra s | 0.2 kernels s | bucketed s |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "| | spectra | 0.2 kernels | bucketed |",
        "|---|---|---|---|",
        f"| seconds, all meshes | {spec:.2f} | {totals['old']:.2f} | {totals['new']:.2f} |",
        f"| JAX stage / spectra | 1 | {totals['old'] / spec:.2f} | {totals['new'] / spec:.2f} |",
        f"| compilations | | {counts['old'][0]} | {counts['new'][0]} (buckets: "
        f"{len(programs)}) |",
        f"| compile seconds | | {counts['old'][1]:.2f} | {counts['new'][1]:.2f} |",
    ]
    cmd = [sys.executable, __file__, "--end-to-end", "--k", str(args.k), "--times",
           str(args.times), "--meshes", str(args.meshes)]
    if args.ratio is not None:
        cmd += ["--ratio", str(args.ratio)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    lines.append(run.stdout.strip().splitlines()[-1] if run.returncode == 0 else
                 f"| end to end: failed ({run.stderr.strip().splitlines()[-1:]}) | | | |")
    text = "\n".join(lines)
    print("\n" + "\n".join(lines[-7:]))
    (args.out / "bench_pipeline.md").write_text(text + "\n")
    print(f"wrote {args.out / 'bench_pipeline.md'}")


if __name__ == "__main__":
    main()
