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
import math
import sys
import warnings

# Only what the parser needs is imported here: `jghks --help` must not wait for numpy, scipy
# and JAX (2.4 s together); each command imports the stages it runs.
from ..options import (
    BC0_CHOICES, BC1_CHOICES, DEFAULT_BC0, DEFAULT_BC1, DEFAULT_HODGE0, DEFAULT_HODGE1_STIFFNESS,
    HODGE0_OPTIONS, HODGE1_KINDS, OUTPUT_KEYS, QUALITY,
)
from .._version import __version__
from . import commands, compile_cache
from .exits import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED
from .messages import cli_words


def _add_operator_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("-k", type=int, default=100, help="eigenpairs per operator (default 100)")
    p.add_argument("--bc0", choices=BC0_CHOICES, default=DEFAULT_BC0,
                   help=f"boundary condition of Delta0 (default {DEFAULT_BC0})")
    p.add_argument("--bc1", choices=BC1_CHOICES, default=DEFAULT_BC1,
                   help=f"boundary condition of Delta1 (default {DEFAULT_BC1})")
    p.add_argument("--hodge0", choices=HODGE0_OPTIONS, default=DEFAULT_HODGE0,
                   help="0-form star: 'mixed' (Meyer et al.'s Voronoi area, the default: "
                        "as accurate as the paper's and always positive), 'dec' (the paper's "
                        "circumcentric area, refused where <= 0), 'auto' ('dec' where positive, "
                        "else 'mixed' with a warning), 'barycentric' (pyFM, LaPy lump=True) or "
                        "'whitney' (the P1 mass, LaPy lump=False; with --hks-only)")
    p.add_argument("--hodge1-stiffness", choices=HODGE1_KINDS, default=DEFAULT_HODGE1_STIFFNESS,
                   help="1-form star on the stiffness side of Delta1 "
                        f"(default {DEFAULT_HODGE1_STIFFNESS})")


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


def _parse_count(text: str) -> int:
    """``--times``: a whole number >= 1 (the count of time scales)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--times is a count of time scales (e.g. 100), got {text!r}; explicit time scales "
            f"go in --ts (e.g. --ts {text})") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"--times must be >= 1, got {text!r}")
    return n


def _number(option: str, positive: bool = False):
    """An argparse type: a finite number (``positive``: > 0), refused in the option's words."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and (value > 0 or not positive)):
            raise argparse.ArgumentTypeError(
                f"{option} takes a {'positive ' if positive else ''}finite number, got {text!r}")
        return value

    return parse


def _count(option: str):
    """An argparse type: a whole number >= 1."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise argparse.ArgumentTypeError(f"{option} takes a whole number >= 1, got {text!r}")
        return value

    return parse


def _parse_ts(text: str):
    """``--ts``: a comma-separated list of positive, finite time scales (sorted)."""
    import numpy as np

    try:
        ts = np.array([float(x) for x in text.split(",") if x.strip()])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--ts takes a comma-separated list of time scales (e.g. 0.1,1,10), got {text!r}"
        ) from None
    if len(ts) == 0 or np.any(ts <= 0) or not np.all(np.isfinite(ts)):
        raise argparse.ArgumentTypeError("--ts: time scales must be positive and finite")
    return np.sort(ts)


def add_time_options(p: argparse.ArgumentParser) -> None:
    """``--times N`` (the count, by the Sun et al. rule on each spectrum) and ``--ts LIST``
    (explicit time scales for both signatures, which win over --times)."""
    p.add_argument("--times", type=_parse_count, default=100, metavar="N",
                   help="number of time scales, by the Sun et al. rule on each signature's own "
                        "spectrum (default 100)")
    p.add_argument("--ts", type=_parse_ts, default=None, metavar="T1,T2,...",
                   help="explicit time scales (L^2, comma-separated) for both signatures, in "
                        "place of --times")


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
    p.set_defaults(run=commands.run_check)
    p = sub.add_parser("spectra", help="summarize the Delta0 and Delta1 spectra of a mesh")
    p.add_argument("mesh", help="OBJ, OFF, PLY or STL file")
    _add_operator_options(p)
    _add_input_options(p)
    _add_memory_option(p)
    p.set_defaults(run=commands.run_spectra)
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
    add_time_options(p)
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
    p.add_argument("--ply", help="also write a PLY (MeshLab: the quality and colour "
                                 "of --quality; every signature at 8 time scales as properties "
                                 "named by their keys, e.g. hks_scaled_0)")
    p.add_argument("--vtu", help="also write a VTK .vtu (ParaView, pyvista): every signature at "
                                 "every time scale, point and cell arrays, components named by t")
    p.add_argument("--quality", choices=QUALITY,
                   default=None, help="the PLY's quality and colour (default trace; hks "
                                      "with --hks-only)")
    p.add_argument("--quality-time", type=_number("--quality-time", positive=True), default=None,
                   metavar="T",
                   help="time scale of --quality (nearest one; default the middle one)")
    p.add_argument("--png", help="also render a figure (see `jghks render`)")
    p.add_argument("--rows", default="trace,det,hks", help="rows of the --png figure")
    p.set_defaults(run=commands.run_compute)

    p = sub.add_parser("render", help="draw a figure from a `jghks compute` .npz file")
    p.add_argument("npz", help="a file written by `jghks compute`")
    p.add_argument("-o", "--output", required=True, help="the PNG file to write")
    p.add_argument("--rows", default="trace,det,hks",
                   help="comma-separated rows among trace, det, smaller, larger, hks "
                        "(default trace,det,hks)")
    p.add_argument("--panels", type=_count("--panels"), default=5,
                   help="time scales shown (default 5)")
    p.add_argument("--scale", choices=["row", "figure", "panel", "auto"], default="row",
                   help="colour scale: one per row (default, one colour bar per row), one for "
                        "the whole figure, one per panel, or auto (per row unless a row's "
                        "panels differ by more than 10x)")
    p.add_argument("--up", choices=["auto", "x", "y", "z"], default="auto",
                   help="the world axis drawn up (default auto: z for a shape that stands on "
                        "its lowest z points, such as TOSCA's, else y)")
    p.add_argument("--azimuth", type=_number("--azimuth"), default=None,
                   help="camera azimuth about the up axis, deg")
    p.add_argument("--elevation", type=_number("--elevation"), default=15.0,
                   help="camera elevation, deg")
    p.add_argument("--title", default=None)
    p.set_defaults(run=commands.run_render)

    p = sub.add_parser("view", help="look at a `jghks compute` .npz in polyscope: every "
                                    "signature, a slider over t (pip install 'jghks[view]')")
    p.add_argument("npz", help="a file written by `jghks compute`")
    p.add_argument("--backend", default=None, help=argparse.SUPPRESS)  # tests: openGL_mock
    p.add_argument("--frames", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(run=commands.run_view)

    p = sub.add_parser("demo", help="compute and draw both signatures on the meshes shipped "
                                    "with the package")
    p.add_argument("--out", default="jghks-demo", help="output folder (default ./jghks-demo)")
    p.add_argument("-k", type=int, default=100, help="eigenpairs per operator (default 100)")
    p.set_defaults(run=commands.run_demo, bc0="neumann", bc1="absolute", hodge0=DEFAULT_HODGE0,
                   shared_times=False,
                   hodge1_stiffness="whitney")

    from . import batch  # `jghks batch`: its own module (jghks/app/batch.py)

    batch.add_parser(sub, _add_operator_options, _add_input_options, add_time_options)
    return ap


def main(argv: list[str] | None = None) -> int:
    """The ``jghks`` program. Run as the program (``argv`` None: the console script, ``python -m
    jghks``), it keeps JAX's compiled programs in a user cache folder
    (:mod:`jghks.cli.compile_cache`; ``JGHKS_COMPILE_CACHE=off`` turns that off) and ends the
    process itself (:func:`_exit`); called with ``argv`` from Python, it returns the exit code
    and leaves the calling process's JAX configuration alone."""
    if argv is None:
        _exit(_run(None))
    return _run(argv)


def _exit(code: int) -> None:
    """End the program: exit handlers run and output is flushed, then the process ends without
    the interpreter's teardown of every module and array (0.35 s of a 5 s `jghks compute` on
    spot, measured; every file is committed, and every pool and thread joined, before this)."""
    import atexit
    import os

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    if argv is None and not getattr(args, "no_compile_cache", False):
        compile_cache.configure_environment()
    if getattr(args, "k", 1) < 1:
        print("jghks: error: -k must be at least 1", file=sys.stderr)
        return 2
    from ..operators.laplacians import HodgeFallbackWarning
    from ..spectra import SolverError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", HodgeFallbackWarning)
            warnings.showwarning = lambda msg, *a, **k: commands.progress(f"warning: {_one_line(msg)}")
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
