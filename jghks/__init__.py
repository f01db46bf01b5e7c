"""jghks: heat kernel signatures (HKS) and generalized, 1-form heat kernel signatures (GHKS).

Host side (numpy/scipy, float64): meshes, DEC operators, Laplacians, spectra.
JAX side (pure, jit/vmap/grad-friendly): Whitney vectors, GHKS, HKS, invariants, normalizations.
Importing jghks changes no global JAX configuration.
"""

__version__ = "0.1.0"

from .dec import (
    cotan_laplacian as cotan_laplacian,
    d0 as d0,
    d1 as d1,
    dual_areas as dual_areas,
    hodge0 as hodge0,
    hodge1 as hodge1,
    hodge2 as hodge2,
)
from .laplacians import (
    HodgeFallbackWarning as HodgeFallbackWarning,
    free_dofs as free_dofs,
    laplacian0 as laplacian0,
    laplacian1 as laplacian1,
    laplacian2 as laplacian2,
)
from .cut import keep_halfspace as keep_halfspace, remove_disc as remove_disc
from .cut import submesh as submesh
from .geodesics import HeatGeodesics as HeatGeodesics, geodesic_distance as geodesic_distance
from .mesh import Mesh as Mesh, load_mesh as load_mesh
from .spectra import (
    SolverError as SolverError,
    Spectrum as Spectrum,
    count_below as count_below,
    eigenpairs as eigenpairs,
    spectra01 as spectra01,
    spectrum0 as spectrum0,
    spectrum1 as spectrum1,
)


# JAX side: pure kernels over eigenpairs.
from .frames import FaceGeometry as FaceGeometry, face_frames as face_frames
from .frames import face_geometry as face_geometry
from .pipeline import compute_signatures as compute_signatures
from .batch import run_batch as run_batch
from .store import list_signatures as list_signatures, load_signatures as load_signatures
from .signatures import (
    Invariants as Invariants,
    face_to_vertex as face_to_vertex,
    ghks as ghks,
    ghks_invariants as ghks_invariants,
    heat_trace as heat_trace,
    heat_weights as heat_weights,
    hks as hks,
    hks_scaled as hks_scaled,
    integrated_trace as integrated_trace,
    invariants as invariants,
    normalize_by_trace as normalize_by_trace,
    time_scales as time_scales,
    to_ambient as to_ambient,
    whitney_barycenter as whitney_barycenter,
    whitney_vectors as whitney_vectors,
)

# Robustness: diagnosis and repair of defective input.
from .diagnose import MeshReport as MeshReport, check_mesh as check_mesh
from .repair import (
    RepairWarning as RepairWarning,
    largest_component as largest_component,
    repair_arrays as repair_arrays,
)
