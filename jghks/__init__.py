"""jghks: heat kernel signatures (HKS) and generalized, 1-form heat kernel signatures (GHKS).

The package is a pipeline of stages; each imports only the stages before it:

    linalg, mesh -> operators -> (geodesics, spectra) -> kernels -> bridge -> api
    -> matching -> files -> cli

Host side (numpy/scipy, float64): meshes, DEC operators, Laplacians, spectra.
JAX side (pure, jit/vmap/grad-friendly): Whitney vectors, GHKS, HKS, invariants, normalizations.
``api`` is the Python pipeline a user calls, ``files`` what it writes, ``cli`` the ``jghks``
command. Importing jghks changes no global JAX configuration and loads no plotting, Dask or tqdm.
"""

from __future__ import annotations

import importlib

from ._version import __version__ as __version__

#: public name -> the module that defines it (imported on first use: `import jghks` is cheap,
#: so `jghks --help` and user code that needs one function do not pay for JAX and scipy).
_PUBLIC = {
    "jghks.api.compute": ("compute_signatures", "signatures_batch"),
    "jghks.api.compute_hks": ("compute_hks",),
    "jghks.bridge.batching": ("pad_inputs",),
    "jghks.bridge.compile_cache": ("enable_compile_cache",),
    "jghks.cli.batch": ("run_batch",),
    "jghks.files.store": ("list_signatures", "load_signatures"),
    "jghks.matching.match": ("match_meshes",),
    "jghks.geodesics": ("geodesic_distance", "HeatGeodesics", "keep_halfspace", "remove_disc",
        "submesh"),
    "jghks.bridge.geometry": ("face_frames", "face_geometry", "whitney_barycenter"),
    "jghks.bridge.padding": ("Buckets", "pad_geometry", "pad_spectrum"),
    "jghks.kernels": ("all_signatures", "face_to_vertex", "FaceGeometry", "ghks",
        "ghks_invariants", "ghks_invariants_by_face", "heat_trace", "heat_weights", "hks",
        "hks_scaled", "integrated_trace", "Invariants", "invariants", "normalize_by_trace",
        "Signatures", "time_scales", "to_ambient", "whitney_by_face", "whitney_vectors"),
    "jghks.mesh": ("check_mesh", "largest_component", "load_mesh", "Mesh", "MeshReport",
        "MeshWarning", "repair_arrays", "RepairWarning"),
    "jghks.operators": ("cotan_laplacian", "d0", "d1", "dual_areas", "free_dofs", "hodge0",
        "hodge1", "hodge2", "HodgeFallbackWarning", "laplacian0", "laplacian1", "laplacian2"),
    "jghks.spectra": ("Arpack", "Auto", "count_below", "Dense", "eigenpairs", "Lanczos",
        "PlainEigsh", "ShiftInvert", "SolveRecord", "SolverError", "spectra01", "Spectrum",
        "spectrum0", "spectrum1"),
}

#: the stages, reachable as attributes (``jghks.kernels.program``) once imported or on first use
_STAGES = ("api", "bridge", "cli", "diff", "files", "geodesics", "kernels", "linalg", "matching",
           "mesh", "operators", "options", "spectra")
#: modules reachable as attributes under a short name: ``jghks.fmaps`` is the functional-map
#: module of the matching stage
_MODULES = {"fmaps": "jghks.matching.fmaps"}
_WHERE = {name: module for module, names in _PUBLIC.items() for name in names}
__all__ = sorted([*_WHERE, *_STAGES, *_MODULES, "__version__"], key=str.lower)


def __getattr__(name: str):
    """A public name or stage, imported from its module on first use (and kept: later lookups
    are plain attribute reads)."""
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
    elif name in _STAGES:
        value = importlib.import_module(f"jghks.{name}")
    elif name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    else:
        raise AttributeError(f"module 'jghks' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
