"""The ``jghks`` command (also ``python -m jghks``).

Errors are reported as one line on stderr with a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from importlib import resources

from . import __version__
from .laplacians import HodgeFallbackWarning, resolve_hodge0
from .mesh import Mesh, load_mesh
from .spectra import SolverError, spectrum0, spectrum1

# Meshes shipped in the package (credits in jghks/data/CREDITS.txt).
DEFAULT_MESHES = ("spot_low_resolution.obj", "hand_lowres.obj")


def packaged_mesh(name: str) -> Mesh:
    """Load one of the meshes shipped with the package by file name."""
    with resources.as_file(resources.files("jghks") / "data" / name) as path:
        return load_mesh(path)


def _progress(msg: str) -> None:
    print(f"[jghks] {msg}", file=sys.stderr, flush=True)


def _spectra_summary(mesh: Mesh, k: int, bc0: str, bc1: str, hodge0: str, stiffness: str) -> str:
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
            f"  Delta1 ({bc1}, stiffness star1={stiffness}, hodge0={s1.info['hodge0']}), "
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
    p.add_argument("--hodge0", choices=["auto", "dec", "mixed", "barycentric"], default="auto",
                   help="0-form star: 'auto' = the paper's circumcentric 'dec' where it is "
                        "positive, else 'mixed' with a warning (default auto)")
    p.add_argument("--stiffness-star1", choices=["whitney", "dec"], default="whitney",
                   help="1-form star on the stiffness side of Delta1 (default whitney)")


def _cmd_spectra(args) -> int:
    mesh = load_mesh(args.mesh)
    print(_spectra_summary(mesh, args.k, args.bc0, args.bc1, args.hodge0, args.stiffness_star1))
    return 0


def _cmd_demo(args) -> int:
    for name in DEFAULT_MESHES:
        mesh = packaged_mesh(name)
        _progress(f"spectra of {name} (k={args.k})")
        print(_spectra_summary(mesh, args.k, "neumann", "absolute", "auto", "whitney"))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="jghks",
        description="Heat kernel signatures (HKS) and generalized 1-form heat kernel "
                    "signatures (GHKS) on triangle meshes.",
    )
    ap.add_argument("--version", action="version", version=f"jghks {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("spectra", help="summarize the Delta0 and Delta1 spectra of a mesh")
    p.add_argument("mesh", help="OBJ, OFF, PLY or STL file")
    _add_operator_options(p)
    p.set_defaults(run=_cmd_spectra)
    p = sub.add_parser("demo", help="run on the meshes shipped with the package")
    p.add_argument("-k", type=int, default=100, help="eigenpairs per operator (default 100)")
    p.set_defaults(run=_cmd_demo)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", HodgeFallbackWarning)
            warnings.showwarning = lambda msg, *a, **k: _progress(f"warning: {msg}")
            return args.run(args)
    except (ValueError, SolverError, OSError) as exc:
        print(f"jghks: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jghks: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
