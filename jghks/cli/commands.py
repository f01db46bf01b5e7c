"""What each ``jghks`` sub-command does (the parser and the error handling are in
:mod:`jghks.cli.main`); each imports the stages it runs, so that `jghks --help` stays fast."""

from __future__ import annotations

import os
import sys
import time
from importlib import resources
from typing import TYPE_CHECKING

from .exits import EXIT_BAD_INPUT, EXIT_NEEDS_REPAIR, EXIT_OK
from ..files.atomic import atomic_path, check_outputs
from .messages import cli_words

if TYPE_CHECKING:
    from ..mesh import Mesh


# Meshes shipped in the package (credits in jghks/data/CREDITS.txt).
DEFAULT_MESHES = ("spot_low_resolution.obj", "hand_lowres.obj")


def packaged_mesh(name: str) -> Mesh:
    """Load one of the meshes shipped with the package by file name."""
    from ..mesh import load_mesh

    with resources.as_file(resources.files("jghks") / "data" / name) as path:
        return load_mesh(path)


def progress(msg: str) -> None:
    print(f"[jghks] {msg}", file=sys.stderr, flush=True)


def _spectra_summary(mesh: Mesh, k: int, bc0: str, bc1: str, hodge0: str, stiffness: str) -> str:
    from ..operators.laplacians import resolve_hodge0
    from ..spectra import spectrum0, spectrum1

    hodge0 = resolve_hodge0(mesh, hodge0)  # once, so a fallback is reported once
    t = time.perf_counter()
    s0 = spectrum0(mesh, k, bc=bc0, hodge0=hodge0)
    t0 = time.perf_counter() - t
    t = time.perf_counter()
    s1 = spectrum1(mesh, k, bc=bc1, hodge0=hodge0, hodge1_stiffness=stiffness)
    t1 = time.perf_counter() - t
    fmt = lambda v: ", ".join(f"{x:.5g}" for x in v)  # noqa: E731
    return "\n".join(
        [
            mesh.summary(),
            f"  Delta0 ({bc0}, hodge0={s0.info.hodge0}), {k} smallest, {t0:.2f} s:",
            "    " + fmt(s0.evals[:10]) + (" ..." if k > 10 else ""),
            f"    zero eigenvalues: {s0.n_zero()} (components: {mesh.n_components})",
            f"  Delta1 ({bc1}, hodge1_stiffness={stiffness}, hodge0={s1.info.hodge0}), "
            f"{k} smallest, {t1:.2f} s:",
            "    " + fmt(s1.evals[:10]) + (" ..." if k > 10 else ""),
            f"    zero eigenvalues: {s1.n_zero()} (beta1: {mesh.betti1})"
            + ("" if bc1 == "absolute" else " [relative: counts relative cohomology]"),
        ]
    )


def _load(args) -> Mesh:
    from ..mesh import largest_component, load_mesh

    report = lambda msg: progress(f"warning: {cli_words(msg)}")  # noqa: E731
    mesh = load_mesh(args.mesh, repair=args.repair, report=report)
    if args.largest_component:
        mesh = largest_component(mesh, report=report)
    return mesh


def run_check(args) -> int:
    from ..mesh import check_mesh

    report = check_mesh(args.mesh)
    print(report)
    if report.ok:
        return EXIT_OK
    if report.repairable:
        return EXIT_OK if args.repair else EXIT_NEEDS_REPAIR
    return EXIT_BAD_INPUT


def run_spectra(args) -> int:
    from ..api.resources import check_fits

    mesh = _load(args)
    check_fits(mesh.n_verts, mesh.n_edges, mesh.n_faces, args.k, 0, chunk=None,
                         limit=args.memory_limit, name=mesh.name)
    print(_spectra_summary(mesh, args.k, args.bc0, args.bc1, args.hodge0, args.hodge1_stiffness))
    return 0


def _float_type(args):
    """The float type of the big arrays of every file `compute` writes (.npz, VTU, PLY)."""
    import numpy as np

    return np.float64 if getattr(args, "float64", False) else np.float32


def _save_npz(result: dict, path: str, args=None) -> None:
    """The arrays ``--keys`` asks for (default: the primary ones, :mod:`jghks.files.contents`),
    big ones in float32 unless ``--float64``, uncompressed (zlib took 9.5 s of 14.8 on spot and
    saved 6 %), written to a temporary name and moved into place."""
    from ..files import contents as results

    keys = results.parse_keys(getattr(args, "keys", None), "evals1" not in result)
    tmp, commit, discard = atomic_path(path, suffix=".npz", clean_stale=True)
    try:  # each array cast and written in turn: one float32 copy at a time
        results.write_npz(tmp, results.compact_items(result, keys, _float_type(args)))
        commit()
    finally:
        discard()


def _compute(mesh: Mesh, args) -> dict:
    from ..api.compute import compute_signatures

    if getattr(args, "hks_only", False):
        from ..api.compute_hks import compute_hks

        return compute_hks(mesh, k=args.k, ts=args.ts, n_times=args.times, bc0=args.bc0,
                           hodge0=args.hodge0,
                           progress=progress, memory_limit=getattr(args, "memory_limit", None))
    if args.hodge0 == "whitney":
        raise ValueError("--hodge0 whitney (the P1 mass, LaPy's lump=False) is for the HKS "
                         "alone: add --hks-only, or use --hodge0 mixed, dec or barycentric")
    return compute_signatures(
        mesh, k=args.k, ts=args.ts, n_times=args.times, bc0=args.bc0, bc1=args.bc1,
        hodge0=args.hodge0,
        hodge1_stiffness=args.hodge1_stiffness, shared_times=args.shared_times,
        progress=progress,
        memory_limit=getattr(args, "memory_limit", None),
    )


def run_compute(args) -> int:
    from ..files import exports
    from . import render as figures

    check_outputs({"-o/--output": (args.output, ".npz"), "--ply": (args.ply, ".ply"),
                   "--vtu": (args.vtu, ".vtu"), "--png": (args.png, ".png")},
                  (args.mesh,))  # before the long computation
    quality = args.quality or ("hks" if args.hks_only else "trace")
    if args.hks_only and quality != "hks":
        raise ValueError(f"--quality {quality}: an --hks-only result has the HKS alone")
    mesh = _load(args)
    progress(mesh.summary())
    t = time.perf_counter()
    result = _compute(mesh, args)
    dtype = _float_type(args)
    if args.ply or args.vtu:  # every file checked before any is written
        exports.check_range(result, dtype)
    _save_npz(result, args.output, args)
    progress(f"wrote {args.output} ({time.perf_counter() - t:.1f} s)")
    if args.ply:
        exports.write_ply(result, args.ply, quality=quality, quality_time=args.quality_time,
                          dtype=dtype)
        progress(f"wrote {args.ply} (quality: {quality})")
    if args.vtu:
        exports.write_vtu(result, args.vtu, dtype=dtype)
        progress(f"wrote {args.vtu}")
    if args.png:
        rows = ("hks",) if args.hks_only else tuple(args.rows.split(","))
        figures.render(result, args.png, rows=rows, title=mesh.name)
        progress(f"wrote {args.png}")
    return 0


def _read_result(path: str, command: str) -> dict:
    """A `jghks compute` .npz as a dict of arrays, or a ValueError saying why it is not one."""
    import numpy as np

    if not str(path).endswith(".npz"):
        raise ValueError(f"{path}: {command} reads the .npz file that `jghks compute` writes "
                         "(for a mesh: jghks compute MESH -o r.npz --png f.png)")
    import zipfile

    try:
        # numpy reads each array's bytes without reaching the end of its zip member, where
        # zipfile checks the CRC: a flipped bit inside an array would load silently
        with zipfile.ZipFile(path) as z:
            damaged = z.testzip()
        if damaged is not None:
            raise ValueError(f"the checksum of {damaged} does not match (a damaged file)")
        with np.load(path) as data:
            result = {key: data[key] for key in data.files}
    except Exception as exc:  # noqa: BLE001 - OSError, BadZipFile, EOFError, pickled data
        raise ValueError(f"{path}: not a readable .npz file ({exc})") from exc
    missing = {"verts", "faces"} - set(result)
    if missing or not {"ts", "hks_ts"} & set(result):
        raise ValueError(f"{path}: not a jghks result (missing {sorted(missing) or ['ts']})")
    from ..files.contents import check_consistent

    check_consistent(result, os.path.basename(str(path)))
    return result


def run_view(args) -> int:
    from .viewer import view

    try:
        view(_read_result(args.npz, "view"), name=os.path.basename(args.npz), backend=args.backend,
             frames=args.frames)
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    return 0


def run_render(args) -> int:
    from . import render as figures
    from ..files import contents as results

    check_outputs({"-o/--output": (args.output, ".png")}, (args.npz,))
    result = _read_result(args.npz, "render")
    rows = tuple(args.rows.split(","))
    for row in rows:
        if row not in ("trace", "det", "smaller", "larger", "hks"):
            raise ValueError(f"--rows: unknown signature {row!r} (use trace, det, smaller, "
                             "larger, hks)")
    result = results.complete(result, [_render_key(row, result) for row in rows])
    figures.render(result, args.output, rows=rows, n_panels=args.panels, scale=args.scale,
               azimuth=args.azimuth, elevation=args.elevation, title=args.title, up=args.up)
    progress(f"wrote {args.output}")
    return 0


def _render_key(row: str, result: dict) -> str:
    """The array a `render` row draws: the HKS, a GHKS invariant per face (normalized), or, in
    a per-vertex file (``--keys ..._vertex``), its vertex average."""
    from ..files import contents as results

    if row == "hks":
        return "hks_scaled"
    face, vertex = f"ghks_{row}_normalized", f"ghks_{row}_vertex"
    if results.derivable(face, result) or not results.derivable(vertex, result):
        return face  # complete() names what is missing when neither is there
    return vertex


#: The rows of both demo figures (one layout for both meshes).
DEMO_ROWS = ("smaller", "larger", "trace", "det", "hks")


def run_demo(args) -> int:
    from . import render as figures

    os.makedirs(args.out, exist_ok=True)
    for name in DEFAULT_MESHES:
        mesh = packaged_mesh(name)
        progress(mesh.summary())
        args.times, args.ts = 100, None
        result = _compute(mesh, args)
        stem = os.path.join(args.out, os.path.splitext(name)[0])
        _save_npz(result, stem + ".npz")
        progress(f"rendering {stem}.png")
        figures.render(result, stem + ".png", rows=DEMO_ROWS,
                   title=f"{name}: GHKS invariants and HKS (k={args.k})")
        print(f"{name}: Delta1 {result['evals1'][:4].round(4).tolist()} ..., "
              f"int tr K1 from {result['ghks_integrated_trace'][0]:.3g} to "
              f"{result['ghks_integrated_trace'][-1]:.3g} (beta1 = {mesh.betti1})")
    print(f"demo output (npz and png files) in {os.path.abspath(args.out)}")
    return 0
