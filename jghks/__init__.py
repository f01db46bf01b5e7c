"""jghks: heat kernel signatures (HKS) and generalized, 1-form heat kernel signatures (GHKS).

Host side (numpy/scipy, float64): meshes, DEC operators, Laplacians, spectra.
"""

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
from .mesh import Mesh as Mesh, load_mesh as load_mesh
from .spectra import (
    SolverError as SolverError,
    Spectrum as Spectrum,
    count_below as count_below,
    eigenpairs as eigenpairs,
    spectrum0 as spectrum0,
    spectrum1 as spectrum1,
)

__version__ = "0.1.0"
