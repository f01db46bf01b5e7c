"""How the spectra and the signatures scale with the mesh: time and peak memory of each stage
from 40k vertices up, LaPy's Delta0 beside them, and the growth exponents fitted over the sizes.

Every measurement runs in a fresh process (its peak RSS is that process's, read by ``wait4``):

- ``spectra01``: both spectra (k pairs each), with the time and the resident memory (sampled every 20 ms) of each stage (assembly, the edge
  inertia count, the Delta0 solve, the harmonic + co-exact part, the final certificate; Delta0
  and the co-exact part run side by side, so the stages add up to more than the wall time),
  then the signatures in float32 (``signatures_batch`` on the solved spectra, 100 time scales)
  and the ``.npz`` of the primary arrays;
- ``spectrum0``: Delta0 alone;
- ``lapy``: LaPy's ``Solver(TriaMesh).eigs(k)`` (the baseline; skipped when LaPy is missing).

Meshes: icospheres (``--levels``: 6 -> 40,962 vertices, 7 -> 163,842, 8 -> 655,362) and, with
``--torus N``, an N x N/2 torus grid (genus 1, two harmonic forms; 1414 -> about 1M vertices).

    python experiments/bench_scale.py                       # levels 6 7, k = 100
    python experiments/bench_scale.py --levels 6 7 8 --torus 1414 --out experiments/results/bench_scale.md

Prints a table and writes it to ``--out`` (default ``experiments/results/bench_scale.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
# the code measured: this checkout, or the one a --baseline run names
sys.path.insert(0, os.environ.get("BENCH_ROOT", str(HERE.parent)))


def _mesh(spec: str):
    from jghks.mesh import shapes

    kind, n = spec.split(":")
    if kind == "icosphere":
        return shapes.icosphere(int(n))
    return shapes.torus(int(n), int(n) // 2)


class Memory:
    """Resident memory sampled every ``period`` seconds in a thread: the largest value seen
    while each stage ran (stages of two threads overlap: a sample counts for every stage
    running then), and the stages that were running at the process's peak."""

    def __init__(self, period: float = 0.02):
        import threading

        self.period, self.active, self.peaks = period, {}, {}
        self.peak, self.at_peak = 0, ()
        self._page = os.sysconf("SC_PAGE_SIZE")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def rss(self) -> int:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * self._page

    def _run(self):
        while not self._stop.wait(self.period):
            self.sample()

    def sample(self):
        r = self.rss()
        running = tuple(s for s, n in list(self.active.items()) if n)
        for s in running:
            self.peaks[s] = max(self.peaks.get(s, 0), r)
        if r > self.peak:
            self.peak, self.at_peak = r, running

    def enter(self, label):
        self.sample()
        self.active[label] = self.active.get(label, 0) + 1

    def leave(self, label):
        self.sample()
        self.active[label] -= 1

    def report(self) -> dict:
        self._stop.set()
        self.sample()
        return {"stage_peaks_gib": {s: v / 2**30 for s, v in self.peaks.items()},
                "sampled_peak_gib": self.peak / 2**30, "running_at_peak": list(self.at_peak)}


def _timed(module, name, stages, label=None, memory: Memory | None = None):
    """Wrap ``module.name`` so that its calls add to ``stages[label]`` (seconds) and, with
    ``memory``, to its per-stage peaks."""
    real = getattr(module, name)
    label = label or name

    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        if memory is not None:
            memory.enter(label)
        try:
            return real(*args, **kwargs)
        finally:
            stages[label] = stages.get(label, 0.0) + time.perf_counter() - t
            if memory is not None:
                memory.leave(label)

    setattr(module, name, wrapper)


def child(job: str, spec: str, k: int) -> dict:
    import numpy as np

    mesh = _mesh(spec)
    out = {"n_verts": mesh.n_verts, "n_edges": mesh.n_edges, "n_faces": mesh.n_faces}
    if job == "lapy":
        from lapy import Solver, TriaMesh

        t = time.perf_counter()
        Solver(TriaMesh(mesh.verts, mesh.faces)).eigs(k=k)
        out["seconds"] = time.perf_counter() - t
        return out
    import jghks
    import jghks.spectra.delta1 as d1
    import jghks.spectra.exact_sequence as es
    from jghks.spectra import inertia

    stages: dict[str, float] = {}
    if os.environ.get("BENCH_NO_PARDISO"):
        try:
            from jghks.linalg import pardiso

            pardiso.available = lambda: False
        except ImportError:  # a checkout without the optional PARDISO path
            pass
    if job == "compute":  # the whole pipeline in float64 and its file: what the estimate models
        from jghks.api import resources
        from jghks.files import contents

        import resource

        out["base_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        t = time.perf_counter()
        res = jghks.compute_signatures(mesh, k=k, n_times=100, memory_limit=float("inf"))
        path = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_scale_{os.getpid()}.npz"
        _write(path, res, contents, contents.PRIMARY)
        path.unlink()
        out["seconds"] = time.perf_counter() - t
        out["estimate_gib"] = resources.estimate_bytes(mesh.n_verts, mesh.n_edges, mesh.n_faces,
                                                       k, 100) / 2**30
        return out
    if job == "spectrum0":
        t = time.perf_counter()
        jghks.spectrum0(mesh, k)
        out["seconds"] = time.perf_counter() - t
        return out
    memory = Memory()
    _timed(es.laplacians, "laplacian0", stages, "assembly", memory)
    _timed(d1.laplacians, "laplacian1", stages, "assembly", memory)
    _timed(inertia, "count_below", stages, "edge count", memory)
    _timed(es, "solve0", stages, "Delta0 solve", memory)
    _timed(es, "_harmonic_and_coexact", stages, "co-exact part", memory)
    _timed(d1, "certify_delta1", stages, "certificate", memory)
    # finer stages for the memory table only (they run inside the ones above)
    from jghks.spectra import coexact, solve as pencil_solve
    from jghks.linalg import lanczos

    for module, name in ((coexact, "exact_forms"), (coexact, "merge"),
                         (pencil_solve, "canonical_signs"), (lanczos, "largest_eigenpairs")):
        _timed(module, name, {}, name, memory)
    t = time.perf_counter()
    s0, s1 = jghks.spectra01(mesh, k, k)
    out["seconds"] = time.perf_counter() - t
    out["split"] = s1.info.split
    import resource

    out["spectra_peak_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    out["rss_after_spectra_gib"] = memory.rss() / 2**30
    t = time.perf_counter()
    memory.enter("signatures (float32)")
    (res,) = jghks.signatures_batch([(mesh, s0, s1)], n_times=100, k=k)
    memory.leave("signatures (float32)")
    stages["signatures (float32)"] = time.perf_counter() - t
    from jghks.files import contents

    if not hasattr(res, "replace"):  # a checkout before Signatures held the primary arrays
        out["stages"] = stages
        return out

    t = time.perf_counter()
    memory.enter("write")
    full = res.replace(evals0=s0.evals, evals1=s1.evals, verts=mesh.verts,
                       vertex_map=np.arange(mesh.n_verts), face_map=np.arange(mesh.n_faces))
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_scale_{os.getpid()}.npz"
    _write(path, full, contents, [k_ for k_ in contents.PRIMARY if k_ != "metadata"])
    memory.leave("write")
    stages["write"] = time.perf_counter() - t
    path.unlink()
    out["stages"] = stages
    out.update(memory.report())
    return out


def _write(path, result, contents, keys) -> None:
    """The .npz as `jghks compute` writes it (each array cast and written in turn), or, in a
    checkout before that writer, by np.savez of the compacted arrays."""
    if hasattr(contents, "write_npz"):
        contents.write_npz(path, contents.compact_items(result, keys))
    else:
        import numpy as np

        np.savez(path, **contents.compact(result, keys))


def measure(job: str, spec: str, k: int, env: dict | None = None) -> dict | None:
    proc = subprocess.Popen([sys.executable, __file__, "--child", job, spec, str(k)],
                            stdout=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})
    text = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        print(f"  {job} on {spec}: exit {proc.returncode}", file=sys.stderr)
        return None
    out = json.loads(text.strip().splitlines()[-1])
    out["peak_gib"] = usage.ru_maxrss / 2**20  # KiB on Linux
    return out


def exponent(ns, ys) -> float | None:
    import numpy as np

    pts = [(n, y) for n, y in zip(ns, ys) if y]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(child(sys.argv[2], sys.argv[3], int(sys.argv[4])), default=float))
        return
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--levels", type=int, nargs="*", default=[6, 7])
    p.add_argument("--torus", type=int, nargs="*", default=[])
    p.add_argument("-k", type=int, default=100)
    p.add_argument("--no-lapy", action="store_true")
    p.add_argument("--baseline", default=None, metavar="DIR",
                   help="also measure spectra01 and spectrum0 of the checkout in DIR (e.g. a "
                        "clone of an earlier commit), interleaved with this one's")
    p.add_argument("--compute", action="store_true",
                   help="also run compute_signatures (float64, 100 time scales) and its .npz, "
                        "against the memory estimate")
    p.add_argument("--only", nargs="*", default=None,
                   help="run only these columns (labels as printed)")
    p.add_argument("--no-pardiso-column", action="store_true",
                   help="skip the spectra01 run with the optional PARDISO counts switched off")
    p.add_argument("--out", default=str(HERE / "results" / "bench_scale.md"))
    args = p.parse_args()
    specs = [f"icosphere:{lv}" for lv in args.levels] + [f"torus:{n}" for n in args.torus]
    rows = []
    for spec in specs:
        row = {"mesh": spec}
        jobs = [("spectra01", "spectra01", {}), ("spectrum0", "spectrum0", {})]
        if not args.no_pardiso_column:
            jobs.append(("spectra01 (no PARDISO)", "spectra01", {"BENCH_NO_PARDISO": "1"}))
        if args.baseline:
            jobs += [(f"baseline {name}", name, {"BENCH_ROOT": args.baseline})
                     for name in ("spectra01", "spectrum0")]
        if not args.no_lapy:
            jobs.append(("lapy", "lapy", {}))
        if args.compute:
            jobs.append(("compute", "compute", {}))
        if args.only is not None:
            jobs = [j for j in jobs if j[0] in args.only]
        for label, job, env in jobs:
            r = measure(job, spec, args.k, env)
            row[label] = r
            if r is not None:
                row.update(n_verts=r["n_verts"], n_edges=r["n_edges"])
            print(f"{spec} {label}: " + ("failed" if r is None else
                  f"{r['seconds']:.1f} s, peak {r['peak_gib']:.2f} GiB"), flush=True)
        rows.append(row)
    lines = _table(rows, args.k)
    text = "\n".join(lines)
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(f"`python experiments/bench_scale.py {' '.join(sys.argv[1:])}`\n\n"
                              + text + "\n")


def _table(rows, k) -> list[str]:
    def sec(r):
        return None if r is None else r["seconds"]

    def peak(r):
        return None if r is None else r["peak_gib"]

    stage_names = ["assembly", "edge count", "Delta0 solve", "co-exact part", "certificate",
                   "signatures (float32)", "write"]
    lines = [f"k = {k}; seconds (wall) and peak RSS of a fresh process per run; 'no PARDISO': "
             "the optional PARDISO counts off (SuperLU's); 'baseline': the --baseline checkout",
             "",
             "| mesh | vertices | edges | spectra01 | peak | no PARDISO | baseline spectra01 | "
             "baseline peak | spectrum0 | baseline spectrum0 | LaPy Delta0 | spectra01 / LaPy | "
             "spectra01 / spectrum0 | baseline / spectra01 | counts (vertex, edge) |",
             "|---|" + "---|" * 14]
    for row in rows:
        a, b, c = sec(row.get("spectra01")), sec(row.get("spectrum0")), sec(row.get("lapy"))
        base = sec(row.get("baseline spectra01"))
        split = (row.get("spectra01") or {}).get("split") or {}
        counts = split.get("inertia_counts", {})
        lines.append(
            f"| {row['mesh']} | {row.get('n_verts', '')} | {row.get('n_edges', '')} | "
            f"{_f(a)} | {_f(peak(row.get('spectra01')), ' GiB', 2)} | "
            f"{_f(sec(row.get('spectra01 (no PARDISO)')))} | {_f(base)} | "
            f"{_f(peak(row.get('baseline spectra01')), ' GiB', 2)} | {_f(b)} | "
            f"{_f(sec(row.get('baseline spectrum0')))} | {_f(c)} | {_ratio(a, c)} | "
            f"{_ratio(a, b)} | {_ratio(base, a)} | "
            f"{counts.get('vertex', '')}, {counts.get('edge', '')} |")
    lines += ["", "(counts: those of the split point; Delta0's own certificate adds one on "
              "vertices.)", "",
              "Stages of spectra01, then the signatures and the write (seconds; Delta0 and "
              "the co-exact part overlap):", "",
              "| mesh | " + " | ".join(stage_names) + " | peak after the spectra |",
              "|---|" + "---|" * (len(stage_names) + 1)]
    for row in rows:
        st = (row.get("spectra01") or {}).get("stages", {})
        sp_peak = (row.get("spectra01") or {}).get("spectra_peak_gib")
        lines.append(f"| {row['mesh']} | " + " | ".join(_f(st.get(s)) for s in stage_names)
                     + f" | {_f(sp_peak, ' GiB', 2)} |")
    mem_stages = ["edge count", "Delta0 solve", "co-exact part", "exact_forms", "merge",
                  "certificate", "signatures (float32)", "write"]
    if any((row.get("spectra01") or {}).get("stage_peaks_gib") for row in rows):
        lines += ["", "Resident memory of spectra01's run (GiB, sampled every 20 ms): the largest "
                  "value while each stage ran (Delta0 overlaps the edge count and the co-exact "
                  "part), the RSS after the spectra, and what ran at the peak:", "",
                  "| mesh | " + " | ".join(mem_stages) + " | after the spectra | at the peak |",
                  "|---|" + "---|" * (len(mem_stages) + 2)]
        for row in rows:
            r = row.get("spectra01") or {}
            st = r.get("stage_peaks_gib") or {}
            lines.append(f"| {row['mesh']} | " + " | ".join(_f(st.get(s), "", 2) for s in mem_stages)
                         + f" | {_f(r.get('rss_after_spectra_gib'), '', 2)} | "
                         + ", ".join(r.get("running_at_peak") or []) + " |")
    if any(row.get("compute") for row in rows):
        lines += ["", "compute_signatures (float64, 100 time scales) and its .npz: measured "
                  "peak against the up-front estimate (jghks.api.resources):", "",
                  "| mesh | seconds | peak | before the call | estimate | estimate / (peak - "
                  "before) |", "|---|---|---|---|---|---|"]
        for row in rows:
            r = row.get("compute")
            if r:
                grew = r["peak_gib"] - r["base_gib"]
                lines.append(f"| {row['mesh']} | {_f(r['seconds'])} | "
                             f"{_f(r['peak_gib'], ' GiB', 2)} | {_f(r['base_gib'], ' GiB', 2)} | "
                             f"{_f(r['estimate_gib'], ' GiB', 2)} | {r['estimate_gib'] / grew:.2f} |")
    ns = [row.get("n_verts") for row in rows]
    lines += ["", "Growth exponents (fit of log time, log peak memory against log vertices):", ""]
    for name, label, get in (("spectra01 time", "spectra01", sec),
                             ("spectra01 peak memory", "spectra01", peak),
                             ("spectrum0 time", "spectrum0", sec),
                             ("baseline spectra01 time", "baseline spectra01", sec),
                             ("LaPy Delta0 time", "lapy", sec)):
        e = exponent(ns, [get(r.get(label)) for r in rows])
        lines.append(f"- {name}: " + ("n/a" if e is None else f"n^{e:.2f}"))
    return lines


def _f(x, unit="", digits=1):
    return "" if x is None else f"{x:.{digits}f}{unit}"


def _ratio(a, b):
    return "" if a is None or b is None else f"{a / b:.2f}"


if __name__ == "__main__":
    main()
