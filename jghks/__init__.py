"""jghks: heat kernel signatures (HKS) and generalized, 1-form heat kernel signatures (GHKS).

The package is a pipeline of stages; each imports only the stages before it:

    linalg -> mesh -> operators -> (geodesics, spectra) -> kernels -> matching -> app

Host side (numpy/scipy, float64): meshes, DEC operators, Laplacians, spectra.
JAX side (pure, jit/vmap/grad-friendly): Whitney vectors, GHKS, HKS, invariants, normalizations.
Application: the compute pipeline, batches, the result store, figures, the ``jghks`` command.
Importing jghks changes no global JAX configuration and loads no plotting, Dask or tqdm.
"""

from ._version import __version__ as __version__
from .app.batch import run_batch as run_batch
from .app.multi import pad_inputs as pad_inputs
from .app.pipeline import compute_signatures as compute_signatures
from .app.pipeline import signatures_batch as signatures_batch
from .app.store import list_signatures as list_signatures, load_signatures as load_signatures
from .geodesics import (
    HeatGeodesics as HeatGeodesics,
    geodesic_distance as geodesic_distance,
    keep_halfspace as keep_halfspace,
    remove_disc as remove_disc,
    submesh as submesh,
)
from .kernels import (
    Buckets as Buckets,
    Signatures as Signatures,
    all_signatures as all_signatures,
    FaceGeometry as FaceGeometry,
    Invariants as Invariants,
    face_frames as face_frames,
    face_geometry as face_geometry,
    face_to_vertex as face_to_vertex,
    ghks as ghks,
    ghks_invariants as ghks_invariants,
    ghks_invariants_by_face as ghks_invariants_by_face,
    heat_trace as heat_trace,
    heat_weights as heat_weights,
    hks as hks,
    hks_scaled as hks_scaled,
    integrated_trace as integrated_trace,
    invariants as invariants,
    normalize_by_trace as normalize_by_trace,
    pad_geometry as pad_geometry,
    pad_spectrum as pad_spectrum,
    time_scales as time_scales,
    to_ambient as to_ambient,
    whitney_barycenter as whitney_barycenter,
    whitney_by_face as whitney_by_face,
    whitney_vectors as whitney_vectors,
)
from .mesh import (
    Mesh as Mesh,
    MeshReport as MeshReport,
    RepairWarning as RepairWarning,
    MeshWarning as MeshWarning,
    check_mesh as check_mesh,
    largest_component as largest_component,
    load_mesh as load_mesh,
    repair_arrays as repair_arrays,
)
from .operators import (
    HodgeFallbackWarning as HodgeFallbackWarning,
    cotan_laplacian as cotan_laplacian,
    d0 as d0,
    d1 as d1,
    dual_areas as dual_areas,
    free_dofs as free_dofs,
    hodge0 as hodge0,
    hodge1 as hodge1,
    hodge2 as hodge2,
    laplacian0 as laplacian0,
    laplacian1 as laplacian1,
    laplacian2 as laplacian2,
)
from .spectra import (
    Arpack as Arpack,
    Auto as Auto,
    Dense as Dense,
    Lanczos as Lanczos,
    PlainEigsh as PlainEigsh,
    ShiftInvert as ShiftInvert,
    SolveRecord as SolveRecord,
    SolverError as SolverError,
    Spectrum as Spectrum,
    count_below as count_below,
    eigenpairs as eigenpairs,
    spectra01 as spectra01,
    spectrum0 as spectrum0,
    spectrum1 as spectrum1,
)
from . import matching as matching  # noqa: E402  (jghks.matching.fit_time_weights)
from . import _deprecation

_deprecation.install_module_aliases()


def __getattr__(name: str):
    """``jghks.<module of the 0.1 layout>`` (``jghks.viz``, ``jghks.pipeline``, ...): the module
    at its new place, with a DeprecationWarning."""
    if f"jghks.{name}" in _deprecation.MOVED_MODULES:
        return _deprecation.moved_module(f"jghks.{name}")
    raise AttributeError(f"module 'jghks' has no attribute {name!r}")
