"""Benchmark of the JAX signature kernels (ghks, ghks_invariants, hks) against a plain NumPy einsum.

Synthetic float64 inputs (random arrays: the kernels' cost does not depend on the mesh) for every
combination of t in {16, 100} time scales, f in {20000, 100000} faces, k in {100, 300} eigenpairs
(v = f // 2 vertices for HKS). For each JAX kernel: the first call (trace + compile + run) and the
median / min of ``--repeats`` warm calls; achieved GFLOP/s and bytes moved, as fractions of this
machine's measured matmul peak and copy bandwidth; the ratio einsum / JAX.

First, the bound: each kernel over the equivalent GEMM (t, k) @ (k, 3f) measured in the same
run, float32, f = 80000, k = 300, t = 100 (OUT/bench_kernels_bound.md; alone with --bound-only).

Prints a markdown table and writes it to OUT/bench_kernels.md.

    python experiments/bench_kernels.py [--out experiments/out/bench_kernels] [--repeats 5] [--quick]
    python experiments/bench_kernels.py --bound-only
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)  # the script may do this; the library never does

import argparse  # noqa: E402
import gc  # noqa: E402
import itertools  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _machine import cpu_model  # noqa: E402 (experiments/ is on sys.path as a script)

import jghks  # noqa: E402

F8 = 8  # bytes per float64
EINSUM_BUDGET_S = 60.0  # a NumPy einsum config estimated above this is timed on a slice of faces
SLICE_TARGET_S = 10.0  # ... chosen so that one call on the slice takes about this long
PROBE_FACES = 2000  # faces of the one-call probe that estimates an einsum's full-size time


# ---------------------------------------------------------------------- helpers
def _blas_info() -> str:
    try:
        from threadpoolctl import threadpool_info

        parts = [
            f"{d.get('internal_api')} {d.get('version')} ({d.get('architecture')}, "
            f"{d.get('num_threads')} threads, {d.get('threading_layer')})"
            for d in threadpool_info()
            if d.get("user_api") == "blas"
        ]
        if parts:
            return "; ".join(parts) + " [threadpoolctl]"
    except Exception:  # noqa: BLE001
        pass
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{blas.get('name')} {blas.get('version')} [numpy.show_config]"
    except Exception:  # noqa: BLE001
        return "?"


def _time_calls(fn, n: int) -> list[float]:
    """Wall time of n calls of fn(), each blocked until its result is ready."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
        del out
    return times


def measure_peaks(repeats: int) -> dict:
    n = 2000
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    flops = 2.0 * n**3
    a @ b  # warm-up (thread pool start)
    np_t = statistics.median(_time_calls(lambda: a @ b, repeats))

    ja, jb = jnp.asarray(a), jnp.asarray(b)
    mm = jax.jit(jnp.matmul)
    jax.block_until_ready(mm(ja, jb))  # compile
    jx_t = statistics.median(_time_calls(lambda: mm(ja, jb), repeats))
    del a, b, ja, jb

    src = np.ones(50_000_000)  # 400 MB
    dst = np.zeros_like(src)  # touched, so the copy does not pay page faults
    np.copyto(dst, src)
    cp_t = statistics.median(_time_calls(lambda: np.copyto(dst, src), repeats))
    bw = 2 * src.nbytes / cp_t
    del src, dst
    gc.collect()
    return {
        "numpy_gflops": flops / np_t / 1e9,
        "jax_gflops": flops / jx_t / 1e9,
        "bw": bw,
        "bw_gbs": bw / 1e9,
    }


# ---------------------------------------------------------------------- einsum baselines
def einsum_ghks(evals, vectors, ts):
    W = np.exp(-np.outer(ts, evals))
    return np.einsum("tk,kfa,kfb->tfab", W, vectors, vectors)


def einsum_hks(evals, evecs, ts):
    W = np.exp(-np.outer(ts, evals))
    return np.einsum("tk,vk->tv", W, evecs**2)


def time_einsum(fn, evals, arr, ts, axis: int, n_full: int, repeats: int):
    """Time a NumPy einsum over `n_full` entries along `axis` (faces or vertices) of `arr`.

    A one-call probe on PROBE_FACES entries estimates the full-size time. Under EINSUM_BUDGET_S
    the full size is timed min(repeats, budget // estimate) times (at least once); above it,
    a slice sized for about SLICE_TARGET_S a call is timed and scaled linearly to n_full.
    Returns (median_s, min_s, n_calls, note)."""

    def sliced(m):
        idx = [slice(None)] * arr.ndim
        idx[axis] = slice(0, m)
        return np.ascontiguousarray(arr[tuple(idx)])

    m_probe = min(PROBE_FACES, n_full)
    probe = sliced(m_probe)
    t_probe = _time_calls(lambda: fn(evals, probe, ts), 1)[0]
    del probe
    est = t_probe * n_full / m_probe
    if est <= EINSUM_BUDGET_S:
        n_calls = max(1, min(repeats, int(EINSUM_BUDGET_S // max(est, 1e-9))))
        times = _time_calls(lambda: fn(evals, arr, ts), n_calls)
        return statistics.median(times), min(times), n_calls, ""
    m = int(min(n_full, max(m_probe, m_probe * SLICE_TARGET_S / t_probe)))
    part = sliced(m)
    n_calls = max(1, min(repeats, int(EINSUM_BUDGET_S // (t_probe * m / m_probe))))
    times = _time_calls(lambda: fn(evals, part, ts), n_calls)
    del part
    scale = n_full / m
    note = f"scaled x{scale:.2f} from {m} (est. {est:.0f} s full)"
    return statistics.median(times) * scale, min(times) * scale, n_calls, note


# ---------------------------------------------------------------------- the GEMM bound
def gemm_bound(t: int, f: int, k: int, repeats: int, dtype=jnp.float32) -> list[str]:
    """Each kernel's median time over the equivalent GEMM (t, k) @ (k, 3 f) in the same run
    (the bound: the heat-kernel sum over the three distinct entries of v v^T), float32 by
    default; the GEMM is timed before and after the kernels and the smaller median kept.
    Inputs are random (the cost does not depend on the mesh) but the face -> edge incidence has
    a mesh's locality (edges numbered along the faces)."""
    rng = np.random.default_rng(0)
    e = 3 * f // 2
    put = lambda x: jax.device_put(np.asarray(x, dtype))  # noqa: E731
    A, B = put(rng.standard_normal((t, k))), put(rng.standard_normal((k, 3 * f)))
    evals = put(np.sort(rng.uniform(0.1, 100.0, k)))
    ts = put(np.geomspace(1e-2, 10.0, t))
    vec = put(rng.standard_normal((k, f, 2)))
    by_face = put(rng.standard_normal((f, 2, k)))
    evecs = put(rng.standard_normal((e, k)))
    i = np.arange(f)
    edges = np.stack([3 * i // 2 % e, (3 * i // 2 + 1) % e, (3 * i // 2 + 2 + i % 7) % e], 1)
    geometry = jghks.FaceGeometry(
        frames=put(rng.standard_normal((f, 2, 3))), grads=put(rng.standard_normal((f, 3, 2))),
        face_edges=jax.device_put(edges.astype(np.int32)),
        face_signs=put(rng.choice([-1.0, 1.0], (f, 3))), areas=put(np.ones(f)),
        faces=jax.device_put(np.zeros((f, 3), np.int32)), vertex_areas=put(np.ones(f // 2)),
        slot_faces=jax.device_put(np.zeros((8, f // 2), np.int32)),
        slot_weights=put(np.zeros((8, f // 2))), slot_owner=jax.device_put(np.zeros(0, np.int32)))
    gemm = jax.jit(jnp.matmul)
    kernels = {
        "ghks_invariants (k, f, 2)": lambda: jghks.ghks_invariants(evals, vec, ts),
        "ghks_invariants_by_face (f, 2, k)":
            lambda: jghks.ghks_invariants_by_face(evals, by_face, ts),
        "whitney_vectors -> (k, f, 2)": lambda: jghks.whitney_vectors(evecs, geometry),
        "whitney_by_face -> (f, 2, k)": lambda: jghks.whitney_by_face(evecs, geometry),
        "whitney_by_face + ghks_invariants_by_face": lambda: jghks.ghks_invariants_by_face(
            evals, jghks.whitney_by_face(evecs, geometry), ts),
    }

    def median(fn):
        jax.block_until_ready(fn())  # compile
        return statistics.median(_time_calls(fn, repeats))

    # what memory costs here: the same elementwise op on the (f, 2, k) array, into a fresh
    # output (XLA allocates one per call; on Linux every page of it is faulted in on first
    # touch) and in place (the input donated: the pages are already mapped)
    double = jax.jit(lambda x: x * 2.0)
    in_place = jax.jit(lambda x: x * 2.0, donate_argnums=0)
    state = {"x": by_face + 0}

    def donated():
        state["x"] = in_place(state["x"])
        return state["x"]

    kernels["x * 2 on (f, 2, k), fresh output"] = lambda: double(by_face)
    kernels["x * 2 on (f, 2, k), in place (donated)"] = donated
    g0 = median(lambda: gemm(A, B))
    rows = [(name, median(fn)) for name, fn in kernels.items()]
    g = min(g0, median(lambda: gemm(A, B)))
    tunables = os.environ.get("GLIBC_TUNABLES", "not set")
    out = [f"GLIBC_TUNABLES: {tunables}.", "",
           f"GEMM bound: t = {t}, f = {f}, k = {k}, {np.dtype(dtype).name}; equivalent GEMM "
           f"(t, k) @ (k, 3f) {g:.4f} s ({2 * t * k * 3 * f / g / 1e9:.0f} GFLOP/s), median of "
           f"{repeats}; ratio = kernel / GEMM.", "",
           "| kernel | median s | ratio to the GEMM |", "|---|---|---|"]
    out += [f"| {name} | {sec:.4f} | {sec / g:.2f} |" for name, sec in rows]
    print("\n".join(out), flush=True)
    return out + [""]


# ---------------------------------------------------------------------- main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="experiments/out/bench_kernels", type=Path)
    ap.add_argument("--repeats", type=int, default=5, help="warm calls per kernel (default 5)")
    ap.add_argument("--quick", action="store_true", help="only t=16, f=20000, k=100 (smoke test)")
    ap.add_argument("--bound-only", action="store_true",
                    help="only the GEMM-bound table (f=80000, k=300, t=100, float32)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    repeats = max(1, args.repeats)
    bound = gemm_bound(*((16, 20000, 100) if args.quick else (100, 80000, 300)), repeats)
    (args.out / "bench_kernels_bound.md").write_text(
        f"Machine: {cpu_model()}, os.cpu_count()={os.cpu_count()}, JAX {jax.__version__}, "
        f"jghks {jghks.__version__}\n\n" + "\n".join(bound) + "\n")
    if args.bound_only:
        print(f"wrote {args.out / 'bench_kernels_bound.md'}")
        return

    configs = [(16, 20000, 100)] if args.quick else list(
        itertools.product((16, 100), (20000, 100000), (100, 300))
    )

    peaks = measure_peaks(repeats)
    peak = max(peaks["numpy_gflops"], peaks["jax_gflops"])
    bw = peaks["bw"]
    env = ", ".join(
        f"{v}={os.environ[v]}" for v in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE") if v in os.environ
    ) or "OPENBLAS_CORETYPE, OPENBLAS_L2_SIZE not set"
    header = [
        f"Machine: {platform.machine()} / platform.processor()={platform.processor()!r} "
        f"/ {cpu_model()}, os.cpu_count()={os.cpu_count()}, Python {platform.python_version()}",
        f"NumPy {np.__version__}, BLAS: {_blas_info()}",
        f"JAX {jax.__version__} (jaxlib {_jaxlib_version()}), "
        f"devices {jax.devices()}, x64 on; jghks {jghks.__version__}",
        f"Environment: {env}",
        f"Peak (median of {repeats}): float64 2000x2000 @ 2000x2000 NumPy "
        f"{peaks['numpy_gflops']:.1f} GFLOP/s, jax.numpy {peaks['jax_gflops']:.1f} GFLOP/s "
        f"-> peak = {peak:.1f} GFLOP/s (the larger); bandwidth: copy of a 400 MB array, "
        f"(read + written) / s = {peaks['bw_gbs']:.1f} GB/s.",
        "",
        "Flops counted: ghks, ghks_invariants and einsum tfab: 2*t*k*f*4 (the (t,k) @ (k,f*2*2) "
        "matmul; the outer products and the invariants are not counted); hks and einsum tv: "
        "2*t*k*v. Bytes moved (8 B/float64): inputs read + outputs written: ghks "
        "8*(k+t+2kf+4tf) (output (t,f,2,2)); ghks_invariants the same (4 outputs (t,f)); "
        "hks 8*(k+t+vk+tv). Intermediates (e.g. the k*f*4 outer products) are not counted.",
        "JAX: first call = trace + compile + run; median / min of "
        f"{repeats} warm calls (block_until_ready). ghks_invariants with chunk=16384. "
        "einsum: np.einsum (optimize=False, the default; W = exp(-outer(ts, evals)) and "
        "phi**2 computed inside the timed call), "
        f"timed min({repeats}, {EINSUM_BUDGET_S:.0f} s // estimate) times (>= 1, column n); a "
        f"config estimated above {EINSUM_BUDGET_S:.0f} s (from a {PROBE_FACES}-face probe) is timed "
        "on a slice of faces/vertices and scaled linearly (see note). "
        "einsum/jax = einsum median / JAX median (ghks_invariants is compared with the "
        "tfab einsum, which computes the tensors, not the invariants).",
        "",
    ]
    print("\n".join(header), flush=True)

    cols = [
        "kernel", "t", "f", "k", "v", "first call s", "median s", "min s", "n", "GFLOP",
        "GFLOP/s", "% peak", "MB moved", "GB/s", "% BW", "einsum/jax", "note",
    ]
    table = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    print("\n".join(table), flush=True)

    def row(name, t, f, k, v, first, med, mn, n, flops, nbytes, ratio, note=""):
        cells = [
            name, t, f, k, v if v else "",
            "" if first is None else f"{first:.3f}",
            f"{med:.4f}", f"{mn:.4f}", n,
            f"{flops / 1e9:.2f}",
            f"{flops / med / 1e9:.2f}",
            f"{100 * flops / med / 1e9 / peak:.1f}",
            f"{nbytes / 1e6:.0f}",
            f"{nbytes / med / 1e9:.2f}",
            f"{100 * nbytes / med / bw:.1f}",
            "" if ratio is None else f"{ratio:.1f}",
            note,
        ]
        line = "| " + " | ".join(str(c) for c in cells) + " |"
        table.append(line)
        print(line, flush=True)

    rng = np.random.default_rng(42)
    for t, f, k in configs:
        v = f // 2
        ts_np = np.geomspace(1e-3, 1.0, t)
        evals_np = np.sort(rng.uniform(0.0, 1000.0, k))
        vec_np = rng.standard_normal((k, f, 2))
        ts, evals, vec = jnp.asarray(ts_np), jnp.asarray(evals_np), jnp.asarray(vec_np)
        jax.block_until_ready(vec)

        flops_g = 2.0 * t * k * f * 4
        bytes_g = F8 * (k + t + 2 * k * f + 4 * t * f)

        # NumPy einsum baseline for the (t, f, 2, 2) tensors
        e_med, e_min, e_n, e_note = time_einsum(
            einsum_ghks, evals_np, vec_np, ts_np, axis=1, n_full=f, repeats=repeats
        )
        gc.collect()

        # JAX ghks
        jfn = lambda: jghks.ghks(evals, vec, ts)  # noqa: E731
        first = _time_calls(jfn, 1)[0]
        times = _time_calls(jfn, repeats)
        g_med = statistics.median(times)
        row("jax ghks", t, f, k, None, first, g_med, min(times), repeats, flops_g, bytes_g,
            e_med / g_med)
        gc.collect()

        # JAX ghks_invariants (memory-bounded)
        jfn = lambda: jghks.ghks_invariants(evals, vec, ts, chunk=16384)  # noqa: E731
        first = _time_calls(jfn, 1)[0]
        times = _time_calls(jfn, repeats)
        i_med = statistics.median(times)
        row("jax ghks_invariants", t, f, k, None, first, i_med, min(times), repeats, flops_g,
            bytes_g, e_med / i_med)
        gc.collect()

        row("numpy einsum tfab", t, f, k, None, None, e_med, e_min, e_n, flops_g, bytes_g, None,
            e_note)
        del vec, vec_np
        gc.collect()

        # HKS
        phi_np = rng.standard_normal((v, k))
        phi = jnp.asarray(phi_np)
        jax.block_until_ready(phi)
        flops_h = 2.0 * t * k * v
        bytes_h = F8 * (k + t + v * k + t * v)
        h_emed, h_emin, h_en, h_note = time_einsum(
            einsum_hks, evals_np, phi_np, ts_np, axis=0, n_full=v, repeats=repeats
        )
        gc.collect()
        jfn = lambda: jghks.hks(evals, phi, ts)  # noqa: E731
        first = _time_calls(jfn, 1)[0]
        times = _time_calls(jfn, repeats)
        h_med = statistics.median(times)
        row("jax hks", t, f, k, v, first, h_med, min(times), repeats, flops_h, bytes_h,
            h_emed / h_med)
        row("numpy einsum tv", t, f, k, v, None, h_emed, h_emin, h_en, flops_h, bytes_h, None,
            h_note)
        del phi, phi_np, ts, evals
        gc.collect()

    path = args.out / "bench_kernels.md"
    cmd = "python experiments/bench_kernels.py " + " ".join(
        [f"--out {args.out}", f"--repeats {repeats}"] + (["--quick"] if args.quick else [])
    )
    path.write_text("\n".join([f"Command: `{cmd}`", ""] + header + table) + "\n")
    print(f"\nwrote {path}", flush=True)


def _jaxlib_version() -> str:
    try:
        import jaxlib

        return jaxlib.__version__
    except Exception:  # noqa: BLE001
        return "?"


if __name__ == "__main__":
    main()
