"""The ``jghks`` command (also ``python -m jghks``).

Errors are reported as one line on stderr, never a traceback. Exit status:

- 0: done (``check``: the mesh is usable as it is, or with ``--repair`` when that was given);
- 1: ``check`` only: the mesh is refused as it is, but ``--repair`` would make it usable;
- 2: bad input or usage (unreadable or defective mesh, bad option, too large for memory);
- 3: internal failure (the eigensolver failed a check, or an unexpected error: please report);
- 130: interrupted (Ctrl-C); no output file is left half-written.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from importlib import resources

from typing import TYPE_CHECKING

# Only what the parser needs is imported here: `jghks --help` must not wait for numpy, scipy
# and JAX (0.2: 2.4 s); each command imports the stages it runs.
from .._options import DEFAULT_HODGE0
from .._version import __version__
from .exits import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_NEEDS_REPAIR, EXIT_OK
from .files import atomic_path, check_outputs
from .keys import OUTPUT_KEYS
from .words import cli_words

if TYPE_CHECKING:
    from ..mesh import Mesh


# Meshes shipped in the package (credits in jghks/data/CREDITS.txt).
DEFAULT_MESHES = ("spot_low_resolution.obj", "hand_lowres.obj")


def packaged_mesh(name: str) -> Mesh:
    """Load one of the meshes shipped with the package by file name."""
    from ..mesh import load_mesh

    with resources.as_file(resources.files("jghks") / "data" / name) as path:
        return load_mesh(path)


def _progress(msg: str) -> None:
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
            f"  Delta0 ({bc0}, hodge0={s0.info['hodge0']}), {k} smallest, {t0:.2f} s:",
            "    " + fmt(s0.evals[:10]) + (" ..." if k > 10 else ""),
            f"    zero eigenvalues: {s0.n_zero()} (components: {mesh.n_components})",
            f"  Delta1 ({bc1}, hodge1_stiffness={stiffness}, hodge0={s1.info['hodge0']}), "
            f"{k} smallest, {t1:.2f} s:",
            "    " + fmt(s1.evals[:10]) + (" ..." if k > 10 else ""),
            f"    zero eigenvalues: {s1.n_zero()} (beta1: {mesh.betti1})"
            + ("" if bc1 == "absolute" else " [relative: counts relative cohomology]"),
        ]
    )


def _add_operator_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("-k", type=int, default=100, help="eigenpairs per operator (default 100)")
    p.add_argument("--bc0", choices=["neumann", "dirichlet"], default="neumann",
                   help="boundary condition of Delta0 (default neumann)")
    p.add_argument("--bc1", choices=["absolute", "relative"], default="absolute",
                   help="boundary condition of Delta1 (default absolute)")
    p.add_argument("--hodge0", choices=["mixed", "dec", "auto", "barycentric", "whitney"],
                   default=DEFAULT_HODGE0,
                   help="0-form star: 'mixed' (Meyer et al.'s Voronoi area, the default: "
                        "as accurate as the paper's and always positive), 'dec' (the paper's "
                        "circumcentric area, refused where <= 0), 'auto' ('dec' where positive, "
                        "else 'mixed' with a warning), 'barycentric' (pyFM, LaPy lump=True) or "
                        "'whitney' (the P1 mass, LaPy lump=False; with --hks-only)")
    p.add_argument("--hodge1-stiffness", "--stiffness-star1", choices=["whitney", "dec"],
                   default="whitney", action=_DeprecatedSpelling,
                   help="1-form star on the stiffness side of Delta1 (default whitney; "
                        "--stiffness-star1 is its deprecated 0.1 spelling)")


class _DeprecatedSpelling(argparse.Action):
    """Stores the value; the option's later spellings are deprecated: a note on stderr."""

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string in self.option_strings[1:]:
            _progress(f"note: {option_string} is deprecated and will be removed in jghks 0.3; "
                      f"use {self.option_strings[0]}")
        setattr(namespace, self.dest, values)


def _add_input_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repair", action="store_true",
                   help="repair the mesh first (merge duplicate vertices, drop degenerate and "
                        "duplicate faces and unreferenced vertices, cut non-manifold edges, "
                        "split pinched vertices, fix the orientation); each change is reported")
    p.add_argument("--largest-component", action="store_true",
                   help="keep only the connected component of largest area")


def _add_memory_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--memory-limit", type=_memory_gib, default=None, metavar="GIB",
                   help="refuse when the up-front memory estimate exceeds this many GiB "
                        "(default: the memory available on this machine)")


def _memory_gib(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"--memory-limit takes a positive number of GiB, "
                                         f"got {text!r}")
    return value * 2**30


def _load(args) -> Mesh:
    from ..mesh import largest_component, load_mesh

    report = lambda msg: _progress(f"warning: {cli_words(msg)}")  # noqa: E731
    mesh = load_mesh(args.mesh, repair=args.repair, report=report)
    if args.largest_component:
        mesh = largest_component(mesh, report=report)
    return mesh


def _cmd_check(args) -> int:
    from ..mesh import check_mesh

    report = check_mesh(args.mesh)
    print(report)
    if report.ok:
        return EXIT_OK
    if report.repairable:
        return EXIT_OK if args.repair else EXIT_NEEDS_REPAIR
    return EXIT_BAD_INPUT


def _cmd_spectra(args) -> int:
    from .resources import check_fits

    mesh = _load(args)
    check_fits(mesh.n_verts, mesh.n_edges, mesh.n_faces, args.k, 0, chunk=None,
                         limit=args.memory_limit, name=mesh.name)
    print(_spectra_summary(mesh, args.k, args.bc0, args.bc1, args.hodge0, args.hodge1_stiffness))
    return 0


def _parse_times(text: str):
    """'100' -> a count; '0.1,0.5,2' -> explicit time scales."""
    import numpy as np

    try:
        if "," not in text and "." not in text and "e" not in text.lower():
            n = int(text)
            if n < 1:
                raise ValueError
            return n
        ts = np.array([float(x) for x in text.split(",") if x.strip()])
    except ValueError:
        raise argparse.ArgumentTypeError(
            "--times takes a count (e.g. 100) or a comma-separated list (e.g. 0.1,1,10), "
            f"got {text!r}"
        ) from None
    if len(ts) == 0 or np.any(ts <= 0) or not np.all(np.isfinite(ts)):
        raise argparse.ArgumentTypeError("time scales must be positive and finite")
    return np.sort(ts)


def _save_npz(result: dict, path: str, args=None) -> None:
    """The arrays ``--keys`` asks for (default: the primary ones, :mod:`jghks.app.results`),
    big ones in float32 unless ``--float64``, uncompressed (zlib took 9.5 s of 14.8 on spot and
    saved 6 %), written to a temporary name and moved into place."""
    import numpy as np

    from . import results

    keys = results.parse_keys(getattr(args, "keys", None), "evals1" not in result)
    dtype = np.float64 if getattr(args, "float64", False) else np.float32
    data = results.compact(result, keys, dtype)
    tmp, commit, discard = atomic_path(path, suffix=".npz", clean_stale=True)
    try:
        np.savez(tmp, **data)
        commit()
    finally:
        discard()


def _compute(mesh: Mesh, args) -> dict:
    from .pipeline import compute_signatures

    if getattr(args, "hks_only", False):
        from .hks import compute_hks

        return compute_hks(mesh, k=args.k, ts=args.times, bc0=args.bc0, hodge0=args.hodge0,
                           progress=_progress, memory_limit=getattr(args, "memory_limit", None))
    if args.hodge0 == "whitney":
        raise ValueError("--hodge0 whitney (the P1 mass, LaPy's lump=False) is for the HKS "
                         "alone: add --hks-only, or use --hodge0 mixed, dec or barycentric")
    return compute_signatures(
        mesh, k=args.k, ts=args.times, bc0=args.bc0, bc1=args.bc1, hodge0=args.hodge0,
        hodge1_stiffness=args.hodge1_stiffness, shared_times=args.shared_times,
        progress=_progress,
        memory_limit=getattr(args, "memory_limit", None),
    )


def _cmd_compute(args) -> int:
    from . import exports, figures

    check_outputs({"-o/--output": (args.output, ".npz"), "--ply": (args.ply, ".ply"),
                   "--vtu": (args.vtu, ".vtu"), "--png": (args.png, ".png")},
                  (args.mesh,))  # before the long computation
    quality = args.quality or ("hks" if args.hks_only else "trace")
    if args.hks_only and quality != "hks":
        raise ValueError(f"--quality {quality}: an --hks-only result has the HKS alone")
    mesh = _load(args)
    _progress(mesh.summary())
    t = time.perf_counter()
    result = _compute(mesh, args)
    _save_npz(result, args.output, args)
    _progress(f"wrote {args.output} ({time.perf_counter() - t:.1f} s)")
    if args.ply:
        exports.write_ply(result, args.ply, quality=quality, quality_time=args.quality_time)
        _progress(f"wrote {args.ply} (quality: {quality})")
    if args.vtu:
        exports.write_vtu(result, args.vtu)
        _progress(f"wrote {args.vtu}")
    if args.png:
        rows = ("hks",) if args.hks_only else tuple(args.rows.split(","))
        figures.render(result, args.png, rows=rows, title=mesh.name)
        _progress(f"wrote {args.png}")
    return 0


def _read_result(path: str, command: str) -> dict:
    """A `jghks compute` .npz as a dict of arrays, or a ValueError saying why it is not one."""
    import numpy as np

    if not str(path).endswith(".npz"):
        raise ValueError(f"{path}: {command} reads the .npz file that `jghks compute` writes "
                         "(for a mesh: jghks compute MESH -o r.npz --png f.png)")
    try:
        with np.load(path) as data:
            result = {key: data[key] for key in data.files}
    except Exception as exc:  # noqa: BLE001 - OSError, BadZipFile, EOFError, pickled data
        raise ValueError(f"{path}: not a readable .npz file ({exc})") from exc
    missing = {"verts", "faces"} - set(result)
    if missing or not {"ts", "hks_ts"} & set(result):
        raise ValueError(f"{path}: not a jghks result (missing {sorted(missing) or ['ts']})")
    return result


def _cmd_view(args) -> int:
    from .viewer import view

    try:
        view(_read_result(args.npz, "view"), name=os.path.basename(args.npz), backend=args.backend,
             frames=args.frames)
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    return 0


def _cmd_render(args) -> int:
    import numpy as np

    from . import figures, results

    check_outputs({"-o/--output": (args.output, ".png")}, (args.npz,))
    result = _read_result(args.npz, "render")
    rows = tuple(args.rows.split(","))
    for row in rows:
        if row not in ("trace", "det", "smaller", "larger", "hks"):
            raise ValueError(f"--rows: unknown signature {row!r} (use trace, det, smaller, "
                             "larger, hks)")
    result = results.complete(result, [
        "hks_scaled" if row == "hks" else f"ghks_{row}_normalized" for row in rows])
    figures.render(result, args.output, rows=rows, n_panels=args.panels, scale=args.scale,
               azimuth=args.azimuth, elevation=args.elevation, title=args.title)
    _progress(f"wrote {args.output}")
    return 0


DEMO_ROWS = {
    "spot_low_resolution.obj": ("trace", "det", "hks"),
    "hand_lowres.obj": ("smaller", "larger", "trace", "det", "hks"),
}


def _cmd_demo(args) -> int:
    from . import figures

    os.makedirs(args.out, exist_ok=True)
    for name in DEFAULT_MESHES:
        mesh = packaged_mesh(name)
        _progress(mesh.summary())
        args.times = 100
        result = _compute(mesh, args)
        stem = os.path.join(args.out, os.path.splitext(name)[0])
        _save_npz(result, stem + ".npz")
        _progress(f"rendering {stem}.png")
        figures.render(result, stem + ".png", rows=DEMO_ROWS[name],
                   title=f"{name}: GHKS invariants and HKS (k={args.k})")
        print(f"{name}: Delta1 {result['evals1'][:4].round(4).tolist()} ..., "
              f"int tr K1 from {result['ghks_integrated_trace'][0]:.3g} to "
              f"{result['ghks_integrated_trace'][-1]:.3g} (beta1 = {mesh.betti1})")
    print(f"demo output (npz and png files) in {os.path.abspath(args.out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="jghks",
        description="Heat kernel signatures (HKS) and generalized 1-form heat kernel "
                    "signatures (GHKS) on triangle meshes.",
    )
    ap.add_argument("--version", action="version", version=f"jghks {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "check", help="diagnose a mesh: every defect, topology, and what --repair would do",
        description="Report everything the operators care about (non-manifold edges and "
                    "vertices, orientation, components, boundary loops, degenerate and duplicate "
                    "faces, duplicate and unreferenced vertices, non-finite coordinates, "
                    "polygons, non-positive circumcentric star0, non-Delaunay edges, genus and "
                    "beta1). Exit 0: usable as it is (with --repair: usable after repair); "
                    "1: usable only after --repair; 2: not usable.")
    p.add_argument("mesh", help="OBJ, OFF, PLY or STL file")
    p.add_argument("--repair", action="store_true",
                   help="exit 0 also when the mesh is usable after repair")
    p.set_defaults(run=_cmd_check)
    p = sub.add_parser("spectra", help="summarize the Delta0 and Delta1 spectra of a mesh")
    p.add_argument("mesh", help="OBJ, OFF, PLY or STL file")
    _add_operator_options(p)
    _add_input_options(p)
    _add_memory_option(p)
    p.set_defaults(run=_cmd_spectra)
    p = sub.add_parser(
        "compute", help="compute HKS and GHKS and write them to an .npz file",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Compute the Delta0 and Delta1 spectra, the HKS and the GHKS of a mesh.\n\n"
                    "Keys of the .npz file:\n" + "\n".join(
                        f"  {key:24s} {what}" for key, what in OUTPUT_KEYS.items())
                    + "\n  (<inv> is smaller, larger, trace or det)",
    )
    p.add_argument("mesh", help="OBJ, OFF, PLY or STL file")
    p.add_argument("-o", "--output", required=True, help="the .npz file to write")
    _add_operator_options(p)
    _add_input_options(p)
    _add_memory_option(p)
    p.add_argument("--times", type=_parse_times, default=100,
                   help="number of time scales (Sun et al. rule on the Delta1 spectrum) or a "
                        "comma-separated list (default 100)")
    p.add_argument("--shared-times", action="store_true",
                   help="the HKS on the GHKS's time scales (from Delta1) instead of its own "
                        "(the Sun et al. rule on Delta0, as pyFM)")
    p.add_argument("--hks-only", action="store_true",
                   help="the HKS alone: no Delta1 solve (allows --hodge0 whitney)")
    p.add_argument("--keys", default=None,
                   help="comma-separated keys to write, or 'all' (default: the primary ones, "
                        "from which render and load_signatures derive the rest)")
    p.add_argument("--float64", action="store_true",
                   help="write the big arrays in float64 (default float32)")
    p.add_argument("--ply", help="also write a PLY (MeshLab: vertex quality and colour of "
                                 "--quality; every signature at 8 time scales as properties)")
    p.add_argument("--vtu", help="also write a VTK .vtu (ParaView, pyvista): every signature at "
                                 "every time scale, point and cell arrays")
    p.add_argument("--quality", choices=["hks", "trace", "det", "smaller", "larger"],
                   default=None, help="the PLY's vertex quality and colour (default trace; hks "
                                      "with --hks-only)")
    p.add_argument("--quality-time", type=float, default=None, metavar="T",
                   help="time scale of --quality (nearest one; default the middle one)")
    p.add_argument("--png", help="also render a figure (see `jghks render`)")
    p.add_argument("--rows", default="trace,det,hks", help="rows of the --png figure")
    p.set_defaults(run=_cmd_compute)

    p = sub.add_parser("render", help="draw a figure from a `jghks compute` .npz file")
    p.add_argument("npz", help="a file written by `jghks compute`")
    p.add_argument("-o", "--output", required=True, help="the PNG file to write")
    p.add_argument("--rows", default="trace,det,hks",
                   help="comma-separated rows among trace, det, smaller, larger, hks "
                        "(default trace,det,hks)")
    p.add_argument("--panels", type=int, default=5, help="time scales shown (default 5)")
    p.add_argument("--scale", choices=["auto", "row", "panel"], default="auto",
                   help="colour scale shared per row, per panel, or auto (default)")
    p.add_argument("--azimuth", type=float, default=None, help="camera azimuth about +y, deg")
    p.add_argument("--elevation", type=float, default=15.0, help="camera elevation, deg")
    p.add_argument("--title", default=None)
    p.set_defaults(run=_cmd_render)

    p = sub.add_parser("view", help="look at a `jghks compute` .npz in polyscope: every "
                                    "signature, a slider over t (pip install 'jghks[view]')")
    p.add_argument("npz", help="a file written by `jghks compute`")
    p.add_argument("--backend", default=None, help=argparse.SUPPRESS)  # tests: openGL_mock
    p.add_argument("--frames", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(run=_cmd_view)

    p = sub.add_parser("demo", help="compute and draw both signatures on the meshes shipped "
                                    "with the package")
    p.add_argument("--out", default="jghks-demo", help="output folder (default ./jghks-demo)")
    p.add_argument("-k", type=int, default=100, help="eigenpairs per operator (default 100)")
    p.set_defaults(run=_cmd_demo, bc0="neumann", bc1="absolute", hodge0=DEFAULT_HODGE0,
                   shared_times=False,
                   hodge1_stiffness="whitney")

    from . import batch  # `jghks batch`: its own module (jghks/app/batch.py)

    batch.add_parser(sub, _add_operator_options, _add_input_options, _parse_times)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "k", 1) < 1:
        print("jghks: error: -k must be at least 1", file=sys.stderr)
        return 2
    from ..operators.laplacians import HodgeFallbackWarning
    from ..spectra import SolverError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", HodgeFallbackWarning)
            warnings.showwarning = lambda msg, *a, **k: _progress(f"warning: {_one_line(msg)}")
            return args.run(args)
    except (ValueError, OSError) as exc:
        print(f"jghks: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SolverError as exc:
        print(f"jghks: solver error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INTERNAL
    except KeyboardInterrupt:
        print("jghks: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print("jghks: error: out of memory; lower k or the number of time scales",
              file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as exc:  # the last line of defence: one line, never a traceback
        print(f"jghks: internal error: {type(exc).__name__}: {_one_line(exc)} (please report "
              "this with the mesh)", file=sys.stderr)
        return EXIT_INTERNAL


def _one_line(exc) -> str:
    """A message on one line, in the command line's words (:func:`cli_words`)."""
    return cli_words(" ".join(str(exc).split()))




if __name__ == "__main__":
    raise SystemExit(main())
