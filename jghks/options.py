"""The vocabulary of jghks: every option's allowed values and default, and the keys of a result,
defined once. The operators, spectra, pipeline, files, command line (argparse choices), figures
and viewer all read them from here. Importable without numpy or scipy, so that `jghks --help`
starts in a fraction of a second.
"""

from __future__ import annotations

from typing import Literal, get_args

# ----------------------------------------------------------------------------- Hodge stars
#: The diagonal or Galerkin 0-form stars (docs/method.md §2).
Hodge0Kind = Literal["dec", "barycentric", "mixed", "whitney"]
#: What ``hodge0=`` accepts: a star, or ``"auto"`` ("dec" where positive, else "mixed").
Hodge0Option = Literal["auto", "dec", "barycentric", "mixed", "whitney"]
#: The 1-form stars; the stiffness of Delta1 may use either, its mass is always Whitney.
Hodge1Kind = Literal["dec", "whitney"]

HODGE0_KINDS: tuple[str, ...] = get_args(Hodge0Kind)
HODGE0_OPTIONS: tuple[str, ...] = get_args(Hodge0Option)
HODGE1_KINDS: tuple[str, ...] = get_args(Hodge1Kind)
#: The 0-form stars Delta1 accepts (its stiffness inverts hodge0, so it must be diagonal).
HODGE0_DIAGONAL: tuple[str, ...] = ("auto", "dec", "barycentric", "mixed")

#: The 0-form star when none is asked for: the mixed Voronoi area, positive on every mesh (the
#: evidence for the choice is in :mod:`jghks.operators.laplacians`).
DEFAULT_HODGE0: Hodge0Option = "mixed"
#: The 1-form star in Delta1's stiffness when none is asked for (the paper's recommendation).
DEFAULT_HODGE1_STIFFNESS: Hodge1Kind = "whitney"

# ----------------------------------------------------------------------- boundary conditions
BC0 = Literal["neumann", "dirichlet"]
BC1 = Literal["absolute", "relative"]
BC0_CHOICES: tuple[str, ...] = get_args(BC0)
BC1_CHOICES: tuple[str, ...] = get_args(BC1)
DEFAULT_BC0: BC0 = "neumann"
DEFAULT_BC1: BC1 = "absolute"
#: The Delta0 condition whose eigenpairs are Delta1's exact part (d0 maps one onto the other).
PAIRED_BC0: dict[str, str] = {"absolute": "neumann", "relative": "dirichlet"}


def paired_bc0(bc1: str) -> str:
    """The Delta0 boundary condition that pairs with Delta1's ``bc1`` (absolute -> Neumann,
    relative -> Dirichlet)."""
    try:
        return PAIRED_BC0[bc1]
    except KeyError:
        raise ValueError(f"Delta1: bc must be one of {BC1_CHOICES}, got {bc1!r}") from None


# -------------------------------------------------------------------------- the signatures
#: The frame-independent invariants of the 2x2 GHKS tensor, in this order everywhere.
Invariant = Literal["smaller", "larger", "trace", "det"]
GHKS_INVARIANTS: tuple[str, ...] = get_args(Invariant)
#: What a figure row or a PLY quality can show: the HKS or a GHKS invariant.
QUALITY = ("hks", *GHKS_INVARIANTS)

#: The keys of a result (what :func:`jghks.compute_signatures` returns, ``jghks compute``
#: writes and ``jghks batch`` stores), with shapes.
OUTPUT_KEYS = {
    "evals0": "(k0,) Delta0 eigenvalues",
    "evals1": "(k1,) Delta1 eigenvalues",
    "ts": "(t,) time scales of the GHKS (Sun et al. rule on the Delta1 spectrum, or given)",
    "hks_ts": "(t,) time scales of the HKS (the rule on the Delta0 spectrum, or shared/given)",
    "hks": "(t, v) heat kernel signature",
    "hks_scaled": "(t, v) HKS divided by the heat trace",
    "ghks_smaller": "(t, f) smaller eigenvalue of K1 at each face barycenter",
    "ghks_larger": "(t, f) larger eigenvalue of K1",
    "ghks_trace": "(t, f) trace of K1",
    "ghks_det": "(t, f) determinant of K1",
    "ghks_<inv>_normalized": "(t, f) invariant divided by int tr K1(t)",
    "ghks_<inv>_vertex": "(t, v) normalized invariant, area-weighted average of incident faces",
    "ghks_integrated_trace": "(t,) int tr K1(t) (-> beta1 for large t)",
    "verts": "(v, 3)", "faces": "(f, 3)", "areas": "(f,)",
    "vertex_map": "(v,) index of the input file's vertex each vertex came from (repairs)",
    "face_map": "(f,) index of the input triangle each face came from (repairs)",
    "metadata": "JSON string: parameters, stars used, library versions, mesh SHA-256, timings",
}

#: Every key a result can have, primary and derived, the ``<inv>`` templates expanded (what
#: ``--keys all`` writes, in this order).
RESULT_KEYS: tuple[str, ...] = tuple(k for k in OUTPUT_KEYS if "<inv>" not in k) + tuple(
    f"ghks_{inv}_{kind}" for kind in ("normalized", "vertex") for inv in GHKS_INVARIANTS)
#: The arrays a result file stores by default: the fields of :class:`jghks.Signatures` that a
#: file holds (everything else follows from them), without the metadata.
PRIMARY_KEYS: tuple[str, ...] = (
    "evals0", "evals1", "ts", "hks_ts", "hks_scaled", "ghks_smaller_normalized",
    "ghks_larger_normalized", "ghks_integrated_trace", "verts", "faces", "areas", "vertex_map",
    "face_map")


def check_choice(name: str, value, choices: tuple[str, ...]) -> None:
    """Refuse ``value`` for option ``name`` unless it is one of ``choices`` (one message for
    every option)."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
